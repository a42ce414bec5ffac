"""What docs/extending.md and docs/model.md promise: each recipe of docs/extending.md (an
algorithm, a figure line, a beamformer, a channel model, a figure; the learner's is
tests/test_agents.py's) done once as the page says, from the page's own code, with what the page
says follows from it; every name and path the page gives exists; one list of beamformers; a new
learner that a sweep can schedule without further edits; and one equation numbering (the paper's
as printed) in the docs and in every docstring and comment."""

from __future__ import annotations

import ast
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

import uavdc.algorithms as reg
from sweeps import jobs as sweep_jobs
from sweeps.figures import FIGURES as SWEEP_FIGURES
from sweeps.jobs import LEARNER_FACTOR, estimated_cost, expand_jobs, longest_first

ROOT = Path(__file__).resolve().parents[1]


# -- one registry of beamformers -------------------------------------------------------------

def test_beamformers_are_one_registry_that_the_env_and_the_algorithms_use():
    import uavdc.env
    from uavdc import beamforming

    assert uavdc.env.BEAMFORMERS is reg.BEAMFORMERS is beamforming.BEAMFORMERS
    assert list(beamforming.BEAMFORMERS) == ["mmse", "sca", "codebook", "fixed"]
    assert [name for name, b in beamforming.BEAMFORMERS.items() if b.agent_beams] == ["codebook"]
    defined = []
    for path in sorted((ROOT / "uavdc").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = (node.targets if isinstance(node, ast.Assign)
                       else [node.target] if isinstance(node, ast.AnnAssign) else [])
            if any(isinstance(t, ast.Name) and t.id == "BEAMFORMERS" for t in targets):
                defined.append(str(path.relative_to(ROOT)))
    assert defined == ["uavdc/beamforming/registry.py"]


def test_every_listed_beamformer_builds_an_env_and_others_are_refused():
    from uavdc import DataCollectionEnv, get_preset
    from uavdc.beamforming import register_beamformer

    sc = get_preset("smoke").scenario
    for name in reg.BEAMFORMERS:
        assert DataCollectionEnv(sc, name).beamformer == name
    with pytest.raises(ValueError, match="beamformer='zf'"):
        DataCollectionEnv(sc, "zf")
    with pytest.raises(ValueError, match="beamformer='zf'; valid: mmse, sca, codebook, fixed"):
        reg.Algorithm("x", "zf", "fdqn")
    with pytest.raises(ValueError, match="name='mmse'.*registered already"):
        register_beamformer("mmse", lambda slot: None)


def test_no_module_imports_another_modules_private_names():
    """``from .x import _y`` across modules of uavdc/: none (a module's private names are its own)."""
    found = []
    for path in sorted((ROOT / "uavdc").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                found += [f"{path.relative_to(ROOT)}: {node.module}.{a.name}" for a in node.names
                          if a.name.startswith("_") and a.name != "__version__"]
    assert not found, found


def _page_code(section: str) -> list[str]:
    """The python code blocks of a section of docs/extending.md, dedented, in page order."""
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    body = text.split(f"## {section}", 1)[1].split("\n## ", 1)[0]
    return [textwrap.dedent(block) for block in re.findall(r"```python\n(.*?)```", body, flags=re.S)]


@pytest.fixture
def phases(monkeypatch):
    """Counts of calls per phase: ``train`` until ``training.evaluate_stack`` runs, ``eval`` inside it."""
    from uavdc import training

    calls = {"train": 0, "eval": 0, "phase": "train"}
    real = training.evaluate_stack

    def evaluating(*args, **kwargs):
        calls["phase"] = "eval"
        try:
            return real(*args, **kwargs)
        finally:
            calls["phase"] = "train"
    monkeypatch.setattr(training, "evaluate_stack", evaluating)
    return calls


def test_add_a_beamformer_as_the_page_says(monkeypatch, phases):
    """"Add a beamformer", its three steps run from the page's own code: the zero-forcing rule,
    its registration and an Algorithm line. Training steps and evaluation both call the rule
    (counted) and score its rate: the evaluation's SDC is tau B log2(1 + SINR) summed over the
    transmitting GNs of the SINRs the rule returned in evaluation. Had either fallen back to
    another beamformer (MMSE, say), a count would be 0 and the numbers RLA's."""
    from uavdc import DataCollectionEnv, Scenario, get_preset
    from uavdc import beamforming as bf
    from uavdc.training import train

    rule, registration = _page_code("Add a beamformer")
    namespace: dict = {}
    exec(rule, namespace)                                              # step 1
    zf_sinr = namespace["zf_sinr"]

    evaluated = []                                                     # (transmitting, SINR) [S, K]

    def counted(slot):
        phases[phases["phase"]] += 1
        gamma = zf_sinr(slot)
        if phases["phase"] == "eval":
            evaluated.append((slot.transmitting.copy(), gamma.copy()))
        return gamma
    namespace["zf_sinr"] = counted
    exec(registration, namespace)                                      # step 2 (undone below)
    try:
        assert "zf" in reg.BEAMFORMERS and not reg.BEAMFORMERS["zf"].agent_beams
        monkeypatch.setitem(reg.ALGORITHMS, "rla_zf",                  # step 3
                            reg.Algorithm("rla_zf", "zf", "fdqn", label="RLA (ZF)"))
        preset = get_preset("smoke")
        agent = preset.agent.replace(episodes=2, eval_episodes=1)
        toy = train("rla_zf", preset.scenario, agent, 0)
        assert phases["train"] > 0 and phases["eval"] > 0
        rla = train("rla", preset.scenario, agent, 0)
        assert toy.history["sdc"][0] != rla.history["sdc"][0]          # same warm-up flight, ZF's rate
        # (the greedy policy may schedule one GN a slot, where ZF's beam is MMSE's: compare with the rule's rates)
        sc = preset.scenario
        rates = sum(sc.tau * sc.bandwidth * np.log2(1 + gamma[tx]).sum() for tx, gamma in evaluated)   # [bit]
        assert toy.evaluation[0].sdc == pytest.approx(rates, rel=1e-12)
        # one slot through the Gymnasium env: tau B log2(1 + SINR) of the transmitting GNs' ZF beams
        sc = Scenario(num_gns=4, num_antennas=6, num_slots=4, mission_time=40.0, area=300.0, coverage_radius=400.0)
        env = DataCollectionEnv(sc, "zf", layout_seed=0)
        env.reset(seed=1)
        H = env.observed_channel                                       # transmit_then_move: this slot's
        action = np.zeros(env.action_space.shape, dtype=np.int64)
        action[2:] = sc.power_levels - 1
        _, _, _, _, info = env.step(action)
        tx = np.flatnonzero(info["scheduled"])
        assert tx.size >= 2
        W = np.linalg.pinv(H[:, tx]).conj().T                          # [M, |tx|]
        gamma = bf.sinr(H[:, tx], info["powers"][tx], W, sc.noise_power)
        np.testing.assert_allclose(info["data"][tx], sc.tau * sc.bandwidth * np.log2(1 + gamma), rtol=1e-9)
    finally:
        bf.BEAMFORMERS.pop("zf", None)


def test_add_a_channel_model_as_the_page_says(phases):
    """"Add a channel model", steps 1-3 run from the page's own code: the Rician channel keeps
    eq. (3)'s mean gain M chi_k, one seed draws one matrix, and a run selecting it trains and
    evaluates on it (its draws counted in both phases)."""
    from uavdc import DataCollectionEnv, Scenario, get_preset
    from uavdc import channel as channel_module
    from uavdc.beamforming import steering
    from uavdc.training import train

    model, registration = _page_code("Add a channel model")
    namespace = {"np": np, "Channel": channel_module.Channel, "steering": steering,
                 "register_channel": channel_module.register_channel}
    exec(model, namespace)                                             # step 1
    Rician = namespace["RicianChannel"]

    class Counted(Rician):
        def fading(self, links, rngs, subsets=None):
            phases[phases["phase"]] += 1
            return super().fading(links, rngs, subsets)
    namespace["RicianChannel"] = Counted
    exec(registration, namespace)                                      # step 2
    try:
        with pytest.raises(ValueError, match="channel_model='nope'"):
            Scenario(channel_model="nope")
        preset = get_preset("smoke")
        sc = preset.scenario.replace(channel_model="rician")           # step 3
        env = DataCollectionEnv(sc, layout_seed=2)
        assert isinstance(env.channel, Rician)
        links = env.channel.links(np.zeros((1, 2)), env.gn_positions[None])
        rng = np.random.default_rng(0)
        H = np.stack([env.channel.fading(links, [rng])[0] for _ in range(2000)])      # [2000, M, K]
        np.testing.assert_allclose(np.mean(np.abs(H) ** 2, axis=(0, 1)), links.large_scale[0], rtol=0.08)
        again = env.channel.fading(links, [np.random.default_rng(0)])[0]
        assert np.array_equal(again, H[0])                             # one seed, one matrix
        assert not np.allclose(np.abs(H[0]), np.abs(channel_module.Channel(sc).fading(
            links, [np.random.default_rng(0)])[0]))                     # the line-of-sight path is there
        phases["train"] = phases["eval"] = 0
        train("rla", sc, preset.agent.replace(episodes=1, eval_episodes=1), 0)
        assert phases["train"] > 0 and phases["eval"] > 0
    finally:
        channel_module.CHANNELS.pop("rician", None)


# -- an algorithm and a figure line: one registry line appended, nothing else edited ------------
#
# The derived tuples (PAPER_ALGORITHMS, FIGURE_ALGORITHMS, ALGORITHM_ORDER, ...) and every module
# that reads them (the CLI, sweeps.figures, reports.objective, benchmarks.bench_runs) take their
# values when uavdc.algorithms is imported, so the recipe is done as the page does it: the page's
# line appended to the tuple that builds ALGORITHMS, in a fresh interpreter whose
# ``uavdc.algorithms`` is compiled from the edited source (the file on disk is not touched).

_EDITED_REGISTRY = """
import importlib.machinery, json, sys
from pathlib import Path

edited, function, args = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])


class Edited(importlib.machinery.SourceFileLoader):
    def get_code(self, fullname):
        return compile(Path(edited).read_text(encoding="utf-8"), self.path, "exec")


class Finder:
    @staticmethod
    def find_spec(name, path=None, target=None):
        if name != "uavdc.algorithms":
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        spec.loader = Edited(name, spec.origin)
        return spec


sys.meta_path.insert(0, Finder)
sys.path.insert(0, str(Path(sys.argv[4])))
import test_extending

Path(args[0], "facts.json").write_text(json.dumps(getattr(test_extending, function)(*args)))
"""


def _registry_with(line: str) -> str:
    """uavdc/algorithms.py with ``line`` (dedented, as ``_page_code`` gives it) appended to the
    tuple that builds ``ALGORITHMS``, indented as the page shows it."""
    source = (ROOT / "uavdc" / "algorithms.py").read_text(encoding="utf-8")
    for node in ast.parse(source).body:
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", None) == "ALGORITHMS":
            end = node.value.generators[0].iter.elts[-1].end_lineno     # the tuple's last entry
            lines = source.splitlines(keepends=True)
            return "".join([*lines[:end], textwrap.indent(line.rstrip("\n") + "\n", "    "), *lines[end:]])
    raise AssertionError("no ALGORITHMS tuple in uavdc/algorithms.py")


def _with_registry_line(tmp_path: Path, line: str, function: str, *args) -> dict:
    """``function(tmp_path, *args)`` of this module run in a fresh interpreter whose registry has
    ``line`` appended; what it returns (JSON)."""
    import json
    import subprocess
    import sys

    edited = tmp_path / "algorithms.py"
    edited.write_text(_registry_with(line), encoding="utf-8")
    done = subprocess.run([sys.executable, "-c", _EDITED_REGISTRY, str(edited), function,
                           json.dumps([str(tmp_path), *args]), str(Path(__file__).parent)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads((tmp_path / "facts.json").read_text())


_DERIVED = ("PAPER_ALGORITHMS", "PROPOSALS", "BENCHMARKS", "REFERENCE_ALGORITHMS", "EXTRA_ALGORITHMS",
            "FIGURE_EXTRAS", "FIGURE_ALGORITHMS", "ALGORITHM_ORDER")


def _derived(registry) -> dict[str, list[str]]:
    return {name: list(getattr(registry, name)) for name in _DERIVED}


def _dry_run(out: str, *argv: str) -> list[dict]:
    """``python -m sweeps.run ARGV --dry-run``: its job list (JSON lines)."""
    import contextlib
    import io
    import json

    from sweeps.run import main

    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        rc = main([*argv, "--dry-run", "--results-dir", f"{out}/results", "--tracking-uri", f"sqlite:///{out}/mlflow.db"])
    assert rc == 0
    return [json.loads(line) for line in printed.getvalue().splitlines()]


def _child_algorithm(out: str) -> dict:
    """In the interpreter whose registry has the page's ``alo_mmse`` line: what the page says
    follows from it (the derived tuples, the label, the CLI, the sweeps' job lists, a colour)."""
    import json

    import uavdc.algorithms as registry
    from reports.plots import algorithm_style
    from uavdc.__main__ import main

    facts = {"derived": _derived(registry), "label": registry.algorithm_label("alo_mmse")}
    for name in ("alo_mmse", "rla"):
        facts[f"rc_{name}"] = main(["train", "--algorithm", name, "--preset", "smoke", "--no-progress",
                                    "--out", f"{out}/{name}.json"])
        facts[name] = json.loads(Path(out, f"{name}.json").read_text())
    facts["named"] = [(j["algorithm"], j["figures"]) for j in _dry_run(out, "all", "--preset", "smoke",
                                                                        "--algorithms", "rla,alo_mmse")]
    facts["default"] = [j["algorithm"] for j in _dry_run(out, "all", "--preset", "smoke")]
    fixed = ("rla", "alo", "ddqn_alo", "fbs", "rla_sca")
    facts["colour"] = algorithm_style("alo_mmse")["color"]
    facts["fixed_colours"] = [algorithm_style(name)["color"] for name in fixed]
    return facts


def test_add_an_algorithm_as_the_page_says(tmp_path):
    """"Add an algorithm: one registry entry": the page's ``alo_mmse`` line appended to the
    registry, and nothing else edited. ``python -m uavdc train --algorithm alo_mmse --preset
    smoke`` trains it (MMSE beams with the FDQN learner and no overrides: RLA's run of the same
    seed, number for number), ``python -m sweeps.run all --algorithms rla,alo_mmse`` lists it in
    every figure as often as RLA, the derived tuples take it as an extra (no paper figure line,
    no claim), and legends put it after the registry's extras, before the benchmarks."""
    line = _page_code("Add an algorithm")[0]
    assert line.strip() == 'Algorithm("alo_mmse", "mmse", "fdqn", label="ALO (MMSE)", role="extra"),'
    facts = _with_registry_line(tmp_path, line, "_child_algorithm")
    before, after = _derived(reg), facts["derived"]
    assert after["EXTRA_ALGORITHMS"] == [*before["EXTRA_ALGORITHMS"], "alo_mmse"]
    for name in ("PAPER_ALGORITHMS", "PROPOSALS", "BENCHMARKS", "REFERENCE_ALGORITHMS", "FIGURE_EXTRAS",
                 "FIGURE_ALGORITHMS"):
        assert after[name] == before[name], name
    order = after["ALGORITHM_ORDER"]
    assert [a for a in order if a != "alo_mmse"] == before["ALGORITHM_ORDER"]
    assert order[order.index("alo_mmse") + 1] == before["BENCHMARKS"][0]        # before the benchmarks
    assert order.index("alo_mmse") > max(order.index(a) for a in before["EXTRA_ALGORITHMS"])
    assert facts["label"] == "ALO (MMSE)"
    # the CLI trains it: its own name on the record, and the run RLA makes (same beamformer, learner, seed)
    assert facts["rc_alo_mmse"] == facts["rc_rla"] == 0
    mine, rla = facts["alo_mmse"], facts["rla"]
    assert mine["algorithm"] == "alo_mmse" and mine["preset"] == rla["preset"] == "smoke"
    assert len(mine["history"]["loss"]) == mine["agent"]["episodes"] > 0
    assert mine["history"] == rla["history"] and mine["eval"] == rla["eval"]
    # the sweeps: named, it runs in every figure at every grid point and seed; the default lists leave an extra out
    from uavdc import get_preset

    named = {alg: [f for a, figures in facts["named"] if a == alg for f in figures] for alg in ("rla", "alo_mmse")}
    assert {a for a, _ in facts["named"]} == {"rla", "alo_mmse"}
    assert sorted(named["alo_mmse"]) == sorted(named["rla"])
    antenna = len(SWEEP_FIGURES["fig_antenna"].smoke_grid) * get_preset("smoke").seeds
    assert named["alo_mmse"].count("fig_antenna") == antenna
    assert set(named["alo_mmse"]) == {name for name, f in SWEEP_FIGURES.items() if f.in_paper}
    assert "alo_mmse" not in facts["default"] and set(facts["default"]) == set(before["FIGURE_ALGORITHMS"]) | set(
        before["REFERENCE_ALGORITHMS"])
    # a colour picked by its name, none of the paper algorithms' or rla_sca's
    assert facts["colour"] not in facts["fixed_colours"]


def _hand_made_results(folder: Path, algorithms, seeds=(0, 1, 2)) -> None:
    """A smoke-preset export of ``algorithms`` (learners and references) over every comparison
    figure's smoke grid: ``fig_training``, ``fig_antenna``, ``fig_power``, ``fig_jain`` (one row
    per grid point x algorithm x seed) and ``fig_training_history`` (10 episodes) of the learners."""
    import pandas as pd

    from sweeps.figures import GRID_COLUMNS

    folder.mkdir(parents=True, exist_ok=True)
    for figure in ("fig_training", "fig_antenna", "fig_power", "fig_jain"):
        fig = SWEEP_FIGURES[figure]
        rows = []
        for value in fig.smoke_grid or (None,):
            point = {"M": 30, "P_max": 0.1, "K": 20}
            if value is not None:
                point[GRID_COLUMNS[fig.field]] = value
            for i, alg in enumerate(algorithms):
                for s in seeds:
                    sdc = 1e9 * (1 + i) * (1 + 0.01 * s) * point["M"] / 30        # [bit]
                    rows.append({"figure": figure, "algorithm": alg, "seed": s, **point, "sdc": sdc,
                                 "energy_efficiency": sdc / (point["P_max"] * point["K"] * 10),   # [bit/J]
                                 "jain": 0.3 + 0.02 * i + 0.01 * s, "preset": "smoke",
                                 "run_key": f"{figure}-{alg}-{s}-{value}", "run_id": f"{figure}{len(rows)}"})
        pd.DataFrame(rows).to_csv(folder / f"{figure}.csv", index=False)
    learners = [a for a in algorithms if reg.ALGORITHMS.get(a) is None or reg.ALGORITHMS[a].learner]
    pd.DataFrame([{"algorithm": alg, "seed": s, "episode": e, "reward": (1 + i) * e + s, "sdc": 1e8 * (1 + i) * e}
                  for i, alg in enumerate(learners) for s in seeds for e in range(1, 11)]
                 ).to_csv(folder / "fig_training_history.csv", index=False)


def _child_figure_line(out: str, results: str) -> dict:
    """In the interpreter whose registry has one more figure line: its job lists and cost, the
    benchmark's hours, and a report built from ``results`` (the legend of every PNG drawn, the
    algorithms of every per-point table, the claims with and without its rows)."""
    import inspect
    from collections import Counter

    import pandas as pd

    import uavdc.algorithms as registry
    from benchmarks import bench_runs
    from reports import build, sections
    from reports.claims import claims_table, evaluate_claims
    from reports.load import load_results

    facts = {"derived": _derived(registry)}
    facts["all"] = Counter(j.algorithm for j in expand_jobs(["all"], "paper"))
    facts["antenna"] = Counter(j.algorithm for j in expand_jobs(["fig_antenna"], "paper"))
    facts["named"] = Counter(j.algorithm for j in expand_jobs(["fig_antenna"], "paper",
                                                               algorithms=registry.PAPER_ALGORITHMS))
    jobs = {j.algorithm: j for j in expand_jobs(["fig_training"], "paper")}
    facts["cost"] = {a: estimated_cost(jobs[a]) for a in ("alo", "alo_plus", "alo_plus2")}
    facts["bench"] = list(inspect.signature(bench_runs.seconds_per_paper_run).parameters["algorithms"].default)
    hours = bench_runs.paper_preset_hours({a: {"value": 100.0} for a in registry.FIGURE_ALGORITHMS}, 2.0)
    facts["hours"] = [hours["value"], hours["paper_four_hours"], hours["learners"]]

    legends, save = {}, sections._save

    def spy(fig, figures_dir, name):
        legends[name] = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
        return save(fig, figures_dir, name)
    sections._save = spy
    build.build(Path(results), Path(out, "report"), Path(out, "no_tuning"), n_resamples=100)
    facts["legends"] = legends
    facts["tables"] = {p.stem: sorted(set(pd.read_csv(p)["algorithm"]))
                       for p in Path(out, "report", "tables").glob("fig_*.csv")}
    tables = load_results(Path(results)).tables
    without = {k: v[v["algorithm"] != "alo_plus2"] if "algorithm" in v else v for k, v in tables.items()}
    claims = claims_table(evaluate_claims(tables, n_resamples=100))
    facts["claims"] = [len(claims), claims.equals(claims_table(evaluate_claims(without, n_resamples=100)))]
    return facts


def test_an_extra_line_in_every_comparison_figure_as_the_page_says(tmp_path):
    """"An extra line in every comparison figure": the page's line is ``alo_plus``'s own, and the
    same line under another name, appended with nothing else edited, is run by every comparison
    figure (130 paper runs in ``all``, 50 in ``fig_antenna``, none when ``--algorithms`` leaves it
    out), scheduled at the shared beam head's cost, counted by ``benchmarks.bench_runs``, and drawn
    with its label in every figure of the report and its tables, while no claim changes."""
    (block,) = _page_code("Add an algorithm")[1:]
    assert eval(block.strip().rstrip(","), {"Algorithm": reg.Algorithm}) == reg.ALGORITHMS["alo_plus"]
    line = block.replace('"alo_plus"', '"alo_plus2"').replace('"ALO+ (ours)"', '"ALO+2 (ours)"')
    assert line.count("alo_plus2") == 1 and line.count("ALO+2") == 1
    before = _derived(reg)
    learners = [*before["FIGURE_ALGORITHMS"], "alo_plus2"]
    _hand_made_results(tmp_path / "results", [*learners, *before["REFERENCE_ALGORITHMS"]])
    facts = _with_registry_line(tmp_path, line, "_child_figure_line", str(tmp_path / "results"))
    after = facts["derived"]
    assert after["FIGURE_EXTRAS"] == [*before["FIGURE_EXTRAS"], "alo_plus2"]
    assert after["FIGURE_ALGORITHMS"] == learners
    assert after["EXTRA_ALGORITHMS"] == [*before["EXTRA_ALGORITHMS"], "alo_plus2"]
    assert (after["PAPER_ALGORITHMS"], after["PROPOSALS"], after["BENCHMARKS"]) == (
        before["PAPER_ALGORITHMS"], before["PROPOSALS"], before["BENCHMARKS"])
    # the sweeps: 13 grid points x 10 seeds in the paper's `all`, 5 x 10 in a grid figure alone
    assert facts["all"]["alo_plus2"] == facts["all"]["alo_plus"] == 130
    assert facts["antenna"]["alo_plus2"] == 50 and "alo_plus2" not in facts["named"]
    cost = facts["cost"]
    assert cost["alo_plus2"] == cost["alo_plus"] == pytest.approx(sweep_jobs.SHARED_BEAM_HEAD_FACTOR * cost["alo"])
    assert sweep_jobs.SHARED_BEAM_HEAD_FACTOR == 1.7                            # as the page gives it
    # benchmarks.bench_runs: measured by default, in paper_preset_hours, not in paper_four_hours
    assert facts["bench"] == learners
    hours, four, counted = facts["hours"]
    assert counted == learners
    assert hours == pytest.approx(130 * 100.0 * len(learners) / 2 / 3600)
    assert four == pytest.approx(130 * 100.0 * len(before["PAPER_ALGORITHMS"]) / 2 / 3600)
    # the report: its label in the legend of every sweep and training figure, its rows in their
    # tables, a comparison against the heuristics of its own
    from reports.specs import FIGURE_SPECS

    drawn = [s.name for s in FIGURE_SPECS if s.kind in ("sweep", "training")]
    for name in drawn:
        assert "ALO+2 (ours)" in facts["legends"][name], (name, facts["legends"].get(name))
    for spec in FIGURE_SPECS:
        if spec.kind == "sweep":
            assert "ALO+2 (ours)" in facts["tables"][spec.name], spec.name
    assert "cmp_alo_plus2" in facts["legends"]
    assert facts["claims"][0] > 0 and facts["claims"][1]



# -- a figure: one spec, one plot function ------------------------------------------------------

def test_add_a_figure_as_the_page_says(tmp_path, monkeypatch):
    """"Add a figure to the report": the page's plot function and spec are the repository's;
    with the repository's spec taken out and the page's (its plot function run from the page)
    put in its place, ``python -m reports.build`` draws the PNG with the page's axes, writes the
    section with its caption and the per-point table of the energy efficiency per algorithm and
    M (hand-computed seed means, SI-scaled), and without ``fig_antenna.csv`` says so and draws
    nothing."""
    import dataclasses
    import inspect

    import pandas as pd

    from reports import build, plots, sections, specs

    plot_code, spec_code = _page_code("Add a figure to the report")
    repo_plot = textwrap.dedent(inspect.getsource(plots.plot_energy_antenna))
    assert ast.dump(ast.parse(plot_code)) == ast.dump(ast.parse(repo_plot))      # edit 1 is the repository's
    namespace = dict(vars(plots))
    exec(plot_code, namespace)
    page_plot = namespace["plot_energy_antenna"]
    assert page_plot is not plots.plot_energy_antenna
    spec = eval(spec_code.strip().rstrip(","), {"FigureSpec": specs.FigureSpec,
                                                "plots": type("page", (), {"plot_energy_antenna": page_plot})})
    (repo_spec,) = [s for s in specs.FIGURE_SPECS if s.name == "fig_antenna_energy"]
    assert dataclasses.replace(spec, plot=plots.plot_energy_antenna) == repo_spec  # edit 2 is the repository's
    assert "fig_antenna_energy" in specs.FIGURES
    # the page's fields are the spec's
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    listed = text.split("The spec fields:", 1)[1].split("\n\n", 1)[0]
    fields = [f.name for f in dataclasses.fields(specs.FigureSpec)]
    assert [f for f in dict.fromkeys(re.findall(r"`(\w+)`", listed)) if f in fields] == fields
    # the recipe: the spec in FIGURE_SPECS, where the repository has it
    monkeypatch.setattr(build, "FIGURE_SPECS", tuple(spec if s is repo_spec else s for s in specs.FIGURE_SPECS))
    axes, save = {}, sections._save

    def spy(fig, figures_dir, name):
        axes[name] = (fig.axes[0].get_xlabel(), fig.axes[0].get_ylabel())
        return save(fig, figures_dir, name)
    monkeypatch.setattr(sections, "_save", spy)
    _hand_made_results(tmp_path / "results", ["rla", "alo", "greedy"])
    (tmp_path / "results" / "fig_training_history.csv").unlink()
    for name in ("fig_training", "fig_power", "fig_jain"):
        (tmp_path / "results" / f"{name}.csv").unlink()
    out = tmp_path / "report"
    assert build.main(["--results", str(tmp_path / "results"), "--out", str(out), "--tuning", str(tmp_path)]) == 0
    assert (out / "figures" / "fig_antenna_energy.png").read_bytes()[:4] == b"\x89PNG"
    assert axes["fig_antenna_energy"] == ("receive antennas M", "energy efficiency [Mbit/J]")
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    section = report.split("### Energy efficiency vs receive antennas M", 1)[1].split("\n### ", 1)[0]
    assert "figures/fig_antenna_energy.png" in section and spec.caption in section
    assert "](tables/fig_antenna_energy.csv)" in section
    table = pd.read_csv(out / "tables" / "fig_antenna_energy.csv")
    runs = pd.read_csv(tmp_path / "results" / "fig_antenna.csv")
    means = runs.groupby(["algorithm", "M"])["energy_efficiency"].mean() / 1e6        # [Mbit/J]: 5e7-2e8 bit/J
    assert set(table["metric"]) == {"energy_efficiency"} and set(table["unit"]) == {"Mbit/J"}
    got = table.set_index(["algorithm", "M"])["mean"]
    for (alg, M), mean in means.items():
        assert got[(reg.algorithm_label(alg), M)] == pytest.approx(mean, rel=1e-5)   # the CSV keeps 6 digits
    # without its table: the section says so, no PNG
    (tmp_path / "results" / "fig_antenna.csv").unlink()
    assert build.main(["--results", str(tmp_path / "results"), "--out", str(out), "--tuning", str(tmp_path)]) == 0
    assert not (out / "figures" / "fig_antenna_energy.png").exists()
    report = (out / "REPORT.md").read_text(encoding="utf-8")
    section = report.split("### Energy efficiency vs receive antennas M", 1)[1].split("\n### ", 1)[0]
    assert "*`fig_antenna_energy.png` not built:" in section and "fig_antenna.csv" in section



# -- the page's names -------------------------------------------------------------------------

def _resolve(dotted: str):
    """The object a dotted name ``package.module.attr...`` names (ImportError/AttributeError if none)."""
    import importlib

    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(dotted)


def test_every_name_and_path_the_page_gives_exists():
    """Every backticked dotted name of docs/extending.md (``uavdc.x.y``, ``sweeps.jobs.Z``,
    ``reports.a.b(...)``) imports under that name, every repository path exists, every
    ``file::test`` is a test of that file, and the bare names the page places in a module are there."""
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    spans = re.findall(r"`([^`\n]+)`", text)
    dotted = {re.match(r"[\w.]+", s).group().rstrip(".") for s in spans
              if re.match(r"(uavdc|sweeps|reports|benchmarks)\.\w", s)}
    assert len(dotted) > 20
    for name in sorted(dotted):
        _resolve(name)
    paths = {s.split("::")[0] for s in spans if re.match(r"(uavdc|sweeps|reports|benchmarks|tests|docs)/", s)}
    assert [p for p in sorted(paths) if not (ROOT / p).exists()] == []
    for s in spans:
        if "::" in s:
            path, test = s.split("::")
            assert re.search(rf"^def {test}\(", (ROOT / path).read_text(encoding="utf-8"), flags=re.M), s
    for target, anchor in re.findall(r"\]\(([\w./-]+\.md)(?:#([\w-]+))?\)", text):   # [..](page.md#heading)
        page = (ROOT / "docs" / target).read_text(encoding="utf-8")
        headings = re.findall(r"^#+ (.*)$", page, flags=re.M)
        slugs = {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in headings}
        assert not anchor or anchor in slugs, (target, anchor)
    placed = {"uavdc.algorithms": ("ALGORITHMS", "LEARNERS", "PAPER_ALGORITHMS", "PROPOSALS", "BENCHMARKS",
                                   "REFERENCE_ALGORITHMS", "EXTRA_ALGORITHMS", "FIGURE_EXTRAS", "FIGURE_ALGORITHMS",
                                   "ALGORITHM_ORDER"),
              "uavdc.agents.stacked": ("LEARNER_KINDS", "Learner"),
              "uavdc.training": ("make_agent",),
              "uavdc.config": ("AgentConfig", "AGENT_RANGES", "NEUTRAL_VALUES", "Scenario"),
              "uavdc.beamforming": ("register_beamformer", "sinr", "Slot.codebook_gains"),
              "uavdc.channel": ("Channel", "Links", "register_channel"),
              "uavdc.env": ("DataCollectionEnv",),
              "sweeps.jobs": ("SHARED_BEAM_HEAD_FACTOR", "DEFAULT_LEARNER_FACTOR", "LEARNER_FACTOR",
                              "BEAMFORMER_FACTOR"),
              "benchmarks.bench_runs": ("paper_preset_hours",),
              "reports.plots": ("_COLOURS", "_MARKERS", "plot_lines", "si_scale", "_metric"),
              "reports.specs": ("FIGURE_SPECS", "FigureSpec", "KINDS", "FIGURES"),
              "reports.load": ("INPUTS", "RUN_TABLES"),
              "reports.sections": ("BUILDERS",),
              "reports.render": ("_SECTION_VIEWS",)}
    for module, names in placed.items():
        for name in names:
            assert re.search(rf"\b{name.split('.')[-1]}\b", text), name
            _resolve(f"{module}.{name}")


# -- a new learner ----------------------------------------------------------------------------

def test_a_learner_without_a_cost_factor_is_scheduled_at_fdqns_cost(monkeypatch):
    """Registering a learner (LEARNERS + one Algorithm line) and sweeping it needs no entry in
    sweeps.jobs.LEARNER_FACTOR: it costs FDQN's factor (a KeyError at scheduling before)."""
    monkeypatch.setattr(reg, "LEARNERS", (*reg.LEARNERS, "new_learner"))
    monkeypatch.setitem(reg.ALGORITHMS, "rla_new", reg.Algorithm("rla_new", "mmse", "new_learner"))
    assert "new_learner" not in LEARNER_FACTOR
    jobs = expand_jobs(["fig_antenna"], "smoke", algorithms=["rla_new", "rla"], seeds=1)
    order = longest_first(jobs)
    assert sorted(j.run_key for j in order) == sorted(j.run_key for j in jobs)
    cost = {(j.algorithm, j.scenario.num_antennas): estimated_cost(j) for j in jobs}
    for M in (10, 30):
        assert cost[("rla_new", M)] == pytest.approx(cost[("rla", M)])  # RLA is FDQN + MMSE
    assert sweep_jobs.DEFAULT_LEARNER_FACTOR == LEARNER_FACTOR["fdqn"] == 1.0  # the documented default


def test_extending_names_every_place_a_learner_is_registered():
    text = (ROOT / "docs" / "extending.md").read_text(encoding="utf-8")
    section = text.split("## Add a learner", 1)[1].split("\n## ", 1)[0]
    for place in ("uavdc/agents/", "LEARNERS", "make_agent", "uavdc/training.py", "StackedAgent",
                  "AgentConfig", "AGENT_RANGES", "LEARNER_FACTOR", "DEFAULT_LEARNER_FACTOR"):
        assert place in section, place
    # ... and those places exist under the names the page gives
    from uavdc import config, training
    from uavdc.agents.stacked import LEARNER_KINDS, StackedAgent

    assert callable(training.make_agent) and isinstance(reg.LEARNERS, tuple) and config.AGENT_RANGES
    assert set(LEARNER_KINDS) == set(reg.LEARNERS)
    assert all(hasattr(kind, flag) for kind in LEARNER_KINDS.values() for flag in ("dueling", "noisy", "prioritized"))
    assert all(callable(getattr(StackedAgent, name)) for name in ("act", "update", "export"))


# -- one equation numbering -----------------------------------------------------------------

_NUM = r"\((\d+[a-z]?)\)"
_CITATION = re.compile(r"\b[Ee]qs?\.\s*" + _NUM + r"((?:\s*(?:,|-|and)\s*" + _NUM + r")*)")
_BARE = re.compile(r"\b[Ee]qs?\.\s*\d")  # "eq. 5": the numbering's one form is "eq. (5)"
CITED_FILES = [*sorted((ROOT / "uavdc").rglob("*.py")), *sorted((ROOT / "sweeps").rglob("*.py")),
               *sorted((ROOT / "reports").rglob("*.py")), ROOT / "reports" / "findings.md",
               *sorted((ROOT / "benchmarks").rglob("*.py")), *sorted((ROOT / "tests").rglob("*.py")),
               *sorted((ROOT / "examples").rglob("*.py")), *sorted((ROOT / "docs").glob("*.md")),
               ROOT / "README.md"]
"""every file that may cite an equation (reports/REPORT.md is generated from findings.md)"""


def printed_numbers() -> set[str]:
    """The equation numbers of docs/model.md's table, (15a)-(15c) expanded."""
    text = (ROOT / "docs" / "model.md").read_text(encoding="utf-8")
    table = text.split("**Equation numbers.**", 1)[1].split("\n\n", 2)[1]
    numbers = set()
    for row in table.splitlines()[2:]:
        cell = row.split("|")[1]
        for a, b in re.findall(r"\((\d+[a-z])\)-\((\d+[a-z])\)", cell):
            assert a[:-1] == b[:-1], cell
            numbers |= {a[:-1] + chr(c) for c in range(ord(a[-1]), ord(b[-1]) + 1)}
        numbers |= set(re.findall(_NUM, cell))
    return numbers


def test_the_table_is_the_papers_printed_numbering():
    assert printed_numbers() == {*map(str, range(1, 14)), "10a", "10b", "15a", "15b", "15c", "16",
                                 "17", "18a", "19a", "20", "21"} - {"10"}


def test_every_equation_citation_uses_a_printed_number_in_one_form():
    valid = printed_numbers()
    bad = []
    for path in CITED_FILES:
        if path.resolve() == Path(__file__).resolve():
            continue
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            where = f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
            if _BARE.search(line):
                bad.append(f"{where}  (write eq. (N))")
            for match in _CITATION.finditer(line):
                numbers = [match.group(1), *re.findall(_NUM, match.group(2))]
                bad += [f"{where}  ({x} is not printed)" for x in numbers if x not in valid]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("path, citation", [
    ("uavdc/env.py", "Eq. (13): r[n]"),                               # the reward
    ("uavdc/metrics.py", "Jain index (eq. (21))"),
    ("uavdc/metrics.py", "sum data collection (eq. (9))"),
    ("uavdc/beamforming/sca_sdr.py", "eqs. (16)-(19a) and Proposition 1"),
    ("uavdc/beamforming/sca_sdr.py", "the rate of GN k (eq. (16))"),
    ("uavdc/channel.py", "eq. (3)"),
])
def test_the_equations_are_cited_by_their_printed_numbers(path, citation):
    assert citation in (ROOT / path).read_text(encoding="utf-8")

"""What docs/extending.md and docs/model.md promise: one list of beamformers, a new learner that
a sweep can schedule without further edits, and one equation numbering (the paper's as printed)
in the docs and in every docstring and comment."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

import uavdc.algorithms as reg
from sweeps import jobs as sweep_jobs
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


@pytest.fixture
def half_mmse(monkeypatch):
    """docs/extending.md, "Add a beamformer", steps 1-3 as the page gives them: a rule that
    scores every GN at half the MMSE receiver's SINR (a distinctive rate) and records, per
    call, whether the trainer or the evaluation asked; registered, and one Algorithm using it."""
    from uavdc import beamforming as bf
    from uavdc import training

    calls = {"train": 0, "eval": 0}
    phase = ["train"]

    def half_mmse_sinr(slot: bf.Slot):
        calls[phase[0]] += 1
        return 0.5 * bf.mmse_sinr(slot.channels, slot.powers, slot.noise_power)

    bf.register_beamformer("half_mmse", half_mmse_sinr)
    monkeypatch.setitem(reg.ALGORITHMS, "rla_half", reg.Algorithm("rla_half", "half_mmse", "fdqn"))
    real = training.evaluate_stack

    def evaluating(*args, **kwargs):
        phase[0] = "eval"
        try:
            return real(*args, **kwargs)
        finally:
            phase[0] = "train"
    monkeypatch.setattr(training, "evaluate_stack", evaluating)
    yield calls
    del bf.BEAMFORMERS["half_mmse"]


def test_a_registered_beamformer_is_what_training_and_evaluation_use(half_mmse):
    """Training steps and evaluation both call the new rule, and its rate is the one scored:
    had either fallen back to another beamformer (MMSE, say), the calls would be missing and
    the numbers would be RLA's."""
    from uavdc import DataCollectionEnv, Scenario, get_preset
    from uavdc import beamforming as bf
    from uavdc.training import train

    preset = get_preset("smoke")
    agent = preset.agent.replace(episodes=2, eval_episodes=1)
    toy = train("rla_half", preset.scenario, agent, 0)
    assert half_mmse["train"] > 0 and half_mmse["eval"] > 0
    rla = train("rla", preset.scenario, agent, 0)
    assert toy.history["sdc"][0] < rla.history["sdc"][0]          # same flights (warm-up), lower rate
    assert toy.evaluation[0].sdc != rla.evaluation[0].sdc
    # one slot through the Gymnasium env: the data is tau B log2(1 + SINR_MMSE / 2)
    sc = Scenario(num_gns=4, num_antennas=6, num_slots=4, mission_time=40.0, area=300.0, coverage_radius=400.0)
    env = DataCollectionEnv(sc, "half_mmse", layout_seed=0)
    env.reset(seed=1)
    H = env.observed_channel                                       # transmit_then_move: this slot's
    action = np.zeros(env.action_space.shape, dtype=np.int64)
    action[2:] = sc.power_levels - 1
    _, _, _, _, info = env.step(action)
    tx = np.flatnonzero(info["scheduled"])
    assert tx.size
    gamma = bf.mmse_sinr(H[:, tx], info["powers"][tx], sc.noise_power)
    np.testing.assert_allclose(info["data"][tx], sc.tau * sc.bandwidth * np.log2(1 + 0.5 * gamma), rtol=1e-12)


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

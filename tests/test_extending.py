"""What docs/extending.md and docs/model.md promise: one list of beamformers, a new learner that
a sweep can schedule without further edits, and one equation numbering (the paper's as printed)
in the docs and in every docstring and comment."""

from __future__ import annotations

import ast
import re
import textwrap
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
    (counted) and score its rate: had either fallen back to another beamformer (MMSE, say), a
    count would be 0 and the numbers RLA's."""
    from uavdc import DataCollectionEnv, Scenario, get_preset
    from uavdc import beamforming as bf
    from uavdc.training import train

    rule, registration = _page_code("Add a beamformer")
    namespace: dict = {}
    exec(rule, namespace)                                              # step 1
    zf_sinr = namespace["zf_sinr"]

    def counted(slot):
        phases[phases["phase"]] += 1
        return zf_sinr(slot)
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
        assert toy.evaluation[0].sdc != rla.evaluation[0].sdc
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

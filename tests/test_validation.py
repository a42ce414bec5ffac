"""Configuration validation: every numeric field has a documented range that the dataclass
enforces, the values the project and a researcher use pass, and the combinations that would
overflow (or silently give SDC 0) are refused by name before any work starts; and the code tells
no tuning history, and marks its slow tests one way."""

import ast
import inspect
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sweeps.figures import FIGURES
from uavdc import config
from uavdc.beamforming import mmse, sinr
from uavdc.config import AGENT_RANGES, MAX_PEAK_SNR_DB, PRESETS, SCENARIO_RANGES, AgentConfig, Scenario

ROOT = Path(__file__).resolve().parents[1]


def _field_docs(cls: type) -> dict[str, str]:
    """field name -> the docstring that follows its declaration in the class body."""
    body = ast.parse(inspect.getsource(cls)).body[0].body
    docs = {}
    for stmt, nxt in zip(body, body[1:]):
        if (isinstance(stmt, ast.AnnAssign) and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
            docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs


@pytest.mark.parametrize("cls,ranges", [(Scenario, SCENARIO_RANGES), (AgentConfig, AGENT_RANGES)])
def test_every_numeric_field_has_a_range_quoted_in_its_docstring(cls, ranges):
    import dataclasses

    numeric = {f.name for f in dataclasses.fields(cls) if str(f.type) in ("int", "float")}
    assert numeric - set(ranges) <= {"start_x", "start_y"}, "numeric fields without a range"
    docs = _field_docs(cls)
    for name, rng in ranges.items():
        text = str(rng).split(" ")[0]  # "(0, 100]" without the unit
        assert f"range {text}" in docs[name], (name, text, docs[name])
    if cls is Scenario:
        for name in ("start_x", "start_y"):
            assert "range [0, area]" in docs[name]


HISTORY = re.compile(r"tuning round|round \d|default until|(until|since) (tuning|round)|the earlier|"
                     r"formerly|used to|no longer", re.IGNORECASE)
"""phrases of a tuning history, which CHANGELOG.md holds (a field's docstring says what it is)"""


@pytest.mark.parametrize("cls,ranges", [(Scenario, SCENARIO_RANGES), (AgentConfig, AGENT_RANGES)])
def test_field_docstrings_give_what_unit_range_and_source_not_history(cls, ranges):
    """Every field has a docstring that names its unit (the range's, in brackets), quotes its
    range (above) and its source, ``(paper ...)`` or ``(ours ...)``, and tells no tuning
    history ("since round 5", "the default until ..."): that is CHANGELOG.md's."""
    import dataclasses

    docs = _field_docs(cls)
    assert set(docs) == {f.name for f in dataclasses.fields(cls)}, "fields without a docstring"
    for name, doc in docs.items():
        assert not HISTORY.search(doc), (name, HISTORY.search(doc).group(0), doc)
        assert re.search(r"\((paper|ours)\b", doc), ("no source", name, doc)
    for name, rng in ranges.items():
        assert not rng.unit or f"[{rng.unit}]" in docs[name], ("unit", name, docs[name])
    assert (ROOT / "CHANGELOG.md").is_file()


@pytest.mark.parametrize("changes,field", [
    ({"p_max": 1e200}, "p_max"), ({"beta0_db": 4000}, "beta0_db"),
    ({"noise_psd_dbm_hz": -1e6}, "noise_psd_dbm_hz"), ({"pathloss_exponent": 1000}, "pathloss_exponent"),
    ({"altitude": 0.0}, "altitude"), ({"noise_figure_db": -5.0}, "noise_figure_db"),
    ({"bandwidth": 1e300}, "bandwidth"), ({"coverage_radius": 40.0}, "coverage_radius"),
    ({"out_penalty": 1e300}, "out_penalty"), ({"num_antennas": 10**6}, "num_antennas"),
    # combinations of in-range values that break the derived quantities
    ({"p_max": 100.0, "beta0_db": 0.0, "altitude": 1.0}, "p_max"),             # peak SNR 153 dB
    ({"pathloss_exponent": 8.0}, "coverage_radius"),                          # edge SNR -121 dB
])
def test_out_of_range_and_overflowing_values_are_refused_by_name(changes, field):
    with pytest.raises(ValueError) as err:
        Scenario(**changes)
    assert str(err.value).startswith(f"{field}="), err.value


@pytest.mark.parametrize("name", sorted(SCENARIO_RANGES))
def test_scenario_range_ends_are_enforced(name):
    rng = SCENARIO_RANGES[name]
    integer = isinstance(rng.lo, int)
    below = rng.lo if rng.lo_open else rng.lo - (1 if integer else max(1.0, abs(rng.lo)))
    above = rng.hi + 1 if integer else rng.hi + max(1.0, abs(rng.hi))
    for value in (below, above):
        with pytest.raises(ValueError, match=rf"^{name}=.*range"):
            Scenario(**{name: value})


@pytest.mark.parametrize("name", sorted(AGENT_RANGES))
def test_agent_range_ends_are_enforced(name):
    rng = AGENT_RANGES[name]
    integer = isinstance(rng.lo, int)
    below = rng.lo if rng.lo_open else rng.lo - (1 if integer else max(1e-6, abs(rng.lo)) * 0.5)
    above = rng.hi + 1 if integer else rng.hi + max(1.0, abs(rng.hi))
    for value in (below, above):
        with pytest.raises(ValueError, match=rf"^{name}="):
            AgentConfig(**{name: value})


def test_agent_cross_checks():
    with pytest.raises(ValueError, match="^batch_size=32: must be <= buffer_capacity=16"):
        AgentConfig(buffer_capacity=16)
    for hidden in ((0, 3), (9000, 16), (16,), [16, 16]):
        with pytest.raises(ValueError, match="^hidden="):
            AgentConfig(hidden=hidden)


def test_every_value_the_project_uses_is_admitted():
    for preset in PRESETS.values():
        for figure in FIGURES.values():
            for value in figure.values(preset.name):
                preset.scenario.replace(**{figure.field: value})
    base = Scenario()
    # what a researcher may reasonably try, one field at a time
    for changes in ({"p_max": 10.0}, {"p_max": 0.001}, {"num_antennas": 100}, {"num_antennas": 1},
                    {"num_gns": 100}, {"pathloss_exponent": 1.5}, {"pathloss_exponent": 6.0},
                    {"beta0_db": -100.0}, {"beta0_db": -10.0}, {"altitude": 10.0},
                    {"altitude": 150.0}, {"bandwidth": 1e6}, {"bandwidth": 1e9},
                    {"noise_figure_db": 0.0}, {"coverage_radius": 500.0}, {"out_penalty": 0.0}):
        base.replace(**changes)
    AgentConfig(lr=1.0, gamma=1.0, reward_scale=0.01, hidden=(1024, 1024), per_alpha=0.0)


def test_peak_snr_bound_is_where_the_mmse_receiver_is_still_exact():
    """At MAX_PEAK_SNR_DB (the array SNR of one GN right below the UAV) the MMSE receiver's SINR
    of a lone GN still equals the closed form P ||h||^2 / sigma^2; 30 dB above it, it does not."""
    rng = np.random.default_rng(0)
    M, sigma2 = 30, 1.6e-12
    h = (rng.standard_normal((M, 1)) + 1j * rng.standard_normal((M, 1))) / np.sqrt(2)

    def relative_error(array_snr_db):
        P = np.array([10 ** (array_snr_db / 10) * sigma2 / M])  # E||h||^2 = M
        exact = P[0] * np.vdot(h, h).real / sigma2
        return abs(sinr(h, P, mmse(h, P, sigma2), sigma2)[0] - exact) / exact

    assert relative_error(MAX_PEAK_SNR_DB) < 1e-4
    assert relative_error(MAX_PEAK_SNR_DB + 30) > 1e-2


def test_derived_quantities_are_finite_for_every_preset():
    for preset in PRESETS.values():
        sc = preset.scenario
        assert 0 < sc.noise_power < math.inf
        assert 10 * math.log10(sc.peak_snr) <= MAX_PEAK_SNR_DB
        assert sc.reference_snr >= 10 ** (config.MIN_REFERENCE_SNR_DB / 10)
        assert 0 < sc.reference_volume < math.inf


@pytest.mark.parametrize("item", ["p_max=1e200", "beta0_db=4000", "noise_psd_dbm_hz=-1e6",
                                  "pathloss_exponent=1000"])
def test_cli_refuses_overflowing_values_before_work(item):
    """Unbounded, these give SDC 0 with exit 0 (p_max) or an OverflowError/ZeroDivisionError
    traceback; the CLI exits 2 naming the field, before the environment is built."""
    res = subprocess.run([sys.executable, "-m", "uavdc", "evaluate", "--episodes", "1", "--set", item],
                         capture_output=True, text=True)
    field = item.split("=")[0]
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith(f"error: {field}=") and "Traceback" not in res.stderr, res.stderr
    assert "SDC" not in res.stdout


CODE_HISTORY = re.compile(
    r"tuning round|\brounds?[ -]\d|default until|(until|since) (tuning )?round|\bcommit [0-9a-f]{7}|"
    r"\b20\d\d-\d\d-\d\d\b|\bpreviously\b|\bformerly\b|\bused to (be|give|have)\b|"
    r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)([0-9a-f]{7,10}|[0-9a-f]{40})\b", re.IGNORECASE)
"""a tuning diary in code: rounds, "the default until", commit hashes, dates, "used to"; it
belongs in CHANGELOG.md and results/tuning/ (the studies' declarations and records)"""


def test_the_code_tells_what_it_does_not_its_tuning_history():
    found = []
    for package in ("uavdc", "sweeps", "reports", "benchmarks"):
        for path in sorted((ROOT / package).rglob("*.py")):
            name = path.relative_to(ROOT).as_posix()
            for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if match := CODE_HISTORY.search(line):
                    found.append(f"{name}:{number}: {match.group(0)!r} in {line.strip()!r}")
    assert found == []
    assert CODE_HISTORY.search("the default until tuning round 5") and CODE_HISTORY.search("(commit 5e7aab6)")
    assert CODE_HISTORY.search("at the round-5 defaults") and CODE_HISTORY.search("measured on 2026-12-16")
    assert not CODE_HISTORY.search("round(x, 1) over 0123456789abcdef, around 0, 1000000 steps")


@pytest.mark.parametrize("files, refused", [
    ({"test_a_slow.py": "def test_a():\n    pass\n"}, "test_a_slow.py: named *_slow.py, without"),
    ({"test_b.py": "import pytest\npytestmark = pytest.mark.slow\ndef test_b():\n    pass\n"},
     "test_b.py: named without _slow.py, with"),
    ({"test_c_slow.py": "import pytest\npytestmark = [pytest.mark.slow]\ndef test_c():\n    pass\n",
      "test_d.py": "import pytest\n@pytest.mark.slow\ndef test_d():\n    pass\ndef test_e():\n    pass\n"}, None),
])
def test_the_slow_tier_is_marked_one_way(tmp_path, files, refused):
    """tests/conftest.py fails the collection where a file's name and its mark disagree, before
    ``-m`` deselects anything; a slow test in a file of mixed speeds carries the marker alone."""
    (tmp_path / "conftest.py").write_text((ROOT / "tests" / "conftest.py").read_text())
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    res = subprocess.run([sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider",
                          "-o", "markers=slow", "-m", "not slow", "--rootdir", str(tmp_path), str(tmp_path)],
                         capture_output=True, text=True, cwd=tmp_path)
    if refused:
        assert res.returncode != 0 and refused in res.stdout + res.stderr, res.stdout + res.stderr
    else:
        assert res.returncode == 0, res.stdout + res.stderr
        assert "test_d.py::test_e" in res.stdout and "test_d.py::test_d" not in res.stdout
        assert "test_c_slow.py::" not in res.stdout

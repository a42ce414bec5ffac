"""The benchmark suite runs through its CLI on the tiny budget and reports the documented keys;
every benchmark runs one way (``python -m benchmarks ...``), as documented.

Timings are never asserted (the numbers of the tiny budget mean nothing anyway)."""

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import benchmarks
from benchmarks.suite import GROUPS, KEYS
from uavdc.config import AgentConfig

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENT = {"value", "unit", "baseline", "baseline_value", "ratio", "note"}
MODULES = sorted((ROOT / "benchmarks").glob("*.py"))
DOCUMENTS = [ROOT / "README.md", ROOT / "dvc.yaml", *sorted((ROOT / "docs").glob("*.md")),
             *sorted((ROOT / "results").rglob("*.md")), *sorted((ROOT / "tests").glob("*.py")), *MODULES]
"""where benchmark commands are written down (reports/ is generated from the report's own sources)"""
MODULE_COMMAND = re.compile(r"python3? -m benchmarks\.(\w+)")
SCRIPT_COMMAND = re.compile(r"python3? (?:\./)?benchmarks/\w+\.py|[\"']benchmarks/\w+\.py[\"']")


def with_main(path: Path) -> bool:
    return 'if __name__ == "__main__":' in path.read_text()


def documented_modules() -> dict[str, list[str]]:
    """benchmark module -> the files that name ``python -m benchmarks.<module>``."""
    found: dict[str, list[str]] = {}
    for doc in DOCUMENTS:
        for name in MODULE_COMMAND.findall(doc.read_text()):
            found.setdefault(name, []).append(str(doc.relative_to(ROOT)))
    return found


def test_no_benchmark_module_edits_sys_path_or_falls_back_to_a_script_import():
    for path in MODULES:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            assert not (isinstance(node, ast.Attribute) and ast.unparse(node) == "sys.path"), \
                f"{path.name}:{node.lineno} touches sys.path"
            if isinstance(node, ast.Try):
                caught = " ".join(ast.unparse(h.type) for h in node.handlers if h.type is not None)
                assert "ImportError" not in caught, f"{path.name}:{node.lineno}: an import fallback"


def test_no_benchmark_module_patches_objects_or_reads_private_attributes():
    """A benchmark measures code as it ships: it replaces no method or field of an object
    (attribute assignment, setattr, mock) and reaches into no private member."""
    for path in MODULES:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                patched = [ast.unparse(e) for t in targets for e in ast.walk(t) if isinstance(e, ast.Attribute)]
                assert not patched, f"{path.name}:{node.lineno} assigns {patched}"
            if isinstance(node, ast.Call):
                assert ast.unparse(node.func) not in ("setattr", "delattr"), f"{path.name}:{node.lineno}"
            if isinstance(node, ast.Attribute):
                private = node.attr.startswith("_") and not node.attr.startswith("__")
                assert not private, f"{path.name}:{node.lineno} reads {ast.unparse(node)}"
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [getattr(node, "module", None) or ""] + [a.name for a in node.names]
                assert not any("mock" in n or "monkeypatch" in n for n in names), f"{path.name}:{node.lineno}"


def test_benchmarks_are_documented_one_way_and_each_module_command_exists():
    for doc in DOCUMENTS:
        scripts = SCRIPT_COMMAND.findall(doc.read_text())
        assert not scripts, f"{doc.relative_to(ROOT)} runs a benchmark by its path: {scripts}"
    documented = documented_modules()
    with_cli = {p.stem for p in MODULES if with_main(p) and p.stem != "__main__"}
    assert set(documented) == with_cli, f"documented {documented}, with a __main__: {sorted(with_cli)}"
    # the package's list of commands names every one, and every group of the suite
    listed = set(MODULE_COMMAND.findall(benchmarks.__doc__))
    assert listed == with_cli
    assert all(f"``{group}``" in benchmarks.__doc__ for group in GROUPS)
    for doc in DOCUMENTS:
        for only in re.findall(r"python3? -m benchmarks [^\n`]*--only ([\w,]+)", doc.read_text()):
            assert set(only.split(",")) <= set(GROUPS), f"{doc.relative_to(ROOT)}: --only {only}"


def test_documented_module_commands_run_from_any_directory(tmp_path):
    for name in sorted(documented_modules()):
        proc = subprocess.run([sys.executable, "-m", f"benchmarks.{name}", "--help"], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)
        assert proc.returncode == 0, (name, proc.stderr)
        assert f"usage: python -m benchmarks.{name}" in proc.stdout


def test_documented_group_command_runs_and_prints_nested_measurements(tmp_path):
    """``python -m benchmarks --budget tiny --only env`` from another directory; the table
    shows the observation modes' costs (carried inside env_steps_per_s), which bench_env no
    longer prints on its own."""
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--budget", "tiny", "--only", "env"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "env_steps_per_s " in proc.stdout
    assert "env_steps_per_s.observation_modes[transmit_then_move/compact]" in proc.stdout


def test_benchmark_docstrings_describe_the_default_sizes():
    """Where a benchmark's docstring says which trunk and batch it measures, they are
    AgentConfig's defaults (not the 256 x 256 / batch 64 of before tuning round 5)."""
    default = AgentConfig()
    expected = (*default.hidden, default.batch_size)
    seen = []
    for path in MODULES:
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        for sizes in re.findall(r"trunk (\d+) x (\d+), batch (\d+)", doc):
            assert tuple(map(int, sizes)) == expected, f"{path.name}: trunk {sizes} described, default {expected}"
            seen.append(path.name)
    assert "bench_training.py" in seen


@pytest.mark.slow
def test_tiny_suite_reports_every_key(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--budget", "tiny", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "train_steps_per_s" in proc.stdout                      # the printed table
    record = json.loads(out.read_text())
    expected = {key for keys in KEYS.values() for key in keys} - {"peak_rss_mb_per_run"}
    assert set(record["results"]) == expected
    assert set(record["seconds"]) == set(KEYS)
    for key in ("env_steps_per_s", "train_steps_per_s", "paper_preset_hours"):
        assert MEASUREMENT <= set(record["results"][key]), key
        assert record["results"][key]["value"] > 0
    for key in ("sca_vs_mmse_time_ratio", "sca_mmse_rate_gap"):
        assert set(record["results"][key]) == {"M=8", "M=30"}
    assert set(record["results"]["seconds_per_paper_run"]) == {"rla", "alo", "ddqn_alo", "fbs", "alo_plus"}
    assert "EXTRAPOLATED" in record["results"]["seconds_per_paper_run"]["rla"]["note"]
    assert record["results"]["train_steps_per_s"]["ratio"] > 0      # against the bare-MLP floor
    by_size = record["results"]["train_steps_per_s_by_size"]
    assert set(by_size) == {"256x256/b64", "128x128/b64", "64x64/b64", "256x256/b32", "128x128/b32", "64x64/b32"}
    assert all(m["ratio"] > 0 and m["baseline_value"] > 0 for m in by_size.values())
    by_obs = record["results"]["train_steps_per_s_by_observation"]
    assert {"summary", "compact", "full"} <= set(by_obs) and by_obs["summary"]["ratio"] == 1.0
    assert by_obs["full"]["inputs"] > 1000 > by_obs["summary"]["inputs"]
    alo = record["results"]["alo_train_steps_per_s"]                # ALO against RLA, no "before"
    assert MEASUREMENT <= set(alo) and alo["ratio"] > 0 and alo["alo_step_over_rla"] > 0
    assert "before" not in json.dumps(alo)


def test_unknown_group_is_an_error():
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--budget", "tiny", "--only", "nope"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "nope" in proc.stderr


@pytest.mark.slow  # default tier <= ~4 min on 2 cores; CI runs the slow tier
def test_paper_run_extrapolation_for_another_agent_config():
    proc = subprocess.run([sys.executable, "-m", "benchmarks.bench_runs", "--budget", "tiny",
                           "--set", "agent.hidden=[32,32]", "--algorithms", "rla"],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "seconds_per_paper_run[rla]" in proc.stdout and "hidden=[32, 32]" in proc.stdout
    bad = subprocess.run([sys.executable, "-m", "benchmarks.bench_runs", "--budget", "tiny",
                          "--agent-set", "hidden=[0,1]"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "hidden" in bad.stderr  # the deprecated alias still parses
    scenario = subprocess.run([sys.executable, "-m", "benchmarks.bench_runs", "--budget", "tiny",
                               "--set", "num_gns=10"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert scenario.returncode == 2 and "agent fields only" in scenario.stderr


def test_the_preset_estimate_replays_the_sweeps_job_lists_and_schedule():
    """benchmarks.preset_estimate: the stages of dvc.yaml expand to the sweep's own stacks, a
    run an earlier stage of the same experiment trains is not paid twice, and the schedule is
    the first free worker of two."""
    from benchmarks.preset_estimate import _schedule, stage_stacks, sweep_stages
    from sweeps.jobs import expand_jobs

    stages = stage_stacks(sweep_stages())
    by_name = dict(stages)
    assert [n for n, _ in stages] == ["fig_training", "fig_antenna", "fig_power", "fig_jain", "variants",
                                      "fig_trajectory", "fig_inner_loop"]
    assert by_name["fig_trajectory"] == []            # fig_training's RLA runs, resumed
    main = [j for name in ("fig_training", "fig_antenna", "fig_power", "fig_jain")
            for stack in by_name[name] for j in stack]
    keys = [j.run_key for j in main]
    assert len(keys) == len(set(keys))
    every = expand_jobs(["fig_training", "fig_antenna", "fig_power", "fig_jain"], "paper")
    assert set(keys) == {j.run_key for j in every}
    assert all(len(s) <= 10 for _, stacks in stages for s in stacks)
    variants = {j.algorithm for stack in by_name["variants"] for j in stack}
    assert "rla_plus" in variants and not variants & {"rla", "alo"}
    assert _schedule([5, 3, 3, 1]) == 6 and _schedule([4], workers=2) == 4 and _schedule([]) == 0

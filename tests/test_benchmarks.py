"""The benchmark suite runs through its CLI on the tiny budget and reports the documented keys.

Timings are never asserted (the numbers of the tiny budget mean nothing anyway)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.suite import KEYS

ROOT = Path(__file__).resolve().parents[1]
MEASUREMENT = {"value", "unit", "baseline", "baseline_value", "ratio", "note"}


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
    alo = record["results"]["alo_train_steps_per_s"]
    assert set(alo) == {"alo", "rla"} and alo["alo"]["alo_step_over_rla"] > 0


def test_unknown_group_is_an_error():
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "--budget", "tiny", "--only", "nope"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "nope" in proc.stderr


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

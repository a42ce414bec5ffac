"""``uavdc-verify``: rows of a results table rerun from what they record, compared exactly.

The table is a fresh smoke table made by a real sweep (``python -m sweeps.run`` in process, the
real trainer, one grid point, greedy and ALO, two seeds: a few seconds), so the rows went
through the worker, MLflow and the exporter as a committed table's did.
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sweeps import run as sweeps_run
from sweeps import verify
from sweeps.export import EVAL_COLUMNS, RESULT_COLUMNS
from sweeps.verify import METRIC_COLUMNS, choose_rows
from sweeps.verify import main as verify_main
from uavdc.overrides import preset_label

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def smoke_table(tmp_path_factory) -> Path:
    """fig_jain on smoke at K = 10 for greedy and alo, seeds 0-1: 4 rows (greedy's beam hit
    columns empty, alo's filled)."""
    tmp = tmp_path_factory.mktemp("verify")
    argv = ["fig_jain", "--preset", "smoke", "--grid", "10", "--algorithms", "greedy,alo", "--seeds", "2",
            "--workers", "1", "--no-progress", "--tracking-uri", f"sqlite:///{tmp / 'db.sqlite'}",
            "--results-dir", str(tmp / "results")]
    assert sweeps_run.main(argv) == 0
    table = tmp / "results" / "fig_jain.csv"
    rows = read(table)
    assert [(r["algorithm"], r["seed"]) for r in rows] == [("alo", "0"), ("alo", "1"), ("greedy", "0"),
                                                           ("greedy", "1")]
    return table


def read(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def write(path: Path, rows: list[dict[str, str]]) -> Path:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def test_the_metrics_compared_are_the_exported_tables_metric_columns():
    assert set(METRIC_COLUMNS) == {"sdc", "energy_efficiency", "jain", *EVAL_COLUMNS}
    assert set(METRIC_COLUMNS) | set(verify.CONFIG_COLUMNS) <= set(RESULT_COLUMNS)


def test_every_row_of_a_fresh_smoke_table_reproduces_identically(smoke_table, capsys):
    assert verify_main([str(smoke_table)]) == 0
    out = capsys.readouterr().out
    assert "verify " in out and "4 of 4 rows (every row)" in out and "2 trained, 2 heuristic" in out
    assert "expected time: " in out and "unknown" not in out   # from train_seconds + eval_seconds
    assert out.count(": identical") == 4 and "CHANGED" not in out
    assert "verdict: REPRODUCED: all 4 row(s) identical" in out
    alo = out[out.index("row 0 (line 2): alo"):out.index("row 2 (line 4)")]
    assert "beam_hit_best" in alo                              # compared where the run has it
    greedy = out[out.index("row 2 (line 4): greedy"):]
    assert "beam_hit_best" not in greedy                       # empty and absent: nothing to compare
    recorded = read(smoke_table)[0]["sdc"]
    assert f"sdc                {recorded}" in alo             # the cell as written, beside the rerun


def test_the_python_m_form_reruns_a_row(smoke_table):
    done = subprocess.run([sys.executable, "-m", "sweeps.verify", str(smoke_table), "--rows", "3"],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "row 3 (line 5): greedy, seed 1" in done.stdout and "REPRODUCED" in done.stdout


def test_a_row_whose_sdc_was_edited_is_reported_changed_by_name(smoke_table, tmp_path, capsys):
    rows = read(smoke_table)
    sdc = float(rows[1]["sdc"])
    rows[1]["sdc"] = repr(float(np.nextafter(sdc, np.inf)))    # one ulp: "identical" is exact
    edited = write(tmp_path / "fig_jain.csv", rows)
    assert verify_main([str(edited), "--rows", "0-1"]) == 1
    out = capsys.readouterr().out
    assert "row 0 (line 2): alo, seed 0, M=30, P_max=0.1, K=10, preset smoke: identical" in out
    assert "row 1 (line 3): alo, seed 1, M=30, P_max=0.1, K=10, preset smoke: CHANGED" in out
    changed = out[out.index("row 1 (line 3)"):]
    sdc_line = next(line for line in changed.splitlines() if line.strip().startswith("sdc "))
    assert rows[1]["sdc"] in sdc_line and repr(sdc) in sdc_line and "rel.)" in sdc_line
    assert "verdict: NOT REPRODUCED: 1 of 2 row(s) changed, 0 failed: row 1 (sdc; largest relative difference " in out


def test_a_recorded_commit_or_fingerprint_is_printed_beside_the_verdict(smoke_table, tmp_path, capsys):
    rows = [{**r, "commit": "0123456789ab", "fingerprint": f"fp{i}"} for i, r in enumerate(read(smoke_table))]
    path = write(tmp_path / "t.csv", rows)
    assert verify_main([str(path), "--rows", "2"]) == 0
    assert "row 2 (line 4): greedy, seed 0, M=30, P_max=0.1, K=10, preset smoke: identical, fingerprint fp2, " \
           "commit 0123456789ab" in capsys.readouterr().out


def test_a_rerun_that_fails_is_a_row_that_did_not_reproduce(smoke_table, monkeypatch, capsys):
    monkeypatch.setattr(verify, "run_stack", lambda *a, **k: [FloatingPointError("seed 0: loss nan")])
    assert verify_main([str(smoke_table), "--rows", "0"]) == 1
    out = capsys.readouterr().out
    assert "row 0 (line 2): alo, seed 0" in out and ": FAILED" in out and "loss nan" in out
    assert "1 failed: row 0 (rerun failed)" in out


def test_a_sample_is_drawn_reproducibly_from_its_seed(smoke_table, capsys):
    assert choose_rows(400, sample="3") == choose_rows(400, sample=3) == sorted(
        np.random.default_rng(verify.SAMPLE_SEED).choice(400, 3, replace=False).tolist())
    assert choose_rows(400, sample=3, sample_seed=1) != choose_rows(400, sample=3)
    assert choose_rows(20, rows=["3", "7,9", "10-12", "3"]) == [3, 7, 9, 10, 11, 12]
    assert verify_main([str(smoke_table), "--sample", "2", "--dry-run"]) == 0
    rows = ", ".join(map(str, choose_rows(4, sample=2)))
    assert f"2 of 4 rows (sample of 2, seed 0: rows {rows})" in capsys.readouterr().out


def _variant(kind: str, smoke_table: Path, tmp_path: Path) -> Path:
    rows = read(smoke_table)
    if kind == "no_columns":
        return write(tmp_path / "history.csv", [{"algorithm": "alo", "seed": "0", "episode": "1", "sdc": "1.0"}])
    if kind == "truncated":
        text = smoke_table.read_text()
        path = tmp_path / "cut.csv"
        path.write_text(text[:text.index("\n", text.index("\n") + 1) + 40])
        return path
    if kind in ("binary", "empty"):
        path = tmp_path / f"{kind}.csv"
        path.write_bytes(b"\xff\xfe\x00garbage\n" if kind == "binary" else b"")
        return path
    if kind == "garbled_seed":
        rows[2]["seed"] = "abc"
    if kind == "modified_preset":
        rows[0]["preset"] = "smoke-1a2b3c4d"
    if kind == "unknown_algorithm":
        rows[3]["algorithm"] = "rla_turbo"
    return write(tmp_path / "t.csv", rows)


@pytest.mark.parametrize(("kind", "args", "message"), [
    ("missing", [], "table=MISSING: no such file"),
    ("directory", [], "is not a file"),
    ("empty", [], "empty (no header line)"),
    ("binary", [], "not a CSV table (UnicodeDecodeError"),
    ("no_columns", [], "no column(s) preset, M, P_max, K"),
    ("truncated", [], "row 1 (line 3) has"),
    ("table", ["--rows", "4"], "--rows 4: out of range; the table has 4 rows (0..3)"),
    ("table", ["--rows", "two"], "--rows 'two': expected 0-based row indices"),
    ("table", ["--sample", "0"], "--sample='0': must be an integer in 1..4"),
    ("table", ["--sample", "5"], "--sample='5': must be an integer in 1..4"),
    ("table", ["--sample", "abc"], "--sample='abc': must be an integer in 1..4"),
    ("table", ["--rows", "0", "--sample", "1"], "not allowed with argument"),
    ("garbled_seed", ["--rows", "2"], "t.csv: row 2 (line 4): seed='abc' is not int"),
    ("modified_preset", ["--rows", "0"], "row 0 (line 2): preset='smoke-1a2b3c4d' was made with --set"),
    ("unknown_algorithm", ["--rows", "3"], "row 3 (line 5): algorithm='rla_turbo': unknown"),
    ("table", ["--set", "agent.episodes=5"], "preset='smoke' was made without --set"),
    ("modified_preset", ["--rows", "0", "--set", "agent.episodes=4"],
     "preset='smoke-1a2b3c4d', but these --set overrides make 'smoke-"),
    ("table", ["--set", "agent.episode=5"], "unknown field 'agent.episode'"),
])
def test_bad_input_is_one_line_exit_2_before_any_work(kind, args, message, smoke_table, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(verify, "run_stack", lambda *a, **k: pytest.fail("trained despite bad input"))
    path = ({"missing": tmp_path / "MISSING", "directory": tmp_path, "table": smoke_table}.get(kind)
            or _variant(kind, smoke_table, tmp_path))
    with pytest.raises(SystemExit) as exit_info:
        verify_main([str(path), *args])
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.replace(str(tmp_path / "MISSING"), "MISSING")
    assert message in err and err.startswith("uavdc-verify: error: ")
    assert len(err.strip().splitlines()) == 1 and not captured.out


def test_a_modified_preset_reruns_with_its_overrides_given_again(smoke_table, tmp_path, monkeypatch, capsys):
    """A table of a sweep made with --set: the overrides that make its preset label go into the
    rebuilt configuration."""
    calls = []
    monkeypatch.setattr(verify, "run_stack", lambda algorithm, scenario, agent, seeds: calls.append(agent) or [
        FloatingPointError("not trained in this test")] * len(seeds))
    rows = read(smoke_table)
    rows[0]["preset"] = preset_label("smoke", {"agent.episodes": 5})
    path = write(tmp_path / "t.csv", rows)
    assert verify_main([str(path), "--rows", "0", "--set", "agent.episodes=5"]) == 1
    assert [a.episodes for a in calls] == [5]
    out = capsys.readouterr().out
    assert "rebuild to another run key than recorded (rows 0)" in out


def test_a_dry_run_of_a_committed_paper_table_plans_without_training(monkeypatch, capsys):
    monkeypatch.setattr(verify, "run_stack", lambda *a, **k: pytest.fail("a dry run trained"))
    table = ROOT / "results" / "paper" / "fig_trajectory.csv"
    assert verify_main([str(table), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "10 of 10 rows (every row)" in out and "10 run(s) in 1 stack(s): 10 trained" in out
    assert "expected time: about" in out and "configuration:" in out

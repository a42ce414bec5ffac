"""What a user sees at the end of ``python -m sweeps.run``: the summary in the figures' units,
the figure drawn beside its table, and where the tables, the figures and the runs are."""

from __future__ import annotations

import io
import re
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import pytest

from sweeps import run as sweeps_run
from sweeps import tracking
from sweeps.jobs import expand_jobs
from sweeps.tracking import Tracker


def _report(results_dir: Path | None = None) -> sweeps_run.SweepReport:
    """A finished fig_antenna smoke sweep of greedy and random, half of it skipped (no workers)."""
    jobs = expand_jobs(["fig_antenna"], "smoke", algorithms=["greedy", "random"], seeds=1)
    report = sweeps_run.SweepReport(jobs)
    for job in jobs:
        sdc = 80e9 if job.algorithm == "greedy" else 10e9                   # [bit]
        metrics = {"sdc": sdc + job.scenario.num_antennas * 1e8, "energy_efficiency": 3.5e9, "jain": 0.4}
        if job.scenario.num_antennas == 10:
            report.skipped[job.run_key] = SimpleNamespace(data=SimpleNamespace(metrics=metrics))
        else:
            report.finished[job.run_key] = {"run_id": "r", "compute_seconds": 0.5, "metrics": metrics}
    report.results_dir = results_dir
    return report


def _antenna_table(folder: Path) -> Path:
    """fig_antenna.csv as the export writes it (the columns the report reads), 2 x 2 x 3 runs."""
    rows = [{"figure": "fig_antenna", "algorithm": algorithm, "seed": seed, "M": M, "P_max": 0.1, "K": 20,
             "sdc": (80e9 if algorithm == "greedy" else 10e9) + M * 1e9 + seed * 1e9,
             "energy_efficiency": 3e9 + seed * 1e8, "jain": 0.3 + 0.01 * seed, "preset": "smoke"}
            for algorithm in ("greedy", "random") for M in (10, 30) for seed in range(3)]
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "fig_antenna.csv"
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def test_summary_is_in_gbit_and_gbit_per_joule_under_a_header_naming_them():
    lines = sweeps_run._table(_report()).splitlines()
    assert "SDC [Gbit]" in lines[0] and "energy efficiency [Gbit/J]" in lines[0]
    columns = re.split(r"\s{2,}", lines[1].strip())
    assert columns == ["algorithm", "jobs", "skipped", "finished", "failed", "SDC [Gbit]", "EE [Gbit/J]",
                       "Jain", "compute [s]"]
    rows = {r.split()[0]: r.split() for r in lines[3:]}
    # greedy: (81 + 83) / 2 Gbit over its skipped (M = 10) and finished (M = 30) run; 3.5 Gbit/J
    assert rows["greedy"] == ["greedy", "2", "1", "1", "0", "82.0", "3.50", "0.400", "0.50"]
    assert rows["random"][5:7] == ["12.0", "3.50"]


def test_the_cli_draws_the_figure_beside_its_table_and_says_where_everything_is(tmp_path, monkeypatch, capsys):
    results = tmp_path / "results"
    table = _antenna_table(results)
    uri = f"sqlite:///{tmp_path / 'db.sqlite'}"
    experiment_id = Tracker(uri).experiment_id
    report = _report(results)
    report.exported = {table: 12}
    monkeypatch.setattr(sweeps_run, "sweep", lambda *a, **k: report)
    assert sweeps_run.main(["fig_antenna", "--preset", "smoke", "--tracking-uri", uri,
                            "--results-dir", str(results), "--no-progress"]) == 0
    png = results / "fig_antenna.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    out = capsys.readouterr().out.splitlines()
    assert f"table:  {table}" in out and f"figure: {png}" in out
    assert f"figure: {results / 'fig_antenna_energy.png'}" in out
    assert out[-2] == f"runs:   mlflow ui --backend-store-uri {uri} --port 5000"
    assert out[-1] == (f"        then open http://127.0.0.1:5000/#/experiments/{experiment_id}/runs"
                       f"?workflowType=machine_learning")


def test_a_figure_that_cannot_be_drawn_is_a_warning_not_a_failure(tmp_path, monkeypatch, capsys):
    results = tmp_path / "results"
    table = results / "fig_antenna.csv"
    results.mkdir()
    table.write_text("not,a\nresults,table\n")
    report = _report(results)
    report.exported = {table: 1}
    import reports.build

    monkeypatch.setattr(reports.build, "draw_figures", lambda *a, **k: 1 / 0)
    sweeps_run.where_things_are(report, f"sqlite:///{tmp_path / 'none.sqlite'}", "uavdc")
    captured = capsys.readouterr()
    assert "warning: the figures were not drawn: ZeroDivisionError" in captured.err
    assert f"table:  {table}" in captured.out and "figure:" not in captured.out


@pytest.mark.parametrize("uri, expected", [
    ("http://10.0.0.5:5000", ["runs:   open http://10.0.0.5:5000/#/experiments/7/runs?workflowType=machine_learning"]),
    ("sqlite:////data/my store/mlflow.db",
     ["runs:   mlflow ui --backend-store-uri 'sqlite:////data/my store/mlflow.db' --port 5000",
      "        then open http://127.0.0.1:5000/#/experiments/7/runs?workflowType=machine_learning"]),
])
def test_ui_lines_name_the_training_runs_view(monkeypatch, uri, expected):
    monkeypatch.setattr(sweeps_run, "_experiment_id", lambda uri, experiment: "7")
    assert sweeps_run.ui_lines(uri, "uavdc") == expected


def test_runs_view_url_is_the_model_training_runs_page():
    # MLflow 3.18's UI opens an experiment on the GenAI page unless the URL asks for the
    # machine-learning workflow (tests/test_ui_browser_slow.py loads it in a browser)
    assert tracking.RUNS_VIEW_QUERY == "workflowType=machine_learning"
    assert tracking.runs_view_url("http://127.0.0.1:5000/", "12") == \
        "http://127.0.0.1:5000/#/experiments/12/runs?workflowType=machine_learning"


def test_sweep_output_is_printed_to_the_given_stream(tmp_path, monkeypatch):
    monkeypatch.setattr(sweeps_run, "_experiment_id", lambda uri, experiment: None)
    out = io.StringIO()
    sweeps_run.where_things_are(_report(tmp_path), "sqlite:///x.db", "uavdc", out=out)
    assert out.getvalue() == "runs:   experiment 'uavdc' in sqlite:///x.db\n"

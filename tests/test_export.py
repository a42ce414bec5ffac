"""Results tables per preset and exports that fail loudly.

A sweep on one preset writes ``results/<preset>/`` and never touches another preset's tables
(the committed paper tables in ``results/paper/`` above all); a results folder that cannot be
written stops the sweep before any job starts (exit 2), and an export that fails after the
runs exits 1 with the runs kept in the store, so the same command again only exports.
Sweeps use ``sweep_runners:fake_run`` (no training) and a SQLite store under ``tmp_path``.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest
import yaml

from sweeps import export as sweeps_export
from sweeps import run as sweeps_run
from sweeps.export import check_results_dir, default_results_dir
from sweeps.export import main as export_main
from sweeps.jobs import expand_jobs

ROOT = Path(__file__).resolve().parents[1]
FAKE = "sweep_runners:fake_run"


def db_uri(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'db.sqlite'}"


def finished_runs(uri: str) -> int:
    from mlflow import MlflowClient

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("uavdc")
    return 0 if exp is None else len(client.search_runs([exp.experiment_id],
                                                        "attributes.status = 'FINISHED'"))


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def project_copy(tmp_path, monkeypatch):
    """A project root under tmp_path holding a copy of the committed paper tables and report;
    the default results folder resolves there."""
    root = tmp_path / "project"
    shutil.copytree(ROOT / "results" / "paper", root / "results" / "paper")
    (root / "reports").mkdir(parents=True)
    shutil.copy(ROOT / "reports" / "REPORT.md", root / "reports" / "REPORT.md")
    monkeypatch.setattr(sweeps_export, "project_root", lambda: root)
    return root


# -- layout ----------------------------------------------------------------------------------

def test_default_results_folder_is_per_preset(project_copy):
    assert default_results_dir("quick") == project_copy / "results" / "quick"
    assert default_results_dir("quick-1a2b3c4d") == project_copy / "results" / "quick-1a2b3c4d"
    for bad in ("", "..", "a/b"):
        with pytest.raises(ValueError, match="preset="):
            default_results_dir(bad)


@pytest.mark.parametrize("smoke_all", [False, pytest.param(True, marks=pytest.mark.slow)],
                         ids=["quick", "quick+smoke_all"])
def test_quick_and_smoke_sweeps_leave_the_paper_tables_and_report_byte_identical(project_copy, tmp_path, capsys,
                                                                                 smoke_all):
    """The README's first command (fig_antenna on quick; one seed here, fake runner) and, in
    the slow tier, the smoke `all` sweep, with the default results folder."""
    before = snapshot(project_copy)
    assert before, "no committed paper tables to protect"
    base = ["--tracking-uri", db_uri(tmp_path), "--runner", FAKE, "--no-progress"]
    assert sweeps_run.main(["fig_antenna", "--preset", "quick", "--seeds", "1", *base]) == 0
    if smoke_all:
        assert sweeps_run.main(["all", "--preset", "smoke", "--seeds", "1", *base]) == 0
    after = snapshot(project_copy)
    assert {k: v for k, v in after.items() if k.startswith(("results/paper/", "reports/"))} == before
    quick = pd.read_csv(project_copy / "results" / "quick" / "fig_antenna.csv")
    assert set(quick["preset"]) == {"quick"}
    assert len(quick) == 5 * 8  # 5 M values x 8 algorithms (with alo_plus)
    if smoke_all:
        smoke = pd.read_csv(project_copy / "results" / "smoke" / "fig_antenna.csv")
        assert set(smoke["preset"]) == {"smoke"} and len(smoke) < len(quick)
    assert not any((project_copy / "results").glob("*.csv")), "a table outside a preset folder"
    # the exporter's default is the preset's folder too
    assert export_main(["fig_antenna", "--preset", "quick", "--tracking-uri", db_uri(tmp_path)]) == 0
    assert str(project_copy / "results" / "quick" / "fig_antenna.csv") in capsys.readouterr().out
    assert snapshot(project_copy / "results" / "paper") == {
        k[len("results/paper/"):]: v for k, v in before.items() if k.startswith("results/paper/")}


def test_committed_layout_gitignore_and_dvc_paths():
    tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "results"], capture_output=True,
                             text=True, check=True).stdout.split()
    # committed: the paper preset, the tuning studies and the trainer-drift check; every other
    # preset's tables are one command's output and ignored
    tables = [p for p in tracked if p.endswith(".csv")
              and not p.startswith(("results/tuning/", "results/trainer_drift/"))]
    assert tables and all(p.startswith("results/paper/") for p in tables), tables
    ignored = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "results/quick/fig_antenna.csv",
                              "results/smoke/fig_jain.csv", "results/quick-1a2b3c4d/fig_jain.csv"],
                             capture_output=True, text=True).stdout.split()
    assert len(ignored) == 3
    kept = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "results/paper/fig_jain.csv",
                           "results/tuning/base/fig_training.csv"], capture_output=True, text=True)
    assert kept.returncode == 1 and not kept.stdout  # neither is ignored

    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    paths = []
    for name, stage in stages.items():
        for entry in [*stage.get("outs", []), *stage.get("deps", [])]:
            path = entry if isinstance(entry, str) else next(iter(entry))
            if path.startswith("results") and path != "results/tuning":
                paths.append(path)
        if "sweeps.run" in stage["cmd"]:
            assert "--results-dir results/${preset}" in stage["cmd"], name
    assert paths and all(p.startswith("results/${preset}/") for p in paths), paths
    assert "--results results/${preset}" in stages["report"]["cmd"]
    assert "results/tuning" in stages["report"]["deps"]  # the report lists the tuning studies


# -- failures --------------------------------------------------------------------------------

def test_results_dir_that_is_a_file_fails_before_any_job(tmp_path, capsys):
    blocker = tmp_path / "results.csv"
    blocker.write_text("not a folder")
    for target, needle in ((blocker, "is a file"), (blocker / "sub", "has a file on its way")):
        rc = sweeps_run.main(["fig_antenna", "--preset", "smoke", "--algorithms", "greedy", "--runner", FAKE,
                              "--tracking-uri", db_uri(tmp_path), "--results-dir", str(target),
                              "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 2 and "--results-dir" in err and str(target) in err and needle in err
    assert finished_runs(db_uri(tmp_path)) == 0  # nothing ran
    assert blocker.read_text() == "not a folder"


def test_export_cli_refuses_a_file_as_results_dir(tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    rc = None
    with pytest.raises(SystemExit) as exit_info:
        rc = export_main(["fig_antenna", "--preset", "smoke", "--tracking-uri", db_uri(tmp_path),
                          "--results-dir", str(blocker)])
    assert rc is None and exit_info.value.code == 2
    assert f"--results-dir={blocker}: is a file" in capsys.readouterr().err


def test_check_results_dir_creates_and_probes(tmp_path):
    target = tmp_path / "a" / "b"
    assert check_results_dir(target) == target and target.is_dir()
    assert list(target.iterdir()) == []  # the probe file is gone


def test_failed_export_exits_1_keeps_the_runs_and_a_rerun_only_exports(tmp_path, monkeypatch, capsys):
    argv = ["fig_jain", "--preset", "smoke", "--algorithms", "greedy,random", "--runner", FAKE,
            "--tracking-uri", db_uri(tmp_path), "--results-dir", str(tmp_path / "results"), "--no-progress"]
    real_to_csv = pd.DataFrame.to_csv

    def disk_full(self, path, *args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pd.DataFrame, "to_csv", disk_full)
    assert sweeps_run.main(argv) == 1
    captured = capsys.readouterr()
    assert "export to" in captured.err and "No space left on device" in captured.err
    assert "only exports" in captured.err
    jobs = len(expand_jobs(["fig_jain"], "smoke", algorithms=["greedy", "random"]))
    assert finished_runs(db_uri(tmp_path)) == jobs  # all kept
    assert not (tmp_path / "results" / "fig_jain.csv").exists()
    assert not list((tmp_path / "results").glob("*.tmp"))

    monkeypatch.setattr(pd.DataFrame, "to_csv", real_to_csv)
    assert sweeps_run.main(argv) == 0
    out = capsys.readouterr().out
    assert f"0 finished, 0 failed, {jobs} skipped" in out  # nothing re-ran
    assert len(pd.read_csv(tmp_path / "results" / "fig_jain.csv")) == jobs


def test_export_cli_exits_1_when_a_table_cannot_be_written(tmp_path, monkeypatch, capsys):
    assert sweeps_run.main(["fig_jain", "--preset", "smoke", "--algorithms", "greedy", "--runner", FAKE,
                            "--tracking-uri", db_uri(tmp_path), "--results-dir", str(tmp_path / "r"),
                            "--no-progress"]) == 0
    monkeypatch.setattr(pd.DataFrame, "to_csv",
                        lambda self, path, *a, **k: (_ for _ in ()).throw(PermissionError(13, "Permission denied")))
    assert export_main(["fig_jain", "--preset", "smoke", "--tracking-uri", db_uri(tmp_path),
                        "--results-dir", str(tmp_path / "r2")]) == 1
    assert "export failed" in capsys.readouterr().err


def recorded_again(uri: str, *, key=lambda run: run.data.tags["run_key"], without: tuple[str, ...] = ()) -> set[str]:
    """Replace every FINISHED run of the store by a copy with its ``run_key`` tag ``key(run)``
    and without the params ``without`` (as code of another time recorded it; metrics and other
    tags copied, the original deleted); returns the copies' run ids."""
    from mlflow import MlflowClient
    from mlflow.entities import Metric, Param, RunTag

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("uavdc")
    copies = set()
    for run in client.search_runs([exp.experiment_id], "attributes.status = 'FINISHED'"):
        tags = {k: v for k, v in run.data.tags.items() if not k.startswith("mlflow.")}
        copy = client.create_run(exp.experiment_id, start_time=run.info.start_time).info.run_id
        client.log_batch(copy, metrics=[Metric(k, v, 0, 0) for k, v in run.data.metrics.items()],
                         params=[Param(k, v) for k, v in run.data.params.items() if k not in without],
                         tags=[RunTag(k, v) for k, v in {**tags, "run_key": key(run)}.items()])
        client.set_terminated(copy, "FINISHED", end_time=run.info.end_time)
        client.delete_run(run.info.run_id)
        copies.add(copy)
    return copies


def test_runs_recorded_before_a_neutral_field_existed_are_todays_runs(tmp_path, capsys):
    """A run that lacks the params of fields at their neutral value (recorded before those
    fields existed) has today's key: the sweep skips its job, with no adoption, and the export
    takes it."""
    results = tmp_path / "results"
    argv = ["fig_jain", "--preset", "smoke", "--algorithms", "greedy", "--seeds", "1", "--runner", FAKE,
            "--tracking-uri", db_uri(tmp_path), "--results-dir", str(results), "--no-progress"]
    assert sweeps_run.main(argv) == 0
    copies = recorded_again(db_uri(tmp_path), without=("agent.demo_loss_weight", "agent.demo_margin"))
    (results / "fig_jain.csv").unlink()
    capsys.readouterr()
    assert sweeps_run.main(argv) == 0
    captured = capsys.readouterr()
    assert f"0 finished, 0 failed, {len(copies)} skipped" in captured.out and "warning" not in captured.err
    assert set(pd.read_csv(results / "fig_jain.csv").run_id) == copies


def test_runs_keyed_under_another_rule_are_run_again_and_never_exported(tmp_path, capsys):
    """A run whose ``run_key`` is not today's key of the configuration it records (keyed under
    another rule) matches no job: a sweep on such a store runs the jobs again, without an error,
    and both exports (the sweep's and the CLI's) write today's runs alone and say how many they
    left out."""
    results = tmp_path / "results"
    argv = ["fig_jain", "--preset", "smoke", "--algorithms", "greedy", "--seeds", "1", "--runner", FAKE,
            "--tracking-uri", db_uri(tmp_path), "--results-dir", str(results), "--no-progress"]
    assert sweeps_run.main(argv) == 0
    jobs = len(expand_jobs(["fig_jain"], "smoke", algorithms=["greedy"], seeds=1))
    recorded_again(db_uri(tmp_path), key=lambda run: "other-rule-" + run.data.tags["run_key"])
    capsys.readouterr()
    assert sweeps_run.main(argv) == 0
    captured = capsys.readouterr()
    assert f"{jobs} finished, 0 failed, 0 skipped" in captured.out     # run again, not resumed
    warning = f"{jobs} FINISHED run(s) left out whose run_key is not today's key of their recorded configuration"
    assert warning in captured.err
    assert finished_runs(db_uri(tmp_path)) == 2 * jobs
    table = pd.read_csv(results / "fig_jain.csv")
    assert len(table) == jobs and not table["run_key"].str.startswith("other-rule-").any()
    assert export_main(["fig_jain", "--preset", "smoke", "--tracking-uri", db_uri(tmp_path),
                        "--results-dir", str(tmp_path / "again")]) == 0
    assert warning in capsys.readouterr().err
    assert pd.read_csv(tmp_path / "again" / "fig_jain.csv")["run_key"].tolist() == table["run_key"].tolist()

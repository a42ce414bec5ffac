"""Two live sweeps on one tracking store (``pytest -m slow``): the identical command started
twice at once, as two processes, on one fresh SQLite file and on one local ``mlflow server``.
Without a guard this gave two FINISHED runs per run_key (96 for the 48 jobs of ``all --preset
smoke``); with the sweep lock (sweeps/lock.py) exactly one: the sweep that finds the experiment
held says who holds it and, with ``--wait``, waits and then finds every job finished."""

from __future__ import annotations

import collections
import subprocess
import sys

import pytest
from test_sweeps import ROOT, all_runs, finished_per_key, subprocess_env
from test_sweeps_slow import mlflow_server  # noqa: F401 - the fixture

from sweeps.jobs import expand_jobs
from sweeps.tracking import Tracker

pytestmark = pytest.mark.slow


def two_sweeps_at_once(tmp_path, uri: str, argv: list[str]) -> list[str]:
    """Start the same sweep twice at the same moment; return both outputs once both ended."""
    procs = []
    for name in ("a", "b"):
        cmd = [sys.executable, "-m", "sweeps.run", *argv, "--tracking-uri", uri,
               "--results-dir", str(tmp_path / f"results_{name}"), "--no-progress", "--wait"]
        procs.append(subprocess.Popen(cmd, cwd=ROOT, env=subprocess_env(), stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True))
    outputs = []
    for proc in procs:
        output, _ = proc.communicate(timeout=600)
        assert proc.returncode == 0, output
        outputs.append(output)
    return outputs


def check_one_finished_run_per_job(uri: str, jobs, outputs: list[str]) -> None:
    runs = all_runs(uri)
    assert finished_per_key(runs) == collections.Counter(j.run_key for j in jobs)
    assert not [r for r in runs if r.info.status == "RUNNING"]
    finished = [int(line.split()[0]) for o in outputs for line in o.splitlines()
                if " finished, " in line and " failed, " in line]
    assert sum(finished) == len(jobs), outputs  # every job ran once, in one of the two sweeps
    # one sweep ran every job; the other waited for it and found them all finished
    assert sorted(finished) == [0, len(jobs)], outputs
    assert any("store busy: " in o and "; waiting (--wait)" in o for o in outputs), outputs


def test_two_smoke_sweeps_at_once_on_one_sqlite_file(tmp_path):
    uri = f"sqlite:///{tmp_path / 'db.sqlite'}"
    outputs = two_sweeps_at_once(tmp_path, uri, ["all", "--preset", "smoke"])
    check_one_finished_run_per_job(uri, expand_jobs(["all"], "smoke"), outputs)


def test_two_sweeps_at_once_on_one_mlflow_server(tmp_path, mlflow_server):  # noqa: F811
    argv = ["fig_antenna", "fig_jain", "--preset", "smoke", "--algorithms", "random,greedy,fbs",
            "--seeds", "2", "--runner", "sweep_runners:slow_real_run"]
    outputs = two_sweeps_at_once(tmp_path, mlflow_server, argv)
    jobs = expand_jobs(["fig_antenna", "fig_jain"], "smoke", algorithms=["random", "greedy", "fbs"], seeds=2)
    check_one_finished_run_per_job(mlflow_server, jobs, outputs)


def test_resume_is_right_with_more_than_one_search_page_of_runs(tmp_path):
    # 50,001 FINISHED runs of other jobs, newer than the sweep's own, fill MLflow's largest
    # search page (50,000) ahead of them: the sweep's own runs are on the second page, and a
    # rerun must still find every one and run nothing.
    import sqlite3
    import uuid

    from sweeps.tracking import SEARCH_PAGE

    argv = ["fig_jain", "--preset", "smoke", "--algorithms", "random,greedy", "--seeds", "1",
            "--runner", "sweep_runners:fake_run"]
    uri = f"sqlite:///{tmp_path / 'db.sqlite'}"
    base = [sys.executable, "-m", "sweeps.run", *argv, "--tracking-uri", uri,
            "--results-dir", str(tmp_path / "results"), "--no-progress"]
    first = subprocess.run(base, cwd=ROOT, env=subprocess_env(), capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stdout + first.stderr
    jobs = expand_jobs(["fig_jain"], "smoke", algorithms=["random", "greedy"], seeds=1)
    with sqlite3.connect(tmp_path / "db.sqlite") as con:
        (template, latest), = con.execute("SELECT run_uuid, MAX(start_time) FROM runs")
        fillers = [uuid.uuid4().hex for _ in range(SEARCH_PAGE + 1)]
        con.executemany(
            "INSERT INTO runs SELECT ?, name, source_type, source_name, entry_point_name, user_id, "
            "status, ?, ?, source_version, lifecycle_stage, artifact_uri, experiment_id, deleted_time "
            "FROM runs WHERE run_uuid = ?",
            [(f, latest + 1000 + i, latest + 2000 + i, template) for i, f in enumerate(fillers)])
        con.executemany("INSERT INTO tags (key, value, run_uuid) VALUES ('run_key', ?, ?)",
                        [(f"filler-{i}", f) for i, f in enumerate(fillers)])
    again = subprocess.run(base, cwd=ROOT, env=subprocess_env(), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"0 finished, 0 failed, {len(jobs)} skipped" in again.stdout, again.stdout
    # every page was read: the fillers (keyed under no rule, so standing for no job) are all
    # seen and left out, and each of the sweep's own runs is found once
    left_out: list = []
    finished = Tracker(uri).finished_runs(left_out=left_out)
    assert len(left_out) == SEARCH_PAGE + 1
    assert len(finished) == len(jobs)
    assert all(len(finished[j.run_key]) == 1 for j in jobs)

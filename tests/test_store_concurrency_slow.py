"""Two live sweeps on one tracking store (``pytest -m slow``): the identical command started
twice at once, as two processes, on one fresh SQLite file and on one local ``mlflow server``.
Before leases this gave two FINISHED runs per run_key (96 for the 48 jobs of ``all --preset
smoke``); now exactly one, and the second sweep says the others ran elsewhere."""

from __future__ import annotations

import collections
import subprocess
import sys

import pytest
from test_sweeps import ROOT, all_runs, finished_per_key, subprocess_env
from test_sweeps_slow import mlflow_server  # noqa: F401 - the fixture

from sweeps.jobs import expand_jobs

pytestmark = pytest.mark.slow


def two_sweeps_at_once(tmp_path, uri: str, argv: list[str]) -> list[str]:
    """Start the same sweep twice at the same moment; return both outputs once both ended."""
    procs = []
    for name in ("a", "b"):
        cmd = [sys.executable, "-m", "sweeps.run", *argv, "--tracking-uri", uri,
               "--results-dir", str(tmp_path / f"results_{name}"), "--no-progress"]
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
    if min(finished) < len(jobs):  # the sweep that yielded says where the jobs went
        assert any("running in another sweep" in o for o in outputs), outputs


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

"""Slow tests of the sweep engine (``pytest -m slow``): a real ``mlflow server``, the smoke
preset with the paper's learning algorithms, repeated SIGKILLs at every phase of a sweep,
reproducibility across worker counts and backends, and the benchmark script."""

from __future__ import annotations

import collections
import json
import os
import signal
import subprocess
import sys
import time
import urllib.request

import pandas as pd
import pytest
from test_sweeps import ROOT, all_runs, cli, db_uri, finished_per_key, free_port, kill_and_resume, subprocess_env

from sweeps.jobs import expand_jobs

pytestmark = pytest.mark.slow
PAPER = ["rla", "alo", "ddqn_alo", "fbs"]


def metrics_by_key(uri: str) -> dict[str, dict]:
    from mlflow import MlflowClient

    client = MlflowClient(uri)
    out = {}
    for run in all_runs(uri):
        if run.info.status != "FINISHED":
            continue
        history = sorted(client.get_metric_history(run.info.run_id, "train/reward"), key=lambda m: m.step)
        out[run.data.tags["run_key"]] = (
            {k: v for k, v in run.data.metrics.items() if not k.endswith("_seconds")},
            [m.value for m in history])
    return out


@pytest.fixture
def mlflow_server(tmp_path):
    """``mlflow server`` on 127.0.0.1:<free port>, SQLite backend and proxied artifacts under
    ``tmp_path``; stopped (its whole process group) after the test."""
    port = free_port()
    log = open(tmp_path / "server.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
         "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
         "--artifacts-destination", str(tmp_path / "server_artifacts")],
        cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
        env={**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"})
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 180
        while True:
            assert proc.poll() is None, (tmp_path / "server.log").read_text()
            try:
                with urllib.request.urlopen(url + "/health", timeout=2) as response:
                    if response.status == 200:
                        break
            except OSError:
                pass
            assert time.monotonic() < deadline, "mlflow server did not answer within 180 s"
            time.sleep(0.5)
        yield url
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=15)
        except ProcessLookupError:
            pass
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=15)
        log.close()


def test_mlflow_server_receives_a_sweep(mlflow_server, tmp_path):
    argv = ["fig_antenna", "fig_trajectory", "--preset", "smoke", "--algorithms", "random,greedy,fbs",
            "--seeds", "2", "--tracking-uri", mlflow_server, "--results-dir", str(tmp_path / "results"),
            "--no-progress"]
    from sweeps import run as sweeps_run

    assert sweeps_run.main(argv) == 0
    jobs = expand_jobs(["fig_antenna", "fig_trajectory"], "smoke", algorithms=["random", "greedy", "fbs"])
    runs = all_runs(mlflow_server)
    assert finished_per_key(runs) == collections.Counter(j.run_key for j in jobs)
    assert len(runs) == len(jobs)
    # artifacts went through the server: the trajectory export downloads them back
    path = pd.read_csv(tmp_path / "results" / "fig_trajectory_path.csv")
    assert len(path) == 3 * 2 * 11  # algorithms x seeds x (N + 1) points of the smoke preset
    assert any((tmp_path / "server_artifacts").rglob("run.json"))
    # resume over HTTP: nothing is added
    assert sweeps_run.main(argv) == 0
    assert len(all_runs(mlflow_server)) == len(jobs)


def test_full_smoke_sweep_with_the_paper_algorithms(tmp_path):
    assert cli(tmp_path, "all", "--preset", "smoke") == 0
    jobs = expand_jobs(["all"], "smoke")
    runs = all_runs(db_uri(tmp_path))
    assert len(runs) == len(jobs) == 64  # 4 algorithms + alo_plus + 3 references, 2 seeds, 4 points
    assert finished_per_key(runs) == collections.Counter(j.run_key for j in jobs)
    history = pd.read_csv(tmp_path / "results" / "fig_training_history.csv")
    assert set(history.algorithm) == {*PAPER, "alo_plus"} and len(history) == 5 * 2 * 3
    traj = pd.read_csv(tmp_path / "results" / "fig_trajectory.csv")
    assert set(traj.algorithm) == {"rla"} and len(traj) == 2
    assert cli(tmp_path, "all", "--preset", "smoke") == 0
    assert len(all_runs(db_uri(tmp_path))) == 64


def test_paper_algorithms_identical_under_one_and_two_workers_dask_and_in_process(tmp_path):
    from distributed import LocalCluster

    from uavdc.training import run

    argv = ("fig_training", "--preset", "smoke", "--seeds", "2")
    assert cli(tmp_path, *argv, "--workers", "1", db="one.sqlite") == 0
    assert cli(tmp_path, *argv, "--workers", "2", db="two.sqlite") == 0
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        assert cli(tmp_path, *argv, "--backend", "dask", "--scheduler", cluster.scheduler_address,
                   db="dask.sqlite") == 0
    one, two, dask = (metrics_by_key(db_uri(tmp_path, n)) for n in ("one.sqlite", "two.sqlite", "dask.sqlite"))
    assert len(one) == 16  # 4 paper algorithms + alo_plus + 3 references, 2 seeds
    assert one == two == dask
    # the harness does not change the numbers: a direct call gives the same evaluation
    job = expand_jobs(["fig_training"], "smoke", algorithms=["alo"], seeds=1)[0]
    direct = run(job.algorithm, job.scenario, job.agent, job.seed)
    assert one[job.run_key][0]["sdc"] == pytest.approx(direct["eval"]["sdc"], rel=1e-12)


def test_sigkill_at_every_phase_resumes_to_exactly_one_finished_run_per_job(tmp_path):
    """Kills: during start-up (store creation, pool start), then after 1, 6 and 14 finished
    runs (mostly inside the logging of a run), with the paper's learning algorithms."""
    argv = ["all", "--preset", "smoke", "--seeds", "2", "--workers", "2",
            "--runner", "sweep_runners:slow_real_run"]
    keys = {j.run_key for j in expand_jobs(["all"], "smoke", seeds=2)}
    db = tmp_path / "db.sqlite"
    cmd = [sys.executable, "-m", "sweeps.run", *argv, "--tracking-uri", f"sqlite:///{db}",
           "--results-dir", str(tmp_path / "results"), "--no-progress"]
    for delay in (0.5, 1.5, 2.5):  # before, during and after the store is created
        proc = subprocess.Popen(cmd, cwd=ROOT, env=subprocess_env(), stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, start_new_session=True)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    kill_and_resume(tmp_path, argv, keys, kill_after=[1, 6, 14])


def test_benchmark_script_runs_and_writes_json(tmp_path):
    out = tmp_path / "bench.json"
    done = subprocess.run([sys.executable, "-m", "benchmarks.sweeps_bench", "fig_jain", "--algorithms",
                           "random,greedy", "--seeds", "2", "--out", str(out)], cwd=ROOT, env=subprocess_env(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    data = json.loads(out.read_text())
    assert "ratio_1_over_2_workers" in data
    assert {(m["runner"], m["workers"]) for m in data["measurements"]} == {
        ("uavdc.training:run", 1), ("uavdc.training:run", 2),
        ("harness_only", 1), ("harness_only", 2)}
    assert all(m["finished"] == m["jobs"] for m in data["measurements"])
    # K in (10, 20) x 2 seeds x (random, greedy); the harness-only list keeps random alone
    assert sorted(m["jobs"] for m in data["measurements"]) == [4, 4, 8, 8]

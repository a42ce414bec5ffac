"""The tracking store's reliability: one sweep at a time per experiment (the sweep lock), runs
created when their jobs start, behavioural fingerprints and stale runs, clear errors for
unusable stores, and what the MLflow UI shows.

Sweeps record to SQLite files under ``tmp_path`` with the stand-in runners of
``tests/sweep_runners.py`` (microseconds a job); the fingerprint cache is a fresh directory per
test (``UAVDC_FINGERPRINT_CACHE``), so every test computes its fingerprints itself. Two live
processes on one store are in ``test_store_concurrency_slow.py``.
"""

from __future__ import annotations

import collections
import contextlib
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import pytest
from test_sweeps import ROOT, all_runs, cli, db_uri, finished_per_key, subprocess_env

import sweeps.run as sweeps_run
from sweeps import fingerprint as fp
from sweeps import lock
from sweeps.jobs import expand_jobs
from sweeps.tracking import Tracker, describe_error

FAKE = ("--runner", "sweep_runners:fake_run")
ONE_FIGURE = ("fig_jain", "--preset", "smoke", "--algorithms", "random,fbs", "--seeds", "1")


@pytest.fixture(autouse=True)
def fresh_fingerprint_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("UAVDC_FINGERPRINT_CACHE", str(tmp_path / "fingerprint-cache"))
    fp._PROCESS_CACHE.clear()
    yield
    fp._PROCESS_CACHE.clear()


def jobs_of():
    """The jobs of ONE_FIGURE."""
    return expand_jobs(["fig_jain"], "smoke", algorithms=["random", "fbs"], seeds=1)


def dead_sweeps_running_run(uri: str, job) -> str:
    """A RUNNING run of ``job`` as a sweep that was killed mid-job leaves it."""
    tracker = Tracker(uri)
    return tracker.client.create_run(tracker.experiment_id, start_time=int(time.time() * 1000), tags={
        "run_key": job.run_key, "sweeps.parent_host": "another-host", "sweeps.parent_pid": "1"}).info.run_id


@contextlib.contextmanager
def held_by_another_sweep(uri: str):
    """The experiment's sweep lock, held by this test as another sweep would hold it."""
    with lock.sweep_lock(Tracker(uri), "the-other-sweep"):
        yield


# -- 1. one sweep at a time per experiment (sweeps/lock.py) -----------------------------------

def test_a_second_sweep_on_a_held_experiment_exits_2_naming_the_holder(tmp_path, capsys):
    uri = db_uri(tmp_path)
    with held_by_another_sweep(uri):
        assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    err = capsys.readouterr().err
    assert "store busy: experiment 'uavdc' in " in err
    assert f"held by sweep {os.getpid()} on {socket.gethostname()} since " in err
    assert "that process is running" in err
    assert all_runs(uri) == []                     # nothing was read, run or written
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0  # free again once the holder ended


def test_wait_queues_behind_the_holder_then_resumes(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(lock, "WAIT_POLL_SECONDS", 0.05)
    uri = db_uri(tmp_path)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    held, free = threading.Event(), threading.Event()

    def holder():
        with held_by_another_sweep(uri):
            held.set()
            free.wait(10)

    thread = threading.Thread(target=holder)
    thread.start()
    held.wait(10)
    threading.Timer(0.5, free.set).start()
    assert cli(tmp_path, *ONE_FIGURE, *FAKE, "--wait") == 0
    thread.join()
    captured = capsys.readouterr()
    assert "store busy: " in captured.err and "; waiting (--wait)" in captured.err
    assert f"0 finished, 0 failed, {len(jobs_of())} skipped" in captured.out
    assert finished_per_key(all_runs(uri)) == collections.Counter(j.run_key for j in jobs_of())


def test_the_os_frees_an_sqlite_lock_whose_sweep_was_killed(tmp_path):
    uri = db_uri(tmp_path)
    Tracker(uri)  # the store exists before the holder starts
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time\nfrom sweeps.lock import sweep_lock\n"
         "from sweeps.tracking import Tracker\nwith sweep_lock(Tracker(sys.argv[1]), 'x'):\n"
         "    print('held', flush=True); time.sleep(600)", uri],
        cwd=ROOT, env=subprocess_env(), stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(lock.StoreBusy):
            with lock.sweep_lock(Tracker(uri), "me"):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait(10)
    with lock.sweep_lock(Tracker(uri), "me"):  # no timeout, no clean-up by hand
        pass


def store_lock_on(monkeypatch):
    """Use the lock of server and database stores (a registered model) on the test's SQLite
    file: MLflow's SQLite store has the model registry too, with the same unique constraint."""
    monkeypatch.setattr(Tracker, "sqlite_path", property(lambda self: None))


def test_the_store_lock_admits_one_sweep_and_is_deleted_when_it_ends(tmp_path, monkeypatch):
    store_lock_on(monkeypatch)
    uri = db_uri(tmp_path)
    tracker = Tracker(uri)
    name = lock.MODEL_PREFIX + tracker.experiment_id
    with lock.sweep_lock(tracker, "first"):
        model = tracker.client.get_registered_model(name)
        assert model.tags["sweep"] == "first" and model.tags["pid"] == str(os.getpid())
        with pytest.raises(lock.StoreBusy, match="held by sweep .* if that sweep is dead, run again with --break-lock"):
            with lock.sweep_lock(Tracker(uri), "second"):
                pass
    assert not tracker.client.search_registered_models(f"name = '{name}'")
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0


def test_a_store_lock_left_by_a_dead_sweep_is_named_and_broken_only_when_asked(tmp_path, monkeypatch, capsys):
    store_lock_on(monkeypatch)
    uri = db_uri(tmp_path)
    tracker = Tracker(uri)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True).stdout.strip()
    tracker.client.create_registered_model(lock.MODEL_PREFIX + tracker.experiment_id, tags={
        **lock.holder_record("killed-sweep"), "pid": dead})
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    err = capsys.readouterr().err
    assert "that process no longer exists; if that sweep is dead, run again with --break-lock" in err
    assert cli(tmp_path, *ONE_FIGURE, *FAKE, "--break-lock") == 0
    assert finished_per_key(all_runs(uri)) == collections.Counter(j.run_key for j in jobs_of())


def test_a_file_store_is_refused_before_anything_runs(tmp_path, capsys):
    argv = [*ONE_FIGURE, *FAKE, "--tracking-uri", (tmp_path / "mlruns").as_uri(),
            "--results-dir", str(tmp_path / "results"), "--no-progress"]
    assert sweeps_run.main(argv) == 2
    assert "MLflow's file store is not supported" in capsys.readouterr().err
    assert not (tmp_path / "mlruns").exists()


def test_runs_a_dead_sweep_left_running_are_marked_killed_and_their_jobs_run(tmp_path, capsys):
    uri = db_uri(tmp_path)
    left = dead_sweeps_running_run(uri, jobs_of()[0])
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    assert "1 RUNNING run(s) of dead sweeps marked KILLED" in capsys.readouterr().out
    runs = {r.info.run_id: r for r in all_runs(uri)}
    assert runs[left].info.status == "KILLED" and "dead sweep" in runs[left].data.tags["sweeps.killed"]
    assert finished_per_key(runs.values()) == collections.Counter(j.run_key for j in jobs_of())


def test_a_run_is_created_when_its_job_starts_and_lasts_as_long_as_it(tmp_path):
    # one worker, two jobs of 30 "episodes" of 0.05 s one after the other: each run starts when
    # its job starts (the first job's run ends before the second's begins) and its MLflow
    # duration is the job's time. A run created when the sweep began would last both jobs.
    argv = ["fig_jain", "--preset", "smoke", "--algorithms", "fbs", "--seeds", "2", "--workers", "1",
            "--stack-size", "1", "--set", "agent.episodes=30", "--runner", "sweep_runners:episodic_run"]
    assert sweeps_run.main([*argv, "--tracking-uri", db_uri(tmp_path), "--results-dir",
                            str(tmp_path / "results"), "--no-progress"]) == 0
    runs = sorted(all_runs(db_uri(tmp_path)), key=lambda r: r.info.start_time)
    assert [r.info.status for r in runs] == ["FINISHED"] * len(runs) and len(runs) == 2 * 2
    for run in runs:
        duration = (run.info.end_time - run.info.start_time) / 1000
        assert abs(duration - run.data.metrics["compute_seconds"]) < 1.5, duration
    for first, second in zip(runs, runs[1:]):
        assert second.info.start_time >= first.info.end_time - 1000


def test_sub_second_runs_start_before_they_end_and_last_their_compute_time(tmp_path, monkeypatch):
    """The heuristic references of the real runner take well under a second: each run's MLflow
    start is its job's start and its end the job's end, so no run ends before it starts (a run
    created when the sweep noticed the job, after it ended, would) and the UI's Duration is the
    job's compute time. Logging is slowed down, as big runs slow it, so the sweep notices most
    jobs only after they ended."""
    log_outcome = Tracker.log_outcome

    def slow_log(self, *args, **kwargs):
        time.sleep(0.3)
        return log_outcome(self, *args, **kwargs)

    monkeypatch.setattr(Tracker, "log_outcome", slow_log)
    argv = ["fig_jain", "--preset", "smoke", "--algorithms", "random,greedy,greedy_codebook", "--seeds", "2",
            "--workers", "2"]
    assert cli(tmp_path, *argv) == 0
    runs = all_runs(db_uri(tmp_path))
    assert len(runs) == 12 and {r.info.status for r in runs} == {"FINISHED"}
    for run in runs:
        assert run.info.start_time <= run.info.end_time
        compute = run.data.metrics["compute_seconds"]
        assert compute < 1.0 and abs((run.info.end_time - run.info.start_time) / 1000 - compute) < 2.0


def test_an_interrupted_sweep_leaves_no_run_running(tmp_path, monkeypatch):
    real = sweeps_run.run_stacks

    def interrupted(stacks, **kwargs):
        outcomes = real(stacks, **kwargs)
        if kwargs.get("idle") is None:  # the fingerprint probes
            yield from outcomes
            return
        yield next(outcomes)
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:  # the next job has started (its run exists) when the
            kwargs["idle"]()                 # user presses Ctrl-C
            time.sleep(0.1)
        outcomes.close()
        raise KeyboardInterrupt

    monkeypatch.setattr(sweeps_run, "run_stacks", interrupted)
    assert cli(tmp_path, "fig_jain", "--preset", "smoke", "--algorithms", "fbs", "--seeds", "3",
               "--workers", "1", "--stack-size", "1", "--set", "agent.episodes=60",
               "--runner", "sweep_runners:episodic_run") == 130
    runs = all_runs(db_uri(tmp_path))
    status = collections.Counter(r.info.status for r in runs)
    assert status["RUNNING"] == 0 and status["FINISHED"] == 1 and status["KILLED"] >= 1, status
    assert all(r.data.tags["sweeps.killed"] == "the sweep was interrupted"
               for r in runs if r.info.status == "KILLED")


def test_resume_reads_every_page_of_the_finished_runs(tmp_path, monkeypatch, capsys):
    from sweeps import tracking

    assert cli(tmp_path, "fig_jain", "--preset", "smoke", "--algorithms", "random,greedy,fbs", *FAKE) == 0
    jobs = expand_jobs(["fig_jain"], "smoke", algorithms=["random", "greedy", "fbs"])
    capsys.readouterr()
    monkeypatch.setattr(tracking, "SEARCH_PAGE", 3)  # fewer runs a page than the store holds
    assert len(jobs) > 2 * 3
    assert cli(tmp_path, "fig_jain", "--preset", "smoke", "--algorithms", "random,greedy,fbs", *FAKE) == 0
    assert f"0 finished, 0 failed, {len(jobs)} skipped" in capsys.readouterr().out


# -- 2. fingerprints -------------------------------------------------------------------------

def _in_process(probes):
    from sweeps.worker import execute

    for job in probes:
        yield job, execute(job, "uavdc.training:run")


def test_behaviour_change_flips_the_fingerprint_and_the_same_code_does_not(monkeypatch):
    import uavdc.metrics

    def fingerprints():
        fp._PROCESS_CACHE.clear()
        values, _ = fp.compute_fingerprints(["greedy", "random"], "uavdc.training:run", _in_process,
                                            tree_hash=f"test-{time.time_ns()}")
        return values

    before = fingerprints()
    assert fingerprints() == before  # deterministic: the same code gives the same fingerprint
    real = uavdc.metrics.jain_index
    monkeypatch.setattr(uavdc.metrics, "jain_index", lambda per_gn: 0.99 * real(per_gn))
    after = fingerprints()
    assert after["greedy"] != before["greedy"] and after["random"] != before["random"]


def test_fingerprint_ignores_float_noise_below_its_precision():
    result = {"history": {"reward": [1.0, 2.0]}, "eval": {"sdc": 123456789.0}, "timing": {"x": 1}}
    noisy = {"history": {"reward": [1.0 + 1e-12, 2.0]}, "eval": {"sdc": 123456789.0 * (1 + 1e-10)},
             "timing": {"x": 99}}
    changed = {"history": {"reward": [1.001, 2.0]}, "eval": {"sdc": 123456789.0}}
    assert fp.result_fingerprint(result) == fp.result_fingerprint(noisy)
    assert fp.result_fingerprint(result) != fp.result_fingerprint(changed)


def test_source_tree_hash_sees_a_comment_and_the_cache_is_keyed_by_it(tmp_path):
    import shutil

    import uavdc

    copy = tmp_path / "uavdc"
    shutil.copytree(Path(uavdc.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = fp.source_tree_hash("uavdc.training:run", [copy])
    with open(copy / "metrics.py", "a") as handle:
        handle.write("# a comment\n")
    assert fp.source_tree_hash("uavdc.training:run", [copy]) != before
    calls = []

    def counting(probes):
        calls.append([j.algorithm for j in probes])
        yield from _in_process(probes)

    first, _ = fp.compute_fingerprints(["random"], "uavdc.training:run", counting, tree_hash="t1")
    fp._PROCESS_CACHE.clear()  # a new process: the disk cache answers
    again, _ = fp.compute_fingerprints(["random"], "uavdc.training:run", counting, tree_hash="t1")
    assert calls == [["random"]] and again == first


def assert_tagged_with_their_algorithms_fingerprint(runs) -> None:
    by_algorithm = collections.defaultdict(set)
    for run in runs:
        by_algorithm[run.data.tags["algorithm"]].add(run.data.tags[fp.FINGERPRINT_TAG])
    assert set(by_algorithm) == {"random", "fbs"}
    assert all(len(v) == 1 for v in by_algorithm.values())
    assert by_algorithm["random"] != by_algorithm["fbs"]


@pytest.mark.slow  # the default tier checks the same on the first sweep of the next test
def test_every_run_is_tagged_with_its_algorithms_fingerprint(tmp_path):
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    assert_tagged_with_their_algorithms_fingerprint(all_runs(db_uri(tmp_path)))


def test_changed_behaviour_refuses_to_resume_and_the_two_ways_out(tmp_path, capsys):
    uri = db_uri(tmp_path)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    assert_tagged_with_their_algorithms_fingerprint(all_runs(uri))
    first = {r.info.run_id for r in all_runs(uri)}
    capsys.readouterr()
    # a pure refactor: same numbers, so nothing re-runs
    assert cli(tmp_path, *ONE_FIGURE, "--runner", "sweep_runners:fake_run_refactored") == 0
    assert {r.info.run_id for r in all_runs(uri)} == first
    capsys.readouterr()
    # a behaviour change behind the same configuration: refused before anything runs
    changed = ("--runner", "sweep_runners:fake_run_changed")
    assert cli(tmp_path, *ONE_FIGURE, *changed) == 2
    err = capsys.readouterr().err
    assert "4 job(s)" in err and "random (2), fbs (2)" in err and "fig_jain" in err
    assert "--rerun-stale" in err and "--accept-stale" in err
    assert {r.info.run_id for r in all_runs(uri)} == first
    # --accept-stale keeps them: re-tagged, nothing runs
    old = {r.info.run_id: r.data.tags[fp.FINGERPRINT_TAG] for r in all_runs(uri)}
    assert cli(tmp_path, *ONE_FIGURE, *changed, "--accept-stale") == 0
    runs = all_runs(uri)
    assert {r.info.run_id: r.data.tags[fp.ACCEPTED_FROM_TAG] for r in runs} == old
    assert cli(tmp_path, *ONE_FIGURE, *changed) == 0 and len(all_runs(uri)) == 4  # current now
    # the other way round, --rerun-stale runs them again; the old runs stay, the export takes the new
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    assert cli(tmp_path, *ONE_FIGURE, *FAKE, "--rerun-stale") == 0
    runs = all_runs(uri)
    assert finished_per_key(runs) == {j.run_key: 2 for j in jobs_of()}
    table = pd.read_csv(tmp_path / "results" / "fig_jain.csv")
    assert set(table.run_id) == {r.info.run_id for r in runs} - set(old)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0 and len(all_runs(uri)) == 8


def test_runs_recorded_before_fingerprints_are_stale_until_accepted(tmp_path, capsys):
    uri = db_uri(tmp_path)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    tracker = Tracker(uri)
    for run in all_runs(uri):  # as runs of the code before this feature look
        tracker.client.delete_tag(run.info.run_id, fp.FINGERPRINT_TAG)
    capsys.readouterr()
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    assert "4 recorded before fingerprints existed" in capsys.readouterr().err
    assert cli(tmp_path, *ONE_FIGURE, *FAKE, "--accept-stale") == 0
    runs = all_runs(uri)
    assert len(runs) == 4 and {r.data.tags[fp.ACCEPTED_FROM_TAG] for r in runs} == {"none"}
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0 and len(all_runs(uri)) == 4


def test_rerun_and_accept_are_exclusive(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli(tmp_path, *ONE_FIGURE, "--rerun-stale", "--accept-stale")
    assert exc.value.code == 2
    assert "--accept-stale" in capsys.readouterr().err


# -- 3. clear errors -------------------------------------------------------------------------

@pytest.mark.parametrize("uri, needle", [
    ("garbage", "--tracking-uri=garbage: not a tracking URI"),
    ("foo://bar", "unknown scheme 'foo'"),
    ("sqlite:/x.db", "three or four slashes"),
    ("http://", "no host"),
])
def test_bad_tracking_uri_is_refused_before_anything_is_created(tmp_path, monkeypatch, capsys, uri, needle):
    import sweeps.run as sweeps_run

    monkeypatch.chdir(tmp_path)
    rc = sweeps_run.main([*ONE_FIGURE, *FAKE, "--tracking-uri", uri, "--results-dir", str(tmp_path / "r"),
                          "--no-progress"])
    assert rc == 2
    assert needle in capsys.readouterr().err
    # nothing was opened: no file store named after the word, no mlruns/
    assert not {p.name for p in tmp_path.iterdir()} & {"garbage", "mlruns", "x.db", "foo:"}


@pytest.mark.parametrize("content", [b"", b"this is not a database at all, just text\n" * 4,
                                     b"SQLite format"], ids=["empty", "text", "truncated-header"])
def test_file_that_is_not_an_sqlite_database_is_refused_and_left_untouched(tmp_path, capsys, content):
    db = tmp_path / "db.sqlite"
    db.write_bytes(content)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    assert f"{db} is not an SQLite database" in capsys.readouterr().err
    assert db.read_bytes() == content


def test_truncated_store_is_refused_and_left_untouched(tmp_path, capsys):
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    db = tmp_path / "db.sqlite"
    data = db.read_bytes()[:1000]  # the header survives, the pages do not
    db.write_bytes(data)
    capsys.readouterr()
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    err = capsys.readouterr().err
    assert str(db) in err and "left untouched" in err
    assert db.read_bytes() == data


def test_sqlite_database_that_is_no_mlflow_store_is_not_migrated(tmp_path, capsys):
    db = tmp_path / "db.sqlite"
    with sqlite3.connect(db) as con:
        con.execute("CREATE TABLE notes (text TEXT)")
    before = db.read_bytes()
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 2
    assert "not an MLflow tracking store" in capsys.readouterr().err
    assert db.read_bytes() == before


def test_failed_run_summary_shows_the_root_cause_of_a_chained_error(tmp_path, capsys):
    argv = ("fig_jain", "--preset", "smoke", "--algorithms", "random", "--runner", "sweep_runners:chained_failure")
    assert cli(tmp_path, *argv) == 1
    lines = [l for l in capsys.readouterr().out.splitlines() if l.startswith("FAILED")]
    assert len(lines) == 2
    assert all("RuntimeError: could not write the checkpoint" in l for l in lines)
    assert all("root cause: OSError: [Errno 28] No space left on device" in l for l in lines)


def test_store_error_while_logging_shows_database_or_disk_is_full(tmp_path, capsys, monkeypatch):
    import sqlalchemy.exc
    from mlflow.exceptions import MlflowException

    def full(self, run_id, files):
        try:  # what MLflow's SQL store raises when SQLite runs out of space
            try:
                raise sqlite3.OperationalError("database or disk is full")
            except sqlite3.OperationalError as orig:
                raise sqlalchemy.exc.OperationalError("INSERT INTO metrics ...", {}, orig) from orig
        except sqlalchemy.exc.OperationalError as exc:
            raise MlflowException(message=exc) from exc

    monkeypatch.setattr(Tracker, "_log_json", full)
    assert cli(tmp_path, "fig_jain", "--preset", "smoke", "--algorithms", "random", "--seeds", "1", *FAKE) == 1
    lines = [l for l in capsys.readouterr().out.splitlines() if l.startswith("FAILED")]
    assert len(lines) == 2
    assert all("database or disk is full" in l and "Background on this error" not in l for l in lines)


def test_describe_error_names_the_root_cause():
    try:
        try:
            raise ValueError("inner detail")
        except ValueError as exc:
            raise RuntimeError("outer\nsecond line") from exc
    except RuntimeError as exc:
        assert describe_error(exc) == "RuntimeError: outer (root cause: ValueError: inner detail)"


# -- 4. what the MLflow UI shows -------------------------------------------------------------

def test_runs_carry_unit_metrics_preset_names_and_the_training_experiment_kind(tmp_path):
    from mlflow import MlflowClient

    uri = db_uri(tmp_path)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("uavdc")
    assert exp.tags["mlflow.experimentKind"] == "custom_model_development"
    for run in all_runs(uri):
        m = run.data.metrics
        assert run.info.run_name.startswith("smoke/")
        assert m["eval_mean/sdc_Gbit"] == pytest.approx(m["sdc"] / 1e9)
        assert m["eval_mean/energy_efficiency_Gbit_per_J"] == pytest.approx(m["energy_efficiency"] / 1e9)
        assert m["eval_mean/jain"] == m["jain"]
        assert "eval/sdc" not in m
        episodes = client.get_metric_history(run.info.run_id, "eval_episode/sdc_Gbit")
        assert sorted(e.step for e in episodes) == list(range(1, len(episodes) + 1)) and episodes


def test_existing_experiment_gets_the_training_kind(tmp_path):
    from mlflow import MlflowClient

    uri = db_uri(tmp_path)
    Tracker(uri)  # creates the store
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("uavdc")
    client.delete_experiment_tag(exp.experiment_id, "mlflow.experimentKind")
    Tracker(uri)
    assert client.get_experiment_by_name("uavdc").tags["mlflow.experimentKind"] == "custom_model_development"


def test_an_experiment_tagged_by_a_concurrent_sweep_is_accepted(tmp_path, monkeypatch):
    """Two sweeps on a fresh SQLite store both read the experiment untagged; the slower one's
    tag write hits the UNIQUE constraint (MlflowException) and must read the tag back, not fail."""
    from mlflow import MlflowClient
    from mlflow.exceptions import MlflowException

    uri = db_uri(tmp_path)
    Tracker(uri)
    client = MlflowClient(uri)
    exp_id = client.get_experiment_by_name("uavdc").experiment_id
    client.delete_experiment_tag(exp_id, "mlflow.experimentKind")
    set_tag = MlflowClient.set_experiment_tag

    def tagged_by_the_other_sweep(self, experiment_id, key, value):
        set_tag(client, experiment_id, key, value)  # the other sweep won the race
        raise MlflowException("UNIQUE constraint failed: experiment_tags.key, experiment_tags.experiment_id")

    monkeypatch.setattr(MlflowClient, "set_experiment_tag", tagged_by_the_other_sweep)
    Tracker(uri)  # no TrackingError
    assert client.get_experiment_by_name("uavdc").tags["mlflow.experimentKind"] == "custom_model_development"

    def fails_for_another_reason(self, experiment_id, key, value):
        raise MlflowException("database is locked")

    client.delete_experiment_tag(exp_id, "mlflow.experimentKind")
    monkeypatch.setattr(MlflowClient, "set_experiment_tag", fails_for_another_reason)
    with pytest.raises(Exception, match="database is locked"):
        Tracker(uri)

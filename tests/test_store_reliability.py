"""The tracking store's reliability: leases between live sweeps, behavioural fingerprints and
stale runs, clear errors for unusable stores, and what the MLflow UI shows.

Sweeps record to SQLite files under ``tmp_path`` with the stand-in runners of
``tests/sweep_runners.py`` (microseconds a job); the fingerprint cache is a fresh directory per
test (``UAVDC_FINGERPRINT_CACHE``), so every test computes its fingerprints itself. Two live
processes on one store are in ``test_store_concurrency_slow.py``.
"""

from __future__ import annotations

import collections
import sqlite3
import time
from pathlib import Path

import pandas as pd
import pytest
from test_sweeps import all_runs, cli, db_uri, finished_per_key

from sweeps import fingerprint as fp
from sweeps import lease
from sweeps.jobs import expand_jobs
from sweeps.tracking import Tracker, TrackingError, describe_error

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


def foreign_running_run(uri: str, job, *, heartbeat: float, host: str = "another-host") -> str:
    """A RUNNING run of ``job`` as a sweep on another machine leaves it: owner, heartbeat."""
    tracker = Tracker(uri)
    return tracker.client.create_run(tracker.experiment_id, start_time=int(heartbeat * 1000), tags={
        "run_key": job.run_key, "sweeps.parent_host": host, "sweeps.parent_pid": "1",
        lease.OWNER_TAG: "other-sweep", lease.HEARTBEAT_TAG: f"{heartbeat:.3f}"}).info.run_id


# -- 1. leases -------------------------------------------------------------------------------

def test_job_with_a_live_lease_elsewhere_is_skipped_and_reported(tmp_path, capsys):
    uri = db_uri(tmp_path)
    held = jobs_of()[0]
    other = foreign_running_run(uri, held, heartbeat=time.time())
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    out = capsys.readouterr().out
    assert "1 running in another sweep" in out
    runs = {r.info.run_id: r for r in all_runs(uri)}
    assert runs[other].info.status == "RUNNING"  # left alone
    assert finished_per_key(runs.values()) == collections.Counter(
        j.run_key for j in jobs_of() if j.run_key != held.run_key)


def test_run_with_a_stale_heartbeat_is_taken_over(tmp_path, capsys):
    uri = db_uri(tmp_path)
    held = jobs_of()[0]
    dead = foreign_running_run(uri, held, heartbeat=time.time() - 3600)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE, "--lease-timeout", "60") == 0
    assert "taken over" in capsys.readouterr().out
    runs = {r.info.run_id: r for r in all_runs(uri)}
    assert runs[dead].info.status == "KILLED"
    assert runs[dead].data.tags[lease.TAKEN_OVER_TAG]
    assert finished_per_key(runs.values()) == collections.Counter(j.run_key for j in jobs_of())


def test_every_run_carries_owner_and_heartbeat_and_the_keeper_refreshes_it(tmp_path):
    uri = db_uri(tmp_path)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    runs = all_runs(uri)
    assert len({r.data.tags[lease.OWNER_TAG] for r in runs}) == 1
    assert all(r.data.tags["sweeps.sweep_id"] == r.data.tags[lease.OWNER_TAG] for r in runs)
    tracker = Tracker(uri)
    run_id = tracker.claim_run(jobs_of()[0], {lease.HEARTBEAT_TAG: "0"})
    keeper = lease.LeaseKeeper(lambda: tracker.client, interval=0.05)
    keeper.hold([run_id])
    with keeper:
        deadline = time.monotonic() + 10
        while float(tracker.client.get_run(run_id).data.tags[lease.HEARTBEAT_TAG]) == 0:
            assert time.monotonic() < deadline, "no heartbeat within 10 s"
            time.sleep(0.05)
    assert float(tracker.client.get_run(run_id).data.tags[lease.HEARTBEAT_TAG]) > time.time() - 60


def _claimer(tracker, owner):
    """A ``create_claim`` that makes a plain claim of ``owner`` now."""
    return lambda j: tracker.claim_run(j, {"run_key": j.run_key, lease.OWNER_TAG: owner,
                                           lease.HEARTBEAT_TAG: f"{time.time():.3f}"})


def _claim(tracker, jobs, owner, running=(), seen=frozenset()):
    return lease.claim_jobs(tracker, jobs, list(running), since_ms=int((time.time() - 60) * 1000),
                            seen_finished=set(seen), owner=owner, timeout=120,
                            create_claim=_claimer(tracker, owner))


def test_two_claimants_that_read_before_either_claimed_agree_on_the_oldest(tmp_path):
    """Both sweeps saw no RUNNING run (they read the store at the same moment); A claims first,
    then B: B's re-read finds A's older claim and B withdraws (KILLED and deleted)."""
    uri = db_uri(tmp_path)
    jobs = jobs_of()
    a, b = Tracker(uri), Tracker(uri)
    won_a = _claim(a, jobs, "sweep-a").won
    time.sleep(0.01)  # distinct start times in ms
    result_b = _claim(b, jobs, "sweep-b")
    assert set(won_a) == {j.run_key for j in jobs}
    assert not result_b.won
    assert {k: r.info.run_id for k, r in result_b.elsewhere.items()} == won_a
    from mlflow.entities import ViewType

    losers = [r for r in b.client.search_runs([b.experiment_id], run_view_type=ViewType.DELETED_ONLY)]
    assert len(losers) == len(jobs)
    assert {r.info.status for r in losers} == {"KILLED"}
    assert {r.data.tags[lease.LOST_TO_TAG] for r in losers} == set(won_a.values())


def test_a_run_finished_while_claiming_wins_over_the_claim(tmp_path):
    uri = db_uri(tmp_path)
    jobs = jobs_of()
    a, b = Tracker(uri), Tracker(uri)
    won_a = _claim(a, jobs, "sweep-a").won
    for run_id in won_a.values():
        a.client.set_terminated(run_id, "FINISHED")
    result_b = _claim(b, jobs, "sweep-b")  # B's earlier reads saw neither the claims nor the runs
    assert not result_b.won
    assert {k: r.info.run_id for k, r in result_b.finished_elsewhere.items()} == won_a


def _claim_with_start(tracker, owner, start_ms, pause=0.0):
    """A ``create_claim`` whose run carries the given start time, as a claim whose start time
    was taken before a rival's but whose insert committed after it; ``pause``: seconds it then
    takes (a busy store)."""
    def create(job):
        run_id = tracker.client.create_run(tracker.experiment_id, start_time=start_ms, tags={
            "run_key": job.run_key, lease.OWNER_TAG: owner, lease.HEARTBEAT_TAG: f"{time.time():.3f}"}).info.run_id
        time.sleep(pause)
        return run_id
    return create


def test_under_the_sqlite_lock_a_claim_committed_first_wins_whatever_its_start_time(tmp_path):
    """The race CI once caught (two smoke sweeps, one job run twice): A read the store, found
    itself alone and won; B's claim, whose start time had been taken earlier but whose insert
    committed later, then looked older at B's re-read, and B won too. Under the claim lock the
    claim committed first wins."""
    uri = db_uri(tmp_path)
    jobs = jobs_of()[:2]
    a, b = Tracker(uri), Tracker(uri)
    assert a.claims_are_exclusive
    since = int((time.time() - 60) * 1000)
    with a.claim_lock():
        won_a = lease.claim_jobs(a, jobs, [], since_ms=since, seen_finished=set(), owner="sweep-a",
                                 timeout=120, exclusive=True, create_claim=_claimer(a, "sweep-a")).won
    older = min(r.info.start_time for r in a.running_runs()) - 1000
    with b.claim_lock():
        result_b = lease.claim_jobs(b, jobs, [], since_ms=since, seen_finished=set(), owner="sweep-b",
                                    timeout=120, exclusive=True,
                                    create_claim=_claim_with_start(b, "sweep-b", older))
    assert set(won_a) == {j.run_key for j in jobs}
    assert not result_b.won
    assert {k: r.info.run_id for k, r in result_b.elsewhere.items()} == won_a
    assert {r.info.run_id for r in a.running_runs()} == set(won_a.values())


def test_the_claim_lock_excludes_a_second_sweep_and_says_which_file(tmp_path):
    uri = db_uri(tmp_path)
    a, b = Tracker(uri), Tracker(uri)
    with a.claim_lock():
        with pytest.raises(TrackingError, match=r"claims\.lock for 0.2 s"):
            with b.claim_lock(timeout=0.2):
                pass
    with b.claim_lock(timeout=0.2):  # free again
        pass


def test_without_a_lock_a_slow_claim_is_made_again_and_the_oldest_confirmed_wins(tmp_path):
    """Stores without a shared lock (an MLflow server): B's first claim carries a start time
    older than A's but takes longer than the settle time, so B withdraws it (A may have read
    the store before it appeared) and claims again, now younger than A's confirmed claim."""
    uri = db_uri(tmp_path)
    jobs = jobs_of()[:2]
    a, b = Tracker(uri), Tracker(uri)
    settle = dict(settle=0.3, margin=0.05)
    won_a = lease.claim_jobs(a, jobs, [], since_ms=int((time.time() - 60) * 1000), seen_finished=set(),
                             owner="sweep-a", timeout=120, **settle, create_claim=_claimer(a, "sweep-a")).won
    assert all(a.client.get_run(r).data.tags[lease.CONFIRMED_TAG] == "true" for r in won_a.values())
    older = min(r.info.start_time for r in a.running_runs()) - 1000
    calls = collections.Counter()
    slow_then_fast = _claim_with_start(b, "sweep-b", older, pause=0.5)

    def create(job):
        calls[job.run_key] += 1
        if calls[job.run_key] == 1:
            return slow_then_fast(job)
        return _claimer(b, "sweep-b")(job)

    result_b = lease.claim_jobs(b, jobs, [], since_ms=int((time.time() - 60) * 1000), seen_finished=set(),
                                owner="sweep-b", timeout=120, **settle, create_claim=create)
    assert set(calls.values()) == {2}
    assert not result_b.won and not result_b.unclaimed
    assert {k: r.info.run_id for k, r in result_b.elsewhere.items()} == won_a
    assert {r.info.run_id for r in a.running_runs()} == set(won_a.values())


def test_without_a_lock_an_older_claim_confirmed_during_the_settle_wait_wins(tmp_path):
    """A's claim started 50 ms before B's, and its insert and confirmation land 100 ms after
    B's claim (within the settle time of A's start): B's re-read must wait long enough to
    see it."""
    import threading

    uri = db_uri(tmp_path)
    job = jobs_of()[0]
    a, b = Tracker(uri), Tracker(uri)
    rival = []

    def late_older_claim(start_ms):
        time.sleep(0.1)
        run_id = _claim_with_start(a, "sweep-a", start_ms)(job)
        a.client.set_tag(run_id, lease.CONFIRMED_TAG, "true")
        rival.append(run_id)

    def create(j):
        start_ms = int(time.time() * 1000)
        thread = threading.Thread(target=late_older_claim, args=(start_ms - 50,))
        thread.start()
        threads.append(thread)
        return _claimer(b, "sweep-b")(j)

    threads = []
    result = lease.claim_jobs(b, [job], [], since_ms=int((time.time() - 60) * 1000), seen_finished=set(),
                              owner="sweep-b", timeout=120, settle=0.3, margin=0.05, create_claim=create)
    for thread in threads:
        thread.join()
    assert not result.won
    assert result.elsewhere[job.run_key].info.run_id == rival[0]


def test_without_a_lock_a_store_that_never_confirms_in_time_leaves_the_job_unclaimed(tmp_path):
    uri = db_uri(tmp_path)
    jobs = jobs_of()[:1]
    b = Tracker(uri)
    result = lease.claim_jobs(b, jobs, [], since_ms=int((time.time() - 60) * 1000), seen_finished=set(),
                              owner="sweep-b", timeout=120, settle=0.05, margin=0.0, attempts=2,
                              create_claim=_claim_with_start(b, "sweep-b", int(time.time() * 1000), pause=0.1))
    assert result.unclaimed == [jobs[0].run_key] and not result.won
    assert not b.running_runs()  # both attempts withdrawn


def test_every_spelling_of_one_sqlite_file_shares_one_claim_lock(tmp_path):
    db = tmp_path / "store" / "mlflow.db"
    db.parent.mkdir()
    Tracker(f"sqlite:///{db}")
    link = tmp_path / "link.db"
    link.symlink_to(db)
    paths = {Tracker(uri).claim_lock_path for uri in (
        f"sqlite:///{db}", f"sqlite+pysqlite:///{db}", f"sqlite:///{db}?timeout=20", f"sqlite:///{link}")}
    assert paths == {db.resolve().with_name("mlflow.db.claims.lock")}


def test_a_claim_lock_that_cannot_be_opened_is_a_clear_error(tmp_path, monkeypatch):
    import filelock

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied", str(self.lock_file))

    tracker = Tracker(db_uri(tmp_path))
    monkeypatch.setattr(filelock.FileLock, "acquire", refuse)
    with pytest.raises(TrackingError, match=r"--tracking-uri=sqlite.*cannot open the claim lock .*"
                                            r"db\.sqlite\.claims\.lock: Permission denied"):
        with tracker.claim_lock():
            pass


def test_sweep_claims_under_the_lock_and_holds_each_claim_as_it_is_made(tmp_path, monkeypatch):
    """The wiring in ``Resume.claim``: claim_jobs runs exclusive with the lock held, and every
    claim is in the heartbeat keeper from the moment it exists (a claim phase longer than the
    lease timeout must not let another sweep think the first claims dead)."""
    from filelock import FileLock, Timeout

    from sweeps import resume

    seen = []
    real = resume.claim_jobs

    def spy(tracker, jobs, running, **kwargs):
        with pytest.raises(Timeout):
            FileLock(tracker.claim_lock_path, timeout=0).acquire()
        create = kwargs["create_claim"]

        def create_and_look(job):
            run_id = create(job)
            seen.append(run_id)
            return run_id

        result = real(tracker, jobs, running, **{**kwargs, "create_claim": create_and_look})
        seen.append(("exclusive", kwargs["exclusive"]))
        return result

    held_during = []
    original_hold = lease.LeaseKeeper.hold

    def hold(self, run_ids):
        original_hold(self, run_ids)
        held_during.append(set(self.held()))

    monkeypatch.setattr(resume, "claim_jobs", spy)
    monkeypatch.setattr(lease.LeaseKeeper, "hold", hold)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 0
    assert seen[-1] == ("exclusive", True)
    claims = seen[:-1]
    assert len(claims) == len(jobs_of())
    assert [set(claims[:i + 1]) <= h for i, h in enumerate(held_during)] == [True] * len(claims)


def test_a_run_that_looked_stale_in_an_old_snapshot_but_is_live_now_is_not_taken_over(tmp_path):
    uri = db_uri(tmp_path)
    job = jobs_of()[0]
    other = foreign_running_run(uri, job, heartbeat=time.time() - 3600)
    tracker = Tracker(uri)
    snapshot = tracker.running_runs()           # read before a long wait: looks stale
    tracker.client.set_tag(other, lease.HEARTBEAT_TAG, f"{time.time():.3f}")   # its keeper beat
    result = _claim(tracker, [job], "sweep-b", running=snapshot)
    assert result.taken_over == 0 and not result.won
    assert result.elsewhere[job.run_key].info.run_id == other
    assert tracker.client.get_run(other).info.status == "RUNNING"


def test_without_a_lock_rivals_being_withdrawn_and_our_own_old_attempts_do_not_count(tmp_path):
    """An older confirmed claim that its sweep is withdrawing (``lost_to`` written first) and an
    older claim never confirmed are no rivals, and an older attempt of this sweep whose
    withdrawal failed is withdrawn again rather than yielded to (else both sweeps could yield
    and nobody run the job)."""
    uri = db_uri(tmp_path)
    jobs = jobs_of()[:3]
    tracker = Tracker(uri)
    old = int((time.time() - 5) * 1000)
    withdrawing = _claim_with_start(tracker, "sweep-a", old)(jobs[0])
    tracker.client.set_tag(withdrawing, lease.CONFIRMED_TAG, "true")
    tracker.client.set_tag(withdrawing, lease.LOST_TO_TAG, "some-run")
    zombie = _claim_with_start(tracker, "sweep-b", old)(jobs[1])
    tracker.client.set_tag(zombie, lease.CONFIRMED_TAG, "true")
    _claim_with_start(tracker, "sweep-a", old)(jobs[2])  # never confirmed: void, however old
    result = lease.claim_jobs(tracker, jobs, [], since_ms=int((time.time() - 60) * 1000),
                              seen_finished=set(), owner="sweep-b", timeout=120, settle=0.3, margin=0.05,
                              create_claim=_claimer(tracker, "sweep-b"))
    assert set(result.won) == {j.run_key for j in jobs}
    assert tracker.client.get_run(zombie).info.lifecycle_stage == "deleted"


def test_unclaimed_jobs_are_counted_in_the_last_line_and_fail_the_sweep(tmp_path, monkeypatch, capsys):
    from sweeps import resume

    held = jobs_of()[0]
    real = resume.claim_jobs

    def none_for_the_first(tracker, jobs, running, **kwargs):
        result = real(tracker, [j for j in jobs if j.run_key != held.run_key], running, **kwargs)
        result.unclaimed = [held.run_key]
        return result

    monkeypatch.setattr(resume, "claim_jobs", none_for_the_first)
    assert cli(tmp_path, *ONE_FIGURE, *FAKE) == 1
    out = capsys.readouterr().out
    assert "1 not claimed (the store did not confirm a claim within 1 s; run again)" in out
    assert f"{len(jobs_of()) - 1} finished, 0 failed, 0 skipped, 1 not claimed in " in out


def test_interrupted_sweep_releases_the_claims_it_never_used(tmp_path, monkeypatch):
    import sweeps.run as sweeps_run

    real = sweeps_run.run_jobs

    def interrupted(jobs, **kwargs):
        outcomes = real(jobs, **kwargs)
        yield next(outcomes)
        outcomes.close()
        raise KeyboardInterrupt

    monkeypatch.setattr(sweeps_run, "run_jobs", interrupted)
    assert cli(tmp_path, "fig_jain", "--preset", "smoke", "--algorithms", "random,greedy", *FAKE) == 130
    status = collections.Counter(r.info.status for r in all_runs(db_uri(tmp_path)))
    assert status["RUNNING"] == 0 and status["FINISHED"] == 1 and status["KILLED"] == 7
    released = [r for r in all_runs(db_uri(tmp_path)) if r.info.status == "KILLED"]
    assert all(r.data.tags[lease.RELEASED_TAG] == "true" for r in released)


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

"""Leases: two sweeps on one tracking store never run the same job twice.

A sweep *claims* each job it is going to run before the fan-out: it creates the job's MLflow
run, status RUNNING, tagged with an owner (``sweeps.lease.owner``: the sweep's id) and a
heartbeat (``sweeps.lease.heartbeat``: epoch seconds), and a background thread of the sweep
process (:class:`LeaseKeeper`) rewrites the heartbeat of every run it still holds every
``timeout / 4`` seconds until the run's outcome is logged into it. Another sweep
(:func:`claim_jobs`) then treats a RUNNING run of one of its jobs as

- *live* if its heartbeat is at most ``timeout`` seconds old (and, for a run of this host,
  its sweep process is alive): it skips the job and reports it as running in another sweep;
- *stale* otherwise (a sweep killed with SIGKILL, a machine that went away; a run without a
  heartbeat tag counts from its start time): it marks the run KILLED (tag
  ``sweeps.lease.taken_over_by``) and claims the job itself. A sweep of this host whose process
  is gone is taken over at once, without waiting for the timeout.

Claiming is race-safe across processes, with one of two protocols picked by the store:

- *SQLite file* (the default store): the claim phase (take-overs, creating the claims, reading
  the store again) runs under an exclusive file lock beside the database
  (``<db>.claims.lock``, :meth:`sweeps.tracking.Tracker.claim_lock`; the OS drops it if the
  sweep dies). Whatever another sweep claimed is committed before this one reads, so a job
  that already has another live claim at the re-read is that sweep's (``exclusive=True``).
  No clocks are involved.
- *any other store* (an MLflow server, a database URI), where no lock is shared: every claim is
  *confirmed* (tag ``sweeps.lease.confirmed``) right after it is created, and a claim whose
  creation and confirmation took longer than ``settle`` seconds (:data:`CLAIM_SETTLE_SECONDS`)
  is withdrawn and made again. The sweep then waits until ``settle`` (plus
  :data:`CLOCK_MARGIN_SECONDS`) has passed since its last claim was created and reads the store
  again: every kept claim older than one of its own is visible by then, confirmed, so for each
  job the oldest confirmed live claim (by start time, then run id) is the same for every
  claimant and wins. (Ordering by start time alone is not enough: a claim's start time is
  taken before its insert commits, and under load an older claim can become visible after a
  younger claimant has already read the store and concluded it was alone; before this rule
  two smoke sweeps on one store occasionally ran one job twice.) This needs the machines'
  clocks to agree to well within :data:`CLOCK_MARGIN_SECONDS` (one machine always does;
  several need NTP).

In both, a FINISHED run of the job that appeared meanwhile wins over any claim, and a loser
tags its claim ``sweeps.lease.lost_to``, marks it KILLED and deletes it; a claim carrying
``lost_to`` is no rival to anyone, and an older attempt of the same sweep (a withdrawal that
failed) is withdrawn again, not yielded to. Every claim is in the sweep's heartbeat thread from
the moment it is created, so a claim phase longer than the lease timeout (thousands of jobs on
a slow store) never makes its first claims look dead; and a RUNNING run that looked stale in the
snapshot read before the claim phase is read again before it is taken over. What remains
possible, without a lock, is that both claimants yield one job (a rival's slow claim seen
confirmed just before it is withdrawn): each reports it as running in another sweep, and a
rerun runs it; never that both run it. A sweep that finds its
own claim taken over when it comes to log the outcome (its heartbeat stalled past the timeout)
does not mark it FINISHED. Claims a sweep never used (Ctrl-C, SIGTERM, an error) are marked
KILLED with ``sweeps.lease.released`` on its way out.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["OWNER_TAG", "HEARTBEAT_TAG", "TAKEN_OVER_TAG", "LOST_TO_TAG", "RELEASED_TAG",
           "CONFIRMED_TAG", "DEFAULT_LEASE_TIMEOUT", "CLOCK_SKEW_SECONDS", "CLAIM_SETTLE_SECONDS",
           "CLOCK_MARGIN_SECONDS", "CLAIM_ATTEMPTS", "last_heartbeat", "is_live", "Claims",
           "claim_jobs", "LeaseKeeper", "pid_alive"]

OWNER_TAG = "sweeps.lease.owner"
HEARTBEAT_TAG = "sweeps.lease.heartbeat"
TAKEN_OVER_TAG = "sweeps.lease.taken_over_by"
LOST_TO_TAG = "sweeps.lease.lost_to"
RELEASED_TAG = "sweeps.lease.released"
CONFIRMED_TAG = "sweeps.lease.confirmed"
DEFAULT_LEASE_TIMEOUT = 120.0
"""seconds without a heartbeat after which another sweep takes a RUNNING run over"""
CLOCK_SKEW_SECONDS = 60.0
"""how far before its first read of the store a sweep looks for runs FINISHED meanwhile"""
CLAIM_SETTLE_SECONDS = 1.0
"""(stores without a shared lock) the longest a claim may take from its start time to being
confirmed; a slower one is withdrawn and made again"""
CLOCK_MARGIN_SECONDS = 0.25
"""(stores without a shared lock) added to the settle wait: how far the claimants' clocks may
disagree"""
CLAIM_ATTEMPTS = 5
"""(stores without a shared lock) claims of one job made before giving up on a store that
never confirms within the settle time"""


def last_heartbeat(run: Any) -> float:
    """Epoch seconds of the run's last heartbeat; its start time when it has none (a run of a
    sweep older than leases)."""
    try:
        return float(run.data.tags[HEARTBEAT_TAG])
    except (KeyError, ValueError):
        return (run.info.start_time or 0) / 1000.0


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (a process we may not signal counts as
    alive)."""
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def is_orphan(run: Any, host: str) -> bool:
    """A run of a sweep process of this host that no longer exists."""
    tags = run.data.tags
    pid = tags.get("sweeps.parent_pid", "")
    return tags.get("sweeps.parent_host") == host and pid.isdigit() and not pid_alive(int(pid))


def is_live(run: Any, now: float, timeout: float, host: str | None = None) -> bool:
    """RUNNING, heartbeat at most ``timeout`` s old, and not an orphan of this host."""
    host = host or socket.gethostname()
    return (run.info.status == "RUNNING" and now - last_heartbeat(run) <= timeout
            and not is_orphan(run, host))


@dataclass
class Claims:
    """What :func:`claim_jobs` obtained."""

    won: dict[str, str] = field(default_factory=dict)
    """run_key -> run id of this sweep's claim: the job is this sweep's to run"""
    elsewhere: dict[str, Any] = field(default_factory=dict)
    """run_key -> the live RUNNING run of another sweep"""
    finished_elsewhere: dict[str, Any] = field(default_factory=dict)
    """run_key -> a FINISHED run another sweep logged while this one was starting"""
    taken_over: int = 0
    """stale RUNNING runs marked KILLED"""
    unclaimed: list[str] = field(default_factory=list)
    """run_keys not claimed: the store never confirmed a claim within the settle time"""


def _order(run: Any) -> tuple[int, str]:
    return (run.info.start_time or 0, run.info.run_id)


def _winner(runs: Sequence[Any]) -> Any:
    return min(runs, key=_order)


def _withdraw(client: Any, run_id: str, lost_to: str) -> None:
    """Tag, end and delete one of this sweep's claims that is not its to run."""
    try:
        client.set_tag(run_id, LOST_TO_TAG, lost_to)
        client.set_terminated(run_id, "KILLED")
        client.delete_run(run_id)
    except Exception:  # noqa: BLE001 - it is not ours to run either way
        pass


def claim_jobs(tracker: Any, jobs: Sequence[Any], running: Iterable[Any], *, since_ms: int,
               seen_finished: set[str], owner: str, timeout: float,
               create_claim: Callable[[Any], str], exclusive: bool = False,
               settle: float = CLAIM_SETTLE_SECONDS, margin: float = CLOCK_MARGIN_SECONDS,
               attempts: int = CLAIM_ATTEMPTS) -> Claims:
    """Claim ``jobs`` for this sweep (see the module docstring).

    ``running`` is the RUNNING runs read *before* the FINISHED runs were (so that a run that
    finished in between has a start time after ``since_ms``, the time of that read minus
    :data:`CLOCK_SKEW_SECONDS`); ``seen_finished`` the ids of the FINISHED runs already
    considered; ``create_claim(job)`` creates the RUNNING run (all tags, owner and heartbeat
    included) and returns its id. ``exclusive``: the caller holds the store's claim lock (no
    other sweep claims until this returns); otherwise claims are confirmed and settled."""
    client, host, now = tracker.client, socket.gethostname(), time.time()
    keys = {j.run_key for j in jobs}
    out = Claims()
    for run in running:
        key = run.data.tags.get("run_key")
        if key not in keys or run.data.tags.get(OWNER_TAG) == owner:
            continue
        if is_live(run, now, timeout, host):
            out.elsewhere.setdefault(key, run)
            continue
        # ``running`` may be minutes old (fingerprints, the claim lock's wait): look again
        # before taking a run over, so that a live run is never killed on an old snapshot
        try:
            run = client.get_run(run.info.run_id)
        except Exception:  # noqa: BLE001 - deleted meanwhile: nothing to take over
            continue
        if run.info.status == "FINISHED":
            out.finished_elsewhere[key] = run
            continue
        if run.info.status != "RUNNING":  # FAILED or KILLED meanwhile: the job is free
            continue
        if is_live(run, time.time(), timeout, host):
            out.elsewhere.setdefault(key, run)
            continue
        tags = {TAKEN_OVER_TAG: owner}
        if is_orphan(run, host):
            tags["sweeps.orphaned"] = "true"
        try:
            for name, value in tags.items():
                client.set_tag(run.info.run_id, name, value)
            client.set_terminated(run.info.run_id, "KILLED")
            out.taken_over += 1
        except Exception:  # noqa: BLE001 - deleted or taken over meanwhile by another sweep
            pass

    claims: dict[str, str] = {}
    todo = [j for j in jobs if j.run_key not in out.elsewhere and j.run_key not in out.finished_elsewhere]
    last_created = 0.0
    for _ in range(1 if exclusive else max(1, attempts)):
        slow = []
        for job in todo:
            began = time.monotonic()  # before the claim's start time (taken in create_claim)
            run_id = create_claim(job)
            if not exclusive:
                # confirm only a claim that is still in time, and keep only one whose
                # confirmation came back in time: a later one may be visible only after a
                # rival's re-read
                if time.monotonic() - began <= settle:
                    client.set_tag(run_id, CONFIRMED_TAG, "true")
                if time.monotonic() - began > settle:
                    _withdraw(client, run_id, "claim not confirmed within the settle time")
                    slow.append(job)
                    continue
            claims[job.run_key] = run_id
            last_created = time.time()  # after the claim's start time
        todo = slow
        if not todo:
            break
    out.unclaimed = [j.run_key for j in todo]
    if not claims:
        return out
    if not exclusive:  # every kept claim older than ours is confirmed and visible after this
        time.sleep(max(0.0, last_created + settle + margin - time.time()))
    # Read again: every claim that existed before ours (exclusive) or is older than ours and
    # kept (otherwise) is visible now.
    now = time.time()
    mine = set(claims.values())
    others: dict[str, list] = {}
    own: dict[str, Any] = {}
    for run in tracker.search("attributes.status = 'RUNNING'"):
        key, tags = run.data.tags.get("run_key"), run.data.tags
        if key not in claims:
            continue
        if run.info.run_id in mine:
            own[key] = run
        elif tags.get(OWNER_TAG) == owner:  # an earlier attempt of ours whose withdrawal failed
            _withdraw(client, run.info.run_id, "withdrawn again")
        elif (LOST_TO_TAG not in tags and is_live(run, now, timeout, host)  # not being withdrawn
                and (exclusive or tags.get(CONFIRMED_TAG) == "true")):
            others.setdefault(key, []).append(run)
    finished_new: dict[str, Any] = {}
    for run in tracker.search(f"attributes.status = 'FINISHED' and attributes.start_time >= {since_ms}"):
        key = run.data.tags.get("run_key")
        if key in claims and run.info.run_id not in seen_finished:
            finished_new[key] = run
    for key, run_id in claims.items():
        if key in finished_new:
            out.finished_elsewhere[key] = finished_new[key]
            _withdraw(client, run_id, finished_new[key].info.run_id)
            continue
        if key not in own:  # no longer RUNNING: taken over as stale meanwhile
            _withdraw(client, run_id, "taken over")
            continue
        rivals = others.get(key, [])
        if rivals:
            oldest = _winner(rivals)
            # exclusive: every rival was committed before our claim, so it is older whatever
            # the clocks say; otherwise the oldest confirmed claim, ours included, wins
            if exclusive or _order(oldest) < _order(own[key]):
                out.elsewhere[key] = oldest
                _withdraw(client, run_id, oldest.info.run_id)
                continue
        out.won[key] = run_id
    return out


class LeaseKeeper:
    """The heartbeat thread: every ``interval`` s, ``sweeps.lease.heartbeat`` = now on every run
    held (claimed and not yet logged). A failed write is counted, never raised: the next beat
    tries again, and a lease lost meanwhile is detected when the outcome is logged."""

    def __init__(self, make_client: Callable[[], Any], interval: float):
        self._make_client = make_client
        self.interval = interval
        self._held: set[str] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.beats = 0
        self.failures = 0

    def hold(self, run_ids: Iterable[str]) -> None:
        with self._lock:
            self._held.update(run_ids)

    def release(self, run_id: str) -> None:
        with self._lock:
            self._held.discard(run_id)

    def held(self) -> list[str]:
        with self._lock:
            return sorted(self._held)

    def beat(self, client: Any) -> None:
        for run_id in self.held():
            try:
                client.set_tag(run_id, HEARTBEAT_TAG, f"{time.time():.3f}")
            except Exception:  # noqa: BLE001 - store busy or down: try again next beat
                self.failures += 1
        self.beats += 1

    def _loop(self) -> None:
        client = self._make_client()
        while not self._stop.wait(self.interval):
            self.beat(client)

    def __enter__(self) -> LeaseKeeper:
        self._thread = threading.Thread(target=self._loop, name="sweeps-lease-heartbeat", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=max(5.0, self.interval))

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

Claiming is race-safe across processes and machines without a lock: after creating its
claims a sweep reads the store again, and for each job the oldest live claim (by start time,
then run id) wins; a FINISHED run of the job that appeared meanwhile wins over any claim. The
loser tags its claim ``sweeps.lease.lost_to``, marks it KILLED and deletes it. Whichever of two
concurrent claimants reads second sees both claims, so both agree on the winner, provided the
machines' clocks agree to well within the few milliseconds between a claim and the re-read
(one machine always does; several need NTP). A sweep that finds its own claim taken over
when it comes to log the outcome (its heartbeat stalled past the timeout) does not mark it
FINISHED. Claims a sweep never used (Ctrl-C, SIGTERM, an error) are marked KILLED with
``sweeps.lease.released`` on its way out.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["OWNER_TAG", "HEARTBEAT_TAG", "TAKEN_OVER_TAG", "LOST_TO_TAG", "RELEASED_TAG",
           "DEFAULT_LEASE_TIMEOUT", "CLOCK_SKEW_SECONDS", "last_heartbeat", "is_live",
           "Claims", "claim_jobs", "LeaseKeeper", "pid_alive"]

OWNER_TAG = "sweeps.lease.owner"
HEARTBEAT_TAG = "sweeps.lease.heartbeat"
TAKEN_OVER_TAG = "sweeps.lease.taken_over_by"
LOST_TO_TAG = "sweeps.lease.lost_to"
RELEASED_TAG = "sweeps.lease.released"
DEFAULT_LEASE_TIMEOUT = 120.0
"""seconds without a heartbeat after which another sweep takes a RUNNING run over"""
CLOCK_SKEW_SECONDS = 60.0
"""how far before its first read of the store a sweep looks for runs FINISHED meanwhile"""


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


def _winner(runs: Sequence[Any]) -> Any:
    return min(runs, key=lambda r: (r.info.start_time or 0, r.info.run_id))


def claim_jobs(tracker: Any, jobs: Sequence[Any], running: Iterable[Any], *, since_ms: int,
               seen_finished: set[str], owner: str, timeout: float,
               create_claim: Callable[[Any], str]) -> Claims:
    """Claim ``jobs`` for this sweep (see the module docstring).

    ``running`` is the RUNNING runs read *before* the FINISHED runs were (so that a run that
    finished in between has a start time after ``since_ms``, the time of that read minus
    :data:`CLOCK_SKEW_SECONDS`); ``seen_finished`` the ids of the FINISHED runs already
    considered; ``create_claim(job)`` creates the RUNNING run (all tags, owner and heartbeat
    included) and returns its id."""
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

    claims = {j.run_key: create_claim(j) for j in jobs if j.run_key not in out.elsewhere}
    if not claims:
        return out
    # Read again: every claim that existed before ours is visible now.
    now = time.time()
    contenders: dict[str, list] = {}
    for run in tracker.search("attributes.status = 'RUNNING'"):
        key = run.data.tags.get("run_key")
        if key in claims and (run.info.run_id == claims[key] or is_live(run, now, timeout, host)):
            contenders.setdefault(key, []).append(run)
    finished_new: dict[str, Any] = {}
    for run in tracker.search(f"attributes.status = 'FINISHED' and attributes.start_time >= {since_ms}"):
        key = run.data.tags.get("run_key")
        if key in claims and run.info.run_id not in seen_finished:
            finished_new[key] = run
    for key, run_id in claims.items():
        lost_to = None
        if key in finished_new:
            out.finished_elsewhere[key] = finished_new[key]
            lost_to = finished_new[key].info.run_id
        else:
            runs = contenders.get(key, [])
            winner = _winner(runs) if runs else None
            if winner is not None and winner.info.run_id == run_id:
                out.won[key] = run_id
                continue
            if winner is not None:
                out.elsewhere[key] = winner
                lost_to = winner.info.run_id
        try:
            client.set_tag(run_id, LOST_TO_TAG, lost_to or "taken over")
            client.set_terminated(run_id, "KILLED")
            client.delete_run(run_id)
        except Exception:  # noqa: BLE001 - it is not ours to run either way
            pass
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

"""What a sweep does between opening the store and the fan-out, and how it logs into its claims.

:class:`Resume` runs, in this order (each step is explained in its module):

1. read the RUNNING runs, then the FINISHED runs (that order makes the claim race-safe:
   :mod:`sweeps.lease`);
2. compute the current code's fingerprint of every algorithm of the sweep (cached by source
   tree: :mod:`sweeps.fingerprint`) and split the jobs' FINISHED runs into current and stale;
   stale ones stop the sweep (:class:`~sweeps.fingerprint.StaleRunsError`) unless the policy
   is ``rerun`` (run them again) or ``accept`` (re-tag them, skip them);
3. skip the jobs with a current FINISHED run (adding figure/preset membership tags);
4. claim the rest (:func:`sweeps.lease.claim_jobs`), start the heartbeat thread, and register
   on the caller's ``ExitStack`` the release of every claim that is never logged into.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import ExitStack
from typing import Any

from .fingerprint import FINGERPRINT_TAG, SOURCE_TAG, StaleRunsError, classify, compute_fingerprints, stale_message
from .lease import (
    CLAIM_SETTLE_SECONDS,
    CLOCK_SKEW_SECONDS,
    DEFAULT_LEASE_TIMEOUT,
    HEARTBEAT_TAG,
    OWNER_TAG,
    LeaseKeeper,
    claim_jobs,
)

__all__ = ["STALE_POLICIES", "Resume"]

STALE_POLICIES = ("refuse", "rerun", "accept")


class Resume:
    def __init__(self, tracker: Any, context: dict[str, str], *,
                 lease_timeout: float = DEFAULT_LEASE_TIMEOUT):
        if not lease_timeout > 0:
            raise ValueError(f"--lease-timeout={lease_timeout!r}: must be > 0 seconds")
        self.tracker, self.context, self.lease_timeout = tracker, context, lease_timeout
        self.owner = context["sweeps.sweep_id"]
        self.fingerprints: dict[str, str] = {}
        self.source_tree = ""
        self.skipped: dict[str, Any] = {}
        """run_key -> the FINISHED run that stands for the job"""
        self.elsewhere: dict[str, Any] = {}
        """run_key -> the live RUNNING run of another sweep (skipped here)"""
        self.stale: list = []
        """jobs whose FINISHED runs were stale (re-run or accepted, by the policy)"""
        self.accepted = 0
        self.taken_over = 0
        self.unclaimed: list[str] = []
        """run_keys not claimed: the store never confirmed a claim in time (not run here)"""
        self.claims: dict[str, str] = {}
        """run_key -> this sweep's RUNNING run for the job"""
        self.keeper: LeaseKeeper | None = None
        self._running: list = []
        self._since_ms = 0
        self._seen_finished: set[str] = set()

    # -- 1-3 ---------------------------------------------------------------------------------
    def plan(self, jobs: Sequence[Any], *, force: bool, stale: str, runner: str,
             workers: int) -> list:
        """The jobs left to run after steps 1-3; raises ``StaleRunsError`` (a ``ValueError``)
        before anything is written when stale runs meet the ``refuse`` policy."""
        from .backends import run_jobs

        if stale not in STALE_POLICIES:
            raise ValueError(f"stale={stale!r}: valid: {', '.join(STALE_POLICIES)}")
        tracker = self.tracker
        self._since_ms = int((time.time() - CLOCK_SKEW_SECONDS) * 1000)
        self._running = tracker.running_runs()
        finished = tracker.finished_runs()
        self._seen_finished = {r.info.run_id for runs in finished.values() for r in runs}
        self.fingerprints, self.source_tree = compute_fingerprints(
            [j.algorithm for j in jobs], runner,
            lambda probes: run_jobs(probes, backend="loky", workers=max(1, min(workers, len(probes))),
                                    runner=runner))
        if force:
            return list(jobs)
        split = classify(jobs, finished, self.fingerprints)
        self.stale = split.stale_jobs(jobs)
        if self.stale and stale == "refuse":
            raise StaleRunsError(stale_message(jobs, split))
        pending = []
        for job in jobs:
            run = split.current.get(job.run_key)
            if run is None and job.run_key in split.stale and stale == "accept":
                run = max(split.stale[job.run_key], key=lambda r: r.info.end_time or 0)
                tracker.accept_fingerprint(run, self.fingerprints[job.algorithm])
                self.accepted += 1
            if run is None:
                pending.append(job)
            else:
                tracker.add_membership(run, job)
                self.skipped[job.run_key] = run
        return pending

    # -- 4 -----------------------------------------------------------------------------------
    def claim(self, pending: Sequence[Any], stack: ExitStack) -> list:
        """Claim ``pending``; returns the jobs this sweep runs (in the given order)."""
        from mlflow import MlflowClient

        tracker = self.tracker

        def create_claim(job: Any) -> str:
            run_id = tracker.claim_run(job, tracker.job_tags(job, self.context, {
                OWNER_TAG: self.owner, HEARTBEAT_TAG: f"{time.time():.3f}",
                FINGERPRINT_TAG: self.fingerprints[job.algorithm], SOURCE_TAG: self.source_tree[:16]}))
            # held from now on: the heartbeat keeps it live however long the claim phase takes,
            # and it is released on the way out if anything below fails
            self.keeper.hold([run_id])
            return run_id

        self.keeper = LeaseKeeper(lambda: MlflowClient(tracking_uri=tracker.uri),
                                  interval=self.lease_timeout / 4)
        # released on the way out, whatever happens after this line
        stack.callback(lambda: tracker.release(self.keeper.held()))
        stack.enter_context(self.keeper)
        with tracker.claim_lock():
            result = claim_jobs(tracker, pending, self._running, since_ms=self._since_ms,
                                seen_finished=self._seen_finished, owner=self.owner,
                                timeout=self.lease_timeout, create_claim=create_claim,
                                exclusive=tracker.claims_are_exclusive)
        won = set(result.won.values())
        for run_id in self.keeper.held():  # every claim made above; the withdrawn ones are not
            if run_id not in won:          # ours to beat (lost, slow, taken over)
                self.keeper.release(run_id)
        self.claims = result.won
        self.elsewhere = result.elsewhere
        self.taken_over = result.taken_over
        self.unclaimed = result.unclaimed
        jobs_by_key = {j.run_key: j for j in pending}
        for key, run in result.finished_elsewhere.items():
            tracker.add_membership(run, jobs_by_key[key])
            self.skipped[key] = run
        return [j for j in pending if j.run_key in self.claims]

    def log_outcome(self, job: Any, outcome: dict) -> tuple[str, str, str | None]:
        """Log ``outcome`` into the job's claim and stop its heartbeat."""
        run_id = self.claims[job.run_key]
        try:
            return self.tracker.log_outcome(job, outcome, self.context, run_id=run_id, owner=self.owner)
        finally:
            if self.keeper is not None:
                self.keeper.release(run_id)

    def summary(self) -> str:
        """The clauses the sweep's first line adds about leases and fingerprints."""
        parts = []
        if self.elsewhere:
            parts.append(f"{len(self.elsewhere)} running in another sweep (skipped)")
        if self.unclaimed:
            parts.append(f"{len(self.unclaimed)} not claimed (the store did not confirm a claim "
                         f"within {CLAIM_SETTLE_SECONDS:g} s; run again)")
        if self.taken_over:
            parts.append(f"{self.taken_over} RUNNING run(s) of dead sweeps taken over (marked KILLED)")
        if self.stale:
            parts.append(f"{len(self.stale)} with stale runs "
                         + (f"accepted ({self.accepted} re-tagged)" if self.accepted else "re-run"))
        return "".join(f"; {p}" for p in parts)

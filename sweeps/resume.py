"""Stage 2 of a sweep: drop the jobs that are already done.

With the experiment's sweep lock held (:mod:`sweeps.lock`: no other sweep writes its runs),
:func:`plan` reads the FINISHED runs once and

1. splits the jobs' runs by the current fingerprint of their algorithm
   (:mod:`sweeps.fingerprint`); stale ones stop the sweep before anything is written
   (:class:`~sweeps.fingerprint.StaleRunsError`) unless the policy is ``rerun`` (run them again)
   or ``accept`` (re-tag them, skip them);
2. marks KILLED every RUNNING run of the experiment: no other sweep is writing, so they were
   left by a sweep that died (their jobs run again);
3. skips the jobs with a current FINISHED run (adding the figure/preset membership tags it
   lacks); ``--force`` skips nothing.

A job and a run match by run key alone (:func:`sweeps.jobs.run_key`): the key is the
configuration, the fingerprint the code's behaviour; nothing else decides.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from .fingerprint import FINGERPRINT_TAG, StaleRunsError, stale_message
from .tracking import newest

__all__ = ["STALE_POLICIES", "plan"]

STALE_POLICIES = ("refuse", "rerun", "accept")


@dataclass
class Plan:
    pending: list
    """the jobs left to run, in the job list's order"""
    skipped: dict[str, Any] = field(default_factory=dict)
    """run_key -> the FINISHED run that stands for the job"""
    stale: int = 0
    """jobs whose FINISHED runs were stale (re-run or accepted, by the policy)"""
    accepted: int = 0
    killed: int = 0
    """RUNNING runs left by dead sweeps, marked KILLED"""

    def summary(self) -> str:
        """The clauses the sweep's first line adds about dead sweeps and stale runs."""
        parts = []
        if self.killed:
            parts.append(f"{self.killed} RUNNING run(s) of dead sweeps marked KILLED")
        if self.stale:
            parts.append(f"{self.stale} with stale runs "
                         + (f"accepted ({self.accepted} re-tagged)" if self.accepted else "re-run"))
        return "".join(f"; {p}" for p in parts)


def plan(tracker: Any, jobs: Sequence[Any], fingerprints: Mapping[str, str], *, force: bool,
         stale: str, sweep_id: str) -> Plan:
    """Steps 1-3 of the module docstring; raises ``StaleRunsError`` (a ``ValueError``) before
    anything is written when stale runs meet the ``refuse`` policy."""
    finished = tracker.finished_runs()
    current: dict[str, Any] = {}      # run_key -> the newest FINISHED run with the current fingerprint
    stale_runs: dict[str, list] = {}  # run_key -> its FINISHED runs, none with the current fingerprint
    for job in jobs:
        runs = finished.get(job.run_key, [])
        matching = [r for r in runs if r.data.tags.get(FINGERPRINT_TAG) == fingerprints[job.algorithm]]
        if matching:
            current[job.run_key] = newest(matching)
        elif runs:
            stale_runs[job.run_key] = runs
    stale_jobs = [j for j in jobs if j.run_key in stale_runs]
    if stale_jobs and stale == "refuse" and not force:
        raise StaleRunsError(stale_message(stale_jobs, stale_runs))
    out = Plan([], stale=len(stale_jobs))
    # RUNNING runs, read before this sweep started any job and with its lock held (sweeps/lock.py):
    # jobs of a sweep that died
    running = tracker.search("attributes.status = 'RUNNING'")
    out.killed = tracker.kill([r.info.run_id for r in running], f"left RUNNING by a dead sweep; found by {sweep_id}")
    if force:
        out.pending = list(jobs)
        return out
    for job in jobs:
        run = current.get(job.run_key)
        if run is None and job.run_key in stale_runs and stale == "accept":
            run = newest(stale_runs[job.run_key])
            tracker.accept_fingerprint(run, fingerprints[job.algorithm])
            out.accepted += 1
        if run is None:
            out.pending.append(job)
        else:
            tracker.add_membership(run, job)
            out.skipped[job.run_key] = run
    return out

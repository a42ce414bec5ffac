"""What a sweep does between taking the experiment's lock and the fan-out, and how its runs are
created while it runs.

With the sweep lock held (:mod:`sweeps.lock`), :meth:`Resume.plan`

1. computes the current code's fingerprint of every algorithm of the sweep (cached by source
   tree: :mod:`sweeps.fingerprint`), reads the FINISHED runs and splits the jobs' runs into
   current and stale; stale ones stop the sweep before anything is written
   (:class:`~sweeps.fingerprint.StaleRunsError`) unless the policy is ``rerun`` (run them again)
   or ``accept`` (re-tag them, skip them);
2. marks KILLED every RUNNING run of the experiment: no other sweep is writing, so they were
   left by a sweep that died (their jobs run again);
3. skips the jobs with a current FINISHED run (adding figure/preset membership tags), and
   adopts for a job without one a FINISHED run recorded under an older run-key schema whose
   bumps since only added fields the job holds at their old values
   (:func:`sweeps.jobs.legacy_run_keys`), when that run's fingerprint is the current one: the
   same configuration computed by code that behaves the same, re-tagged under the current key
   (:meth:`~sweeps.tracking.Tracker.adopt`) instead of trained again. An older run with
   another fingerprint is left alone and the job runs.

During the fan-out, :class:`RunStarts` creates each job's run when the job starts, and
:meth:`Resume.log_outcome` logs the outcome into it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .fingerprint import FINGERPRINT_TAG, SOURCE_TAG, StaleRunsError, classify, compute_fingerprints, stale_message

__all__ = ["STALE_POLICIES", "Resume", "RunStarts"]

STALE_POLICIES = ("refuse", "rerun", "accept")


class Resume:
    def __init__(self, tracker: Any, context: dict[str, str]):
        self.tracker, self.context = tracker, context
        self.fingerprints: dict[str, str] = {}
        self.source_tree = ""
        self.skipped: dict[str, Any] = {}
        """run_key -> the FINISHED run that stands for the job"""
        self.stale: list = []
        """jobs whose FINISHED runs were stale (re-run or accepted, by the policy)"""
        self.accepted = 0
        self.adopted: dict[int, int] = {}
        """older run-key schema -> runs adopted from it"""
        self.killed = 0
        """RUNNING runs left by dead sweeps, marked KILLED"""
        self.starts: RunStarts | None = None

    def plan(self, jobs: Sequence[Any], *, force: bool, stale: str, runner: str,
             workers: int) -> list:
        """The jobs left to run after steps 1-3; raises ``StaleRunsError`` (a ``ValueError``)
        before anything is written when stale runs meet the ``refuse`` policy."""
        from .backends import run_jobs

        if stale not in STALE_POLICIES:
            raise ValueError(f"stale={stale!r}: valid: {', '.join(STALE_POLICIES)}")
        tracker = self.tracker
        self.fingerprints, self.source_tree = compute_fingerprints(
            [j.algorithm for j in jobs], runner,
            lambda probes: run_jobs(probes, backend="loky", workers=max(1, min(workers, len(probes))),
                                    runner=runner))
        finished = tracker.finished_runs()
        split = classify(jobs, finished, self.fingerprints)
        self.stale = split.stale_jobs(jobs)
        if self.stale and stale == "refuse" and not force:
            raise StaleRunsError(stale_message(jobs, split))
        self.killed = tracker.kill([r.info.run_id for r in tracker.running_runs()],
                                   f"left RUNNING by a dead sweep; found by {self.context['sweeps.sweep_id']}")
        if force:
            return list(jobs)
        pending = []
        for job in jobs:
            run = split.current.get(job.run_key)
            if run is None and job.run_key in split.stale and stale == "accept":
                run = max(split.stale[job.run_key], key=lambda r: r.info.end_time or 0)
                tracker.accept_fingerprint(run, self.fingerprints[job.algorithm])
                self.accepted += 1
            if run is None and job.run_key not in split.stale:
                run = self._adoptable(job, finished)
            if run is None:
                pending.append(job)
            else:
                tracker.add_membership(run, job)
                self.skipped[job.run_key] = run
        return pending

    def _adoptable(self, job: Any, finished: dict[str, list]) -> Any | None:
        """The newest FINISHED run of an older schema that stands for ``job`` (its key there,
        its schema tag, the current fingerprint), adopted; None if there is none."""
        for schema, key in job.legacy_run_keys.items():                    # newest schema first
            runs = [r for r in finished.get(key, ())
                    if r.data.tags.get("schema_version") == str(schema)
                    and r.data.tags.get(FINGERPRINT_TAG) == self.fingerprints[job.algorithm]]
            if runs:
                run = max(runs, key=lambda r: r.info.end_time or 0)
                self.tracker.adopt(run, job, schema)
                self.adopted[schema] = self.adopted.get(schema, 0) + 1
                return run
        return None

    def tags(self, job: Any) -> dict[str, str]:
        return self.tracker.job_tags(job, self.context, {
            FINGERPRINT_TAG: self.fingerprints[job.algorithm], SOURCE_TAG: self.source_tree[:16]})

    def log_outcome(self, job: Any, outcome: dict) -> tuple[str, str, str | None]:
        """Log ``outcome`` into the job's run (created now, at the job's start time, if its
        start was not seen)."""
        run_id = self.starts.logged(job) if self.starts is not None else None
        if run_id is None:
            run_id = self.tracker.create_run(job, self.tags(job), outcome["start_time"])
        return self.tracker.log_outcome(job, outcome, run_id)

    def summary(self) -> str:
        """The clauses the sweep's first line adds about dead sweeps and fingerprints."""
        parts = []
        if self.killed:
            parts.append(f"{self.killed} RUNNING run(s) of dead sweeps marked KILLED")
        if self.adopted:
            parts.append(", ".join(f"{n} run(s) of run-key schema {s}" for s, n in sorted(self.adopted.items()))
                         + " adopted (same configuration, same fingerprint)")
        if self.stale:
            parts.append(f"{len(self.stale)} with stale runs "
                         + (f"accepted ({self.accepted} re-tagged)" if self.accepted else "re-run"))
        return "".join(f"; {p}" for p in parts)


class RunStarts:
    """Creates each job's run, RUNNING, when the job starts. A worker on this file system
    creates the job's episode file in ``progress_dir`` as it starts the job
    (:func:`sweeps.worker.episode_counter`); a thread looks for new files every ``interval``
    seconds and creates their runs, so a run starts at most ``interval`` late. A job whose start
    is not seen (a remote worker, a runner without ``progress``) gets its run when its outcome
    returns, with the job's own start time. Runs created and never logged (the sweep was
    interrupted) are marked KILLED by :meth:`close`."""

    def __init__(self, resume: Resume, jobs: Sequence[Any], progress_dir: str | None,
                 interval: float = 1.0) -> None:
        self.resume, self.folder = resume, Path(progress_dir) if progress_dir else None
        self.waiting = {j.run_key: j for j in jobs}
        self.run_ids: dict[str, str] = {}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = None
        if self.folder is not None:
            self.thread = threading.Thread(target=self._poll, args=(interval,), daemon=True)
            self.thread.start()

    def _poll(self, interval: float) -> None:
        while not self.stop.wait(interval):
            for key in [k for k in list(self.waiting) if (self.folder / k).exists()]:
                try:
                    self._create(key, time.time())
                except Exception:  # noqa: BLE001 - the store hiccuped: created at the outcome
                    pass

    def _create(self, key: str, start: float) -> str | None:
        with self.lock:
            job = self.waiting.pop(key, None)
            if job is not None:
                self.run_ids[key] = self.resume.tracker.create_run(job, self.resume.tags(job), start)
            return self.run_ids.get(key)

    def logged(self, job: Any) -> str | None:
        """The job's run, if its start was seen; from now on it is the caller's to log."""
        with self.lock:
            self.waiting.pop(job.run_key, None)
            return self.run_ids.pop(job.run_key, None)

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join()
        with self.lock:
            self.resume.tracker.kill(list(self.run_ids.values()), "the sweep was interrupted")
            self.run_ids.clear()

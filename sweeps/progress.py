"""Progress while a sweep runs: one small file per job in a folder the workers share with the
sweep, and the sweep's one reader of that folder.

A worker opens the job's file when the job starts (:func:`progress_file`): its first line is the
job's start time (epoch seconds, the worker's clock), then one byte per training episode. The
sweep's :class:`Progress` reads the files of the jobs still out every time the backend waits
(:func:`sweeps.backends.run_stacks` calls :meth:`Progress.poll`, in the sweep's own thread): a new
file is a job that started, whose run is then created with that start time
(:meth:`sweeps.tracking.Recorder.started`); the bytes move the bar. The files only record what
happened, so they change no number, and a write that fails switches the file off instead of
failing the job. Workers that cannot write the sweep's folder (a remote Dask cluster) write
nothing: their runs are created, and their episodes counted, when their outcomes return.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["progress_file", "read_progress_file", "Progress"]


def progress_file(path: Path, start: float) -> Callable[[int, Any], None]:
    """Write ``path`` with the job's ``start`` time (emptied first, so a job retried after a
    pool crash starts over) and return the ``progress(episode, row)`` callback that appends one
    byte per training episode. Best effort: after a failed write it does nothing more."""
    state = {"ok": True}
    try:
        path.write_bytes(f"{start!r}\n".encode())
    except OSError:
        state["ok"] = False

    def progress(episode: int, row: Any) -> None:
        if state["ok"]:
            try:
                with open(path, "ab") as f:
                    f.write(b".")
            except OSError:
                state["ok"] = False
    return progress


def read_progress_file(path: Path) -> tuple[float, int] | None:
    """``(start time [epoch s], training episodes done)`` from a job's file, None while there
    is none (the job has not started, or its worker cannot write here)."""
    try:
        head, sep, episodes = path.read_bytes().partition(b"\n")
        return (float(head), len(episodes)) if sep else None
    except (OSError, ValueError):
        return None


class Progress:
    """The sweep's tqdm bar in training episodes across all workers (runs, for a sweep of
    references only), with an ETA, ``runs=done/total`` and ``failed=``, and the job starts:
    :meth:`poll` reads the files of the jobs not yet returned in ``folder`` and calls
    ``started(job, start)`` once per job whose file appeared; a job that returns counts its
    full episodes (:meth:`returned`)."""

    def __init__(self, jobs: Sequence[Any], folder: str | None, *, bar: bool,
                 started: Callable[[Any, float], None]) -> None:
        from tqdm import tqdm

        from .jobs import training_episodes

        self.folder = Path(folder) if folder else None
        self.started = started
        self.out = {j.run_key: j for j in jobs}  # the jobs not yet returned
        self.seen: set[str] = set()  # the jobs whose start was seen
        self.weights = {j.run_key: training_episodes(j) for j in jobs}
        unit = "episode"
        if not any(self.weights.values()):
            self.weights, unit = {k: 1 for k in self.weights}, "run"
        self.done = self.failed = 0  # weight of the returned jobs; how many failed
        # on a terminal the bar redraws twice a second; into a log (dvc repro, CI) a line every 30 s
        self.bar = tqdm(total=sum(self.weights.values()), unit=unit, desc="sweep", file=sys.stderr,
                        dynamic_ncols=True, disable=not bar or not jobs,
                        mininterval=0.5 if sys.stderr.isatty() else 30.0)

    def poll(self) -> None:
        running = 0
        if self.folder is not None:
            for key, job in list(self.out.items()):
                found = read_progress_file(self.folder / key)
                if found is None:
                    continue
                if key not in self.seen:
                    self.seen.add(key)
                    self.started(job, found[0])
                running += min(found[1], self.weights[key])
        self.bar.update(self.done + running - self.bar.n)
        self.bar.set_postfix(runs=f"{len(self.weights) - len(self.out)}/{len(self.weights)}",
                             failed=self.failed, refresh=False)

    def returned(self, job: Any, ok: bool) -> None:
        if self.out.pop(job.run_key, None) is not None:
            self.done += self.weights[job.run_key]
            self.failed += not ok
        self.poll()

    def close(self) -> None:
        self.bar.close()

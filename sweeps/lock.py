"""One sweep at a time per experiment: the lock a sweep holds from its first read of the store
to its last write, so no two sweeps both find a job unfinished and both run it. A second sweep
stops (exit 2) naming the holder, or waits with ``--wait`` and then resumes. Holding the lock, a
sweep is the experiment's only writer: resume is one read of the FINISHED runs, and a RUNNING
run it finds was left by a dead sweep. One create-if-absent decides, never a clock:

- SQLite file: an exclusive ``flock`` on ``<db>.<experiment id>.sweep-lock``; the OS drops it
  when the holder's process ends, however it ends.
- server or database URI: a registered model ``uavdc.sweep-lock.<experiment id>`` (the store's
  unique constraint on model names admits one creation), deleted when the sweep ends; one left
  by a killed sweep is named to the next, and ``--break-lock`` removes it.

docs/tracking.md, "The sweep lock", has the details.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import sys
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .tracking import TrackingError, pid_alive

__all__ = ["StoreBusy", "sweep_lock", "holder_record", "MODEL_PREFIX"]

MODEL_PREFIX = "uavdc.sweep-lock."
WAIT_POLL_SECONDS = 2.0  # with --wait: how often a waiting sweep tries the lock again


class StoreBusy(TrackingError):
    """Another sweep holds the experiment's lock (the CLI exits 2)."""


def holder_record(sweep_id: str) -> dict[str, str]:
    """Who holds the lock, for the message a second sweep prints."""
    return {"sweep": sweep_id, "pid": str(os.getpid()), "host": socket.gethostname(),
            "since": datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
            "command": " ".join(sys.argv)[:500]}


def _describe(holder: dict[str, str], what: str) -> str:
    if not holder:
        return f"store busy: {what} is held by another sweep"
    text = (f"store busy: {what} is held by sweep {holder.get('pid', '?')} on {holder.get('host', '?')} "
            f"since {holder.get('since', '?')} ({holder.get('command', '')})")
    if holder.get("host") == socket.gethostname() and holder.get("pid", "").isdigit():
        text += f"; that process {'is running' if pid_alive(int(holder['pid'])) else 'no longer exists'}"
    return text


@contextlib.contextmanager
def _file_lock(path: Path, holder: dict[str, str], what: str) -> Iterator[None]:
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)  # the umask decides who may share it
    except OSError as exc:
        raise TrackingError(f"{what}: cannot open the sweep lock {path}: {exc.strerror or exc} "
                            f"(every sweep on this store needs to write beside the database)") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            found = {}
            with contextlib.suppress(OSError, ValueError):  # (being written: no details)
                found = json.loads(path.read_text())
            raise StoreBusy(_describe(found, what)) from None
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(holder).encode())
        yield
    finally:
        os.close(fd)  # closing the descriptor drops the flock


@contextlib.contextmanager
def _model_lock(client: Any, name: str, holder: dict[str, str], what: str) -> Iterator[None]:
    from mlflow.exceptions import MlflowException

    try:
        client.create_registered_model(name, tags=holder,
                                       description="held by a running uavdc sweep; deleted when it ends")
    except MlflowException as exc:
        if exc.error_code != "RESOURCE_ALREADY_EXISTS":  # (a store without a model registry)
            raise TrackingError(f"{what}: cannot create the sweep lock {name!r}: {exc.message}") from None
        found = {}
        with contextlib.suppress(MlflowException):  # (released meanwhile: no details)
            found = dict(client.get_registered_model(name).tags)
        raise StoreBusy(_describe(found, what) + "; if that sweep is dead, run again with --break-lock") from None
    try:
        yield
    finally:
        try:
            client.delete_registered_model(name)
        except Exception as exc:  # noqa: BLE001 - the store is gone: say how to free it later
            print(f"warning: could not release the sweep lock {name!r} ({exc}); the next sweep "
                  f"on this experiment needs --break-lock", file=sys.stderr)


@contextlib.contextmanager
def sweep_lock(tracker: Any, sweep_id: str, *, wait: bool = False, break_lock: bool = False) -> Iterator[None]:
    """Hold ``tracker``'s experiment lock for the ``with`` block; raise :class:`StoreBusy` when
    another sweep holds it (``wait``: say who on stderr, once, and try again every
    :data:`WAIT_POLL_SECONDS` until it is free). ``break_lock`` first deletes a registered-model
    lock left by a dead sweep (an SQLite lock needs no breaking: the OS frees it)."""
    from mlflow.exceptions import MlflowException

    what, db = f"experiment {tracker.experiment!r} in {tracker.uri}", tracker.sqlite_path
    name = MODEL_PREFIX + tracker.experiment_id
    if break_lock and db is None:
        with contextlib.suppress(MlflowException):  # no lock to break: nothing to do
            tracker.client.delete_registered_model(name)
    holder, told = holder_record(sweep_id), False
    with contextlib.ExitStack() as held:
        while True:
            try:
                held.enter_context(_model_lock(tracker.client, name, holder, what) if db is None else
                                   _file_lock(db.with_name(f"{db.name}.{tracker.experiment_id}.sweep-lock"),
                                              holder, what))
                break
            except StoreBusy as busy:
                if not wait:
                    raise
                if not told:
                    print(f"{busy}; waiting (--wait)", file=sys.stderr, flush=True)
                    told = True
                time.sleep(WAIT_POLL_SECONDS)
        yield

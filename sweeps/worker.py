"""What runs inside a worker process (loky or Dask): one job, nothing else.

:func:`execute` never raises for a failing job: it returns an outcome dict with the traceback,
so one bad run cannot take the sweep down, and it never touches MLflow: the parent process logs
every outcome (see :mod:`sweeps.tracking`), so workers need neither a database nor network
access to the tracking server.
"""

from __future__ import annotations

import importlib
import os
import platform
import socket
import time
import traceback
from functools import lru_cache
from typing import Any, Callable

from threadpoolctl import threadpool_limits

__all__ = ["DEFAULT_RUNNER", "execute", "resolve_runner", "worker_versions"]

DEFAULT_RUNNER = "uavdc.training:run"
"""``module:function`` with the signature of ``uavdc.training.run(algorithm, scenario, agent,
seed) -> dict``; tests substitute the stand-ins of ``tests/sweep_runners.py``"""


def resolve_runner(spec: str) -> Callable[..., dict]:
    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"--runner={spec!r}: expected module:function, e.g. {DEFAULT_RUNNER}")
    fn = getattr(importlib.import_module(module), attr, None)
    if not callable(fn):
        raise ValueError(f"--runner={spec!r}: {module} has no function {attr!r}")
    return fn


@lru_cache(maxsize=1)
def worker_versions() -> dict[str, str]:
    """Versions the numbers depend on, as seen by this worker (they may differ from the parent's
    on a cluster)."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for package in ("numpy", "scipy", "torch", "gymnasium", "cvxpy"):
        try:
            out[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    try:
        import uavdc
        out["uavdc"] = getattr(uavdc, "__version__", "unknown")
    except ImportError:
        pass
    return out


def execute(job: Any, runner: str = DEFAULT_RUNNER) -> dict[str, Any]:
    """Run one :class:`sweeps.jobs.Job` with BLAS/OpenMP limited to one thread (torch threads are
    set by the runner from ``agent.torch_threads``). Returns the outcome:
    ``{"run_key", "ok", "result" | None, "error" | None, "traceback" | None, "start_time",
    "end_time" (epoch s), "compute_seconds" (the runner call alone), "host", "pid",
    "versions"}``."""
    result = error = tb = None
    start, t0 = time.time(), time.perf_counter()
    try:
        fn = resolve_runner(runner)  # the first job of a worker pays the imports (harness time)
        start, t0 = time.time(), time.perf_counter()
        with threadpool_limits(limits=1):
            result = fn(job.algorithm, job.scenario, job.agent, job.seed)
        if not isinstance(result, dict):
            raise TypeError(f"runner {runner} returned {type(result).__name__}, expected dict")
    except Exception as exc:  # noqa: BLE001 - a failing job is data, not a crash
        result = None
        error = f"{type(exc).__name__}: {exc}"
        tb = traceback.format_exc()
    compute = time.perf_counter() - t0
    return {"run_key": job.run_key, "ok": error is None, "result": result, "error": error,
            "traceback": tb, "start_time": start, "end_time": time.time(),
            "compute_seconds": compute, "host": socket.gethostname(), "pid": os.getpid(),
            "versions": worker_versions()}

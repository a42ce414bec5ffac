"""What runs inside a worker process (loky or Dask): one job, nothing else.

:func:`execute` never raises for a failing job: it returns an outcome dict with the traceback,
so one bad run cannot take the sweep down, and it never touches MLflow: the parent process logs
every outcome (see :mod:`sweeps.tracking`), so workers need neither a database nor network
access to the tracking server. Given a ``progress_dir``, it records the job's start and
training episodes there (:mod:`sweeps.progress`).
"""

from __future__ import annotations

import importlib
import inspect
import os
import socket
import time
import traceback
from collections.abc import Callable, Sequence
from functools import lru_cache
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from threadpoolctl import threadpool_limits

from uavdc.provenance import NUMERIC_PACKAGES, package_versions

from .progress import progress_file

__all__ = ["DEFAULT_RUNNER", "execute", "execute_stack", "check_runner", "resolve_stack_runner", "accepts_progress"]

DEFAULT_RUNNER = "uavdc.training:run"
"""``module:function`` with the signature of ``uavdc.training.run(algorithm, scenario, agent,
seed) -> dict``; tests substitute the stand-ins of ``tests/sweep_runners.py``"""


def check_runner(spec: str) -> None:
    """``ValueError`` naming ``--runner`` unless it is MODULE:FUNCTION of a module that can be
    found: the sweep's parent fails here, not in every worker (the module is located, not
    imported: the parent never needs torch)."""
    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"--runner={spec!r}: expected MODULE:FUNCTION, e.g. {DEFAULT_RUNNER}")
    try:
        found = find_spec(module)
    except (ImportError, ValueError):
        found = None
    if found is None:
        raise ValueError(f"--runner={spec!r}: module {module!r} not found")


def _runner(spec: str, suffix: str = "") -> Any:
    module, _, attr = spec.partition(":")
    return getattr(importlib.import_module(module), attr + suffix, None)


def resolve_stack_runner(spec: str) -> Callable[..., list] | None:
    """The stacked form of runner ``module:function``: ``module.function_stack(algorithm,
    scenario, agent, seeds) -> [dict | Exception per seed]`` (``uavdc.training.run_stack``),
    or None when the module has none (then a stack runs seed by seed)."""
    fn = _runner(spec, "_stack")
    return fn if callable(fn) else None


@lru_cache(maxsize=1)
def worker_versions() -> dict[str, str]:
    """Versions the numbers depend on, as seen by this worker (they may differ from the parent's
    on a cluster)."""
    return package_versions((*NUMERIC_PACKAGES, "uavdc"))


def accepts_progress(fn: Callable[..., Any]) -> bool:
    """Whether ``fn`` takes a ``progress`` keyword (by name or through ``**kwargs``)."""
    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any((p.name == "progress" and p.kind is not p.POSITIONAL_ONLY)
               or p.kind is p.VAR_KEYWORD for p in params)


def execute(job: Any, runner: str = DEFAULT_RUNNER, progress_dir: str | None = None) -> dict[str, Any]:
    """Run one :class:`sweeps.jobs.Job` with BLAS/OpenMP limited to one thread (torch threads are
    set by the runner from ``agent.torch_threads``); with ``progress_dir``, write its progress
    file and pass the runner its ``progress`` callback if it takes one. Returns the outcome:
    ``{"run_key", "ok", "result" | None, "error" | None, "traceback" | None, "start_time",
    "end_time" (epoch s: the runner call's), "compute_seconds" (the runner call alone), "host",
    "pid", "versions"}``."""
    result = error = tb = None
    start, t0 = time.time(), time.perf_counter()
    try:
        fn = _runner(runner)  # the first job of a worker pays the imports (harness time)
        if not callable(fn):
            raise ValueError(f"--runner={runner!r}: no such function")
        start, t0 = time.time(), time.perf_counter()
        kwargs = {}
        if progress_dir is not None:
            counter = progress_file(Path(progress_dir) / job.run_key, start)
            if accepts_progress(fn):
                kwargs["progress"] = counter
        with threadpool_limits(limits=1):
            result = fn(job.algorithm, job.scenario, job.agent, job.seed, **kwargs)
        if not isinstance(result, dict):
            raise TypeError(f"runner {runner} returned {type(result).__name__}, expected dict")
    except Exception as exc:  # noqa: BLE001 - a failing job is data, not a crash
        result, error, tb = None, f"{type(exc).__name__}: {exc}", traceback.format_exc()
    return _outcome(job, result, error, tb, start, time.time(), time.perf_counter() - t0)


def _outcome(job: Any, result: dict | None, error: str | None, tb: str | None, start: float, end: float,
             compute: float, **extra: Any) -> dict[str, Any]:
    return {"run_key": job.run_key, "ok": error is None, "result": result, "error": error, "traceback": tb,
            "start_time": start, "end_time": end, "compute_seconds": compute, **extra,
            "host": socket.gethostname(), "pid": os.getpid(), "versions": worker_versions()}


def execute_stack(jobs: Sequence[Any], runner: str = DEFAULT_RUNNER,
                  progress_dir: str | None = None) -> list[dict[str, Any]]:
    """Run jobs that differ only in their seed as one stack (one call of the runner's stacked
    form, see :func:`resolve_stack_runner`), or one by one (:func:`execute`) for a single job
    or a runner without one. One outcome per job, in order, shaped as :func:`execute`'s; in a
    stack every job gets the stack's start and end time, ``compute_seconds`` = the stack's
    time / its seeds, and ``stack_size``. A seed that failed gets its own error; the others
    are unaffected."""
    jobs = list(jobs)
    stack_fn = resolve_stack_runner(runner) if len(jobs) > 1 else None
    if stack_fn is None:
        return [execute(job, runner, progress_dir) for job in jobs]
    first = jobs[0]
    kwargs: dict[str, Any] = {}
    start, t0 = time.time(), time.perf_counter()
    if progress_dir is not None:
        counters = [progress_file(Path(progress_dir) / job.run_key, start) for job in jobs]
        if accepts_progress(stack_fn):
            kwargs["progress"] = lambda episode, rows: [c(episode, r) for c, r in zip(counters, rows)]
    try:
        with threadpool_limits(limits=1):
            results = stack_fn(first.algorithm, first.scenario, first.agent, [job.seed for job in jobs], **kwargs)
        if len(results) != len(jobs):
            raise TypeError(f"runner {runner}_stack returned {len(results)} results for {len(jobs)} seeds")
    except Exception as exc:  # noqa: BLE001 - the whole stack failed: every seed records it
        results = [exc] * len(jobs)
    compute = (time.perf_counter() - t0) / len(jobs)
    end = time.time()
    outcomes = []
    for job, result in zip(jobs, results):
        error = tb = None
        if isinstance(result, Exception):
            error, tb = f"{type(result).__name__}: {result}", "".join(traceback.format_exception(result))
            result = None
        elif not isinstance(result, dict):
            error, result = f"runner {runner}_stack returned {type(result).__name__}, expected dict", None
        outcomes.append(_outcome(job, result, error, tb, start, end, compute, stack_size=len(jobs)))
    return outcomes

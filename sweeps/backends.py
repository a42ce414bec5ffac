"""Where jobs run: joblib's loky worker processes on this machine, or a Dask cluster through
joblib's dask backend.

:func:`run_jobs` yields ``(job, outcome)`` in completion order while the workers go on, so the
parent logs each run as soon as it is done. A worker process that dies (segfault, OOM kill)
breaks the pool: the jobs not yet returned run again in a fresh pool, and the job that breaks
it is found and recorded as failed (see :func:`run_jobs`).

Dask and local tracking stores (see :func:`check_tracking_for_cluster`): the parent logs every
run, so workers never touch the store; still, a sweep whose workers are on other machines must
record to a tracking server, and a ``sqlite:``/``file:`` URI is refused for it.
"""

from __future__ import annotations

import ipaddress
import os
import socket
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any
from urllib.parse import urlsplit

from .tracking import is_server_uri
from .worker import DEFAULT_RUNNER, execute_stack, resolve_stack_runner

__all__ = ["BACKENDS", "BackendError", "run_jobs", "stack_jobs", "dask_client", "scheduler_host",
           "is_loopback", "check_tracking_for_cluster", "capped_workers", "oversubscription_warning"]

BACKENDS = ("loky", "dask")


class BackendError(RuntimeError):
    """The execution backend cannot be used (unreachable scheduler, ...)."""


def capped_workers(requested: int, jobs: int) -> int:
    """Worker processes to start: ``--workers`` but never more than there are jobs (at least 1),
    so a sweep with 3 jobs left does not start 16 processes that each import torch."""
    return max(1, min(requested, jobs))


def oversubscription_warning(requested: int, cpus: int | None = None) -> str | None:
    """A warning when ``--workers`` exceeds this machine's CPU count (``os.cpu_count()``), else
    None. More processes than cores change no result (every job is single-threaded and seeded)
    but each run takes longer, and the sweep as a whole no less."""
    cpus = os.cpu_count() if cpus is None else cpus
    if cpus is None or requested <= cpus:
        return None
    return (f"warning: --workers={requested} exceeds the {cpus} CPUs of this machine "
            f"(os.cpu_count()): the workers will share cores, each run will take longer and the "
            f"sweep no less; consider --workers {cpus}")


def scheduler_host(address: str) -> str:
    """``tcp://10.0.0.5:8786`` -> ``10.0.0.5``; ``inproc://...`` -> ``localhost``."""
    if address.startswith("inproc://"):
        return "localhost"
    parts = urlsplit(address if "://" in address else f"tcp://{address}")
    return parts.hostname or ""


def is_loopback(host: str) -> bool:
    if host in ("localhost", "ip6-localhost"):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_tracking_for_cluster(tracking_uri: str, scheduler: str | None,
                               worker_addresses: Iterable[str] = ()) -> None:
    """Refuse a local tracking store (``sqlite:``, ``file:``, a path) for a sweep that is not
    confined to this machine: a scheduler address, or any worker address, that is not loopback.
    (A scheduler bound to 127.0.0.1 can only have workers on this host.)"""
    if is_server_uri(tracking_uri):
        return
    remote = [a for a in ([scheduler] if scheduler else []) + list(worker_addresses)
              if not is_loopback(scheduler_host(a))]
    if remote:
        raise ValueError(
            f"--tracking-uri={tracking_uri}: a local store cannot record a sweep on remote Dask "
            f"workers ({', '.join(remote)}); start a tracking server (mlflow server --host 0.0.0.0 "
            f"--port 5000 --backend-store-uri sqlite:///mlflow.db --artifacts-destination "
            f"./mlartifacts) and pass --tracking-uri http://HOST:5000")


def probe_scheduler(address: str, timeout: float, security: Any = None) -> None:
    """Fail within ``timeout`` seconds unless a Dask scheduler completes the handshake at
    ``address`` (``distributed.Client``'s own timeout covers the TCP connect but not the
    handshake, so a port that accepts and never answers would hang it). ``security``: the
    ``distributed.security.Security`` a ``tls://`` address needs (None: Dask's config)."""
    import asyncio

    from distributed.comm import connect
    from distributed.security import Security

    connection_args = (security or Security()).get_connection_args("client")

    async def handshake() -> None:
        comm = await connect(address, timeout=timeout, **connection_args)
        await comm.close()

    try:
        asyncio.run(asyncio.wait_for(handshake(), timeout))
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise BackendError(f"--scheduler={address}: Dask scheduler unreachable within {timeout:g} s "
                           f"({type(exc).__name__}: {exc or 'no handshake'}). Start one with "
                           f"`dask scheduler` and workers with `dask worker {address}`.") from None


@contextmanager
def dask_client(scheduler: str | None, workers: int, timeout: float,
                security: Any = None) -> Iterator[Any]:
    """A ``distributed.Client`` on ``scheduler``, or on a loopback ``LocalCluster`` of
    ``workers`` single-threaded processes when no scheduler is given.

    ``security``: a ``distributed.security.Security`` (TLS certificates, docs/cluster.md) for a
    ``tls://`` scheduler, or for the LocalCluster, which then speaks TLS too; None: Dask's own
    configuration (``distributed.comm.tls.*``; plain ``tcp://`` unless it says otherwise). A
    scheduler whose security does not match refuses the handshake: ``BackendError``."""
    from distributed import Client, LocalCluster

    cluster = None
    try:
        if scheduler is None:
            tls = {} if security is None else {"security": security, "protocol": "tls"}
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None, **tls)
            address = cluster.scheduler_address
        else:
            probe_scheduler(scheduler, timeout, security)
            address = scheduler
        try:
            client = Client(address, timeout=timeout, security=security)
        except (OSError, TimeoutError) as exc:
            raise BackendError(f"--scheduler={scheduler}: Dask scheduler unreachable within "
                               f"{timeout:g} s ({exc}). Start one with `dask scheduler` and "
                               f"workers with `dask worker {scheduler}`.") from None
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def worker_addresses(client: Any) -> list[str]:
    try:
        info = client.scheduler_info(n_workers=-1)  # newer distributed lists 5 by default
    except TypeError:
        info = client.scheduler_info()
    return list(info.get("workers", {}))


def _crashed(job: Any, exc: BaseException) -> dict[str, Any]:
    import time

    now = time.time()
    return {"run_key": job.run_key, "ok": False, "result": None,
            "error": f"worker pool failed on this job (did its process die?): {type(exc).__name__}: {exc}",
            "traceback": None,
            "start_time": now, "end_time": now, "compute_seconds": 0.0,
            "host": socket.gethostname(), "pid": None, "versions": {}}


THREAD_ENV = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                     "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")}
"""set in every loky worker before it imports numpy or torch (each job also calls
``threadpool_limits(1)`` itself, which covers Dask workers)"""


def _loky_executor(workers: int) -> Any:
    from joblib.externals.loky import get_reusable_executor

    return get_reusable_executor(max_workers=workers, timeout=300, env=THREAD_ENV)


def _loky_round(units: list, workers: int, runner: str, progress_dir: str | None) -> Iterator[list[dict]]:
    """All of ``units`` (tuples of jobs, each one stack) on joblib's loky process pool
    (``joblib.externals.loky``, the executor joblib's loky backend drives). It is used
    directly rather than through ``joblib.Parallel`` because ``Parallel(n_jobs=1)`` runs in the
    calling process: here every stack runs in a worker process whatever ``--workers`` is, so
    a dying job never takes the sweep with it and the parent never imports torch. Yields each
    unit's outcomes as it comes back, then raises the pool's error if some did not."""
    from concurrent.futures import as_completed

    executor = _loky_executor(workers)
    # the executor hands units to free workers in submission order (the caller's schedule)
    futures = [executor.submit(execute_stack, unit, runner, progress_dir) for unit in units]
    error: BaseException | None = None
    drained = False
    try:
        for future in as_completed(futures):
            if future.exception() is None:
                yield future.result()
            else:
                error = error or future.exception()
        drained = True
    finally:
        if not drained:  # interrupted or closed early: leave no job running behind the sweep
            executor.shutdown(wait=False, kill_workers=True)  # (fails the queued futures too)
    if error is not None:
        raise error


def _dask_round(units: list, runner: str, progress_dir: str | None) -> Iterator[list[dict]]:
    """All of ``units`` on the active ``distributed.Client`` through joblib's dask backend."""
    from joblib import Parallel, delayed, parallel_config

    with parallel_config(backend="dask"):
        yield from Parallel(n_jobs=-1, return_as="generator_unordered", batch_size=1)(
            delayed(execute_stack)(unit, runner, progress_dir) for unit in units)


def stack_jobs(jobs: Iterable[Any], stack_size: int) -> list[tuple[Any, ...]]:
    """Group ``jobs`` into stacks for the seed-stacked trainer: learning jobs that differ only
    in their seed (same algorithm, scenario, agent configuration and preset), at most
    ``stack_size`` seeds each, in increasing seed order; heuristic references and everything
    with ``stack_size`` 1 stay alone. Stacks come in the order of their first job in
    ``jobs`` (the caller's longest-first schedule: the seeds of a group cost alike)."""
    from uavdc.algorithms import get_algorithm

    if isinstance(stack_size, bool) or not isinstance(stack_size, int) or stack_size < 1:
        raise ValueError(f"--stack-size={stack_size!r}: must be an integer >= 1")
    groups: dict[Any, list] = {}
    for job in jobs:
        learns = stack_size > 1 and get_algorithm(job.algorithm).learner is not None
        key = (job.algorithm, job.scenario, job.agent, job.preset) if learns else ("single", job.run_key)
        groups.setdefault(key, []).append(job)
    units = []
    for members in groups.values():
        members = sorted(members, key=lambda j: j.seed)
        units += [tuple(members[i:i + stack_size]) for i in range(0, len(members), stack_size)]
    return units


def run_jobs(jobs: Iterable[Any], *, backend: str = "loky", workers: int = 2,
             runner: str = DEFAULT_RUNNER, progress_dir: str | None = None,
             stack_size: int = 1) -> Iterator[tuple[Any, dict]]:
    """Run ``jobs`` (started in the given order) and yield ``(job, outcome)`` as each completes.
    ``backend="dask"`` needs an active ``distributed.Client`` (see :func:`dask_client`); its
    parallelism is the cluster's. ``progress_dir``: a folder the workers can write, where each
    job counts its training episodes (:func:`sweeps.worker.episode_counter`); None for none.
    ``stack_size`` > 1: jobs that differ only in their seed train as one stack of at most that
    many seeds in one process (:func:`stack_jobs`), when the runner has a stacked form
    (:func:`sweeps.worker.resolve_stack_runner`); a stack's outcomes arrive together.

    A broken pool (a worker died) costs only the stacks it was running: what is left runs
    again in a fresh pool; if a pool breaks before returning anything, the next stacks run one
    at a time until the one that breaks it is found; a stack of several seeds that breaks a
    pool alone is split into single seeds, and a single job that does is recorded as failed,
    and the rest goes back to running in parallel."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend={backend!r}: valid: {', '.join(BACKENDS)}")
    jobs = list(jobs)
    if stack_size > 1 and resolve_stack_runner(runner) is None:
        stack_size = 1                                   # a runner without a stacked form
    pending = {unit[0].run_key: unit for unit in stack_jobs(jobs, stack_size)}
    isolate = False
    while pending:
        batch = [next(iter(pending.values()))] if isolate else list(pending.values())
        progressed = False
        rounds = (_loky_round(batch, workers, runner, progress_dir) if backend == "loky"
                  else _dask_round(batch, runner, progress_dir))
        crash: Exception | None = None
        try:
            for outcomes in rounds:
                progressed = True
                unit = pending.pop(outcomes[0]["run_key"])
                yield from zip(unit, outcomes)
        except Exception as exc:  # noqa: BLE001 - the pool broke, not a job (jobs never raise)
            crash = exc
        finally:
            rounds.close()
        if crash is None:
            continue
        if len(batch) == 1:
            unit = batch[0]
            if unit[0].run_key in pending:
                del pending[unit[0].run_key]
                if len(unit) == 1:
                    yield unit[0], _crashed(unit[0], crash)
                else:                                    # find the seed that breaks it
                    pending = {**{job.run_key: (job,) for job in unit}, **pending}
                    continue
            isolate = False
        elif not progressed:
            isolate = True

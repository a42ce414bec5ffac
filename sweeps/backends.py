"""Stage 4 of a sweep: where the stacks run. joblib's loky worker processes on this machine, or
a Dask cluster (a ``distributed.Client``).

:func:`run_stacks` yields ``(job, outcome)`` in completion order while the workers go on, so the
sweep records each run as soon as it is done, and calls the sweep back while it waits (the
progress poller, :class:`sweeps.progress.Progress`). A worker process that dies (segfault, OOM
kill) breaks the pool: the stacks not yet returned run again in a fresh pool, and the job that
breaks it is found and recorded as failed.

Dask and local tracking stores (see :func:`check_tracking_for_cluster`): the sweep's own process
records every run, so workers never touch the store; still, a sweep whose workers are on other
machines must record to a tracking server, and a ``sqlite:``/``file:`` URI is refused for it.
"""

from __future__ import annotations

import ipaddress
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from contextlib import ExitStack, contextmanager
from typing import Any
from urllib.parse import urlsplit

from .tracking import is_server_uri
from .worker import DEFAULT_RUNNER, execute_stack

__all__ = ["BACKENDS", "BackendError", "run_stacks", "dask_client", "is_local",
           "check_tracking_for_cluster", "capped_workers", "warn_if_oversubscribed"]

BACKENDS = ("loky", "dask")


class BackendError(RuntimeError):
    """The execution backend cannot be used (unreachable scheduler, ...)."""


def capped_workers(requested: int, jobs: int) -> int:
    """Worker processes to start: ``--workers`` but never more than there are jobs (at least 1),
    so a sweep with 3 jobs left does not start 16 processes that each import torch."""
    return max(1, min(requested, jobs))


def warn_if_oversubscribed(requested: int) -> None:
    """Warn on stderr when ``--workers`` exceeds this machine's CPU count (``os.cpu_count()``).
    More processes than cores change no result (every job is single-threaded and seeded) but
    each run takes longer, and the sweep as a whole no less."""
    cpus = os.cpu_count()
    if cpus is not None and requested > cpus:
        print(f"warning: --workers={requested} exceeds the {cpus} CPUs of this machine (os.cpu_count()): "
              f"the workers will share cores, each run will take longer and the sweep no less; "
              f"consider --workers {cpus}", file=sys.stderr)


def is_local(address: str) -> bool:
    """Whether a Dask address (``tcp://127.0.0.1:8786``, ``inproc://...``, ``HOST:PORT``) is on
    this host: a loopback address or name."""
    if address.startswith("inproc://"):
        return True
    host = urlsplit(address if "://" in address else f"tcp://{address}").hostname or ""
    try:
        return host in ("localhost", "ip6-localhost") or ipaddress.ip_address(host).is_loopback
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
              if not is_local(a)]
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
        raise _unreachable(address, timeout, f"{type(exc).__name__}: {exc or 'no handshake'}") from None


def _unreachable(address: str | None, timeout: float, why: str) -> BackendError:
    return BackendError(f"--scheduler={address}: Dask scheduler unreachable within {timeout:g} s ({why}). "
                        f"Start one with `dask scheduler` and workers with `dask worker {address}`.")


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

    with ExitStack() as stack:
        if scheduler is None:
            tls = {} if security is None else {"security": security, "protocol": "tls"}
            address = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                dashboard_address=None, **tls)).scheduler_address
        else:
            probe_scheduler(scheduler, timeout, security)
            address = scheduler
        try:
            client = Client(address, timeout=timeout, security=security)
        except (OSError, TimeoutError) as exc:
            raise _unreachable(scheduler, timeout, str(exc)) from None
        with client:
            yield client


def worker_addresses(client: Any) -> list[str]:
    try:
        info = client.scheduler_info(n_workers=-1)  # newer distributed lists 5 by default
    except TypeError:
        info = client.scheduler_info()
    return list(info.get("workers", {}))


def _crashed(job: Any, exc: BaseException) -> dict[str, Any]:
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
    """joblib's loky process pool (the executor joblib's loky backend drives), used directly
    rather than through ``joblib.Parallel``, whose ``n_jobs=1`` runs in the calling process: here
    every stack runs in a worker process whatever ``--workers`` is, so a dying job never takes
    the sweep with it and the sweep's process never imports torch. It hands stacks to free
    workers in submission order (the longest-first schedule)."""
    from joblib.externals.loky import get_reusable_executor

    return get_reusable_executor(max_workers=workers, timeout=300, env=THREAD_ENV)


def run_stacks(stacks: Sequence[tuple[Any, ...]], *, runner: str = DEFAULT_RUNNER, workers: int = 1,
               client: Any = None, progress_dir: str | None = None, idle: Callable[[], None] | None = None,
               interval: float = 0.5) -> Iterator[tuple[Any, dict]]:
    """Run ``stacks`` (tuples of jobs, :func:`sweeps.jobs.stack_jobs`; started in the given
    order) on ``workers`` loky processes, or on Dask's ``client``, and yield ``(job, outcome)``
    as each stack completes (:func:`sweeps.worker.execute_stack`: a stack's outcomes arrive
    together). ``progress_dir``: a folder the workers can write (:mod:`sweeps.progress`), None
    for none; ``idle()`` is called at least every ``interval`` seconds while the stacks run.

    A broken pool (a worker died) costs only the stacks it was running: what is left runs
    again in a fresh pool; if a pool breaks before returning anything, the next stacks run one
    at a time until the one that breaks it is found; a stack of several seeds that breaks a
    pool alone is split into single seeds, and a single job that does is recorded as failed,
    and the rest goes back to running in parallel. Closing the iterator early (an interrupted
    sweep) stops the workers."""
    pending = {stack[0].run_key: stack for stack in stacks}
    alone = False
    while pending:
        batch = list(pending.values())[:1] if alone else list(pending.values())
        # both executors' futures are concurrent.futures ones; Dask's parallelism is the
        # cluster's, and pure=False makes a stack resubmitted after a crash a new task
        pool = _loky_executor(workers) if client is None else client.get_executor(pure=False)
        futures = {pool.submit(execute_stack, stack, runner, progress_dir): stack for stack in batch}
        broke: BaseException | None = None
        returned = False
        try:
            while futures:
                done = wait(futures, timeout=interval, return_when=FIRST_COMPLETED).done
                if idle is not None:
                    idle()
                for future in done:
                    stack = futures.pop(future)
                    if future.exception() is None:     # jobs never raise: an exception is the pool's
                        returned = True
                        del pending[stack[0].run_key]
                        yield from zip(stack, future.result())
                    else:
                        broke = broke or future.exception()
        finally:
            if futures:          # interrupted or closed early: leave no job running behind the sweep
                pool.shutdown(wait=False, **({"kill_workers": True} if client is None else {}))
        if broke is None:
            continue
        if len(batch) > 1:
            alone = not returned
            continue
        (stack,) = batch
        del pending[stack[0].run_key]
        if len(stack) > 1:                               # find the seed that breaks it
            pending = {**{job.run_key: (job,) for job in stack}, **pending}
        else:
            yield stack[0], _crashed(stack[0], broke)
            alone = False

"""``python -m sweeps.run FIGURE``: a figure's grid x algorithms x seeds as a job list, run over
worker processes, every run recorded in MLflow, resumable, exported as CSV at the end.

Order of work, so bad input or an unusable store fails before any job starts:

1. expand the job list (:func:`sweeps.jobs.expand_jobs`: figures, preset, seeds, algorithms,
   grid and ``--set`` values are all validated here); ``--dry-run`` prints it and stops;
2. check that the results folder (``results/<preset>/``, or ``--results-dir``) can be written;
   open the tracking store and the experiment in this process (:class:`sweeps.tracking.Tracker`;
   a server is probed first), connect the Dask scheduler if asked;
3. take the experiment's sweep lock (:mod:`sweeps.lock`; another sweep holding it: exit 2, or
   ``--wait``), then skip jobs with a FINISHED run of the same ``run_key`` (unless ``--force``;
   :mod:`sweeps.resume`);
4. fan out (:func:`sweeps.backends.run_jobs`) longest job first
   (:func:`sweeps.jobs.longest_first`), the seeds of one algorithm and grid point as one stack
   (``--stack-size``, default 10: the seed-stacked trainer, :func:`uavdc.training.train_stack`),
   on at most as many workers as stacks; each job's run is created when it starts and logged
   when its stack returns; the bar counts
   training episodes across all workers, fed by the workers
   while they run (:class:`sweeps.worker.ProgressFiles`);
5. export the figures' CSVs, print a table, exit 1 if any job failed or the export failed.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field
from importlib.util import find_spec
from pathlib import Path
from statistics import mean
from typing import Any, TextIO

from uavdc.config import PRESETS
from uavdc.overrides import parse_overrides

from .backends import (
    BACKENDS,
    BackendError,
    capped_workers,
    check_tracking_for_cluster,
    dask_client,
    is_loopback,
    oversubscription_warning,
    run_jobs,
    scheduler_host,
    stack_jobs,
    worker_addresses,
)
from .export import check_results_dir, export_figures, results_dir_for
from .figures import FIGURES, resolve_figures
from .jobs import Job, expand_jobs, longest_first, parse_grid, training_episodes
from .tracking import (
    DEFAULT_EXPERIMENT,
    Tracker,
    TrackingError,
    default_tracking_uri,
    describe_error,
    root_cause_line,
    sweep_context,
)
from .worker import DEFAULT_RUNNER, ProgressFiles, resolve_stack_runner

__all__ = ["SweepReport", "sweep", "check_options", "tls_security", "main", "build_parser"]


@dataclass
class SweepReport:
    """What one invocation did. Times in seconds (wall clock, this process)."""

    jobs: list[Job]
    skipped: dict[str, Any] = field(default_factory=dict)
    """run_key -> the FINISHED run found before fan-out"""
    finished: dict[str, dict] = field(default_factory=dict)
    """run_key -> {"run_id", "metrics", "compute_seconds"} for runs this sweep finished"""
    failed: dict[str, dict] = field(default_factory=dict)
    """run_key -> {"run_id", "error"}"""
    setup_seconds: float = 0.0
    """start of :func:`sweep` to the fan-out (store, experiment, resume query)"""
    run_seconds: float = 0.0
    """fan-out to the last run logged"""
    first_result_seconds: float | None = None
    """fan-out to the first outcome back (pool start, imports, first job)"""
    log_seconds: float = 0.0
    """time this process spent logging outcomes to MLflow, all runs together"""
    export_seconds: float = 0.0
    exported: dict[Path, int] = field(default_factory=dict)
    export_error: str | None = None
    """why the tables could not be written (the runs are in the store: a rerun only exports)"""
    results_dir: Path | None = None
    workers: int = 0
    """worker processes started (``--workers`` capped at the pending jobs; 0 if none pending)"""
    order: list[str] = field(default_factory=list)
    """run_keys of the pending jobs in the order they were handed to the workers"""
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        return not self.failed and not self.interrupted and self.export_error is None


class _EpisodeBar:
    """The sweep's tqdm bar in training episodes across all workers, with an ETA: a thread
    polls the workers' episode files every ``interval`` seconds; a job that returns counts its
    full episodes (jobs that report nothing, e.g. on remote Dask workers or with a runner that
    takes no ``progress``, move the bar when they end). Only references to run: counts runs."""

    def __init__(self, jobs: Sequence[Job], progress_dir: str | None, *, enabled: bool,
                 interval: float = 0.5) -> None:
        from tqdm import tqdm

        self.weights = {j.run_key: training_episodes(j) for j in jobs}
        unit = "episode"
        if not any(self.weights.values()):
            self.weights, unit = {k: 1 for k in self.weights}, "run"
        self.files = ProgressFiles(Path(progress_dir)) if progress_dir else None
        self.returned: set[str] = set()
        self.failed = 0
        self.lock = threading.Lock()
        # on a terminal the bar redraws twice a second; into a log (dvc repro, CI) a line every 30 s
        self.bar = tqdm(total=sum(self.weights.values()), unit=unit, desc="sweep", file=sys.stderr,
                        dynamic_ncols=True, disable=not enabled or not jobs,
                        mininterval=0.5 if sys.stderr.isatty() else 30.0)
        self.stop = threading.Event()
        self.thread = None
        if self.files is not None and not self.bar.disable:
            self.thread = threading.Thread(target=self._poll, args=(interval,), daemon=True)
            self.thread.start()
        self.refresh()

    def _poll(self, interval: float) -> None:
        while not self.stop.wait(interval):
            self.refresh()

    def refresh(self) -> None:
        with self.lock:
            running = [k for k in self.weights if k not in self.returned]
            seen = self.files.episodes(running) if self.files is not None else {}
            done = sum(self.weights[k] for k in self.returned) + sum(
                min(n, self.weights[k]) for k, n in seen.items())
            self.bar.update(done - self.bar.n)
            self.bar.set_postfix(runs=f"{len(self.returned)}/{len(self.weights)}",
                                 failed=self.failed, refresh=False)

    def job_returned(self, run_key: str, ok: bool) -> None:
        with self.lock:
            self.returned.add(run_key)
            self.failed += not ok
        self.refresh()

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join()
        self.bar.close()


SUMMARY_HEADER = ("mean over each algorithm's finished and skipped runs: SDC [Gbit], energy efficiency "
                  "[Gbit/J], Jain index; compute [s] per run finished now")


def _table(report: SweepReport) -> str:
    """The sweep's summary: a header naming the units, then one row per algorithm (the metrics
    arrive in bit and bit/J, as the runs record them, and are shown in Gbit and Gbit/J)."""
    from .tracking import GBIT

    rows = [("algorithm", "jobs", "skipped", "finished", "failed", "SDC [Gbit]", "EE [Gbit/J]", "Jain",
             "compute [s]")]
    formats = {"sdc": (GBIT, "{:.1f}"), "energy_efficiency": (GBIT, "{:.2f}"), "jain": (1.0, "{:.3f}")}
    for algorithm in dict.fromkeys(j.algorithm for j in report.jobs):
        keys = [j.run_key for j in report.jobs if j.algorithm == algorithm]
        done = [report.finished[k] for k in keys if k in report.finished]
        metrics = [d["metrics"] for d in done] + [report.skipped[k].data.metrics for k in keys
                                                  if k in report.skipped]
        cells = []
        for name, (scale, fmt) in formats.items():
            values = [m.get(name) for m in metrics]
            values = [v for v in values if v is not None]
            cells.append(fmt.format(mean(values) / scale) if values else "-")
        rows.append((algorithm, str(len(keys)), str(sum(k in report.skipped for k in keys)),
                     str(len(done)), str(sum(k in report.failed for k in keys)), *cells,
                     f"{mean(d['compute_seconds'] for d in done):.2f}" if done else "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join([SUMMARY_HEADER, *lines])


DEFAULT_STACK_SIZE = 10
"""seeds trained together per process (``--stack-size``): the paper preset's 10 seeds of a grid point"""


def check_options(*, workers: int, backend: str, scheduler: str | None, connect_timeout: float,
                  runner: str) -> None:
    """The execution options, checked before anything is opened (``ValueError`` naming them)."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers={workers!r}: must be an integer >= 1")
    if backend not in BACKENDS:
        raise ValueError(f"--backend={backend!r}: valid: {', '.join(BACKENDS)}")
    if scheduler is not None and backend != "dask":
        raise ValueError(f"--scheduler={scheduler}: needs --backend dask")
    if not connect_timeout > 0:
        raise ValueError(f"--connect-timeout={connect_timeout!r}: must be > 0")
    _check_runner(runner)


def _check_runner(spec: str) -> None:
    """Fail in the parent, not in every worker, for a runner that cannot be found (the module is
    located, not imported: the parent never needs torch)."""
    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"--runner={spec!r}: expected MODULE:FUNCTION, e.g. {DEFAULT_RUNNER}")
    try:
        found = find_spec(module)
    except (ImportError, ValueError):
        found = None
    if found is None:
        raise ValueError(f"--runner={spec!r}: module {module!r} not found")


def tls_security(*, ca_file: str | None, cert: str | None, key: str | None, backend: str,
                 scheduler: str | None) -> Any:
    """The ``distributed.security.Security`` of ``--tls-ca-file``/``--tls-cert``/``--tls-key``
    (docs/cluster.md), checked before anything is opened (``ValueError`` naming the option);
    None when none is given: Dask's configuration (``distributed.comm.tls.*``) then applies.
    The same certificate serves every role, so a loopback LocalCluster speaks TLS with it too."""
    given = {"--tls-ca-file": ca_file, "--tls-cert": cert, "--tls-key": key}
    if not any(given.values()):
        if scheduler is not None and scheduler.startswith("tls://"):
            from distributed.security import Security

            if Security().get_connection_args("client").get("ssl_context") is None:
                raise ValueError(f"--scheduler={scheduler}: a tls:// scheduler needs "
                                 f"--tls-ca-file and --tls-cert (or Dask's distributed.comm.tls "
                                 f"configuration); see docs/cluster.md")
        return None
    named = ", ".join(f"{flag}={path}" for flag, path in given.items() if path)
    if backend != "dask":
        raise ValueError(f"{named}: TLS secures a Dask cluster; needs --backend dask")
    for flag in ("--tls-ca-file", "--tls-cert"):
        if not given[flag]:
            raise ValueError(f"{named}: give {flag} too (the CA that signed the cluster's "
                             f"certificates, and this client's certificate)")
    for flag, path in given.items():
        if path and not Path(path).is_file():
            raise ValueError(f"{flag}={path}: no such file")
    if scheduler is not None and not scheduler.startswith("tls://"):
        raise ValueError(f"--scheduler={scheduler}: with TLS options the address must be "
                         f"tls://HOST:PORT")
    from distributed.security import Security

    roles = {f"tls_{role}_{part}": path for role in ("client", "scheduler", "worker")
             for part, path in (("cert", cert), ("key", key)) if path}
    return Security(tls_ca_file=ca_file, require_encryption=True, **roles)


def sweep(figures: Sequence[str], *, preset: str = "paper", seeds: int | None = None,
          first_seed: int = 0,
          algorithms: Sequence[str] | None = None, grid: Sequence[Any] | None = None,
          overrides: dict[str, Any] | None = None, workers: int = 2, backend: str = "loky",
          scheduler: str | None = None, tracking_uri: str | None = None,
          experiment: str = DEFAULT_EXPERIMENT, results_dir: Path | None = None,
          force: bool = False, connect_timeout: float = 5.0, runner: str = DEFAULT_RUNNER,
          stale: str = "refuse", wait: bool = False, break_lock: bool = False,
          progress: bool = True, out: TextIO | None = None, security: Any = None,
          stack_size: int = DEFAULT_STACK_SIZE) -> SweepReport:
    """Run a sweep (see the module docstring). ``security``: the Dask TLS settings
    (:func:`tls_security`), None for Dask's own configuration. Raises ``ValueError`` for bad input
    (an unwritable results folder included) and :class:`TrackingError` / :class:`BackendError` for an unusable
    store or scheduler, all before any job starts; a failing job does not raise, it is in
    ``report.failed``, and a failed export is in ``report.export_error``."""
    t0 = time.perf_counter()
    out = out or sys.stdout
    check_options(workers=workers, backend=backend, scheduler=scheduler,
                  connect_timeout=connect_timeout, runner=runner)
    stack_jobs([], stack_size)  # validates --stack-size
    jobs = expand_jobs(figures, preset, seeds=seeds, algorithms=algorithms, grid=grid,
                       overrides=overrides, first_seed=first_seed)
    names = resolve_figures(figures)
    uri = tracking_uri or default_tracking_uri()
    if backend == "dask":
        check_tracking_for_cluster(uri, scheduler)
    report = SweepReport(jobs)
    report.results_dir = check_results_dir(results_dir_for(jobs[0].preset, results_dir))
    local_workers = backend == "loky" or scheduler is None  # --workers starts the processes
    warning = oversubscription_warning(workers) if local_workers else None
    if warning:
        print(warning, file=sys.stderr)

    with ExitStack() as stack:
        tracker = Tracker(uri, experiment, timeout=connect_timeout)
        if backend == "dask":  # (before the resume query: an unreachable scheduler fails fast)
            # a LocalCluster of at most one worker per job
            client = stack.enter_context(dask_client(scheduler, capped_workers(workers, len(jobs)),
                                                     connect_timeout, security))
            check_tracking_for_cluster(uri, scheduler, worker_addresses(client))
        from .lock import sweep_lock
        from .resume import Resume, RunStarts  # fingerprints, stale runs, run creation

        context = sweep_context(backend)
        # the experiment is this sweep's from here to its last write (sweeps/lock.py)
        stack.enter_context(sweep_lock(tracker, context["sweeps.sweep_id"], wait=wait,
                                       break_lock=break_lock))
        resume = Resume(tracker, context)
        pending = resume.plan(jobs, force=force, stale=stale, runner=runner, workers=workers)
        report.skipped = resume.skipped
        pending = longest_first(pending)
        if resolve_stack_runner(runner) is None:
            stack_size = 1                          # a runner without a stacked form
        units = stack_jobs(pending, stack_size)     # the seeds of a grid point train as one stack
        report.order = [j.run_key for unit in units for j in unit]
        if local_workers:
            report.workers = capped_workers(workers, len(units)) if pending else 0
        where = scheduler or (f"a local Dask cluster of {report.workers}" if backend == "dask"
                              else f"{report.workers} loky worker(s)")
        print(f"sweep {','.join(names)} preset={jobs[0].preset}: {len(jobs)} jobs, "
              f"{len(report.skipped)} already finished, {len(pending)} to run"
              + (f" in {len(units)} stack(s) of <= {stack_size} seeds" if stack_size > 1 and pending else "")
              + f" on {where}; "
              f"tracking {uri} experiment {experiment!r}"
              + resume.summary(), file=out)
        report.setup_seconds = time.perf_counter() - t0

        t1 = time.perf_counter()
        # episode files (the bar, and the job starts that create the runs): only where the
        # workers share this file system (loky, local Dask)
        progress_dir = (stack.enter_context(tempfile.TemporaryDirectory(prefix="uavdc-progress-"))
                        if pending and (scheduler is None or is_loopback(scheduler_host(scheduler)))
                        else None)
        resume.starts = RunStarts(resume, pending, progress_dir)
        stack.callback(resume.starts.close)  # runs started and never logged end KILLED
        bar = _EpisodeBar(pending, progress_dir, enabled=progress)
        outcomes = run_jobs([j for unit in units for j in unit], backend=backend,
                            workers=report.workers or 1, runner=runner, progress_dir=progress_dir,
                            stack_size=stack_size)
        try:
            for job, outcome in outcomes:
                t_log = time.perf_counter()
                if report.first_result_seconds is None:
                    report.first_result_seconds = t_log - t1
                try:
                    run_id, status, error = resume.log_outcome(job, outcome)
                except Exception as exc:  # noqa: BLE001 - the store refused the run itself
                    run_id, status, error = None, "FAILED", f"tracking store: {describe_error(exc)}"
                report.log_seconds += time.perf_counter() - t_log
                if status == "FINISHED":
                    ev = outcome["result"]["eval"]
                    report.finished[job.run_key] = {
                        "run_id": run_id, "compute_seconds": outcome["compute_seconds"],
                        "metrics": {k: ev.get(k) for k in ("sdc", "energy_efficiency", "jain")}}
                else:
                    report.failed[job.run_key] = {"run_id": run_id, "error": error,
                                                  "traceback": outcome.get("traceback")}
                bar.job_returned(job.run_key, status == "FINISHED")
        except KeyboardInterrupt:
            report.interrupted = True
        finally:
            outcomes.close()  # interrupted: stop the workers (finished runs are all logged)
            bar.close()
            report.run_seconds = time.perf_counter() - t1
            # export what has finished, after failures and interruptions too
            t_export = time.perf_counter()
            try:
                report.exported = export_figures(tracker, names, jobs[0].preset, report.results_dir)
            except Exception as exc:  # noqa: BLE001 - never hide the sweep's own outcome
                report.export_error = f"{type(exc).__name__}: {exc}"
            report.export_seconds = time.perf_counter() - t_export

    print(_table(report), file=out)
    for key, info in report.failed.items():
        job = next(j for j in jobs if j.run_key == key)
        print(f"FAILED {job.name} run_key={key[:12]} run_id={info['run_id']}: "
              f"{_failure_line(info)}", file=out)
    print(f"{len(report.finished)} finished, {len(report.failed)} failed, {len(report.skipped)} "
          f"skipped in {report.setup_seconds + report.run_seconds:.1f} s"
          + ("; interrupted" if report.interrupted else ""), file=out)
    for path, rows in report.exported.items():
        print(f"  {path} ({rows} rows)", file=out)
    if report.export_error:
        print(f"error: export to {report.results_dir} failed: {report.export_error}\n"
              f"  the runs are recorded in {uri} (experiment {experiment!r}): run the same command "
              f"again (finished runs are skipped, so it only exports), or python -m sweeps.export "
              f"{' '.join(names)} --preset {jobs[0].preset} --results-dir DIR", file=sys.stderr)
    return report


def _failure_line(info: dict) -> str:
    """One line for a failed job: the error's first line and, for a chained exception, its root
    cause (from the traceback when the worker sent one)."""
    error = (info.get("error") or "").strip()
    first = error.splitlines()[0] if error else ""
    root = root_cause_line(info.get("traceback"))
    line = first if not root or root in first else f"{first} (root cause: {root})"
    return line if len(line) <= 400 else line[:397] + "..."


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.run", description=__doc__.split("\n\n")[0],
        epilog="Examples:\n  python -m sweeps.run fig_antenna --preset quick\n"
               "  python -m sweeps.run all --preset smoke --dry-run\n"
               "  python -m sweeps.run fig_power --backend dask --scheduler tcp://10.0.0.5:8786 "
               "--tracking-uri http://10.0.0.5:5000",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("figures", nargs="+", metavar="FIGURE",
                        help=f"one or more of {', '.join(FIGURES)}, or all")
    parser.add_argument("--preset", default="paper", help=f"one of {', '.join(PRESETS)} (default: paper)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds 0..N-1 (default, or 0: the preset's; paper 10)")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="start the seeds here instead of 0 (tuning studies: keep them off "
                             "the evaluation seeds 0..N-1; export them with --experiment and "
                             "--results-dir of their own)")
    parser.add_argument("--algorithms", default=None,
                        help="comma list replacing every figure's algorithms and references "
                             "(default: rla,alo,ddqn_alo,fbs and the heuristic references "
                             "random,greedy; rla for fig_trajectory)")
    parser.add_argument("--grid", default=None, help="comma list replacing the x values of the one "
                        "grid figure asked for, e.g. --grid 10,20,60 for fig_antenna")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
                        help="change a Scenario field (--set num_slots=20) or, with the agent. "
                             "prefix, an AgentConfig field (--set agent.episodes=50) of the preset; "
                             "values are JSON or a bare string, the syntax of python -m uavdc "
                             "(repeatable); runs are tagged preset <name>-<hash>")
    parser.add_argument("--workers", type=int, default=2, help="loky processes, or LocalCluster "
                        "workers for --backend dask without --scheduler, at most one per job "
                        "(default: 2)")
    parser.add_argument("--stack-size", type=int, default=DEFAULT_STACK_SIZE, metavar="S",
                        help="train the seeds of one algorithm and grid point together, at most S "
                             "per process (the seed-stacked trainer: a seed's numbers do not "
                             "depend on its stack); 1: one seed per process (default: "
                             f"{DEFAULT_STACK_SIZE})")
    parser.add_argument("--backend", choices=BACKENDS, default="loky", help="default: loky")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="Dask scheduler, tcp://HOST:PORT or, with the --tls-* options, "
                             "tls://HOST:PORT (with --backend dask; default: a loopback "
                             "LocalCluster)")
    parser.add_argument("--tls-ca-file", default=None, metavar="PEM",
                        help="TLS to the Dask cluster (with --backend dask and a tls:// "
                             "--scheduler, docs/cluster.md): the CA certificate that signed the "
                             "cluster's certificates")
    parser.add_argument("--tls-cert", default=None, metavar="PEM",
                        help="this client's TLS certificate (may hold its key too)")
    parser.add_argument("--tls-key", default=None, metavar="PEM",
                        help="the key of --tls-cert, when not in that file")
    parser.add_argument("--tracking-uri", default=None,
                        help="MLflow tracking URI (default: sqlite:///<project root>/mlflow.db)")
    parser.add_argument("--experiment", default=DEFAULT_EXPERIMENT, help="default: %(default)s")
    parser.add_argument("--results-dir", type=Path, default=None,
                        help="folder for the tables (default: <project root>/results/<preset>, "
                             "e.g. results/quick; studies give their own)")
    parser.add_argument("--force", action="store_true", help="rerun jobs that already have a FINISHED run")
    stale = parser.add_mutually_exclusive_group()
    stale.add_argument("--rerun-stale", action="store_true",
                       help="rerun jobs whose FINISHED runs were made by code with another "
                            "behavioural fingerprint (default: stop with exit 2 and list them)")
    stale.add_argument("--accept-stale", action="store_true",
                       help="keep such runs: re-tag them with the current fingerprint and skip them")
    parser.add_argument("--wait", action="store_true",
                        help="when another sweep holds the experiment (store busy), wait for it "
                             "to end, then resume (default: exit 2 and say who holds it)")
    parser.add_argument("--break-lock", action="store_true",
                        help="first remove the experiment's sweep lock on a server or database "
                             "store, left by a sweep that died (check it is gone first)")
    parser.add_argument("--dry-run", action="store_true", help="print the job list (JSON lines), run nothing")
    parser.add_argument("--connect-timeout", type=float, default=5.0,
                        help="seconds to reach the tracking server or scheduler (default: %(default)s)")
    parser.add_argument("--runner", default=DEFAULT_RUNNER, metavar="MODULE:FUNCTION",
                        help="function that runs one job (default: %(default)s)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _terminate(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if __name__ == "__main__":  # the CLI: SIGTERM (a batch scheduler's stop) ends like Ctrl-C,
        signal.signal(signal.SIGTERM, _terminate)  # exporting what finished

    def fail(message: str) -> int:
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        return 2

    try:
        algorithms = ([a.strip() for a in args.algorithms.split(",") if a.strip()]
                      if args.algorithms is not None else None)
        grid = parse_grid(args.grid) if args.grid is not None else None
        overrides = parse_overrides(args.overrides)
        security = tls_security(ca_file=args.tls_ca_file, cert=args.tls_cert, key=args.tls_key,
                                backend=args.backend, scheduler=args.scheduler)
        if args.dry_run:
            check_options(workers=args.workers, backend=args.backend, scheduler=args.scheduler,
                          connect_timeout=args.connect_timeout, runner=args.runner)
            jobs = expand_jobs(args.figures, args.preset, seeds=args.seeds or None, algorithms=algorithms,
                               grid=grid, overrides=overrides, first_seed=args.first_seed)
            try:
                for job in jobs:
                    print(json.dumps(job.to_json()))
                sys.stdout.flush()
            except BrokenPipeError:  # `| head`: stop quietly
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 0
            shared = sum(len(j.figures) > 1 for j in jobs)
            warning = (oversubscription_warning(args.workers)
                       if args.backend == "loky" or args.scheduler is None else None)
            if warning:
                print(warning, file=sys.stderr)
            print(f"{len(jobs)} jobs ({shared} shared by several figures); at most "
                  f"{capped_workers(args.workers, len(jobs))} worker(s)", file=sys.stderr)
            return 0
        report = sweep(args.figures, preset=args.preset, seeds=args.seeds or None,
                       first_seed=args.first_seed, algorithms=algorithms,
                       grid=grid, overrides=overrides, workers=args.workers, backend=args.backend,
                       scheduler=args.scheduler, tracking_uri=args.tracking_uri,
                       experiment=args.experiment, results_dir=args.results_dir, force=args.force,
                       connect_timeout=args.connect_timeout, runner=args.runner,
                       stale="rerun" if args.rerun_stale else "accept" if args.accept_stale else "refuse",
                       wait=args.wait, break_lock=args.break_lock,
                       progress=not args.no_progress, security=security, stack_size=args.stack_size)
    except (ValueError, TrackingError, BackendError) as exc:
        return fail(str(exc))
    if not report.interrupted:
        where_things_are(report, args.tracking_uri or default_tracking_uri(), args.experiment)
    if report.interrupted:
        return 130
    return 0 if report.ok else 1


UI_PORT = 5000
"""the port of ``mlflow ui`` (its default) in the command the sweep prints"""


def where_things_are(report: SweepReport, uri: str, experiment: str, out: TextIO | None = None) -> None:
    """The end of the CLI: draw the figures of the exported tables beside them (the report's
    drawing, :func:`reports.build.draw_figures`), then print where the tables and figures are and
    how to open the runs in the MLflow UI. A figure that cannot be drawn is a warning: the runs
    and the tables, which decide the exit status, are unaffected."""
    out = out or sys.stdout
    tables = list(report.exported)
    figures: list[Path] = []
    if tables:
        try:
            from reports.build import draw_figures

            figures = draw_figures(report.results_dir, [Path(p).stem for p in tables])
        except Exception as exc:  # noqa: BLE001 - a drawing problem never hides the sweep's outcome
            print(f"warning: the figures were not drawn: {type(exc).__name__}: {exc}\n"
                  f"  draw them with python -m reports.build --results {report.results_dir} "
                  f"--out DIR", file=sys.stderr)
    for path in tables:
        print(f"table:  {path}", file=out)
    for path in figures:
        print(f"figure: {path}", file=out)
    for line in ui_lines(uri, experiment):
        print(line, file=out)


def ui_lines(uri: str, experiment: str) -> list[str]:
    """How to see the runs of ``experiment`` in ``uri``: the ``mlflow ui`` command for a local
    store, and the URL of the experiment's training runs view (``sweeps.tracking.runs_view_url``;
    without its ``workflowType`` MLflow 3.18 opens the GenAI page)."""
    import shlex

    from .tracking import is_server_uri, runs_view_url

    experiment_id = _experiment_id(uri, experiment)
    if experiment_id is None:
        return [f"runs:   experiment {experiment!r} in {uri}"]
    if uri.split(":", 1)[0].lower() == "databricks":
        return [f"runs:   experiment {experiment!r} (id {experiment_id}) in the Databricks workspace"]
    if is_server_uri(uri):
        return [f"runs:   open {runs_view_url(uri, experiment_id)}"]
    return [f"runs:   mlflow ui --backend-store-uri {shlex.quote(uri)} --port {UI_PORT}",
            f"        then open {runs_view_url(f'http://127.0.0.1:{UI_PORT}', experiment_id)}"]


def _experiment_id(uri: str, experiment: str) -> str | None:
    try:
        from mlflow import MlflowClient

        found = MlflowClient(tracking_uri=uri).get_experiment_by_name(experiment)
    except Exception:  # noqa: BLE001 - only a hint: the store was usable a moment ago
        return None
    return None if found is None else found.experiment_id


if __name__ == "__main__":
    sys.exit(main())

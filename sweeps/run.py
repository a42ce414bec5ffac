"""``python -m sweeps.run FIGURE``: a figure's grid x algorithms x seeds as a job list, run over
worker processes, every run recorded in MLflow, resumable, exported as CSV at the end.

:func:`sweep` is a pipeline the job list flows through once, each stage a module with one job:

1. expand the job list (:func:`sweeps.jobs.expand_jobs`: figures, preset, seeds, algorithms,
   grid and ``--set`` values are all validated here, with the options in :class:`SweepOptions`);
   ``--dry-run`` prints it and stops; the results folder must be writable, the tracking store
   (:class:`sweeps.tracking.Tracker`, a server probed first) and a Dask scheduler usable;
2. drop the jobs already done (:func:`sweeps.resume.plan`), holding the experiment's sweep lock
   (:mod:`sweeps.lock`; another sweep holding it: exit 2, or ``--wait``), by run key and
   behavioural fingerprint (:mod:`sweeps.fingerprint`), unless ``--force``;
3. group the rest into stacks, longest first (:func:`sweeps.jobs.longest_first`,
   :func:`sweeps.jobs.stack_jobs`: the seeds of one algorithm and grid point, ``--stack-size``);
4. run the stacks on the backend (:func:`sweeps.backends.run_stacks`: loky or Dask), while one
   poller reads the workers' progress files (:class:`sweeps.progress.Progress`: the bar, and the
   job starts);
5. record each job as its run (:class:`sweeps.tracking.Recorder`: created when the job starts,
   the outcome logged when its stack returns, FAILED with its error if it raised);
6. export the figures' CSVs (:func:`sweeps.export.export_figures`), print a table, exit 1 if any
   job failed or the export failed.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass, field, fields
from pathlib import Path
from statistics import mean
from typing import Any, TextIO

from uavdc.algorithms import FIGURE_ALGORITHMS, REFERENCE_ALGORITHMS
from uavdc.config import PRESETS
from uavdc.overrides import parse_overrides

from . import resume
from .backends import (
    BACKENDS,
    BackendError,
    capped_workers,
    check_tracking_for_cluster,
    dask_client,
    is_local,
    run_stacks,
    warn_if_oversubscribed,
    worker_addresses,
)
from .export import check_results_dir, default_results_dir, export_figures, store_arguments
from .figures import resolve_figures
from .fingerprint import compute_fingerprints
from .jobs import Job, expand_jobs, longest_first, parse_grid, stack_jobs
from .lock import sweep_lock
from .progress import Progress
from .tracking import (
    DEFAULT_EXPERIMENT,
    GBIT,
    Recorder,
    Tracker,
    TrackingError,
    default_tracking_uri,
    is_server_uri,
    root_cause_line,
    runs_view_url,
    sweep_context,
)
from .worker import DEFAULT_RUNNER, check_runner, resolve_stack_runner

__all__ = ["SweepOptions", "SweepReport", "sweep", "dry_run", "options_from_args", "tls_security", "main",
           "build_parser"]

DEFAULT_STACK_SIZE = 10
"""seeds trained together per process (``--stack-size``): the paper preset's 10 seeds of a grid point"""


@dataclass(frozen=True)
class SweepOptions:
    """What to sweep and how: the command line's options, checked at construction (``ValueError``
    naming the option) before anything is opened."""

    figures: Sequence[str]
    # -- the job list (sweeps.jobs.expand_jobs) ---------------------------------------------
    preset: str = "paper"
    seeds: int | None = None
    """seeds first_seed.. first_seed + seeds - 1; None: the preset's"""
    first_seed: int = 0
    algorithms: Sequence[str] | None = None
    """replaces every figure's algorithms and references; None: the figures' own"""
    grid: Sequence[Any] | None = None
    """replaces the x values of the one grid figure asked for"""
    overrides: dict[str, Any] = field(default_factory=dict)
    """``"scenario.f"`` / ``"agent.f"`` -> value (``--set``)"""
    # -- where it runs ----------------------------------------------------------------------
    workers: int = 2
    backend: str = "loky"
    scheduler: str | None = None
    """a Dask scheduler's address; None with dask: a loopback LocalCluster"""
    security: Any = None
    """the Dask TLS settings (:func:`tls_security`); None: Dask's own configuration"""
    stack_size: int = DEFAULT_STACK_SIZE
    runner: str = DEFAULT_RUNNER
    connect_timeout: float = 5.0
    """seconds to reach the tracking server or the scheduler"""
    # -- where it is recorded ---------------------------------------------------------------
    tracking_uri: str | None = None
    """None: sqlite:///<project root>/mlflow.db"""
    experiment: str = DEFAULT_EXPERIMENT
    results_dir: Path | None = None
    """None: <project root>/results/<preset label>"""
    wait: bool = False
    break_lock: bool = False
    # -- what counts as done ----------------------------------------------------------------
    force: bool = False
    stale: str = "refuse"
    """FINISHED runs of another fingerprint: refuse, rerun or accept"""
    progress: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ValueError(f"--workers={self.workers!r}: must be an integer >= 1")
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend={self.backend!r}: valid: {', '.join(BACKENDS)}")
        if self.scheduler is not None and self.backend != "dask":
            raise ValueError(f"--scheduler={self.scheduler}: needs --backend dask")
        if not self.connect_timeout > 0:
            raise ValueError(f"--connect-timeout={self.connect_timeout!r}: must be > 0")
        if self.stale not in resume.STALE_POLICIES:
            raise ValueError(f"stale={self.stale!r} (--rerun-stale / --accept-stale): valid: "
                             f"{', '.join(resume.STALE_POLICIES)}")
        stack_jobs([], self.stack_size)  # validates --stack-size
        check_runner(self.runner)

    def jobs(self) -> list[Job]:
        """Stage 1: the job list (``ValueError`` naming the bad value)."""
        return expand_jobs(self.figures, self.preset, seeds=self.seeds, algorithms=self.algorithms,
                           grid=self.grid, overrides=self.overrides, first_seed=self.first_seed)

    @property
    def local_workers(self) -> bool:
        """Whether ``--workers`` starts the processes (loky, or a Dask LocalCluster)."""
        return self.backend == "loky" or self.scheduler is None


@dataclass
class SweepReport:
    """What one invocation did. Times in seconds (wall clock, this process)."""

    jobs: list[Job]
    skipped: dict[str, Any] = field(default_factory=dict)
    """run_key -> the FINISHED run found before fan-out"""
    finished: dict[str, dict] = field(default_factory=dict)
    """run_key -> {"run_id", "metrics", "compute_seconds"} for runs this sweep finished"""
    failed: dict[str, dict] = field(default_factory=dict)
    """run_key -> {"run_id", "error", "traceback"}"""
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
    """worker processes started (``--workers`` capped at the pending stacks; 0 if none pending)"""
    order: list[str] = field(default_factory=list)
    """run_keys of the pending jobs in the order they were handed to the workers"""
    interrupted: bool = False

    @property
    def ok(self) -> bool:
        return not self.failed and not self.interrupted and self.export_error is None

    def add(self, job: Job, outcome: dict, run_id: str | None, status: str, error: str | None) -> None:
        if status == "FINISHED":
            ev = outcome["result"]["eval"]
            self.finished[job.run_key] = {"run_id": run_id, "compute_seconds": outcome["compute_seconds"],
                                          "metrics": {k: ev.get(k) for k in ("sdc", "energy_efficiency", "jain")}}
        else:
            self.failed[job.run_key] = {"run_id": run_id, "error": error, "traceback": outcome.get("traceback")}


def sweep(options: SweepOptions, out: TextIO | None = None) -> SweepReport:
    """Run a sweep (the stages of the module docstring), printing to ``out`` (default stdout).
    Raises ``ValueError`` for bad input (an unwritable results folder included) and
    :class:`TrackingError` / :class:`BackendError` for an unusable store or scheduler, all before
    any job starts; a failing job does not raise, it is in ``report.failed``, and a failed export
    is in ``report.export_error``."""
    t0, out, opts = time.perf_counter(), out or sys.stdout, options
    jobs = opts.jobs()                                                              # 1. expand
    names, preset = resolve_figures(opts.figures), jobs[0].preset
    uri = opts.tracking_uri or default_tracking_uri()
    if opts.backend == "dask":
        check_tracking_for_cluster(uri, opts.scheduler)
    report = SweepReport(jobs, results_dir=check_results_dir(default_results_dir(preset, opts.results_dir)))
    if opts.local_workers:
        warn_if_oversubscribed(opts.workers)

    with ExitStack() as stack:
        tracker = Tracker(uri, opts.experiment, timeout=opts.connect_timeout)
        client = None
        if opts.backend == "dask":  # (before the resume query: an unreachable scheduler fails fast)
            client = stack.enter_context(dask_client(opts.scheduler, capped_workers(opts.workers, len(jobs)),
                                                     opts.connect_timeout, opts.security))
            check_tracking_for_cluster(uri, opts.scheduler, worker_addresses(client))
        context = sweep_context(opts.backend)
        # the experiment is this sweep's from here to its last write (sweeps/lock.py)
        stack.enter_context(sweep_lock(tracker, context["sweeps.sweep_id"], wait=opts.wait,
                                       break_lock=opts.break_lock))
        fingerprints, tree = compute_fingerprints(
            [j.algorithm for j in jobs], opts.runner,
            lambda probes: run_stacks([(p,) for p in probes], runner=opts.runner,
                                      workers=capped_workers(opts.workers, len(probes))))
        plan = resume.plan(tracker, jobs, fingerprints, force=opts.force, stale=opts.stale,  # 2. drop done
                           sweep_id=context["sweeps.sweep_id"])
        report.skipped = plan.skipped
        stack_size = opts.stack_size if resolve_stack_runner(opts.runner) is not None else 1
        stacks = stack_jobs(longest_first(plan.pending), stack_size)                # 3. stacks
        report.order = [j.run_key for s in stacks for j in s]
        if opts.local_workers:
            report.workers = capped_workers(opts.workers, len(stacks)) if stacks else 0
        where = opts.scheduler or (f"a local Dask cluster of {report.workers}" if client is not None
                                   else f"{report.workers} loky worker(s)")
        print(f"sweep {','.join(names)} preset={preset}: {len(jobs)} jobs, "
              f"{len(report.skipped)} already finished, {len(plan.pending)} to run"
              + (f" in {len(stacks)} stack(s) of <= {stack_size} seeds" if stack_size > 1 and stacks else "")
              + f" on {where}; tracking {uri} experiment {opts.experiment!r}" + plan.summary(), file=out)
        report.setup_seconds = time.perf_counter() - t0

        t1 = time.perf_counter()
        # the progress files: only where the workers share this file system (loky, local Dask)
        progress_dir = (stack.enter_context(tempfile.TemporaryDirectory(prefix="uavdc-progress-"))
                        if stacks and (opts.scheduler is None or is_local(opts.scheduler))
                        else None)
        recorder = Recorder(tracker, context, fingerprints, tree)                       # 5. record
        stack.callback(recorder.close)
        progress = Progress(plan.pending, progress_dir, bar=opts.progress, started=recorder.started)
        outcomes = run_stacks(stacks, runner=opts.runner, workers=report.workers or 1,    # 4. run
                              client=client, progress_dir=progress_dir, idle=progress.poll)
        try:
            for job, outcome in outcomes:
                t_log = time.perf_counter()
                if report.first_result_seconds is None:
                    report.first_result_seconds = t_log - t1
                run_id, status, error = recorder.log(job, outcome)
                report.add(job, outcome, run_id, status, error)
                report.log_seconds += time.perf_counter() - t_log
                progress.returned(job, status == "FINISHED")
        except KeyboardInterrupt:
            report.interrupted = True
        finally:
            outcomes.close()  # interrupted: stop the workers (finished runs are all logged)
            progress.close()
            report.run_seconds = time.perf_counter() - t1
            t_export = time.perf_counter()                                          # 6. export
            try:  # what has finished, after failures and interruptions too
                report.exported = export_figures(tracker, names, preset, report.results_dir)
            except Exception as exc:  # noqa: BLE001 - never hide the sweep's own outcome
                report.export_error = f"{type(exc).__name__}: {exc}"
            report.export_seconds = time.perf_counter() - t_export
    print_summary(report, out)
    if report.export_error:
        print(f"error: export to {report.results_dir} failed: {report.export_error}\n"
              f"  the runs are recorded in {uri} (experiment {opts.experiment!r}): run the same command "
              f"again (finished runs are skipped, so it only exports), or python -m sweeps.export "
              f"{' '.join(names)} --preset {preset} --results-dir DIR", file=sys.stderr)
    return report


def print_summary(report: SweepReport, out: TextIO) -> None:
    """The table per algorithm, a line per failed job, the counts and the tables written."""
    print(_table(report), file=out)
    jobs = {j.run_key: j for j in report.jobs}
    for key, info in report.failed.items():
        print(f"FAILED {jobs[key].name} run_key={key[:12]} run_id={info['run_id']}: "
              f"{_failure_line(info)}", file=out)
    print(f"{len(report.finished)} finished, {len(report.failed)} failed, {len(report.skipped)} "
          f"skipped in {report.setup_seconds + report.run_seconds:.1f} s"
          + ("; interrupted" if report.interrupted else ""), file=out)
    for path, rows in report.exported.items():
        print(f"  {path} ({rows} rows)", file=out)


SUMMARY_HEADER = ("mean over each algorithm's finished and skipped runs: SDC [Gbit], energy efficiency "
                  "[Gbit/J], Jain index; compute [s] per run finished now")


def _table(report: SweepReport) -> str:
    """The sweep's summary: a header naming the units, then one row per algorithm (the metrics
    arrive in bit and bit/J, as the runs record them, and are shown in Gbit and Gbit/J)."""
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
            values = [m[name] for m in metrics if m.get(name) is not None]
            cells.append(fmt.format(mean(values) / scale) if values else "-")
        rows.append((algorithm, str(len(keys)), str(sum(k in report.skipped for k in keys)),
                     str(len(done)), str(sum(k in report.failed for k in keys)), *cells,
                     f"{mean(d['compute_seconds'] for d in done):.2f}" if done else "-"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join([SUMMARY_HEADER, *lines])


def _failure_line(info: dict) -> str:
    """One line for a failed job: the error's first line and, for a chained exception, its root
    cause (from the traceback when the worker sent one)."""
    error = (info.get("error") or "").strip()
    first = error.splitlines()[0] if error else ""
    root = root_cause_line(info.get("traceback"))
    line = first if not root or root in first else f"{first} (root cause: {root})"
    return line if len(line) <= 400 else line[:397] + "..."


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


def _comma_list(text: str) -> list[str]:
    return [item.strip() for item in text.split(",") if item.strip()]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m sweeps.run", description=__doc__.split("\n\n")[0],
        epilog="Examples:\n  python -m sweeps.run fig_antenna --preset quick\n"
               "  python -m sweeps.run all --preset smoke --dry-run\n"
               "  python -m sweeps.run fig_power --backend dask --scheduler tcp://10.0.0.5:8786 "
               "--tracking-uri http://10.0.0.5:5000",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    store_arguments(parser)
    parser.add_argument("--preset", default="paper", help=f"one of {', '.join(PRESETS)} (default: paper)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds 0..N-1 (default, or 0: the preset's; paper 10)")
    parser.add_argument("--first-seed", type=int, default=0,
                        help="start the seeds here instead of 0 (tuning studies: keep them off "
                             "the evaluation seeds 0..N-1; export them with --experiment and "
                             "--results-dir of their own)")
    parser.add_argument("--algorithms", default=None, type=_comma_list,
                        help="comma list replacing every figure's algorithms and references "
                             f"(default: each figure's own, e.g. {','.join(FIGURE_ALGORITHMS)} and the "
                             f"heuristic references {','.join(REFERENCE_ALGORITHMS)}; rla for fig_trajectory)")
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
    parser.add_argument("--force", action="store_true", help="rerun jobs that already have a FINISHED run")
    stale = parser.add_mutually_exclusive_group()
    stale.add_argument("--rerun-stale", dest="stale", action="store_const", const="rerun", default="refuse",
                       help="rerun jobs whose FINISHED runs were made by code with another "
                            "behavioural fingerprint (default: stop with exit 2 and list them)")
    stale.add_argument("--accept-stale", dest="stale", action="store_const", const="accept",
                       help="keep such runs: re-tag them with the current fingerprint and skip them")
    parser.add_argument("--wait", action="store_true",
                        help="when another sweep holds the experiment (store busy), wait for it "
                             "to end, then resume (default: exit 2 and say who holds it)")
    parser.add_argument("--break-lock", action="store_true",
                        help="first remove the experiment's sweep lock on a server or database "
                             "store, left by a sweep that died (check it is gone first)")
    parser.add_argument("--dry-run", action="store_true", help="print the job list (JSON lines), run nothing")
    parser.add_argument("--runner", default=DEFAULT_RUNNER, metavar="MODULE:FUNCTION",
                        help="function that runs one job (default: %(default)s)")
    parser.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    return parser


def options_from_args(args: argparse.Namespace) -> SweepOptions:
    """The :class:`SweepOptions` of parsed command-line arguments (``ValueError`` naming the
    option that is wrong)."""
    given = {f.name: getattr(args, f.name) for f in fields(SweepOptions) if hasattr(args, f.name)}
    return SweepOptions(**{
        **given, "seeds": args.seeds or None, "overrides": parse_overrides(args.overrides),
        "grid": parse_grid(args.grid) if args.grid is not None else None,
        "security": tls_security(ca_file=args.tls_ca_file, cert=args.tls_cert, key=args.tls_key,
                                 backend=args.backend, scheduler=args.scheduler)})


def dry_run(options: SweepOptions) -> int:
    """``--dry-run``: the job list as JSON lines on stdout, a count and the worker cap on stderr."""
    jobs = options.jobs()
    try:
        for job in jobs:
            print(json.dumps(job.to_json()))
        sys.stdout.flush()
    except BrokenPipeError:  # `| head`: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if options.local_workers:
        warn_if_oversubscribed(options.workers)
    print(f"{len(jobs)} jobs ({sum(len(j.figures) > 1 for j in jobs)} shared by several figures); at "
          f"most {capped_workers(options.workers, len(jobs))} worker(s)", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if argv is None:  # the CLI (python -m or the uavdc-sweep script): SIGTERM (a batch scheduler's
        signal.signal(signal.SIGTERM, signal.default_int_handler)  # stop) ends like Ctrl-C, exporting what finished

    try:
        options = options_from_args(args)
        if args.dry_run:
            return dry_run(options)
        report = sweep(options)
    except (ValueError, TrackingError, BackendError) as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    if report.interrupted:
        return 130
    where_things_are(report, args.tracking_uri or default_tracking_uri(), args.experiment)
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

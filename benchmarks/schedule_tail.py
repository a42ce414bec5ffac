"""The idle tail of a sweep under the old job order (expansion order) and longest-first.

    python -m benchmarks.schedule_tail results/paper/fig_jain.csv [--workers 2] [--algorithms rla,alo]
    python -m benchmarks.schedule_tail --real fig_jain --preset smoke [--workers 2]
    python -m benchmarks.schedule_tail --tracking [URI] [--experiment uavdc] [--min-runs 20]

From a results table with ``train_seconds`` and ``eval_seconds`` per run (what ``sweeps.export``
writes), the figure's jobs are rebuilt (:func:`sweeps.jobs.expand_jobs` for the table's figure
and preset, matched to the rows by ``run_key``), each given its measured duration, and handed
to ``--workers`` simulated workers as the loky pool does: the next job in the order goes to the
first worker that is free. Printed per order: the makespan, and the idle tail, the time from the
first worker running out of work to the last job ending (with 2 workers: the time one worker is
idle while the other runs). The lower bound is max(total / workers, longest job).

``--real``: runs the figure's jobs (a tiny preset: smoke) through :func:`sweeps.backends.run_stacks`
twice, expansion order then longest-first, and reads the tail from the workers' own start and
end times (per process). Nothing is logged to MLflow. Wall-clock ratios on a shared machine
drift; the simulation is the number to quote, the real run a check that the order reaches the
pool.

``--tracking``: no simulation, no runs: the tail every sweep in a tracking store (default: the
project's ``mlflow.db``) actually had, from its FINISHED runs' recorded end times (the worker's
own clock) grouped by the sweep process (tag ``sweeps.sweep_id``) and worker (``worker_pid``).
A sweep that was interrupted, or resumed with fewer jobs than workers, shows a tail that says
nothing about the order.
"""

from __future__ import annotations

import argparse
import heapq
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sweeps.jobs import Job, estimated_cost, expand_jobs, longest_first
from sweeps.tracking import DEFAULT_EXPERIMENT, Tracker, TrackingError, default_tracking_uri


def simulate(durations: Sequence[float], workers: int) -> tuple[float, float]:
    """List scheduling of ``durations`` (in the given order) on ``workers`` identical workers:
    returns ``(makespan, idle tail)``, the tail being makespan minus the time the first worker
    finds nothing left to take."""
    free_at = [0.0] * workers  # heap of the times each worker becomes free [s]
    for d in durations:
        heapq.heappush(free_at, heapq.heappop(free_at) + d)
    return max(free_at), max(free_at) - min(free_at)


def idle_tail(last_end_by_worker: Mapping[Any, float]) -> float:
    """How long the first worker to run out of jobs waited for the last one: the spread of
    the workers' final end times; NaN with one worker."""
    ends = list(last_end_by_worker.values())
    return max(ends) - min(ends) if len(ends) > 1 else float("nan")


def jobs_with_durations(table: pd.DataFrame) -> list[tuple[Job, float]]:
    """The table's jobs in expansion order, each with its measured train + eval seconds."""
    figures, presets = table["figure"].unique(), table["preset"].unique()
    if len(figures) != 1 or len(presets) != 1:
        raise ValueError(f"expected one figure and one preset, got {list(figures)} / {list(presets)}")
    seeds = sorted(int(s) for s in table["seed"].unique())
    jobs = expand_jobs([figures[0]], str(presets[0]), seeds=max(seeds) + 1,
                       algorithms=sorted(table["algorithm"].unique()))
    seconds = dict(zip(table["run_key"], table["train_seconds"].fillna(0) + table["eval_seconds"].fillna(0)))
    matched = [(job, float(seconds[job.run_key])) for job in jobs if job.run_key in seconds]
    if len(matched) != len(table):
        raise ValueError(f"{len(table) - len(matched)} of {len(table)} rows match no job of "
                         f"{figures[0]} on {presets[0]} (configuration changed since the export?)")
    return matched


def report(name: str, durations: list[float], workers: int) -> str:
    makespan, tail = simulate(durations, workers)
    return f"{name:<22} makespan {makespan:9.1f} s   idle tail {tail:8.1f} s"


def from_table(path: Path, workers: int, algorithms: list[str] | None = None) -> None:
    table = pd.read_csv(path)
    if algorithms:
        table = table[table["algorithm"].isin(algorithms)]
        if table.empty:
            raise ValueError(f"--algorithms={','.join(algorithms)}: no such rows in {path}")
    matched = jobs_with_durations(table)
    seconds = {job.run_key: d for job, d in matched}
    old = [d for _, d in matched]
    new = [seconds[job.run_key] for job in longest_first(job for job, _ in matched)]
    oracle = sorted(old, reverse=True)  # longest first by the measured durations
    total = sum(old)
    print(f"{path}: {len(old)} jobs, {total:.0f} s of work, {workers} workers; lower bound "
          f"{max(total / workers, max(old)):.1f} s")
    print(report("expansion order (old)", old, workers))
    print(report("longest first (new)", new, workers))
    print(report("measured-LPT (oracle)", oracle, workers))
    est = pd.Series({job.run_key: estimated_cost(job) for job, _ in matched})
    print(f"rank correlation of estimated cost with measured seconds: "
          f"{est.corr(pd.Series(seconds), method='spearman'):.2f}")


def real(figure: str, preset: str, workers: int) -> None:
    from sweeps.backends import run_stacks

    jobs = expand_jobs([figure], preset)
    warm = [(j,) for j in jobs if j.algorithm in ("random", "greedy")][:workers]
    list(run_stacks(warm, workers=workers))  # start the pool and pay the imports outside the timing
    for name, order in (("expansion order (old)", jobs), ("longest first (new)", longest_first(jobs))):
        outcomes = [outcome for _, outcome in run_stacks([(j,) for j in order], workers=workers)]
        start = min(o["start_time"] for o in outcomes)
        ends: dict[int, float] = {}
        for o in outcomes:
            ends[o["pid"]] = max(ends.get(o["pid"], 0.0), o["end_time"] - start)
        makespan = max(ends.values())
        tail = idle_tail(ends) if len(ends) == workers else makespan
        print(f"{name:<22} makespan {makespan:9.1f} s   idle tail {tail:8.1f} s   "
              f"({len(outcomes)} jobs, {len(ends)} worker processes)")


def recorded_tails(records: Iterable[Mapping[str, Any]], min_runs: int = 1) -> pd.DataFrame:
    """One row per sweep process from run records ``{sweep, command, pid, start, end}`` (times
    in seconds): its runs, worker processes, span (first start to last end) and idle tail (the
    last worker's final end minus the first worker's, i.e. how long the first worker to run out
    of jobs waited). Sweeps with fewer than ``min_runs`` runs are left out; a sweep with one
    worker has no tail (NaN)."""
    frame = pd.DataFrame(list(records), columns=["sweep", "command", "pid", "start", "end"])
    rows = []
    for sweep, runs in frame.groupby("sweep", sort=False):
        if len(runs) < min_runs:
            continue
        last_end = runs.groupby("pid")["end"].max().to_dict()
        rows.append({"sweep": str(sweep)[:8], "command": runs["command"].iloc[0], "runs": len(runs),
                     "workers": len(last_end),
                     "started": pd.Timestamp(runs["start"].min(), unit="s").floor("s"),
                     "span_s": runs["end"].max() - runs["start"].min(), "idle_tail_s": idle_tail(last_end)})
    columns = ["sweep", "command", "runs", "workers", "started", "span_s", "idle_tail_s"]
    return pd.DataFrame(rows, columns=columns).sort_values("started", ignore_index=True)


def tracking_records(uri: str, experiment: str) -> list[dict[str, Any]]:
    """The FINISHED runs of ``experiment`` in ``uri`` that a sweep recorded, as the records
    :func:`recorded_tails` takes."""
    records = []
    for run in Tracker(uri, experiment).search("attributes.status = 'FINISHED'"):
        tags = run.data.tags
        if "sweeps.sweep_id" not in tags or run.info.end_time is None:
            continue
        command = tags.get("sweeps.command", "").partition(" ")[2]  # the sweep's argv after argv[0]
        records.append({"sweep": tags["sweeps.sweep_id"], "command": command[:60],
                        "pid": tags.get("worker_pid", ""), "start": run.info.start_time / 1e3,
                        "end": run.info.end_time / 1e3})
    return records


def from_tracking(uri: str, experiment: str, min_runs: int) -> None:
    table = recorded_tails(tracking_records(uri, experiment), min_runs=min_runs)
    if table.empty:
        raise ValueError(f"no sweep with >= {min_runs} finished runs in experiment {experiment!r} of {uri}")
    print(f"{uri} experiment {experiment!r}: the idle tail each sweep had (recorded end times)")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.1f}"))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.schedule_tail", description=__doc__.split("\n\n")[0])
    parser.add_argument("table", nargs="?", type=Path, help="a results CSV with train_seconds")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--algorithms", default=None,
                        help="comma list: only these rows of the table (a sweep run with --algorithms)")
    parser.add_argument("--real", metavar="FIGURE", help="run FIGURE's jobs in both orders instead")
    parser.add_argument("--preset", default="smoke", help="preset of --real (default: smoke)")
    parser.add_argument("--tracking", nargs="?", const="", metavar="URI",
                        help="read the tails sweeps recorded in a tracking store instead "
                             "(default URI: the project's mlflow.db)")
    parser.add_argument("--experiment", default=DEFAULT_EXPERIMENT,
                        help="experiment of --tracking (default: %(default)s)")
    parser.add_argument("--min-runs", type=int, default=20,
                        help="--tracking: leave out sweeps with fewer finished runs (default 20)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers={args.workers}: must be >= 1")
    if sum(x is not None for x in (args.table, args.real, args.tracking)) != 1:
        parser.error("give one of: a results CSV, --real FIGURE, --tracking [URI]")
    if args.min_runs < 1:
        parser.error(f"--min-runs={args.min_runs}: must be >= 1")
    try:
        if args.tracking is not None:
            from_tracking(args.tracking or default_tracking_uri(), args.experiment, args.min_runs)
        elif args.real:
            real(args.real, args.preset, args.workers)
        else:
            from_table(args.table, args.workers,
                       args.algorithms.split(",") if args.algorithms else None)
    except (ValueError, OSError, KeyError, TrackingError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

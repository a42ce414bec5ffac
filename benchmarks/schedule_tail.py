"""The idle tail of a sweep under the old job order (expansion order) and longest-first.

    python benchmarks/schedule_tail.py results/paper/fig_jain.csv [--workers 2] [--algorithms rla,alo]
    python benchmarks/schedule_tail.py --real fig_jain --preset smoke [--workers 2]

From a results table with ``train_seconds`` and ``eval_seconds`` per run (what ``sweeps.export``
writes), the figure's jobs are rebuilt (:func:`sweeps.jobs.expand_jobs` for the table's figure
and preset, matched to the rows by ``run_key``), each given its measured duration, and handed
to ``--workers`` simulated workers as the loky pool does: the next job in the order goes to the
first worker that is free. Printed per order: the makespan, and the idle tail, the time from the
first worker running out of work to the last job ending (with 2 workers: the time one worker is
idle while the other runs). The lower bound is max(total / workers, longest job).

``--real``: runs the figure's jobs (a tiny preset: smoke) through :func:`sweeps.backends.run_jobs`
twice, expansion order then longest-first, and reads the tail from the workers' own start and
end times (per process). Nothing is logged to MLflow. Wall-clock ratios on a shared machine
drift; the simulation is the number to quote, the real run a check that the order reaches the
pool.
"""

from __future__ import annotations

import argparse
import heapq
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sweeps.jobs import Job, estimated_cost, expand_jobs, longest_first  # noqa: E402


def simulate(durations: Sequence[float], workers: int) -> tuple[float, float]:
    """List scheduling of ``durations`` (in the given order) on ``workers`` identical workers:
    returns ``(makespan, idle tail)``, the tail being makespan minus the time the first worker
    finds nothing left to take."""
    free_at = [0.0] * workers  # heap of the times each worker becomes free [s]
    for d in durations:
        heapq.heappush(free_at, heapq.heappop(free_at) + d)
    return max(free_at), max(free_at) - min(free_at)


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
    from sweeps.backends import run_jobs

    jobs = expand_jobs([figure], preset)
    warm = [j for j in jobs if j.algorithm in ("random", "greedy")][:workers]
    list(run_jobs(warm, workers=workers))  # start the pool and pay the imports outside the timing
    for name, order in (("expansion order (old)", jobs), ("longest first (new)", longest_first(jobs))):
        outcomes = [outcome for _, outcome in run_jobs(order, workers=workers)]
        start = min(o["start_time"] for o in outcomes)
        ends: dict[int, float] = {}
        for o in outcomes:
            ends[o["pid"]] = max(ends.get(o["pid"], 0.0), o["end_time"] - start)
        makespan = max(ends.values())
        tail = makespan - min(ends.values()) if len(ends) == workers else makespan
        print(f"{name:<22} makespan {makespan:9.1f} s   idle tail {tail:8.1f} s   "
              f"({len(outcomes)} jobs, {len(ends)} worker processes)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("table", nargs="?", type=Path, help="a results CSV with train_seconds")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--algorithms", default=None,
                        help="comma list: only these rows of the table (a sweep run with --algorithms)")
    parser.add_argument("--real", metavar="FIGURE", help="run FIGURE's jobs in both orders instead")
    parser.add_argument("--preset", default="smoke", help="preset of --real (default: smoke)")
    args = parser.parse_args(argv)
    if args.workers < 1:
        parser.error(f"--workers={args.workers}: must be >= 1")
    if (args.table is None) == (args.real is None):
        parser.error("give a results CSV or --real FIGURE")
    try:
        if args.real:
            real(args.real, args.preset, args.workers)
        else:
            from_table(args.table, args.workers,
                       args.algorithms.split(",") if args.algorithms else None)
    except (ValueError, OSError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

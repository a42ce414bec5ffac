"""Benchmark of the sweep harness: the same job list on 1 worker and on 2, and the harness
overhead per job.

    python -m benchmarks.sweeps_bench                       # all --preset smoke, 1 vs 2 workers
    python -m benchmarks.sweeps_bench --set agent.episodes=30 --out bench.json

Each measurement is a fresh process (cold worker pool, fresh SQLite DB in a temporary
directory), so the two worker counts pay the same start-up. Reported per worker count W:

- ``wall_seconds``: ``sweeps.run.sweep`` from its start to the last run logged (store and
  experiment creation, resume query, pool start, all jobs, all logging; not the CSV export);
- ``compute_seconds``: the sum of the jobs' own compute time (the runner call in the worker);
- ``overhead_per_job_seconds``: ``(W * wall - compute) / jobs``, the worker time per job not
  spent computing (for W = 1 exactly ``(wall - compute) / jobs``; ``wall_over_ideal_per_job``
  is ``(wall - compute / W) / jobs``), with two parts measured directly: the fixed start-up
  (``setup_seconds`` + ``first_result_seconds`` minus the first job's compute: MLflow import,
  store creation, pool start, worker imports) and ``log_seconds_per_job`` (MLflow logging in
  the parent, which overlaps the workers' compute);
- and, over the same list with every algorithm replaced by the ``random`` reference policy
  (``harness_only``: a real run of a few milliseconds, no training), the cost of the harness
  when jobs compute almost nothing.

The headline ``ratio`` is wall(1 worker) / wall(2 workers); ``steady_ratio`` is the same with
each side's fixed start-up taken out. Nothing here asserts a timing.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(args: argparse.Namespace) -> None:
    """One measurement, in this (fresh) process."""
    from sweeps.run import SweepOptions, sweep
    from uavdc.overrides import parse_overrides

    tmp = Path(args.child)
    options = SweepOptions(args.figures, preset=args.preset, seeds=args.seeds,
                           algorithms=args.algorithms.split(",") if args.algorithms else None,
                           overrides=parse_overrides(args.set), workers=args.workers,
                           tracking_uri=f"sqlite:///{tmp / 'db.sqlite'}", results_dir=tmp / "results",
                           runner=args.runner, progress=False)
    with open(os.devnull, "w") as devnull:
        report = sweep(options, out=devnull)
    compute = [d["compute_seconds"] for d in report.finished.values()]
    (tmp / "report.json").write_text(json.dumps({
        "jobs": len(report.jobs), "finished": len(report.finished), "failed": len(report.failed),
        "setup_seconds": report.setup_seconds, "run_seconds": report.run_seconds,
        "first_result_seconds": report.first_result_seconds, "log_seconds": report.log_seconds,
        "export_seconds": report.export_seconds, "compute": compute}))


def measure(args: argparse.Namespace, workers: int, runner: str, algorithms: str | None = None,
            label: str | None = None) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "benchmarks.sweeps_bench", *args.figures, "--preset", args.preset,
               "--workers", str(workers), "--runner", runner, "--child", tmp]
        if args.seeds:
            cmd += ["--seeds", str(args.seeds)]
        if algorithms or args.algorithms:
            cmd += ["--algorithms", algorithms or args.algorithms]
        for item in args.set:
            cmd += ["--set", item]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT)
        process = time.perf_counter() - t0
        raw = json.loads((Path(tmp) / "report.json").read_text())
    n, compute = raw["jobs"], sum(raw["compute"])
    wall = raw["setup_seconds"] + raw["run_seconds"]
    first_compute = raw["compute"][0] if raw["compute"] else 0.0  # completion order
    fixed = raw["setup_seconds"] + (raw["first_result_seconds"] or 0.0) - first_compute
    return {
        "workers": workers, "runner": label or runner, "jobs": n, "finished": raw["finished"], "failed": raw["failed"],
        "wall_seconds": wall, "process_seconds": process, "compute_seconds": compute,
        "mean_job_compute_seconds": compute / n if n else 0.0,
        "overhead_per_job_seconds": (workers * wall - compute) / n if n else 0.0,
        "wall_over_ideal_per_job_seconds": (wall - compute / workers) / n if n else 0.0,
        "fixed_overhead_seconds": fixed, "log_seconds_per_job": raw["log_seconds"] / n if n else 0.0,
        "setup_seconds": raw["setup_seconds"], "first_result_seconds": raw["first_result_seconds"],
        "export_seconds": raw["export_seconds"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.sweeps_bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("figures", nargs="*", default=["all"])
    parser.add_argument("--preset", default="smoke")
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--algorithms", default=None)
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    parser.add_argument("--workers-list", default="1,2")
    parser.add_argument("--runner", default="uavdc.training:run")
    parser.add_argument("--no-harness-only", action="store_true", help="skip the harness-only measurement")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    parser.add_argument("--workers", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args)
        return 0

    counts = [int(w) for w in args.workers_list.split(",")]
    rows = [measure(args, w, args.runner) for w in counts]
    if not args.no_harness_only:
        rows += [measure(args, w, args.runner, algorithms="random", label="harness_only") for w in counts]
    by = {(r["runner"], r["workers"]): r for r in rows}
    result = {"job_list": {"figures": args.figures, "preset": args.preset, "seeds": args.seeds,
                           "algorithms": args.algorithms, "set": args.set},
              "cpu_count": os.cpu_count(), "measurements": rows}
    if (args.runner, 1) in by and (args.runner, 2) in by:
        one, two = by[(args.runner, 1)], by[(args.runner, 2)]
        result["ratio_1_over_2_workers"] = one["wall_seconds"] / two["wall_seconds"]
        # the same without the fixed start-up: how well the job phase itself parallelises
        result["steady_ratio_1_over_2_workers"] = ((one["wall_seconds"] - one["fixed_overhead_seconds"])
                                                   / (two["wall_seconds"] - two["fixed_overhead_seconds"]))
    print(f"job list: {' '.join(args.figures)} --preset {args.preset}"
          + (f" --seeds {args.seeds}" if args.seeds else "")
          + (f" --algorithms {args.algorithms}" if args.algorithms else "")
          + "".join(f" --set {s}" for s in args.set) + f" ({rows[0]['jobs']} jobs), {os.cpu_count()} CPUs")
    header = ("runner", "W", "wall s", "compute s", "mean job s", "overhead/job s", "fixed s", "log/job s")
    print("  ".join(f"{h:>14}" for h in header))
    for r in rows:
        print("  ".join(f"{v:>14}" for v in (
            r["runner"].split(":")[-1], r["workers"], f"{r['wall_seconds']:.2f}", f"{r['compute_seconds']:.2f}",
            f"{r['mean_job_compute_seconds']:.3f}", f"{r['overhead_per_job_seconds']:.3f}",
            f"{r['fixed_overhead_seconds']:.2f}", f"{r['log_seconds_per_job']:.3f}")))
    if "ratio_1_over_2_workers" in result:
        print(f"wall-time ratio 1 worker / 2 workers: {result['ratio_1_over_2_workers']:.2f} "
              f"(without the fixed start-up: {result['steady_ratio_1_over_2_workers']:.2f})")
    if args.out:
        args.out.write_text(json.dumps(result, indent=2))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

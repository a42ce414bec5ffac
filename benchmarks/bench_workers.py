"""Worker scaling: the same job list on 1 worker and on 2, through the sweep harness.

Measured by :mod:`benchmarks.sweeps_bench` (the sweeps engineer's; each worker count in a fresh
process with a fresh MLflow store). Two figures:

- ``worker_scaling`` (headline): wall time on 1 worker / wall time on 2 workers for the whole
  job list, fixed start-up (MLflow, pool start, worker imports) included;
- ``steady_state``: 2 x mean job compute on 1 worker / mean job compute on 2 workers, the
  throughput ratio once the fixed costs are paid: what a sweep of long runs (the paper preset,
  minutes per run) gets, and what ``paper_preset_hours`` uses. Below 2 when the two workers
  slow each other down (shared memory bandwidth and caches, or other load on the machine).
"""

from __future__ import annotations

import contextlib
import io
import json
import tempfile
from pathlib import Path
from typing import Any

from ._common import measurement, pick

JOB_LISTS = {
    "quick": ["fig_antenna", "--preset", "smoke", "--seeds", "1", "--set", "agent.episodes=60"],
    "full": ["fig_antenna", "--preset", "quick", "--seeds", "1", "--set", "agent.episodes=4",
             "--set", "agent.eval_episodes=2"],
}


def scaling(job_list: list[str]) -> dict[str, Any]:
    """Run ``benchmarks.sweeps_bench`` on ``job_list`` (1 and 2 workers); its JSON."""
    from . import sweeps_bench

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "scaling.json"
        with contextlib.redirect_stdout(io.StringIO()):
            sweeps_bench.main([*job_list, "--workers-list", "1,2", "--no-harness-only", "--out", str(out)])
        return json.loads(out.read_text())


def run(budget: str) -> dict[str, Any]:
    job_list = pick(budget, None, JOB_LISTS["quick"], JOB_LISTS["full"])
    if job_list is None:
        return {"worker_scaling": measurement(
            float("nan"), "x", note="skipped at the tiny budget (two sweeps of ~10 s start-up each)")}
    try:
        raw = scaling(job_list)
    except Exception as exc:  # the harness is another engineer's, still moving: report, go on
        return {"worker_scaling": measurement(float("nan"), "x", note=f"sweeps_bench failed: {exc!r}")}
    rows = {r["workers"]: r for r in raw["measurements"]}
    one, two = rows[1], rows[2]
    steady = 2 * one["mean_job_compute_seconds"] / two["mean_job_compute_seconds"]
    return {"worker_scaling": measurement(
        raw["ratio_1_over_2_workers"], "x", baseline="ideal (2 workers on 2 cores)", baseline_value=2.0,
        note=(f"{one['jobs']} jobs: {' '.join(job_list)}; wall {one['wall_seconds']:.1f} s / "
              f"{two['wall_seconds']:.1f} s, fixed start-up {one['fixed_overhead_seconds']:.1f} s / "
              f"{two['fixed_overhead_seconds']:.1f} s"),
        steady_state=steady, job_list=job_list, wall_1_s=one["wall_seconds"], wall_2_s=two["wall_seconds"],
        mean_job_compute_1_s=one["mean_job_compute_seconds"],
        mean_job_compute_2_s=two["mean_job_compute_seconds"], cpu_count=raw.get("cpu_count"))}

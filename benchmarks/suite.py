"""The suite: which benchmarks run, in what order, the JSON record and the printed table."""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Sequence
from typing import Any

from uavdc.provenance import package_versions

from . import bench_beamforming, bench_env, bench_runs, bench_stacked, bench_training, bench_workers

GROUPS = ("beamforming", "env", "train", "workers", "runs", "stacked")
"""in run order (``runs`` uses the worker scaling measured by ``workers``)"""

KEYS = {
    "beamforming": ("sca_vs_mmse_time_ratio", "sca_mmse_rate_gap", "mmse_sinr_stack"),
    "env": ("env_steps_per_s",),
    "train": ("train_steps_per_s", "train_steps_per_s_by_size", "train_steps_per_s_by_observation",
              "alo_train_steps_per_s"),
    "workers": ("worker_scaling",),
    "runs": ("seconds_per_paper_run", "paper_preset_hours", "peak_rss_mb_per_run"),
    "stacked": ("stacked_train_cost", "stacked_train_cost_alo", "stacked_train_cost_alo_plus", "vec_env_cost",
                "paper_preset_hours_stacked", "stack_peak_rss_mb"),
}
"""the result keys each group reports (``peak_rss_mb_per_run`` not at the tiny budget)"""


def machine() -> dict[str, Any]:
    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    return {"cpu": cpu, "cpu_count": os.cpu_count(), **package_versions(("numpy", "torch")),
            "load_average_start": os.getloadavg()}


def run(groups: Sequence[str], budget: str) -> dict[str, Any]:
    """Run ``groups`` at ``budget``; the JSON-ready record."""
    unknown = set(groups) - set(GROUPS)
    if unknown:
        raise ValueError(f"unknown benchmark group(s) {sorted(unknown)}; valid: {list(GROUPS)}")
    record: dict[str, Any] = {"budget": budget, "groups": list(groups), "machine": machine(), "results": {},
                              "seconds": {}}
    results = record["results"]
    for group in GROUPS:
        if group not in groups:
            continue
        t0 = time.perf_counter()
        if group == "beamforming":
            results.update(bench_beamforming.run(budget))
        elif group == "env":
            results.update(bench_env.run(budget))
        elif group == "train":
            results.update(bench_training.run(budget))
        elif group == "workers":
            results.update(bench_workers.run(budget))
        elif group == "runs":
            results.update(bench_runs.run(budget, results))
        elif group == "stacked":
            results.update(bench_stacked.run(budget))
        record["seconds"][group] = time.perf_counter() - t0
    record["machine"]["load_average_end"] = os.getloadavg()
    return record


def leaves(results: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """(name, measurement) for every measurement, nested ones named ``key[sub]``, and those a
    measurement carries in a field (a dict of measurements) ``key.field[sub]``."""
    out = []
    for key, entry in results.items():
        named = [(key, entry)] if "value" in entry else [(f"{key}[{sub}]", m) for sub, m in entry.items()]
        for name, m in named:
            out.append((name, m))
            out.extend((f"{name}.{field}[{sub}]", inner) for field, value in m.items()
                       if isinstance(value, dict) and value
                       and all(isinstance(v, dict) and "value" in v for v in value.values())
                       for sub, inner in value.items())
    return out


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if x != x:
            return "n/a"
        return f"{x:.3g}" if abs(x) < 1e4 else f"{x:,.0f}"
    return str(x)


def table(record: dict[str, Any]) -> str:
    """The printed table: figure, baseline, ratio, note."""
    rows = [("benchmark", "value", "unit", "baseline", "baseline value", "ratio", "note")]
    for name, m in leaves(record["results"]):
        rows.append((name, _fmt(m["value"]), m["unit"], m["baseline"] or "-", _fmt(m["baseline_value"]),
                     _fmt(m["ratio"]), m["note"]))
    widths = [max(len(r[i]) for r in rows) for i in range(6)]
    lines = []
    for i, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w) if j in (0, 2, 3) else c.rjust(w)
                               for j, (c, w) in enumerate(zip(r[:6], widths))) + "  " + r[6])
        if i == 0:
            lines.append("-" * len(lines[0]))
    m = record["machine"]
    lines.append(f"({m['cpu']}, {m['cpu_count']} CPUs, torch {m['torch']}; load average "
                 f"{m['load_average_start'][0]:.2f} at start, {m['load_average_end'][0]:.2f} at end; "
                 f"budget {record['budget']})")
    return "\n".join(lines)

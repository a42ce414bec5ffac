"""From a :class:`reports.specs.FigureSpec` to a report section: the PNG and the numbers under it.

One builder per spec ``kind`` (:data:`BUILDERS`), ``builder(spec, inputs, figures_dir,
**bootstrap) -> Section``: it aggregates with :mod:`reports.aggregate` and draws with the spec's
plot function; the templates write the caption and tables from the section's ``data``. When its
input is missing it returns the section with ``missing`` set and draws nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from uavdc.algorithms import REFERENCE_ALGORITHMS, algorithm_label, order_algorithms

from . import aggregate as agg
from . import plots
from .load import Inputs
from .objective import METRIC_NAMES, ObjectiveResult, point_labels
from .specs import FigureSpec

__all__ = ["Section", "BUILDERS", "training_window", "comparison_figures"]

_SAVE = {"dpi": 150, "bbox_inches": "tight", "metadata": {"Software": None}}
"""PNGs without timestamps or version metadata, so the same tables give the same bytes"""


@dataclass
class Section:
    """One figure of the report: its PNG (None if not built) and the numbers under it."""
    name: str
    title: str
    kind: str = "sweep"
    """the spec's kind: which template block writes its caption"""
    png: str | None = None
    missing: str = ""
    """why the figure was not built: the input as the report cites it and its problem"""
    data: dict[str, Any] = field(default_factory=dict)
    """what the caption and tables are written from (per kind; see each builder)"""


def training_window(e_max: int) -> int:
    """Moving-average window of the training curves: ``E_max // 20`` episodes, between 1 and
    25 (500 episodes -> 25, 60 -> 3, 3 -> 1)."""
    return int(min(25, max(1, e_max // 20)))


def _save(fig: plt.Figure, figures_dir: Path, name: str) -> str:
    fig.savefig(figures_dir / f"{name}.png", **_SAVE)
    plt.close(fig)
    return f"figures/{name}.png"


def _seed_note(summary: pd.DataFrame) -> str:
    """The seed count in a figure's title."""
    n = sorted(set(int(v) for v in summary["n_seeds"]))
    return f"{n[0]} seeds" if len(n) == 1 else f"{n[0]}-{n[-1]} seeds"


def _source(inputs: Inputs, name: str) -> dict:
    """How the caption cites a table: its path and the presets kept and dropped."""
    kept, dropped = inputs.presets.get(name, (None, []))
    return {"path": inputs.path(name), "preset": kept, "dropped": list(dropped)}


def _missing(inputs: Inputs, name: str, default: str | None = "missing") -> str:
    return f"{inputs.path(name)} {inputs.problems.get(name, default)}"


def _evaluation(inputs: Inputs, table: str | None, **bootstrap) -> dict | None:
    """A runs table's evaluation metrics per algorithm, as the table under a figure shows them
    (None without the table)."""
    runs = inputs.get(table)
    if runs is None:
        return None
    return {**_source(inputs, table), "order": order_algorithms(runs["algorithm"]),
            "summary": agg.metrics_summary(runs, "algorithm", **bootstrap)}


def sweep_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path, **bootstrap) -> Section:
    """A metric against a grid column: lines with bands; ``data`` holds the
    :func:`reports.aggregate.sweep_summary` drawn."""
    sec = Section(spec.name, spec.title, spec.kind)
    source = spec.table
    if inputs.get(source) is None and spec.fallback and inputs.get(spec.fallback) is not None:
        source = spec.fallback
    runs = inputs.get(source)
    if runs is None:
        sec.missing = _missing(inputs, source)
        return sec
    summary = agg.sweep_summary(runs, spec.x, (spec.metric,), **bootstrap)
    src = _source(inputs, source)
    fig, ax = plt.subplots(figsize=spec.figsize)
    spec.plot(summary, ax=ax)
    ax.set_title(f"{spec.title} (preset {src['preset'] or 'unknown'}, {_seed_note(summary)})", fontsize="medium")
    sec.png = _save(fig, figures_dir, spec.name)
    sec.data = {"source": src, "summary": summary, "x": spec.x,
                "x_label": spec.axis_label or spec.x, "metric": spec.metric, "unit": spec.unit,
                "note": spec.caption}
    return sec


def training_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path,
                     **bootstrap) -> Section:
    """Learning curve of ``spec.metric`` per algorithm (``data``: the curve and its final
    window); with ``evaluation_table``, the references' evaluation as level lines and the
    evaluation runs' table."""
    sec = Section(spec.name, spec.title, spec.kind)
    history = inputs.get(spec.table)
    runs = inputs.get(spec.evaluation_table)
    if history is None:
        sec.missing = _missing(inputs, spec.table, None)
    else:
        e_max = int(history["episode"].max())
        window = training_window(e_max)
        curve = agg.training_curve(history, spec.metric, window, **bootstrap)
        refs = None  # the heuristics do not train: their evaluation value as a level line
        if runs is not None and spec.metric in runs.columns:
            refs = agg.seed_summary(runs[runs["algorithm"].isin(REFERENCE_ALGORITHMS)],
                                    ["algorithm"], spec.metric, **bootstrap)
        fig, ax = plt.subplots(figsize=spec.figsize)
        spec.plot(curve, spec.metric, ax=ax, window=window, references=refs)
        ax.set_title(f"{spec.title} ({_seed_note(curve)})", fontsize="medium")
        sec.png = _save(fig, figures_dir, spec.name)
        sec.data = {"source": _source(inputs, spec.table), "e_max": e_max, "window": window,
                    "curve": curve, "final": agg.final_window(history, spec.metric, 0.1, **bootstrap),
                    "metric": spec.metric, "unit": spec.unit, "note": spec.caption}
    sec.data["evaluation"] = _evaluation(inputs, spec.evaluation_table, **bootstrap)
    return sec


def trajectory_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path,
                       **bootstrap) -> Section:
    """One run's flight (RLA's lowest seed), drawn by ``spec.plot`` on 2-D or 3-D axes; ``data``:
    the run, its altitude and coverage radii [m], its SDC and Jain index where recorded."""
    three_d = spec.projection == "3d"
    sec = Section(spec.name, spec.title, spec.kind)
    picked = agg.pick_trajectory(inputs.get(spec.table), inputs.get("fig_trajectory_gns"))
    if picked is None:
        sec.missing = _missing(inputs, spec.table, None)
        return sec
    path, gns, alg, seed = picked
    n_seeds = inputs.get(spec.table).query("algorithm == @alg")["seed"].nunique()
    title = f"{algorithm_label(alg)} trajectory, seed {seed} (the first of {n_seeds} seeds)"
    run = None
    runs = inputs.get("fig_trajectory")
    if runs is not None:
        row = runs[(runs["algorithm"] == alg) & (runs["seed"] == seed)]
        if len(row):
            run = {"sdc": row.iloc[0]["sdc"], "jain": row.iloc[0]["jain"]}
    fig = plt.figure(figsize=spec.figsize)
    ax = fig.add_subplot(111, **({"projection": spec.projection} if spec.projection else {}))
    spec.plot(path, gns, ax=ax, algorithm=alg)
    ax.set_title(title, fontsize="medium")
    sec.title = title + (", 3-D" if three_d else ", top view")
    sec.png = _save(fig, figures_dir, spec.name)
    sec.data = {"algorithm": alg, "seed": seed, "three_d": three_d, "positions": len(path),
                "altitude": path["altitude"].median(),
                "coverage_radius": path["coverage_radius"].median(),
                "horizontal_radius": plots.horizontal_coverage_radius(path),
                "gns": None if not gns.empty else {
                    "path": inputs.path("fig_trajectory_gns"),
                    "problem": inputs.problems.get("fig_trajectory_gns", "has none for it")},
                "run": run, "note": spec.caption,
                "evaluation": _evaluation(inputs, spec.evaluation_table, **bootstrap)}
    return sec


def inner_loop_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path,
                       **bootstrap) -> Section:
    """RLA with the MMSE inner loop against the SCA + SDR inner loop, paired by seed; with
    ``diag_inner_loop``, one trained policy evaluated with both (``swap``; None without it).
    ``data``: each comparison's :func:`_inner_loop_pairs`, the seconds of training or of
    evaluation."""
    sec = Section(spec.name, spec.title, spec.kind)
    runs = inputs.get(spec.table)
    if runs is None:
        sec.missing = _missing(inputs, spec.table)
        return sec
    wide = runs.pivot_table(index="seed", columns="algorithm", values=["sdc", "train_seconds"],
                            aggfunc="mean")
    if not {("sdc", "rla"), ("sdc", "rla_sca")} <= set(wide.columns):
        sec.missing = f"{inputs.path(spec.table)} lacks one of rla, rla_sca"
        return sec
    wide = wide.dropna(subset=[("sdc", "rla"), ("sdc", "rla_sca")])
    trained = pd.DataFrame({"seed": wide.index.to_numpy(), "sdc_mmse": wide[("sdc", "rla")].to_numpy(float),
                            "sdc_sca": wide[("sdc", "rla_sca")].to_numpy(float),
                            "train_seconds_mmse": wide[("train_seconds", "rla")].to_numpy(float),
                            "train_seconds_sca": wide[("train_seconds", "rla_sca")].to_numpy(float)})
    fig, axes = plt.subplots(1, 2, figsize=spec.figsize)
    spec.plot(trained, axes=axes)
    kept = inputs.presets.get(spec.table, (None, []))[0]
    fig.suptitle(f"RLA inner loop (preset {kept}, {len(trained)} seeds)", fontsize="medium")
    fig.tight_layout()
    sec.png = _save(fig, figures_dir, spec.name)
    point = runs.iloc[0]
    paired, paired_all = _inner_loop_pairs(trained, "train_seconds")
    sec.data = {"source": _source(inputs, spec.table), "note": spec.caption,
                "point": {"M": int(point["M"]), "K": int(point["K"]), "P_max": point["P_max"]},
                "paired": paired, "paired_all": paired_all, "swap": None, "swap_all": None,
                "swap_source": inputs.path("diag_inner_loop")}
    if inputs.get("diag_inner_loop") is not None:  # one trained policy, both inner loops: the beamformer alone
        sec.data["swap"], sec.data["swap_all"] = _inner_loop_pairs(inputs.get("diag_inner_loop"), "eval_seconds")
    return sec


def _inner_loop_pairs(table: pd.DataFrame, seconds: str) -> tuple[pd.DataFrame, dict]:
    """Per seed of ``table`` (``seed, sdc_mmse, sdc_sca, <seconds>_mmse, <seconds>_sca``): both
    SDCs, ``rel`` = (SCA - MMSE) / |MMSE|, both seconds and their ``ratio`` SCA / MMSE; and the
    means, ``max_abs_rel`` and ``median_ratio`` over the seeds."""
    sdc_m, sdc_s = table["sdc_mmse"].to_numpy(float), table["sdc_sca"].to_numpy(float)
    t_m, t_s = table[f"{seconds}_mmse"].to_numpy(float), table[f"{seconds}_sca"].to_numpy(float)
    rel = (sdc_s - sdc_m) / np.abs(sdc_m)
    per_seed = pd.DataFrame({"seed": table["seed"].to_numpy(), "sdc_mmse": sdc_m, "sdc_sca": sdc_s, "rel": rel,
                             "seconds_mmse": t_m, "seconds_sca": t_s, "ratio": t_s / t_m})
    return per_seed, {"sdc_mmse": sdc_m.mean(), "sdc_sca": sdc_s.mean(), "max_abs_rel": np.abs(rel).max(),
                      "seconds_mmse": t_m.mean(), "seconds_sca": t_s.mean(), "median_ratio": np.median(t_s / t_m)}


BUILDERS: dict[str, Callable[..., Section]] = {
    "sweep": sweep_section, "training": training_section, "trajectory": trajectory_section,
    "inner_loop": inner_loop_section}
"""spec kind -> the builder of its section"""


def comparison_figures(result: ObjectiveResult | None, figures_dir: Path,
                       preset: str | None = None) -> dict[str, str]:
    """One forest plot per learner of ``result`` (:func:`reports.plots.plot_comparison`: a row
    of panels per heuristic, a column per metric), ``<figures_dir>/cmp_<learner>.png``;
    returns learner -> the PNG's path from the report."""
    if result is None or result.table.empty:
        return {}
    labels = point_labels(result.table)
    out = {}
    for learner, table in result.table.groupby("learner", sort=False):
        heuristics = list(dict.fromkeys(table["heuristic"]))
        fig, axes = plt.subplots(len(heuristics), len(result.metrics), squeeze=False, sharey=True,
                                 figsize=(3.6 * len(result.metrics) + 1.6, 0.26 * len(labels) * len(heuristics) + 1.3))
        plots.plot_comparison(table, labels, result.metrics, axes, METRIC_NAMES)
        seeds = int(table["n_seeds"].max())
        fig.suptitle(f"{algorithm_label(learner)} against the heuristics, paired by seed "
                     f"({'preset ' + preset + ', ' if preset else ''}{seeds} seeds, 95% BCa)",
                     fontsize="medium")
        fig.tight_layout()
        out[learner] = _save(fig, figures_dir, f"cmp_{learner}")
    return out

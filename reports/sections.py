"""From a :class:`reports.specs.FigureSpec` to a report section: the PNG, its caption, its tables.

One builder per spec ``kind`` (:data:`BUILDERS`); each is ``builder(spec, inputs, figures_dir,
**bootstrap) -> Section``. A builder aggregates with :mod:`reports.aggregate`, draws with the
spec's plot function and formats with :mod:`reports.markdown`; when its input is missing it
returns the section with ``missing`` set and draws nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from uavdc.algorithms import REFERENCE_ALGORITHMS, algorithm_label

from . import aggregate as agg
from . import plots
from .load import Inputs
from .markdown import Section, md_table, metrics_table, num, summary_table
from .specs import FigureSpec
from .stats import N_RESAMPLES

__all__ = ["BUILDERS", "build_section", "training_window", "band_note"]

_SAVE = {"dpi": 150, "bbox_inches": "tight", "metadata": {"Software": None}}
"""PNGs without timestamps or version metadata, so the same tables give the same bytes"""


def training_window(e_max: int) -> int:
    """Moving-average window of the training curves: ``E_max // 20`` episodes, between 1 and
    25 (500 episodes -> 25, 60 -> 3, 3 -> 1)."""
    return int(min(25, max(1, e_max // 20)))


def _save(fig: plt.Figure, figures_dir: Path, name: str) -> str:
    fig.savefig(figures_dir / f"{name}.png", **_SAVE)
    plt.close(fig)
    return f"figures/{name}.png"


def _seed_note(summary: pd.DataFrame) -> str:
    n = sorted(set(int(v) for v in summary["n_seeds"]))
    return f"{n[0]} seeds" if len(n) == 1 else f"{n[0]}-{n[-1]} seeds"


def _preset_note(inputs: Inputs, name: str) -> str:
    kept, dropped = inputs.presets.get(name, (None, []))
    note = f"preset {kept}" if kept else "preset unknown"
    return note + (f"; rows of {', '.join(dropped)} ignored" if dropped else "")


def band_note(summary: pd.DataFrame, n_resamples: int = N_RESAMPLES) -> str:
    """How the bands of ``summary`` (a :func:`reports.aggregate.seed_summary` table) were
    computed: BCa, and how many groups fell back to the percentile method."""
    methods = summary["ci_method"] if "ci_method" in summary else pd.Series(dtype=str)
    text = f"95% BCa bootstrap CI over seeds ({n_resamples} resamples, fixed seed"
    pct = int((methods == "percentile").sum())
    if pct:
        text += (f"; percentile for {pct} of {int((methods != 'none').sum())} groups, whose seeds "
                 f"all agree so that BCa is undefined")
    return text + ")"


def _missing(inputs: Inputs, name: str) -> str:
    return f"{inputs.path(name)} {inputs.problems.get(name, 'missing')}"


def sweep_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path, **bootstrap) -> Section:
    """A metric against a grid column: lines with bands, one table of mean [CI] (n)."""
    sec = Section(spec.name, spec.title)
    source = spec.table
    if inputs.get(source) is None and spec.fallback and inputs.get(spec.fallback) is not None:
        source = spec.fallback
    runs = inputs.get(source)
    if runs is None:
        sec.missing = _missing(inputs, source)
        return sec
    summary = agg.sweep_summary(runs, spec.x, (spec.metric,), **bootstrap)
    scale, scaled_unit = agg.si_scale(summary["mean"], spec.unit) if spec.unit else (1.0, "-")
    fig, ax = plt.subplots(figsize=spec.figsize)
    spec.plot(summary, ax=ax)
    ax.set_title(f"{spec.title} ({_preset_note(inputs, source).split(';')[0]}, "
                 f"{_seed_note(summary)})", fontsize="medium")
    sec.png = _save(fig, figures_dir, spec.name)
    sec.caption = (f"Mean over seeds; band: "
                   f"{band_note(summary, bootstrap.get('n_resamples', N_RESAMPLES))}. "
                   f"Source: `{inputs.path(source)}`, {_preset_note(inputs, source)}."
                   + (f" {spec.caption}" if spec.caption else ""))
    sec.tables.append((f"{spec.metric} [{scaled_unit}]: mean [95% CI] (n = seeds)",
                       summary_table(summary, spec.x, scale, spec.axis_label or spec.x)))
    return sec


def training_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path,
                     **bootstrap) -> Section:
    """Learning curve of ``spec.metric`` per algorithm; the final-window table; with
    ``evaluation_table``, the references' evaluation as level lines and the evaluation table."""
    sec = Section(spec.name, spec.title)
    history = inputs.get(spec.table)
    runs = inputs.get(spec.evaluation_table) if spec.evaluation_table else None
    if history is None:
        sec.missing = f"{inputs.path(spec.table)} {inputs.problems.get(spec.table)}"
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
        sec.caption = (f"Per seed, a trailing {window}-episode moving average (window = "
                       f"E_max // 20 clipped to 1..25, E_max = {e_max}); then the mean over "
                       f"seeds with a {band_note(curve, bootstrap.get('n_resamples', N_RESAMPLES))}."
                       f" Source: `{inputs.path(spec.table)}`."
                       + (f" {spec.caption}" if spec.caption else ""))
        tail = agg.final_window(history, spec.metric, 0.1, **bootstrap)
        scale, unit = agg.si_scale(tail["mean"], spec.unit) if spec.unit else (1.0, "-")
        w = int(tail["window"].max()) if len(tail) else 0
        sec.tables.append((f"{spec.metric} [{unit}] averaged over the last {w} episodes: "
                           f"mean [95% CI] (n = seeds)",
                           summary_table(tail, None, scale, "final window")))
    if runs is not None:
        table = spec.evaluation_table
        sec.tables.append(("Evaluation after training, on fresh fading (learners: greedy "
                           "policy, noise off; the references do not train; the claims use "
                           "these SDC numbers, and the training curves above for reward) "
                           f"(`{inputs.path(table)}`, {_preset_note(inputs, table)}): "
                           f"mean [95% CI] (n)", metrics_table(runs, **bootstrap)))
    return sec


def trajectory_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path,
                       **bootstrap) -> Section:
    """One run's flight (RLA's lowest seed), drawn by ``spec.plot`` on 2-D or 3-D axes."""
    three_d = spec.projection == "3d"
    sec = Section(spec.name, spec.title)
    picked = agg.pick_trajectory(inputs.get(spec.table), inputs.get("fig_trajectory_gns"))
    if picked is None:
        sec.missing = f"{inputs.path(spec.table)} {inputs.problems.get(spec.table)}"
        return sec
    path, gns, alg, seed = picked
    n_seeds = inputs.get(spec.table).query("algorithm == @alg")["seed"].nunique()
    label = algorithm_label(alg)
    title = f"{label} trajectory, seed {seed} (the first of {n_seeds} seeds)"
    r_h = plots.horizontal_coverage_radius(path)
    note = "" if alg == "rla" else f" RLA is absent from the path table, so {label} is shown."
    if gns.empty:
        note += (f" No GN positions for this seed (`{inputs.path('fig_trajectory_gns')}` "
                 f"{inputs.problems.get('fig_trajectory_gns', 'has none for it')}).")
    runs = inputs.get("fig_trajectory")
    if runs is not None:
        row = runs[(runs["algorithm"] == alg) & (runs["seed"] == seed)]
        if len(row):
            r = row.iloc[0]
            sdc_scale, sdc_unit = agg.si_scale([r["sdc"]], "bit")
            note += (f" This run: SDC {num(r['sdc'] / sdc_scale)} {sdc_unit}, "
                     f"Jain {num(r['jain'], 3)}.")
    fig = plt.figure(figsize=spec.figsize)
    ax = fig.add_subplot(111, **({"projection": spec.projection} if spec.projection else {}))
    spec.plot(path, gns, ax=ax, algorithm=alg)
    ax.set_title(title, fontsize="medium")
    sec.title = title + (", 3-D" if three_d else ", top view")
    sec.png = _save(fig, figures_dir, spec.name)
    what = ("GNs on the ground (z = 0), the trajectory at its altitude and its ground "
            "projection (dotted)." if three_d else
            f"Circles: where the UAV at altitude {path['altitude'].median():g} m is within "
            f"d_th = {path['coverage_radius'].median():g} m (3-D) of a GN, i.e. horizontal "
            f"radius {r_h:.0f} m (clipped to the flying area, dashed).")
    sec.caption = (f"Greedy evaluation trajectory ({len(path)} positions, the first one the "
                   f"start). " + what + note + (f" {spec.caption}" if spec.caption else ""))
    table = spec.evaluation_table
    if table and inputs.get(table) is not None:
        sec.tables.append((f"Evaluation of every trajectory run (`{inputs.path(table)}`, "
                           f"{_preset_note(inputs, table)}): mean [95% CI] (n)",
                           metrics_table(inputs.get(table), **bootstrap)))
    return sec


def inner_loop_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path,
                       **bootstrap) -> Section:
    """RLA with the MMSE inner loop against the SCA + SDR inner loop, paired by seed; with
    ``diag_inner_loop``, one trained policy evaluated with both."""
    sec = Section(spec.name, spec.title)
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
    paired = pd.DataFrame({
        "seed": wide.index.to_numpy(),
        "sdc_mmse": wide[("sdc", "rla")].to_numpy(float),
        "sdc_sca": wide[("sdc", "rla_sca")].to_numpy(float),
        "train_seconds_mmse": wide[("train_seconds", "rla")].to_numpy(float),
        "train_seconds_sca": wide[("train_seconds", "rla_sca")].to_numpy(float)})
    sdc_m, sdc_s = paired["sdc_mmse"].to_numpy(), paired["sdc_sca"].to_numpy()
    t_m, t_s = paired["train_seconds_mmse"].to_numpy(), paired["train_seconds_sca"].to_numpy()
    rel = (sdc_s - sdc_m) / np.abs(sdc_m)  # per seed, SCA relative to MMSE
    scale, unit = agg.si_scale(np.concatenate([sdc_m, sdc_s]), "bit")

    fig, axes = plt.subplots(1, 2, figsize=spec.figsize)
    spec.plot(paired, axes=axes)
    kept = inputs.presets.get(spec.table, (None, []))[0]
    fig.suptitle(f"RLA inner loop (preset {kept}, {len(paired)} seeds)", fontsize="medium")
    fig.tight_layout()
    sec.png = _save(fig, figures_dir, spec.name)
    point = runs.iloc[0]
    sec.caption = (f"Each seed trains RLA twice, identical but for the beamformer of the inner "
                   f"loop (M = {int(point['M'])}, K = {int(point['K'])}, P_max = "
                   f"{point['P_max']:g} W), and evaluates the greedy policy on the same fresh "
                   f"fading. Left: evaluation SDC, one dot per seed (dotted: equal). Right: "
                   f"training wall time per run (log scale). Source: `{inputs.path(spec.table)}`, "
                   f"{_preset_note(inputs, spec.table)}."
                   + (f" {spec.caption}" if spec.caption else ""))
    rows = [[str(int(seed)), num(a / scale), num(b / scale), f"{r:+.2e}", num(ta, 3),
             num(tb, 3), num(tb / ta, 3)]
            for seed, a, b, r, ta, tb in zip(paired["seed"], sdc_m, sdc_s, rel, t_m, t_s)]
    ratio = t_s / t_m
    rows.append(["all", num(sdc_m.mean() / scale), num(sdc_s.mean() / scale),
                 f"max abs {np.abs(rel).max():.2e}", num(t_m.mean(), 3), num(t_s.mean(), 3),
                 f"{np.median(ratio):.3g} (median)"])
    sec.tables.append((f"Per seed: evaluation SDC [{unit}], relative SDC difference (SCA - MMSE) "
                       f"/ MMSE, training seconds and their ratio",
                       md_table(["seed", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                                 "train s, MMSE", "train s, SCA", "SCA / MMSE time"], rows)))
    swap = inputs.get("diag_inner_loop")
    if swap is not None:  # one trained policy, both inner loops: the beamformer alone
        rel_s = (swap["sdc_sca"] - swap["sdc_mmse"]) / swap["sdc_mmse"].abs()
        t_ratio = swap["eval_seconds_sca"] / swap["eval_seconds_mmse"]
        rows = [[str(int(r.seed)), num(r.sdc_mmse / scale), num(r.sdc_sca / scale), f"{d:+.2e}",
                 num(r.eval_seconds_mmse, 3), num(r.eval_seconds_sca, 3), num(t, 3)]
                for r, d, t in zip(swap.itertuples(), rel_s, t_ratio)]
        rows.append(["all", num(swap["sdc_mmse"].mean() / scale),
                     num(swap["sdc_sca"].mean() / scale), f"max abs {rel_s.abs().max():.2e}",
                     num(swap["eval_seconds_mmse"].mean(), 3),
                     num(swap["eval_seconds_sca"].mean(), 3), f"{t_ratio.median():.3g} (median)"])
        sec.tables.append((
            f"One trained policy, both inner loops (`{inputs.path('diag_inner_loop')}`, "
            f"`python -m sweeps.diagnostics`): RLA trained with MMSE, its greedy policy evaluated "
            f"on the same fading with MMSE and with SCA + SDR beams; SDC [{unit}] and evaluation "
            f"seconds",
            md_table(["seed", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                      "eval s, MMSE", "eval s, SCA", "SCA / MMSE time"], rows)))
    return sec


BUILDERS: dict[str, Callable[..., Section]] = {
    "sweep": sweep_section, "training": training_section, "trajectory": trajectory_section,
    "inner_loop": inner_loop_section}
"""spec kind -> the builder of its section"""


def build_section(spec: FigureSpec, inputs: Inputs, figures_dir: Path, **bootstrap) -> Section:
    """The section of ``spec``, drawn into ``figures_dir``."""
    return BUILDERS[spec.kind](spec, inputs, figures_dir, **bootstrap)

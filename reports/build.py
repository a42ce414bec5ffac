"""Build the report: ``python -m reports.build [--results DIR] [--out DIR]``.

Reads the sweep export (``results/*.csv``), writes ``<out>/figures/*.png`` and
``<out>/REPORT.md``. Any input may be missing (a user ran only some figures): what exists is
built, what is missing is listed in the report, nothing crashes on it. Output is deterministic:
the bootstrap seed is fixed and PNGs are written without timestamps or version metadata, so the
same tables give the same bytes (REPORT.md differs only in its provenance: date and commit;
``SOURCE_DATE_EPOCH`` fixes the date).

Defaults are resolved from this file, not the working directory: ``<project>/results`` and
``<project>/reports``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import os
import platform
import subprocess
import sys
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Callable, Sequence

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

from uavdc.algorithms import REFERENCE_ALGORITHMS, algorithm_label, order_algorithms  # noqa: E402

from . import aggregate as agg  # noqa: E402
from . import plots  # noqa: E402
from .claims import ClaimResult, evaluate_claims  # noqa: E402

__all__ = ["ROOT", "FIGURES", "INPUTS", "Inputs", "load_results", "training_window", "build",
           "render_report", "provenance", "main"]

ROOT = Path(__file__).resolve().parents[1]
"""the project root (the folder holding ``reports/``)"""

_RUN_COLUMNS = {"algorithm", "seed", "sdc", "energy_efficiency", "jain"}
INPUTS: dict[str, set[str]] = {
    "fig_training": _RUN_COLUMNS,
    "fig_training_history": {"algorithm", "seed", "episode", "reward", "sdc"},
    "fig_antenna": _RUN_COLUMNS | {"M"},
    "fig_power": _RUN_COLUMNS | {"P_max"},
    "fig_energy": _RUN_COLUMNS | {"P_max"},
    "fig_jain": _RUN_COLUMNS | {"K"},
    "fig_trajectory": _RUN_COLUMNS,
    "fig_trajectory_path": {"algorithm", "seed", "step", "x", "y", "altitude", "coverage_radius",
                            "area"},
    "fig_trajectory_gns": {"seed", "gn", "x", "y"},
    "fig_inner_loop": _RUN_COLUMNS | {"train_seconds"},
    "diag_codebook": {"M", "seed", "variant", "sdc", "energy_efficiency", "jain"},
    "diag_inner_loop": {"seed", "sdc_mmse", "sdc_sca", "eval_seconds_mmse", "eval_seconds_sca"},
    "diag_alo_beams": {"algorithm", "seed", "variant", "sdc", "energy_efficiency", "jain",
                       "pick_is_qn_beam", "pick_is_qn1_beam", "pick_within_1_of_qn",
                       "transmissions", "chance"},
}
"""input table (``results/<name>.csv``) -> the columns the report reads"""
_RUN_TABLES = ("fig_training", "fig_antenna", "fig_power", "fig_energy", "fig_jain",
               "fig_trajectory", "fig_inner_loop")
"""tables of one row per run, filtered to one preset"""

FIGURES = ("fig_training_reward", "fig_training_sdc", "fig_antenna", "fig_power", "fig_energy",
           "fig_jain", "fig_trajectory_2d", "fig_trajectory_3d", "fig_inner_loop")
"""every PNG the report can contain, ``<out>/figures/<name>.png``"""

_EXTRA_TABLES = ("fig_inner_loop",)
"""runs tables of comparisons the paper does not make, on a small preset of their own (not
counted when the report says whether the paper's figures ran on the paper preset)"""

FINDINGS = "findings.md"
"""hand-written analysis beside REPORT.md (``<out>/findings.md``), included verbatim: why a
claim fails, with the evidence; the generated parts never interpret, this file does"""

_SAVE = {"dpi": 150, "bbox_inches": "tight", "metadata": {"Software": None}}
_RC = {"svg.hashsalt": "uavdc", "figure.max_open_warning": 0}


# -- inputs ---------------------------------------------------------------------------------

@dataclass
class Inputs:
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    """name -> table, for the usable inputs only"""
    problems: dict[str, str] = field(default_factory=dict)
    """name -> why it is not usable (missing, empty, unreadable, lacks columns)"""
    presets: dict[str, tuple[str | None, list[str]]] = field(default_factory=dict)
    """runs table -> (preset kept, presets dropped), see :func:`aggregate.select_preset`"""

    def get(self, name: str) -> pd.DataFrame | None:
        return self.tables.get(name)


def load_results(results_dir: Path) -> Inputs:
    """Read every known input of ``results_dir``; runs tables keep one preset each."""
    inputs = Inputs()
    for name, needed in INPUTS.items():
        path = Path(results_dir) / f"{name}.csv"
        if not path.is_file():
            inputs.problems[name] = "missing"
            continue
        try:
            table = pd.read_csv(path)
        except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
            inputs.problems[name] = f"unreadable ({type(exc).__name__})"
            continue
        lacking = sorted(needed - set(table.columns))
        if lacking:
            inputs.problems[name] = f"lacks columns {', '.join(lacking)}"
            continue
        if table.empty:
            inputs.problems[name] = "no rows"
            continue
        if "algorithm" in table.columns:
            table["algorithm"] = table["algorithm"].astype(str)
        if name in _RUN_TABLES:
            table, kept, dropped = agg.select_preset(table)
            inputs.presets[name] = (kept, dropped)
        inputs.tables[name] = table
    return inputs


def training_window(e_max: int) -> int:
    """Moving-average window of the training curves: ``E_max // 20`` episodes, between 1 and
    25 (500 episodes -> 25, 60 -> 3, 3 -> 1)."""
    return int(min(25, max(1, e_max // 20)))


# -- formatting -----------------------------------------------------------------------------

def _num(v, digits: int = 4) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def _md_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    out = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_num(c) if not isinstance(c, str) else c for c in r) + " |"
            for r in rows]
    return "\n".join(out)


def _cell(row: pd.Series, scale: float) -> str:
    mean = _num(row["mean"] / scale)
    if not np.isfinite(row["ci_low"]):
        return f"{mean} (n={int(row['n_seeds'])}, no CI)"
    return (f"{mean} [{_num(row['ci_low'] / scale)}, {_num(row['ci_high'] / scale)}] "
            f"(n={int(row['n_seeds'])})")


def _summary_table(summary: pd.DataFrame, x: str | None, scale: float, x_label: str) -> str:
    """Rows: grid values of ``x`` (or one row); columns: algorithms; cells mean [CI] (n)."""
    algs = order_algorithms(summary["algorithm"])
    keys = sorted(summary[x].unique()) if x else [None]
    rows = []
    for k in keys:
        sub = summary if x is None else summary[summary[x] == k]
        by_alg = {a: r for a, r in zip(sub["algorithm"], (r for _, r in sub.iterrows()))}
        rows.append([_num(k) if x else "–",
                     *[_cell(by_alg[a], scale) if a in by_alg else "–" for a in algs]])
    return _md_table([x_label, *[algorithm_label(a) for a in algs]], rows)


def _metrics_table(runs: pd.DataFrame, column: str = "algorithm",
                   order: Sequence[str] | None = None, **bootstrap) -> str:
    """Rows: SDC, EE, Jain (SI-scaled units); columns: the values of ``column`` (algorithms by
    default, in ``order``); cells mean [CI] (n)."""
    if order is None:
        order = order_algorithms(runs[column])
    labels = map(algorithm_label, order) if column == "algorithm" else order
    rows = []
    for metric, unit in (("sdc", "bit"), ("energy_efficiency", "bit/J"), ("jain", "")):
        s = agg.seed_summary(runs, [column], metric, **bootstrap)
        scale, scaled = agg.si_scale(s["mean"], unit) if unit else (1.0, "-")
        by = {a: r for a, r in zip(s[column], (r for _, r in s.iterrows()))}
        rows.append([f"{metric} [{scaled}]",
                     *[_cell(by[a], scale) if a in by else "–" for a in order]])
    return _md_table(["metric", *labels], rows)


def _frame_table(df: pd.DataFrame) -> str:
    return _md_table(list(df.columns), [list(r) for r in df.itertuples(index=False)])


# -- figures --------------------------------------------------------------------------------

@dataclass
class Section:
    """One figure of the report: its PNG (None if not built), caption and tables."""
    name: str
    title: str
    png: str | None = None
    caption: str = ""
    tables: list[tuple[str, str]] = field(default_factory=list)
    """(heading, markdown table)"""
    missing: str = ""
    """why the figure was not built"""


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


def _sweep_section(inputs: Inputs, figures_dir: Path, name: str, source: str, x: str,
                   metric: str, unit: str, title: str,
                   draw: Callable[..., plt.Axes], axis_name: str, **bootstrap) -> Section:
    sec = Section(name, title)
    runs = inputs.get(source)
    if runs is None:
        sec.missing = f"results/{source}.csv {inputs.problems.get(source, 'missing')}"
        return sec
    summary = agg.sweep_summary(runs, x, (metric,), **bootstrap)
    scale, scaled_unit = agg.si_scale(summary["mean"], unit) if unit else (1.0, "-")
    fig, ax = plt.subplots(figsize=(6.0, 4.0))
    draw(summary, ax=ax)
    ax.set_title(f"{title} ({_preset_note(inputs, source).split(';')[0]}, {_seed_note(summary)})",
                 fontsize="medium")
    sec.png = _save(fig, figures_dir, name)
    sec.caption = (f"Mean over seeds; band: 95% percentile-bootstrap CI over seeds "
                   f"({agg.N_RESAMPLES} resamples, fixed seed). Source: `results/{source}.csv`, "
                   f"{_preset_note(inputs, source)}.")
    sec.tables.append((f"{metric} [{scaled_unit}]: mean [95% CI] (n = seeds)",
                       _summary_table(summary, x, scale, axis_name)))
    return sec


def _training_sections(inputs: Inputs, figures_dir: Path, **bootstrap) -> list[Section]:
    history, runs = inputs.get("fig_training_history"), inputs.get("fig_training")
    secs = [Section("fig_training_reward", "Training reward vs episode"),
            Section("fig_training_sdc", "SDC vs training episode")]
    if history is None:
        why = f"results/fig_training_history.csv {inputs.problems.get('fig_training_history')}"
        for s in secs:
            s.missing = why
    else:
        e_max = int(history["episode"].max())
        window = training_window(e_max)
        for sec, metric in zip(secs, ("reward", "sdc")):
            curve = agg.training_curve(history, metric, window, **bootstrap)
            refs = None  # the heuristics do not train: their evaluation SDC as a level line
            if metric == "sdc" and runs is not None:
                refs = agg.seed_summary(runs[runs["algorithm"].isin(REFERENCE_ALGORITHMS)],
                                        ["algorithm"], "sdc", **bootstrap)
            fig, ax = plt.subplots(figsize=(6.0, 4.0))
            plots.plot_training(curve, metric, ax=ax, window=window, references=refs)
            ax.set_title(f"{sec.title} ({_seed_note(curve)})", fontsize="medium")
            sec.png = _save(fig, figures_dir, sec.name)
            sec.caption = (f"Per seed, a trailing {window}-episode moving average (window = "
                           f"E_max // 20 clipped to 1..25, E_max = {e_max}); then the mean over "
                           f"seeds with a 95% bootstrap band. Source: "
                           f"`results/fig_training_history.csv`.")
            tail = agg.final_window(history, metric, 0.1, **bootstrap)
            scale, unit = agg.si_scale(tail["mean"], "bit") if metric == "sdc" else (1.0, "-")
            w = int(tail["window"].max()) if len(tail) else 0
            sec.tables.append((f"{metric} [{unit}] averaged over the last {w} episodes: "
                               f"mean [95% CI] (n = seeds)",
                               _summary_table(tail, None, scale, "final window")))
    if runs is not None:
        secs[1].tables.append(("Evaluation after training, on fresh fading (learners: greedy "
                               "policy, noise off; the references do not train; the claims use "
                               "these SDC numbers, and the training curves above for reward) "
                               f"(`results/fig_training.csv`, "
                               f"{_preset_note(inputs, 'fig_training')}): mean [95% CI] (n)",
                               _metrics_table(runs, **bootstrap)))
    return secs


def _trajectory_sections(inputs: Inputs, figures_dir: Path, **bootstrap) -> list[Section]:
    secs = [Section("fig_trajectory_2d", "RLA trajectory, top view"),
            Section("fig_trajectory_3d", "RLA trajectory, 3-D")]
    picked = agg.pick_trajectory(inputs.get("fig_trajectory_path"),
                                 inputs.get("fig_trajectory_gns"))
    if picked is None:
        for s in secs:
            s.missing = ("results/fig_trajectory_path.csv "
                         f"{inputs.problems.get('fig_trajectory_path')}")
        return secs
    path, gns, alg, seed = picked
    n_seeds = inputs.get("fig_trajectory_path").query("algorithm == @alg")["seed"].nunique()
    label = algorithm_label(alg)
    title = f"{label} trajectory, seed {seed} (the first of {n_seeds} seeds)"
    r_h = plots.horizontal_coverage_radius(path)
    note = "" if alg == "rla" else f" RLA is absent from the path table, so {label} is shown."
    if gns.empty:
        note += " No GN positions for this seed (`results/fig_trajectory_gns.csv` " \
                f"{inputs.problems.get('fig_trajectory_gns', 'has none for it')})."
    runs = inputs.get("fig_trajectory")
    if runs is not None:
        row = runs[(runs["algorithm"] == alg) & (runs["seed"] == seed)]
        if len(row):
            r = row.iloc[0]
            sdc_scale, sdc_unit = agg.si_scale([r["sdc"]], "bit")
            note += (f" This run: SDC {_num(r['sdc'] / sdc_scale)} {sdc_unit}, "
                     f"Jain {_num(r['jain'], 3)}.")
    for sec, draw, kw in ((secs[0], plots.plot_trajectory_2d, {}),
                          (secs[1], plots.plot_trajectory_3d, {"projection": "3d"})):
        fig = plt.figure(figsize=(7.0, 5.0) if kw else (7.5, 5.5))
        ax = fig.add_subplot(111, **kw)
        draw(path, gns, ax=ax, algorithm=alg)
        ax.set_title(title, fontsize="medium")
        sec.title = title + (", top view" if not kw else ", 3-D")
        sec.png = _save(fig, figures_dir, sec.name)
        what = (f"Circles: where the UAV at altitude {path['altitude'].median():g} m is "
                f"within d_th = {path['coverage_radius'].median():g} m (3-D) of a GN, i.e. "
                f"horizontal radius {r_h:.0f} m (clipped to the flying area, dashed)."
                if not kw else "GNs on the ground (z = 0), the trajectory at its altitude and "
                "its ground projection (dotted).")
        sec.caption = (f"Greedy evaluation trajectory ({len(path)} positions, the first one "
                       f"the start). "
                       + what + note)
    if runs is not None:
        secs[0].tables.append(("Evaluation of every trajectory run (`results/fig_trajectory.csv`, "
                               f"{_preset_note(inputs, 'fig_trajectory')}): mean [95% CI] (n)",
                               _metrics_table(runs, **bootstrap)))
    return secs


# -- provenance -----------------------------------------------------------------------------

def _inner_loop_section(inputs: Inputs, figures_dir: Path, **bootstrap) -> Section:
    """RLA with the MMSE inner loop against the SCA + SDR inner loop, paired by seed."""
    sec = Section("fig_inner_loop", "Inner loop: closed-form MMSE vs SCA + SDR inside RLA")
    runs = inputs.get("fig_inner_loop")
    if runs is None:
        sec.missing = f"results/fig_inner_loop.csv {inputs.problems.get('fig_inner_loop', 'missing')}"
        return sec
    wide = runs.pivot_table(index="seed", columns="algorithm", values=["sdc", "train_seconds"],
                            aggfunc="mean")
    if not {("sdc", "rla"), ("sdc", "rla_sca")} <= set(wide.columns):
        sec.missing = "results/fig_inner_loop.csv lacks one of rla, rla_sca"
        return sec
    wide = wide.dropna(subset=[("sdc", "rla"), ("sdc", "rla_sca")])
    sdc_m, sdc_s = wide[("sdc", "rla")].to_numpy(float), wide[("sdc", "rla_sca")].to_numpy(float)
    t_m, t_s = (wide[("train_seconds", a)].to_numpy(float) for a in ("rla", "rla_sca"))
    rel = (sdc_s - sdc_m) / np.abs(sdc_m)  # per seed, SCA relative to MMSE
    scale, unit = agg.si_scale(np.concatenate([sdc_m, sdc_s]), "bit")

    fig, (left, right) = plt.subplots(1, 2, figsize=(8.5, 3.8))
    lo, hi = float(min(sdc_m.min(), sdc_s.min())) / scale, float(max(sdc_m.max(), sdc_s.max())) / scale
    pad = 0.05 * (hi - lo or 1.0)
    left.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.6", linestyle=":", linewidth=1)
    left.scatter(sdc_m / scale, sdc_s / scale, color=plots.algorithm_style("rla_sca")["color"],
                 edgecolor="black", zorder=3)
    left.set_xlabel(f"evaluation SDC, MMSE inner loop [{unit}]")
    left.set_ylabel(f"evaluation SDC, SCA + SDR inner loop [{unit}]")
    left.set_title("same seed, same SDC?", fontsize="medium")
    idx = np.arange(len(t_m))
    for off, t, alg in ((-0.2, t_m, "rla"), (0.2, t_s, "rla_sca")):
        st = plots.algorithm_style(alg)
        right.bar(idx + off, t, width=0.4, color=st["color"], label=st["label"])
    right.set_yscale("log")
    right.set_xticks(idx, [str(int(s)) for s in wide.index])
    right.set_xlabel("seed")
    right.set_ylabel("training wall time [s]")
    right.set_title("how much faster?", fontsize="medium")
    right.legend(fontsize="small")
    kept = inputs.presets.get("fig_inner_loop", (None, []))[0]
    fig.suptitle(f"RLA inner loop (preset {kept}, {len(idx)} seeds)", fontsize="medium")
    fig.tight_layout()
    sec.png = _save(fig, figures_dir, sec.name)
    point = runs.iloc[0]
    sec.caption = (f"Each seed trains RLA twice, identical but for the beamformer of the inner "
                   f"loop (M = {int(point['M'])}, K = {int(point['K'])}, P_max = "
                   f"{point['P_max']:g} W), and evaluates the greedy policy on the same fresh "
                   f"fading. Left: evaluation SDC, one dot per seed (dotted: equal). Right: "
                   f"training wall time per run (log scale). Source: `results/fig_inner_loop.csv`, "
                   f"{_preset_note(inputs, 'fig_inner_loop')}.")
    rows = [[str(int(seed)), _num(a / scale), _num(b / scale), f"{r:+.2e}", _num(ta, 3),
             _num(tb, 3), _num(tb / ta, 3)]
            for seed, a, b, r, ta, tb in zip(wide.index, sdc_m, sdc_s, rel, t_m, t_s)]
    ratio = t_s / t_m
    rows.append(["all", _num(sdc_m.mean() / scale), _num(sdc_s.mean() / scale),
                 f"max abs {np.abs(rel).max():.2e}", _num(t_m.mean(), 3), _num(t_s.mean(), 3),
                 f"{np.median(ratio):.3g} (median)"])
    sec.tables.append((f"Per seed: evaluation SDC [{unit}], relative SDC difference (SCA - MMSE) "
                       f"/ MMSE, training seconds and their ratio",
                       _md_table(["seed", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                                  "train s, MMSE", "train s, SCA", "SCA / MMSE time"], rows)))
    swap = inputs.get("diag_inner_loop")
    if swap is not None:  # one trained policy, both inner loops: the beamformer alone
        rel_s = (swap["sdc_sca"] - swap["sdc_mmse"]) / swap["sdc_mmse"].abs()
        t_ratio = swap["eval_seconds_sca"] / swap["eval_seconds_mmse"]
        rows = [[str(int(r.seed)), _num(r.sdc_mmse / scale), _num(r.sdc_sca / scale), f"{d:+.2e}",
                 _num(r.eval_seconds_mmse, 3), _num(r.eval_seconds_sca, 3), _num(t, 3)]
                for r, d, t in zip(swap.itertuples(), rel_s, t_ratio)]
        rows.append(["all", _num(swap["sdc_mmse"].mean() / scale),
                     _num(swap["sdc_sca"].mean() / scale), f"max abs {rel_s.abs().max():.2e}",
                     _num(swap["eval_seconds_mmse"].mean(), 3),
                     _num(swap["eval_seconds_sca"].mean(), 3), f"{t_ratio.median():.3g} (median)"])
        sec.tables.append((
            f"One trained policy, both inner loops (`results/diag_inner_loop.csv`, "
            f"`python -m reports.diagnostics`): RLA trained with MMSE, its greedy policy evaluated "
            f"on the same fading with MMSE and with SCA + SDR beams; SDC [{unit}] and evaluation "
            f"seconds",
            _md_table(["seed", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                       "eval s, MMSE", "eval s, SCA", "SCA / MMSE time"], rows)))
    return sec


def _diagnostics_md(inputs: Inputs, **bootstrap) -> str:
    """The diagnostic tables of ``python -m reports.diagnostics`` (empty if none was run)."""
    training = inputs.get("fig_training")  # its M is the default scenario's
    default_m = int(training["M"].iloc[0]) if training is not None and "M" in training else None
    parts = [_codebook_md(inputs.get("diag_codebook"), default_m, **bootstrap),
             _alo_beams_md(inputs.get("diag_alo_beams"), **bootstrap)]
    return "\n\n".join(p for p in parts if p)


def _codebook_md(diag: pd.DataFrame | None, default_m: int | None, **bootstrap) -> str:
    if diag is None:
        return ""
    order = list(dict.fromkeys(diag["variant"]))  # the order the diagnostic wrote them in
    if default_m is None or not (diag["M"] == default_m).any():
        default_m = int(diag["M"].iloc[0])
    main = diag[diag["M"] == default_m]
    out = [
        "## Diagnostic: one flight, five families of beams", "",
        "Generated from `results/diag_codebook.csv` (`python -m reports.diagnostics codebook`, "
        "stage `diagnostics`): the greedy reference's flight (nearest unserved GN, full power; "
        "random flight for the last column) on the default scenario, so that only the receive "
        "beams differ; no training, 10 evaluation episodes per layout seed on the fading a "
        "training run of that seed is evaluated on (so the MMSE column is the `greedy` reference "
        "of `fig_training`); mean [95% CI] (n = seeds). `aimed from q[n]`: each GN's DFT beam "
        "is the one nearest its geometric direction from where the slot's move ends, i.e. where "
        "the GNs transmit; `aimed from q[n-1]`: from where the UAV was when the beams were "
        f"chosen. Both are heuristics, not bounds. M = {default_m}:", "",
        _metrics_table(main, "variant", order, **bootstrap)]
    if diag["M"].nunique() > 1:
        rows = []
        scale, unit = agg.si_scale(diag["sdc"], "bit")
        for m, grp in diag.groupby("M", sort=True):
            s = agg.seed_summary(grp, ["variant"], "sdc", **bootstrap).set_index("variant")
            rows.append([str(int(m)), *[_cell(s.loc[v], scale) if v in s.index else "–"
                                        for v in order]])
        out += ["", f"The same SDC [{unit}] against the number of antennas M:", "",
                _md_table(["M", *order], rows)]
    return "\n".join(out)


def _alo_beams_md(diag: pd.DataFrame | None, **bootstrap) -> str:
    if diag is None:
        return ""
    order = list(dict.fromkeys(diag["variant"]))
    own = diag[diag["variant"] == order[0]]  # acting as trained: the policy's own beam picks
    chance = float(own["chance"].iloc[0])
    seeds = ", ".join(str(int(s)) for s in sorted(own["seed"].unique()))
    out = [
        "## Diagnostic: the codebook learners' own flights with their beams replaced", "",
        "Generated from `results/diag_alo_beams.csv` (`python -m reports.diagnostics alo_beams`, "
        f"stage `diag_alo`): ALO and DDQN-ALO trained exactly as in `fig_training` (seeds "
        f"{seeds}; the diagnostic checks that re-evaluating each policy reproduces its run's own "
        "evaluation SDC), then evaluated on the same fading with their beam branches kept or "
        "replaced, their moves and powers their own; mean [95% CI] (n = seeds)."]
    for alg in order_algorithms(diag["algorithm"]):
        out += ["", f"{algorithm_label(alg)}:", "",
                _metrics_table(diag[diag["algorithm"] == alg], "variant", order, **bootstrap)]
    out += ["", f"How often a policy's own beam pick (acting as trained) for a GN that transmits "
            f"is the DFT beam nearest its direction from q[n] or from q[n-1] (chance "
            f"{chance:.1%}; within one index {3 * chance:.1%}):", "",
            _md_table(["algorithm", "seed", "transmissions", "pick = q[n] beam",
                       "pick = q[n-1] beam", "pick within 1 of q[n] beam"],
                      [[algorithm_label(r.algorithm), str(int(r.seed)), int(r.transmissions),
                        f"{r.pick_is_qn_beam:.1%}", f"{r.pick_is_qn1_beam:.1%}",
                        f"{r.pick_within_1_of_qn:.1%}"] for r in own.itertuples()])]
    return "\n".join(out)


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                             timeout=10, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def provenance(root: Path = ROOT) -> dict[str, str]:
    """Commit, date (UTC; ``SOURCE_DATE_EPOCH`` if set) and package versions."""
    commit = _git(root, "rev-parse", "HEAD")
    if commit:
        dirty = _git(root, "status", "--porcelain", "--untracked-files=no")
        commit += " (with uncommitted changes to tracked files)" if dirty else ""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    now = (dt.datetime.fromtimestamp(int(epoch), dt.timezone.utc) if epoch and epoch.isdigit()
           else dt.datetime.now(dt.timezone.utc))
    versions = {"python": platform.python_version()}
    for pkg in ("uavdc", "numpy", "pandas", "matplotlib", "seaborn", "torch", "mlflow", "dvc"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:  # uavdc runs from the checkout: the commit says
            pass
    return {"commit": commit or "unknown (no git repository)",
            "date": now.strftime("%Y-%m-%d %H:%M UTC"),
            "versions": ", ".join(f"{k} {v}" for k, v in versions.items())}


# -- the report -----------------------------------------------------------------------------

def _claims_md(claims: list[ClaimResult]) -> str:
    out = ["## Paper claims", "",
           "Each claim of DESIGN.md section 5, tested on the seed means of the runs above. "
           "`not evaluated`: the data cannot decide (a figure or an algorithm is missing, or a "
           "grid has one point); a part that fails makes a claim fail even when other parts "
           "are missing.", ""]
    out.append(_md_table(["claim", "statement", "verdict"],
                         [[str(c.number), c.statement, f"**{c.verdict}**"] for c in claims]))
    for c in claims:
        out += ["", f"### Claim {c.number}: {c.verdict}", "", f"> {c.statement}", "",
                f"**Rule.** {c.rule}", "", f"**Result.** {c.explanation}", ""]
        if not c.numbers.empty:
            table = _frame_table(c.numbers)
            if len(c.numbers) > 12:
                out += ["<details><summary>The numbers "
                        f"({len(c.numbers)} rows)</summary>", "", table, "", "</details>"]
            else:
                out.append(table)
    return "\n".join(out)


def _disagreements(claims: list[ClaimResult], inputs: Inputs) -> list[str]:
    lines = []
    for c in claims:
        if c.holds is False:
            lines.append(f"- **Claim {c.number} does not hold here.** {c.statement} "
                         f"Our data: {c.explanation}.")
    for c in claims:
        if c.holds is None:
            lines.append(f"- Claim {c.number} could not be evaluated: {c.explanation}.")
    other = {name: k for name, (k, _) in inputs.presets.items()
             if k and k != "paper" and name not in _EXTRA_TABLES}
    if other:
        by_preset: dict[str, list[str]] = {}
        for name, k in other.items():
            by_preset.setdefault(k, []).append(name)
        what = "; ".join(f"{', '.join(names)}: preset {k}" for k, names in by_preset.items())
        hist = inputs.get("fig_training_history")
        budget = ""
        if hist is not None and "fig_training" in other:
            budget = (f" (E_max = {int(hist['episode'].max())} training episodes, against the "
                      f"paper's 500)")
        lines.append(f"- Not on the paper preset: {what}{budget}. A smaller training budget "
                     "and fewer seeds than the paper, so those verdicts may change with the "
                     "full budget.")
    return lines


def render_report(sections: list[Section], claims: list[ClaimResult], inputs: Inputs,
                  prov: dict[str, str], findings: str = "") -> str:
    """The REPORT.md text: pure function of the sections, claims, inputs, provenance and the
    hand-written ``findings`` (markdown, may be empty)."""
    counts = {v: sum(c.verdict == v for c in claims)
              for v in ("holds", "does not hold", "not evaluated")}
    built = [s for s in sections if s.png]
    lines = ["# Reproduction report: UAV-enabled data collection via Rainbow learning", "",
             "Generated by `python -m reports.build` (stage `report` of `dvc.yaml`); do not edit "
             "by hand. The paper's figures are empty boxes, so there are no published numbers "
             "to match: this report checks the paper's qualitative claims against our runs.", "",
             "## Summary", "",
             f"- Figures built: {len(built)} of {len(sections)}.",
             f"- Paper claims: {counts['holds']} hold, {counts['does not hold']} do not hold, "
             f"{counts['not evaluated']} not evaluated (of {len(claims)}).",
             f"- Presets in the data: {_presets_line(inputs)}.",
             f"- Seeds: {_seeds_line(inputs)}."]
    if inputs.problems:
        lines.append("- Missing inputs: " + "; ".join(
            f"`results/{k}.csv` {v}" for k, v in inputs.problems.items()) + ".")
    lines += ["", "## Where this reproduction disagrees with the paper", ""]
    dis = _disagreements(claims, inputs)
    lines += dis or ["- Nowhere: every claim of the paper holds on these runs."]
    if findings:
        lines += ["", "## Why: analysis of the disagreements", "",
                  f"*Written by hand in `reports/{FINDINGS}` from the evidence it cites; "
                  "included here verbatim.*", "", findings.strip()]
    diag = _diagnostics_md(inputs)
    if diag:
        lines += ["", diag]
    lines += ["", "## Figures", ""]
    for s in sections:
        lines += [f"### {s.title}", ""]
        if not s.png:
            lines += [f"*`{s.name}.png` not built: {s.missing}.*", ""]
            continue
        lines += [f"![{s.name}]({s.png})", "", f"*{s.caption}*", ""]
        for heading, table in s.tables:
            lines += [f"{heading}:", "", table, ""]
    lines += [_claims_md(claims), "", "## Provenance", "",
              f"- Presets: {_presets_line(inputs)}.",
              f"- Seeds: {_seeds_line(inputs)}.",
              f"- Runs: {_runs_line(inputs)}.",
              f"- Git commit: {prov['commit']}.",
              f"- Built: {prov['date']}.",
              f"- Packages: {prov['versions']}.",
              f"- Statistics: mean over seeds; 95% percentile bootstrap over seeds, "
              f"{agg.N_RESAMPLES} resamples, `random_state={agg.RANDOM_STATE}`.", ""]
    return "\n".join(lines)


def _presets_line(inputs: Inputs) -> str:
    if not inputs.presets:
        return "none (no runs tables)"
    if len(set(map(repr, inputs.presets.values()))) == 1:
        kept, dropped = next(iter(inputs.presets.values()))
        return f"{kept or 'unknown'} (every runs table)" + (
            f"; rows of {', '.join(dropped)} ignored" if dropped else "")
    parts = []
    for name, (kept, dropped) in inputs.presets.items():
        parts.append(f"{name}: {kept or 'unknown'}" + (f" (ignored: {', '.join(dropped)})"
                                                       if dropped else ""))
    return "; ".join(parts)


def _seeds_line(inputs: Inputs) -> str:
    parts = []
    for name in (*_RUN_TABLES, "fig_training_history", "fig_trajectory_path"):
        t = inputs.get(name)
        if t is not None:
            seeds = sorted(int(s) for s in t["seed"].unique())
            parts.append(f"{name} {_ranges(seeds)}")
    return "; ".join(parts) if parts else "none"


def _runs_line(inputs: Inputs) -> str:
    tables = {name: inputs.get(name) for name in _RUN_TABLES if inputs.get(name) is not None}
    if not tables:
        return "none"
    return (", ".join(f"{name} {len(t)}" for name, t in tables.items())
            + _distinct_runs(list(tables.values())))


def _distinct_runs(tables: list[pd.DataFrame]) -> str:
    """Figures share runs (fig_energy is fig_power's runs; the default point is in every sweep),
    so the per-figure counts overstate what was trained. Count the distinct ``run_key`` values
    and sum their train + eval seconds; each part only when every table has its columns."""
    columns = set.intersection(*(set(t.columns) for t in tables))
    if "run_key" not in columns:
        return ""
    runs = pd.concat(tables, ignore_index=True).drop_duplicates("run_key")
    text = f"; {len(runs)} distinct runs"
    if {"train_seconds", "eval_seconds"} <= columns:
        seconds = runs["train_seconds"] + runs["eval_seconds"]
        text += f", {seconds.sum() / 3600:.3g} core-hours of training and evaluation"
    return text


def _ranges(values: list[int]) -> str:
    if not values:
        return "none"
    out, start, prev = [], values[0], values[0]
    for v in [*values[1:], None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ",".join(out)


def build(results_dir: Path = ROOT / "results", out_dir: Path = ROOT / "reports",
          **bootstrap) -> Path:
    """Write ``<out_dir>/figures/*.png`` and ``<out_dir>/REPORT.md``; return the report path.

    Figures whose inputs are missing are not drawn, and a stale PNG of that name is removed,
    so the folder always matches the report.
    """
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    figures_dir = out_dir / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    inputs = load_results(results_dir)
    with plt.rc_context(_RC), sns.axes_style("whitegrid"), sns.plotting_context("notebook", 0.9):
        sections = [
            *_training_sections(inputs, figures_dir, **bootstrap),
            _sweep_section(inputs, figures_dir, "fig_antenna", "fig_antenna", "M", "sdc", "bit",
                           "SDC vs receive antennas M", plots.plot_antenna, "M", **bootstrap),
            _sweep_section(inputs, figures_dir, "fig_power", "fig_power", "P_max", "sdc", "bit",
                           "SDC vs power cap P_max", plots.plot_power, "P_max [W]", **bootstrap),
            _sweep_section(inputs, figures_dir, "fig_energy",
                           "fig_energy" if inputs.get("fig_energy") is not None else "fig_power",
                           "P_max", "energy_efficiency", "bit/J",
                           "Energy efficiency vs power cap P_max", plots.plot_energy,
                           "P_max [W]", **bootstrap),
            _sweep_section(inputs, figures_dir, "fig_jain", "fig_jain", "K", "jain", "",
                           "Jain index vs ground nodes K", plots.plot_jain, "K", **bootstrap),
            *_trajectory_sections(inputs, figures_dir, **bootstrap),
            _inner_loop_section(inputs, figures_dir, **bootstrap),
        ]
    for s in sections:
        if s.png is None:
            (figures_dir / f"{s.name}.png").unlink(missing_ok=True)
    claims = evaluate_claims(inputs.tables)
    report = out_dir / "REPORT.md"
    findings_path = out_dir / FINDINGS
    findings = findings_path.read_text(encoding="utf-8") if findings_path.is_file() else ""
    report.write_text(render_report(sections, claims, inputs, provenance(ROOT), findings),
                      encoding="utf-8")
    return report


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reports.build",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--results", type=Path, default=ROOT / "results",
                        help="folder with the sweep export results/*.csv (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=ROOT / "reports",
                        help="writes OUT/REPORT.md and OUT/figures/*.png (default: %(default)s)")
    args = parser.parse_args(argv)
    report = build(args.results, args.out)
    print(f"wrote {report} and {report.parent / 'figures'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

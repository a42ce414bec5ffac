"""The paper's figures, redrawn: one function per figure, ``f(table, ax=None) -> Axes``.

Plot functions draw; they compute nothing beyond unit scaling. Lines and bands come from the
summary tables of :mod:`reports.aggregate` (``mean``, ``ci_low``, ``ci_high`` per algorithm and
x value), so the bands in a figure are exactly the intervals in the report's tables. Colours
are seaborn's colour-blind palette, fixed per algorithm so that an algorithm looks the same in
every figure; the heuristic references (``random``, ``greedy``) are dashed grey lines.
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Rectangle
from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

from uavdc.algorithms import REFERENCE_ALGORITHMS, algorithm_label, order_algorithms

from .aggregate import si_scale

__all__ = ["algorithm_style", "plot_lines", "plot_training", "plot_antenna", "plot_power", "plot_energy",
           "plot_energy_antenna", "plot_jain", "plot_inner_loop", "plot_trajectory_2d", "plot_trajectory_3d",
           "horizontal_coverage_radius", "plot_comparison", "VERDICT_COLOURS"]

_PALETTE = sns.color_palette("colorblind", 10)
_COLOURS = {"rla": _PALETTE[0], "alo": _PALETTE[1], "ddqn_alo": _PALETTE[2], "fbs": _PALETTE[3],
            "rla_sca": _PALETTE[4], "alo_plus": _PALETTE[8]}
_REFERENCE_STYLE = {"random": {"color": "0.55", "linestyle": (0, (5, 3)), "marker": None},
                    "greedy": {"color": "0.3", "linestyle": (0, (5, 2, 1, 2)), "marker": None},
                    "greedy_codebook": {"color": "0.15", "linestyle": (0, (1, 1.5)), "marker": None}}
_MARKERS = {"rla": "o", "alo": "s", "ddqn_alo": "^", "fbs": "D", "rla_sca": "v", "alo_plus": "P"}
_BAND_ALPHA = 0.2


def algorithm_style(name: str) -> dict:
    """``color``, ``linestyle``, ``marker`` and ``label`` of an algorithm's line."""
    if name in _REFERENCE_STYLE:
        return {**_REFERENCE_STYLE[name], "label": algorithm_label(name)}
    colour = _COLOURS.get(name)
    if colour is None:  # unknown algorithm: a free palette colour, stable per name
        # the palette without the fixed colours and its grey (index 7, the references' family)
        free = [c for c in _PALETTE if c not in _COLOURS.values() and c != _PALETTE[7]]
        colour = free[sum(map(ord, name)) % len(free)]
    return {"color": colour, "linestyle": "-", "marker": _MARKERS.get(name, "o"),
            "label": algorithm_label(name)}


def _axes(ax: Axes | None, **subplot) -> Axes:
    if ax is not None:
        return ax
    _, ax = plt.subplots(figsize=(6.0, 4.0), subplot_kw=subplot or None)
    return ax


def _metric(summary: pd.DataFrame, metric: str) -> pd.DataFrame:
    return summary[summary["metric"] == metric] if "metric" in summary.columns else summary


def plot_lines(summary: pd.DataFrame, x: str, *, ax: Axes | None = None, scale: float = 1.0,
               xlabel: str = "", ylabel: str = "", logx: bool = False,
               markers: bool = True) -> Axes:
    """One line per algorithm through ``mean / scale`` against ``x``, with the band
    ``[ci_low, ci_high] / scale`` (none where a CI is NaN, i.e. a single seed)."""
    ax = _axes(ax)
    for alg in order_algorithms(summary["algorithm"]):
        d = summary[summary["algorithm"] == alg].sort_values(x)
        st = algorithm_style(alg)
        ref = alg in REFERENCE_ALGORITHMS
        sns.lineplot(x=d[x].to_numpy(float), y=d["mean"].to_numpy(float) / scale, ax=ax,
                     color=st["color"], linestyle=st["linestyle"], label=st["label"],
                     marker=st["marker"] if markers else None, markersize=5, errorbar=None,
                     linewidth=1.2 if ref else 1.8, zorder=2 if ref else 3)
        lo, hi = d["ci_low"].to_numpy(float) / scale, d["ci_high"].to_numpy(float) / scale
        if np.isfinite(lo).any():
            ax.fill_between(d[x].to_numpy(float), lo, hi, color=st["color"], linewidth=0,
                            alpha=_BAND_ALPHA * (0.6 if ref else 1.0))
    if logx:
        ax.set_xscale("log")
    grid = np.unique(summary[x].to_numpy(float))
    if 0 < len(grid) <= 12:
        ax.xaxis.set_major_locator(FixedLocator(grid))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if len(summary):
        ax.legend(frameon=True, fontsize="small")
    return ax


def plot_training(curve: pd.DataFrame, metric: str = "reward", ax: Axes | None = None,
                  window: int = 1, references: pd.DataFrame | None = None) -> Axes:
    """Learning curve (:func:`reports.aggregate.training_curve`) of ``metric`` (``reward`` [-] or
    ``sdc`` [bit]); ``window`` is only named in the axis label. ``references``: ``algorithm, mean``
    rows drawn as level lines, for the heuristics that do not train (their evaluation value)."""
    refs = references if references is not None else pd.DataFrame(columns=["algorithm", "mean"])
    if metric == "sdc":
        scale, unit = si_scale(pd.concat([curve["mean"], refs["mean"]]), "bit")
        ylabel = f"SDC per episode [{unit}]"
    else:
        scale, ylabel = 1.0, "episode reward [-]"
    if window > 1:
        ylabel += f"\n({window}-episode moving average)"
    ax = plot_lines(curve, "episode", ax=ax, scale=scale, xlabel="training episode",
                    ylabel=ylabel, markers=False)
    for alg, value in zip(refs["algorithm"], refs["mean"]):
        st = algorithm_style(alg)
        ax.axhline(float(value) / scale, color=st["color"], linestyle=st["linestyle"],
                   linewidth=1.2, zorder=2, label=f"{st['label']}, evaluation")
    if len(refs):
        ax.legend(frameon=True, fontsize="small")
    return ax


def plot_antenna(summary: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """SDC [Gbit-scaled] against the number of receive antennas M (``sweep_summary(.., "M")``)."""
    d = _metric(summary, "sdc")
    scale, unit = si_scale(d["ci_high"].fillna(d["mean"]), "bit")
    return plot_lines(d, "M", ax=ax, scale=scale, xlabel="receive antennas M",
                      ylabel=f"sum data collected (SDC) [{unit}]")


def plot_power(summary: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """SDC against the GN power cap P_max [W], log x-axis (``sweep_summary(.., "P_max")``)."""
    d = _metric(summary, "sdc")
    scale, unit = si_scale(d["ci_high"].fillna(d["mean"]), "bit")
    return plot_lines(d, "P_max", ax=ax, scale=scale, xlabel="GN power cap $P_{max}$ [W]",
                      ylabel=f"sum data collected (SDC) [{unit}]", logx=True)


def plot_energy(summary: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """Energy efficiency [bit/J, SI-scaled] against P_max [W], log x-axis."""
    d = _metric(summary, "energy_efficiency")
    scale, unit = si_scale(d["ci_high"].fillna(d["mean"]), "bit/J")
    return plot_lines(d, "P_max", ax=ax, scale=scale, xlabel="GN power cap $P_{max}$ [W]",
                      ylabel=f"energy efficiency [{unit}]", logx=True)


def plot_energy_antenna(summary: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """Energy efficiency [bit/J, SI-scaled] against the number of receive antennas M
    (``sweep_summary(.., "M")`` of the antenna sweep's runs)."""
    d = _metric(summary, "energy_efficiency")
    scale, unit = si_scale(d["ci_high"].fillna(d["mean"]), "bit/J")
    return plot_lines(d, "M", ax=ax, scale=scale, xlabel="receive antennas M",
                      ylabel=f"energy efficiency [{unit}]")


def plot_jain(summary: pd.DataFrame, ax: Axes | None = None) -> Axes:
    """Jain fairness index [-] against the number of GNs K; y-axis fixed to [0, 1.02]."""
    ax = plot_lines(_metric(summary, "jain"), "K", ax=ax, xlabel="ground nodes K",
                    ylabel="Jain fairness index [-]")
    ax.set_ylim(0.0, 1.02)
    return ax


def plot_inner_loop(paired: pd.DataFrame, axes: Sequence[Axes] | None = None) -> Sequence[Axes]:
    """RLA with the MMSE inner loop against RLA with SCA + SDR (``paired``: ``seed, sdc_mmse,
    sdc_sca`` [bit], ``train_seconds_mmse, train_seconds_sca`` [s]). Left: evaluation SDC, one dot
    per seed, dotted diagonal = equal. Right: training wall time per seed, log scale."""
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(8.5, 3.8))
    left, right = axes
    sdc_m, sdc_s = paired["sdc_mmse"].to_numpy(float), paired["sdc_sca"].to_numpy(float)
    scale, unit = si_scale(np.concatenate([sdc_m, sdc_s]), "bit")
    lo = float(min(sdc_m.min(), sdc_s.min())) / scale
    hi = float(max(sdc_m.max(), sdc_s.max())) / scale
    pad = 0.05 * (hi - lo or 1.0)
    left.plot([lo - pad, hi + pad], [lo - pad, hi + pad], color="0.6", linestyle=":", linewidth=1)
    left.scatter(sdc_m / scale, sdc_s / scale, color=algorithm_style("rla_sca")["color"],
                 edgecolor="black", zorder=3)
    left.set_xlabel(f"evaluation SDC, MMSE inner loop [{unit}]")
    left.set_ylabel(f"evaluation SDC, SCA + SDR inner loop [{unit}]")
    left.set_title("same seed, same SDC?", fontsize="medium")
    idx = np.arange(len(paired))
    for off, column, alg in ((-0.2, "train_seconds_mmse", "rla"),
                             (0.2, "train_seconds_sca", "rla_sca")):
        st = algorithm_style(alg)
        right.bar(idx + off, paired[column].to_numpy(float), width=0.4, color=st["color"],
                  label=st["label"])
    right.set_yscale("log")
    right.set_xticks(idx, [str(int(s)) for s in paired["seed"]])
    right.set_xlabel("seed")
    right.set_ylabel("training wall time [s]")
    right.set_title("how much faster?", fontsize="medium")
    right.legend(fontsize="small")
    return axes


def horizontal_coverage_radius(path: pd.DataFrame) -> float:
    """Horizontal radius [m] around a GN inside which the UAV schedules it:
    ``sqrt(d_th^2 - H^2)`` with ``d_th`` the path's ``coverage_radius`` (a 3-D distance) and
    ``H`` its median ``altitude``; 0 if the UAV flies above ``d_th``."""
    d_th = float(path["coverage_radius"].median())
    h = float(path["altitude"].median())
    return float(np.sqrt(max(d_th**2 - h**2, 0.0)))


def _endpoints(ax: Axes, xs, ys, zs=None) -> None:
    kw3 = {} if zs is None else {"zs": [zs[0]]}
    ax.scatter([xs[0]], [ys[0]], marker="^", s=80, color=_PALETTE[2], edgecolor="black",
               zorder=5, label="start", **kw3)
    kw3 = {} if zs is None else {"zs": [zs[-1]]}
    ax.scatter([xs[-1]], [ys[-1]], marker="s", s=70, color=_PALETTE[3], edgecolor="black",
               zorder=5, label="end", **kw3)


def plot_trajectory_2d(path: pd.DataFrame, gns: pd.DataFrame, ax: Axes | None = None,
                       algorithm: str = "rla") -> Axes:
    """Top view of one trajectory (``step, x, y, altitude, coverage_radius, area`` [m]) over the
    GNs (``gn, x, y`` [m]), each with the circle inside which the UAV schedules it
    (:func:`horizontal_coverage_radius`); the square is the flying area."""
    ax = _axes(ax)
    path = path.sort_values("step")
    area = float(path["area"].max())
    r = horizontal_coverage_radius(path)
    bounds = ax.add_patch(Rectangle((0, 0), area, area, fill=False, edgecolor="0.4",
                                    linewidth=1.0, linestyle="--", label="flying area"))
    for i, (gx, gy) in enumerate(zip(gns["x"], gns["y"])):
        for patch in (Circle((gx, gy), r, facecolor=_PALETTE[0], alpha=0.06, edgecolor="none"),
                      Circle((gx, gy), r, fill=False, edgecolor="0.6", linewidth=0.6,
                             linestyle=":", label="coverage ($d_{th}$)" if i == 0 else None)):
            ax.add_patch(patch).set_clip_path(bounds)  # the UAV never leaves the area
    ax.scatter(gns["x"], gns["y"], marker="o", s=22, color="black", zorder=4, label="GN")
    st = algorithm_style(algorithm)
    ax.plot(path["x"], path["y"], color=st["color"], marker=".", markersize=5, linewidth=1.6,
            zorder=3, label=f"{st['label']} trajectory")
    _endpoints(ax, path["x"].to_numpy(), path["y"].to_numpy())
    pad = 0.04 * area
    ax.set_xlim(-pad, area + pad)
    ax.set_ylim(-pad, area + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=True)
    return ax


def plot_trajectory_3d(path: pd.DataFrame, gns: pd.DataFrame, ax: Axes | None = None,
                       algorithm: str = "rla") -> Axes:
    """3-D view: the trajectory at its altitude [m], its ground shadow, the GNs at z = 0 (tables
    as in :func:`plot_trajectory_2d`; ``ax`` a 3-D Axes or None)."""
    ax = _axes(ax, projection="3d")
    path = path.sort_values("step")
    xs, ys, zs = (path[c].to_numpy(float) for c in ("x", "y", "altitude"))
    area = float(path["area"].max())
    st = algorithm_style(algorithm)
    ax.scatter(gns["x"], gns["y"], np.zeros(len(gns)), marker="o", s=14, color="black",
               label="GN", depthshade=False)
    ax.plot(xs, ys, np.zeros_like(zs), color="0.6", linestyle=":", linewidth=1.0,
            label="ground projection")
    ax.plot(xs, ys, zs, color=st["color"], marker=".", markersize=4, linewidth=1.8,
            label=f"{st['label']} trajectory")
    for i in (0, len(xs) - 1):
        ax.plot([xs[i]] * 2, [ys[i]] * 2, [0, zs[i]], color="0.5", linewidth=0.6)
    _endpoints(ax, xs, ys, zs)
    ax.set_xlim(0, area)
    ax.set_ylim(0, area)
    ax.set_zlim(0, max(float(zs.max()) * 1.3, 1.0))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("altitude [m]")
    ax.view_init(elev=25, azim=-60)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=3, fontsize="small")
    return ax


VERDICT_COLOURS = {"holds": _PALETTE[2], "fails": _PALETTE[3], "unresolved": "0.55"}
"""a paired difference's marker by its verdict: above 0 (green), below (red), unresolved (grey)"""


def plot_comparison(table: pd.DataFrame, labels: dict[tuple, str], metrics: Sequence[str],
                    axes: np.ndarray, metric_names: dict[str, str] | None = None) -> np.ndarray:
    """A forest plot of one learner's :func:`reports.objective.objective_table` rows: a row of
    panels (``axes``) per heuristic, a column per metric; in each, the mean paired difference at
    every grid point (``labels``: ``(M, P_max, K)`` -> the y tick, in order) with its interval,
    coloured by the verdict (:data:`VERDICT_COLOURS`), and a dotted line at 0."""
    names = metric_names or {}
    heuristics = list(dict.fromkeys(table["heuristic"]))
    ys = {point: i for i, point in enumerate(labels)}
    for i, h in enumerate(heuristics):
        for j, metric in enumerate(metrics):
            ax = axes[i, j]
            d = table[(table["heuristic"] == h) & (table["metric"] == metric) & (table["n_seeds"] > 0)]
            scale, unit = si_scale(pd.concat([d["ci_low"], d["ci_high"], d["estimate"]]), "bit") \
                if metric == "sdc" else (1.0, "")
            for r in d.itertuples():
                y = ys[(r.M, r.P_max, r.K)]
                colour = VERDICT_COLOURS.get(r.outcome if isinstance(r.outcome, str) else "", "0.8")
                if np.isfinite(r.ci_low):
                    ax.plot([r.ci_low / scale, r.ci_high / scale], [y, y], color=colour, linewidth=2.0)
                ax.plot([r.estimate / scale], [y], marker="o", color=colour, markersize=5,
                        markeredgecolor="black", markeredgewidth=0.5)
            ax.axvline(0.0, color="0.3", linestyle=":", linewidth=1.0)
            if j == 0:           # the panels of a row share their y-axis
                ax.set_yticks(range(len(labels)), list(labels.values()), fontsize="small")
                ax.set_ylim(len(labels) - 0.5, -0.5)
            label = names.get(metric, metric) + (f" [{unit}]" if unit else "")
            ax.set_xlabel(f"{label}: {algorithm_label(table['learner'].iloc[0])} - {algorithm_label(h)}",
                          fontsize="small")
    return axes

"""The report's figures as data: one :class:`FigureSpec` per PNG, in report order.

A spec says which results table a figure reads, what it puts on the axes and which plot function
of :mod:`reports.plots` draws it; ``kind`` picks the section builder of :mod:`reports.sections`:
``sweep`` (a metric against a grid column ``x``, drawn by ``f(summary, ax=None) -> Axes`` from
:func:`reports.aggregate.sweep_summary`: adding one is an entry here and a plot function,
``docs/extending.md``), ``training`` (a learning curve), ``trajectory`` (one run's flight) or
``inner_loop`` (RLA with MMSE against RLA with SCA + SDR, paired by seed).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from . import plots

__all__ = ["FigureSpec", "FIGURE_SPECS", "KINDS", "FIGURES"]

KINDS = ("sweep", "training", "trajectory", "inner_loop")
"""the section builders (``reports.sections.BUILDERS``)"""


@dataclass(frozen=True)
class FigureSpec:
    name: str
    """``<out>/figures/<name>.png``"""
    title: str
    """section heading and figure title (the builder appends the preset and seed count)"""
    table: str
    """the results table it reads, ``<results>/<table>.csv`` (a key of ``reports.load.INPUTS``)"""
    plot: Callable
    """the drawing function in :mod:`reports.plots`"""
    kind: str = "sweep"
    """which builder makes the section: sweep | training | trajectory | inner_loop"""
    x: str | None = None
    """grid column on the x-axis (``M``, ``P_max``, ``K``; sweep figures)"""
    metric: str | None = None
    """the column averaged over seeds: ``sdc`` [bit], ``energy_efficiency`` [bit/J], ``jain``"""
    unit: str = ""
    """the metric's unit before SI scaling (``bit``, ``bit/J``; empty: dimensionless)"""
    axis_label: str = ""
    """heading of the grid column in the section's table (``P_max [W]``)"""
    caption: str = ""
    """a sentence appended to the generated caption"""
    fallback: str | None = None
    """table read when ``table`` is missing (``fig_energy`` is drawn from ``fig_power``'s runs)"""
    evaluation_table: str | None = None
    """a runs table whose evaluation metrics are tabulated under the figure"""
    figsize: tuple[float, float] = (6.0, 4.0)
    """[inch]"""
    projection: str | None = None
    """matplotlib projection of the axes (``3d``)"""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"FigureSpec {self.name!r}: kind={self.kind!r}; valid: "
                             f"{', '.join(KINDS)}")
        if self.kind == "sweep" and not (self.x and self.metric):
            raise ValueError(f"FigureSpec {self.name!r}: a sweep figure needs x and metric "
                             f"(x={self.x!r}, metric={self.metric!r})")


FIGURE_SPECS: tuple[FigureSpec, ...] = (
    FigureSpec("fig_training_reward", "Training reward vs episode", "fig_training_history",
               plots.plot_training, kind="training", metric="reward"),
    FigureSpec("fig_training_sdc", "SDC vs training episode", "fig_training_history",
               plots.plot_training, kind="training", metric="sdc", unit="bit",
               evaluation_table="fig_training"),
    FigureSpec("fig_antenna", "SDC vs receive antennas M", "fig_antenna", plots.plot_antenna,
               x="M", metric="sdc", unit="bit", axis_label="M"),
    FigureSpec("fig_power", "SDC vs power cap P_max", "fig_power", plots.plot_power,
               x="P_max", metric="sdc", unit="bit", axis_label="P_max [W]"),
    FigureSpec("fig_energy", "Energy efficiency vs power cap P_max", "fig_energy",
               plots.plot_energy, x="P_max", metric="energy_efficiency", unit="bit/J",
               axis_label="P_max [W]", fallback="fig_power"),
    FigureSpec("fig_jain", "Jain index vs ground nodes K", "fig_jain", plots.plot_jain,
               x="K", metric="jain", axis_label="K"),
    # Not in the paper: the antenna sweep's runs again, their energy efficiency (the worked
    # example of docs/extending.md: one spec, one plot function).
    FigureSpec("fig_antenna_energy", "Energy efficiency vs receive antennas M", "fig_antenna",
               plots.plot_energy_antenna, x="M", metric="energy_efficiency", unit="bit/J",
               axis_label="M",
               caption="Not a figure of the paper: the runs of `fig_antenna`, their energy "
                       "efficiency (SDC over the GNs' transmit energy)."),
    FigureSpec("fig_trajectory_2d", "RLA trajectory, top view", "fig_trajectory_path",
               plots.plot_trajectory_2d, kind="trajectory", evaluation_table="fig_trajectory",
               figsize=(7.5, 5.5)),
    FigureSpec("fig_trajectory_3d", "RLA trajectory, 3-D", "fig_trajectory_path",
               plots.plot_trajectory_3d, kind="trajectory", figsize=(7.0, 5.0),
               projection="3d"),
    FigureSpec("fig_inner_loop", "Inner loop: closed-form MMSE vs SCA + SDR inside RLA",
               "fig_inner_loop", plots.plot_inner_loop, kind="inner_loop", figsize=(8.5, 3.8)),
)
"""every figure of the report, in report order"""

FIGURES = tuple(s.name for s in FIGURE_SPECS)
"""every PNG the report can contain, ``<out>/figures/<name>.png``"""


"""The paper's figures as grids (docs/model.md, section 11).

A :class:`Figure` names the scenario field its x-axis varies (``None``: the defaults only), the
grid of values for the ``quick``/``paper`` presets and the reduced grid for ``smoke``, the
algorithms it compares and the heuristic references drawn beside them. ``all`` means the
paper's figures; ``fig_inner_loop`` (MMSE against SCA + SDR inside RLA) runs by name.
``fig_power`` and ``fig_energy`` are drawn from the same runs: each is the other's companion,
so asking for one runs and tags both.
"""

from __future__ import annotations

from dataclasses import dataclass

from uavdc.algorithms import FIGURE_ALGORITHMS, REFERENCE_ALGORITHMS

__all__ = ["Figure", "FIGURES", "GRID_COLUMNS", "resolve_figures"]

GRID_COLUMNS = {"num_antennas": "M", "p_max": "P_max", "num_gns": "K"}
"""scenario field -> its column (and symbol) in the exported tables"""


@dataclass(frozen=True)
class Figure:
    name: str
    description: str
    field: str | None = None
    """Scenario field on the x-axis; None: one point, the preset's defaults"""
    grid: tuple[float, ...] = ()
    """x values for the quick and paper presets"""
    smoke_grid: tuple[float, ...] = ()
    """x values for the smoke preset (a whole ``all`` sweep stays ~30 runs)"""
    algorithms: tuple[str, ...] = FIGURE_ALGORITHMS
    """the learners compared (``uavdc.algorithms``: the paper's proposals and benchmarks, then
    our variants drawn as extra labelled lines, ``FIGURE_EXTRAS``)"""
    references: tuple[str, ...] = REFERENCE_ALGORITHMS
    """heuristic reference lines run with the figure (``--algorithms`` replaces both lists)"""
    companions: tuple[str, ...] = ()
    """figures drawn from exactly the same runs"""
    in_paper: bool = True
    """a figure of the paper; ``all`` means these (the extra comparisons run by name)"""

    def values(self, preset: str) -> tuple[float, ...]:
        """The grid for ``preset``; ``()`` for a figure without an x-axis over the scenario."""
        if self.field is None:
            return ()
        return self.smoke_grid if preset == "smoke" else self.grid


_POWER_GRID = (0.01, 0.02, 0.05, 0.1, 0.2)  # P_max [W]

FIGURES: dict[str, Figure] = {f.name: f for f in (
    Figure("fig_training", "reward and SDC vs training episode, at the defaults"),
    Figure("fig_antenna", "SDC vs M (receive antennas)", "num_antennas",
           (10, 20, 30, 40, 50), (10, 30)),
    Figure("fig_power", "SDC vs P_max [W]", "p_max", _POWER_GRID, (0.01, 0.1),
           companions=("fig_energy",)),
    Figure("fig_energy", "energy efficiency vs P_max [W]", "p_max", _POWER_GRID, (0.01, 0.1),
           companions=("fig_power",)),
    Figure("fig_jain", "Jain index vs K (ground nodes)", "num_gns",
           (10, 15, 20, 25, 30), (10, 20)),
    Figure("fig_trajectory", "2-D and 3-D trajectory of one RLA run per seed",
           algorithms=("rla",), references=()),
    # Not in the paper: RLA's inner loop, closed-form MMSE against the paper's SCA + SDR, on the
    # same seeds (same layout, fading and network initialisation). Meant for a small preset
    # (dvc.yaml runs it on quick): one SCA call costs ~15 ms against MMSE's ~40 us.
    Figure("fig_inner_loop", "RLA with the MMSE inner loop vs the SCA + SDR inner loop",
           algorithms=("rla", "rla_sca"), references=(), in_paper=False),
)}


def resolve_figures(names: list[str] | tuple[str, ...]) -> list[str]:
    """Expand ``all`` (the paper's figures) and companions; keep :data:`FIGURES` order. Unknown names raise
    ``ValueError`` listing the valid ones."""
    wanted: set[str] = set()
    for name in names:
        if name == "all":
            wanted.update(n for n, f in FIGURES.items() if f.in_paper)
        elif name in FIGURES:
            wanted.add(name)
            wanted.update(FIGURES[name].companions)
        else:
            raise ValueError(f"figure={name!r}: unknown figure; valid: "
                             f"{', '.join([*FIGURES, 'all'])}")
    if not wanted:
        raise ValueError("figure: give at least one figure; valid: " + ", ".join([*FIGURES, "all"]))
    return [name for name in FIGURES if name in wanted]

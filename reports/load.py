"""Read the sweep export: which tables the report uses, which columns each must have.

Any input may be missing (a user ran only some figures); one that is there is checked before it
is used (:mod:`reports.checks`). Runs tables keep one preset each
(:func:`reports.aggregate.select_preset`), so seeds of different budgets are never averaged
together.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from uavdc.provenance import project_root

from .aggregate import select_preset
from .checks import check_complete, preset_shortfall, read_table

__all__ = ["ROOT", "INPUTS", "RUN_TABLES", "EXTRA_TABLES", "READING_FIELDS", "Inputs",
           "TuningStudy", "load_results", "find_results_dir", "default_readings", "load_tuning",
           "CODE_DRIFT", "load_code_drift"]

ROOT = project_root()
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
                       "pick_is_qn_beam", "pick_is_other_end_beam", "pick_within_1_of_qn",
                       "transmissions", "chance"},
}
"""input table (``<results>/<name>.csv``) -> the columns the report reads"""
RUN_TABLES = ("fig_training", "fig_antenna", "fig_power", "fig_energy", "fig_jain",
              "fig_trajectory", "fig_inner_loop")
"""tables of one row per run, filtered to one preset"""
EXTRA_TABLES = ("fig_inner_loop",)
"""runs tables of comparisons the paper does not make, on a small preset of their own (not
counted when the report says whether the paper's figures ran on the paper preset)"""


READING_FIELDS = {"slot_timing": ("scenario", "slot_timing"), "observation": ("agent", "observation"),
                  "hidden": ("agent", "hidden"), "batch_size": ("agent", "batch_size"),
                  "omega": ("scenario", "coverage_bonus"), "fixed_beams": ("scenario", "fixed_beams"),
                  "codebook_size": ("scenario", "codebook_size")}
"""the reading columns of the runs tables -> the configuration field each records (section,
field of ``uavdc.config``): what the export writes per run (``sweeps.export.READING_COLUMNS``;
``tests/test_reports.py`` checks the two agree)"""


def default_readings() -> dict[str, str]:
    """The reading columns' values a run made at today's code defaults has in an exported table
    (as text: a list field joined by ``x``, ``hidden`` (64, 64) -> ``64x64``); the report marks
    each table as on today's defaults or not by these."""
    from uavdc.config import AgentConfig, Scenario

    config = {"scenario": Scenario().to_dict(), "agent": AgentConfig().to_dict()}
    out = {}
    for column, (section, name) in READING_FIELDS.items():
        value = config[section][name]
        out[column] = "x".join(map(str, value)) if isinstance(value, (list, tuple)) else str(value)
    return out


@dataclass
class Inputs:
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    """name -> table, for the usable inputs only"""
    problems: dict[str, str] = field(default_factory=dict)
    """name -> why it is not there (``missing``)"""
    shortfalls: dict[str, str] = field(default_factory=dict)
    """runs table -> how it falls short of its preset (:func:`reports.checks.preset_shortfall`)"""
    presets: dict[str, tuple[str | None, list[str]]] = field(default_factory=dict)
    """runs table -> (preset kept, presets dropped), see :func:`aggregate.select_preset`"""
    source: str = "results"
    """the results folder as the report names it (relative to the project root when inside it)"""

    def get(self, name: str) -> pd.DataFrame | None:
        return self.tables.get(name)

    def path(self, name: str) -> str:
        """``results/fig_antenna.csv``: how the report cites an input."""
        return f"{self.source}/{name}.csv"


def find_results_dir(results_dir: Path) -> Path:
    """``results_dir`` itself if it holds any known table, else its ``paper/`` subfolder if that
    does (the export writes ``results/<preset>/``), else ``results_dir``."""
    results_dir = Path(results_dir)
    for candidate in (results_dir, results_dir / "paper"):
        if any((candidate / f"{name}.csv").is_file() for name in INPUTS):
            return candidate
    return results_dir


def load_results(results_dir: Path, *, algorithms: bool = True) -> Inputs:
    """Read and check every known input of ``results_dir`` (see :func:`find_results_dir`);
    runs tables keep one preset each. Raises :class:`reports.checks.TableError` on the first
    table that fails a check; ``algorithms``: a figure's table lacking one of the figure's
    algorithms is a shortfall (off for a sweep run with ``--algorithms``, as the variants')."""
    folder = find_results_dir(results_dir).resolve()
    inside = folder.is_relative_to(ROOT)       # cited from the project root when inside it
    inputs = Inputs(source=folder.relative_to(ROOT).as_posix() if inside else folder.name or str(folder))
    for name, needed in INPUTS.items():
        path = folder / f"{name}.csv"
        if not path.is_file():
            inputs.problems[name] = "missing"
            continue
        table = read_table(path, inputs.path(name), needed)
        if name in RUN_TABLES:
            table, kept, dropped = select_preset(table)
            inputs.presets[name] = (kept, dropped)
        check_complete(table, name, inputs.path(name))
        if name in RUN_TABLES:
            shortfall = preset_shortfall(table, kept, algorithms=algorithms)
            if shortfall:
                inputs.shortfalls[name] = shortfall
        inputs.tables[name] = table
    return inputs


CODE_DRIFT = "code_drift/drift_summary.csv"
"""beside the tables: the check of the code that made them against the code before it
(``python -m reports.drift``), which the report's Provenance lists when it is there"""


def load_code_drift(results_dir: Path) -> pd.DataFrame | None:
    """The :data:`CODE_DRIFT` summary beside ``results_dir``'s tables, checked; None without one."""
    path = find_results_dir(results_dir) / CODE_DRIFT
    if not path.is_file():
        return None
    return read_table(path, str(path), {"algorithm", "metric", "seeds", "mean_before", "mean_after",
                                        "difference", "low", "high", "bias", "before_code", "after_code"})


@dataclass(frozen=True)
class TuningStudy:
    """One tuning study, ``<tuning>/<name>/`` (``python -m sweeps.studies`` declares and reruns each)."""
    name: str
    table: pd.DataFrame
    """its ``summary.csv``"""
    path: Path
    """where that table is"""
    record: Path | None
    """its ``about.md`` (what was varied, what came of it); None if absent"""
    confirmations: dict[str, Path]
    """``FIRST-LAST`` -> ``summary_sFIRST-LAST.csv``, the same table on those other seeds"""


def load_tuning(tuning_dir: Path) -> list[TuningStudy]:
    """Every folder of ``tuning_dir`` holding a ``summary.csv``, sorted by name (none if the
    folder is missing), with its confirmations on other seeds, so that a tuning-set result is
    never shown without the held-out seeds' answer."""
    return [TuningStudy(d.name, pd.read_csv(d / "summary.csv"), d / "summary.csv",
                        d / "about.md" if (d / "about.md").is_file() else None,
                        {p.stem.removeprefix("summary_s"): p for p in sorted(d.glob("summary_s*.csv"))})
            for d in sorted(p.parent for p in Path(tuning_dir).glob("*/summary.csv"))]

"""Two codes on the same jobs: is the change a bias or rounding? ``python -m reports.drift``.

A change that computes the same mathematics in another order (a speed-up) moves a trained
learner's numbers at float rounding; over 500 episodes those differences grow until the two
trainings part ways, so the two codes give different seeds' worth of results, not the same
numbers. What must not move is the *distribution*: this module pairs the two codes' runs of
the same jobs (algorithm and seed, one grid point) and reports, per algorithm, the mean
per-seed difference after - before with its 95% BCa interval (:func:`reports.stats.difference_interval`,
paired by seed: same GN layout and evaluation fading). An interval that holds 0 finds no bias;
one that does not names a real change.

Each side is a folder with the export of ``python -m sweeps.run fig_training --first-seed F``
run on one code: ``fig_training.csv`` (one row per run) and, optionally,
``fig_training_history.csv`` (training SDC per episode), from which the first episode whose
training SDC differs by more than ``--rtol`` relative is given per seed.

Writes ``<out>/drift_runs.csv`` (per algorithm and seed) and ``<out>/drift_summary.csv`` (per
algorithm and metric; ``--before-code``/``--after-code`` name what made each side, e.g. the
commits) and prints the summary. The report lists a ``code_drift/drift_summary.csv`` beside the
tables it reads in its Provenance section.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from .checks import TableError, check_complete, read_table
from .stats import difference_interval

__all__ = ["METRICS", "pair_runs", "first_divergent_episode", "drift_summary", "main"]

METRICS = {"sdc": 1e-9, "discounted_return": 1.0}
"""metric column -> the scale it is reported in (SDC in Gbit)"""
ROUNDING = 1e-9
"""a metric whose every per-seed difference is at most this, relative, moved at float rounding
only: the two trainings did not part (its interval says nothing about bias)"""
KEY = ["algorithm", "seed"]


def _runs(folder: Path, label: str) -> pd.DataFrame:
    path = folder / "fig_training.csv"
    if not path.is_file():
        raise TableError(f"{label}: {path} is not a file (the export of sweeps.run fig_training)")
    table = read_table(path, f"{label} {path}", set(KEY) | set(METRICS))
    if "figure" in table and table["figure"].nunique() > 1:
        raise TableError(f"{label} {path}: rows of several figures {sorted(table['figure'].unique())}")
    points = table[[c for c in ("M", "P_max", "K") if c in table]].drop_duplicates()
    if len(points) > 1:
        raise TableError(f"{label} {path}: {len(points)} grid points; the check pairs one point's runs")
    check_complete(table, "fig_training", f"{label} {path}")     # one row per algorithm x seed
    return table


def pair_runs(before: pd.DataFrame, after: pd.DataFrame) -> pd.DataFrame:
    """One row per (algorithm, seed) present on both sides: each metric ``<m>_before`` and
    ``<m>_after`` in its reported scale. Raises :class:`TableError` when a side lacks a run the
    other has, since an unpaired seed would bias the difference."""
    keys_b = set(map(tuple, before[KEY].to_numpy().tolist()))
    keys_a = set(map(tuple, after[KEY].to_numpy().tolist()))
    if keys_b != keys_a:
        only = sorted(keys_b ^ keys_a)[0]
        side = "before" if only in keys_b else "after"
        raise TableError(f"algorithm {only[0]!r} seed {only[1]} is only in the {side} table: "
                         "both sides need the same jobs")
    cols = KEY + list(METRICS)
    paired = before[cols].merge(after[cols], on=KEY, suffixes=("_before", "_after"))
    for metric, scale in METRICS.items():
        for side in ("before", "after"):
            paired[f"{metric}_{side}"] = paired[f"{metric}_{side}"].astype(float) * scale
    return paired.sort_values(KEY, kind="stable").reset_index(drop=True)


def first_divergent_episode(before: pd.DataFrame, after: pd.DataFrame, rtol: float) -> pd.DataFrame:
    """Per (algorithm, seed): the first training episode whose SDC differs between the two
    histories by more than ``rtol`` relative (NaN: none does), and the episodes compared."""
    merged = before[KEY + ["episode", "sdc"]].merge(after[KEY + ["episode", "sdc"]],
                                                    on=KEY + ["episode"], suffixes=("_b", "_a"))
    scale = np.maximum(np.abs(merged["sdc_b"]), np.abs(merged["sdc_a"])).clip(lower=1e-300)
    merged["differs"] = np.abs(merged["sdc_b"] - merged["sdc_a"]) > rtol * scale
    rows = []
    for (algorithm, seed), group in merged.groupby(KEY, sort=True):
        differs = group.loc[group["differs"], "episode"]
        rows.append({"algorithm": algorithm, "seed": seed, "episodes": len(group),
                     "first_divergent_episode": int(differs.min()) if len(differs) else np.nan})
    return pd.DataFrame(rows, columns=KEY + ["first_divergent_episode", "episodes"])


def drift_summary(paired: pd.DataFrame) -> pd.DataFrame:
    """Per algorithm and metric: mean before, mean after, mean paired difference after -
    before with its interval, the seeds whose training parted (with histories), and the
    verdict ``bias``: ``rounding only`` (every seed within :data:`ROUNDING`), ``none found``
    (the interval holds 0), or ``up`` / ``down``."""
    rows = []
    for algorithm, group in paired.groupby("algorithm", sort=True):
        parted = (int(group["first_divergent_episode"].notna().sum())
                  if "first_divergent_episode" in group else None)
        for metric in METRICS:
            b, a = group[f"{metric}_before"].to_numpy(), group[f"{metric}_after"].to_numpy()
            estimate, low, high, method = difference_interval(a, b, paired=True)
            scale = np.maximum(np.abs(a), np.abs(b))
            if np.all(np.abs(a - b) <= ROUNDING * scale):
                bias = "rounding only"
            else:
                bias = "none found" if low <= 0 <= high else ("up" if low > 0 else "down")
            rows.append({"algorithm": algorithm, "metric": metric, "seeds": len(group),
                         "seeds_parted": parted, "mean_before": b.mean(), "mean_after": a.mean(),
                         "difference": estimate, "low": low, "high": high, "method": method, "bias": bias})
    return pd.DataFrame(rows)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reports.drift", description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", type=Path, required=True, help="export folder of the previous code")
    parser.add_argument("--after", type=Path, required=True, help="export folder of the new code")
    parser.add_argument("--out", type=Path, required=True, help="folder for drift_runs.csv, drift_summary.csv")
    parser.add_argument("--before-code", default=None,
                        help="what made --before, e.g. its commit (a column of the summary; default: the folder)")
    parser.add_argument("--after-code", default=None, help="what made --after (default: the folder)")
    parser.add_argument("--rtol", type=float, default=1e-6,
                        help="relative SDC difference that counts as two histories parting (default 1e-6)")
    args = parser.parse_args(argv)
    if not (args.rtol > 0 and np.isfinite(args.rtol)):
        parser.error(f"--rtol: expected a positive number, got {args.rtol!r}")
    try:
        before, after = _runs(args.before, "--before"), _runs(args.after, "--after")
        paired = pair_runs(before, after)
        histories = [folder / "fig_training_history.csv" for folder in (args.before, args.after)]
        if all(p.is_file() for p in histories):
            needed = set(KEY) | {"episode", "sdc"}
            hb, ha = (read_table(p, str(p), needed) for p in histories)
            paired = paired.merge(first_divergent_episode(hb, ha, args.rtol), on=KEY, how="left")
            for column in ("first_divergent_episode", "episodes"):   # NaN: a run without history
                paired[column] = paired[column].astype("Int64")
    except TableError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    summary = drift_summary(paired)
    summary.insert(0, "before_code", args.before_code or str(args.before))
    summary.insert(1, "after_code", args.after_code or str(args.after))
    args.out.mkdir(parents=True, exist_ok=True)
    paired.to_csv(args.out / "drift_runs.csv", index=False)
    summary.to_csv(args.out / "drift_summary.csv", index=False)
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(summary.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

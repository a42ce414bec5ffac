"""Seed averages and their intervals (:mod:`reports.stats`): pure functions, pandas in, pandas out.

The tables are the sweep's export: *runs* (one row per run: ``algorithm, seed``, the metrics
``sdc`` [bit], ``energy_efficiency`` [bit/J], ``jain`` [-], the grid ``M``, ``P_max`` [W], ``K``
and the ``preset`` label) and *history* (one row per training episode: ``algorithm, seed,
episode, reward, sdc``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np
import pandas as pd

from uavdc.algorithms import order_algorithms

from .stats import CONFIDENCE, N_RESAMPLES, RANDOM_STATE, mean_interval

__all__ = ["METRICS", "seed_summary", "sweep_summary", "metrics_summary", "combine_runs", "training_curve",
           "final_window", "final_window_per_seed", "select_preset", "pick_trajectory", "si_scale"]

METRICS = ("sdc", "energy_efficiency", "jain")
"""evaluation metrics of a run: [bit], [bit/J], [-]"""

_PRESET_RANK = {"paper": 0, "quick": 1, "smoke": 2}


def seed_summary(runs: pd.DataFrame, by: Sequence[str], value: str, *,
                 n_resamples: int = N_RESAMPLES, confidence: float = CONFIDENCE,
                 random_state: int = RANDOM_STATE) -> pd.DataFrame:
    """Mean over seeds with a bootstrap CI, per group.

    ``runs``: columns ``by`` + ``seed`` + ``value``. Rows whose ``value`` is NaN are dropped;
    several rows of one (group, seed) are averaged first, so each seed counts once. Returns one
    row per group, sorted by ``by``: the ``by`` columns, ``mean``, ``ci_low``, ``ci_high`` (see
    :func:`reports.stats.mean_interval`: BCa, percentile where BCa is undefined; NaN with one
    seed), ``ci_method``, ``std`` (across seeds, ddof=1) and ``n_seeds``.
    """
    by = list(by)
    cols = [*by, "mean", "ci_low", "ci_high", "ci_method", "std", "n_seeds"]
    data = runs.dropna(subset=[value])
    if data.empty:
        return pd.DataFrame(columns=cols)
    per_seed = data.groupby([*by, "seed"], sort=True)[value].mean().reset_index()
    out = []
    for key, grp in per_seed.groupby(by, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        out.append((key, grp[value].to_numpy(dtype=float)))
    rows = []
    for n in sorted({len(v) for _, v in out}):  # one vectorised bootstrap per seed count
        group = [(k, v) for k, v in out if len(v) == n]
        mat = np.stack([v for _, v in group])  # [G, n]
        low, high, method = mean_interval(mat, n_resamples=n_resamples, confidence=confidence,
                                          random_state=random_state)
        std = mat.std(axis=1, ddof=1) if n > 1 else np.full(len(group), np.nan)
        for (k, _), m, lo, hi, how, s in zip(group, mat.mean(axis=1), low, high, method, std):
            rows.append((*k, m, lo, hi, str(how), s, n))
    return pd.DataFrame(rows, columns=cols).sort_values(by, kind="stable").reset_index(drop=True)


def metrics_summary(runs: pd.DataFrame, by: str | Sequence[str] = "algorithm",
                    metrics: Sequence[str] = METRICS, **bootstrap) -> pd.DataFrame:
    """Per group of ``by`` (a column or columns; algorithms by default): mean and CI of each
    metric over seeds. Returns the long table ``metric, <by...>, mean, ci_low, ci_high,
    ci_method, std, n_seeds``, one row per (metric, group); metrics absent from ``runs`` are
    skipped."""
    by = [by] if isinstance(by, str) else list(by)
    parts = [seed_summary(runs, by, m, **bootstrap).assign(metric=m) for m in metrics if m in runs.columns]
    if not parts:
        return pd.DataFrame(columns=["metric", *by, "mean", "ci_low", "ci_high", "ci_method", "std", "n_seeds"])
    out = pd.concat(parts, ignore_index=True)
    return out[["metric", *[c for c in out.columns if c != "metric"]]]


def sweep_summary(runs: pd.DataFrame, x: str, metrics: Sequence[str] = METRICS,
                  **bootstrap) -> pd.DataFrame:
    """One figure's runs per algorithm and grid value ``x``: :func:`metrics_summary` by
    ``algorithm, x``."""
    return metrics_summary(runs, ["algorithm", x], metrics, **bootstrap)


def combine_runs(tables) -> pd.DataFrame:
    """Union of runs tables (name -> table or None), a run that several share counted once (by
    ``run_key`` where every row has one, else by preset, algorithm, seed and grid point)."""
    parts = [t for t in tables.values() if t is not None and not t.empty]
    if not parts:
        return pd.DataFrame()
    runs = pd.concat(parts, ignore_index=True)
    key = ["run_key"] if "run_key" in runs.columns and runs["run_key"].notna().all() else \
        [c for c in ("preset", "algorithm", "seed", "M", "P_max", "K") if c in runs.columns]
    return runs.drop_duplicates(subset=key).reset_index(drop=True)


def training_curve(history: pd.DataFrame, value: str, window: int = 1,
                   **bootstrap) -> pd.DataFrame:
    """Learning curve: per algorithm and episode, the mean over seeds of ``value`` smoothed per
    seed by a trailing moving average over ``window`` episodes (episode ``e``: the mean of
    episodes ``e-window+1 .. e``, fewer at the start; smoothing first, then the seed bootstrap).

    ``history``: ``algorithm, seed, episode, <value>``. Returns ``algorithm, episode, mean,
    ci_low, ci_high, ci_method, std, n_seeds``.
    """
    if window < 1:
        raise ValueError(f"window={window!r}: must be >= 1")
    smoothed = history.sort_values(["algorithm", "seed", "episode"], kind="stable").copy()
    smoothed[value] = (smoothed.groupby(["algorithm", "seed"], sort=False)[value]
                       .transform(lambda s: s.rolling(window, min_periods=1).mean()))
    return seed_summary(smoothed, ["algorithm", "episode"], value, **bootstrap)


def final_window_per_seed(history: pd.DataFrame, value: str, fraction: float = 0.1) -> pd.DataFrame:
    """Per algorithm and seed: ``value`` averaged over the algorithm's last ``ceil(fraction *
    E_max)`` training episodes (at least one; ``E_max`` its largest episode number). Returns
    ``algorithm, seed, <value>, window`` (the window's length in episodes)."""
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction={fraction!r}: must lie in (0, 1]")
    parts = []
    for _alg, grp in history.groupby("algorithm", sort=True):
        e_max = int(grp["episode"].max())
        w = max(1, int(np.ceil(fraction * e_max)))
        tail = grp[grp["episode"] > e_max - w]
        parts.append(tail.groupby(["algorithm", "seed"], sort=True)[value].mean().reset_index().assign(window=w))
    if not parts:
        return pd.DataFrame(columns=["algorithm", "seed", value, "window"])
    return pd.concat(parts, ignore_index=True)


def final_window(history: pd.DataFrame, value: str, fraction: float = 0.1,
                 **bootstrap) -> pd.DataFrame:
    """Per algorithm: the mean over seeds of :func:`final_window_per_seed`. Returns
    ``algorithm, mean, ci_low, ci_high, ci_method, std, n_seeds, window``."""
    per_seed = final_window_per_seed(history, value, fraction)
    out = seed_summary(per_seed, ["algorithm"], value, **bootstrap)
    return out.assign(window=out["algorithm"].map(per_seed.groupby("algorithm")["window"].first()))


def select_preset(runs: pd.DataFrame) -> tuple[pd.DataFrame, str | None, list[str]]:
    """Keep the rows of one preset, so seeds of different budgets are never averaged together:
    the one with the most rows, ties to the larger budget (``paper`` > ``quick`` > ``smoke`` >
    others, alphabetically). Returns ``(rows, kept, dropped)``; without a ``preset`` column the
    whole table, ``kept=None``."""
    if "preset" not in runs.columns or runs.empty:
        return runs, None, []
    counts = runs["preset"].astype(str).value_counts()
    def rank(p: str) -> tuple:  # labels with overrides look like quick+<hash> / quick-<hash>
        return -counts[p], _PRESET_RANK.get(re.split(r"[+-]", p)[0], 9), p

    ranked = sorted(counts.index, key=rank)
    kept = ranked[0]
    return runs[runs["preset"].astype(str) == kept].reset_index(drop=True), kept, sorted(ranked[1:])


def pick_trajectory(path: pd.DataFrame, gns: pd.DataFrame | None, algorithm: str = "rla"
                    ) -> tuple[pd.DataFrame, pd.DataFrame, str, int] | None:
    """The trajectory to draw, ``algorithm``'s lowest seed (else the first algorithm present in
    the algorithms' order): ``(path rows sorted by step, the GN rows of that seed, algorithm,
    seed)``; None when ``path`` is empty."""
    if path is None or path.empty:
        return None
    present = order_algorithms(path["algorithm"].astype(str))
    alg = algorithm if algorithm in present else present[0]
    rows = path[path["algorithm"].astype(str) == alg]
    seed = int(rows["seed"].min())
    one = rows[rows["seed"] == seed].sort_values("step", kind="stable").reset_index(drop=True)
    if gns is None or gns.empty:
        nodes = pd.DataFrame(columns=["seed", "gn", "x", "y"])
    else:
        nodes = gns[gns["seed"] == seed].sort_values("gn", kind="stable").reset_index(drop=True)
    return one, nodes, alg, seed


_SI = ((1e12, "T"), (1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""))


def si_scale(values: Sequence[float] | np.ndarray | pd.Series, unit: str) -> tuple[float, str]:
    """A divisor and unit label that put the largest ``|value|`` in ``[1, 1000)``.

    ``si_scale([3.2e11], "bit") == (1e9, "Gbit")``; empty or all-NaN input gives ``(1, unit)``.
    """
    arr = np.abs(np.asarray(values, dtype=float))
    arr = arr[np.isfinite(arr)]
    if arr.size == 0 or arr.max() == 0:
        return 1.0, unit
    top = arr.max()
    for factor, prefix in _SI:
        if top >= factor:
            return factor, prefix + unit
    return 1.0, unit

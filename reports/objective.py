"""Learners against the heuristics on their own objective (ours, not a paper claim).

A learner maximises the discounted return from the first slot, sum_n gamma^(n-1) *
reward_scale * r[n] with r[n] of eq. (13) and gamma, reward_scale as trained
(``uavdc.evaluation.discounted_return``; the runs tables' ``discounted_return`` column, the mean
over the evaluation episodes). The heuristic references (``greedy``, and ``greedy_codebook``
for the codebook learners) are evaluated in the same sweep with the same agent configuration,
so their ``discounted_return`` uses the same gamma and reward scale. A seed fixes the GN layout
and the evaluation fading stream; under ``transmit_then_move`` (and under ``move_then_transmit``
with an observation of the channel) every slot draws the whole channel whatever the actions,
so a learner and a heuristic of one seed see the same layouts and fading
(``tests/test_evaluation.py``). Each comparison is therefore paired by seed.

Pure functions, as in :mod:`reports.claims`; the section's sentences are the templates'.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from uavdc.algorithms import FIGURE_ALGORITHMS, get_algorithm

from .aggregate import combine_runs
from .stats import CONFIDENCE, FAILS, HOLDS, UNRESOLVED, difference_interval, seeds_needed, verdict

__all__ = ["OBJECTIVE", "LEARNERS", "TABLE_COLUMNS", "ObjectiveResult", "heuristics_for", "paired_comparison",
           "objective_table", "objective_summary", "objective_result", "point_labels"]

OBJECTIVE = "discounted_return"
"""the runs tables' column of the learner's own objective"""
METRIC_NAMES = {OBJECTIVE: "discounted return", "sdc": "SDC"}
"""the compared metrics as the section names them"""
LEARNERS = FIGURE_ALGORITHMS
"""the learners compared: rla, alo, ddqn_alo, fbs, alo_plus"""
SOURCES = ("fig_training", "fig_antenna", "fig_power", "fig_jain")
"""runs tables whose grid points are compared (fig_energy holds fig_power's runs; a run that
several tables share counts once)"""
GRID = ("M", "P_max", "K")
TABLE_COLUMNS = ["M", "P_max", "K", "learner", "heuristic", "metric", "n_seeds", "wins",
                 "estimate", "ci_low", "ci_high", "method", "outcome", "spread", "seeds_needed"]


def heuristics_for(learner: str) -> tuple[str, ...]:
    """The references a learner is held against: ``greedy``, and ``greedy_codebook`` (greedy's
    flight with the strongest DFT beam) for a codebook learner."""
    if get_algorithm(learner).beamformer == "codebook":
        return ("greedy", "greedy_codebook")
    return ("greedy",)


def paired_comparison(learner: np.ndarray, heuristic: np.ndarray, **bootstrap) -> dict:
    """One learner against one heuristic on one metric, ``learner[i]``, ``heuristic[i]`` seed i's
    values: the seeds, the ``wins`` (seeds where the learner is strictly higher), the mean paired
    difference learner - heuristic with its paired BCa interval, the verdict of "difference > 0",
    the ``spread`` of the per-seed differences (ddof=1) and, where unresolved, the seeds needed
    (no seed in common: NaNs and no outcome)."""
    a, b = np.asarray(learner, dtype=float), np.asarray(heuristic, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired values need two equal 1-D arrays, got {a.shape} and {b.shape}")
    est, low, high, method = difference_interval(a, b, paired=True, **bootstrap)
    outcome = verdict(low, high)
    spread = float(np.std(a - b, ddof=1)) if a.size > 1 else np.nan
    needed = seeds_needed(est, spread, confidence=bootstrap.get("confidence", CONFIDENCE)) \
        if outcome == UNRESOLVED else None
    return {"n_seeds": int(a.size), "wins": int(np.sum(a > b)), "estimate": est, "ci_low": low,
            "ci_high": high, "method": method, "outcome": outcome, "spread": spread,
            "seeds_needed": np.nan if needed is None else needed}


def _paired_values(runs: pd.DataFrame, learner: str, heuristic: str,
                   metric: str) -> tuple[np.ndarray, np.ndarray]:
    """Per-seed values of both at one grid point, on the seeds where both have a finite value
    (several rows of one seed averaged)."""
    def per_seed(alg):
        rows = runs[runs["algorithm"] == alg]
        return pd.to_numeric(rows[metric], errors="coerce").groupby(rows["seed"]).mean().dropna()
    a, b = per_seed(learner), per_seed(heuristic)
    seeds = a.index.intersection(b.index).sort_values()
    return a.loc[seeds].to_numpy(float), b.loc[seeds].to_numpy(float)


def objective_table(runs: pd.DataFrame, metrics: tuple[str, ...] = (OBJECTIVE, "sdc"),
                    learners: tuple[str, ...] = LEARNERS, **bootstrap) -> pd.DataFrame:
    """:func:`paired_comparison` at every grid point x learner x its heuristics x metric of
    ``runs`` (columns :data:`TABLE_COLUMNS`); a pair without a seed in common at a point gives a
    row with ``n_seeds`` 0."""
    rows = []
    if runs is None or runs.empty:
        return pd.DataFrame(rows, columns=TABLE_COLUMNS)
    grid = [c for c in GRID if c in runs.columns]
    metrics = tuple(m for m in metrics if m in runs.columns)
    present = set(runs["algorithm"])
    pairs = [(lrn, h) for lrn in learners if lrn in present for h in heuristics_for(lrn) if h in present]
    for key, point in runs.groupby(grid, sort=True) if grid else [((), runs)]:
        key = dict(zip(grid, key if isinstance(key, tuple) else (key,)))
        for (learner, heuristic), metric in itertools.product(pairs, metrics):
            a, b = _paired_values(point, learner, heuristic, metric)
            rows.append({**{c: key.get(c, np.nan) for c in GRID}, "learner": learner, "heuristic": heuristic,
                         "metric": metric, **paired_comparison(a, b, **bootstrap)})
    return pd.DataFrame(rows, columns=TABLE_COLUMNS)


def objective_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per learner x heuristic x metric over the grid points of :func:`objective_table`:
    ``points`` (with at least one paired seed), ``seed_pairs`` and ``wins`` summed over them,
    and how many points' intervals lie above 0 (``above``), below (``below``), straddle it
    (``unresolved``) or have none (``no_interval``)."""
    cols = ["learner", "heuristic", "metric", "points", "seed_pairs", "wins", "above", "below",
            "unresolved", "no_interval"]
    rows = []
    used = table[table["n_seeds"] > 0]
    for (learner, heuristic, metric), grp in used.groupby(["learner", "heuristic", "metric"],
                                                          sort=False):
        out = grp["outcome"]
        rows.append({"learner": learner, "heuristic": heuristic, "metric": metric,
                     "points": len(grp), "seed_pairs": int(grp["n_seeds"].sum()),
                     "wins": int(grp["wins"].sum()), "above": int((out == HOLDS).sum()),
                     "below": int((out == FAILS).sum()),
                     "unresolved": int((out == UNRESOLVED).sum()),
                     "no_interval": int(out.isna().sum())})
    return pd.DataFrame(rows, columns=cols)


@dataclass(frozen=True)
class ObjectiveResult:
    """The section's data (:func:`objective_result`)."""
    used: tuple[str, ...]
    """the :data:`SOURCES` tables read"""
    runs: pd.DataFrame
    """their runs, shared runs once"""
    availability: dict
    loose_pairs: int
    metrics: tuple[str, ...]
    """(``discounted_return``, ``sdc``), or (``sdc``,) when the column is unusable"""
    table: pd.DataFrame
    summary: pd.DataFrame


def objective_availability(runs: pd.DataFrame, learners: tuple[str, ...] = LEARNERS) -> dict:
    """Whether the objective column can be compared: ``state`` is ``no_column`` (the tables
    lack it), ``empty`` (no learner or heuristic run has a value), ``partial`` (``lacking`` of
    the ``compared`` learner and heuristic runs have none) or ``ok``; ``usable`` is False for
    the first two."""
    if OBJECTIVE not in runs.columns:
        return {"usable": False, "state": "no_column", "lacking": 0, "compared": 0}
    values = pd.to_numeric(runs[OBJECTIVE], errors="coerce")
    compared = runs["algorithm"].isin([*learners, "greedy", "greedy_codebook"])
    lacking = int((values.isna() & compared).sum())
    usable = bool(values[compared].notna().any())
    return {"usable": usable, "state": "empty" if not usable else "partial" if lacking else "ok",
            "lacking": lacking, "compared": int(compared.sum())}


def loose_pairing_runs(runs: pd.DataFrame) -> int:
    """How many runs pair on the layout but not on every fading draw: ``move_then_transmit``
    with the ``summary`` observation draws only the transmitting GNs' channels, so the fading
    stream depends on the actions (0 when the tables lack the reading columns)."""
    if not {"slot_timing", "observation"} <= set(runs.columns):
        return 0
    return int(((runs["slot_timing"] == "move_then_transmit")
                & (runs["observation"] == "summary")).sum())


def objective_result(tables: Mapping[str, pd.DataFrame | None], learners: tuple[str, ...] = LEARNERS,
                     **bootstrap) -> ObjectiveResult | None:
    """The section's numbers from ``tables`` (name -> runs table, one preset each, as
    :class:`reports.load.Inputs` holds them; the :data:`SOURCES` are read) for ``learners``
    (default: the figures' learners; the report's variants section passes the labelled
    variants of ``<results>/variants/``). None when no source table holds one of them and a
    heuristic."""
    used = {name: tables.get(name) for name in SOURCES
            if tables.get(name) is not None and not tables.get(name).empty}
    runs = combine_runs(used)
    if runs.empty or not (set(runs["algorithm"]) & set(learners)) \
            or not (set(runs["algorithm"]) & {"greedy", "greedy_codebook"}):
        return None
    availability = objective_availability(runs, learners)
    metrics = (OBJECTIVE, "sdc") if availability["usable"] else ("sdc",)
    table = objective_table(runs, metrics, learners, **bootstrap)
    return ObjectiveResult(tuple(used), runs, availability, loose_pairing_runs(runs), metrics,
                           table, objective_summary(table))


def point_labels(table: pd.DataFrame) -> dict[tuple, str]:
    """Grid point ``(M, P_max, K)`` -> its short label, the coordinates where it differs from
    the default point (each coordinate's most common value over the points; ``default (...)``
    where none differs), ordered by the coordinate that differs (the M sweep, then P_max, K,
    then the default point) and its value."""
    points = list(dict.fromkeys(zip(table["M"], table["P_max"], table["K"])))
    if not points:
        return {}
    frame = pd.DataFrame(points, columns=list(GRID))
    default = {c: frame[c].mode().iloc[0] for c in GRID}
    labels = {}
    for p in points:
        if not np.isfinite(p[0]):
            labels[p] = (0, (), "all runs")
            continue
        diff = [i for i, c in enumerate(GRID) if p[i] != default[c]]
        text = ", ".join(f"{GRID[i]}={p[i]:g}" for i in diff) or (
            "default (" + ", ".join(f"{c}={default[c]:g}" for c in GRID) + ")")
        labels[p] = (diff[0] if diff else len(GRID), tuple(p[i] for i in diff), text)
    return {p: labels[p][2] for p in sorted(labels, key=lambda p: labels[p][:2])}

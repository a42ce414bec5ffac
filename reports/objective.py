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

Two layers, as in :mod:`reports.claims`: pure functions that turn the runs tables into numbers
(:func:`paired_comparison`: arrays in, numbers out; :func:`objective_table`,
:func:`objective_summary`: tables in, tables out), and :func:`objective_md`, the one place
where the section's sentences are written.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from uavdc.algorithms import FIGURE_ALGORITHMS, algorithm_label, get_algorithm

from .aggregate import si_scale
from .claims import _combine_runs
from .stats import FAILS, HOLDS, METHOD_NOTE, UNRESOLVED, difference_interval, verdict

__all__ = ["OBJECTIVE", "LEARNERS", "SOURCES", "TITLE", "heuristics_for", "paired_comparison",
           "objective_table", "objective_summary", "objective_md"]

OBJECTIVE = "discounted_return"
"""the runs tables' column of the learner's own objective"""
LEARNERS = FIGURE_ALGORITHMS
"""the learners compared: rla, alo, ddqn_alo, fbs, alo_plus"""
SOURCES = ("fig_training", "fig_antenna", "fig_power", "fig_jain")
"""runs tables whose grid points are compared (fig_energy holds fig_power's runs; a run that
several tables share counts once)"""
TITLE = "Learners against the heuristics on their own objective"
GRID = ("M", "P_max", "K")
TABLE_COLUMNS = ["M", "P_max", "K", "learner", "heuristic", "metric", "n_seeds", "wins",
                 "estimate", "ci_low", "ci_high", "method", "outcome"]


def heuristics_for(learner: str) -> tuple[str, ...]:
    """The references a learner is held against: ``greedy``, and ``greedy_codebook`` (greedy's
    flight with the strongest DFT beam) for a codebook learner."""
    if get_algorithm(learner).beamformer == "codebook":
        return ("greedy", "greedy_codebook")
    return ("greedy",)


def paired_comparison(learner: np.ndarray, heuristic: np.ndarray, **bootstrap) -> dict:
    """One learner against one heuristic on one metric: ``learner[i]``, ``heuristic[i]`` are
    seed i's values (same order, finite). Returns ``n_seeds``, ``wins`` (seeds where the learner
    is strictly higher), ``estimate`` (mean paired difference learner - heuristic), its 95%
    interval ``ci_low, ci_high`` (BCa, paired bootstrap over seeds; NaN with one seed),
    ``method`` and ``outcome`` (:func:`reports.stats.verdict` of "difference > 0": ``holds``,
    ``fails``, ``unresolved``, None without an interval)."""
    a, b = np.asarray(learner, dtype=float), np.asarray(heuristic, dtype=float)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"paired values need two equal 1-D arrays, got {a.shape} and {b.shape}")
    if a.size == 0:
        return {"n_seeds": 0, "wins": 0, "estimate": np.nan, "ci_low": np.nan,
                "ci_high": np.nan, "method": "none", "outcome": None}
    est, low, high, method = difference_interval(a, b, paired=True, **bootstrap)
    return {"n_seeds": int(a.size), "wins": int(np.sum(a > b)), "estimate": est, "ci_low": low,
            "ci_high": high, "method": method, "outcome": verdict(low, high)}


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
                    **bootstrap) -> pd.DataFrame:
    """Every grid point (``M, P_max, K``) x learner x its heuristics x metric of ``runs`` (one
    preset, runs shared by several tables counted once): :func:`paired_comparison`'s numbers,
    columns :data:`TABLE_COLUMNS`. A metric missing from ``runs`` gives no rows; a pair without
    a seed in common at a point gives a row with ``n_seeds`` 0."""
    rows = []
    if runs is None or runs.empty:
        return pd.DataFrame(rows, columns=TABLE_COLUMNS)
    grid = [c for c in GRID if c in runs.columns]
    metrics = tuple(m for m in metrics if m in runs.columns)
    present = set(runs["algorithm"])
    for key, point in runs.groupby(grid, sort=True) if grid else [((), runs)]:
        key = dict(zip(grid, key if isinstance(key, tuple) else (key,)))
        for learner in LEARNERS:
            if learner not in present:
                continue
            for heuristic in heuristics_for(learner):
                if heuristic not in present:
                    continue
                for metric in metrics:
                    a, b = _paired_values(point, learner, heuristic, metric)
                    rows.append({**{c: key.get(c, np.nan) for c in GRID}, "learner": learner,
                                 "heuristic": heuristic, "metric": metric,
                                 **paired_comparison(a, b, **bootstrap)})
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


# -- the section's text (every sentence of it is written here) ------------------------------

def _point_label(r) -> str:
    return f"M={int(r.M)}, P_max={r.P_max:g}, K={int(r.K)}" if np.isfinite(r.M) else "all runs"


def _diff_cell(r, scale: float) -> str:
    if r.n_seeds == 0:
        return "no common seed"
    text = f"{r.wins}/{r.n_seeds}, {r.estimate / scale:+.4g}"
    if np.isfinite(r.ci_low):
        text += f" [{r.ci_low / scale:+.4g}, {r.ci_high / scale:+.4g}]"
    return text


def _count_cell(s) -> str:
    if s is None:
        return "–"
    parts = [f"{s.above} above", f"{s.below} below", f"{s.unresolved} unresolved"]
    if s.no_interval:
        parts.append(f"{s.no_interval} no interval")
    return f"{s.wins}/{s.seed_pairs} seeds; points: " + ", ".join(parts)


def _objective_state(runs: pd.DataFrame) -> tuple[bool, str]:
    """(is the objective usable, a sentence on its availability)."""
    if OBJECTIVE not in runs.columns:
        return False, (f"The runs tables have no `{OBJECTIVE}` column (exported before the "
                       "evaluation logged it), so only the SDC comparisons are given; rerun "
                       "the sweeps (or re-export runs that logged it) to compare the learners on "
                       "their own objective.")
    values = pd.to_numeric(runs[OBJECTIVE], errors="coerce")
    compared = runs["algorithm"].isin([*LEARNERS, "greedy", "greedy_codebook"])
    lacking = int((values.isna() & compared).sum())
    if values[compared].notna().sum() == 0:
        return False, (f"The `{OBJECTIVE}` column is empty for every learner and heuristic run "
                       "(runs made before the evaluation logged it), so only the SDC "
                       "comparisons are given.")
    if lacking:
        return True, (f"{lacking} of {int(compared.sum())} learner and heuristic runs have no "
                      f"`{OBJECTIVE}` (made before the evaluation logged it); those seeds are "
                      "left out of the discounted-return pairs.")
    return True, ""


def objective_md(tables: Mapping[str, pd.DataFrame | None], sources: Mapping[str, str] | None = None,
                 **bootstrap) -> str:
    """The report section: ``tables`` (name -> runs table, one preset each, as
    :class:`reports.load.Inputs` holds them; the :data:`SOURCES` are read), ``sources`` (name ->
    how the report cites it). Empty when no source table holds a learner and a heuristic."""
    sources = sources or {}
    used = {name: tables.get(name) for name in SOURCES
            if tables.get(name) is not None and not tables.get(name).empty}
    runs = _combine_runs(used)
    if runs.empty or not (set(runs["algorithm"]) & set(LEARNERS)) \
            or not (set(runs["algorithm"]) & {"greedy", "greedy_codebook"}):
        return ""
    usable, availability = _objective_state(runs)
    metrics = (OBJECTIVE, "sdc") if usable else ("sdc",)
    table = objective_table(runs, metrics, **bootstrap)
    summary = objective_summary(table)
    cited = ", ".join(f"`{sources.get(n, n + '.csv')}`" for n in used)
    out = [f"## {TITLE}", "",
           "Ours, not a paper claim: does each learner do better than the heuristic references "
           "on the objective it is trained to maximise? That objective is the discounted return "
           "from the first slot, sum_n gamma^(n-1) reward_scale r[n] with r[n] of eq. (13) and "
           f"gamma, reward_scale as trained (column `{OBJECTIVE}`, the mean over the evaluation "
           "episodes); the references are evaluated with the same agent configuration, so with "
           "the same gamma and reward scale. Every learner is held against `greedy`, the "
           "codebook learners (ALO, DDQN-ALO, ALO+) also against `greedy_codebook`. Pairs are "
           "by seed at one grid point (M, P_max, K): a seed fixes the GN layout and the "
           "evaluation fading stream, and every slot draws the whole channel whatever the "
           "actions, so both see the same layouts and fading. Per pair: seeds where the learner "
           "is higher, out of the seeds both ran, and the mean paired difference learner - "
           f"heuristic with its {METHOD_NOTE}; a point is `above` when the interval lies wholly "
           "above 0, `below` when wholly below, else `unresolved`. No correction for the number "
           f"of comparisons. Source: {cited}, runs that several tables share counted once."]
    if availability:
        out += ["", availability]
    notes = _pairing_notes(runs)
    if notes:
        out += ["", notes]
    if table.empty:
        return "\n".join([*out, "", "No grid point has a learner and its heuristic."])
    by = {(s.learner, s.heuristic, s.metric): s for s in summary.itertuples()}
    pairs = list(dict.fromkeys(zip(table["learner"], table["heuristic"])))
    header = ["learner", "against", "grid points",
              *(["discounted return: learner higher"] if usable else []), "SDC: learner higher"]
    rows = [[algorithm_label(lrn), algorithm_label(h),
             str(max((by[(lrn, h, m)].points for m in metrics if (lrn, h, m) in by), default=0)),
             *[_count_cell(by.get((lrn, h, m))) for m in metrics]] for lrn, h in pairs]
    out += ["", "Per learner, over the grid points: seeds where the learner is higher (summed "
            "over the points) and how many points' intervals lie above, below or around 0:", "",
            _md_table(header, rows)]
    sdc = table[table["metric"] == "sdc"]
    scale, unit = si_scale(pd.concat([sdc["estimate"], sdc["ci_low"], sdc["ci_high"]]).dropna(), "bit")
    scales = {OBJECTIVE: 1.0, "sdc": scale}
    wide = []
    for (point, lrn, h), grp in _by_pair(table):
        cells = {r.metric: _diff_cell(r, scales[r.metric]) for r in grp.itertuples()}
        wide.append([point, algorithm_label(lrn), algorithm_label(h),
                     *[cells.get(m, "–") for m in metrics]])
    header = ["grid point", "learner", "against",
              *(["discounted return: higher / n, mean difference [95% CI]"] if usable else []),
              f"SDC [{unit}]: higher / n, mean difference [95% CI]"]
    out += ["", f"<details><summary>Every grid point ({len(wide)} pairs)</summary>", "",
            _md_table(header, wide), "", "</details>"]
    return "\n".join(out)


def _by_pair(table: pd.DataFrame):
    """``((point label, learner, heuristic), rows)`` in grid, learner and heuristic order."""
    keys = list(dict.fromkeys(zip(table["M"], table["P_max"], table["K"], table["learner"],
                                  table["heuristic"])))
    order = {a: i for i, a in enumerate(LEARNERS)}
    keys.sort(key=lambda k: (k[0], k[1], k[2], order[k[3]], k[4]))
    for m, p, k, lrn, h in keys:
        grp = table[(table["M"] == m) & (table["P_max"] == p) & (table["K"] == k)
                    & (table["learner"] == lrn) & (table["heuristic"] == h)]
        yield (_point_label(grp.iloc[0]), lrn, h), grp


def _pairing_notes(runs: pd.DataFrame) -> str:
    """A warning where the pairing shares the layout but not the fading: ``move_then_transmit``
    with the ``summary`` observation draws only the transmitting GNs' channels, so the fading
    stream depends on the actions."""
    if not {"slot_timing", "observation"} <= set(runs.columns):
        return ""
    loose = (runs["slot_timing"] == "move_then_transmit") & (runs["observation"] == "summary")
    if not loose.any():
        return ""
    return (f"{int(loose.sum())} runs are on `move_then_transmit` with the `summary` observation, "
            "where a slot draws only the transmitting GNs' channels: there a learner and a "
            "heuristic of one seed share the GN layout but not every fading draw.")


def _md_table(header, rows) -> str:
    from .markdown import md_table  # markdown imports the claims; imported here to avoid a cycle
    return md_table(header, rows)

"""The paper's claims (docs/model.md section 12), each decided from intervals over seeds.

Pure functions in the style of rliable's ``metrics.py``: runs tables (already preset-filtered)
in, tables out; the words are the templates' (:mod:`reports.render`). Each ``claim_N`` returns a
:class:`ClaimResult`:

- ``comparisons``: one row per comparison (:data:`COMPARISON_COLUMNS`): the claim and part, the
  table and grid point (NaN where the comparison pools the table or runs along the grid column
  ``x``), the metric and its unit before SI scaling, the statistic (``difference`` of seed
  means, ``spearman`` rank correlation along ``x``, ``mean`` of seeds), the test (``above`` /
  ``below`` / ``at_least`` ``threshold``, ``within`` +- ``threshold`` of the baseline's |mean|),
  the estimate with its 95% interval, the ``outcome`` (None without an interval) and, where it
  is unresolved, the ``spread`` behind it and the ``seeds_needed`` to resolve an effect of its
  size (:func:`reports.stats.seeds_needed`; the spread is the per-seed standard deviation of
  the paired differences, of the seed values for a mean, or the one a Spearman interval implies).
- ``parts``: one row per part of the claim, the unit its verdict is rolled up from (claim 1:
  part a-d; claim 2: grid point x metric; claims 3, 4: figure x algorithm; claim 5: K).
- ``means``: the seed means a trend is read along (claims 3 and 4).

Every comparison is read from a 95% bootstrap interval (:func:`reports.stats.verdict`), never from
means alone. Comparisons between algorithms use the interval of the difference of their seed means,
paired by seed when both ran the same seeds (a seed fixes the GN layout and the evaluation fading
for every algorithm, so the per-seed difference removes the layout's variance). Trend claims
("grows with M") use Spearman's rank correlation between the grid value and the runs' metric,
with a bootstrap that resamples seeds within each grid point. The intervals are not corrected for
the number of comparisons.

Verdict of a claim with several parts: ``fails`` as soon as one part fails (a failure is
decisive even if other data are missing), else ``not evaluated`` if some part could not be
evaluated (a figure or algorithm missing, one grid point, one seed), else ``not resolved`` if
some part is unresolved, else ``holds``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from uavdc.algorithms import BENCHMARKS, PAPER_ALGORITHMS, PROPOSALS

from .aggregate import combine_runs, final_window_per_seed, seed_summary
from .stats import (
    FAILS,
    HOLDS,
    UNRESOLVED,
    difference_interval,
    interval_spread,
    seeds_needed,
    spearman_interval,
    verdict,
)

__all__ = ["ClaimResult", "COMPARISON_COLUMNS", "MEAN_COLUMNS", "PART_COLUMNS", "UNITS",
           "REWARD_CLOSE_TOL", "FINAL_FRACTION", "JAIN_HIGH", "TREND_SPECS", "combine", "compare",
           "within_tolerance", "claim_1", "claim_2", "claim_3", "claim_4", "claim_5",
           "evaluate_claims", "claims_table"]

REWARD_CLOSE_TOL = 0.10
"""claim 1: ALO's reward is "close" to RLA's if within 10% of RLA's |reward|"""
FINAL_FRACTION = 0.10
"""claim 1: the final training window is the last 10% of episodes (at least one)"""
JAIN_HIGH = 0.5
"""claim 5: a "high" Jain index is >= 0.5 (half the GNs served equally, or better)"""

UNITS = {"sdc": "bit", "energy_efficiency": "bit/J"}
"""metric -> its unit before SI scaling (reward and Jain are dimensionless: empty)"""
GRID = ("M", "P_max", "K")

COMPARISON_COLUMNS = ["claim", "part", "figure", "preset", *GRID, "x", "metric", "unit",
                      "statistic", "algorithm", "baseline", "algorithm_mean", "baseline_mean",
                      "test", "threshold", "estimate", "ci_low", "ci_high", "method", "paired",
                      "n_seeds", "outcome", "spread", "seeds_needed"]
"""the tidy table of every claim: one row per comparison (see the module docstring)"""
MEAN_COLUMNS = ["claim", "figure", *GRID, "x", "metric", "unit", "algorithm", "mean", "ci_low",
                "ci_high", "ci_method", "n_seeds"]
"""the seed means a trend claim is read along: one row per figure x algorithm x grid value"""
PART_COLUMNS = {
    1: ["part", "n_seeds", "outcome"],
    2: ["preset", *GRID, "metric", *[f"mean_{a}" for a in PAPER_ALGORITHMS], "weakest_algorithm",
        "weakest_baseline", "weakest_ci_low", "weakest_ci_high", "n_seeds", "outcome",
        *[f"{a}_beats_both" for a in PROPOSALS]],
    3: ["figure", "algorithm", "x", "down_steps", "up_steps", "n_seeds", "outcome"],
    4: ["figure", "algorithm", "x", "down_steps", "up_steps", "n_seeds", "outcome"],
    5: ["K", *[f"mean_{a}" for a in PAPER_ALGORITHMS],
        *[f"{bound}_{a}" for a in PROPOSALS for bound in ("ci_low", "ci_high")],
        "min_proposed", "max_benchmark", "above_benchmarks", "n_seeds", "outcome"],
}
"""claim -> the columns of its ``parts`` table (claim 2: ``weakest_*`` is the pair whose
interval reaches lowest, its bounds relative to the baseline's |mean|; claim 5: the means of
every paper algorithm at K, the proposals' intervals, ``above_benchmarks`` on means)"""
TREND_SPECS = {3: (("fig_antenna", "M", "sdc"), ("fig_power", "P_max", "sdc")),
               4: (("fig_energy", "P_max", "energy_efficiency"),)}
"""trend claim -> its (figure, grid column, metric)s"""
_TREND_SIGN = {3: +1, 4: -1}
_CLAIM_INPUTS = {1: ("fig_training_history", "fig_training"),
                 2: ("fig_training", "fig_antenna", "fig_power", "fig_energy", "fig_jain"),
                 3: ("fig_antenna", "fig_power"), 4: ("fig_energy",), 5: ("fig_jain",)}


@dataclass(frozen=True)
class ClaimResult:
    """One claim's tables and its verdict; data only (the words are the templates')."""
    number: int
    outcome: str | None
    """``holds``, ``fails``, ``unresolved``, or None where the data cannot decide"""
    comparisons: pd.DataFrame = field(default_factory=lambda: _frame([], COMPARISON_COLUMNS))
    """one row per comparison, :data:`COMPARISON_COLUMNS`"""
    parts: pd.DataFrame = field(default_factory=pd.DataFrame)
    """one row per part, ``PART_COLUMNS[number]``"""
    means: pd.DataFrame = field(default_factory=lambda: _frame([], MEAN_COLUMNS))
    """the seed means along the grid (trend claims), :data:`MEAN_COLUMNS`"""
    complete: bool = True
    """False where a part could not be evaluated (an algorithm or a grid point missing)"""
    missing: tuple[str, ...] = ()
    """the input tables the claim needs that are absent (or lack its metric)"""
    used: tuple[str, ...] = ()
    """the input tables it read"""

    @property
    def n_seeds(self) -> int | None:
        """The fewest seeds behind any comparison of the claim (None without comparisons)."""
        n = pd.to_numeric(self.comparisons["n_seeds"], errors="coerce").dropna()
        return int(n.min()) if len(n) else None


def combine(outcomes: Sequence[str | None], complete: bool = True) -> str | None:
    """One outcome from several parts (see the module docstring); ``None`` in ``outcomes`` is a
    part that could not be evaluated, and so is NaN (what pandas makes of None in a column of
    outcomes)."""
    outcomes = [o if isinstance(o, str) else None for o in outcomes]
    if FAILS in outcomes:
        return FAILS
    if not complete or not outcomes or None in outcomes:
        return None
    return UNRESOLVED if UNRESOLVED in outcomes else HOLDS


def compare(a: pd.Series, b: pd.Series, **bootstrap) -> dict:
    """``mean(a) - mean(b)`` over seeds with its interval; ``a``, ``b``: values indexed by seed.
    Paired by seed when both have the same seeds, else a two-sample bootstrap. Returns
    ``estimate, ci_low, ci_high, method, paired, n_seeds``."""
    paired = set(a.index) == set(b.index)
    if paired:
        b = b.loc[a.index]
    x, y = a.to_numpy(float), b.to_numpy(float)
    est, low, high, method = difference_interval(x, y, paired=paired, **bootstrap)
    if min(x.size, y.size) < 2:
        spread = np.nan
    else:   # per seed: of the paired differences, or of a difference of two independent seeds
        spread = float(np.std(x - y, ddof=1) if paired else np.hypot(x.std(ddof=1), y.std(ddof=1)))
    return {"estimate": est, "ci_low": low, "ci_high": high, "method": method,
            "paired": paired, "n_seeds": int(min(len(a), len(b))), "spread": spread}


def within_tolerance(low: float, high: float, scale: float, tolerance: float) -> str | None:
    """Is the interval ``[low, high]`` of a difference, relative to ``scale`` (> 0), inside
    ``[-tolerance, +tolerance]``? ``holds`` if wholly inside, ``fails`` if wholly outside (or
    ``scale`` is 0), ``unresolved`` if it reaches out; None without an interval."""
    if not scale:
        return FAILS
    low, high = low / scale, high / scale
    if not (np.isfinite(low) and np.isfinite(high)):
        return None
    if -tolerance <= low and high <= tolerance:
        return HOLDS
    return FAILS if low > tolerance or high < -tolerance else UNRESOLVED


def _frame(rows: list[dict], columns: Sequence[str]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=list(columns))


def _usable(df: pd.DataFrame | None) -> bool:
    return df is not None and not df.empty


def _per_seed(runs: pd.DataFrame, value: str) -> dict[str, pd.Series]:
    """algorithm -> its ``value`` per seed (several rows of one seed averaged)."""
    data = runs.dropna(subset=[value])
    return {alg: grp.groupby("seed")[value].mean()
            for alg, grp in data.groupby("algorithm", sort=False)}


def _row(claim: int, **values) -> dict:
    """A comparison row: the columns not given are empty (strings) or NaN; ``seeds_needed`` is
    filled in where the outcome is unresolved (``effect``: the estimate's distance from what it
    must clear, default estimate - threshold)."""
    blank = {"part": "", "figure": "", "preset": "", "x": "", "unit": "", "baseline": "",
             "method": "none", "paired": None, "outcome": None}
    effect = values.pop("effect", None)
    row = {"claim": claim, **{c: blank.get(c, np.nan) for c in COMPARISON_COLUMNS[1:]}, **values}
    if row["outcome"] == UNRESOLVED:
        effect = row["estimate"] - row["threshold"] if effect is None else effect
        needed = seeds_needed(effect, row["spread"])
        row["seeds_needed"] = np.nan if needed is None else needed
    return row


def _difference(claim: int, values: Mapping[str, pd.Series], a: str, b: str, test: str,
                threshold: float, **fields) -> dict:
    """The row of ``a - b`` (seed means); ``fields``: its other columns (bootstrap options go
    in ``bootstrap``)."""
    bootstrap = fields.pop("bootstrap")
    c = compare(values[a], values[b], **bootstrap)
    effect = None
    if test == "within":
        scale = abs(float(values[b].mean()))
        outcome = within_tolerance(c["ci_low"], c["ci_high"], scale, threshold)
        effect = threshold * scale - abs(c["estimate"])    # distance to the nearer tolerance edge
    else:
        outcome = verdict(c["ci_low"], c["ci_high"], direction=+1 if test == "above" else -1,
                          threshold=threshold)
    return _row(claim, statistic="difference", algorithm=a, baseline=b,
                algorithm_mean=float(values[a].mean()), baseline_mean=float(values[b].mean()),
                test=test, threshold=threshold, **c, outcome=outcome, effect=effect, **fields)


# -- claim 1 --------------------------------------------------------------------------------

def claim_1(history: pd.DataFrame | None, training_runs: pd.DataFrame | None,
            **bootstrap) -> ClaimResult:
    """RLA reaches the highest reward and SDC; ALO's reward is close to RLA's, its SDC lower.

    ``history``: the training history (``algorithm, seed, episode, reward``); ``training_runs``:
    the ``fig_training`` runs table (``algorithm, seed, sdc``: greedy evaluation after
    training). Parts: (a) RLA - X reward > 0 and (b) RLA - X SDC > 0 for every other paper
    algorithm X; (c) (ALO - RLA) reward within +-:data:`REWARD_CLOSE_TOL` of RLA's |mean
    reward|; (d) RLA - ALO SDC > 0. Reward: averaged over the last :data:`FINAL_FRACTION` of
    episodes, per seed.
    """
    reward = (_per_seed(final_window_per_seed(history, "reward", FINAL_FRACTION), "reward")
              if _usable(history) else {})
    sdc = _per_seed(training_runs, "sdc") if _usable(training_runs) else {}
    missing = tuple(name for name, values in (("fig_training_history", reward),
                                              ("fig_training", sdc)) if not values)
    complete, rows = not missing, []
    sources = {"reward": ("fig_training_history", reward, ""), "sdc": ("fig_training", sdc, "bit")}
    plan = [("a", "reward", "rla", other, "above", 0.0) for other in PAPER_ALGORITHMS if other != "rla"]
    plan += [("b", "sdc", "rla", other, "above", 0.0) for other in PAPER_ALGORITHMS if other != "rla"]
    plan += [("c", "reward", "alo", "rla", "within", REWARD_CLOSE_TOL),
             ("d", "sdc", "rla", "alo", "above", 0.0)]
    for part, metric, a, b, test, threshold in plan:
        figure, values, unit = sources[metric]
        if a not in values or b not in values:
            complete = False
            continue
        rows.append(_difference(1, values, a, b, test, threshold, part=part, figure=figure,
                                metric=metric, unit=unit, bootstrap=bootstrap))
    comparisons = _frame(rows, COMPARISON_COLUMNS)
    parts = _frame([{"part": part, "n_seeds": int(grp["n_seeds"].min()),
                     "outcome": combine(list(grp["outcome"]))}
                    for part, grp in comparisons.groupby("part", sort=True)], PART_COLUMNS[1])
    return ClaimResult(1, combine(list(comparisons["outcome"]), complete), comparisons, parts,
                       complete=complete, missing=missing,
                       used=tuple(n for n in _CLAIM_INPUTS[1] if n not in missing))


# -- claim 2 --------------------------------------------------------------------------------

def claim_2(tables: Mapping[str, pd.DataFrame | None], **bootstrap) -> ClaimResult:
    """RLA and ALO beat DDQN-ALO and FBS in SDC, energy efficiency and fairness.

    ``tables``: figure name -> runs table; every grid point of every table is compared (runs
    that several figures share count once). At each point and metric the four comparisons
    proposal - benchmark must lie above 0; the weakest pair is the one whose interval reaches
    lowest.
    """
    used = tuple(name for name, t in tables.items() if _usable(t))
    runs = combine_runs(tables)
    if runs.empty:
        return ClaimResult(2, None, parts=_frame([], PART_COLUMNS[2]), complete=False,
                           used=used)
    point = [c for c in ("preset", *GRID) if c in runs.columns]
    rows, parts, complete = [], [], True
    for metric in ("sdc", "energy_efficiency", "jain"):
        if metric not in runs.columns:
            complete = False
            continue
        paper = runs[runs["algorithm"].isin(PAPER_ALGORITHMS)].dropna(subset=[metric])
        for key, grp in paper.groupby(point, sort=True):
            values = _per_seed(grp, metric)
            if not set(PAPER_ALGORITHMS) <= set(values):
                complete = False
                continue
            key = dict(zip(point, key if isinstance(key, tuple) else (key,)))
            where = {"preset": key.get("preset", ""), **{c: key.get(c, np.nan) for c in GRID}}
            pairs = {(p, b): _difference(2, values, p, b, "above", 0.0, metric=metric,
                                         unit=UNITS.get(metric, ""), bootstrap=bootstrap, **where)
                     for p in PROPOSALS for b in BENCHMARKS}
            rows += pairs.values()
            weakest = min(pairs, key=lambda k: (pairs[k]["ci_low"]
                                                if np.isfinite(pairs[k]["ci_low"]) else -np.inf))
            scale = abs(pairs[weakest]["baseline_mean"]) or 1.0  # relative to the benchmark
            parts.append({**where, "metric": metric,
                          **{f"mean_{a}": float(values[a].mean()) for a in PAPER_ALGORITHMS},
                          "weakest_algorithm": weakest[0], "weakest_baseline": weakest[1],
                          "weakest_ci_low": pairs[weakest]["ci_low"] / scale,
                          "weakest_ci_high": pairs[weakest]["ci_high"] / scale,
                          "n_seeds": min(c["n_seeds"] for c in pairs.values()),
                          "outcome": combine([c["outcome"] for c in pairs.values()]),
                          **{f"{p}_beats_both": all(pairs[(p, b)]["outcome"] == HOLDS
                                                    for b in BENCHMARKS) for p in PROPOSALS}})
    parts = _frame(parts, PART_COLUMNS[2])
    return ClaimResult(2, combine(list(parts["outcome"]), complete),
                       _frame(rows, COMPARISON_COLUMNS), parts, complete=complete, used=used)


# -- claims 3 and 4: trends along a grid ----------------------------------------------------

def _trend(claim: int, runs: pd.DataFrame, figure: str, x: str, metric: str,
           **bootstrap) -> tuple[list[dict], list[dict], list[dict], bool]:
    """Comparison, part and mean rows of one figure's trend, and whether it is complete."""
    sign = _TREND_SIGN[claim]
    paper = runs[runs["algorithm"].isin(PAPER_ALGORITHMS)].dropna(subset=[metric])
    summ = seed_summary(paper, ["algorithm", x], metric, **bootstrap)
    unit = UNITS.get(metric, "")
    means = [{"claim": claim, "figure": figure, **{c: np.nan for c in GRID}, x: r[x], "x": x,
              "metric": metric, "unit": unit, "algorithm": r["algorithm"],
              **{c: r[c] for c in ("mean", "ci_low", "ci_high", "ci_method", "n_seeds")}}
             for _, r in summ.iterrows()]
    rows, parts, complete = [], [], True
    for alg in PAPER_ALGORITHMS:
        grp = summ[summ["algorithm"] == alg].sort_values(x)
        grid_means = grp["mean"].to_numpy(float)
        if len(grid_means) < 2:     # absent, or a single grid value
            complete = False
            continue
        mine = paper[paper["algorithm"] == alg]
        groups = [mine[mine[x] == v].groupby("seed")[metric].mean().to_numpy(float)
                  for v in grp[x]]
        rho, low, high, method = spearman_interval(groups, list(grp[x]), **bootstrap)
        n_seeds = int(min(len(g) for g in groups))
        outcome = verdict(low, high, direction=sign)
        rows.append(_row(claim, figure=figure, x=x, metric=metric, unit=unit,
                         statistic="spearman", algorithm=alg,
                         test="above" if sign > 0 else "below", threshold=0.0, estimate=rho,
                         ci_low=low, ci_high=high, method=method, n_seeds=n_seeds,
                         outcome=outcome, spread=interval_spread(low, high, n_seeds)))
        parts.append({"figure": figure, "algorithm": alg, "x": x,
                      "down_steps": int((np.diff(grid_means) < 0).sum()),
                      "up_steps": int((np.diff(grid_means) > 0).sum()),
                      "n_seeds": n_seeds, "outcome": outcome})
    return rows, parts, means, complete


def _trend_claim(claim: int, runs_of: Mapping[str, pd.DataFrame | None],
                 **bootstrap) -> ClaimResult:
    rows, parts, means, complete, missing = [], [], [], True, []
    for figure, x, metric in TREND_SPECS[claim]:
        runs = runs_of.get(figure)
        if not _usable(runs) or metric not in runs.columns:
            complete = False
            missing.append(figure)
            continue
        r, p, m, c = _trend(claim, runs, figure, x, metric, **bootstrap)
        rows, parts, means, complete = rows + r, parts + p, means + m, complete and c
    parts = _frame(parts, PART_COLUMNS[claim])
    return ClaimResult(claim, combine(list(parts["outcome"]), complete),
                       _frame(rows, COMPARISON_COLUMNS), parts, _frame(means, MEAN_COLUMNS),
                       complete=complete, missing=tuple(missing),
                       used=tuple(f for f, _, _ in TREND_SPECS[claim] if f not in missing))


def claim_3(antenna_runs: pd.DataFrame | None, power_runs: pd.DataFrame | None,
            **bootstrap) -> ClaimResult:
    """SDC grows with M (fig_antenna) and with P_max (fig_power) for every algorithm: for each
    paper algorithm and figure, Spearman's rho between the grid value and every run's SDC with
    its 95% interval above 0."""
    return _trend_claim(3, {"fig_antenna": antenna_runs, "fig_power": power_runs}, **bootstrap)


def claim_4(energy_runs: pd.DataFrame | None, **bootstrap) -> ClaimResult:
    """Energy efficiency falls as P_max grows (fig_energy; the fig_power runs are the same):
    Spearman's rho with its 95% interval below 0 for every paper algorithm."""
    return _trend_claim(4, {"fig_energy": energy_runs}, **bootstrap)


# -- claim 5 --------------------------------------------------------------------------------

def claim_5(jain_runs: pd.DataFrame | None, **bootstrap) -> ClaimResult:
    """RLA and ALO keep a high Jain index across K (fig_jain): at every K, each one's seed-mean
    interval at or above :data:`JAIN_HIGH`. Whether they are above the benchmarks is in
    ``parts`` (``above_benchmarks``, on means) but not in the verdict (claim 2's business)."""
    if not _usable(jain_runs) or "jain" not in jain_runs.columns:
        return ClaimResult(5, None, parts=_frame([], PART_COLUMNS[5]), complete=False,
                           missing=("fig_jain",))
    summ = seed_summary(jain_runs[jain_runs["algorithm"].isin(PAPER_ALGORITHMS)],
                        ["K", "algorithm"], "jain", **bootstrap)
    rows, parts, complete = [], [], True
    for k, grp in summ.groupby("K", sort=True):
        g = grp.set_index("algorithm")
        if not set(PROPOSALS) <= set(g.index):
            complete = False
            continue
        bench = [g.at[a, "mean"] for a in BENCHMARKS if a in g.index]
        complete &= len(bench) == len(BENCHMARKS)
        low = min(g.at[a, "mean"] for a in PROPOSALS)
        for a in PROPOSALS:
            rows.append(_row(5, figure="fig_jain", K=k, metric="jain", statistic="mean",
                             algorithm=a, algorithm_mean=g.at[a, "mean"], test="at_least",
                             threshold=JAIN_HIGH, estimate=g.at[a, "mean"],
                             ci_low=g.at[a, "ci_low"], ci_high=g.at[a, "ci_high"],
                             method=g.at[a, "ci_method"], n_seeds=int(g.at[a, "n_seeds"]),
                             spread=g.at[a, "std"],
                             outcome=verdict(g.at[a, "ci_low"], g.at[a, "ci_high"],
                                             threshold=JAIN_HIGH, inclusive=True)))
        parts.append({"K": k, **{f"mean_{a}": g.at[a, "mean"] if a in g.index else np.nan
                                 for a in PAPER_ALGORITHMS},
                      **{f"{bound}_{a}": g.at[a, bound] for a in PROPOSALS
                         for bound in ("ci_low", "ci_high")},
                      "min_proposed": low, "max_benchmark": max(bench) if bench else np.nan,
                      "above_benchmarks": bool(not bench or low >= max(bench)),
                      "n_seeds": int(min(g.at[a, "n_seeds"] for a in PROPOSALS)),
                      "outcome": combine([r["outcome"] for r in rows[-len(PROPOSALS):]])})
    parts = _frame(parts, PART_COLUMNS[5])
    return ClaimResult(5, combine(list(parts["outcome"]), complete),
                       _frame(rows, COMPARISON_COLUMNS), parts, complete=complete,
                       used=("fig_jain",))


def evaluate_claims(tables: Mapping[str, pd.DataFrame | None], **bootstrap) -> list[ClaimResult]:
    """All five claims from the results tables (name -> table; a missing name or None is missing
    data). ``fig_energy`` falls back to ``fig_power`` (the same runs)."""
    get = tables.get
    energy = get("fig_energy") if _usable(get("fig_energy")) else get("fig_power")
    sweeps = {k: get(k) for k in _CLAIM_INPUTS[2]}
    return [claim_1(get("fig_training_history"), get("fig_training"), **bootstrap),
            claim_2(sweeps, **bootstrap),
            claim_3(get("fig_antenna"), get("fig_power"), **bootstrap),
            claim_4(energy, **bootstrap),
            claim_5(get("fig_jain"), **bootstrap)]


def claims_table(results: Sequence[ClaimResult]) -> pd.DataFrame:
    """Every comparison of ``results`` in one tidy table (:data:`COMPARISON_COLUMNS`)."""
    parts = [r.comparisons for r in results if not r.comparisons.empty]
    if not parts:
        return _frame([], COMPARISON_COLUMNS)
    return pd.concat(parts, ignore_index=True)[COMPARISON_COLUMNS]

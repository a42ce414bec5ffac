"""The paper's claims (docs/model.md section 12), each decided from intervals over seeds.

Each ``claim_N`` is a pure function of the (already preset-filtered) runs tables and returns a
:class:`ClaimResult` whose verdict is ``holds``, ``fails``, ``not resolved by N seeds`` or ``not
evaluated``; ``numbers`` is the table that decides it; ``rule`` states the exact test.

Every comparison is read from a 95% bootstrap interval (:mod:`reports.stats`), never from means
alone: a comparison *holds* when its interval lies wholly on the claimed side, *fails* when it
lies wholly on the other side, and is *unresolved* when it straddles (more seeds could decide
it). Comparisons between algorithms use the interval of the difference of their seed means,
paired by seed when both ran the same seeds (a seed fixes the GN layout and the evaluation
fading for every algorithm, so the per-seed difference removes the layout's variance). Trend
claims ("grows with M") use Spearman's rank correlation between the grid value and the runs'
metric, with a bootstrap that resamples seeds within each grid point. The intervals are not
corrected for the number of comparisons.

Verdict of a claim with several parts: ``fails`` as soon as one part fails (a failure is
decisive even if other data are missing), else ``not evaluated`` if some part could not be
evaluated (a figure or algorithm missing, one grid point, one seed), else ``not resolved`` if
some part is unresolved, else ``holds``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from uavdc.algorithms import BENCHMARKS, PAPER_ALGORITHMS, PROPOSALS, algorithm_label

from .aggregate import final_window_per_seed, seed_summary, si_scale
from .stats import FAILS, HOLDS, UNRESOLVED, difference_interval, spearman_interval, verdict

__all__ = ["ClaimResult", "REWARD_CLOSE_TOL", "FINAL_FRACTION", "JAIN_HIGH", "combine",
           "compare", "claim_1", "claim_2", "claim_3", "claim_4", "claim_5", "evaluate_claims"]

REWARD_CLOSE_TOL = 0.10
"""claim 1: ALO's reward is "close" to RLA's if within 10% of RLA's |reward|"""
FINAL_FRACTION = 0.10
"""claim 1: the final training window is the last 10% of episodes (at least one)"""
JAIN_HIGH = 0.5
"""claim 5: a "high" Jain index is >= 0.5 (half the GNs served equally, or better)"""


@dataclass(frozen=True)
class ClaimResult:
    number: int
    statement: str
    """the claim as docs/model.md section 12 words it"""
    rule: str
    """the exact test applied to the data"""
    outcome: str | None
    """``holds``, ``fails``, ``unresolved``, or None where the data cannot decide"""
    explanation: str
    """one line: why it holds, fails or is undecided, with the deciding numbers"""
    numbers: pd.DataFrame = field(default_factory=pd.DataFrame)
    """the table the verdict is read from"""
    n_seeds: int | None = None
    """the fewest seeds behind any comparison of the claim"""

    @property
    def verdict(self) -> str:
        if self.outcome == UNRESOLVED:
            return f"not resolved by {self.n_seeds} seeds" if self.n_seeds else "not resolved"
        return {HOLDS: "holds", FAILS: "fails", None: "not evaluated"}[self.outcome]

    @property
    def holds(self) -> bool | None:
        """True if it holds, False if it fails, None if unresolved or not evaluated."""
        return {HOLDS: True, FAILS: False}.get(self.outcome)


def combine(outcomes: list[str | None], complete: bool = True) -> str | None:
    """One outcome from several parts (see the module docstring); ``None`` in ``outcomes`` is a
    part that could not be evaluated."""
    if FAILS in outcomes:
        return FAILS
    if not complete or not outcomes or None in outcomes:
        return None
    return UNRESOLVED if UNRESOLVED in outcomes else HOLDS


def _usable(df: pd.DataFrame | None) -> bool:
    return df is not None and not df.empty


def _fmt(x: float, unit: str = "") -> str:
    """4 significant digits; with a ``unit`` (``"bit"``) the value is SI-scaled (Gbit)."""
    if x is None or not np.isfinite(x):
        return "nan"
    if not unit:
        return f"{x:.4g}"
    scale, scaled = si_scale([x], unit)
    return f"{x / scale:.4g} {scaled}"


def _per_seed(runs: pd.DataFrame, value: str) -> dict[str, pd.Series]:
    """algorithm -> its ``value`` per seed (several rows of one seed averaged)."""
    data = runs.dropna(subset=[value])
    return {alg: grp.groupby("seed")[value].mean()
            for alg, grp in data.groupby("algorithm", sort=False)}


def compare(a: pd.Series, b: pd.Series, **bootstrap) -> dict:
    """``mean(a) - mean(b)`` over seeds with its interval; ``a``, ``b``: values indexed by seed.
    Paired by seed when both have the same seeds, else a two-sample bootstrap. Returns
    ``estimate, ci_low, ci_high, method, paired, n_seeds``."""
    paired = set(a.index) == set(b.index)
    if paired:
        b = b.loc[a.index]
    est, low, high, method = difference_interval(a.to_numpy(float), b.to_numpy(float),
                                                 paired=paired, **bootstrap)
    return {"estimate": est, "ci_low": low, "ci_high": high, "method": method,
            "paired": paired, "n_seeds": int(min(len(a), len(b)))}


def _interval_text(c: dict, unit: str = "") -> str:
    return f"{_fmt(c['estimate'], unit)} [{_fmt(c['ci_low'], unit)}, {_fmt(c['ci_high'], unit)}]"


def _min_seeds(numbers: pd.DataFrame) -> int | None:
    if numbers.empty or "n_seeds" not in numbers:
        return None
    n = pd.to_numeric(numbers["n_seeds"], errors="coerce").dropna()
    return int(n.min()) if len(n) else None


def _tally(outcomes: pd.Series) -> str:
    counts = outcomes.fillna("no interval").value_counts()
    return ", ".join(f"{int(counts[k])} {k}" for k in (HOLDS, FAILS, UNRESOLVED, "no interval")
                     if k in counts)


# -- claim 1 --------------------------------------------------------------------------------

def claim_1(history: pd.DataFrame | None, training_runs: pd.DataFrame | None,
            **bootstrap) -> ClaimResult:
    """RLA reaches the highest reward and SDC; ALO's reward is close to RLA's, its SDC lower.

    ``history``: the training history (``algorithm, seed, episode, reward``); ``training_runs``:
    the ``fig_training`` runs table (``algorithm, seed, sdc``: greedy evaluation after
    training).
    """
    statement = ("RLA reaches the highest reward and SDC; ALO's reward is close to RLA's, "
                 "its SDC lower.")
    rule = (f"Reward = training reward averaged over the last {FINAL_FRACTION:.0%} of episodes, "
            f"per seed; SDC = evaluation SDC per seed (fig_training). Each part is the 95% "
            f"interval of a difference of seed means (paired by seed): (a) RLA - X reward > 0 "
            f"and (b) RLA - X SDC > 0 for every other paper algorithm X; (c) (ALO - RLA) reward "
            f"/ |RLA's mean reward| inside [-{REWARD_CLOSE_TOL:.0%}, +{REWARD_CLOSE_TOL:.0%}] "
            f"(fails if the interval lies wholly outside it); (d) RLA - ALO SDC > 0.")
    missing, rows = [], []
    reward = (_per_seed(final_window_per_seed(history, "reward", FINAL_FRACTION), "reward")
              if _usable(history) else {})
    sdc = _per_seed(training_runs, "sdc") if _usable(training_runs) else {}
    if not reward:
        missing.append("training history")
    if not sdc:
        missing.append("fig_training evaluation runs")
    complete = not missing

    def add(part: str, what: str, values: dict, a: str, b: str, unit: str, outcome_of) -> None:
        nonlocal complete
        if a not in values or b not in values:
            complete = False
            return
        c = compare(values[a], values[b], **bootstrap)
        rows.append({"part": part, "comparison": f"{algorithm_label(a)} - {algorithm_label(b)} "
                     f"{what}", "unit": unit, **c, "outcome": outcome_of(c)})

    for part, what, values, unit in (("a", "reward", reward, ""), ("b", "SDC", sdc, "bit")):
        for other in PAPER_ALGORITHMS:
            if other != "rla":
                add(part, what, values, "rla", other, unit,
                    lambda c: verdict(c["ci_low"], c["ci_high"]))
    rla_scale = abs(float(reward["rla"].mean())) if "rla" in reward else np.nan

    def close(c: dict) -> str | None:  # (ALO - RLA) / |RLA| inside +-tol
        if not rla_scale:
            return FAILS
        low, high = c["ci_low"] / rla_scale, c["ci_high"] / rla_scale
        if not (np.isfinite(low) and np.isfinite(high)):
            return None
        if -REWARD_CLOSE_TOL <= low and high <= REWARD_CLOSE_TOL:
            return HOLDS
        return FAILS if low > REWARD_CLOSE_TOL or high < -REWARD_CLOSE_TOL else UNRESOLVED

    add("c", "reward", reward, "alo", "rla", "", close)
    add("d", "SDC", sdc, "rla", "alo", "bit", lambda c: verdict(c["ci_low"], c["ci_high"]))
    cols = ["part", "comparison", "unit", "estimate", "ci_low", "ci_high", "method", "paired",
            "n_seeds", "outcome"]
    numbers = pd.DataFrame(rows, columns=cols)
    outcome = combine(list(numbers["outcome"]), complete)
    notes = []
    for part, grp in numbers.groupby("part", sort=True):
        bits = []
        for r in grp.itertuples():
            unit = "bit" if r.unit == "bit" else ""
            text = f"{r.comparison} {_interval_text(r._asdict(), unit)}"
            if part == "c" and rla_scale:
                text += (f" = {r.estimate / rla_scale:+.1%} [{r.ci_low / rla_scale:+.1%}, "
                         f"{r.ci_high / rla_scale:+.1%}] of RLA's reward (tolerance "
                         f"{REWARD_CLOSE_TOL:.0%})")
            bits.append(f"{text}: {r.outcome or 'no interval'}")
        notes.append(f"({part}) " + "; ".join(bits))
    expl = "; ".join(notes) if notes else "no data"
    if missing:
        expl += f" (missing: {', '.join(missing)})"
    numbers = _scale_rows(numbers)
    return ClaimResult(1, statement, rule, outcome, expl, numbers, _min_seeds(numbers))


def _scale_rows(numbers: pd.DataFrame) -> pd.DataFrame:
    """Rows in ``bit`` shown in Gbit (one SI prefix per row), for the report's table."""
    out = numbers.copy()
    for i, r in out.iterrows():
        if r["unit"] in ("bit", "bit/J"):
            scale, unit = si_scale([r["estimate"], r["ci_low"], r["ci_high"]], r["unit"])
            out.loc[i, ["estimate", "ci_low", "ci_high"]] = [r["estimate"] / scale,
                                                             r["ci_low"] / scale,
                                                             r["ci_high"] / scale]
            out.loc[i, "unit"] = unit
        elif not r["unit"]:
            out.loc[i, "unit"] = "-"
    return out


# -- claim 2 --------------------------------------------------------------------------------

def _combine_runs(tables: Mapping[str, pd.DataFrame | None]) -> pd.DataFrame:
    """Union of runs tables with shared runs counted once (by run_key where present)."""
    parts = [t for t in tables.values() if _usable(t)]
    if not parts:
        return pd.DataFrame()
    runs = pd.concat(parts, ignore_index=True)
    key = ["run_key"] if "run_key" in runs.columns and runs["run_key"].notna().all() else \
        [c for c in ("preset", "algorithm", "seed", "M", "P_max", "K") if c in runs.columns]
    return runs.drop_duplicates(subset=key).reset_index(drop=True)


def claim_2(tables: Mapping[str, pd.DataFrame | None], **bootstrap) -> ClaimResult:
    """RLA and ALO beat DDQN-ALO and FBS in SDC, energy efficiency and fairness.

    ``tables``: figure name -> runs table; every grid point of every table is compared (runs
    that several figures share count once).
    """
    statement = ("RLA and ALO both beat DDQN-ALO and FBS in SDC, energy efficiency and "
                 "fairness (Jain).")
    rule = ("At every grid point (M, P_max, K) of every sweep table and for each metric (SDC, "
            "EE, Jain), the four comparisons proposal - benchmark (RLA, ALO against DDQN-ALO, "
            "FBS): the 95% interval of the difference of seed means (paired by seed) above 0. "
            "A point holds if all four hold, fails if one fails, else is unresolved; the "
            "'weakest' pair is the one whose interval reaches lowest. The claim holds iff every "
            "point holds.")
    runs = _combine_runs(tables)
    labels = [algorithm_label(a) for a in PAPER_ALGORITHMS]
    cols = ["preset", "M", "P_max", "K", "metric", *labels, "weakest", "weakest_ci_low",
            "weakest_ci_high", "n_seeds", "outcome",
            *[f"{algorithm_label(a)} beats both" for a in PROPOSALS]]
    if runs.empty:
        return ClaimResult(2, statement, rule, None, "no sweep tables", pd.DataFrame(columns=cols))
    point = [c for c in ("preset", "M", "P_max", "K") if c in runs.columns]
    rows, complete = [], True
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
            pairs = {(p, b): compare(values[p], values[b], **bootstrap)
                     for p in PROPOSALS for b in BENCHMARKS}
            outcomes = {k: verdict(c["ci_low"], c["ci_high"]) for k, c in pairs.items()}
            weakest = min(pairs, key=lambda k: (pairs[k]["ci_low"]
                                                if np.isfinite(pairs[k]["ci_low"]) else -np.inf))
            scale = abs(float(values[weakest[1]].mean())) or 1.0  # relative to the benchmark
            key = dict(zip(point, key if isinstance(key, tuple) else (key,)))
            rows.append({"preset": key.get("preset", ""),
                         **{c: key.get(c, np.nan) for c in ("M", "P_max", "K")}, "metric": metric,
                         **{algorithm_label(a): float(values[a].mean()) for a in PAPER_ALGORITHMS},
                         "weakest": f"{algorithm_label(weakest[0])} - "
                                    f"{algorithm_label(weakest[1])}",
                         "weakest_ci_low": pairs[weakest]["ci_low"] / scale,
                         "weakest_ci_high": pairs[weakest]["ci_high"] / scale,
                         "n_seeds": min(c["n_seeds"] for c in pairs.values()),
                         "outcome": combine(list(outcomes.values())),
                         **{f"{algorithm_label(p)} beats both":
                            all(outcomes[(p, b)] == HOLDS for b in BENCHMARKS) for p in PROPOSALS}})
    numbers = pd.DataFrame(rows, columns=cols)
    outcome = combine(list(numbers["outcome"]), complete)
    if numbers.empty:
        expl = "no grid point with all four algorithms"
    else:
        expl = f"{len(numbers)} (point, metric) comparisons: {_tally(numbers['outcome'])}"
        for label, sub in (("fails", numbers[numbers["outcome"] == FAILS]),
                           ("not resolved", numbers[numbers["outcome"] == UNRESOLVED])):
            if len(sub):
                expl += f"; {label}: " + ", ".join(f"{m} at {k} point(s)" for m, k
                                                   in sub.groupby("metric").size().items())
        for p in PROPOSALS:
            col = f"{algorithm_label(p)} beats both"
            per = numbers.groupby("metric", sort=False)[col].agg(["sum", "size"])
            expl += (f"; {algorithm_label(p)} alone beats both at "
                     + ", ".join(f"{int(r['sum'])}/{int(r['size'])} ({m})"
                                 for m, r in per.iterrows()))
        expl += " (weakest pair's interval relative to the benchmark's mean in the table)"
    if not complete:
        expl += " (some grid points lack one of the four algorithms)"
    return ClaimResult(2, statement, rule, outcome, expl, numbers, _min_seeds(numbers))


# -- claims 3 and 4: trends along a grid ----------------------------------------------------

_UNITS = {"sdc": "bit", "energy_efficiency": "bit/J"}
"""metric -> its unit before SI scaling"""


def _trend_rows(runs: pd.DataFrame, figure: str, x: str, metric: str, sign: int,
                **bootstrap) -> tuple[list[dict], bool]:
    paper = runs[runs["algorithm"].isin(PAPER_ALGORITHMS)].dropna(subset=[metric])
    summ = seed_summary(paper, ["algorithm", x], metric, **bootstrap)
    rows, complete = [], set(PAPER_ALGORITHMS) <= set(summ["algorithm"])
    # one SI unit per figure and metric (Gbit, Gbit/J), so the means read as the figure does
    scale, unit = si_scale(summ["mean"], _UNITS[metric]) if metric in _UNITS else (1.0, "-")
    for alg, grp in summ.groupby("algorithm", sort=False):
        grp = grp.sort_values(x)
        means = grp["mean"].to_numpy(float)
        if len(means) < 2:
            complete = False
            continue
        mine = paper[paper["algorithm"] == alg]
        groups = [mine[mine[x] == v].groupby("seed")[metric].mean().to_numpy(float)
                  for v in grp[x]]
        rho, low, high, method = spearman_interval(groups, list(grp[x]), **bootstrap)
        rows.append({"figure": figure, "algorithm": algorithm_label(alg), "x": x,
                     "grid": ", ".join(f"{v:g}" for v in grp[x]),
                     "unit": unit, "means": ", ".join(f"{m / scale:.4g}" for m in means),
                     "first": means[0] / scale, "last": means[-1] / scale,
                     "spearman": rho, "ci_low": low, "ci_high": high, "method": method,
                     "down_steps": int((np.diff(means) < 0).sum()),
                     "up_steps": int((np.diff(means) > 0).sum()),
                     "n_seeds": int(min(len(g) for g in groups)),
                     "outcome": verdict(low, high, direction=sign)})
    order = {algorithm_label(a): i for i, a in enumerate(PAPER_ALGORITHMS)}
    return sorted(rows, key=lambda r: order[r["algorithm"]]), complete


def _trend_claim(number: int, statement: str, rule: str,
                 specs: list[tuple[str, pd.DataFrame | None, str, str]], sign: int,
                 **bootstrap) -> ClaimResult:
    rows, complete, missing = [], True, []
    for figure, runs, x, metric in specs:
        if not _usable(runs) or metric not in runs.columns:
            complete = False
            missing.append(figure)
            continue
        r, c = _trend_rows(runs, figure, x, metric, sign, **bootstrap)
        rows += r
        complete &= c
    numbers = pd.DataFrame(rows, columns=["figure", "algorithm", "x", "grid", "unit", "means",
                                          "first", "last", "spearman", "ci_low", "ci_high",
                                          "method", "down_steps", "up_steps", "n_seeds",
                                          "outcome"])
    outcome = combine(list(numbers["outcome"]), complete)
    bits = []
    for figure, grp in numbers.groupby("figure", sort=False):
        rho = ", ".join(f"{r.algorithm} {r.spearman:+.2f} [{r.ci_low:+.2f}, {r.ci_high:+.2f}]"
                        for r in grp.itertuples())
        text = f"{figure}: Spearman {rho}"
        for label, want in (("fails", FAILS), ("not resolved", UNRESOLVED)):
            bad = grp[grp["outcome"] == want]
            if len(bad):
                text += f" -> {label} for {', '.join(bad['algorithm'])}"
        bits.append(text)
    expl = "; ".join(bits) if bits else "no data"
    if missing:
        expl += f" (missing: {', '.join(missing)})"
    elif not complete:
        expl += " (an algorithm is missing or has a single grid point)"
    return ClaimResult(number, statement, rule, outcome, expl, numbers, _min_seeds(numbers))


_TREND_RULE = ("Spearman's rank correlation between the grid value and every run's {metric} "
               "(seeds pooled, ties averaged), with a 95% BCa interval from a bootstrap that "
               "resamples seeds within each grid point. For each paper algorithm the trend "
               "holds if the interval lies wholly {side} 0, fails if it lies wholly {other} 0, is "
               "unresolved otherwise; the seed means and the number of decreasing steps between "
               "neighbouring grid points are reported, not required. ")


def claim_3(antenna_runs: pd.DataFrame | None, power_runs: pd.DataFrame | None,
            **bootstrap) -> ClaimResult:
    """SDC grows with M (fig_antenna) and with P_max (fig_power) for every algorithm."""
    return _trend_claim(
        3, "SDC grows with M and with P_max for every algorithm.",
        _TREND_RULE.format(metric="SDC", side="above", other="below")
        + "Holds iff it does for every algorithm in both figures (M in fig_antenna, P_max in "
          "fig_power).",
        [("fig_antenna", antenna_runs, "M", "sdc"), ("fig_power", power_runs, "P_max", "sdc")],
        sign=+1, **bootstrap)


def claim_4(energy_runs: pd.DataFrame | None, **bootstrap) -> ClaimResult:
    """Energy efficiency falls as P_max grows (fig_energy; the fig_power runs are the same)."""
    return _trend_claim(
        4, "Energy efficiency falls as P_max grows.",
        _TREND_RULE.format(metric="energy efficiency", side="below", other="above")
        + "Holds iff it does for every algorithm.",
        [("fig_energy", energy_runs, "P_max", "energy_efficiency")], sign=-1, **bootstrap)


# -- claim 5 --------------------------------------------------------------------------------

def claim_5(jain_runs: pd.DataFrame | None, **bootstrap) -> ClaimResult:
    """RLA and ALO keep a high Jain index across K (fig_jain)."""
    statement = "RLA and ALO keep a high Jain index across K."
    rule = (f"At every K of fig_jain and for RLA and ALO, the 95% interval of the seed-mean "
            f"Jain index against {JAIN_HIGH} ('high': ours, the paper gives no number): holds "
            f"if the interval lies at or above it, fails if it lies below, else unresolved. "
            f"Holds iff it does at every K for both. Whether they are also above the benchmarks "
            f"is claim 2's fairness part; the table shows it (`above_benchmarks`, on means) but "
            f"the verdict does not use it. A policy that serves a fixed few GNs has Jain <= "
            f"served / K, so the index falls with K unless coverage grows with it.")
    cols = ["K", *[algorithm_label(a) for a in PAPER_ALGORITHMS],
            *[f"{algorithm_label(a)} CI" for a in PROPOSALS], "min_proposed", "max_benchmark",
            "above_benchmarks", "n_seeds", "outcome"]
    if not _usable(jain_runs) or "jain" not in jain_runs.columns:
        return ClaimResult(5, statement, rule, None, "fig_jain missing", pd.DataFrame(columns=cols))
    summ = seed_summary(jain_runs[jain_runs["algorithm"].isin(PAPER_ALGORITHMS)],
                        ["K", "algorithm"], "jain", **bootstrap)
    rows, complete = [], True
    for k, grp in summ.groupby("K", sort=True):
        g = grp.set_index("algorithm")
        if not set(PROPOSALS) <= set(g.index):
            complete = False
            continue
        bench = [g.at[a, "mean"] for a in BENCHMARKS if a in g.index]
        complete &= len(bench) == len(BENCHMARKS)
        low = min(g.at[a, "mean"] for a in PROPOSALS)
        outcomes = [verdict(g.at[a, "ci_low"], g.at[a, "ci_high"], threshold=JAIN_HIGH,
                            inclusive=True) for a in PROPOSALS]
        rows.append({"K": k, **{algorithm_label(a): g.at[a, "mean"] if a in g.index else np.nan
                                for a in PAPER_ALGORITHMS},
                     **{f"{algorithm_label(a)} CI": f"[{g.at[a, 'ci_low']:.3f}, "
                                                    f"{g.at[a, 'ci_high']:.3f}]"
                        for a in PROPOSALS},
                     "min_proposed": low, "max_benchmark": max(bench) if bench else np.nan,
                     "above_benchmarks": bool(not bench or low >= max(bench)),
                     "n_seeds": int(min(g.at[a, "n_seeds"] for a in PROPOSALS)),
                     "outcome": combine(outcomes)})
    numbers = pd.DataFrame(rows, columns=cols)
    outcome = combine(list(numbers["outcome"]), complete)
    if numbers.empty:
        expl = "no K with both RLA and ALO"
    else:
        expl = (f"min over K of min(RLA, ALO) mean Jain = {numbers['min_proposed'].min():.3f} "
                f"(threshold {JAIN_HIGH}); {len(numbers)} K values: {_tally(numbers['outcome'])}")
        for label, want in (("fails", FAILS), ("not resolved", UNRESOLVED)):
            bad = numbers[numbers["outcome"] == want]
            if len(bad):
                expl += f"; {label} at K = " + ", ".join(f"{k:g}" for k in bad["K"])
    if not complete:
        expl += " (an algorithm is missing at some K)"
    return ClaimResult(5, statement, rule, outcome, expl, numbers, _min_seeds(numbers))


def evaluate_claims(tables: Mapping[str, pd.DataFrame | None], **bootstrap) -> list[ClaimResult]:
    """All five claims from the results tables (keys: ``fig_training``, ``fig_training_history``,
    ``fig_antenna``, ``fig_power``, ``fig_energy``, ``fig_jain``; missing keys or ``None`` are
    missing data). ``fig_energy`` falls back to ``fig_power`` (same runs). ``bootstrap``:
    ``n_resamples``, ``confidence``, ``random_state`` of every interval."""
    get = tables.get
    energy = get("fig_energy") if _usable(get("fig_energy")) else get("fig_power")
    sweeps = {k: get(k) for k in ("fig_training", "fig_antenna", "fig_power", "fig_energy",
                                  "fig_jain")}
    return [claim_1(get("fig_training_history"), get("fig_training"), **bootstrap),
            claim_2(sweeps, **bootstrap),
            claim_3(get("fig_antenna"), get("fig_power"), **bootstrap),
            claim_4(energy, **bootstrap),
            claim_5(get("fig_jain"), **bootstrap)]

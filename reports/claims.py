"""The paper's claims (docs/model.md, section 12), each evaluated from the results tables.

Each ``claim_N`` is a pure function of the (already preset-filtered) runs tables and returns a
:class:`ClaimResult`: ``holds`` is ``True``/``False``, or ``None`` where the data cannot decide
(a figure or an algorithm missing, a single grid point); ``numbers`` is the table that decides
it; ``rule`` states the exact test. All comparisons are on seed means (``aggregate.
seed_summary``); where a table also reports whether the 95% bootstrap intervals separate, that
is information, not part of the verdict.

Verdict of a claim with several parts: ``False`` as soon as one evaluated part fails (a failure
is decisive even if other data are missing), else ``None`` if some part could not be evaluated,
else ``True``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import pandas as pd

from uavdc.algorithms import BENCHMARKS, PAPER_ALGORITHMS, PROPOSALS, algorithm_label

from .aggregate import final_window, seed_summary, si_scale

__all__ = ["ClaimResult", "REWARD_CLOSE_TOL", "FINAL_FRACTION", "JAIN_HIGH", "claim_1",
           "claim_2", "claim_3", "claim_4", "claim_5", "evaluate_claims"]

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
    """the claim as docs/model.md, section 12, words it"""
    rule: str
    """the exact test applied to the data"""
    holds: bool | None
    """True / False, or None where the data cannot decide"""
    explanation: str
    """one line: why it holds, fails or cannot be decided, with the deciding numbers"""
    numbers: pd.DataFrame = field(default_factory=pd.DataFrame)
    """the table the verdict is read from"""

    @property
    def verdict(self) -> str:
        return {True: "holds", False: "does not hold", None: "not evaluated"}[self.holds]


def _verdict(parts_ok: list[bool], complete: bool) -> bool | None:
    if any(not ok for ok in parts_ok):
        return False
    if not complete or not parts_ok:
        return None
    return True


def _fmt(x: float, unit: str = "") -> str:
    """4 significant digits; with a ``unit`` (``"bit"``) the value is SI-scaled (Gbit)."""
    if x is None or not np.isfinite(x):
        return "nan"
    if not unit:
        return f"{x:.4g}"
    scale, scaled = si_scale([x], unit)
    return f"{x / scale:.4g} {scaled}"


def _usable(df: pd.DataFrame | None) -> bool:
    return df is not None and not df.empty


def _spearman(x: pd.Series, y: pd.Series) -> float:
    if len(x) < 2:
        return float("nan")
    return float(pd.Series(np.asarray(x, float)).corr(pd.Series(np.asarray(y, float)),
                                                       method="spearman"))


# -- claim 1 --------------------------------------------------------------------------------

_SUMMARY_COLS = ("mean", "ci_low", "ci_high", "n_seeds")


def _prefixed(summary: pd.DataFrame, name: str) -> pd.DataFrame:
    """``algorithm, <name>_mean, <name>_ci_low, <name>_ci_high, <name>_n_seeds``."""
    cols = ["algorithm", *[f"{name}_{c}" for c in _SUMMARY_COLS]]
    if summary.empty:
        return pd.DataFrame(columns=cols)
    out = summary[["algorithm", *_SUMMARY_COLS]]
    return out.set_axis(cols, axis=1)

def claim_1(history: pd.DataFrame | None, training_runs: pd.DataFrame | None) -> ClaimResult:
    """RLA reaches the highest reward and SDC; ALO's reward is close to RLA's, its SDC lower.

    ``history``: the training history (``algorithm, seed, episode, reward``); ``training_runs``:
    the ``fig_training`` runs table (``algorithm, seed, sdc``: greedy evaluation after
    training).
    """
    statement = ("RLA reaches the highest reward and SDC; ALO's reward is close to RLA's, "
                 "its SDC lower.")
    rule = (f"Reward = mean over seeds of the training reward averaged over the last "
            f"{FINAL_FRACTION:.0%} of episodes; SDC = mean over seeds of the evaluation SDC "
            f"(fig_training). Holds iff (a) RLA's reward >= every other paper algorithm's, "
            f"(b) RLA's SDC >= every other paper algorithm's, (c) |ALO - RLA| reward <= "
            f"{REWARD_CLOSE_TOL:.0%} of |RLA reward|, (d) ALO's SDC < RLA's.")
    missing = []
    reward = (final_window(history[history["algorithm"].isin(PAPER_ALGORITHMS)], "reward",
                           FINAL_FRACTION) if _usable(history) else pd.DataFrame())
    sdc = (seed_summary(training_runs[training_runs["algorithm"].isin(PAPER_ALGORITHMS)],
                        ["algorithm"], "sdc") if _usable(training_runs) else pd.DataFrame())
    if reward.empty:
        missing.append("training history")
    if sdc.empty:
        missing.append("fig_training evaluation runs")
    numbers = pd.merge(_prefixed(reward, "reward"), _prefixed(sdc, "sdc"), on="algorithm",
                       how="outer")
    order = {a: i for i, a in enumerate(PAPER_ALGORITHMS)}
    numbers = numbers.sort_values("algorithm", key=lambda s: s.map(order)).reset_index(drop=True)
    num = numbers.set_index("algorithm")

    def get(alg: str, col: str) -> float:
        if alg not in num.index or pd.isna(num.at[alg, col]):
            return np.nan
        return float(num.at[alg, col])

    parts, notes, complete = [], [], not missing
    for col, what, unit in (("reward_mean", "reward", ""), ("sdc_mean", "SDC", "bit")):
        rla = get("rla", col)
        others = {a: get(a, col) for a in PAPER_ALGORITHMS if a != "rla"}
        others = {a: v for a, v in others.items() if np.isfinite(v)}
        if not np.isfinite(rla) or len(others) < len(PAPER_ALGORITHMS) - 1:
            complete = False
        if np.isfinite(rla) and others:
            best = max(others, key=others.get)
            ok = rla >= others[best]
            parts.append(ok)
            notes.append(f"RLA {what} {_fmt(rla, unit)} {'>=' if ok else '<'} best other "
                         f"({algorithm_label(best)}) {_fmt(others[best], unit)}")
    rla_r, alo_r = get("rla", "reward_mean"), get("alo", "reward_mean")
    if np.isfinite(rla_r) and np.isfinite(alo_r):
        gap = abs(alo_r - rla_r) / abs(rla_r) if rla_r != 0 else np.inf
        ok = gap <= REWARD_CLOSE_TOL
        parts.append(ok)
        notes.append(f"ALO reward {gap:.1%} away from RLA's ({'<=' if ok else '>'} "
                     f"{REWARD_CLOSE_TOL:.0%})")
    else:
        complete = False
    rla_s, alo_s = get("rla", "sdc_mean"), get("alo", "sdc_mean")
    if np.isfinite(rla_s) and np.isfinite(alo_s):
        ok = alo_s < rla_s
        parts.append(ok)
        notes.append(f"ALO SDC {_fmt(alo_s, 'bit')} {'<' if ok else '>='} RLA SDC "
                     f"{_fmt(rla_s, 'bit')}")
    else:
        complete = False
    holds = _verdict(parts, complete)
    expl = "; ".join(notes) if notes else "no data"
    if missing:
        expl += f" (missing: {', '.join(missing)})"
    numbers["algorithm"] = numbers["algorithm"].map(algorithm_label)
    return ClaimResult(1, statement, rule, holds, expl, numbers)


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


def claim_2(tables: Mapping[str, pd.DataFrame | None]) -> ClaimResult:
    """RLA and ALO beat DDQN-ALO and FBS in SDC, energy efficiency and fairness.

    ``tables``: figure name -> runs table; every grid point of every table is compared (runs
    that several figures share count once).
    """
    statement = ("RLA and ALO both beat DDQN-ALO and FBS in SDC, energy efficiency and "
                 "fairness (Jain).")
    rule = ("At every grid point (M, P_max, K) of every sweep table and for each metric (SDC, "
            "EE, Jain): min(RLA, ALO) seed mean > max(DDQN-ALO, FBS) seed mean. Holds iff every "
            "such comparison with all four algorithms present holds. 'separated': the lower "
            "95% CI bound of both proposals also exceeds the upper bound of both benchmarks.")
    runs = _combine_runs(tables)
    cols = ["preset", "M", "P_max", "K", "metric",
            *[algorithm_label(a) for a in PAPER_ALGORITHMS], "margin", "holds", "separated",
            *[f"{algorithm_label(a)} beats both" for a in PROPOSALS]]
    if runs.empty:
        return ClaimResult(2, statement, rule, None, "no sweep tables", pd.DataFrame(columns=cols))
    point = [c for c in ("preset", "M", "P_max", "K") if c in runs.columns]
    rows, complete = [], True
    for metric in ("sdc", "energy_efficiency", "jain"):
        if metric not in runs.columns:
            complete = False
            continue
        summ = seed_summary(runs[runs["algorithm"].isin(PAPER_ALGORITHMS)], [*point, "algorithm"],
                            metric)
        for key, grp in summ.groupby(point, sort=True):
            g = grp.set_index("algorithm")
            if not set(PAPER_ALGORITHMS) <= set(g.index):
                complete = False
                continue
            win = min(g.at[a, "mean"] for a in PROPOSALS)
            lose = max(g.at[a, "mean"] for a in BENCHMARKS)
            sep = (min(g.at[a, "ci_low"] for a in PROPOSALS)
                   > max(g.at[a, "ci_high"] for a in BENCHMARKS))
            key = dict(zip(point, key if isinstance(key, tuple) else (key,)))
            rows.append({"preset": key.get("preset", ""),
                         **{c: key.get(c, np.nan) for c in ("M", "P_max", "K")}, "metric": metric,
                         **{algorithm_label(a): g.at[a, "mean"] for a in PAPER_ALGORITHMS},
                         "margin": (win - lose) / abs(lose) if lose else np.inf,
                         "holds": bool(win > lose), "separated": bool(sep),
                         **{f"{algorithm_label(a)} beats both": bool(g.at[a, "mean"] > lose)
                            for a in PROPOSALS}})
    numbers = pd.DataFrame(rows, columns=cols)
    holds = _verdict(list(numbers["holds"]), complete)
    n_ok, n = int(numbers["holds"].sum()), len(numbers)
    if n == 0:
        expl = "no grid point with all four algorithms"
    else:
        n_sep = int(numbers["separated"].sum())
        expl = f"{n_ok} of {n} comparisons hold ({n_sep} with separated CIs)"
        bad = numbers[~numbers["holds"]]
        if len(bad):
            by_metric = bad.groupby("metric").size()
            expl += "; fails on " + ", ".join(f"{m} at {k} point(s)" for m, k in by_metric.items())
            worst = bad.loc[bad["margin"].idxmin()]
            expl += (f"; worst: {worst['metric']} at M={worst['M']}, P_max={worst['P_max']}, "
                     f"K={worst['K']} (margin {worst['margin']:+.1%})")
        # each proposal on its own: at how many points it beats both benchmarks, per metric
        for a in PROPOSALS:
            col = f"{algorithm_label(a)} beats both"
            per = numbers.groupby("metric", sort=False)[col].agg(["sum", "size"])
            expl += (f"; {algorithm_label(a)} alone beats both at "
                     + ", ".join(f"{int(r['sum'])}/{int(r['size'])} ({m})" for m, r in per.iterrows()))
    if not complete:
        expl += " (some grid points lack one of the four algorithms)"
    return ClaimResult(2, statement, rule, holds, expl, numbers)


# -- claims 3 and 4: trends along a grid ----------------------------------------------------

_UNITS = {"sdc": "bit", "energy_efficiency": "bit/J"}
"""metric -> its unit before SI scaling"""


def _trend_rows(runs: pd.DataFrame, figure: str, x: str, metric: str) -> tuple[list[dict], bool]:
    summ = seed_summary(runs[runs["algorithm"].isin(PAPER_ALGORITHMS)], ["algorithm", x], metric)
    rows, complete = [], set(PAPER_ALGORITHMS) <= set(summ["algorithm"])
    # one SI unit per figure and metric (Gbit, Gbit/J), so the means read as the figure does
    scale, unit = si_scale(summ["mean"], _UNITS[metric]) if metric in _UNITS else (1.0, "-")
    for alg, grp in summ.groupby("algorithm", sort=False):
        grp = grp.sort_values(x)
        means = grp["mean"].to_numpy(float)
        if len(means) < 2:
            complete = False
            continue
        rows.append({"figure": figure, "algorithm": algorithm_label(alg), "x": x,
                     "grid": ", ".join(f"{v:g}" for v in grp[x]),
                     "unit": unit, "means": ", ".join(f"{m / scale:.4g}" for m in means),
                     "first": means[0] / scale, "last": means[-1] / scale,
                     "spearman": _spearman(grp[x], grp["mean"]),
                     "down_steps": int((np.diff(means) < 0).sum()),
                     "up_steps": int((np.diff(means) > 0).sum())})
    order = {algorithm_label(a): i for i, a in enumerate(PAPER_ALGORITHMS)}
    return sorted(rows, key=lambda r: order[r["algorithm"]]), complete


def _trend_claim(number: int, statement: str, rule: str,
                 specs: list[tuple[str, pd.DataFrame | None, str, str]], sign: int) -> ClaimResult:
    rows, complete, missing = [], True, []
    for figure, runs, x, metric in specs:
        if not _usable(runs) or metric not in runs.columns:
            complete = False
            missing.append(figure)
            continue
        r, c = _trend_rows(runs, figure, x, metric)
        rows += r
        complete &= c
    numbers = pd.DataFrame(rows, columns=["figure", "algorithm", "x", "grid", "unit", "means",
                                          "first", "last", "spearman", "down_steps", "up_steps"])
    numbers["holds"] = (sign * numbers["spearman"] > 0).astype(bool)
    holds = _verdict(list(numbers["holds"]), complete)
    bits = []
    for figure, grp in numbers.groupby("figure", sort=False):
        bad = grp[~grp["holds"]]
        rho = ", ".join(f"{a} {s:+.2f}" for a, s in zip(grp["algorithm"], grp["spearman"]))
        bits.append(f"{figure}: Spearman {rho}" + (f" -> fails for {', '.join(bad['algorithm'])}"
                                                    if len(bad) else ""))
    expl = "; ".join(bits) if bits else "no data"
    if missing:
        expl += f" (missing: {', '.join(missing)})"
    elif not complete:
        expl += " (an algorithm is missing or has a single grid point)"
    return ClaimResult(number, statement, rule, holds, expl, numbers)


def claim_3(antenna_runs: pd.DataFrame | None, power_runs: pd.DataFrame | None) -> ClaimResult:
    """SDC grows with M (fig_antenna) and with P_max (fig_power) for every algorithm."""
    return _trend_claim(
        3, "SDC grows with M and with P_max for every algorithm.",
        "For each paper algorithm, the Spearman rank correlation between the grid value (M in "
        "fig_antenna, P_max in fig_power) and the seed-mean SDC is > 0 (an increasing trend; "
        "the number of decreasing steps between neighbouring grid points is reported, not "
        "required to be 0). Holds iff it does for every algorithm in both figures.",
        [("fig_antenna", antenna_runs, "M", "sdc"), ("fig_power", power_runs, "P_max", "sdc")],
        sign=+1)


def claim_4(energy_runs: pd.DataFrame | None) -> ClaimResult:
    """Energy efficiency falls as P_max grows (fig_energy; the fig_power runs are the same)."""
    return _trend_claim(
        4, "Energy efficiency falls as P_max grows.",
        "For each paper algorithm, the Spearman rank correlation between P_max and the "
        "seed-mean energy efficiency is < 0. Holds iff it is for every algorithm.",
        [("fig_energy", energy_runs, "P_max", "energy_efficiency")], sign=-1)


# -- claim 5 --------------------------------------------------------------------------------

def claim_5(jain_runs: pd.DataFrame | None) -> ClaimResult:
    """RLA and ALO keep a high Jain index across K (fig_jain)."""
    statement = "RLA and ALO keep a high Jain index across K."
    rule = (f"At every K of fig_jain, the seed-mean Jain index of RLA and of ALO is >= "
            f"{JAIN_HIGH} ('high': ours, the paper gives no number). Holds iff it is at every K. "
            f"Whether they are also above the benchmarks is claim 2's fairness part; the table "
            f"shows it (`above_benchmarks`) but the verdict does not use it. A policy that "
            f"serves a fixed few GNs has Jain <= served / K, so the index falls with K unless "
            f"coverage grows with it.")
    cols = ["K", *[algorithm_label(a) for a in PAPER_ALGORITHMS], "min_proposed",
            "max_benchmark", "above_benchmarks", "holds"]
    if not _usable(jain_runs) or "jain" not in jain_runs.columns:
        return ClaimResult(5, statement, rule, None, "fig_jain missing", pd.DataFrame(columns=cols))
    summ = seed_summary(jain_runs[jain_runs["algorithm"].isin(PAPER_ALGORITHMS)],
                        ["K", "algorithm"], "jain")
    rows, complete = [], True
    for k, grp in summ.groupby("K", sort=True):
        g = grp.set_index("algorithm")["mean"]
        if not set(PROPOSALS) <= set(g.index):
            complete = False
            continue
        bench = [g[a] for a in BENCHMARKS if a in g.index]
        complete &= len(bench) == len(BENCHMARKS)
        low = min(g[a] for a in PROPOSALS)
        top = max(bench) if bench else np.nan
        rows.append({"K": k, **{algorithm_label(a): g.get(a, np.nan) for a in PAPER_ALGORITHMS},
                     "min_proposed": low, "max_benchmark": top,
                     "above_benchmarks": bool(not bench or low >= top),
                     "holds": bool(low >= JAIN_HIGH)})
    numbers = pd.DataFrame(rows, columns=cols)
    holds = _verdict(list(numbers["holds"]), complete)
    if numbers.empty:
        expl = "no K with both RLA and ALO"
    else:
        expl = (f"min over K of min(RLA, ALO) Jain = {numbers['min_proposed'].min():.3f} "
                f"(threshold {JAIN_HIGH}); holds at {int(numbers['holds'].sum())} of "
                f"{len(numbers)} K values")
        bad = numbers[~numbers["holds"]]
        if len(bad):
            expl += "; fails at K = " + ", ".join(f"{k:g}" for k in bad["K"])
    if not complete:
        expl += " (an algorithm is missing at some K)"
    return ClaimResult(5, statement, rule, holds, expl, numbers)


def evaluate_claims(tables: Mapping[str, pd.DataFrame | None]) -> list[ClaimResult]:
    """All five claims from the results tables (keys: ``fig_training``, ``fig_training_history``,
    ``fig_antenna``, ``fig_power``, ``fig_energy``, ``fig_jain``; missing keys or ``None`` are
    missing data). ``fig_energy`` falls back to ``fig_power`` (same runs)."""
    get = tables.get
    energy = get("fig_energy") if _usable(get("fig_energy")) else get("fig_power")
    sweeps = {k: get(k) for k in ("fig_training", "fig_antenna", "fig_power", "fig_energy",
                                  "fig_jain")}
    return [claim_1(get("fig_training_history"), get("fig_training")),
            claim_2(sweeps),
            claim_3(get("fig_antenna"), get("fig_power")),
            claim_4(energy),
            claim_5(get("fig_jain"))]

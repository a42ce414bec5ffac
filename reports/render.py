"""REPORT.md from the report's numbers: the tables here, the sentences in ``reports/templates``.

Pure functions: the other modules' tables in, markdown tables and the templates' context out;
nothing here reads the results, draws, bootstraps or decides a verdict. The per-point tables
too long for the page are written as CSV beside it (:func:`write_tables`) and linked.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd

from uavdc.algorithms import (
    ALGORITHM_ORDER,
    PAPER_ALGORITHMS,
    PROPOSALS,
    algorithm_label,
    get_algorithm,
    order_algorithms,
)

from . import drift, stats
from .aggregate import METRICS, si_scale
from .claims import FINAL_FRACTION, JAIN_HIGH, REWARD_CLOSE_TOL, UNITS, ClaimResult
from .load import EXTRA_TABLES, RUN_TABLES, Inputs, TuningStudy, default_readings
from .objective import LEARNERS, METRIC_NAMES, ObjectiveResult, point_labels
from .sections import Section

__all__ = ["md_table", "frame_table", "claim_table", "claim_facts", "verdict_text", "verdict_grid",
           "objective_view", "objective_csv", "configuration_view", "tuning_table", "write_tables",
           "sweep_csv", "inner_loop_csv", "page_context", "render_report", "FINDINGS", "NOT_RECORDED"]

FINDINGS = "findings.md"
"""hand-written analysis beside REPORT.md (``<out>/findings.md``), included verbatim: why a
claim fails, with the evidence; the generated parts never interpret, this file does"""
TABLES_DIR = "tables"
"""``<out>/tables/``: the per-point tables the page links to, as CSV"""
SYMBOLS = {stats.HOLDS: "▲", stats.FAILS: "▼", stats.UNRESOLVED: "·"}
"""a comparison's outcome in the verdict grids: above, below, unresolved (followed by the
seeds it needs); a missing interval is ``–``"""

_ENV = jinja2.Environment(loader=jinja2.PackageLoader("reports", "templates"),
                          undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True,
                          keep_trailing_newline=True, autoescape=False)


# -- numbers and tables ---------------------------------------------------------------------

def num(v, digits: int = 4) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "–" if not np.isfinite(v) else f"{v:.{digits}g}"
    return str(v)


def md_table(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    out = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(num(c) if not isinstance(c, str) else c for c in r) + " |"
            for r in rows]
    return "\n".join(out)


def frame_table(df: pd.DataFrame) -> str:
    return md_table(list(df.columns), [list(r) for r in df.itertuples(index=False)])


def cell(row: pd.Series, scale: float) -> str:
    """``mean [low, high] (n=N)`` of a seed-summary row, divided by ``scale``."""
    mean = num(row["mean"] / scale)
    if not np.isfinite(row["ci_low"]):
        return f"{mean} (n={int(row['n_seeds'])}, no CI)"
    return (f"{mean} [{num(row['ci_low'] / scale)}, {num(row['ci_high'] / scale)}] "
            f"(n={int(row['n_seeds'])})")


def cells_table(corner: str, rows: Iterable[tuple[str, pd.DataFrame, float]], column: str,
                order: Sequence[str], labels: Sequence[str] | None = None) -> str:
    """One row per ``(label, summary, scale)`` of ``rows``, one column per value of ``column``
    in ``order`` (headed ``labels``, default the values): the :func:`cell` of the summary's row
    with that value, ``–`` where it has none."""
    body = []
    for label, summary, scale in rows:
        by = {v: r for v, (_, r) in zip(summary[column], summary.iterrows())}
        body.append([label, *[cell(by[v], scale) if v in by else "–" for v in order]])
    return md_table([corner, *(order if labels is None else labels)], body)


def metrics_table(summary: pd.DataFrame, column: str, order: Sequence[str]) -> str:
    """Rows: SDC, EE, Jain (SI-scaled units); columns: the values of ``column`` in ``order``
    (algorithms labelled). ``summary``: :func:`reports.aggregate.metrics_summary`."""
    rows = []
    for metric in METRICS:
        s = summary[summary["metric"] == metric]
        scale, scaled = _si(s["mean"], UNITS.get(metric, ""))
        rows.append((f"{metric} [{scaled}]", s, scale))
    return cells_table("metric", rows, column, order,
                       [algorithm_label(a) for a in order] if column == "algorithm" else None)


def _si(values, unit: str) -> tuple[float, str]:
    """:func:`reports.aggregate.si_scale` for a unit, ``(1, "-")`` for a dimensionless metric."""
    return si_scale(values, unit) if unit else (1.0, "-")


def _seeds(n) -> str:
    """Seeds needed, as a cell: the number, or ``>MAX`` where none up to the maximum does."""
    return str(int(n)) if np.isfinite(n) else f">{stats.MAX_SEEDS}"


def _interval(estimate: float, low: float, high: float, scale: float = 1.0, sign: str = "") -> str:
    if not np.isfinite(low):
        return f"{estimate / scale:{sign}.4g}"
    return f"{estimate / scale:{sign}.4g} [{low / scale:{sign}.4g}, {high / scale:{sign}.4g}]"


# -- figure sections: what each kind's caption and tables print ------------------------------

def _band(summary: pd.DataFrame) -> dict:
    """How many groups of a seed summary fell back to the percentile interval, of how many."""
    methods = summary["ci_method"]
    return {"percentile": int((methods == "percentile").sum()),
            "groups": int((methods != "none").sum())}


def _sweep_view(d: dict) -> dict:
    return {"band": _band(d["summary"]), "unit": _si(d["summary"]["mean"], d["unit"])[1]}


def sweep_csv(section: Section) -> pd.DataFrame:
    """A sweep figure's numbers as the CSV beside the report holds them: per algorithm and grid
    value the seed mean, its interval (in the figure's SI unit) and the seeds."""
    d = section.data
    s = d["summary"]
    scale, unit = _si(s["mean"], d["unit"])
    out = pd.DataFrame({"algorithm": s["algorithm"].map(algorithm_label), d["x"]: s[d["x"]],
                        "metric": s["metric"], "unit": unit, "mean": s["mean"] / scale,
                        "ci_low": s["ci_low"] / scale, "ci_high": s["ci_high"] / scale,
                        "ci_method": s["ci_method"], "n_seeds": s["n_seeds"]})
    order = {a: i for i, a in enumerate(order_algorithms(s["algorithm"]))}
    return out.iloc[np.lexsort((s[d["x"]].to_numpy(), s["algorithm"].map(order).to_numpy()))]


def _evaluation(d: dict) -> str | None:
    """The table of the evaluation runs under a figure (none without them)."""
    ev = d["evaluation"]
    return None if ev is None else metrics_table(ev["summary"], "algorithm", ev["order"])


def _training_view(d: dict) -> dict:
    tail = d["final"]
    scale, unit = _si(tail["mean"], d["unit"])
    algs = order_algorithms(tail["algorithm"])
    return {"band": _band(d["curve"]), "unit": unit,
            "final_window": int(tail["window"].max()) if len(tail) else 0,
            "table": cells_table("final window", [("–", tail, scale)], "algorithm", algs,
                                 [algorithm_label(a) for a in algs]),
            "evaluation": _evaluation(d)}


def _trajectory_view(d: dict) -> dict:
    run = None
    if d["run"] is not None:
        sdc_scale, sdc_unit = si_scale([d["run"]["sdc"]], "bit")
        run = {"sdc": f"{num(d['run']['sdc'] / sdc_scale)} {sdc_unit}", "jain": num(d["run"]["jain"], 3)}
    return {"label": algorithm_label(d["algorithm"]), "run": run, "evaluation": _evaluation(d)}


def _inner_loop_view(d: dict) -> dict:
    """The summary rows of both comparisons: mean SDC, the largest relative difference of a
    seed, mean seconds and their median ratio (every seed: :func:`inner_loop_csv`)."""
    paired = d["paired"]
    scale, unit = si_scale(np.concatenate([paired["sdc_mmse"].to_numpy(),
                                           paired["sdc_sca"].to_numpy()]), "bit")
    rows = [[what, num(total["sdc_mmse"] / scale), num(total["sdc_sca"] / scale),
             f"max abs {total['max_abs_rel']:.2e}", num(total["seconds_mmse"], 3),
             num(total["seconds_sca"], 3), f"{total['median_ratio']:.3g} (median)"]
            for what, total in (("each trained with its own", d["paired_all"]),
                                ("one policy (MMSE), both", d["swap_all"])) if total is not None]
    return {"unit": unit, "swap": d["swap"] is not None,
            "table": md_table(["inner loops", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                               "s, MMSE", "s, SCA", "SCA / MMSE time"], rows)}


def inner_loop_csv(section: Section) -> pd.DataFrame:
    """The inner-loop section's per-seed rows as the CSV beside the report holds them: SDC in
    Gbit, the relative difference and the seconds, for both comparisons (``kind``: ``trained``,
    each trained with its own inner loop, training seconds; ``swap``, one policy evaluated with
    both, evaluation seconds)."""
    d = section.data
    parts = [d["paired"].assign(kind="trained")]
    if d["swap"] is not None:
        parts.append(d["swap"].assign(kind="swap"))
    out = pd.concat(parts, ignore_index=True)
    out[["sdc_mmse", "sdc_sca"]] = out[["sdc_mmse", "sdc_sca"]] / 1e9
    return out.rename(columns={"sdc_mmse": "sdc_mmse_gbit", "sdc_sca": "sdc_sca_gbit"})[
        ["kind", "seed", "sdc_mmse_gbit", "sdc_sca_gbit", "rel", "seconds_mmse", "seconds_sca", "ratio"]]


_SECTION_VIEWS = {"sweep": _sweep_view, "training": _training_view,
                  "trajectory": _trajectory_view, "inner_loop": _inner_loop_view}


def _section_view(section: Section) -> dict:
    view = {"name": section.name, "title": section.title, "kind": section.kind,
            "png": section.png, "missing": section.missing, "data": section.data}
    if section.png:
        view.update(_SECTION_VIEWS[section.kind](section.data))
    return view


# -- diagnostics ----------------------------------------------------------------------------

def _diagnostics_view(diagnostics: dict) -> dict:
    out = {"codebook": None, "alo_beams": None}
    d = diagnostics["codebook"]
    if d:
        by_m = None
        if d["by_m"] is not None:
            scale, unit = d["sdc_scale"]
            by_m = {"unit": unit, "table": cells_table("M", [(str(m), s, scale) for m, s in d["by_m"]],
                                                       "variant", d["order"])}
        out["codebook"] = {**d, "table": metrics_table(d["summary"], "variant", d["order"]), "by_m_table": by_m}
    d = diagnostics["alo_beams"]
    if d:
        own = md_table(["algorithm", "seed", "transmissions", "pick = q[n] beam",
                        "pick = other end's beam", "pick within 1 of q[n] beam"],
                       [[algorithm_label(r.algorithm), str(int(r.seed)), int(r.transmissions),
                         f"{r.pick_is_qn_beam:.1%}", f"{r.pick_is_other_end_beam:.1%}",
                         f"{r.pick_within_1_of_qn:.1%}"] for r in d["own"].itertuples()])
        out["alo_beams"] = {**d, "tables": {algorithm_label(a): metrics_table(s, "variant", d["order"])
                                            for a, s in d["summaries"].items()},
                            "own_table": own}
    return out


# -- the claims -----------------------------------------------------------------------------

def verdict_text(claim: ClaimResult) -> str:
    """``holds``, ``fails``, ``not resolved by N seeds`` or ``not evaluated``."""
    if claim.outcome == stats.UNRESOLVED:
        return f"not resolved by {claim.n_seeds} seeds" if claim.n_seeds else "not resolved"
    return {stats.HOLDS: "holds", stats.FAILS: "fails", None: "not evaluated"}[claim.outcome]


def _outcome(outcome) -> str:
    return outcome if isinstance(outcome, str) else "no interval"


_MISSING_LABELS = {"fig_training_history": "training history",
                   "fig_training": "fig_training evaluation runs"}
"""claim 1's inputs as its result names them when missing"""
_METRIC_WORDS = {"reward": "reward", "sdc": "SDC", "energy_efficiency": "EE", "jain": "Jain"}


def _comparison(r) -> str:
    """``RLA - ALO reward``: a difference row's label."""
    return (f"{algorithm_label(r.algorithm)} - {algorithm_label(r.baseline)} "
            f"{_METRIC_WORDS[r.metric]}")


def _most_seeds(comparisons: pd.DataFrame, where: pd.Series | bool = True) -> float:
    """The most seeds that an unresolved comparison among ``where`` needs (inf: more than
    :data:`reports.stats.MAX_SEEDS`); NaN when none is unresolved."""
    needed = comparisons.loc[where & (comparisons["outcome"] == stats.UNRESOLVED), "seeds_needed"]
    return needed.fillna(np.inf).max() if len(needed) else np.nan


def _claim_1_table(c: ClaimResult) -> pd.DataFrame:
    comp = c.comparisons
    scales = [_si([r.estimate, r.ci_low, r.ci_high], r.unit) for r in comp.itertuples()]
    factor = np.array([f for f, _ in scales], dtype=float)
    return pd.DataFrame({"part": comp["part"], "comparison": [_comparison(r) for r in comp.itertuples()],
                         "unit": [u for _, u in scales],
                         **{k: comp[k] / factor for k in ("estimate", "ci_low", "ci_high")},
                         **{k: comp[k] for k in ("method", "paired", "n_seeds", "outcome", "seeds_needed")}})


def _claim_2_table(c: ClaimResult) -> pd.DataFrame:
    """Claim 2's parts (grid point x metric): the means, the weakest pair and its interval
    relative to the benchmark's mean, the verdict and, where unresolved, the seeds the point's
    unresolved pairs need (the most of them)."""
    t, comp = c.parts, c.comparisons
    needs = [_most_seeds(comp, (comp["M"] == r.M) & (comp["P_max"] == r.P_max) & (comp["K"] == r.K)
                         & (comp["metric"] == r.metric)) if r.outcome == stats.UNRESOLVED else np.nan
             for r in t.itertuples()]
    return pd.DataFrame({
        "preset": t["preset"], "M": t["M"], "P_max": t["P_max"], "K": t["K"],
        "metric": t["metric"], **{algorithm_label(a): t[f"mean_{a}"] for a in PAPER_ALGORITHMS},
        "weakest": [f"{algorithm_label(a)} - {algorithm_label(b)}"
                    for a, b in zip(t["weakest_algorithm"], t["weakest_baseline"])],
        "weakest_ci_low": t["weakest_ci_low"], "weakest_ci_high": t["weakest_ci_high"],
        "n_seeds": t["n_seeds"], "outcome": t["outcome"], "seeds_needed": needs,
        **{f"{algorithm_label(p)} beats both": t[f"{p}_beats_both"] for p in PROPOSALS}})


def _trend_table(c: ClaimResult) -> pd.DataFrame:
    rows = []
    steps = c.parts.set_index(["figure", "algorithm"])
    for r in c.comparisons.itertuples():
        means = c.means[c.means["figure"] == r.figure]
        scale, unit = _si(means["mean"], r.unit)
        mine = means[means["algorithm"] == r.algorithm].sort_values(r.x)
        values = mine["mean"].to_numpy(float)
        s = steps.loc[(r.figure, r.algorithm)]
        rows.append({"figure": r.figure, "algorithm": algorithm_label(r.algorithm), "x": r.x,
                     "grid": ", ".join(f"{v:g}" for v in mine[r.x]), "unit": unit,
                     "means": ", ".join(f"{m / scale:.4g}" for m in values),
                     "first": values[0] / scale, "last": values[-1] / scale,
                     "spearman": r.estimate, "ci_low": r.ci_low, "ci_high": r.ci_high,
                     "method": r.method, "down_steps": int(s["down_steps"]),
                     "up_steps": int(s["up_steps"]), "n_seeds": r.n_seeds, "outcome": r.outcome,
                     "seeds_needed": r.seeds_needed})
    return pd.DataFrame(rows, columns=["figure", "algorithm", "x", "grid", "unit", "means",
                                       "first", "last", "spearman", "ci_low", "ci_high",
                                       "method", "down_steps", "up_steps", "n_seeds", "outcome",
                                       "seeds_needed"])


def _claim_5_table(c: ClaimResult) -> pd.DataFrame:
    t, comp = c.parts, c.comparisons
    needs = [_most_seeds(comp, comp["K"] == k) if o == stats.UNRESOLVED else np.nan
             for k, o in zip(t["K"], t["outcome"])]
    return pd.DataFrame({
        "K": t["K"], **{algorithm_label(a): t[f"mean_{a}"] for a in PAPER_ALGORITHMS},
        **{f"{algorithm_label(a)} CI": [f"[{lo:.3f}, {hi:.3f}]" for lo, hi
                                        in zip(t[f"ci_low_{a}"], t[f"ci_high_{a}"])]
           for a in PROPOSALS},
        "min_proposed": t["min_proposed"], "max_benchmark": t["max_benchmark"],
        "above_benchmarks": t["above_benchmarks"], "n_seeds": t["n_seeds"],
        "outcome": t["outcome"], "seeds_needed": needs})


_CLAIM_TABLES = {1: _claim_1_table, 2: _claim_2_table, 3: _trend_table, 4: _trend_table,
                 5: _claim_5_table}


def claim_table(claim: ClaimResult) -> pd.DataFrame:
    """The table shown under a claim (labels, SI units, seeds needed where unresolved)."""
    return _CLAIM_TABLES[claim.number](claim)


def claim_facts(claim: ClaimResult) -> dict:
    """What the claim's result line prints: claim 1 its comparisons (``deciding``: part, label,
    interval text, outcome, seeds needed), claims 3 and 4 their correlations per figure
    (``figures``), claims 2 and 5 the tallies of their parts; every claim its missing inputs and,
    when unresolved, the seeds its hardest unresolved comparison needs (``seeds_needed``)."""
    c, facts = claim, {"missing": list(claim.missing), "complete": claim.complete, "tally": {}}
    if c.number == 1:
        facts["missing"] = [_MISSING_LABELS.get(m, m) for m in c.missing]
        rows = []
        for r in c.comparisons.itertuples():
            unit = "bit" if r.unit == "bit" else ""
            scale, scaled = si_scale([r.estimate, r.ci_low, r.ci_high], unit) if unit else (1.0, "")
            text = _interval(r.estimate, r.ci_low, r.ci_high, scale) + (f" {scaled}" if scaled else "")
            base = abs(r.baseline_mean)
            if r.test == "within" and base:
                text += (f" = {r.estimate / base:+.1%} [{r.ci_low / base:+.1%}, {r.ci_high / base:+.1%}]"
                         f" of RLA's reward (tolerance {r.threshold:.0%})")
            rows.append({"part": r.part, "what": _comparison(r), "value": text,
                         "outcome": _outcome(r.outcome), "seeds": r.seeds_needed})
        facts["deciding"] = rows
    elif c.number in (3, 4):
        table = _trend_table(c)
        facts["figures"] = {f: [{"what": r.algorithm, "value": f"{r.spearman:+.2f} [{r.ci_low:+.2f}, {r.ci_high:+.2f}]",
                                 "outcome": _outcome(r.outcome), "seeds": r.seeds_needed}
                                for r in g.itertuples()] for f, g in table.groupby("figure", sort=False)}
    else:   # claims 2 and 5: the tally of their parts
        parts = c.parts
        facts["points"] = len(parts)
        facts["tally"] = _tally(parts["outcome"])
    if c.number == 2:
        facts["by_metric"] = {label: parts[parts["outcome"] == want].groupby("metric").size().to_dict()
                              for label, want in (("fails", stats.FAILS), ("not resolved", stats.UNRESOLVED))}
        table = _claim_2_table(c)
        labels = point_labels(table)
        facts["unresolved_points"] = [
            {"where": f"{r.metric} at {labels[(r.M, r.P_max, r.K)]}", "seeds": r.seeds_needed}
            for r in table[table["outcome"] == stats.UNRESOLVED].itertuples()]
        facts["beats_both"] = {algorithm_label(p): {m: (int(g[f"{p}_beats_both"].sum()), len(g))
                                                    for m, g in parts.groupby("metric", sort=False)}
                               for p in PROPOSALS} if len(parts) else {}
    elif c.number == 5:
        facts["min_proposed"] = float(parts["min_proposed"].min()) if len(parts) else np.nan
        facts["at"] = {label: [f"{k:g}" for k in parts.loc[parts["outcome"] == want, "K"]]
                       for label, want in (("fails", stats.FAILS), ("not resolved", stats.UNRESOLVED))}
    most = _most_seeds(c.comparisons) if c.outcome == stats.UNRESOLVED else np.nan
    facts["seeds_needed"] = None if np.isnan(most) else most
    return facts


def _tally(outcomes: pd.Series) -> dict[str, int]:
    counts = outcomes.map(_outcome).value_counts()
    return {k: int(counts[k]) for k in (stats.HOLDS, stats.FAILS, stats.UNRESOLVED, "no interval")
            if k in counts}


def _claim_view(c: ClaimResult) -> dict:
    table = claim_table(c)
    unresolved = table["outcome"] == stats.UNRESOLVED
    if unresolved.any():
        table["seeds_needed"] = [_seeds(n) if u else "" for n, u in zip(table["seeds_needed"], unresolved)]
    else:
        table = table.drop(columns="seeds_needed")       # nothing unresolved: no column for it
    return {"number": c.number, "verdict": verdict_text(c), "outcome": c.outcome,
            "facts": claim_facts(c), "table": table, "rows": len(table)}


# -- learners against the heuristics --------------------------------------------------------

def _grid_cell(row) -> str:
    if row is None or row.n_seeds == 0 or not isinstance(row.outcome, str):
        return "–"
    if row.outcome == stats.UNRESOLVED:
        return f"{SYMBOLS[row.outcome]} {_seeds(row.seeds_needed)}"
    return SYMBOLS[row.outcome]


def verdict_grid(table: pd.DataFrame, metrics: Sequence[str]) -> pd.DataFrame:
    """Rows: learner vs heuristic; columns: grid points (short labels,
    :func:`reports.objective.point_labels`; the default point ``default``); cells: one symbol
    per metric (:data:`SYMBOLS`, in the order of ``metrics``, ``/`` between), an unresolved one
    followed by the seeds it needs."""
    labels = point_labels(table)
    pairs = list(dict.fromkeys(zip(table["learner"], table["heuristic"])))
    by = {((r.M, r.P_max, r.K), r.learner, r.heuristic, r.metric): r for r in table.itertuples()}
    rows = [[f"{algorithm_label(lrn)} vs {algorithm_label(h)}",
             *[" / ".join(_grid_cell(by.get((point, lrn, h, m))) for m in metrics) for point in labels]]
            for lrn, h in pairs]
    columns = ["pair", *[label.split(" (")[0] for label in labels.values()]]
    return pd.DataFrame(rows, columns=columns)


def _pair_order(table: pd.DataFrame) -> pd.DataFrame:
    order = {a: i for i, a in enumerate(dict.fromkeys((*LEARNERS, *ALGORITHM_ORDER)))}
    key = table["learner"].map(lambda a: order.get(a, len(order)))
    return table.assign(_o=key).sort_values(["_o", "heuristic", "M", "P_max", "K", "metric"],
                                            kind="stable").drop(columns="_o")


def objective_view(result: ObjectiveResult | None, inputs: Inputs | None = None,
                   figures: dict[str, str] | None = None, csv: str | None = None) -> dict | None:
    """The learners-against-heuristics section's context: the tables read (cited as ``inputs``
    cites them), the tally per pair and metric (``summary``), the verdict grid, the figures
    (learner -> PNG) and the CSV of every point."""
    if result is None:
        return None
    table = _pair_order(result.table)
    labels = point_labels(table)
    summary = []
    by = {(s.learner, s.heuristic, s.metric): s for s in result.summary.itertuples()}
    for lrn, h in dict.fromkeys(zip(table["learner"], table["heuristic"])):
        row = [algorithm_label(lrn), algorithm_label(h)]
        for m in result.metrics:
            s = by.get((lrn, h, m))
            row.append("–" if s is None else
                       f"{s.wins}/{s.seed_pairs}; {s.above} ▲, {s.below} ▼, {s.unresolved} ·"
                       + (f", {s.no_interval} –" if s.no_interval else ""))
        summary.append(row)
    header = ["learner", "against", *[f"{METRIC_NAMES[m]}: seeds higher; points" for m in result.metrics]]
    return {"used": [inputs.path(n) if inputs else f"{n}.csv" for n in result.used],
            "availability": result.availability, "loose_pairs": result.loose_pairs,
            "metrics": [METRIC_NAMES[m] for m in result.metrics], "empty": table.empty,
            "summary": md_table(header, summary),
            "grid": frame_table(verdict_grid(table, result.metrics)) if not table.empty else "",
            "points": len(labels), "default": next((v for v in labels.values() if v.startswith("default")), None),
            "figures": figures or {}, "csv": csv,
            "variants": [{"label": algorithm_label(n), "name": n,
                          "overrides": [f"{k}={v}" for k, v in get_algorithm(n).agent_overrides]}
                         for n in dict.fromkeys(table["learner"])]}


def objective_csv(result: ObjectiveResult) -> pd.DataFrame:
    """Every point of the section as the CSV beside the report holds it: the table of
    :func:`reports.objective.objective_table` with SDC in Gbit and the labels spelled out."""
    t = _pair_order(result.table).copy()
    sdc = t["metric"] == "sdc"
    for c in ("estimate", "ci_low", "ci_high", "spread"):
        t.loc[sdc, c] = t.loc[sdc, c] / 1e9
    t.insert(6, "unit", np.where(sdc, "Gbit", "-"))
    t["learner"] = t["learner"].map(algorithm_label)
    t["heuristic"] = t["heuristic"].map(algorithm_label)
    return t


# -- configuration, tuning ------------------------------------------------------------------

READING_LABELS = {"slot_timing": "slot timing", "observation": "observation", "hidden": "trunk",
                  "batch_size": "batch", "omega": "omega", "fixed_beams": "FBS beams",
                  "codebook_size": "codebook size (0 = M)"}
"""the reading columns of the runs tables (:data:`reports.load.READING_FIELDS`), as the report
names them"""
NOT_RECORDED = "not recorded"
_READING_TEXT = {"omega": lambda v: num(float(v)), "batch_size": lambda v: str(int(v)),
                 "codebook_size": lambda v: str(int(v))}
"""how a reading's value is written, where not ``str``"""


def _reading_value(values: pd.Series, column: str) -> str:
    distinct = sorted({_READING_TEXT.get(column, str)(v) for v in values.dropna()})
    return " / ".join(distinct) or NOT_RECORDED


def table_configurations(inputs: Inputs) -> dict[str, dict[str, str]]:
    """Runs table -> {reading column -> its value(s) in the table's rows}, ``not recorded``
    where the table lacks the column (exported before the columns existed)."""
    return {name: {c: _reading_value(t[c], c) if c in t.columns else NOT_RECORDED for c in READING_LABELS}
            for name in RUN_TABLES if (t := inputs.get(name)) is not None}


def configuration_view(inputs: Inputs) -> dict | None:
    """Which reading and network every runs table was computed under (from its columns), the
    paper's tables that are not on today's defaults (``off``), and today's values."""
    configs = table_configurations(inputs)
    if not configs:
        return None
    today = {c: _reading_value(pd.Series([v]), c) for c, v in default_readings().items() if c in READING_LABELS}
    rows, off = [], []
    for name, values in configs.items():
        current = all(values[c] == today[c] for c in READING_LABELS)
        if not current and name not in EXTRA_TABLES:
            off.append(name)
        rows.append([f"`{name}`", *[values[c] for c in READING_LABELS], "yes" if current else "**no**"])
    rows.append(["*today's defaults*", *[today[c] for c in READING_LABELS], ""])
    return {"table": md_table(["table", *READING_LABELS.values(), "on today's defaults"], rows),
            "off": off, "names": list(configs),
            "unrecorded": any(NOT_RECORDED in v.values() for v in configs.values()),
            "today": {READING_LABELS[c]: today[c] for c in ("slot_timing", "observation", "hidden", "batch_size")},
            "all": {READING_LABELS[c]: today[c] for c in READING_LABELS}}


def tuning_table(studies: Iterable[TuningStudy], link) -> str:
    """One row per tuning study: its rows, configurations and learners, and links to its
    table, its confirmations on other seeds and its record (``link(path) -> str``)."""
    rows = []
    for s in studies:
        column = next((c for c in ("learner", "algorithm") if c in s.table.columns), None)
        learners = "–" if column is None else ", ".join(
            algorithm_label(a) for a in order_algorithms(s.table[column].astype(str).unique()))
        rows.append([f"`{s.name}`", str(len(s.table)), learners, f"[summary.csv]({link(s.path)})",
                     ", ".join(f"[{seeds}]({link(p)})" for seeds, p in s.confirmations.items()) or "–",
                     f"[about.md]({link(s.record)})" if s.record else "–"])
    return md_table(["study", "rows", "learners", "table", "confirmed on seeds", "record"], rows)


# -- the page -------------------------------------------------------------------------------

def _ranges(values: list[int]) -> str:
    """``0-4,7``: sorted distinct integers as runs of consecutive ones."""
    # along a run of consecutive values, value - position is constant
    runs = [[v for _, v in g] for _, g in itertools.groupby(enumerate(values), lambda iv: iv[1] - iv[0])]
    return ",".join(str(r[0]) if len(r) == 1 else f"{r[0]}-{r[-1]}" for r in runs) or "none"


def _runs_line(inputs: Inputs) -> str:
    """Rows per runs table, then the distinct runs (figures share runs: fig_energy is
    fig_power's, the default point is in every sweep) and their train + eval core-hours, each
    part only when every table has its columns."""
    tables = {name: inputs.get(name) for name in RUN_TABLES if inputs.get(name) is not None}
    if not tables:
        return "none"
    text = ", ".join(f"{name} {len(t)}" for name, t in tables.items())
    columns = set.intersection(*(set(t.columns) for t in tables.values()))
    if "run_key" in columns:
        runs = pd.concat(tables.values(), ignore_index=True).drop_duplicates("run_key")
        text += f"; {len(runs)} distinct runs"
        if {"train_seconds", "eval_seconds"} <= columns:
            seconds = runs["train_seconds"] + runs["eval_seconds"]
            text += f", {seconds.sum() / 3600:.3g} core-hours of training and evaluation"
    return text


def _other_presets(inputs: Inputs) -> dict | None:
    """The paper's runs tables on another preset than ``paper``, by preset, and the training
    budget of fig_training's history when it is one of them."""
    other = {name: k for name, (k, _) in inputs.presets.items()
             if k and k != "paper" and name not in EXTRA_TABLES}
    if not other:
        return None
    by_preset: dict[str, list[str]] = {}
    for name, k in other.items():
        by_preset.setdefault(k, []).append(name)
    hist = inputs.get("fig_training_history")
    e_max = int(hist["episode"].max()) if hist is not None and "fig_training" in other else None
    return {"by_preset": by_preset, "e_max": e_max}


def write_tables(out_dir: Path, tables: dict[str, pd.DataFrame]) -> dict[str, str]:
    """Write each table as ``<out_dir>/tables/<name>.csv`` (floats to 6 significant digits),
    remove the CSVs there that are not among them, and return name -> its link from
    ``<out_dir>/REPORT.md``."""
    folder = Path(out_dir) / TABLES_DIR
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.glob("*.csv"):
        if stale.stem not in tables:
            stale.unlink()
    for name, table in tables.items():
        table.to_csv(folder / f"{name}.csv", index=False, float_format="%.6g", lineterminator="\n")
    return {name: f"{TABLES_DIR}/{name}.csv" for name in tables}


def render_report(context: dict) -> str:
    """The REPORT.md text from the page's context (:func:`page_context`)."""
    return _ENV.get_template("report.md.j2").render(**context)


def page_context(sections: list[Section], claims: list[ClaimResult], inputs: Inputs,
                 prov: dict[str, str], findings: str = "", tuning: str = "", *,
                 objective: dict | None = None, variants: dict | None = None,
                 diagnostics: dict, links: dict[str, str] | None = None,
                 code_drift: pd.DataFrame | None = None, **bootstrap) -> dict:
    """Everything the templates print: the views of this module over the report's results."""
    counts = {v or "none": sum(c.outcome == v for c in claims)
              for v in (stats.HOLDS, stats.FAILS, stats.UNRESOLVED, None)}
    views = [_claim_view(c) for c in claims]
    return {
        "sections": [_section_view(s) for s in sections], "built": sum(bool(s.png) for s in sections),
        "claims": views, "counts": counts,
        "unresolved": sorted({v["verdict"] for v in views if v["outcome"] == stats.UNRESOLVED}),
        "inputs": inputs, "one_preset": len({repr(v) for v in inputs.presets.values()}) == 1,
        "seeds": {name: _ranges(sorted(int(s) for s in t["seed"].unique()))
                  for name in (*RUN_TABLES, "fig_training_history", "fig_trajectory_path")
                  if (t := inputs.get(name)) is not None},
        "runs_line": _runs_line(inputs), "other_presets": _other_presets(inputs),
        "configuration": configuration_view(inputs), "findings": findings.strip(),
        "findings_name": FINDINGS, "diagnostics": _diagnostics_view(diagnostics),
        "objective": objective, "variants": variants, "tuning": tuning, "links": links or {},
        "prov": prov, "method_note": stats.METHOD_NOTE, "power": stats.POWER,
        "max_seeds": stats.MAX_SEEDS, "symbols": SYMBOLS,
        "n_resamples": bootstrap.get("n_resamples", stats.N_RESAMPLES),
        "random_state": bootstrap.get("random_state", stats.RANDOM_STATE),
        "confidence": bootstrap.get("confidence", stats.CONFIDENCE),
        "final_fraction": FINAL_FRACTION, "reward_tol": REWARD_CLOSE_TOL, "jain_high": JAIN_HIGH,
        "label": algorithm_label, "code_drift": _code_drift_view(code_drift),
    }


def _code_drift_view(table: pd.DataFrame | None) -> dict | None:
    """The code-drift check (:mod:`reports.drift`) as the Provenance lists it: one row per
    algorithm, a column per metric, ``difference [low, high]`` and its verdict (rounding only,
    none found, up or down)."""
    if table is None or table.empty:
        return None
    metrics = list(dict.fromkeys(table["metric"]))
    body = []
    for algorithm, group in table.groupby("algorithm", sort=True):
        by = {r["metric"]: r for _, r in group.iterrows()}
        parted = group["seeds_parted"].iloc[0] if "seeds_parted" in group else None
        body.append([algorithm_label(algorithm), str(int(group["seeds"].iloc[0])),
                     "–" if parted is None or pd.isna(parted) else str(int(parted)),
                     *[f"{num(by[m]['difference'])} [{num(by[m]['low'])}, {num(by[m]['high'])}] "
                       f"({by[m]['bias']})" if m in by else "–" for m in metrics]])
    header = ["algorithm", "seeds", "trainings parted", *[f"{m}: after - before [95%]" for m in metrics]]
    biased = table.loc[table["bias"].isin(["up", "down"]), "algorithm"].unique()
    return {"before": str(table["before_code"].iloc[0]), "after": str(table["after_code"].iloc[0]),
            "table": md_table(header, body), "biased": sorted(algorithm_label(a) for a in biased),
            "rounding": f"{drift.ROUNDING:g}"}


_ENV.filters.update(num=num, table=frame_table, label=algorithm_label, seeds=_seeds,
                    pct=lambda v, d=0: f"{v:.{d}%}")

"""The report's one renderer: every sentence and every markdown table of REPORT.md is written here.

Pure functions: the tables of the other modules in, markdown text out; nothing here reads
files, draws, bootstraps or decides a verdict. What it renders:

- the claims (:mod:`reports.claims`: each claim's comparisons, parts and means tables) as the
  "Paper claims" section and the disagreements (:func:`claims_md`, :func:`claim_statement`,
  :func:`claim_rule`, :func:`claim_explanation`, :func:`claim_table`, :func:`verdict_text`);
- the figure sections (:class:`reports.sections.Section`: its PNG and the numbers under it):
  caption and tables (:func:`section_md`);
- the learners against the heuristics (:class:`reports.objective.ObjectiveResult`,
  :func:`objective_md`), the diagnostics (:mod:`reports.diagnostics`, :func:`diagnostics_md`),
  the tuning studies (:func:`tuning_md`), the configuration of every table
  (:func:`configuration_md`) and the page around them (:func:`render_report`).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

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

from . import stats
from .aggregate import METRICS, si_scale
from .claims import FINAL_FRACTION, JAIN_HIGH, REWARD_CLOSE_TOL, ClaimResult
from .load import EXTRA_TABLES, RUN_TABLES, Inputs, TuningStudy, default_readings
from .objective import LEARNERS, OBJECTIVE, ObjectiveResult
from .sections import Section

__all__ = ["num", "md_table", "cell", "summary_table", "metrics_table", "frame_table",
           "band_note", "preset_note", "section_md", "diagnostics_md", "claim_statement",
           "claim_rule", "claim_explanation", "claim_table", "verdict_text", "claims_md",
           "objective_md", "OBJECTIVE_TITLE", "VARIANTS_TITLE", "tuning_md", "configuration_md",
           "table_configurations", "render_report", "FINDINGS", "READING_LABELS", "NOT_RECORDED"]

FINDINGS = "findings.md"
"""hand-written analysis beside REPORT.md (``<out>/findings.md``), included verbatim: why a
claim fails, with the evidence; the generated parts never interpret, this file does"""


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


def _rows_by(summary: pd.DataFrame, column: str) -> dict:
    return {a: r for a, r in zip(summary[column], (r for _, r in summary.iterrows()))}


def summary_table(summary: pd.DataFrame, x: str | None, scale: float, x_label: str) -> str:
    """Rows: grid values of ``x`` (or one row); columns: algorithms; cells mean [CI] (n)."""
    algs = order_algorithms(summary["algorithm"])
    keys = sorted(summary[x].unique()) if x else [None]
    rows = []
    for k in keys:
        by_alg = _rows_by(summary if x is None else summary[summary[x] == k], "algorithm")
        rows.append([num(k) if x else "–",
                     *[cell(by_alg[a], scale) if a in by_alg else "–" for a in algs]])
    return md_table([x_label, *[algorithm_label(a) for a in algs]], rows)


_METRIC_UNITS = {"sdc": "bit", "energy_efficiency": "bit/J", "jain": ""}


def metrics_table(summary: pd.DataFrame, column: str, order: Sequence[str]) -> str:
    """Rows: SDC, EE, Jain (SI-scaled units); columns: the values of ``column`` in ``order``
    (algorithms labelled); cells mean [CI] (n). ``summary``:
    :func:`reports.aggregate.metrics_summary`."""
    labels = map(algorithm_label, order) if column == "algorithm" else order
    rows = []
    for metric in METRICS:
        unit = _METRIC_UNITS[metric]
        s = summary[summary["metric"] == metric]
        scale, scaled = si_scale(s["mean"], unit) if unit else (1.0, "-")
        by = _rows_by(s, column)
        rows.append([f"{metric} [{scaled}]",
                     *[cell(by[a], scale) if a in by else "–" for a in order]])
    return md_table(["metric", *labels], rows)


# -- figure sections ------------------------------------------------------------------------

def band_note(summary: pd.DataFrame, n_resamples: int = stats.N_RESAMPLES) -> str:
    """How the bands of ``summary`` (a :func:`reports.aggregate.seed_summary` table) were
    computed: BCa, and how many groups fell back to the percentile method."""
    methods = summary["ci_method"] if "ci_method" in summary else pd.Series(dtype=str)
    text = f"95% BCa bootstrap CI over seeds ({n_resamples} resamples, fixed seed"
    pct = int((methods == "percentile").sum())
    if pct:
        text += (f"; percentile for {pct} of {int((methods != 'none').sum())} groups, whose seeds "
                 f"all agree so that BCa is undefined")
    return text + ")"


def preset_note(source: dict) -> str:
    """``preset paper`` (and the presets whose rows were ignored) of a section's ``source``."""
    note = f"preset {source['preset']}" if source["preset"] else "preset unknown"
    return note + (f"; rows of {', '.join(source['dropped'])} ignored" if source["dropped"] else "")


def _note(text: str) -> str:
    return f" {text}" if text else ""


def _sweep_md(d: dict) -> tuple[str, list[tuple[str, str]]]:
    summary = d["summary"]
    scale, unit = si_scale(summary["mean"], d["unit"]) if d["unit"] else (1.0, "-")
    caption = (f"Mean over seeds; band: {band_note(summary, d['n_resamples'])}. "
               f"Source: `{d['source']['path']}`, {preset_note(d['source'])}." + _note(d["note"]))
    return caption, [(f"{d['metric']} [{unit}]: mean [95% CI] (n = seeds)",
                      summary_table(summary, d["x"], scale, d["x_label"]))]


def _training_md(d: dict) -> tuple[str, list[tuple[str, str]]]:
    caption = (f"Per seed, a trailing {d['window']}-episode moving average (window = "
               f"E_max // 20 clipped to 1..25, E_max = {d['e_max']}); then the mean over "
               f"seeds with a {band_note(d['curve'], d['n_resamples'])}."
               f" Source: `{d['source']['path']}`." + _note(d["note"]))
    tail = d["final"]
    scale, unit = si_scale(tail["mean"], d["unit"]) if d["unit"] else (1.0, "-")
    w = int(tail["window"].max()) if len(tail) else 0
    tables = [(f"{d['metric']} [{unit}] averaged over the last {w} episodes: "
               f"mean [95% CI] (n = seeds)", summary_table(tail, None, scale, "final window"))]
    ev = d["evaluation"]
    if ev is not None:
        tables.append(("Evaluation after training, on fresh fading (learners: greedy policy, "
                       "noise off; the references do not train; the claims use these SDC "
                       "numbers, and the training curves above for reward) "
                       f"(`{ev['path']}`, {preset_note(ev)}): mean [95% CI] (n)",
                       metrics_table(ev["summary"], "algorithm", ev["order"])))
    return caption, tables


def _trajectory_md(d: dict) -> tuple[str, list[tuple[str, str]]]:
    label = algorithm_label(d["algorithm"])
    note = "" if d["algorithm"] == "rla" else f" RLA is absent from the path table, so {label} is shown."
    if d["gns"] is not None:
        note += f" No GN positions for this seed (`{d['gns']['path']}` {d['gns']['problem']})."
    if d["run"] is not None:
        sdc_scale, sdc_unit = si_scale([d["run"]["sdc"]], "bit")
        note += (f" This run: SDC {num(d['run']['sdc'] / sdc_scale)} {sdc_unit}, "
                 f"Jain {num(d['run']['jain'], 3)}.")
    what = ("GNs on the ground (z = 0), the trajectory at its altitude and its ground "
            "projection (dotted)." if d["three_d"] else
            f"Circles: where the UAV at altitude {d['altitude']:g} m is within "
            f"d_th = {d['coverage_radius']:g} m (3-D) of a GN, i.e. horizontal "
            f"radius {d['horizontal_radius']:.0f} m (clipped to the flying area, dashed).")
    caption = (f"Greedy evaluation trajectory ({d['positions']} positions, the first one the "
               f"start). " + what + note + _note(d["note"]))
    ev, tables = d["evaluation"], []
    if ev is not None:
        tables.append((f"Evaluation of every trajectory run (`{ev['path']}`, {preset_note(ev)}): "
                       f"mean [95% CI] (n)", metrics_table(ev["summary"], "algorithm", ev["order"])))
    return caption, tables


def _inner_loop_rows(per_seed: pd.DataFrame, total: dict, scale: float) -> list[list[str]]:
    rows = [[str(int(r.seed)), num(r.sdc_mmse / scale), num(r.sdc_sca / scale), f"{r.rel:+.2e}",
             num(r.seconds_mmse, 3), num(r.seconds_sca, 3), num(r.ratio, 3)]
            for r in per_seed.itertuples()]
    rows.append(["all", num(total["sdc_mmse"] / scale), num(total["sdc_sca"] / scale),
                 f"max abs {total['max_abs_rel']:.2e}", num(total["seconds_mmse"], 3),
                 num(total["seconds_sca"], 3), f"{total['median_ratio']:.3g} (median)"])
    return rows


def _inner_loop_md(d: dict) -> tuple[str, list[tuple[str, str]]]:
    paired, point = d["paired"], d["point"]
    scale, unit = si_scale(np.concatenate([paired["sdc_mmse"].to_numpy(),
                                           paired["sdc_sca"].to_numpy()]), "bit")
    caption = (f"Each seed trains RLA twice, identical but for the beamformer of the inner "
               f"loop (M = {point['M']}, K = {point['K']}, P_max = "
               f"{point['P_max']:g} W), and evaluates the greedy policy on the same fresh "
               f"fading. Left: evaluation SDC, one dot per seed (dotted: equal). Right: "
               f"training wall time per run (log scale). Source: `{d['source']['path']}`, "
               f"{preset_note(d['source'])}." + _note(d["note"]))
    tables = [(f"Per seed: evaluation SDC [{unit}], relative SDC difference (SCA - MMSE) "
               f"/ MMSE, training seconds and their ratio",
               md_table(["seed", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                         "train s, MMSE", "train s, SCA", "SCA / MMSE time"],
                        _inner_loop_rows(paired, d["paired_all"], scale)))]
    if d["swap"] is not None:
        tables.append((
            f"One trained policy, both inner loops (`{d['swap_source']}`, "
            f"`python -m sweeps.diagnostics`): RLA trained with MMSE, its greedy policy evaluated "
            f"on the same fading with MMSE and with SCA + SDR beams; SDC [{unit}] and evaluation "
            f"seconds",
            md_table(["seed", "SDC, MMSE", "SDC, SCA + SDR", "rel. difference",
                      "eval s, MMSE", "eval s, SCA", "SCA / MMSE time"],
                     _inner_loop_rows(d["swap"], d["swap_all"], scale))))
    return caption, tables


_SECTION_RENDERERS = {"sweep": _sweep_md, "training": _training_md,
                      "trajectory": _trajectory_md, "inner_loop": _inner_loop_md}


def section_md(section: Section) -> tuple[str, list[tuple[str, str]]]:
    """The caption of a built section and its tables, ``(heading, markdown table)``."""
    return _SECTION_RENDERERS[section.kind](section.data)


# -- diagnostics ----------------------------------------------------------------------------

def _codebook_md(d: dict) -> str:
    out = [
        "## Diagnostic: one flight, five families of beams", "",
        f"Generated from `{d['source']}` (`python -m sweeps.diagnostics codebook`, "
        "stage `diagnostics`): the greedy reference's flight (nearest unserved GN, full power; "
        "random flight for the last column) on the default scenario, so that only the receive "
        "beams differ; no training, 10 evaluation episodes per layout seed on the fading a "
        "training run of that seed is evaluated on (so the MMSE column is the `greedy` reference "
        "of `fig_training`); mean [95% CI] (n = seeds). `aimed from q[n]`: each GN's DFT beam "
        "is the one nearest its geometric direction from where the slot's move ends, i.e. where "
        "the GNs transmit; `aimed from q[n-1]`: from where the UAV was when the beams were "
        f"chosen. Both are heuristics, not bounds. M = {d['M']}:", "",
        metrics_table(d["summary"], "variant", d["order"])]
    if d["by_m"] is not None:
        scale, unit = d["sdc_scale"]
        rows = []
        for m, s in d["by_m"]:
            s = s.set_index("variant")
            rows.append([str(m), *[cell(s.loc[v], scale) if v in s.index else "–"
                                   for v in d["order"]]])
        out += ["", f"The same SDC [{unit}] against the number of antennas M:", "",
                md_table(["M", *d["order"]], rows)]
    return "\n".join(out)


def _alo_beams_md(d: dict) -> str:
    chance = d["chance"]
    out = [
        "## Diagnostic: the codebook learners' own flights with their beams replaced", "",
        f"Generated from `{d['source']}` (`python -m sweeps.diagnostics alo_beams`, "
        f"stage `diag_alo`): ALO and DDQN-ALO trained exactly as in `fig_training` (seeds "
        f"{', '.join(map(str, d['seeds']))}; the diagnostic checks that re-evaluating each "
        "policy reproduces its run's own evaluation SDC), then evaluated on the same fading with "
        "their beam branches kept or replaced, their moves and powers their own; mean [95% CI] "
        "(n = seeds)."]
    for alg, summary in d["summaries"].items():
        out += ["", f"{algorithm_label(alg)}:", "", metrics_table(summary, "variant", d["order"])]
    out += ["", f"How often a policy's own beam pick (acting as trained) for a GN that transmits "
            f"is the DFT beam nearest its direction from q[n], where it transmits, or from the other "
            f"end of the slot's move (q[n-1] when the move comes first, q[n+1] when it comes after; chance "
            f"{chance:.1%}; within one index {3 * chance:.1%}):", "",
            md_table(["algorithm", "seed", "transmissions", "pick = q[n] beam",
                      "pick = other end's beam", "pick within 1 of q[n] beam"],
                     [[algorithm_label(r.algorithm), str(int(r.seed)), int(r.transmissions),
                       f"{r.pick_is_qn_beam:.1%}", f"{r.pick_is_other_end_beam:.1%}",
                       f"{r.pick_within_1_of_qn:.1%}"] for r in d["own"].itertuples()])]
    return "\n".join(out)


def diagnostics_md(diagnostics: dict | None) -> str:
    """The diagnostic sections (:func:`reports.diagnostics.diagnostics_data`; empty if none)."""
    diagnostics = diagnostics or {}
    parts = [_codebook_md(diagnostics["codebook"]) if diagnostics.get("codebook") else "",
             _alo_beams_md(diagnostics["alo_beams"]) if diagnostics.get("alo_beams") else ""]
    return "\n\n".join(p for p in parts if p)


# -- the claims -----------------------------------------------------------------------------

_STATEMENTS = {
    1: "RLA reaches the highest reward and SDC; ALO's reward is close to RLA's, its SDC lower.",
    2: "RLA and ALO both beat DDQN-ALO and FBS in SDC, energy efficiency and fairness (Jain).",
    3: "SDC grows with M and with P_max for every algorithm.",
    4: "Energy efficiency falls as P_max grows.",
    5: "RLA and ALO keep a high Jain index across K.",
}
"""each claim as docs/model.md section 12 words it"""

_TREND_RULE = ("Spearman's rank correlation between the grid value and every run's {metric} "
               "(seeds pooled, ties averaged), with a 95% BCa interval from a bootstrap that "
               "resamples seeds within each grid point. For each paper algorithm the trend "
               "holds if the interval lies wholly {side} 0, fails if it lies wholly {other} 0, is "
               "unresolved otherwise; the seed means and the number of decreasing steps between "
               "neighbouring grid points are reported, not required. ")
_RULES = {
    1: (f"Reward = training reward averaged over the last {FINAL_FRACTION:.0%} of episodes, "
        f"per seed; SDC = evaluation SDC per seed (fig_training). Each part is the 95% "
        f"interval of a difference of seed means (paired by seed): (a) RLA - X reward > 0 "
        f"and (b) RLA - X SDC > 0 for every other paper algorithm X; (c) (ALO - RLA) reward "
        f"/ |RLA's mean reward| inside [-{REWARD_CLOSE_TOL:.0%}, +{REWARD_CLOSE_TOL:.0%}] "
        f"(fails if the interval lies wholly outside it); (d) RLA - ALO SDC > 0."),
    2: ("At every grid point (M, P_max, K) of every sweep table and for each metric (SDC, "
        "EE, Jain), the four comparisons proposal - benchmark (RLA, ALO against DDQN-ALO, "
        "FBS): the 95% interval of the difference of seed means (paired by seed) above 0. "
        "A point holds if all four hold, fails if one fails, else is unresolved; the "
        "'weakest' pair is the one whose interval reaches lowest. The claim holds iff every "
        "point holds."),
    3: (_TREND_RULE.format(metric="SDC", side="above", other="below")
        + "Holds iff it does for every algorithm in both figures (M in fig_antenna, P_max in "
          "fig_power)."),
    4: (_TREND_RULE.format(metric="energy efficiency", side="below", other="above")
        + "Holds iff it does for every algorithm."),
    5: (f"At every K of fig_jain and for RLA and ALO, the 95% interval of the seed-mean "
        f"Jain index against {JAIN_HIGH} ('high': ours, the paper gives no number): holds "
        f"if the interval lies at or above it, fails if it lies below, else unresolved. "
        f"Holds iff it does at every K for both. Whether they are also above the benchmarks "
        f"is claim 2's fairness part; the table shows it (`above_benchmarks`, on means) but "
        f"the verdict does not use it. A policy that serves a fixed few GNs has Jain <= "
        f"served / K, so the index falls with K unless coverage grows with it."),
}
"""each claim's exact test, as the report states it"""
_MISSING_LABELS = {"fig_training_history": "training history",
                   "fig_training": "fig_training evaluation runs"}
"""claim 1's inputs as its result names them when missing"""
_METRIC_WORDS = {"reward": "reward", "sdc": "SDC"}


def claim_statement(claim: ClaimResult) -> str:
    """The claim as docs/model.md section 12 words it."""
    return _STATEMENTS[claim.number]


def claim_rule(claim: ClaimResult) -> str:
    """The exact test applied to the data."""
    return _RULES[claim.number]


def verdict_text(claim: ClaimResult) -> str:
    """``holds``, ``fails``, ``not resolved by N seeds`` or ``not evaluated``."""
    if claim.outcome == stats.UNRESOLVED:
        return f"not resolved by {claim.n_seeds} seeds" if claim.n_seeds else "not resolved"
    return {stats.HOLDS: "holds", stats.FAILS: "fails", None: "not evaluated"}[claim.outcome]


def _outcome_text(outcome) -> str:
    return outcome if isinstance(outcome, str) else "no interval"


def _tally(outcomes: pd.Series) -> str:
    counts = outcomes.fillna("no interval").value_counts()
    return ", ".join(f"{int(counts[k])} {k}"
                     for k in (stats.HOLDS, stats.FAILS, stats.UNRESOLVED, "no interval")
                     if k in counts)


def _fmt(x: float, unit: str = "") -> str:
    """4 significant digits; with a ``unit`` (``"bit"``) the value is SI-scaled (Gbit)."""
    if x is None or not np.isfinite(x):
        return "nan"
    if not unit:
        return f"{x:.4g}"
    scale, scaled = si_scale([x], unit)
    return f"{x / scale:.4g} {scaled}"


def _interval_text(estimate: float, low: float, high: float, unit: str = "") -> str:
    return f"{_fmt(estimate, unit)} [{_fmt(low, unit)}, {_fmt(high, unit)}]"


def _comparison(r) -> str:
    """``RLA - ALO reward``: a difference row of claim 1."""
    return (f"{algorithm_label(r.algorithm)} - {algorithm_label(r.baseline)} "
            f"{_METRIC_WORDS[r.metric]}")


def _claim_1_table(c: ClaimResult) -> pd.DataFrame:
    t = c.comparisons
    out = pd.DataFrame({"part": t["part"], "comparison": [_comparison(r) for r in t.itertuples()],
                        "unit": t["unit"], "estimate": t["estimate"], "ci_low": t["ci_low"],
                        "ci_high": t["ci_high"], "method": t["method"], "paired": t["paired"],
                        "n_seeds": t["n_seeds"], "outcome": t["outcome"]})
    for i, r in out.iterrows():  # rows in bit shown in Gbit (one SI prefix per row)
        if r["unit"] in ("bit", "bit/J"):
            scale, unit = si_scale([r["estimate"], r["ci_low"], r["ci_high"]], r["unit"])
            out.loc[i, ["estimate", "ci_low", "ci_high"]] = [r["estimate"] / scale,
                                                             r["ci_low"] / scale,
                                                             r["ci_high"] / scale]
            out.loc[i, "unit"] = unit
        elif not r["unit"]:
            out.loc[i, "unit"] = "-"
    return out


def _claim_1_explanation(c: ClaimResult) -> str:
    notes = []
    for part, grp in c.comparisons.groupby("part", sort=True):
        bits = []
        for r in grp.itertuples():
            unit = "bit" if r.unit == "bit" else ""
            text = f"{_comparison(r)} {_interval_text(r.estimate, r.ci_low, r.ci_high, unit)}"
            scale = abs(r.baseline_mean)
            if r.test == "within" and scale:
                text += (f" = {r.estimate / scale:+.1%} [{r.ci_low / scale:+.1%}, "
                         f"{r.ci_high / scale:+.1%}] of RLA's reward (tolerance "
                         f"{r.threshold:.0%})")
            bits.append(f"{text}: {_outcome_text(r.outcome)}")
        notes.append(f"({part}) " + "; ".join(bits))
    expl = "; ".join(notes) if notes else "no data"
    if c.missing:
        expl += f" (missing: {', '.join(_MISSING_LABELS.get(m, m) for m in c.missing)})"
    return expl


def _claim_2_table(c: ClaimResult) -> pd.DataFrame:
    t = c.parts
    return pd.DataFrame({
        "preset": t["preset"], "M": t["M"], "P_max": t["P_max"], "K": t["K"],
        "metric": t["metric"], **{algorithm_label(a): t[f"mean_{a}"] for a in PAPER_ALGORITHMS},
        "weakest": [f"{algorithm_label(a)} - {algorithm_label(b)}"
                    for a, b in zip(t["weakest_algorithm"], t["weakest_baseline"])],
        "weakest_ci_low": t["weakest_ci_low"], "weakest_ci_high": t["weakest_ci_high"],
        "n_seeds": t["n_seeds"], "outcome": t["outcome"],
        **{f"{algorithm_label(p)} beats both": t[f"{p}_beats_both"] for p in PROPOSALS}},
        columns=["preset", "M", "P_max", "K", "metric",
                 *[algorithm_label(a) for a in PAPER_ALGORITHMS], "weakest", "weakest_ci_low",
                 "weakest_ci_high", "n_seeds", "outcome",
                 *[f"{algorithm_label(p)} beats both" for p in PROPOSALS]])


def _claim_2_explanation(c: ClaimResult) -> str:
    if not c.used:
        return "no sweep tables"
    parts = c.parts
    if parts.empty:
        expl = "no grid point with all four algorithms"
    else:
        expl = f"{len(parts)} (point, metric) comparisons: {_tally(parts['outcome'])}"
        for label, sub in (("fails", parts[parts["outcome"] == stats.FAILS]),
                           ("not resolved", parts[parts["outcome"] == stats.UNRESOLVED])):
            if len(sub):
                expl += f"; {label}: " + ", ".join(f"{m} at {k} point(s)" for m, k
                                                   in sub.groupby("metric").size().items())
        for p in PROPOSALS:
            per = parts.groupby("metric", sort=False)[f"{p}_beats_both"].agg(["sum", "size"])
            expl += (f"; {algorithm_label(p)} alone beats both at "
                     + ", ".join(f"{int(r['sum'])}/{int(r['size'])} ({m})"
                                 for m, r in per.iterrows()))
        expl += " (weakest pair's interval relative to the benchmark's mean in the table)"
    if not c.complete:
        expl += " (some grid points lack one of the four algorithms)"
    return expl


def _trend_table(c: ClaimResult) -> pd.DataFrame:
    rows = []
    steps = c.parts.set_index(["figure", "algorithm"])
    for r in c.comparisons.itertuples():
        means = c.means[c.means["figure"] == r.figure]
        scale, unit = si_scale(means["mean"], r.unit) if r.unit else (1.0, "-")
        mine = means[means["algorithm"] == r.algorithm].sort_values(r.x)
        values = mine["mean"].to_numpy(float)
        s = steps.loc[(r.figure, r.algorithm)]
        rows.append({"figure": r.figure, "algorithm": algorithm_label(r.algorithm), "x": r.x,
                     "grid": ", ".join(f"{v:g}" for v in mine[r.x]), "unit": unit,
                     "means": ", ".join(f"{m / scale:.4g}" for m in values),
                     "first": values[0] / scale, "last": values[-1] / scale,
                     "spearman": r.estimate, "ci_low": r.ci_low, "ci_high": r.ci_high,
                     "method": r.method, "down_steps": int(s["down_steps"]),
                     "up_steps": int(s["up_steps"]), "n_seeds": r.n_seeds, "outcome": r.outcome})
    return pd.DataFrame(rows, columns=["figure", "algorithm", "x", "grid", "unit", "means",
                                       "first", "last", "spearman", "ci_low", "ci_high",
                                       "method", "down_steps", "up_steps", "n_seeds", "outcome"])


def _trend_explanation(c: ClaimResult) -> str:
    numbers, bits = _trend_table(c), []
    for figure, grp in numbers.groupby("figure", sort=False):
        rho = ", ".join(f"{r.algorithm} {r.spearman:+.2f} [{r.ci_low:+.2f}, {r.ci_high:+.2f}]"
                        for r in grp.itertuples())
        text = f"{figure}: Spearman {rho}"
        for label, want in (("fails", stats.FAILS), ("not resolved", stats.UNRESOLVED)):
            bad = grp[grp["outcome"] == want]
            if len(bad):
                text += f" -> {label} for {', '.join(bad['algorithm'])}"
        bits.append(text)
    expl = "; ".join(bits) if bits else "no data"
    if c.missing:
        expl += f" (missing: {', '.join(c.missing)})"
    elif not c.complete:
        expl += " (an algorithm is missing or has a single grid point)"
    return expl


def _claim_5_table(c: ClaimResult) -> pd.DataFrame:
    t = c.parts
    return pd.DataFrame({
        "K": t["K"], **{algorithm_label(a): t[f"mean_{a}"] for a in PAPER_ALGORITHMS},
        **{f"{algorithm_label(a)} CI": [f"[{lo:.3f}, {hi:.3f}]" for lo, hi
                                        in zip(t[f"ci_low_{a}"], t[f"ci_high_{a}"])]
           for a in PROPOSALS},
        "min_proposed": t["min_proposed"], "max_benchmark": t["max_benchmark"],
        "above_benchmarks": t["above_benchmarks"], "n_seeds": t["n_seeds"],
        "outcome": t["outcome"]},
        columns=["K", *[algorithm_label(a) for a in PAPER_ALGORITHMS],
                 *[f"{algorithm_label(a)} CI" for a in PROPOSALS], "min_proposed",
                 "max_benchmark", "above_benchmarks", "n_seeds", "outcome"])


def _claim_5_explanation(c: ClaimResult) -> str:
    if "fig_jain" in c.missing:
        return "fig_jain missing"
    parts = c.parts
    if parts.empty:
        expl = "no K with both RLA and ALO"
    else:
        expl = (f"min over K of min(RLA, ALO) mean Jain = {parts['min_proposed'].min():.3f} "
                f"(threshold {JAIN_HIGH}); {len(parts)} K values: {_tally(parts['outcome'])}")
        for label, want in (("fails", stats.FAILS), ("not resolved", stats.UNRESOLVED)):
            bad = parts[parts["outcome"] == want]
            if len(bad):
                expl += f"; {label} at K = " + ", ".join(f"{k:g}" for k in bad["K"])
    if not c.complete:
        expl += " (an algorithm is missing at some K)"
    return expl


_CLAIM_TABLES = {1: _claim_1_table, 2: _claim_2_table, 3: _trend_table, 4: _trend_table,
                 5: _claim_5_table}
_CLAIM_EXPLANATIONS = {1: _claim_1_explanation, 2: _claim_2_explanation, 3: _trend_explanation,
                       4: _trend_explanation, 5: _claim_5_explanation}


def claim_table(claim: ClaimResult) -> pd.DataFrame:
    """The table the report shows under a claim (labels, SI units), from its tables."""
    return _CLAIM_TABLES[claim.number](claim)


def claim_explanation(claim: ClaimResult) -> str:
    """One line: why the claim holds, fails or is undecided, with the deciding numbers."""
    return _CLAIM_EXPLANATIONS[claim.number](claim)


def claims_md(claims: list[ClaimResult]) -> str:
    out = ["## Paper claims", "",
           "Each claim of the paper (docs/model.md section 12), decided from 95% intervals over seeds, not from "
           "means: a comparison holds when its interval lies wholly on the claimed side, fails "
           "when it lies wholly on the other side, and is `not resolved by N seeds` when it "
           "straddles (N: the fewest seeds behind any of the claim's comparisons). Differences "
           "between algorithms are paired by seed (a seed fixes the GN layout and the "
           "evaluation fading for every algorithm); trends use Spearman's rank correlation with "
           f"a bootstrap within each grid point. Every interval: {stats.METHOD_NOTE}; no "
           "correction for the number of comparisons. `not evaluated`: the data cannot decide "
           "(a figure or an algorithm is missing, or a grid has one point); a part that fails "
           "makes a claim fail even when other parts are missing or unresolved.", ""]
    out.append(md_table(["claim", "statement", "verdict"],
                        [[str(c.number), claim_statement(c), f"**{verdict_text(c)}**"]
                         for c in claims]))
    for c in claims:
        out += ["", f"### Claim {c.number}: {verdict_text(c)}", "", f"> {claim_statement(c)}", "",
                f"**Rule.** {claim_rule(c)}", "", f"**Result.** {claim_explanation(c)}", ""]
        numbers = claim_table(c)
        if not numbers.empty:
            table = frame_table(numbers)
            if len(numbers) > 12:
                out += ["<details><summary>The numbers "
                        f"({len(numbers)} rows)</summary>", "", table, "", "</details>"]
            else:
                out.append(table)
    return "\n".join(out)


def _disagreements(claims: list[ClaimResult], inputs: Inputs) -> list[str]:
    lines = []
    for c in claims:
        if c.outcome == stats.FAILS:
            lines.append(f"- **Claim {c.number} does not hold here.** {claim_statement(c)} "
                         f"Our data: {claim_explanation(c)}.")
    for c in claims:
        if c.outcome == stats.UNRESOLVED:
            lines.append(f"- Claim {c.number} is {verdict_text(c)}: {claim_statement(c)} Our data: "
                         f"{claim_explanation(c)}.")
    for c in claims:
        if c.outcome is None:
            lines.append(f"- Claim {c.number} could not be evaluated: {claim_explanation(c)}.")
    other = {name: k for name, (k, _) in inputs.presets.items()
             if k and k != "paper" and name not in EXTRA_TABLES}
    if other:
        by_preset: dict[str, list[str]] = {}
        for name, k in other.items():
            by_preset.setdefault(k, []).append(name)
        what = "; ".join(f"{', '.join(names)}: preset {k}" for k, names in by_preset.items())
        hist = inputs.get("fig_training_history")
        budget = ""
        if hist is not None and "fig_training" in other:
            budget = (f" (E_max = {int(hist['episode'].max())} training episodes, against the "
                      f"paper's 500)")
        lines.append(f"- Not on the paper preset: {what}{budget}. A smaller training budget "
                     "and fewer seeds than the paper, so those verdicts may change with the "
                     "full budget.")
    return lines


# -- learners against the heuristics --------------------------------------------------------

OBJECTIVE_TITLE = "Learners against the heuristics on their own objective"
_AVAILABILITY = {
    "no_column": (f"The runs tables have no `{OBJECTIVE}` column (exported before the "
                  "evaluation logged it), so only the SDC comparisons are given; rerun "
                  "the sweeps (or re-export runs that logged it) to compare the learners on "
                  "their own objective."),
    "empty": (f"The `{OBJECTIVE}` column is empty for every learner and heuristic run "
              "(runs made before the evaluation logged it), so only the SDC "
              "comparisons are given."),
    "partial": ("{lacking} of {compared} learner and heuristic runs have no "
                f"`{OBJECTIVE}` (made before the evaluation logged it); those seeds are "
                "left out of the discounted-return pairs."),
    "ok": "",
}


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


def _by_pair(table: pd.DataFrame):
    """``((point label, learner, heuristic), rows)`` in grid, learner and heuristic order."""
    keys = list(dict.fromkeys(zip(table["M"], table["P_max"], table["K"], table["learner"],
                                  table["heuristic"])))
    order = {a: i for i, a in enumerate(dict.fromkeys((*LEARNERS, *ALGORITHM_ORDER)))}   # figures' learners first
    keys.sort(key=lambda k: (k[0], k[1], k[2], order.get(k[3], len(order)), k[3], k[4]))
    for m, p, k, lrn, h in keys:
        grp = table[(table["M"] == m) & (table["P_max"] == p) & (table["K"] == k)
                    & (table["learner"] == lrn) & (table["heuristic"] == h)]
        yield (_point_label(grp.iloc[0]), lrn, h), grp


def _where_lines(table: pd.DataFrame, pairs, metrics) -> list[str]:
    """One bullet per learner x heuristic x metric: its grid points grouped by outcome."""
    names = {OBJECTIVE: "discounted return", "sdc": "SDC"}
    lines = []
    for lrn, h in pairs:
        for metric in metrics:
            grp = table[(table["learner"] == lrn) & (table["heuristic"] == h)
                        & (table["metric"] == metric) & (table["n_seeds"] > 0)]
            if grp.empty:
                continue
            groups = {}
            for row in grp.itertuples():
                groups.setdefault(row.outcome if isinstance(row.outcome, str) else "no interval",
                                  []).append(f"({_point_label(row)})")
            parts = [f"{word} at {', '.join(groups[key])}" for key, word in
                     ((stats.HOLDS, "above"), (stats.FAILS, "below"), (stats.UNRESOLVED, "level"),
                      ("no interval", "no interval")) if key in groups]
            lines.append(f"- {algorithm_label(lrn)} against {algorithm_label(h)}, "
                         f"{names.get(metric, metric)}: {'; '.join(parts)}")
    return lines


VARIANTS_TITLE = "Our labelled variants against the heuristics (evaluation seeds)"


def _variants_intro(result: ObjectiveResult, cited: str) -> list[str]:
    """The variants section's heading and first paragraph: what each variant is."""
    names = list(dict.fromkeys(result.table["learner"]))
    described = "; ".join(
        f"{algorithm_label(n)} (`{n}`: "
        + (", ".join(f"`{k}={v}`" for k, v in get_algorithm(n).agent_overrides) or "no overrides") + ")"
        for n in names)
    return [f"## {VARIANTS_TITLE}", "",
            "Ours, not the paper's algorithms and not part of its claims: learner variants "
            "(`uavdc.algorithms`, role extra; how each was chosen on the tuning seeds and "
            "confirmed on 110-119 is in `results/tuning/README.md`), run "
            "on the evaluation seeds at every grid point of the three sweeps beside the heuristic "
            f"references, to say how they stand where the paper's learners are judged: {described}. "
            "Same method as the section above (pairs by seed at one grid point, the learner's own "
            f"discounted return and SDC, the {stats.METHOD_NOTE}). Source: {cited}."]


def objective_md(result: ObjectiveResult | None, sources: dict[str, str] | None = None, *,
                 variants: bool = False) -> str:
    """The section "learners against the heuristics" from
    :func:`reports.objective.objective_result` (empty for None); ``sources``: table name -> how
    the report cites it. ``variants``: the same comparison for the labelled variants of
    ``<results>/variants/``, under its own heading."""
    if result is None:
        return ""
    sources = sources or {}
    usable, metrics, table = result.availability["usable"], result.metrics, result.table
    availability = _AVAILABILITY[result.availability["state"]].format(**result.availability)
    cited = ", ".join(f"`{sources.get(n, n + '.csv')}`" for n in result.used)
    if variants:
        out = _variants_intro(result, cited)
    else:
        out = [f"## {OBJECTIVE_TITLE}", "",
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
               f"heuristic with its {stats.METHOD_NOTE}; a point is `above` when the interval lies wholly "
               "above 0, `below` when wholly below, else `unresolved`. No correction for the number "
               f"of comparisons. Source: {cited}, runs that several tables share counted once."]
    if availability:
        out += ["", availability]
    if result.loose_pairs:
        out += ["", f"{result.loose_pairs} runs are on `move_then_transmit` with the `summary` "
                "observation, where a slot draws only the transmitting GNs' channels: there a "
                "learner and a heuristic of one seed share the GN layout but not every fading "
                "draw."]
    if table.empty:
        return "\n".join([*out, "", "No grid point has a learner and its heuristic."])
    by = {(s.learner, s.heuristic, s.metric): s for s in result.summary.itertuples()}
    pairs = list(dict.fromkeys(zip(table["learner"], table["heuristic"])))
    header = ["learner", "against", "grid points",
              *(["discounted return: learner higher"] if usable else []), "SDC: learner higher"]
    rows = [[algorithm_label(lrn), algorithm_label(h),
             str(max((by[(lrn, h, m)].points for m in metrics if (lrn, h, m) in by), default=0)),
             *[_count_cell(by.get((lrn, h, m))) for m in metrics]] for lrn, h in pairs]
    out += ["", "Per learner, over the grid points: seeds where the learner is higher (summed "
            "over the points) and how many points' intervals lie above, below or around 0:", "",
            md_table(header, rows)]
    out += ["", "Where, per learner and metric (the points whose interval lies wholly above 0, "
            "wholly below, or around it):", "", *_where_lines(table, pairs, metrics)]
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
            md_table(header, wide), "", "</details>"]
    return "\n".join(out)


# -- configuration, tuning ------------------------------------------------------------------

READING_LABELS = {"slot_timing": "slot timing", "observation": "observation", "hidden": "trunk",
                  "batch_size": "batch", "omega": "omega", "fixed_beams": "FBS beams",
                  "codebook_size": "codebook size (0 = M)"}
"""the reading columns of the runs tables (:data:`reports.load.READING_FIELDS`), as the report
names them"""
NOT_RECORDED = "not recorded"


def _current_defaults() -> dict[str, str]:
    """The reading columns' values at today's code defaults (:func:`reports.load.default_readings`),
    read the way a table's columns are."""
    return {column: _reading_value(pd.Series([value]), column)
            for column, value in default_readings().items() if column in READING_LABELS}


def _reading_value(values: pd.Series, column: str) -> str:
    values = values.dropna()
    if values.empty:
        return NOT_RECORDED
    if column == "omega":
        distinct = sorted({num(float(v)) for v in values})
    elif column in ("batch_size", "codebook_size"):
        distinct = sorted({str(int(v)) for v in values})
    else:
        distinct = sorted({str(v) for v in values})
    return " / ".join(distinct)


def table_configurations(inputs: Inputs) -> dict[str, dict[str, str]]:
    """Runs table -> {reading column -> its value(s) in the table's rows}, ``not recorded``
    where the table lacks the column (exported before the columns existed)."""
    out = {}
    for name in RUN_TABLES:
        t = inputs.get(name)
        if t is None:
            continue
        out[name] = {c: _reading_value(t[c], c) if c in t.columns else NOT_RECORDED
                     for c in READING_LABELS}
    return out


def configuration_md(inputs: Inputs) -> tuple[str, str]:
    """``(summary line, section)``: which reading and network every runs table was computed
    under (from its columns), and whether that is today's code defaults. Tables on different
    configurations are not like for like; a claim that pools them says so here."""
    configs = table_configurations(inputs)
    if not configs:
        return "", ""
    today = _current_defaults()
    rows, off = [], []
    for name, values in configs.items():
        current = all(values[c] == today[c] for c in READING_LABELS)
        if not current and name not in EXTRA_TABLES:
            off.append(name)
        rows.append([f"`{name}`", *[values[c] for c in READING_LABELS], "yes" if current else "**no**"])
    rows.append(["*today's defaults*", *[today[c] for c in READING_LABELS], ""])
    table = md_table(["table", *READING_LABELS.values(), "on today's defaults"], rows)
    section = "\n".join([
        "## Configuration each table was computed under", "",
        "From the tables' own columns (every run records its slot timing, observation, network "
        "and the other choices the paper leaves open; `docs/readings.md` explains them). "
        f"\"{NOT_RECORDED}\" marks a table exported before those columns existed, i.e. before "
        "today's defaults were adopted: such a table is on an earlier configuration.", "",
        table])
    if off:
        line = (f"- Configuration: {len(off)} of the paper's runs tables are **not** on today's code "
                f"defaults ({', '.join(off)}); a claim that pools them with the others compares unlike "
                "runs (section \"Configuration each table was computed under\"). Rerun those stages "
                "(`dvc repro`).")
    else:
        line = "- Configuration: every runs table is on today's code defaults (" + ", ".join(
            f"{READING_LABELS[c]} {today[c]}" for c in ("slot_timing", "observation", "hidden", "batch_size")) + ")."
    return line, section


def tuning_md(studies: Iterable[TuningStudy]) -> str:
    """The tuning studies (seeds 100 and up, never the reported seeds;
    :func:`reports.load.load_tuning`): each one's ``about.md`` and its table. Empty if there
    are none."""
    studies = list(studies)
    if not studies:
        return ""
    lines = ["## Tuning studies (tuning seeds, not the figures' seeds)", "",
             "Each table: one row per configuration and algorithm, mean and per-seed evaluation "
             "SDC [Gbit], Jain index, training reward over the last 10% of episodes, the codebook "
             "beam hit rates against the slot's best and the geometric DFT beam (chance = 1/|W|) "
             "and the coverage part of the evaluation return; per-run rows in `runs.csv` beside "
             "it. Each study reruns with `python -m sweeps.studies run NAME` (`list` names them)."]
    for study in studies:
        lines += ["", f"### `{study.name}`", ""]
        if study.about is not None:
            lines += [study.about, ""]
        lines.append(frame_table(study.table.round(3)))
    return "\n".join(lines)


# -- the page -------------------------------------------------------------------------------

def render_report(sections: list[Section], claims: list[ClaimResult], inputs: Inputs,
                  prov: dict[str, str], findings: str = "",
                  tuning: Iterable[TuningStudy] = (), *, objective: ObjectiveResult | None = None,
                  variants: tuple[ObjectiveResult | None, dict[str, str]] | None = None,
                  diagnostics: dict | None = None, **bootstrap) -> str:
    """The REPORT.md text: pure function of the sections, claims, inputs, provenance, the
    hand-written ``findings`` (markdown, may be empty), the tuning studies, the objective
    section's result, the variants section's (its result and cited table paths) and the
    diagnostics' (None: section left out); ``bootstrap`` as given to the intervals (named in
    the provenance)."""
    counts = {v: sum(c.outcome == v for c in claims)
              for v in (stats.HOLDS, stats.FAILS, stats.UNRESOLVED, None)}
    unresolved = sorted({verdict_text(c) for c in claims if c.outcome == stats.UNRESOLVED})
    built = [s for s in sections if s.png]
    lines = ["# Reproduction report: UAV-enabled data collection via Rainbow learning", "",
             "Generated by `python -m reports.build` (stage `report` of `dvc.yaml`); do not edit "
             "by hand. The paper's figures are empty boxes, so there are no published numbers "
             "to match: this report checks the paper's qualitative claims against our runs.", "",
             "## Summary", "",
             f"- Figures built: {len(built)} of {len(sections)}.",
             f"- Paper claims: {counts[stats.HOLDS]} hold, {counts[stats.FAILS]} fail, "
             f"{counts[stats.UNRESOLVED]} not resolved"
             + (f" ({', '.join(unresolved)})" if unresolved else "")
             + f", {counts[None]} not evaluated (of {len(claims)}).",
             f"- Presets in the data: {_presets_line(inputs)}.",
             f"- Seeds: {_seeds_line(inputs)}."]
    config_line, config_section = configuration_md(inputs)
    if config_line:
        lines.append(config_line)
    if inputs.problems:
        lines.append("- Missing inputs: " + "; ".join(
            f"`{inputs.path(k)}` {v}" for k, v in inputs.problems.items()) + ".")
    if config_section:
        lines += ["", config_section]
    lines += ["", "## Where this reproduction disagrees with the paper", ""]
    dis = _disagreements(claims, inputs)
    lines += dis or ["- Nowhere: every claim of the paper holds on these runs."]
    if findings:
        lines += ["", "## Why: analysis of the disagreements", "",
                  f"*Written by hand in `reports/{FINDINGS}` from the evidence it cites; "
                  "included here verbatim.*", "", findings.strip()]
    diag = diagnostics_md(diagnostics)
    if diag:
        lines += ["", diag]
    section = objective_md(objective, {name: inputs.path(name) for name in inputs.tables})
    if section:
        lines += ["", section]
    if variants is not None:
        section = objective_md(variants[0], variants[1], variants=True)
        if section:
            lines += ["", section]
    studies = tuning_md(tuning)
    if studies:
        lines += ["", studies]
    lines += ["", "## Figures", ""]
    for s in sections:
        lines += [f"### {s.title}", ""]
        if not s.png:
            lines += [f"*`{s.name}.png` not built: {s.missing}.*", ""]
            continue
        caption, tables = section_md(s)
        lines += [f"![{s.name}]({s.png})", "", f"*{caption}*", ""]
        for heading, table in tables:
            lines += [f"{heading}:", "", table, ""]
    lines += [claims_md(claims), "", "## Provenance", "",
              f"- Presets: {_presets_line(inputs)}.",
              f"- Seeds: {_seeds_line(inputs)}.",
              f"- Runs: {_runs_line(inputs)}.",
              f"- Git commit: {prov['commit']}.",
              f"- Built: {prov['date']}.",
              f"- Packages: {prov['versions']}.",
              f"- Statistics: mean over seeds; {stats.METHOD_NOTE}, "
              f"{bootstrap.get('n_resamples', stats.N_RESAMPLES)} resamples, "
              f"`random_state={bootstrap.get('random_state', stats.RANDOM_STATE)}`; verdicts "
              f"from the intervals (section Paper claims).", ""]
    return "\n".join(lines)


def _presets_line(inputs: Inputs) -> str:
    if not inputs.presets:
        return "none (no runs tables)"
    if len(set(map(repr, inputs.presets.values()))) == 1:
        kept, dropped = next(iter(inputs.presets.values()))
        return f"{kept or 'unknown'} (every runs table)" + (
            f"; rows of {', '.join(dropped)} ignored" if dropped else "")
    parts = []
    for name, (kept, dropped) in inputs.presets.items():
        parts.append(f"{name}: {kept or 'unknown'}" + (f" (ignored: {', '.join(dropped)})"
                                                       if dropped else ""))
    return "; ".join(parts)


def _seeds_line(inputs: Inputs) -> str:
    parts = []
    for name in (*RUN_TABLES, "fig_training_history", "fig_trajectory_path"):
        t = inputs.get(name)
        if t is not None:
            seeds = sorted(int(s) for s in t["seed"].unique())
            parts.append(f"{name} {_ranges(seeds)}")
    return "; ".join(parts) if parts else "none"


def _runs_line(inputs: Inputs) -> str:
    tables = {name: inputs.get(name) for name in RUN_TABLES if inputs.get(name) is not None}
    if not tables:
        return "none"
    return (", ".join(f"{name} {len(t)}" for name, t in tables.items())
            + _distinct_runs(list(tables.values())))


def _distinct_runs(tables: list[pd.DataFrame]) -> str:
    """Figures share runs (fig_energy is fig_power's runs; the default point is in every sweep),
    so the per-figure counts overstate what was trained. Count the distinct ``run_key`` values
    and sum their train + eval seconds; each part only when every table has its columns."""
    columns = set.intersection(*(set(t.columns) for t in tables))
    if "run_key" not in columns:
        return ""
    runs = pd.concat(tables, ignore_index=True).drop_duplicates("run_key")
    text = f"; {len(runs)} distinct runs"
    if {"train_seconds", "eval_seconds"} <= columns:
        seconds = runs["train_seconds"] + runs["eval_seconds"]
        text += f", {seconds.sum() / 3600:.3g} core-hours of training and evaluation"
    return text


def _ranges(values: list[int]) -> str:
    if not values:
        return "none"
    out, start, prev = [], values[0], values[0]
    for v in [*values[1:], None]:
        if v is not None and v == prev + 1:
            prev = v
            continue
        out.append(str(start) if start == prev else f"{start}-{prev}")
        if v is not None:
            start = prev = v
    return ",".join(out)

"""Markdown of the report: number formatting, tables, the claims, the diagnostics, the page.

Pure functions: tables and results in, markdown text out; nothing reads files or draws.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from uavdc.algorithms import algorithm_label, order_algorithms

from . import aggregate as agg
from . import stats
from .claims import ClaimResult
from .load import EXTRA_TABLES, RUN_TABLES, Inputs
from .objective import objective_md

__all__ = ["Section", "num", "md_table", "cell", "summary_table", "metrics_table", "frame_table",
           "diagnostics_md", "claims_md", "render_report", "configuration_md", "table_configurations",
           "FINDINGS", "READING_LABELS"]

@dataclass
class Section:
    """One figure of the report: its PNG (None if not built), caption and tables."""
    name: str
    title: str
    png: str | None = None
    caption: str = ""
    tables: list[tuple[str, str]] = field(default_factory=list)
    """(heading, markdown table)"""
    missing: str = ""
    """why the figure was not built"""


READING_LABELS = {"slot_timing": "slot timing", "observation": "observation", "hidden": "trunk",
                  "batch_size": "batch", "omega": "omega", "fixed_beams": "FBS beams",
                  "codebook_size": "codebook size (0 = M)"}
"""the reading columns of the runs tables (``sweeps.export.READING_COLUMNS``), as the report
names them"""
NOT_RECORDED = "not recorded"


def _current_defaults() -> dict[str, str]:
    """The reading columns' values at today's code defaults: what the export writes for a run
    made at them (``sweeps.export.default_readings``), read the way a table's columns are."""
    from sweeps.export import default_readings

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


FINDINGS = "findings.md"
"""hand-written analysis beside REPORT.md (``<out>/findings.md``), included verbatim: why a
claim fails, with the evidence; the generated parts never interpret, this file does"""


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


def cell(row: pd.Series, scale: float) -> str:
    mean = num(row["mean"] / scale)
    if not np.isfinite(row["ci_low"]):
        return f"{mean} (n={int(row['n_seeds'])}, no CI)"
    return (f"{mean} [{num(row['ci_low'] / scale)}, {num(row['ci_high'] / scale)}] "
            f"(n={int(row['n_seeds'])})")


def summary_table(summary: pd.DataFrame, x: str | None, scale: float, x_label: str) -> str:
    """Rows: grid values of ``x`` (or one row); columns: algorithms; cells mean [CI] (n)."""
    algs = order_algorithms(summary["algorithm"])
    keys = sorted(summary[x].unique()) if x else [None]
    rows = []
    for k in keys:
        sub = summary if x is None else summary[summary[x] == k]
        by_alg = {a: r for a, r in zip(sub["algorithm"], (r for _, r in sub.iterrows()))}
        rows.append([num(k) if x else "–",
                     *[cell(by_alg[a], scale) if a in by_alg else "–" for a in algs]])
    return md_table([x_label, *[algorithm_label(a) for a in algs]], rows)


def metrics_table(runs: pd.DataFrame, column: str = "algorithm",
                   order: Sequence[str] | None = None, **bootstrap) -> str:
    """Rows: SDC, EE, Jain (SI-scaled units); columns: the values of ``column`` (algorithms by
    default, in ``order``); cells mean [CI] (n)."""
    if order is None:
        order = order_algorithms(runs[column])
    labels = map(algorithm_label, order) if column == "algorithm" else order
    rows = []
    for metric, unit in (("sdc", "bit"), ("energy_efficiency", "bit/J"), ("jain", "")):
        s = agg.seed_summary(runs, [column], metric, **bootstrap)
        scale, scaled = agg.si_scale(s["mean"], unit) if unit else (1.0, "-")
        by = {a: r for a, r in zip(s[column], (r for _, r in s.iterrows()))}
        rows.append([f"{metric} [{scaled}]",
                     *[cell(by[a], scale) if a in by else "–" for a in order]])
    return md_table(["metric", *labels], rows)


def frame_table(df: pd.DataFrame) -> str:
    return md_table(list(df.columns), [list(r) for r in df.itertuples(index=False)])


def diagnostics_md(inputs: Inputs, **bootstrap) -> str:
    """The diagnostic tables of ``python -m sweeps.diagnostics`` (empty if none was run)."""
    training = inputs.get("fig_training")  # its M is the default scenario's
    default_m = int(training["M"].iloc[0]) if training is not None and "M" in training else None
    parts = [_codebook_md(inputs.get("diag_codebook"), default_m, inputs.path("diag_codebook"),
                          **bootstrap),
             _alo_beams_md(inputs.get("diag_alo_beams"), inputs.path("diag_alo_beams"),
                           **bootstrap)]
    return "\n\n".join(p for p in parts if p)


def _codebook_md(diag: pd.DataFrame | None, default_m: int | None, source: str,
                 **bootstrap) -> str:
    if diag is None:
        return ""
    order = list(dict.fromkeys(diag["variant"]))  # the order the diagnostic wrote them in
    if default_m is None or not (diag["M"] == default_m).any():
        default_m = int(diag["M"].iloc[0])
    main = diag[diag["M"] == default_m]
    out = [
        "## Diagnostic: one flight, five families of beams", "",
        f"Generated from `{source}` (`python -m sweeps.diagnostics codebook`, "
        "stage `diagnostics`): the greedy reference's flight (nearest unserved GN, full power; "
        "random flight for the last column) on the default scenario, so that only the receive "
        "beams differ; no training, 10 evaluation episodes per layout seed on the fading a "
        "training run of that seed is evaluated on (so the MMSE column is the `greedy` reference "
        "of `fig_training`); mean [95% CI] (n = seeds). `aimed from q[n]`: each GN's DFT beam "
        "is the one nearest its geometric direction from where the slot's move ends, i.e. where "
        "the GNs transmit; `aimed from q[n-1]`: from where the UAV was when the beams were "
        f"chosen. Both are heuristics, not bounds. M = {default_m}:", "",
        metrics_table(main, "variant", order, **bootstrap)]
    if diag["M"].nunique() > 1:
        rows = []
        scale, unit = agg.si_scale(diag["sdc"], "bit")
        for m, grp in diag.groupby("M", sort=True):
            s = agg.seed_summary(grp, ["variant"], "sdc", **bootstrap).set_index("variant")
            rows.append([str(int(m)), *[cell(s.loc[v], scale) if v in s.index else "–"
                                        for v in order]])
        out += ["", f"The same SDC [{unit}] against the number of antennas M:", "",
                md_table(["M", *order], rows)]
    return "\n".join(out)


def _alo_beams_md(diag: pd.DataFrame | None, source: str, **bootstrap) -> str:
    if diag is None:
        return ""
    order = list(dict.fromkeys(diag["variant"]))
    own = diag[diag["variant"] == order[0]]  # acting as trained: the policy's own beam picks
    chance = float(own["chance"].iloc[0])
    seeds = ", ".join(str(int(s)) for s in sorted(own["seed"].unique()))
    out = [
        "## Diagnostic: the codebook learners' own flights with their beams replaced", "",
        f"Generated from `{source}` (`python -m sweeps.diagnostics alo_beams`, "
        f"stage `diag_alo`): ALO and DDQN-ALO trained exactly as in `fig_training` (seeds "
        f"{seeds}; the diagnostic checks that re-evaluating each policy reproduces its run's own "
        "evaluation SDC), then evaluated on the same fading with their beam branches kept or "
        "replaced, their moves and powers their own; mean [95% CI] (n = seeds)."]
    for alg in order_algorithms(diag["algorithm"]):
        out += ["", f"{algorithm_label(alg)}:", "",
                metrics_table(diag[diag["algorithm"] == alg], "variant", order, **bootstrap)]
    out += ["", f"How often a policy's own beam pick (acting as trained) for a GN that transmits "
            f"is the DFT beam nearest its direction from q[n], where it transmits, or from the other "
            f"end of the slot's move (q[n-1] when the move comes first, q[n+1] when it comes after; chance "
            f"{chance:.1%}; within one index {3 * chance:.1%}):", "",
            md_table(["algorithm", "seed", "transmissions", "pick = q[n] beam",
                       "pick = other end's beam", "pick within 1 of q[n] beam"],
                      [[algorithm_label(r.algorithm), str(int(r.seed)), int(r.transmissions),
                        f"{r.pick_is_qn_beam:.1%}", f"{r.pick_is_other_end_beam:.1%}",
                        f"{r.pick_within_1_of_qn:.1%}"] for r in own.itertuples()])]
    return "\n".join(out)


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
                         [[str(c.number), c.statement, f"**{c.verdict}**"] for c in claims]))
    for c in claims:
        out += ["", f"### Claim {c.number}: {c.verdict}", "", f"> {c.statement}", "",
                f"**Rule.** {c.rule}", "", f"**Result.** {c.explanation}", ""]
        if not c.numbers.empty:
            table = frame_table(c.numbers)
            if len(c.numbers) > 12:
                out += ["<details><summary>The numbers "
                        f"({len(c.numbers)} rows)</summary>", "", table, "", "</details>"]
            else:
                out.append(table)
    return "\n".join(out)


def _disagreements(claims: list[ClaimResult], inputs: Inputs) -> list[str]:
    lines = []
    for c in claims:
        if c.outcome == stats.FAILS:
            lines.append(f"- **Claim {c.number} does not hold here.** {c.statement} "
                         f"Our data: {c.explanation}.")
    for c in claims:
        if c.outcome == stats.UNRESOLVED:
            lines.append(f"- Claim {c.number} is {c.verdict}: {c.statement} Our data: "
                         f"{c.explanation}.")
    for c in claims:
        if c.outcome is None:
            lines.append(f"- Claim {c.number} could not be evaluated: {c.explanation}.")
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


def tuning_md(tuning_dir: Path) -> str:
    """The tuning studies (seeds 100 and up, never the reported seeds): for every folder of
    ``tuning_dir`` holding a ``summary.csv`` (made by ``results/tuning/collect.py``), its
    ``about.md`` (what was varied, on which commit) and the table. Empty if there are none."""
    studies = sorted(p.parent for p in Path(tuning_dir).glob("*/summary.csv"))
    if not studies:
        return ""
    lines = ["## Tuning studies (tuning seeds, not the figures' seeds)", "",
             "Each table: one row per configuration and algorithm, mean and per-seed evaluation "
             "SDC [Gbit], Jain index, training reward over the last 10% of episodes, the codebook "
             "beam hit rates against the slot's best and the geometric DFT beam (chance = 1/|W|) "
             "and the coverage part of the evaluation return; per-run rows in `runs.csv` beside "
             "it. Commands: `results/tuning/run_study4.sh`."]
    for study in studies:
        about = study / "about.md"
        table = pd.read_csv(study / "summary.csv")
        lines += ["", f"### `{study.name}`", ""]
        if about.is_file():
            lines += [about.read_text(encoding="utf-8").strip(), ""]
        lines.append(frame_table(table.round(3)))
    return "\n".join(lines)


def render_report(sections: list[Section], claims: list[ClaimResult], inputs: Inputs,
                  prov: dict[str, str], findings: str = "", tuning: str = "", **bootstrap) -> str:
    """The REPORT.md text: pure function of the sections, claims, inputs, provenance and the
    hand-written ``findings`` (markdown, may be empty); ``bootstrap`` as given to the
    intervals (named in the provenance)."""
    counts = {v: sum(c.outcome == v for c in claims)
              for v in (stats.HOLDS, stats.FAILS, stats.UNRESOLVED, None)}
    unresolved = sorted({c.verdict for c in claims if c.outcome == stats.UNRESOLVED})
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
    diag = diagnostics_md(inputs)
    if diag:
        lines += ["", diag]
    objective = objective_md(inputs.tables, {name: inputs.path(name) for name in inputs.tables},
                             **bootstrap)
    if objective:
        lines += ["", objective]
    if tuning:
        lines += ["", tuning]
    lines += ["", "## Figures", ""]
    for s in sections:
        lines += [f"### {s.title}", ""]
        if not s.png:
            lines += [f"*`{s.name}.png` not built: {s.missing}.*", ""]
            continue
        lines += [f"![{s.name}]({s.png})", "", f"*{s.caption}*", ""]
        for heading, table in s.tables:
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



"""Build the report: ``python -m reports.build [--results DIR] [--out DIR]``.

Reads the sweep export (``<results>/*.csv`` or ``<results>/paper/*.csv``; our labelled variants
from ``<results>/variants/``) and writes ``<out>/figures/*.png``, ``<out>/tables/*.csv`` (the
per-point tables the page links to) and ``<out>/REPORT.md``. Any input may be missing: what
exists is built, what is missing is listed. Every table is checked first (:mod:`reports.checks`):
one that fails stops the build with one line naming the table, the row and the column, exit
status 1, and nothing written. The same tables give the same bytes: the bootstrap seed is fixed
and PNGs carry no timestamp or version metadata (REPORT.md differs only in its provenance;
``SOURCE_DATE_EPOCH`` fixes the date). Defaults are resolved from the project root, not the
working directory.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402  (after the backend is chosen)
import seaborn as sns  # noqa: E402

from uavdc.algorithms import EXTRA_ALGORITHMS  # noqa: E402
from uavdc.provenance import build_date, format_versions, git, git_commit, package_versions  # noqa: E402

from .checks import TableError  # noqa: E402
from .claims import claims_table, evaluate_claims  # noqa: E402
from .diagnostics import diagnostics_data  # noqa: E402
from .load import INPUTS, ROOT, find_results_dir, load_code_drift, load_results, load_tuning  # noqa: E402
from .objective import objective_result  # noqa: E402
from .render import (  # noqa: E402
    FINDINGS,
    claim_table,
    inner_loop_csv,
    objective_csv,
    objective_view,
    page_context,
    render_report,
    sweep_csv,
    tuning_table,
    write_tables,
)
from .sections import BUILDERS, comparison_figures, training_window  # noqa: E402
from .specs import FIGURE_SPECS, FIGURES  # noqa: E402

__all__ = ["ROOT", "FIGURES", "INPUTS", "load_results", "training_window", "build",
           "draw_figures", "figure_style", "provenance", "main"]

VARIANTS_DIR = "variants"
"""``<results>/variants/``: our labelled variants' sweeps on the evaluation seeds (stage
``variants`` of ``dvc.yaml``), a section of their own"""

REPORT_PACKAGES = ("uavdc", "numpy", "scipy", "pandas", "matplotlib", "seaborn", "torch",
                   "mlflow", "dvc")
"""package versions the report's provenance lists"""

_RC = {"svg.hashsalt": "uavdc", "figure.max_open_warning": 0}


def provenance(root: Path = ROOT, outputs: Sequence[Path] = ()) -> dict[str, str]:
    """Commit, date (UTC; ``SOURCE_DATE_EPOCH`` if set) and package versions. The commit is
    marked as having uncommitted changes when a tracked file other than ``outputs`` (this
    build's own figures, tables and page, which ``dvc repro`` deletes before it rebuilds them)
    differs from it."""
    commit = git_commit(root)
    if commit:
        inside = [Path(o).resolve() for o in outputs if Path(o).resolve().is_relative_to(Path(root).resolve())]
        excludes = [f":(exclude){o.relative_to(Path(root).resolve()).as_posix()}" for o in inside]
        status = git("status", "--porcelain", "--untracked-files=no", "--", ".", *excludes, root=root)
        if status:
            commit += " (with uncommitted changes to tracked files)"
    return {"commit": commit or "unknown (no git repository)", "date": build_date(),
            "versions": format_versions(package_versions(REPORT_PACKAGES))}


@contextlib.contextmanager
def figure_style() -> Iterator[None]:
    """The style every figure of the report is drawn in."""
    with plt.rc_context(_RC), sns.axes_style("whitegrid"), sns.plotting_context("notebook", 0.9):
        yield


def draw_figures(results_dir: Path, tables: Iterable[str] | None = None,
                 figures_dir: Path | None = None, **bootstrap) -> list[Path]:
    """Draw the report's figures that read one of ``tables`` (every figure if None) as the report
    draws them, into ``figures_dir`` (default: beside the tables); return the PNGs written. The
    sweep CLI calls this on the tables it exported."""
    results_dir = Path(results_dir)
    figures_dir = results_dir if figures_dir is None else Path(figures_dir)
    wanted = None if tables is None else set(tables)
    specs = [s for s in FIGURE_SPECS if wanted is None or s.table in wanted]
    if not specs:
        return []
    figures_dir.mkdir(parents=True, exist_ok=True)
    inputs = load_results(results_dir)
    with figure_style():
        sections = [BUILDERS[spec.kind](spec, inputs, figures_dir, **bootstrap) for spec in specs]
    return [figures_dir / f"{s.name}.png" for s in sections if s.png is not None]


def build(results_dir: Path = ROOT / "results", out_dir: Path = ROOT / "reports",
          tuning_dir: Path = ROOT / "results" / "tuning", **bootstrap) -> Path:
    """Write ``<out_dir>/figures/*.png``, ``<out_dir>/tables/*.csv`` and ``<out_dir>/REPORT.md``;
    return the report path. ``bootstrap``: ``n_resamples``, ``confidence``, ``random_state`` of
    every interval. A PNG or CSV of those folders that this build did not write is removed, so
    they always match the report."""
    results_dir, out_dir = Path(results_dir), Path(out_dir)
    prov = provenance(ROOT, [out_dir / "figures", out_dir / "tables", out_dir / "REPORT.md"])
    inputs = load_results(results_dir)                       # every check before any output
    variants_dir = find_results_dir(results_dir) / VARIANTS_DIR   # beside the tables read
    v_inputs = load_results(variants_dir, algorithms=False) if variants_dir.is_dir() else None
    studies = load_tuning(tuning_dir)
    code_drift = load_code_drift(results_dir)
    figures_dir = out_dir / "figures"
    figures_dir.mkdir(parents=True, exist_ok=True)
    claims = evaluate_claims(inputs.tables, **bootstrap)
    objective = objective_result(inputs.tables, **bootstrap)
    variants = objective_result(v_inputs.tables, EXTRA_ALGORITHMS, **bootstrap) if v_inputs else None
    preset = next((k for k, _ in inputs.presets.values() if k), None)
    with figure_style():
        sections = [BUILDERS[spec.kind](spec, inputs, figures_dir, **bootstrap) for spec in FIGURE_SPECS]
        cmp_main = comparison_figures(objective, figures_dir, preset)
        cmp_variants = comparison_figures(variants, figures_dir, preset)
    drawn = {Path(p).name for p in (*[s.png for s in sections if s.png], *cmp_main.values(), *cmp_variants.values())}
    for png in figures_dir.glob("*.png"):
        if png.name not in drawn:
            png.unlink()
    tables = {s.name: sweep_csv(s) for s in sections if s.png and s.kind == "sweep"}
    tables.update({s.name: inner_loop_csv(s) for s in sections if s.png and s.kind == "inner_loop"})
    tables["claims_comparisons"] = claims_table(claims)
    if claims[1].parts is not None and not claims[1].parts.empty:
        tables["claim_2_points"] = claim_table(claims[1])
    for name, result in (("objective_points", objective), ("variants_points", variants)):
        if result is not None and not result.table.empty:
            tables[name] = objective_csv(result)
    links = write_tables(out_dir, tables)
    findings_path = out_dir / FINDINGS
    findings = findings_path.read_text(encoding="utf-8") if findings_path.is_file() else ""

    def link(path: Path) -> str:
        return Path(os.path.relpath(Path(path).resolve(), out_dir.resolve())).as_posix()

    context = page_context(
        sections, claims, inputs, prov, findings,
        tuning_table(studies, link) if studies else "",
        objective=objective_view(objective, inputs, cmp_main, links.get("objective_points")),
        variants=objective_view(variants, v_inputs, cmp_variants, links.get("variants_points")),
        diagnostics=diagnostics_data(inputs, **bootstrap), links=links, code_drift=code_drift, **bootstrap)
    report = out_dir / "REPORT.md"
    report.write_text(render_report(context), encoding="utf-8")
    return report


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m reports.build", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Build the report (REPORT.md, figures/, tables/) from the sweep export.",
        epilog="Every table is checked before it is summarised: its columns and types, a partly written\n"
               "last line, and one row per grid point x algorithm x seed. A truncated or garbled table is\n"
               "refused with one line naming the table, the row and the column (exit status 1, nothing\n"
               "written); a complete table with fewer seeds, grid points or algorithms than its preset is\n"
               "built and listed as such in the report's summary.")
    parser.add_argument("--results", type=Path, default=ROOT / "results" / "paper",
                        help="folder with the sweep export *.csv, or a folder whose paper/ "
                             "subfolder has it (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=ROOT / "reports",
                        help="writes OUT/REPORT.md, OUT/figures/*.png and OUT/tables/*.csv (default: %(default)s)")
    parser.add_argument("--tuning", type=Path, default=ROOT / "results" / "tuning",
                        help="folder whose <study>/summary.csv tables the report lists as tuning "
                             "studies (default: %(default)s; a missing folder lists none)")
    args = parser.parse_args(argv)
    if not args.results.is_dir():
        parser.error(f"--results={args.results}: not a folder")  # exit status 2
    try:
        report = build(args.results, args.out, args.tuning)
    except TableError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"wrote {report}, {report.parent / 'figures'} and {report.parent / 'tables'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

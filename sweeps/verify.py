"""``uavdc-verify TABLE [--sample N | --rows I ...]``: rerun rows of a results table and compare.

A row of a per-run table (``results/<preset>/<figure>.csv``) records its run's whole
configuration: algorithm, seed, preset and grid point ``M, P_max, K``; the ``--set`` overrides of a
preset ``<name>-<hash>``, which the table does not record, are given again and must hash to the
label. The chosen rows are trained and evaluated again (:func:`uavdc.training.run_stack`, the
seeds of one configuration as one stack: a seed's numbers do not depend on its stack) and every
metric column, timings aside, is compared with the table: identical means equal as float64 (the
export writes each float in its shortest round-trip form, so a cell parses to the float the run
logged; an empty cell matches a metric the rerun does not have either, such as a non-codebook
run's beam hit rates).

Exit status: 0 when every chosen row is identical, 1 when a row changed or its rerun failed, 2
for bad input, reported in one line before any work.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uavdc.algorithms import get_algorithm
from uavdc.config import get_preset
from uavdc.overrides import apply_overrides, parse_overrides, preset_label, preset_name
from uavdc.provenance import git_commit, git_dirty
from uavdc.training import run_stack

from .export import EVAL_COLUMNS
from .figures import GRID_COLUMNS
from .jobs import Job

__all__ = ["CONFIG_COLUMNS", "METRIC_COLUMNS", "SAMPLE_SEED", "RowRun", "read_table", "choose_rows", "rebuild_rows",
           "rerun", "main"]

CONFIG_COLUMNS = ("algorithm", "seed", "preset", "M", "P_max", "K")
"""what a rerun is rebuilt from (every table must have them)"""
METRIC_COLUMNS = ("sdc", "energy_efficiency", "jain", *EVAL_COLUMNS)
"""the evaluation means compared (``sdc`` is required, the others where the table has them)"""
PROVENANCE_COLUMNS = ("fingerprint", "commit", "git_commit")
"""printed beside a row's verdict where the table has them"""
SAMPLE_SEED = 0
"""default seed of ``--sample``'s draw"""


@dataclass
class RowRun:
    """One chosen row: what it records and, after :func:`rerun`, what the code computes now."""

    index: int
    """0-based data row (line ``index + 2`` of the file)"""
    job: Job
    cells: dict[str, str]
    """the row (:func:`read_table`)"""
    recorded: dict[str, float | None]
    """metric -> the cell's float64 (None: empty)"""
    seconds: float | None
    """the recorded train + eval seconds (None: not recorded)"""
    recomputed: dict[str, float | None] | None = None
    error: str | None = None

    @property
    def run_key(self) -> str | None:
        return self.cells.get("run_key") or None

    def changed(self) -> list[str]:
        """The metrics whose recomputed value is not the recorded one (all if the rerun failed)."""
        return [m for m, value in self.recorded.items() if self.recomputed is None or value != self.recomputed[m]]


def _point(job: Job) -> str:
    return ", ".join(f"{column}={value:g}" for column, value in job.grid_point.items())


# -- input -----------------------------------------------------------------------------------

def read_table(path: Path) -> list[dict[str, str]]:
    """The rows of a per-run table, column -> the cell as written (stripped)."""
    if not path.is_file():
        raise ValueError("is not a file" if path.exists() else "no such file")
    try:
        with path.open(newline="") as f:
            lines = list(csv.reader(f))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"not a CSV table ({type(exc).__name__}: {exc})") from None
    if not lines or not lines[0]:
        raise ValueError("empty (no header line)")
    header, *lines = lines
    missing = [c for c in (*CONFIG_COLUMNS, "sdc") if c not in header]
    if missing:
        raise ValueError(f"no column(s) {', '.join(missing)}: uavdc-verify reruns per-run tables "
                         f"(<figure>.csv, columns {', '.join(CONFIG_COLUMNS)}, sdc, ...)")
    for i, cells in enumerate(lines):
        if len(cells) != len(header):
            raise ValueError(f"row {i} (line {i + 2}) has {len(cells)} fields, the header {len(header)} "
                             "(a partly written or garbled line)")
    if not lines:
        raise ValueError("no rows")
    return [dict(zip(header, map(str.strip, cells))) for cells in lines]


def choose_rows(n: int, *, rows: Sequence[str] | None = None, sample: str | int | None = None,
                sample_seed: int = SAMPLE_SEED) -> list[int]:
    """The chosen row indices, sorted: ``rows`` (``["3", "7,9", "10-12"]``), or ``sample`` rows
    drawn without replacement by ``numpy.random.default_rng(sample_seed)``, or every row."""
    if rows is None and sample is None:
        return list(range(n))
    if rows is None:
        try:
            k = int(sample)
        except (TypeError, ValueError):
            k = 0
        if isinstance(sample, bool) or not 1 <= k <= n:
            raise ValueError(f"--sample={sample!r}: must be an integer in 1..{n} (the table's rows)")
        return sorted(np.random.default_rng(sample_seed).choice(n, size=k, replace=False).tolist())
    chosen: set[int] = set()
    for token in filter(None, (t.strip() for item in rows for t in item.split(","))):
        lo, dash, hi = token.partition("-")
        try:
            span = range(int(lo), int(hi) + 1) if dash else [int(lo)]
        except ValueError:
            raise ValueError(f"--rows {token!r}: expected 0-based row indices or ranges, "
                             "e.g. --rows 0 5 10-12") from None
        if not span:
            raise ValueError(f"--rows {token!r}: an empty range")
        outside = [i for i in span if not 0 <= i < n]
        if outside:
            raise ValueError(f"--rows {outside[0]}: out of range; the table has {n} rows (0..{n - 1})")
        chosen.update(span)
    if not chosen:
        raise ValueError("--rows: give at least one row index, e.g. --rows 0 5 10-12")
    return sorted(chosen)


def _cell(row: dict[str, str], column: str, kind: type) -> int | float:
    try:
        value = kind(row[column])
    except ValueError:
        raise ValueError(f"{column}={row[column]!r} is not {kind.__name__}") from None
    if kind is float and not math.isfinite(value):
        raise ValueError(f"{column}={row[column]!r} is not a finite number")
    return value


def rebuild_rows(rows: Sequence[dict[str, str]], chosen: Sequence[int], overrides: dict[str, object]) -> list[RowRun]:
    """The configuration of each chosen row: its preset's, with ``overrides`` (``--set``, parsed)
    and its grid point put in; ``ValueError`` naming the row and the column of a bad value."""
    out = []
    for i in chosen:
        row = rows[i]
        label = row["preset"]
        name = preset_name(label)   # a preset label <name>-<hash>: made with --set
        modified = name != label
        try:
            if modified and not overrides:
                raise ValueError(f"preset={label!r} was made with --set overrides the table does not record; give "
                                 "them again (--set FIELD=VALUE, as the sweep or study had them)")
            if overrides and not modified:
                raise ValueError(f"preset={label!r} was made without --set overrides; drop --set")
            if preset_label(name, overrides) != label:
                raise ValueError(f"preset={label!r}, but these --set overrides make {preset_label(name, overrides)!r}: "
                                 "not the ones the table was made with")
            preset = get_preset(name)
            algorithm = get_algorithm(row["algorithm"]).name
            seed = _cell(row, "seed", int)
            if seed < 0:
                raise ValueError(f"seed={seed}: must be >= 0")
            grid = {field: _cell(row, column, float if column == "P_max" else int)
                    for field, column in GRID_COLUMNS.items()}
            scenario, agent = apply_overrides(preset.scenario, preset.agent, overrides)
            scenario = scenario.replace(**grid)
            recorded = {m: _cell(row, m, float) if row[m] else None for m in METRIC_COLUMNS if m in row}
            timings = [c for c in ("train_seconds", "eval_seconds") if c in row]
            seconds = sum(_cell(row, c, float) for c in timings) if timings and all(row[c] for c in timings) else None
        except ValueError as exc:
            raise ValueError(f"row {i} (line {i + 2}): {exc}") from None
        out.append(RowRun(i, Job(algorithm, scenario, agent, seed, label, figures=()), row, recorded, seconds))
    return out


# -- rerun and report ------------------------------------------------------------------------

def rerun(stacks: Sequence[Sequence[RowRun]]) -> None:
    """Train and evaluate each stack's runs (one configuration, its seeds) again and fill in
    ``recomputed``, or ``error`` (the seed's, or the stack's); a line per stack."""
    for n, stack in enumerate(stacks, start=1):
        job = stack[0].job
        seeds = list(dict.fromkeys(r.job.seed for r in stack))
        print(f"[{n}/{len(stacks)}] {job.algorithm}, seed(s) {', '.join(map(str, seeds))}, {_point(job)} ...",
              end="", flush=True)
        t0 = time.perf_counter()
        try:
            results = dict(zip(seeds, run_stack(job.algorithm, job.scenario, job.agent, seeds)))
        except Exception as exc:  # noqa: BLE001 - a failed rerun is a row that did not reproduce
            results = dict.fromkeys(seeds, exc)
        print(f" {time.perf_counter() - t0:.1f} s", flush=True)
        for r in stack:
            result = results[r.job.seed]
            if isinstance(result, Exception):
                r.error = f"{type(result).__name__}: {result}"
                continue
            means = {m: result["eval"].get(m) for m in r.recorded}   # a non-finite mean: an empty cell
            r.recomputed = {m: v if v is not None and math.isfinite(v) else None for m, v in means.items()}


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s" if seconds >= 1 else "under 1 s"
    minutes, s = divmod(round(seconds), 60)
    return f"{minutes // 60} h {minutes % 60} min" if minutes >= 60 else f"{minutes} min {s} s"


def _indices(indices: Sequence[int], most: int = 12) -> str:
    shown = ", ".join(map(str, indices[:most]))
    return shown + (f", ... ({len(indices)} in all)" if len(indices) > most else "")


def _plan(runs: Sequence[RowRun], n_stacks: int, heading: str) -> str:
    learners = sum(get_algorithm(r.job.algorithm).learner is not None for r in runs)
    lines = [heading, f"  {len(runs)} run(s) in {n_stacks} stack(s): {learners} trained, "
                      f"{len(runs) - learners} heuristic (evaluation only)"]
    if any(r.seconds is None for r in runs):
        lines.append("  expected time: unknown (the table records no compute seconds for some rows)")
    else:
        expected = _duration(sum(r.seconds for r in runs))
        lines.append(f"  expected time: {'' if expected.startswith('under') else 'about '}{expected} (the rows' "
                     "recorded compute seconds, on the machine and under the load that made the table)")
    differ = [r.index for r in runs if r.run_key and r.run_key != r.job.run_key]
    if differ:
        lines.append(f"  configuration: {len(differ)} row(s) rebuild to another run key than recorded "
                     f"(rows {_indices(differ)}): their configuration today is not the one recorded, "
                     "or what a run key hashes changed")
    elif any(r.run_key for r in runs):
        lines.append("  configuration: every row's rebuilt configuration has the run key the row records")
    if commit := git_commit():
        lines.append(f"  code: commit {commit[:12]}{' with uncommitted changes' if git_dirty() else ''}")
    return "\n".join(lines)


def _difference(recorded: float | None, value: float | None) -> str:
    if recorded == value:
        return "0"
    if recorded is None or value is None:
        return "recomputed empty" if value is None else "recorded empty"
    rel = f" ({(value - recorded) / abs(recorded):+.2e} rel.)" if recorded else ""
    return f"{value - recorded:+.6g}{rel}"


def _report(run: RowRun) -> str:
    verdict = "FAILED" if run.error else ("CHANGED" if run.changed() else "identical")
    provenance = "".join(f", {c} {run.cells[c]}" for c in PROVENANCE_COLUMNS if run.cells.get(c))
    job = run.job
    lines = [f"row {run.index} (line {run.index + 2}): {job.algorithm}, seed {job.seed}, {_point(job)}, "
             f"preset {job.preset}: {verdict}{provenance}"]
    if run.run_key:
        lines.append(f"  run key: recorded {run.run_key[:12]}, rebuilt configuration {job.run_key[:12]} "
                     + ("(the same)" if job.run_key == run.run_key else "(differs)"))
    if run.error:
        return "\n".join([*lines, f"  rerun failed: {run.error}"])
    table = [("metric", "recorded", "recomputed", "difference")]
    for m, recorded in run.recorded.items():
        value = run.recomputed[m]
        if recorded is not None or value is not None:   # else a metric this run does not have
            table.append((m, run.cells[m] or "(empty)", "(empty)" if value is None else repr(value),
                          _difference(recorded, value)))
    widths = [max(map(len, column)) for column in zip(*table)]
    lines += ["  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip() for row in table]
    return "\n".join(lines)


def _verdict(runs: Sequence[RowRun]) -> tuple[str, int]:
    changed = [r for r in runs if not r.error and r.changed()]
    failed = [r for r in runs if r.error]
    if not changed and not failed:
        return f"verdict: REPRODUCED: all {len(runs)} row(s) identical (every metric the float64 the table records)", 0
    parts = []
    for r in changed:   # the largest relative difference: how far from float rounding the change is
        rel = [abs(r.recomputed[m] - r.recorded[m]) / abs(r.recorded[m]) for m in r.changed()
               if r.recorded[m] and r.recomputed[m] is not None]
        largest = f"; largest relative difference {max(rel):.2g}" if rel else ""
        parts.append(f"row {r.index} ({', '.join(r.changed())}{largest})")
    parts += [f"row {r.index} (rerun failed)" for r in failed]
    return (f"verdict: NOT REPRODUCED: {len(changed)} of {len(runs)} row(s) changed, {len(failed)} failed: "
            + "; ".join(parts)), 1


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own adds the usage)
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = _Parser(prog="uavdc-verify", description=__doc__.split("\n\n")[0],
                     epilog="Examples:\n  uavdc-verify results/paper/fig_antenna.csv --sample 3\n"
                            "  python -m sweeps.verify results/smoke/fig_jain.csv --rows 0 2-3\n\n"
                            "Exit status: 0 every chosen row identical, 1 a row changed or failed, 2 bad input.",
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("table", type=Path, metavar="TABLE", help="a per-run table, e.g. results/paper/fig_antenna.csv")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--sample", metavar="N",
                       help="rerun N rows drawn at random (reproducibly: --sample-seed); default: every row")
    which.add_argument("--rows", nargs="+", metavar="I",
                       help="rerun these rows: 0-based data-row indices (line I+2 of the file) or ranges, "
                            "e.g. --rows 0 5 10-12")
    parser.add_argument("--sample-seed", type=int, default=SAMPLE_SEED, metavar="S",
                        help="seed of --sample's draw (default: %(default)s)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
                        help="the --set overrides of a table whose preset is <name>-<hash> (a sweep or study "
                             "made with --set), as they were given there (repeatable)")
    parser.add_argument("--dry-run", action="store_true", help="print what would run, and how long, then stop")
    args = parser.parse_args(argv)
    try:
        rows = read_table(args.table)
        chosen = choose_rows(len(rows), rows=args.rows, sample=args.sample, sample_seed=args.sample_seed)
        runs = rebuild_rows(rows, chosen, parse_overrides(args.overrides))
    except ValueError as exc:
        message = str(exc) if str(exc).startswith("--") else f"table={args.table}: {exc}"
        parser.exit(2, f"{parser.prog}: error: {message}\n")
    stacks: dict[tuple, list[RowRun]] = {}
    for r in runs:   # one stack per configuration
        stacks.setdefault((r.job.algorithm, r.job.scenario, r.job.agent), []).append(r)
    how = (f"sample of {len(runs)}, seed {args.sample_seed}: rows {_indices(chosen)}" if args.sample is not None else
           f"rows {_indices(chosen)}" if args.rows is not None else "every row")
    print(_plan(runs, len(stacks), f"verify {args.table}: {len(runs)} of {len(rows)} rows ({how})"), flush=True)
    if args.dry_run:
        return 0
    t0 = time.perf_counter()
    try:
        rerun(list(stacks.values()))
    except KeyboardInterrupt:
        print(f"\n{parser.prog}: interrupted after {_duration(time.perf_counter() - t0)}; no verdict", file=sys.stderr)
        return 130
    print()
    for run in runs:
        print(_report(run) + "\n")
    verdict, status = _verdict(runs)
    print(f"{verdict} [{_duration(time.perf_counter() - t0)}]")
    return status


if __name__ == "__main__":
    sys.exit(main())

"""``uavdc-verify TABLE [--sample N | --rows I ...]``: rerun rows of a results table and compare.

A row of a per-run table (``results/<preset>/<figure>.csv``, :data:`sweeps.export.RESULT_COLUMNS`)
records what its run was computed from: the algorithm, the seed, the preset and the grid point
(``M``, ``P_max``, ``K``). The preset's scenario and agent configuration
(:func:`uavdc.config.get_preset`) with the grid point put in, and ``--set`` overrides for a
preset label ``<name>-<hash>`` (a sweep or study made with ``--set``: the table does not record
the overrides, so they are given again, and must hash to the label), are the run's whole
configuration; the ``run_key``
column, where present, checks it (the key of the rebuilt configuration is printed beside the
recorded one). The chosen rows are trained and evaluated again with the trainer
(:func:`uavdc.training.run_stack`), the seeds of one configuration as one stack (a seed's
numbers do not depend on its stack), and every metric column is compared with the table.

Identical means equal as float64: the export writes each float in its shortest round-trip form,
so the value parsed from the table's text is the float the run logged, and a recomputed metric
is identical when it is that float exactly (an empty cell, a metric the run does not have such
as the beam hit rates of a non-codebook run, matches a metric the rerun does not have either).
Code that computes the same numbers (its behavioural fingerprint unchanged, :mod:`sweeps.fingerprint`)
reproduces every row identically; a change reports the row as changed, with the difference per
metric. Timings (``train_seconds``, ``eval_seconds``) are measurements and are not compared.

Exit status: 0 when every chosen row is identical, 1 when a row changed or its rerun failed, 2
for bad input (a missing table, a table without the columns a rerun needs, a row index out of
range, a bad ``--sample``), reported in one line before any work.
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
from typing import Any

import numpy as np

from uavdc.algorithms import get_algorithm
from uavdc.config import AgentConfig, Scenario, get_preset
from uavdc.overrides import apply_overrides, parse_overrides
from uavdc.provenance import git_commit, git_dirty
from uavdc.training import run_stack

from .jobs import preset_label, run_key

__all__ = ["CONFIG_COLUMNS", "METRIC_COLUMNS", "PROVENANCE_COLUMNS", "SAMPLE_SEED", "VerifyError",
           "RowRun", "read_table", "choose_rows", "rebuild_rows", "rerun", "main"]

CONFIG_COLUMNS = ("algorithm", "seed", "preset", "M", "P_max", "K")
"""what a rerun is rebuilt from (every table must have them)"""
METRIC_COLUMNS = ("sdc", "energy_efficiency", "jain", "reward", "discounted_return", "coverage_return", "served",
                  "beam_hit_best", "beam_hit_geometric", "beam_chance")
"""the results compared, each the evaluation mean of the same name (:func:`uavdc.evaluation.summarise`):
the metric columns of :data:`sweeps.export.RESULT_COLUMNS` (``sdc`` is required; the others are
compared where the table has them)"""
PROVENANCE_COLUMNS = ("fingerprint", "commit", "git_commit")
"""per-row provenance printed beside a row's verdict when the table has it"""
SAMPLE_SEED = 0
"""default seed of ``--sample``'s draw (``--sample-seed``)"""
_GRID = {"M": "num_antennas", "P_max": "p_max", "K": "num_gns"}
"""grid column -> the Scenario field it records"""


class VerifyError(ValueError):
    """Bad input, found before any rerun: one line naming the table, row, column or value."""


@dataclass
class RowRun:
    """One chosen row: what it records and, after :func:`rerun`, what the code computes now."""

    index: int
    """0-based data row (line ``index + 2`` of the file)"""
    algorithm: str
    seed: int
    preset: str
    scenario: Scenario
    agent: AgentConfig
    recorded: dict[str, float | None]
    """metric -> the table's float64 (None: empty cell)"""
    text: dict[str, str]
    """metric -> the cell as written"""
    run_key: str | None
    """the recorded run key (None: the table has no run_key column)"""
    seconds: float | None
    """recorded compute seconds (train + eval), None if the table records none"""
    provenance: dict[str, str]
    recomputed: dict[str, float | None] | None = None
    error: str | None = None

    @property
    def today_key(self) -> str:
        return run_key(self.algorithm, self.scenario, self.agent, self.seed)

    @property
    def label(self) -> str:
        return (f"row {self.index} (line {self.index + 2}): {self.algorithm}, seed {self.seed}, "
                f"M={self.scenario.num_antennas}, P_max={self.scenario.p_max:g}, K={self.scenario.num_gns}, "
                f"preset {self.preset}")

    def changed(self) -> list[str]:
        """The metrics whose recomputed value is not the recorded float64 (all of them if the
        rerun failed)."""
        if self.recomputed is None:
            return list(self.recorded)
        return [m for m in self.recorded if not _same(self.recorded[m], self.recomputed.get(m))]


def _same(recorded: float | None, value: float | None) -> bool:
    if recorded is None or value is None:
        return recorded is None and value is None
    return recorded == value


# -- input -----------------------------------------------------------------------------------

def read_table(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    """The header and the rows (cells as written) of a per-run table; :class:`VerifyError` for
    a missing file, an empty table, missing columns or a row with the wrong number of fields."""
    path = Path(path)
    if not path.is_file():
        raise VerifyError(f"table={path}: " + ("is not a file" if path.exists() else "no such file"))
    try:
        with path.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if not header:
                raise VerifyError(f"table={path}: empty (no header line)")
            missing = [c for c in (*CONFIG_COLUMNS, "sdc") if c not in header]
            if missing:
                raise VerifyError(f"table={path}: no column(s) {', '.join(missing)}: uavdc-verify reruns per-run "
                                  f"tables (<figure>.csv, columns {', '.join(CONFIG_COLUMNS)}, sdc, ...)")
            rows = []
            for i, cells in enumerate(reader):
                if len(cells) != len(header):
                    raise VerifyError(f"table={path}: row {i} (line {i + 2}) has {len(cells)} fields, the header "
                                      f"{len(header)} (a partly written or garbled line)")
                rows.append(dict(zip(header, cells)))
    except (UnicodeDecodeError, csv.Error) as exc:
        raise VerifyError(f"table={path}: not a CSV table ({type(exc).__name__}: {exc})") from None
    if not rows:
        raise VerifyError(f"table={path}: no rows")
    return header, rows


def _parse_rows(items: Sequence[str], n: int) -> list[int]:
    """``["3", "7,9", "10-12"]`` -> ``[3, 7, 9, 10, 11, 12]`` (0-based, each in 0..n-1)."""
    chosen: list[int] = []
    for item in items:
        for token in filter(None, (t.strip() for t in item.split(","))):
            lo, dash, hi = token.partition("-")
            try:
                span = range(int(lo), int(hi) + 1) if dash else [int(lo)]
            except ValueError:
                raise VerifyError(f"--rows {token!r}: expected 0-based row indices or ranges, "
                                  f"e.g. --rows 0 5 10-12") from None
            if dash and not span:
                raise VerifyError(f"--rows {token!r}: an empty range")
            for i in span:
                if not 0 <= i < n:
                    raise VerifyError(f"--rows {i}: out of range; the table has {n} rows (0..{n - 1})")
                chosen.append(i)
    if not chosen:
        raise VerifyError("--rows: give at least one row index, e.g. --rows 0 5 10-12")
    return sorted(set(chosen))


def choose_rows(n: int, *, rows: Sequence[str] | None = None, sample: str | int | None = None,
                sample_seed: int = SAMPLE_SEED) -> list[int]:
    """The chosen row indices, sorted: ``rows`` by index, or ``sample`` rows drawn without
    replacement by ``numpy.random.default_rng(sample_seed)`` (the same rows every time), or
    every row."""
    if rows is not None:
        return _parse_rows(rows, n)
    if sample is None:
        return list(range(n))
    try:
        k = int(sample)
    except (TypeError, ValueError):
        k = None
    if k is None or isinstance(sample, bool) or not 1 <= k <= n:
        raise VerifyError(f"--sample={sample!r}: must be an integer in 1..{n} (the table's rows)")
    return sorted(int(i) for i in np.random.default_rng(sample_seed).choice(n, size=k, replace=False))


def _cell(row: dict[str, str], index: int, column: str, kind: type) -> Any:
    text = row[column].strip()
    try:
        value = kind(text)
    except ValueError:
        raise VerifyError(f"row {index} (line {index + 2}): {column}={text!r} is not {kind.__name__}") from None
    if kind is float and not math.isfinite(value):
        raise VerifyError(f"row {index} (line {index + 2}): {column}={text!r} is not a finite number")
    return value


def rebuild_rows(header: Sequence[str], rows: Sequence[dict[str, str]], chosen: Sequence[int],
                 overrides: dict[str, Any] | None = None) -> list[RowRun]:
    """The configuration of each chosen row: its preset's, with ``overrides`` (``--set``,
    parsed by :func:`uavdc.overrides.parse_overrides`) and its grid point put in.
    :class:`VerifyError` naming the row and column for a value that cannot be one."""
    metrics = [m for m in METRIC_COLUMNS if m in header]
    time_columns = (["compute_seconds"] if "compute_seconds" in header else
                    [c for c in ("train_seconds", "eval_seconds") if c in header])
    out = []
    for i in chosen:
        row = rows[i]
        where = f"row {i} (line {i + 2})"
        label = row["preset"].strip()
        name, dash, suffix = label.rpartition("-")
        modified = bool(dash) and len(suffix) == 8 and all(c in "0123456789abcdef" for c in suffix)
        if modified and not overrides:
            raise VerifyError(f"{where}: preset={label!r} was made with --set overrides the table does "
                              f"not record; give them again (--set FIELD=VALUE, as the sweep or study had them)")
        if overrides and not modified:
            raise VerifyError(f"{where}: preset={label!r} was made without --set overrides; "
                              f"drop --set")
        if modified and preset_label(name, overrides) != label:
            raise VerifyError(f"{where}: preset={label!r}, but these --set overrides make "
                              f"{preset_label(name, overrides)!r}: not the ones the table was made with")
        try:
            preset = get_preset(name if modified else label)
            algorithm = get_algorithm(row["algorithm"].strip()).name
        except ValueError as exc:
            raise VerifyError(f"{where}: {exc}") from None
        seed = _cell(row, i, "seed", int)
        if seed < 0:
            raise VerifyError(f"{where}: seed={seed}: must be >= 0")
        grid = {_GRID[c]: _cell(row, i, c, int if c != "P_max" else float) for c in _GRID}
        try:
            scenario, agent = apply_overrides(preset.scenario, preset.agent, overrides or {})
            scenario = scenario.replace(**grid)
        except ValueError as exc:
            raise VerifyError(f"{where}: {exc}") from None
        recorded = {m: None if not row[m].strip() else _cell(row, i, m, float) for m in metrics}
        seconds = (sum(_cell(row, i, c, float) for c in time_columns)
                   if time_columns and all(row[c].strip() for c in time_columns) else None)
        out.append(RowRun(i, algorithm, seed, label, scenario, agent, recorded,
                          {m: row[m].strip() for m in metrics}, row.get("run_key", "").strip() or None,
                          seconds, {c: row[c].strip() for c in PROVENANCE_COLUMNS if c in header and row[c].strip()}))
    return out


# -- the work --------------------------------------------------------------------------------

def _stacks(runs: Sequence[RowRun]) -> list[list[RowRun]]:
    """The runs grouped by configuration (algorithm, scenario, agent), one group per stack."""
    groups: dict[tuple, list[RowRun]] = {}
    for r in runs:
        groups.setdefault((r.algorithm, r.scenario, r.agent), []).append(r)
    return list(groups.values())


def _evaluation(result: dict[str, Any], metrics: Sequence[str]) -> dict[str, float | None]:
    """The result's evaluation means as a table would hold them (a metric the run does not
    have, or a non-finite one the store does not keep, is None: an empty cell)."""
    ev = result["eval"]
    out: dict[str, float | None] = {}
    for m in metrics:
        value = ev.get(m)
        ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        out[m] = float(value) if ok else None
    return out


def rerun(runs: Sequence[RowRun], out=None) -> None:
    """Train and evaluate every run again, one stack per configuration, and fill in
    ``recomputed`` (or ``error``: the seed's failure, or the stack's when it raised); a line per
    stack on ``out`` (default stdout)."""
    out = out or sys.stdout
    stacks = _stacks(runs)
    for n, stack in enumerate(stacks, start=1):
        first = stack[0]
        seeds = list(dict.fromkeys(r.seed for r in stack))
        print(f"[{n}/{len(stacks)}] {first.algorithm}, seed(s) {', '.join(map(str, seeds))}, "
              f"M={first.scenario.num_antennas}, P_max={first.scenario.p_max:g}, K={first.scenario.num_gns} ...",
              end="", file=out, flush=True)
        t0 = time.perf_counter()
        try:
            results = dict(zip(seeds, run_stack(first.algorithm, first.scenario, first.agent, seeds)))
        except Exception as exc:  # noqa: BLE001 - a failed rerun is a row that did not reproduce
            results = dict.fromkeys(seeds, exc)
        print(f" {time.perf_counter() - t0:.1f} s", file=out, flush=True)
        for r in stack:
            result = results[r.seed]
            if isinstance(result, Exception):
                r.error = f"{type(result).__name__}: {result}"
            else:
                r.recomputed = _evaluation(result, list(r.recorded))


# -- output ----------------------------------------------------------------------------------

def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.0f} s" if seconds >= 1 else "under 1 s"
    minutes, s = divmod(round(seconds), 60)
    return f"{minutes // 60} h {minutes % 60} min" if minutes >= 60 else f"{minutes} min {s} s"


def _plan(path: Path, n_rows: int, runs: Sequence[RowRun], how: str) -> str:
    stacks = _stacks(runs)
    learners = sum(get_algorithm(r.algorithm).learner is not None for r in runs)
    lines = [f"verify {path}: {len(runs)} of {n_rows} rows ({how})",
             f"  {len(runs)} run(s) in {len(stacks)} stack(s): {learners} trained, "
             f"{len(runs) - learners} heuristic (evaluation only)"]
    recorded = [r.seconds for r in runs if r.seconds is not None]
    if len(recorded) == len(runs):
        expected = _duration(sum(recorded))
        lines.append(f"  expected time: {'' if expected.startswith('under') else 'about '}{expected} (the rows' "
                     "recorded compute seconds, on the machine and under the load that made the table)")
    else:
        lines.append("  expected time: unknown (the table records no compute seconds for some rows)")
    if any(r.run_key is not None for r in runs):
        differ = [r.index for r in runs if r.run_key is not None and r.run_key != r.today_key]
        lines.append("  configuration: every row's rebuilt configuration has the run key the row records" if not differ
                     else f"  configuration: {len(differ)} row(s) rebuild to another run key than recorded "
                          f"(rows {_indices(differ)}): their configuration today is not the one recorded, "
                          "or what a run key hashes changed")
    commit = git_commit()
    if commit:
        lines.append(f"  code: commit {commit[:12]}{' with uncommitted changes' if git_dirty() else ''}")
    return "\n".join(lines)


def _indices(indices: Sequence[int], most: int = 12) -> str:
    shown = ", ".join(map(str, indices[:most]))
    return shown + (f", ... ({len(indices)} in all)" if len(indices) > most else "")


def _difference(recorded: float | None, value: float | None) -> str:
    if _same(recorded, value):
        return "0"
    if recorded is None or value is None:
        return "recomputed empty" if value is None else "recorded empty"
    diff = value - recorded
    rel = f" ({diff / abs(recorded):+.2e} rel.)" if recorded else ""
    return f"{diff:+.6g}{rel}"


def _report(run: RowRun) -> str:
    changed = run.changed()
    verdict = "FAILED" if run.error else ("CHANGED" if changed else "identical")
    extra = "".join(f", {k} {v}" for k, v in run.provenance.items())
    lines = [f"{run.label}: {verdict}{extra}"]
    if run.run_key is not None:
        today = run.today_key
        lines.append(f"  run key: recorded {run.run_key[:12]}, rebuilt configuration {today[:12]} "
                     + ("(the same)" if today == run.run_key else "(differs)"))
    if run.error:
        lines.append(f"  rerun failed: {run.error}")
        return "\n".join(lines)
    table = [("metric", "recorded", "recomputed", "difference")]
    for m, recorded in run.recorded.items():
        value = run.recomputed.get(m)
        if recorded is None and value is None:
            continue                                   # a metric this run does not have
        table.append((m, run.text[m] or "(empty)", "(empty)" if value is None else repr(value),
                      _difference(recorded, value)))
    widths = [max(len(row[c]) for row in table) for c in range(3)]
    lines += ["  " + "  ".join(cell.ljust(w) for cell, w in zip(row[:3], widths)) + "  " + row[3] for row in table]
    return "\n".join(lines)


def _largest(run: RowRun) -> str:
    """``"; largest relative difference 4.9e-16"`` over the changed metrics with a nonzero
    recorded value on both sides (how far from rounding the change is), else ``""``."""
    rel = [abs(run.recomputed[m] - run.recorded[m]) / abs(run.recorded[m]) for m in run.changed()
           if run.recorded[m] and run.recomputed.get(m) is not None]
    return f"; largest relative difference {max(rel):.2g}" if rel else ""


def _verdict(runs: Sequence[RowRun]) -> tuple[str, int]:
    changed = [r for r in runs if not r.error and r.changed()]
    failed = [r for r in runs if r.error]
    if not changed and not failed:
        return (f"verdict: REPRODUCED: all {len(runs)} row(s) identical (every metric the float64 "
                f"the table records)"), 0
    parts = [f"row {r.index} ({', '.join(r.changed())}{_largest(r)})" for r in changed]
    parts += [f"row {r.index} (rerun failed)" for r in failed]
    return (f"verdict: NOT REPRODUCED: {len(changed)} of {len(runs)} row(s) changed, {len(failed)} failed: "
            + "; ".join(parts)), 1


# -- command line ----------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own adds the usage)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="uavdc-verify", description=__doc__.split("\n\n")[0],
                     epilog="Examples:\n  uavdc-verify results/paper/fig_antenna.csv --sample 3\n"
                            "  python -m sweeps.verify results/smoke/fig_jain.csv --rows 0 2-3\n\n"
                            "Exit status: 0 every chosen row identical, 1 a row changed or failed, 2 bad input.",
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("table", type=Path, metavar="TABLE", help="a per-run table, e.g. results/paper/fig_antenna.csv")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--sample", default=None, metavar="N",
                       help="rerun N rows drawn at random (reproducibly: --sample-seed); default: every row")
    which.add_argument("--rows", nargs="+", default=None, metavar="I",
                       help="rerun these rows: 0-based data-row indices (line I+2 of the file) or ranges, "
                            "e.g. --rows 0 5 10-12")
    parser.add_argument("--sample-seed", type=int, default=SAMPLE_SEED, metavar="S",
                        help="seed of --sample's draw (default: %(default)s)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="FIELD=VALUE",
                        help="the --set overrides of a table whose preset is <name>-<hash> (a sweep or study "
                             "made with --set), as they were given there (repeatable)")
    parser.add_argument("--dry-run", action="store_true", help="print what would run, and how long, then stop")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        header, rows = read_table(args.table)
        chosen = choose_rows(len(rows), rows=args.rows, sample=args.sample, sample_seed=args.sample_seed)
        overrides = parse_overrides(args.overrides)
        runs = rebuild_rows(header, rows, chosen, overrides)
    except ValueError as exc:
        message = str(exc) if str(exc).startswith(("table=", "--")) else f"table={args.table}: {exc}"
        parser.exit(2, f"{parser.prog}: error: {message}\n")
    indices = _indices([r.index for r in runs])
    how = (f"sample of {len(runs)}, seed {args.sample_seed}: rows {indices}" if args.sample is not None else
           f"rows {indices}" if args.rows is not None else "every row")
    print(_plan(args.table, len(rows), runs, how), flush=True)
    if args.dry_run:
        return 0
    t0 = time.perf_counter()
    try:
        rerun(runs)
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

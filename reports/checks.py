"""Every input table is checked before the report summarises it.

A table the report cannot trust is refused with one line that names the table, the row and the
column (:class:`TableError`); the build then writes nothing. Refused: a partly written last
line (no line end, or fewer fields than the header: a copy or export interrupted mid-write); an
empty file, a header without rows, a missing column; an empty cell in a required column, a value
that is not a finite number in a numeric one, a fraction in an integer one; a hole or a repeat
among the combinations of the table's keys (:data:`KEYS`): a missing one is a table cut between
two rows (the export writes its rows sorted by its keys), a repeated one two runs that would be
averaged as one.

A complete table may still be smaller than its preset (:func:`preset_shortfall`); the summary
lists it. The presets and the figures' grids are read from where the sweep reads them.
"""

from __future__ import annotations

import csv
import io
import itertools
import math
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

__all__ = ["TableError", "KEYS", "read_table", "check_complete", "preset_shortfall"]

STRING_COLUMNS = frozenset({"algorithm", "variant", "metric", "bias", "before_code", "after_code"})
"""columns the report reads as text; every other column it requires is numeric"""
OPTIONAL_NUMERIC = frozenset({"discounted_return", "train_seconds", "eval_seconds"})
"""numeric columns the report summarises where a table has them: an empty cell is a run that did
not record it (older exports), any other value must be a finite number"""
INTEGER_COLUMNS = frozenset({"seed", "M", "K", "episode", "step", "gn"})
_RUN_KEYS = ("algorithm", "M", "P_max", "K", "seed")
KEYS: dict[str, tuple[str, ...]] = {
    **{name: _RUN_KEYS for name in ("fig_training", "fig_antenna", "fig_power", "fig_energy",
                                     "fig_jain", "fig_trajectory", "fig_inner_loop")},
    "fig_training_history": ("algorithm", "seed", "episode"),
    "diag_codebook": ("M", "variant", "seed"),
    "diag_alo_beams": ("algorithm", "variant", "seed"),
}
"""table -> the columns whose combinations a complete table holds, one row each (the grid
columns ``M, P_max, K`` count as one key: a grid point)"""
_GRID = ("M", "P_max", "K")


class TableError(ValueError):
    """A table the report refuses; ``str()`` is the one line the CLI prints."""


def _fail(label: str, message: str) -> TableError:
    return TableError(f"{label}: {message}")


def read_table(path: Path, label: str, needed: set[str]) -> pd.DataFrame:
    """The table at ``path`` (cited as ``label``) with its ``needed`` columns checked, numeric
    ones converted; raises :class:`TableError` (see the module docstring). Row ``r`` is the
    ``r``-th data row, on line ``r + 1`` of the file."""
    raw = Path(path).read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise _fail(label, f"line {line} is not UTF-8 text (byte {exc.start})") from None
    if not text.strip():
        raise _fail(label, "empty file (no header line)")
    lines = list(csv.reader(io.StringIO(text)))
    header, rows = lines[0], lines[1:]
    if not text.endswith("\n"):
        last = rows[-1] if rows else header
        where = f"column `{header[len(last) - 1]}`" if 0 < len(last) <= len(header) else "its fields"
        raise _fail(label, f"row {len(rows)} (line {len(lines)}) is partly written: the file ends "
                           f"inside {where}, without a line end (a copy or export cut mid-write)")
    for r, row in enumerate(rows, start=1):
        if len(row) != len(header):
            cut = header[len(row) - 1] if 0 < len(row) < len(header) else None
            what = f", it ends after column `{cut}`" if cut else ""
            raise _fail(label, f"row {r} (line {r + 1}) has {len(row)} fields, the header "
                               f"{len(header)}{what}")
    lacking = sorted(needed - set(header))
    if lacking:
        raise _fail(label, f"no column `{lacking[0]}`" + (
            f" (nor {', '.join(f'`{c}`' for c in lacking[1:])})" if lacking[1:] else "")
            + "; the report reads it")
    if not rows:
        raise _fail(label, "a header and no rows")
    table = pd.DataFrame(rows, columns=header, dtype=object)
    for column in header:
        if column in needed or column in OPTIONAL_NUMERIC:
            _check_column(table, column, label, required=column in needed)
    others = [c for c in header if c not in needed and c not in OPTIONAL_NUMERIC]
    if others:   # the columns the report does not check: read as pandas would
        parsed = pd.read_csv(io.StringIO(text), usecols=others)
        table[others] = parsed[others]
    return table


def _check_column(table: pd.DataFrame, column: str, label: str, required: bool) -> None:
    """Convert ``column`` in place (text, or numbers) or raise :class:`TableError` naming its
    first bad cell: an empty one where ``required``, a text that is not a finite number in a
    numeric column, a fraction in an integer one."""
    cells = table[column].str.strip()
    empty = cells == ""
    if column in STRING_COLUMNS:
        bad, what = empty, "is empty"
    else:
        values = pd.to_numeric(cells.replace("", None), errors="coerce")
        finite = values.map(lambda v: isinstance(v, (int, float)) and math.isfinite(v)).astype(bool)
        bad, what = ~finite & (~empty | required), "is not a finite number"
        if column in INTEGER_COLUMNS and not bad.any():
            bad, what = finite & (values.fillna(0) % 1 != 0), "is not an integer"
    if bad.any():
        r = int(bad.to_numpy().argmax()) + 1
        what = "is empty" if empty.iloc[r - 1] else what
        raise _fail(label, f"row {r} (line {r + 1}), column `{column}`: {table[column].iloc[r - 1]!r} {what}")
    if column in STRING_COLUMNS:
        table[column] = cells.astype(str)
    else:
        table[column] = values.astype(int if column in INTEGER_COLUMNS and not empty.any() else float)


def _key_text(names: Sequence[str], values: Sequence) -> str:
    return ", ".join(f"{n}={v:g}" if isinstance(v, float) else f"{n}={v}" for n, v in zip(names, values))


def check_complete(table: pd.DataFrame, name: str, label: str) -> None:
    """Raise :class:`TableError` naming the first combination of ``KEYS[name]`` that has no
    row, if any (a table without keys is not checked)."""
    keys = [k for k in KEYS.get(name, ()) if k in table.columns]
    if not keys:
        return
    grid = [k for k in keys if k in _GRID]
    rest = [k for k in keys if k not in _GRID]
    axes = ([sorted(set(map(tuple, table[grid].to_numpy().tolist())))] if grid else []) + \
        [[(v,) for v in sorted(table[k].unique())] for k in rest]
    order, words = [*grid, *rest], (["grid point"] if grid else []) + rest
    keyed = list(map(tuple, table[order].to_numpy().tolist()))
    present = set(keyed)
    if len(present) < len(keyed):
        seen: set[tuple] = set()
        twice = next(k for k in keyed if k in seen or seen.add(k))
        raise _fail(label, f"two rows for {_key_text(order, twice)}: a table holds one row per "
                           f"{' x '.join(words)}")
    for combo in itertools.product(*axes):
        key = tuple(itertools.chain(*combo))
        if key not in present:
            sizes = " x ".join(f"{len(a)} {w}s" for a, w in zip(axes, words))
            raise _fail(label, f"no row for {_key_text(order, key)}: a complete table holds one row "
                               f"per {' x '.join(words)} ({sizes} = {math.prod(map(len, axes))} rows), "
                               f"it has {len(table)} (cut between two rows?)")


def preset_shortfall(table: pd.DataFrame, preset: str | None, *, algorithms: bool = True) -> str | None:
    """How a complete runs table falls short of its preset (``fewer seeds: 3 of preset paper's
    10``; a grid value or, with ``algorithms``, an algorithm of its figure missing), or None.
    ``preset``: the label the table's rows carry (``paper``, ``paper-<hash>`` with ``--set``
    overrides: the named preset's grid and seeds)."""
    from sweeps.figures import FIGURES, GRID_COLUMNS
    from uavdc.config import PRESETS
    from uavdc.overrides import preset_name

    if not preset:
        return None
    base = preset_name(preset)
    if base not in PRESETS:
        return f"preset {preset} is none of {', '.join(PRESETS)}, so the table is not checked against one"
    gaps = []
    seeds = int(table["seed"].nunique())
    if seeds < PRESETS[base].seeds:
        gaps.append(f"{seeds} of preset {base}'s {PRESETS[base].seeds} seeds")
    figures = set(table["figure"]) if "figure" in table.columns else set()
    figure = FIGURES.get(next(iter(figures))) if len(figures) == 1 else None
    if figure is not None and figure.field is not None:
        column = GRID_COLUMNS[figure.field]
        missing = sorted(set(figure.values(base)) - set(table[column]))
        if missing:
            gaps.append(f"no {column} = {', '.join(f'{v:g}' for v in missing)} of its grid")
    if figure is not None and algorithms:
        missing = [a for a in (*figure.algorithms, *figure.references) if a not in set(table["algorithm"])]
        if missing:
            gaps.append(f"no {', '.join(missing)} of its algorithms")
    return "; ".join(gaps) or None

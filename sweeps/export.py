"""Tidy CSV tables for the report, rebuilt from MLflow alone.

``python -m sweeps.export FIGURE [FIGURE ...] [--preset P]`` reads the FINISHED runs of the
experiment tagged ``figure.<FIGURE>`` and ``preset.<P>`` whose ``run_key`` is the key of their
recorded configuration under today's rule (:func:`sweeps.tracking.recorded_run_key`; the others
are counted in a warning on stderr and left out), the newest run per ``run_key`` when ``--force``
made several, and writes, under ``results/<P>/`` at the project root by default
(one folder per preset label, so a smoke or quick sweep never replaces the paper preset's
tables; ``--results-dir`` names the folder itself):

- ``<figure>.csv``: one row per run, columns :data:`RESULT_COLUMNS`;
- ``fig_training_history.csv``: ``algorithm, seed, episode, reward, sdc`` (episode 1..E);
- ``fig_trajectory_path.csv``: ``algorithm, seed, step, x, y, altitude, coverage_radius, area``
  (step n = 1.. is the paper's q[n], q[1] the start) and ``fig_trajectory_gns.csv``:
  ``seed, gn, x, y`` (gn k = 1..K).

``sweeps.run`` calls :func:`export_figures` at the end of every sweep, after checking with
:func:`check_results_dir` before any job starts that the folder can be written. A table that
cannot be written raises :class:`ExportError` (exit status 1 on both CLIs); the runs stay in
MLflow, so the same command again only exports.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pandas as pd

from .figures import FIGURES, resolve_figures
from .tracking import (
    DEFAULT_EXPERIMENT,
    Tracker,
    TrackingError,
    default_tracking_uri,
    flatten_params,
    newest,
    project_root,
)

__all__ = ["RESULT_COLUMNS", "EVAL_COLUMNS", "READING_COLUMNS", "default_results_dir", "check_results_dir",
           "export_figures", "default_readings", "store_arguments", "main"]

EVAL_COLUMNS = ["reward", "discounted_return", "coverage_return", "served", "beam_hit_best",
                "beam_hit_geometric", "beam_chance"]
"""evaluation means after ``run_id`` (:data:`sweeps.tracking.EVAL_EXTRA_METRICS`), empty (NaN)
where a run did not record them"""
READING_COLUMNS = {"slot_timing": "scenario.slot_timing", "observation": "agent.observation",
                   "hidden": "agent.hidden", "batch_size": "agent.batch_size",
                   "omega": "scenario.coverage_bonus", "fixed_beams": "scenario.fixed_beams",
                   "codebook_size": "scenario.codebook_size"}
"""column -> MLflow param: the readings and choices the paper leaves open that the run was
made under, so a table says what its numbers were computed with (the report prints them per
figure); every run records every field as a param"""
RESULT_COLUMNS = ["figure", "algorithm", "seed", "M", "P_max", "K", "sdc", "energy_efficiency",
                  "jain", "train_seconds", "eval_seconds", "preset", "run_key", "run_id",
                  *EVAL_COLUMNS, *READING_COLUMNS]
HISTORY_COLUMNS = ["algorithm", "seed", "episode", "reward", "sdc"]
PATH_COLUMNS = ["algorithm", "seed", "step", "x", "y", "altitude", "coverage_radius", "area"]
GN_COLUMNS = ["seed", "gn", "x", "y"]


class ExportError(RuntimeError):
    """A table could not be written (the runs it holds are safe in the tracking store)."""


def default_results_dir(preset: str, results_dir: Path | None = None) -> Path:
    """``results_dir`` when given (``--results-dir``: that folder exactly), else
    ``<project root>/results/<preset label>``: each preset (``paper``, ``quick``,
    ``quick-<hash>`` with ``--set`` overrides, ...) exports into a folder of its own."""
    if results_dir is not None:
        return Path(results_dir)
    if not preset or "/" in preset or "\\" in preset or preset in (".", ".."):
        raise ValueError(f"preset={preset!r}: not usable as a folder name under results/")
    return project_root() / "results" / preset


def check_results_dir(path: Path, *, option: str = "--results-dir") -> Path:
    """Fail early (``ValueError`` naming ``option`` and the path) unless ``path`` is a folder
    this process can create files in. Creates the folder (and its parents) if missing; the
    check writes and removes one empty temporary file, so it also catches read-only mounts
    and a root user whom permission bits do not stop."""
    path = Path(path)
    for parent in (path, *path.parents):  # a file anywhere on the way blocks the folder
        if parent.exists():
            if not parent.is_dir():
                what = "is a file" if parent == path else f"has a file on its way ({parent})"
                raise ValueError(f"{option}={path}: {what}, not a folder")
            break
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-check-"):
            pass
    except OSError as exc:
        raise ValueError(f"{option}={path}: cannot write tables there "
                         f"({type(exc).__name__}: {exc.strerror or exc})") from None
    return path


def _num(run: Any, param: str, kind: type) -> Any:
    return kind(run.data.params[param])


def _table_order(run: Any) -> tuple:
    return (run.data.tags.get("algorithm", ""), _num(run, "scenario.num_antennas", int),
            _num(run, "scenario.p_max", float), _num(run, "scenario.num_gns", int), _num(run, "seed", int))


def _result_row(run: Any, figure: str, preset: str) -> dict[str, Any]:
    m = run.data.metrics
    return {"figure": figure, "algorithm": run.data.tags["algorithm"], "seed": _num(run, "seed", int),
            "M": _num(run, "scenario.num_antennas", int), "P_max": _num(run, "scenario.p_max", float),
            "K": _num(run, "scenario.num_gns", int), "sdc": m.get("sdc"),
            "energy_efficiency": m.get("energy_efficiency"), "jain": m.get("jain"),
            # wall seconds of training / evaluation in the worker (measurements, not results:
            # they vary run to run; fig_inner_loop compares them)
            "train_seconds": m.get("train_seconds"), "eval_seconds": m.get("eval_seconds"),
            "preset": preset, "run_key": run.data.tags["run_key"], "run_id": run.info.run_id,
            **{name: m.get(name) for name in EVAL_COLUMNS},
            **reading_values(run.data.params)}


def reading_values(params: Mapping[str, str]) -> dict[str, Any]:
    """The reading columns of a run logged with ``params`` (its MLflow params, as
    :func:`sweeps.tracking.flatten_params` writes them; None where they lack one)."""
    values = {column: params.get(param) for column, param in READING_COLUMNS.items()}
    if values["hidden"] is not None:
        values["hidden"] = "x".join(str(v) for v in json.loads(values["hidden"]))   # "[64, 64]" -> "64x64"
    return values


def default_readings() -> dict[str, Any]:
    """The reading columns a run made at today's code defaults gets in an exported table (the
    report marks each table as on today's defaults or not by these)."""
    from uavdc.config import AgentConfig, Scenario

    default_job = SimpleNamespace(algorithm="rla", seed=0, scenario=Scenario(), agent=AgentConfig())
    return reading_values(flatten_params(default_job))


def _history_rows(tracker: Tracker, run: Any) -> list[dict[str, Any]]:
    series = {name: {m.step: m.value for m in tracker.client.get_metric_history(run.info.run_id, f"train/{name}")}
              for name in ("reward", "sdc")}
    algorithm, seed = run.data.tags["algorithm"], _num(run, "seed", int)
    return [{"algorithm": algorithm, "seed": seed, "episode": episode,
             "reward": series["reward"].get(episode), "sdc": series["sdc"].get(episode)}
            for episode in sorted(set(series["reward"]) | set(series["sdc"]))]


def _trajectory(tracker: Tracker, run: Any) -> dict[str, Any]:
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    with tempfile.TemporaryDirectory() as tmp:
        path = tracker.client.download_artifacts(run.info.run_id, "trajectory.json", tmp)
        return json.loads(Path(path).read_text())


def _write(frame: pd.DataFrame, path: Path) -> Path:
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        frame.to_csv(tmp, index=False)
        tmp.replace(path)  # a reader never sees half a table
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise ExportError(f"cannot write {path}: {type(exc).__name__}: {exc.strerror or exc}") from exc
    return path


def export_figures(tracker: Tracker, figures: Sequence[str], preset: str,
                   results_dir: Path | None = None) -> dict[Path, int]:
    """Every figure's tables into ``results_dir`` (default ``results/<preset>/``); returns
    ``{path: rows}``, nothing for a figure without a finished run of this preset (another
    preset's tables are never replaced by empty ones). Raises :class:`ExportError` at the first
    table that cannot be written."""
    results_dir = default_results_dir(preset, results_dir)
    out: dict[Path, int] = {}
    for figure in figures:
        if figure not in FIGURES:
            raise ValueError(f"figure={figure!r}: unknown figure; valid: {', '.join(FIGURES)}")
        # the newest FINISHED run per run_key of today's key rule (any other would stand beside
        # today's run of its configuration as a second row), in the order algorithm, M, P_max, K, seed
        left_out: list = []
        found = tracker.finished_runs({f"figure.{figure}": "true", f"preset.{preset}": "true"}, left_out)
        runs = sorted(map(newest, found.values()), key=_table_order)
        if left_out:
            print(f"warning: {figure}, preset {preset!r}: {len(left_out)} FINISHED run(s) left out whose "
                  f"run_key is not today's key of their recorded configuration (keyed under another "
                  f"rule, or with a field today's code lacks): run the sweep again to record them",
                  file=sys.stderr)
        if not runs:
            continue
        rows = pd.DataFrame([_result_row(r, figure, preset) for r in runs], columns=RESULT_COLUMNS)
        out[_write(rows, results_dir / f"{figure}.csv")] = len(rows)
        if figure == "fig_training":
            history = pd.DataFrame([row for r in runs for row in _history_rows(tracker, r)],
                                   columns=HISTORY_COLUMNS)
            out[_write(history, results_dir / "fig_training_history.csv")] = len(history)
        if figure == "fig_trajectory":
            path_rows, gn_rows = [], {}
            for run in runs:
                data, seed = _trajectory(tracker, run), _num(run, "seed", int)
                path_rows += [{"algorithm": run.data.tags["algorithm"], "seed": seed, "step": step,
                               "x": x, "y": y, "altitude": data["altitude"],
                               "coverage_radius": data["coverage_radius"], "area": data["area"]}
                              for step, (x, y) in enumerate(data["trajectory"], start=1)]
                for gn, (x, y) in enumerate(data["gn_positions"], start=1):
                    gn_rows[(seed, gn)] = {"seed": seed, "gn": gn, "x": x, "y": y}  # one layout per seed
            out[_write(pd.DataFrame(path_rows, columns=PATH_COLUMNS),
                       results_dir / "fig_trajectory_path.csv")] = len(path_rows)
            gns = pd.DataFrame([gn_rows[k] for k in sorted(gn_rows)], columns=GN_COLUMNS)
            out[_write(gns, results_dir / "fig_trajectory_gns.csv")] = len(gns)
    return out


def store_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments ``sweeps.run`` and ``sweeps.export`` share: the figures, the store and the
    results folder."""
    parser.add_argument("figures", nargs="+", metavar="FIGURE", help=f"one or more of {', '.join(FIGURES)}, or all")
    parser.add_argument("--tracking-uri", default=None,
                        help="MLflow tracking URI (default: sqlite:///<project root>/mlflow.db)")
    parser.add_argument("--experiment", default=DEFAULT_EXPERIMENT, help="default: %(default)s")
    parser.add_argument("--results-dir", type=Path, default=None,
                        help="folder for the tables (default: <project root>/results/<preset>, "
                             "e.g. results/quick; studies give their own)")
    parser.add_argument("--connect-timeout", type=float, default=5.0,
                        help="seconds to reach the tracking server or scheduler (default: %(default)s)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sweeps.export", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    store_arguments(parser)
    parser.add_argument("--preset", default="paper", help="preset tag to export (default: paper)")
    args = parser.parse_args(argv)
    try:
        figures = resolve_figures(args.figures)
        results_dir = check_results_dir(default_results_dir(args.preset, args.results_dir))
        tracker = Tracker(args.tracking_uri or default_tracking_uri(), args.experiment,
                          timeout=args.connect_timeout)
    except (ValueError, TrackingError) as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    try:
        written = export_figures(tracker, figures, args.preset, results_dir)
    except ExportError as exc:
        print(f"{parser.prog}: error: export failed: {exc}", file=sys.stderr)
        return 1
    for path, rows in written.items():
        print(f"{path}: {rows} rows")
    for figure in figures:
        if results_dir / f"{figure}.csv" not in written:
            runs = tracker.search(f"attributes.status = 'FINISHED' and tags.`figure.{figure}` = 'true'")
            others = sorted({t[len("preset."):] for r in runs for t in r.data.tags
                             if t.startswith("preset.") and t != f"preset.{args.preset}"})
            print(f"warning: no finished runs of {figure} with preset {args.preset!r}, nothing written"
                  + (f"; presets with runs: {', '.join(others)}" if others else ""), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``python -m sweeps.studies``: run the tuning studies declared in ``results/tuning/<study>/study.toml``.

A study is a set of configurations of one figure's sweep (each a list of ``--set`` overrides,
with its algorithms and seeds), run on tuning seeds (100 and up; a confirmation on 110-119),
never the evaluation seeds 0-9. Its declaration is data beside its tables; its record (the
commit it ran on, its verdict, a candidate's rule fixed before the run) is in the same file and
its outcome in ``results/tuning/README.md``. Each configuration runs as one
``python -m sweeps.run`` command (:func:`sweep_argv`) exported into its folder under
``results/tuning/`` (``<study>/<config>/`` unless it names another), with a ``commit`` column
naming the git commit each run ran on (from its MLflow tags), so a table says what code made it.

    python -m sweeps.studies list
    python -m sweeps.studies run r6_rla_optimiser            # every configuration of a study
    python -m sweeps.studies run r6_rla_optimiser --only lr_1e-3,base --seeds 110-119
    python -m sweeps.studies run r6_rla_optimiser --dry-run  # the job lists, one JSON object a line
    python -m sweeps.studies summary r6_rla_optimiser        # per configuration, paired by seed

Rerunning a study resumes it (finished runs are skipped). A study that records ``ran_on`` ran
on older code; ``run`` runs it on today's code at today's defaults, exported into the same
folders with today's commit.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavdc.provenance import project_root

__all__ = ["Rule", "Config", "Study", "STUDIES", "TUNING", "load_study", "load_studies", "sweep_argv", "run_study",
           "summarise_study", "history_commits", "main"]

TUNING = project_root() / "results" / "tuning"
DECLARATION = "study.toml"
TUNING_SEEDS = (100, 110)
"""seeds 100-109: tune; 110-119: confirm a choice once; 0-9 are for the reported figures"""
HISTORY = "fig_training_history.csv"
METRICS = ("sdc", "discounted_return")


def _seed_range(text: str) -> tuple[int, int]:
    """``"110-119"`` -> ``(110, 120)``: first seed, one past the last; tuning seeds only."""
    lo, _, hi = str(text).partition("-")
    try:
        first, last = int(lo), int(hi or lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: expected FIRST-LAST, e.g. 110-119") from None
    if first < 0 or last < first:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: need 0 <= FIRST <= LAST")
    if first < 100:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: studies tune on seeds >= 100; "
                                         "seeds 0-9 are kept for the reported figures")
    return first, last + 1


@dataclass(frozen=True)
class Rule:
    """A candidate's rule, written before its run: the learner's ``metric`` above the
    reference's on at least ``wins_at_least`` tuning seeds, and its mean above ``mean_above``."""
    text: str
    metric: str
    wins_at_least: int
    mean_above: float | None = None

    def __post_init__(self) -> None:
        if self.metric not in METRICS:
            raise ValueError(f"rule metric={self.metric!r}: valid: {', '.join(METRICS)}")

    def met(self, row: Mapping[str, Any]) -> bool:
        """Whether a :func:`summarise_study` row meets the rule."""
        return (row[f"{self.metric}_wins"] >= self.wins_at_least
                and (self.mean_above is None or row[self.metric] > self.mean_above))


@dataclass(frozen=True)
class Config:
    """One configuration of a study; a field left None takes the study's value
    (:meth:`Study.config` fills them in)."""
    overrides: tuple[str, ...] = ()
    """``--set FIELD=VALUE`` overrides, after the study's own (:attr:`Study.overrides`)"""
    algorithms: tuple[str, ...] | None = None
    seeds: tuple[int, int] | None = None
    """first seed, one past the last"""
    folder: str | None = None
    """export folder relative to ``results/tuning/`` (None: ``<study>/<config>``)"""
    ran_on: str | None = None
    """the commit this configuration's recorded runs ran on, where not the study's"""
    note: str = ""
    rule: Rule | None = None


@dataclass(frozen=True)
class Study:
    name: str
    """folder under ``results/tuning/`` (its declaration, its summaries, by default its
    configurations' folders) and, unless :attr:`experiment` says otherwise, the MLflow experiment"""
    question: str
    """what the study decides"""
    configs: Mapping[str, tuple[str, ...] | Config]
    """configuration name -> its ``--set`` overrides (empty: today's defaults), or a :class:`Config`"""
    algorithms: tuple[str, ...] = ("rla", "greedy")
    figure: str = "fig_training"
    preset: str = "paper"
    seeds: tuple[int, int] = TUNING_SEEDS
    """first seed, one past the last"""
    overrides: tuple[str, ...] = ()
    """overrides every configuration starts from"""
    experiment: str | None = None
    """MLflow experiment (None: :attr:`name`)"""
    round: int = 0
    """the order of ``list``"""
    verdict: str = ""
    ran_on: str | None = None
    """the commit the recorded runs ran on (40 hex), for a study whose tables cannot take it
    from their runs' MLflow tags; a rerun runs on today's code whatever this says"""
    commit_source: str = ""
    """how :attr:`ran_on` is known"""
    defaults_then: tuple[str, ...] = ()
    """the readings of :attr:`ran_on`'s defaults that differ from today's, as overrides (a rerun
    takes today's; add them to a configuration to measure it as it ran)"""

    def __post_init__(self) -> None:
        configs = {name: c if isinstance(c, Config) else Config(tuple(c)) for name, c in self.configs.items()}
        object.__setattr__(self, "configs", configs)
        for commit in [self.ran_on, *(c.ran_on for c in configs.values())]:
            if commit is not None and not re.fullmatch(r"[0-9a-f]{40}", commit):
                raise ValueError(f"study {self.name!r}: ran_on={commit!r}: give the full 40-hex commit")

    @property
    def mlflow_experiment(self) -> str:
        return self.experiment or self.name

    def config(self, name: str) -> Config:
        """Configuration ``name`` with every field filled in: the study's overrides before its
        own, the study's algorithms, seeds and commit where it names none, its folder."""
        c = self.configs[name]
        return replace(c, overrides=(*self.overrides, *c.overrides),
                       algorithms=c.algorithms or self.algorithms, seeds=c.seeds or self.seeds,
                       folder=c.folder or f"{self.name}/{name}", ran_on=c.ran_on or self.ran_on)

    def check(self) -> None:
        """Refuse, before any run, a figure, preset, algorithm or override that a configuration
        cannot run: ``ValueError`` naming the configuration and the value."""
        from uavdc.algorithms import get_algorithm
        from uavdc.config import get_preset
        from uavdc.overrides import apply_overrides, parse_overrides

        from .figures import resolve_figures

        resolve_figures([self.figure])
        preset = get_preset(self.preset)
        for name in self.configs:
            config = self.config(name)
            try:
                for algorithm in config.algorithms:
                    get_algorithm(algorithm)
                apply_overrides(preset.scenario, preset.agent, parse_overrides(config.overrides))
            except ValueError as exc:
                raise ValueError(f"configuration {name!r}: {exc}") from None

    def folder(self, name: str, seeds: tuple[int, int] | None = None) -> str:
        """Export folder of configuration ``name`` relative to ``results/tuning/``: its own, or
        ``<folder>_sFIRST-LAST`` on seeds other than its own."""
        c = self.config(name)
        first, stop = seeds or c.seeds
        return c.folder if (first, stop) == c.seeds else f"{c.folder}_s{first}-{stop - 1}"


# -- the declarations ------------------------------------------------------------------------

_STUDY_KEYS = {"round", "question", "figure", "preset", "algorithms", "seeds", "experiment", "set",
               "record", "configs"}
_RECORD_KEYS = {"verdict", "ran_on", "commit_source", "defaults_then"}
_CONFIG_KEYS = {"set", "algorithms", "seeds", "folder", "ran_on", "note", "rule"}
_RULE_KEYS = {f.name for f in fields(Rule)}


def _take(table: Mapping[str, Any], allowed: set[str], where: str) -> dict[str, Any]:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(allowed)}")
    return dict(table)


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{where}={value!r}: expected a list of strings")
    return tuple(value)


def _seeds(value: Any, where: str) -> tuple[int, int]:
    try:
        return _seed_range(value)
    except argparse.ArgumentTypeError as exc:
        raise ValueError(f"{where}: {exc}") from None


def load_study(path: Path) -> Study:
    """The study declared in ``path`` (``results/tuning/<name>/study.toml``; its folder names
    it). ``ValueError`` naming the file, the key and the value for anything it cannot run."""
    path, root = Path(path).absolute(), project_root()
    where = str(path.relative_to(root) if path.is_relative_to(root) else path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where}: {exc}") from None
    data = _take(data, _STUDY_KEYS, where)
    record = _take(data.pop("record", {}), _RECORD_KEYS, f"{where} [record]")
    configs = {}
    for name, table in data.pop("configs", {}).items():
        at = f"{where} [configs.{name}]"
        table = _take(table, _CONFIG_KEYS, at)
        rule = table.pop("rule", None)
        if rule is not None:
            rule = _take(rule, _RULE_KEYS, f"{at}.rule")
            try:
                rule = Rule(**rule)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{at}.rule: {exc}") from None
        configs[name] = Config(
            overrides=_strings(table.get("set", []), f"{at} set"),
            algorithms=_strings(table["algorithms"], f"{at} algorithms") if "algorithms" in table else None,
            seeds=_seeds(table["seeds"], f"{at} seeds") if "seeds" in table else None,
            folder=table.get("folder"), ran_on=table.get("ran_on"), note=table.get("note", ""),
            rule=rule)
    if not configs:
        raise ValueError(f"{where}: no [configs.NAME] table")
    if "question" not in data:
        raise ValueError(f"{where}: no question")
    try:
        study = Study(
            path.parent.name, data["question"], configs, experiment=data.get("experiment"),
            algorithms=_strings(data.get("algorithms", list(Study.algorithms)), f"{where} algorithms"),
            figure=data.get("figure", Study.figure), preset=data.get("preset", Study.preset),
            seeds=_seeds(data["seeds"], f"{where} seeds") if "seeds" in data else TUNING_SEEDS,
            overrides=_strings(data.get("set", []), f"{where} set"), round=int(data.get("round", 0)),
            verdict=record.get("verdict", ""), ran_on=record.get("ran_on"),
            commit_source=record.get("commit_source", ""),
            defaults_then=_strings(record.get("defaults_then", []), f"{where} defaults_then"))
        study.check()
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    return study


def load_studies(root: Path = TUNING) -> dict[str, Study]:
    """Every study declared under ``root``, in the order of their rounds, then names."""
    found = [load_study(p) for p in sorted(Path(root).glob(f"*/{DECLARATION}"))]
    return {s.name: s for s in sorted(found, key=lambda s: (s.round, s.name))}


STUDIES: dict[str, Study] = load_studies()


# -- running ---------------------------------------------------------------------------------

def sweep_argv(study: Study, name: str, seeds: tuple[int, int] | None = None, *, workers: int = 2,
               tracking_uri: str | None = None, progress: bool = True, root: Path = TUNING,
               dry_run: bool = False) -> list[str]:
    """The ``python -m sweeps.run`` arguments of configuration ``name`` on its seeds or ``seeds``."""
    config = study.config(name)
    first, stop = seeds or config.seeds
    argv = [study.figure, "--preset", study.preset, "--seeds", str(stop - first), "--first-seed", str(first),
            "--algorithms", ",".join(config.algorithms), "--experiment", study.mlflow_experiment,
            "--results-dir", str(Path(root) / study.folder(name, (first, stop))), "--workers", str(workers)]
    for override in config.overrides:
        argv += ["--set", override]
    if tracking_uri:
        argv += ["--tracking-uri", tracking_uri]
    if not progress:
        argv.append("--no-progress")
    if dry_run:
        argv.append("--dry-run")
    return argv


def history_commits(history: pd.DataFrame, runs: pd.DataFrame) -> pd.Series:
    """The commit of each row of a ``fig_training_history.csv`` table, from the runs table
    (``fig_training.csv``, with its ``commit`` column) exported with it. The export writes both
    from one list of runs in one order, so the k-th block of episodes of an (algorithm, seed) is
    the k-th run of that pair (a heuristic's run has no block). Raises ``ValueError`` where the
    two do not match and the pair's runs do not share one commit."""
    of_pair: dict[tuple[str, int], list[str]] = {}
    for algorithm, seed, commit in zip(runs["algorithm"], runs["seed"].astype(int), runs["commit"], strict=True):
        of_pair.setdefault((algorithm, seed), []).append(commit)
    pair = list(zip(history["algorithm"], history["seed"].astype(int), strict=True))
    episode = history["episode"].tolist()
    seen: Counter = Counter()
    commits: list[str] = []
    for i, key in enumerate(pair):
        if i == 0 or key != pair[i - 1] or episode[i] <= episode[i - 1]:   # the next run's block
            k, candidates = seen[key], of_pair.get(key, [])
            seen[key] += 1
            if len(set(candidates)) == 1:
                commit = candidates[0]
            elif k < len(candidates):
                commit = candidates[k]
            else:
                raise ValueError(f"history block {k + 1} of {key} has no run in the runs table")
        commits.append(commit)
    for key, k in seen.items():
        if len(set(of_pair[key])) > 1 and k != len(of_pair[key]):
            raise ValueError(f"{key}: {k} history blocks for {len(of_pair[key])} runs of different commits")
    return pd.Series(commits, index=history.index, name="commit")


def _keep_seeds(tables: Iterable[Path], seeds: tuple[int, int]) -> None:
    """Keep only the rows of seeds ``first <= seed < stop`` in the exported ``tables``: the
    sweep's export takes every run of the configuration in the experiment, so a confirmation
    run (seeds 110-119) would otherwise also carry the tuning seeds' runs into its folder."""
    first, stop = seeds
    for table in map(Path, tables):
        frame = pd.read_csv(table)
        if "seed" in frame:
            kept = frame[(frame["seed"] >= first) & (frame["seed"] < stop)]
            kept.to_csv(table, index=False)
            if len(kept) < len(frame):       # the sweep's export line counted every seed
                print(f"  {table}: kept the {len(kept)} rows of seeds {first}-{stop - 1}")


def _with_commits(tables: Iterable[Path], tracking_uri: str | None) -> None:
    """Add the ``commit`` column (each run's ``mlflow.source.git.commit`` tag) to the exported
    ``tables``: the runs tables by ``run_id``, a training history from the runs table beside it
    (:func:`history_commits`)."""
    from .tracking import default_tracking_uri

    client = None  # created on the first runs table (an MlflowClient creates a missing SQLite store)
    for table in sorted(map(Path, tables), key=lambda t: t.name == HISTORY):  # a history after its runs
        frame = pd.read_csv(table)
        if table.name == HISTORY:
            runs_table = table.with_name("fig_training.csv")
            runs = pd.read_csv(runs_table) if runs_table.exists() else pd.DataFrame()
            if frame.empty or "commit" not in runs:
                continue
            frame["commit"] = history_commits(frame, runs)
        elif "run_id" in frame and not frame.empty:
            from mlflow import MlflowClient

            client = client or MlflowClient(tracking_uri or default_tracking_uri())
            commits = {rid: client.get_run(rid).data.tags.get("mlflow.source.git.commit", "unknown")
                       for rid in frame["run_id"].dropna().unique()}
            frame["commit"] = frame["run_id"].map(commits)
        else:
            continue
        frame.to_csv(table, index=False)


def run_study(study: Study, *, only: Sequence[str] | None = None, seeds: tuple[int, int] | None = None,
              workers: int = 2, tracking_uri: str | None = None, progress: bool = True,
              root: Path = TUNING, dry_run: bool = False) -> int:
    """Run (or resume) the configurations of ``study`` on today's code, each as one
    ``sweeps.run.main(argv)`` (:func:`sweep_argv`), into its folder under ``root``, on its own
    seeds or on ``seeds``; then keep the rows of those seeds and add the ``commit`` column.
    Returns the sweeps' worst exit status (0: every run finished; it stops at the first 2 or 130)."""
    from .run import main as sweep_main

    names = list(only or study.configs)
    unknown = [n for n in names if n not in study.configs]
    if unknown:
        raise ValueError(f"--only: unknown configuration(s) {unknown} of study {study.name!r}; "
                         f"valid: {list(study.configs)}")
    study.check()
    status = 0
    for name in names:
        span = seeds or study.config(name).seeds
        rc = sweep_main(sweep_argv(study, name, span, workers=workers, tracking_uri=tracking_uri,
                                   progress=progress, root=root, dry_run=dry_run))
        if rc in (2, 130):
            return rc
        status = max(status, rc)
        if not dry_run:
            tables = sorted((Path(root) / study.folder(name, span)).glob("*.csv"))
            _keep_seeds(tables, span)
            _with_commits(tables, tracking_uri)
    return status


# -- summaries -------------------------------------------------------------------------------

def summarise_study(study: Study, seeds: tuple[int, int] | None = None, root: Path = TUNING) -> pd.DataFrame:
    """One row per configuration and learner of ``study`` (its exported ``fig_training.csv``):
    mean SDC [Gbit] and discounted return (the learner's own objective, gamma as trained; where
    the table has it) over the seeds, and against the closest of the report's heuristics on the
    same seeds (:func:`reports.objective.heuristics_for`: same layouts and fading) the wins and
    the mean paired difference with its 95% BCa interval, the mean per-seed SDC ratio, for the
    codebook learners the best-beam hit rate, and on a configuration's own seeds whether it
    meets its :class:`Rule`; written to ``results/tuning/<study>/summary[_sFIRST-LAST].csv``.
    ``seeds``: every configuration on these (default: each on its own)."""
    from reports.objective import heuristics_for, paired_comparison
    from uavdc.algorithms import get_algorithm

    suffix = "" if seeds is None or seeds == study.seeds else f"_s{seeds[0]}-{seeds[1] - 1}"
    rows = []
    for name in study.configs:
        config = study.config(name)
        first, stop = seeds or config.seeds
        table = root / study.folder(name, seeds) / f"{study.figure}.csv"
        if not table.exists():
            continue
        runs = pd.read_csv(table)
        runs = runs[(runs["seed"] >= first) & (runs["seed"] < stop)]
        present = set(runs["algorithm"])
        metrics = [m for m in METRICS if m in runs]
        for learner in sorted(a for a in present if get_algorithm(a).learner is not None):
            reference = heuristics_for(learner)[-1]
            if reference not in present:
                continue
            wide = runs[runs["algorithm"].isin([learner, reference])].pivot_table(
                index="seed", columns="algorithm", values=metrics).dropna()
            commits = runs.loc[runs["algorithm"] == learner, "commit"] if "commit" in runs else pd.Series([], dtype=str)
            row = {"config": name, "learner": learner, "reference": reference, "seeds": len(wide),
                   "commit": ";".join(dict.fromkeys(str(c)[:10] for c in commits))}
            for metric, scale in zip(METRICS, (1e-9, 1.0), strict=True):
                if metric not in metrics:
                    continue
                a, b = wide[metric][learner].to_numpy() * scale, wide[metric][reference].to_numpy() * scale
                paired = paired_comparison(a, b)                       # BCa, seeds resampled together
                row.update({f"{metric}": a.mean(), f"{metric}_reference": b.mean(),
                            f"{metric}_wins": paired["wins"], f"{metric}_diff": paired["estimate"],
                            f"{metric}_low": paired["ci_low"], f"{metric}_high": paired["ci_high"]})
            row["sdc_ratio"] = float(np.mean(wide["sdc"][learner] / wide["sdc"][reference]))   # paired, per seed
            if "beam_hit_best" in runs:
                row["beam_hit_best"] = runs.loc[runs["algorithm"] == learner, "beam_hit_best"].mean()
            if config.rule is not None and (first, stop) == config.seeds and config.rule.metric in metrics:
                row["rule"] = "met" if config.rule.met(row) else "not met"
            rows.append(row)
    out = pd.DataFrame(rows)
    if not out.empty:
        (root / study.name).mkdir(parents=True, exist_ok=True)
        out.round(4).to_csv(root / study.name / f"summary{suffix}.csv", index=False)
    return out


def describe(study: Study) -> str:
    """What ``list`` prints for ``study``."""
    lines = [f"{study.name} (round {study.round}): {study.question}",
             f"  {study.figure} x {', '.join(study.algorithms)}, seeds {study.seeds[0]}-{study.seeds[1] - 1}, "
             f"preset {study.preset}, MLflow experiment {study.mlflow_experiment}"]
    if study.verdict:
        lines.append(f"  verdict: {study.verdict}")
    if study.ran_on:
        lines += [f"  ran on {study.ran_on[:7]}: its committed tables are that record (their commit "
                  "column); a rerun runs on today's code and is exported with today's commit",
                  f"  commit from: {study.commit_source}"]
    if study.defaults_then:
        lines.append(f"  defaults then, today's differ (a rerun takes today's): {' '.join(study.defaults_then)}")
    if study.overrides:
        lines.append(f"  every configuration: {' '.join(study.overrides)}")
    for name, own in study.configs.items():
        config = study.config(name)
        notes = [f"{a} {b}" for a, b, default in (
            ("algorithms", ", ".join(config.algorithms), config.algorithms == study.algorithms),
            ("seeds", f"{config.seeds[0]}-{config.seeds[1] - 1}", config.seeds == study.seeds),
            ("folder", f"results/tuning/{config.folder}", config.folder == f"{study.name}/{name}"),
            ("ran on", (config.ran_on or "")[:7], config.ran_on == study.ran_on)) if not default]
        notes += [text for text in (own.note, own.rule and f"rule: {own.rule.text}") if text]
        lines.append(f"    {name}: {' '.join(own.overrides) or '(no overrides)'}"
                     + (f"  [{'; '.join(notes)}]" if notes else ""))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sweeps.studies", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the studies and their configurations")
    run = sub.add_parser("run", help="run or resume studies")
    run.add_argument("studies", nargs="+", choices=list(STUDIES))
    run.add_argument("--only", default=None, help="comma list of configurations (default: all)")
    run.add_argument("--seeds", type=_seed_range, default=None, metavar="FIRST-LAST",
                     help="default: each configuration's own; the confirmation set is 110-119")
    run.add_argument("--workers", type=int, default=2)
    run.add_argument("--tracking-uri", default=None)
    run.add_argument("--no-progress", action="store_true")
    run.add_argument("--dry-run", action="store_true", help="print each configuration's job list, run nothing")
    summary = sub.add_parser("summary", help="per configuration: means and paired differences against the heuristic")
    summary.add_argument("studies", nargs="+", choices=list(STUDIES))
    summary.add_argument("--seeds", type=_seed_range, default=None, metavar="FIRST-LAST")
    args = parser.parse_args(argv)
    if args.command == "summary":
        with pd.option_context("display.width", 200, "display.max_columns", 30):
            for name in args.studies:
                table = summarise_study(STUDIES[name], args.seeds)
                print(f"{name} (SDC in Gbit; differences learner - reference, 95% BCa, paired by seed)")
                print(table.to_string(index=False, float_format=lambda x: f"{x:.1f}") if not table.empty
                      else "  no exported tables yet")
        return 0
    if args.command == "list":
        print("\n\n".join(describe(study) for study in STUDIES.values()))
        return 0
    status = 0
    try:
        for name in args.studies:
            status = max(status, run_study(STUDIES[name], only=args.only.split(",") if args.only else None,
                                           seeds=args.seeds, workers=args.workers, tracking_uri=args.tracking_uri,
                                           progress=not args.no_progress, dry_run=args.dry_run))
            if status in (2, 130):
                break
    except ValueError as exc:
        parser.error(str(exc))
    return status


if __name__ == "__main__":
    sys.exit(main())

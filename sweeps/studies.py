"""``python -m sweeps.studies``: the tuning studies as one declarative list, and one runner.

A study is a set of configurations of one figure's sweep (each an ``--set`` override list),
run on the tuning seeds (100-109; a confirmation on 110-119), never the evaluation seeds 0-9.
Each configuration is exported into ``results/tuning/<study>/<config>/`` (the sweep's own
tables) with a ``commit`` column naming the git commit every run ran on (from its MLflow
tags), so a table says what code made it. The MLflow records go to experiment ``<study>``
in the tracking store (default: the project's ``mlflow.db``).

    python -m sweeps.studies list
    python -m sweeps.studies run r6_rla_optimiser            # every configuration of a study
    python -m sweeps.studies run r6_rla_optimiser --only lr_1e-3,base --seeds 110-119
    python -m sweeps.studies summary r6_rla_optimiser        # per configuration, paired by seed

Rerunning a study resumes it (finished runs are skipped). Folders of ``results/tuning/``
without a study here are older rounds, described by ``results/tuning/README.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from uavdc.provenance import project_root

__all__ = ["Study", "STUDIES", "run_study", "main"]

TUNING = project_root() / "results" / "tuning"
TUNING_SEEDS = (100, 110)
"""seeds 100-109: tune; 110-119: confirm a choice once; 0-9 are for the reported figures"""


@dataclass(frozen=True)
class Study:
    name: str
    """folder under ``results/tuning/`` and MLflow experiment"""
    question: str
    """what the study decides"""
    configs: dict[str, tuple[str, ...]]
    """configuration name -> ``--set FIELD=VALUE`` overrides (empty: today's defaults)"""
    algorithms: tuple[str, ...] = ("rla", "greedy")
    figure: str = "fig_training"
    preset: str = "paper"
    seeds: tuple[int, int] = TUNING_SEEDS
    """first seed, one past the last"""
    extra: dict[str, str] = field(default_factory=dict)
    """notes per configuration (labelled variants of ours, ...)"""


STUDIES: dict[str, Study] = {s.name: s for s in (
    Study("r6_rla_optimiser",
          "RLA's optimiser within what the paper leaves open: learning rate, target update, "
          "warm-up, batch and replay size (the RLA-below-greedy gap of issue 21)",
          {"base": (),
           "lr_1e-3": ("agent.lr=1e-3",),
           "lr_2.5e-4": ("agent.lr=2.5e-4",),
           "tau_0.01": ("agent.target_tau=0.01",),
           "hard_target": ("agent.target_tau=1.0", "agent.target_update_interval=500"),
           "warmup_3000": ("agent.learning_starts=3000",),
           "batch_64": ("agent.batch_size=64",),
           "replay_20k": ("agent.buffer_capacity=20000",),
           # labelled variants of ours: the greedy flyer's episodes as the warm-up (DQfD-style)
           "greedy_warmup": ("agent.warmup_policy=greedy",),
           "greedy_warmup_3000": ("agent.warmup_policy=greedy", "agent.learning_starts=3000"),
           "batch_64_greedy_warmup": ("agent.batch_size=64", "agent.warmup_policy=greedy")},
          extra={"greedy_warmup": "ours: demonstrations instead of the uniform warm-up",
                 "greedy_warmup_3000": "ours: 100 episodes of demonstrations"}),
    Study("r6_alo_plus_beams",
          "ALO+ beam head towards the information limit: the one-hot of the observed strongest "
          "beam as a head input, the beam loss masked to transmitting GNs (ours)",
          {"base": (),
           "onehot": ("agent.beam_input=onehot",),
           "onehot_masked": ("agent.beam_input=onehot", "agent.beam_loss=transmitting")},
          algorithms=("alo_plus", "greedy_codebook")),
)}


def _seed_range(text: str) -> tuple[int, int]:
    lo, _, hi = text.partition("-")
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


def _with_commits(table: Path, tracking_uri: str | None) -> None:
    """Add the ``commit`` column (each run's ``mlflow.source.git.commit`` tag) to ``table``."""
    from mlflow import MlflowClient

    from .tracking import default_tracking_uri

    frame = pd.read_csv(table)
    if "run_id" not in frame or frame.empty:
        return
    client = MlflowClient(tracking_uri or default_tracking_uri())
    commits = {rid: client.get_run(rid).data.tags.get("mlflow.source.git.commit", "unknown")
               for rid in frame["run_id"].dropna().unique()}
    frame["commit"] = frame["run_id"].map(commits)
    frame.to_csv(table, index=False)


def run_study(study: Study, *, only: Sequence[str] | None = None, seeds: tuple[int, int] | None = None,
              workers: int = 2, tracking_uri: str | None = None, progress: bool = True,
              root: Path = TUNING) -> int:
    """Run (or resume) the configurations of ``study`` into ``root/<study>/``; returns the
    number of failed runs."""
    from .run import sweep

    names = list(only or study.configs)
    unknown = [n for n in names if n not in study.configs]
    if unknown:
        raise ValueError(f"--only: unknown configuration(s) {unknown} of study {study.name!r}; "
                         f"valid: {list(study.configs)}")
    first, stop = seeds or study.seeds
    from uavdc.overrides import parse_overrides

    failed = 0
    for name in names:
        folder = root / study.name / (name if (first, stop) == study.seeds else f"{name}_s{first}-{stop - 1}")
        report = sweep([study.figure], preset=study.preset, seeds=stop - first, first_seed=first,
                       algorithms=list(study.algorithms), overrides=parse_overrides(list(study.configs[name])),
                       workers=workers, tracking_uri=tracking_uri, experiment=study.name,
                       results_dir=folder, progress=progress)
        failed += len(report.failed)
        for table in report.exported:
            _with_commits(Path(table), tracking_uri)
    return failed


def reference_for(learner: str) -> str:
    """The heuristic a study holds ``learner`` against: the closest of the report's
    (:func:`reports.objective.heuristics_for`): greedy_codebook for a codebook learner, else
    greedy (same layouts and fading at the same seed)."""
    from reports.objective import heuristics_for

    return heuristics_for(learner)[-1]


def summarise_study(study: Study, seeds: tuple[int, int] | None = None, root: Path = TUNING) -> pd.DataFrame:
    """One row per configuration and learner of ``study`` (its exported ``fig_training.csv``):
    mean SDC [Gbit] and discounted return (the learner's own objective, gamma as trained) over
    the seeds, and against the heuristic of :func:`reference_for` on the same seeds the wins and the
    mean paired difference with its 95% BCa interval, the mean per-seed SDC ratio, and for the
    codebook learners the best-beam hit rate; written to
    ``results/tuning/<study>/summary[_sFIRST-LAST].csv``."""
    from reports.objective import paired_comparison
    from uavdc.algorithms import get_algorithm

    first, stop = seeds or study.seeds
    suffix = "" if (first, stop) == study.seeds else f"_s{first}-{stop - 1}"
    rows = []
    for name in study.configs:
        table = root / study.name / f"{name}{suffix}" / f"{study.figure}.csv"
        if not table.exists():
            continue
        runs = pd.read_csv(table)
        runs = runs[(runs["seed"] >= first) & (runs["seed"] < stop)]
        present = set(runs["algorithm"])
        for learner in sorted(a for a in present if get_algorithm(a).learner is not None):
            reference = reference_for(learner)
            if reference not in present:
                continue
            wide = runs[runs["algorithm"].isin([learner, reference])].pivot_table(
                index="seed", columns="algorithm", values=["sdc", "discounted_return"]).dropna()
            row = {"config": name, "learner": learner, "reference": reference, "seeds": len(wide),
                   "commit": runs["commit"].iloc[0][:10] if "commit" in runs else ""}
            for metric, scale in (("sdc", 1e-9), ("discounted_return", 1.0)):
                a, b = wide[metric][learner].to_numpy() * scale, wide[metric][reference].to_numpy() * scale
                paired = paired_comparison(a, b)                       # BCa, seeds resampled together
                row.update({f"{metric}": a.mean(), f"{metric}_reference": b.mean(),
                            f"{metric}_wins": paired["wins"], f"{metric}_diff": paired["estimate"],
                            f"{metric}_low": paired["ci_low"], f"{metric}_high": paired["ci_high"]})
            row["sdc_ratio"] = float(np.mean(wide["sdc"][learner] / wide["sdc"][reference]))   # paired, per seed
            if "beam_hit_best" in runs:
                row["beam_hit_best"] = runs.loc[runs["algorithm"] == learner, "beam_hit_best"].mean()
            rows.append(row)
    out = pd.DataFrame(rows)
    if not out.empty:
        out.round(4).to_csv(root / study.name / f"summary{suffix}.csv", index=False)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sweeps.studies", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the studies and their configurations")
    run = sub.add_parser("run", help="run or resume studies")
    run.add_argument("studies", nargs="+", choices=sorted(STUDIES))
    run.add_argument("--only", default=None, help="comma list of configurations (default: all)")
    run.add_argument("--seeds", type=_seed_range, default=None, metavar="FIRST-LAST",
                     help="default: the study's (100-109); the confirmation set is 110-119")
    run.add_argument("--workers", type=int, default=2)
    run.add_argument("--tracking-uri", default=None)
    run.add_argument("--no-progress", action="store_true")
    summary = sub.add_parser("summary", help="per configuration: means and paired differences against the heuristic")
    summary.add_argument("studies", nargs="+", choices=sorted(STUDIES))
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
        for study in STUDIES.values():
            print(f"{study.name}: {study.question}\n  {study.figure} x {', '.join(study.algorithms)}, "
                  f"seeds {study.seeds[0]}-{study.seeds[1] - 1}, preset {study.preset}")
            for name, overrides in study.configs.items():
                print(f"    {name}: {' '.join(overrides) or '(defaults)'}")
        return 0
    failed = 0
    try:
        for name in args.studies:
            failed += run_study(STUDIES[name], only=args.only.split(",") if args.only else None,
                                seeds=args.seeds, workers=args.workers, tracking_uri=args.tracking_uri,
                                progress=not args.no_progress)
    except ValueError as exc:
        parser.error(str(exc))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

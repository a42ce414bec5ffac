"""Collect a tuning study's runs from its MLflow store into one tidy table (one row per run).

    python results/tuning/collect.py sqlite:////path/mlflow.db --experiment uavdc-tuning-readings \
        --out results/tuning/readings/runs.csv

Each row holds the fields a study varies (slot timing, observation, network size, omega, the
learner variants), the evaluation means (SDC in Gbit, Jain, the return and its coverage part,
GNs served, the codebook beam hit rates where the run recorded them) and the training reward
averaged over the last 10% of episodes, read from each run's ``run.json`` artifact, so runs made
before a metric was logged still give what their result dict holds. Printing ``--summary``
adds the mean and the per-seed values per configuration and algorithm.

Only runs of the current run-key schema (tag ``schema_version`` = ``sweeps.jobs.RUN_KEY_SCHEMA``)
are collected: their records hold every configuration field. Runs of an older schema, whose
records left fields out at their former values, are counted on stderr and skipped; collect them
with the code of the commit their study ran on (``run_study*.sh`` names it).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from sweeps.jobs import RUN_KEY_SCHEMA

GBIT = 1e9

# (column, section, field): the knobs the tuning studies turn
VARIED = [
    ("slot_timing", "scenario", "slot_timing"),
    ("omega", "scenario", "coverage_bonus"),
    ("fixed_beams", "scenario", "fixed_beams"),
    ("codebook_size", "scenario", "codebook_size"),
    ("observation", "agent", "observation"),
    ("hidden", "agent", "hidden"),
    ("batch_size", "agent", "batch_size"),
    ("train_every", "agent", "train_every"),
    ("q_decomposition", "agent", "q_decomposition"),
    ("beam_head", "agent", "beam_head"),
    ("beam_credit", "agent", "beam_credit"),
    ("noisy_sigma_floor", "agent", "noisy_sigma_floor"),
]
EVAL = ["reward", "coverage_return", "served", "beam_hit_best", "beam_hit_geometric", "beam_chance"]


def run_row(result: dict, run) -> dict:
    row = {"run_id": run.info.run_id, "algorithm": result["algorithm"], "seed": result["seed"]}
    for column, section, name in VARIED:
        value = result[section][name]
        row[column] = "x".join(map(str, value)) if isinstance(value, list) else value
    ev = result["eval"]
    row["sdc_Gbit"] = ev["sdc"] / GBIT
    row["jain"] = ev["jain"]
    for name in EVAL:
        row[name] = ev.get(name)
    rewards = [r for r in (result.get("history") or {}).get("reward", []) if r is not None]
    tail = max(1, len(rewards) // 10)
    row["train_reward_last10pct"] = float(np.mean(rewards[-tail:])) if rewards else None
    row["train_seconds"] = run.data.metrics.get("train_seconds")
    return row


def collect(tracking_uri: str, experiment: str) -> pd.DataFrame:
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        raise SystemExit(f"--experiment={experiment!r}: not in {tracking_uri}")
    runs = client.search_runs([exp.experiment_id], "attributes.status = 'FINISHED'", max_results=50_000)
    current = [r for r in runs if r.data.tags.get("schema_version") == str(RUN_KEY_SCHEMA)]
    if len(current) < len(runs):
        print(f"skipped {len(runs) - len(current)} FINISHED run(s) of another run-key schema than "
              f"{RUN_KEY_SCHEMA} (their records leave fields out; collect them with the code they "
              "ran on)", file=sys.stderr)
    if not current:
        raise SystemExit(f"--experiment={experiment!r}: no FINISHED runs of run-key schema {RUN_KEY_SCHEMA}")
    runs = current
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for run in runs:
            path = client.download_artifacts(run.info.run_id, "run.json", tmp)
            rows.append(run_row(json.loads(Path(path).read_text()), run))
    frame = pd.DataFrame(rows)
    knobs = [c for c, *_ in VARIED]
    return frame.sort_values([*knobs, "algorithm", "seed"]).reset_index(drop=True)


def summary(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and per-seed SDC / Jain / beam hit rate per configuration and algorithm; only the
    knobs that vary within the table are shown."""
    knobs = [c for c, *_ in VARIED if frame[c].astype(str).nunique() > 1]
    def per_seed(x):
        return " / ".join(f"{v:.0f}" if abs(v) >= 10 else f"{v:.2f}" for v in x)
    g = frame.groupby([*knobs, "algorithm"], dropna=False)
    out = g.agg(seeds=("seed", lambda s: ",".join(map(str, sorted(s)))),
                sdc_mean=("sdc_Gbit", "mean"), sdc_per_seed=("sdc_Gbit", per_seed),
                jain_mean=("jain", "mean"), reward_mean=("train_reward_last10pct", "mean"),
                hit_best=("beam_hit_best", "mean"), hit_geometric=("beam_hit_geometric", "mean"),
                chance=("beam_chance", "mean"))
    share = (frame["coverage_return"] / frame["reward"]).groupby([frame[k] for k in [*knobs, "algorithm"]]).mean()
    out["coverage_share"] = share.reindex(out.index)
    return out.reset_index()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("tracking_uri")
    parser.add_argument("--experiment", required=True)
    parser.add_argument("--out", type=Path, required=True, help="CSV of one row per run")
    parser.add_argument("--summary", type=Path, help="also write the per-configuration summary CSV here")
    args = parser.parse_args(argv)
    frame = collect(args.tracking_uri, args.experiment)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out, index=False)
    table = summary(frame)
    if args.summary:
        table.to_csv(args.summary, index=False)
    with pd.option_context("display.width", 200, "display.max_columns", 30):
        print(table.round(3).to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())

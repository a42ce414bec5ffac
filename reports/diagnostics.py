"""Diagnostics behind the report's explanations: ``python -m reports.diagnostics [--seeds N]``.

``codebook``: how much SDC each family of receive beams can deliver on the paper's default
scenario when the flight is the same for all of them (the ``greedy`` reference: nearest
unserved GN, full power), so that only the beams differ:

- ``mmse``: RLA's inner loop (closed form, channel known);
- ``fixed``: FBS's beams (steered at each GN's geometric direction at the slot's position);
- ``codebook, aimed from q[n]``: ALO's DFT codebook, each GN's beam the one nearest its
  direction from where the slot's move ends (the best a codebook chooser can do);
- ``codebook, aimed from q[n-1]``: the same, aimed from where the UAV was when it chose (what a
  chooser gets that does not anticipate its own move: ALO picks beams and move together, one
  branch each, from the same observation);
- ``codebook, random``: a uniformly random DFT beam per GN (and random flight).

No training: each row is 10 evaluation episodes (fresh fading) of one layout seed. Writes
``results/diag_codebook.csv`` (``seed, variant, flight, beamformer, sdc, energy_efficiency,
jain``); the report tabulates it.

``inner_loop`` (``--inner-loop-seeds N``, default 5): RLA trained once per seed with the MMSE
inner loop on the quick budget, then its greedy policy evaluated twice on the same fading, once
with MMSE and once with the paper's SCA + SDR beams. It isolates the beamformer from training:
``fig_inner_loop`` trains with each inner loop, and two trainings fed rates that differ in the
ninth digit can part ways at some argmax and end in different policies. Writes
``results/diag_inner_loop.csv`` (``seed, sdc_mmse, sdc_sca, eval_seconds_mmse,
eval_seconds_sca``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from uavdc.config import get_preset
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import evaluate, summarise
from uavdc.policies import GreedyPolicy, RandomPolicy
from uavdc.training import greedy_policy, train

__all__ = ["CODEBOOK_VARIANTS", "codebook_table", "inner_loop_table", "main"]

ROOT = Path(__file__).resolve().parents[1]

CODEBOOK_VARIANTS = {
    # variant: (flight policy, beamformer, greedy aim)
    "MMSE (RLA's inner loop)": ("greedy", "mmse", None),
    "fixed geometric (FBS)": ("greedy", "fixed", None),
    "codebook, aimed from q[n]": ("greedy", "codebook", "landing"),
    "codebook, aimed from q[n-1]": ("greedy", "codebook", "current"),
    "codebook, random": ("random", "codebook", None),
}
"""the variants of :func:`codebook_table`, in report order"""


def codebook_table(seeds: Sequence[int], episodes: int = 10, preset: str = "paper") -> pd.DataFrame:
    """One row per (seed, variant): evaluation means over ``episodes`` fresh-fading episodes
    on the layout of ``seed`` (the same layout and fading draws for every variant)."""
    scenario = get_preset(preset).scenario
    rows = []
    for seed in seeds:
        for variant, (flight, beamformer, aim) in CODEBOOK_VARIANTS.items():
            env = DataCollectionEnv(scenario, beamformer, layout_seed=int(seed))
            policy = (GreedyPolicy(env, aim=aim or "landing") if flight == "greedy"
                      else RandomPolicy(env, int(seed)))
            ev = summarise(evaluate(policy, env, episodes, seed=int(seed)))
            rows.append({"seed": int(seed), "variant": variant, "flight": flight,
                         "beamformer": beamformer, "sdc": ev["sdc"],
                         "energy_efficiency": ev["energy_efficiency"], "jain": ev["jain"]})
    return pd.DataFrame(rows)


def inner_loop_table(seeds: Sequence[int], preset: str = "quick") -> pd.DataFrame:
    """One row per seed: RLA trained with MMSE, its greedy policy evaluated with MMSE and with
    SCA + SDR beams on the same evaluation fading (``preset``'s evaluation episodes)."""
    base = get_preset(preset)
    rows = []
    for seed in seeds:
        result = train("rla", base.scenario, base.agent, int(seed))
        policy = greedy_policy(result.agent)
        row: dict = {"seed": int(seed)}
        for beamformer in ("mmse", "sca"):
            env = DataCollectionEnv(base.scenario, beamformer, base.agent.observation,
                                    layout_seed=int(seed))
            t0 = time.perf_counter()
            ev = summarise(evaluate(policy, env, base.agent.eval_episodes, seed=int(seed)))
            row[f"eval_seconds_{beamformer}"] = time.perf_counter() - t0
            row[f"sdc_{beamformer}"] = ev["sdc"]
        rows.append(row)
    return pd.DataFrame(rows, columns=["seed", "sdc_mmse", "sdc_sca", "eval_seconds_mmse",
                                       "eval_seconds_sca"])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m reports.diagnostics",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=10, help="layout seeds 0..N-1 (default 10)")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes per seed")
    parser.add_argument("--inner-loop-seeds", type=int, default=5,
                        help="seeds of the inner-loop swap (quick RLA trainings; 0: skip it)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "diag_codebook.csv")
    parser.add_argument("--inner-loop-out", type=Path, default=ROOT / "results" / "diag_inner_loop.csv")
    args = parser.parse_args(argv)
    for name in ("seeds", "episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name}={getattr(args, name)}: must be >= 1")
    if args.inner_loop_seeds < 0:
        parser.error(f"--inner-loop-seeds={args.inner_loop_seeds}: must be >= 0")
    table = codebook_table(range(args.seeds), args.episodes)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False)
    means = table.groupby("variant", sort=False)["sdc"].mean() / 1e9
    print("\n".join(f"{v:32s} SDC {m:8.1f} Gbit" for v, m in means.items()), file=sys.stderr)
    print(f"wrote {args.out}", file=sys.stderr)
    if args.inner_loop_seeds:
        swap = inner_loop_table(range(args.inner_loop_seeds))
        args.inner_loop_out.parent.mkdir(parents=True, exist_ok=True)
        swap.to_csv(args.inner_loop_out, index=False)
        rel = ((swap["sdc_sca"] - swap["sdc_mmse"]) / swap["sdc_mmse"]).abs().max()
        print(f"inner-loop swap: max |SCA - MMSE| / MMSE = {rel:.2e}; evaluation SCA / MMSE "
              f"time {(swap['eval_seconds_sca'] / swap['eval_seconds_mmse']).median():.0f}x; "
              f"wrote {args.inner_loop_out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

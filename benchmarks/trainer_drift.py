"""The seed-stacked trainer against the single-seed trainer it replaced: where the two part ways,
and how far apart their results end up.

    python -m benchmarks.trainer_drift                          # RLA, seeds 110-119, paper preset
    python -m benchmarks.trainer_drift --algorithm fbs --seeds 110-114 --episodes 100
    python -m benchmarks.trainer_drift --out drift.csv          # the per-seed table as CSV (with the commit)

:func:`reference_train` is Algorithm 1 one seed at a time, the way runs trained before the
seed-stacked trainer: the Gymnasium env (:class:`uavdc.env.DataCollectionEnv`), the single-seed
agent's own ``update`` (its hand-written backward and fused Adam, tested against autograd in
``tests/test_agents.py``), and the same random streams as :func:`uavdc.training.train_stack`
(``_run_seeds``: training fading, evaluation fading, agent, warm-up). Both trainers compute
the same algorithm; they differ in float rounding only (autograd and batched matmuls against the
hand-written backward). For each seed this prints:

- ``first_divergent_episode``: the first training episode whose SDC differs between the two by
  more than ``1e-6`` relative. Before it the two agree to float rounding; from it on one greedy
  argmax has flipped somewhere and the runs follow different trajectories;
- each trainer's evaluation SDC [Gbit] and discounted return (``agent.eval_episodes`` episodes on
  the evaluation fading, noise off), and the paired difference stacked - reference, with the mean
  over seeds and its 95% BCa interval (``reports.stats``).

A difference whose interval straddles 0 is the learner's run-to-run spread, the same that two
runs of one configuration differing in one rounding would show; one that excludes 0 on many
seeds would point to a difference in the algorithm. ``tests/test_stacked.py`` checks the first
episodes agree on a small budget. The stacked trainer trains the seeds as one stack of S (a seed's
numbers do not depend on S: ``tests/test_stacked.py``), so the comparison costs one stack and S
single runs.

Variants that only the stacked trainer trains (``beam_loss='transmitting'``, so ``alo_plus``) and
the greedy warm-up are refused before anything runs.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch
from threadpoolctl import threadpool_limits

from uavdc import metrics
from uavdc.algorithms import check_agent_config, get_algorithm
from uavdc.config import AgentConfig, Scenario, get_preset
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import evaluate, summarise
from uavdc.training import _run_seeds, greedy_policy, make_run_agent, train_stack

DIVERGENCE_RTOL = 1e-6
"""two episodes' SDC closer than this (relative) count as the same to float rounding"""


def _check(algorithm: str, cfg: AgentConfig) -> AgentConfig:
    algo = get_algorithm(algorithm)
    if algo.learner is None:
        raise ValueError(f"--algorithm={algorithm!r}: a heuristic reference has no trainer to compare")
    if algo.agent_overrides:
        cfg = cfg.replace(**dict(algo.agent_overrides))
    if cfg.beam_loss != "all":
        raise ValueError(f"--algorithm={algorithm!r}: beam_loss={cfg.beam_loss!r} trains in the stacked "
                         "trainer only, so there is no single-seed reference")
    if cfg.random_warmup and cfg.warmup_policy != "uniform":
        raise ValueError(f"agent.warmup_policy={cfg.warmup_policy!r}: the reference loop has the uniform "
                         "warm-up only")
    return cfg


def reference_train(algorithm: str, scenario: Scenario, agent_config: AgentConfig, seed: int
                    ) -> tuple[list[float], Any]:
    """Train one seed with the single-seed agent on the Gymnasium env (same streams as
    ``train_stack``); returns the per-episode training SDC [bit] and the trained agent."""
    algo = get_algorithm(algorithm)
    cfg = _check(algorithm, agent_config)
    train_seed, _, agent_seed, warmup_ss = _run_seeds(seed)
    env = DataCollectionEnv(scenario, algo.beamformer, cfg.observation, layout_seed=seed)
    agent = make_run_agent(algo.learner, scenario, cfg, algo.beamformer, env, agent_seed)
    torch.set_num_threads(cfg.torch_threads)                   # as train_stack: one thread each
    with threadpool_limits(limits=1):
        return _reference_loop(env, agent, cfg, scenario, train_seed, np.random.default_rng(warmup_ss))


def _reference_loop(env, agent, cfg: AgentConfig, scenario: Scenario, train_seed: int, warmup
                    ) -> tuple[list[float], Any]:
    N, nvec = scenario.num_slots, env.action_space.nvec
    per_gn_scale = cfg.reward_scale / scenario.reference_volume                 # per-GN credit
    sdc = []
    for episode in range(1, cfg.episodes + 1):
        obs, _ = env.reset(seed=train_seed) if episode == 1 else env.reset()
        data = np.zeros((N, scenario.num_gns))                                  # [N, K] bit
        for n in range(N):
            if cfg.random_warmup and agent.steps < agent.learning_starts:
                action = warmup.integers(0, nvec)
            else:
                action = agent.act(obs, explore=True)
            next_obs, reward, terminated, _, info = env.step(action)
            agent.store(obs, action, cfg.reward_scale * reward, next_obs, terminated,
                        per_gn_scale * info["data"] if agent.per_gn_credit else None)
            if agent.steps % cfg.train_every == 0:
                for _ in range(cfg.updates_per_step):
                    agent.update()
            data[n] = info["data"]
            obs = next_obs
        sdc.append(metrics.sdc(data))
    return sdc, agent


def _evaluation(agent, algorithm: str, scenario: Scenario, cfg: AgentConfig, seed: int) -> list:
    _, eval_seed, _, _ = _run_seeds(seed)
    env = DataCollectionEnv(scenario, get_algorithm(algorithm).beamformer, cfg.observation, layout_seed=seed)
    with threadpool_limits(limits=1):
        return evaluate(greedy_policy(agent), env, cfg.eval_episodes, seed=eval_seed, gamma=cfg.gamma,
                        reward_scale=cfg.reward_scale)


def first_divergence(a: Sequence[float], b: Sequence[float], rtol: float = DIVERGENCE_RTOL) -> int | None:
    """The first 1-based episode where ``a`` and ``b`` differ by more than ``rtol`` relative."""
    for i, (x, y) in enumerate(zip(a, b), start=1):
        if abs(x - y) > rtol * max(abs(x), abs(y), 1.0):
            return i
    return None


def compare(algorithm: str, scenario: Scenario, agent_config: AgentConfig, seeds: Sequence[int]) -> pd.DataFrame:
    """One row per seed: where the two trainers part ways and their evaluations."""
    cfg = _check(algorithm, agent_config)
    stacked = train_stack(algorithm, scenario, agent_config, list(seeds))
    rows = []
    for seed, result in zip(seeds, stacked):
        if isinstance(result, Exception):
            raise result
        ref_sdc, ref_agent = reference_train(algorithm, scenario, agent_config, seed)
        ref = summarise(_evaluation(ref_agent, algorithm, scenario, cfg, seed))
        stack = summarise(result.evaluation)
        rows.append({"algorithm": algorithm, "seed": seed,
                     "first_divergent_episode": first_divergence(ref_sdc, result.history["sdc"]),
                     "episodes": cfg.episodes,
                     "reference_sdc_Gbit": ref["sdc"] / 1e9, "stacked_sdc_Gbit": stack["sdc"] / 1e9,
                     "reference_discounted_return": ref["discounted_return"],
                     "stacked_discounted_return": stack["discounted_return"]})
    return pd.DataFrame(rows)


def _seed_range(text: str) -> list[int]:
    lo, sep, hi = text.partition("-")
    try:
        first, last = int(lo), int(hi if sep else lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: expected FIRST-LAST, e.g. 110-119") from None
    if first < 0 or last < first + 1:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: need 0 <= FIRST < LAST (two seeds at "
                                         "least, for a paired interval)")
    return list(range(first, last + 1))


def main(argv: Sequence[str] | None = None) -> int:
    from reports.stats import difference_interval
    from uavdc.algorithms import ALGORITHMS
    from uavdc.config import PRESETS

    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.trainer_drift", description=__doc__.split("\n\n")[0],
        epilog="Cost: one stack of the seeds plus one single-seed run per seed (RLA, seeds 110-119, "
               "paper preset: about 15 min on one core).")
    learners = sorted(n for n, a in ALGORITHMS.items() if a.learner is not None)
    parser.add_argument("--algorithm", default="rla", choices=learners,
                        help="a learner (default rla); alo_plus trains in the stacked trainer only")
    parser.add_argument("--seeds", type=_seed_range, default=_seed_range("110-119"), metavar="FIRST-LAST",
                        help="default 110-119, the confirmation seeds")
    parser.add_argument("--preset", default="paper", choices=sorted(PRESETS), help="budget (default paper)")
    parser.add_argument("--episodes", type=int, default=None, help="E_max (default: the preset's)")
    parser.add_argument("--out", type=Path, default=None,
                        help="write the per-seed table here as CSV (with the commit); checked before any run")
    args = parser.parse_args(argv)
    preset = get_preset(args.preset)
    try:
        agent = preset.agent if args.episodes is None else preset.agent.replace(episodes=args.episodes)
        _check(args.algorithm, agent)
        check_agent_config(args.algorithm, agent)
    except ValueError as err:
        parser.error(str(err))
    if args.out is not None and not args.out.parent.is_dir():
        parser.error(f"--out={str(args.out)!r}: folder {str(args.out.parent)!r} does not exist")
    table = compare(args.algorithm, preset.scenario, agent, args.seeds)
    if args.out:
        from uavdc.provenance import git_commit, git_dirty

        commit = git_commit()
        table.assign(commit=f"{commit}{'-dirty' if git_dirty() else ''}" if commit else "unknown"
                     ).to_csv(args.out, index=False)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for metric in ("sdc_Gbit", "discounted_return"):
        a, b = table[f"stacked_{metric}"], table[f"reference_{metric}"]
        mean, low, high, _ = difference_interval(a, b, paired=True)
        diff = a - b
        print(f"{metric}: stacked - reference {mean:+.1f} [{low:+.1f}, {high:+.1f}] (95% BCa over "
              f"{len(diff)} seeds; stacked higher on {(diff > 0).sum()}/{len(diff)}; mean |difference| "
              f"{diff.abs().mean():.1f}, SD {diff.std():.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

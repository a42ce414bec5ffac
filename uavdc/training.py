"""Training and evaluation of one run (Algorithms 1 and 2 of the paper).

One seed drives every random draw of a run: it fixes the GN layout, and a
``numpy.random.SeedSequence(seed)`` spawns the training fading stream, the evaluation fading
stream and the agent's stream (network initialisation, noise, replay sampling, epsilon).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from .algorithms import get_algorithm
from .config import READING_FIELDS, AgentConfig, Scenario
from .env import DataCollectionEnv
from .evaluation import EpisodeResult, evaluate, run_episode, summarise
from .policies import POLICIES, make_policy
from .provenance import package_versions

__all__ = ["TrainResult", "train", "run", "greedy_policy", "make_agent"]

RESULT_SCHEMA = 1


@dataclass
class TrainResult:
    algorithm: str
    seed: int
    scenario: Scenario
    agent_config: AgentConfig
    history: dict[str, list]  # one entry per training episode; loss None before the first update
    evaluation: list[EpisodeResult]  # greedy policy (noise off) on fresh fading
    gn_positions: np.ndarray  # (K, 2) [m]
    timing: dict[str, float]
    agent: Any = field(default=None, repr=False)  # the trained agent (None for heuristics)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready record: what the CLI writes and MLflow stores."""
        ev = summarise(self.evaluation)
        ev["gn_positions"] = self.gn_positions.tolist()
        return {
            "schema": RESULT_SCHEMA,
            "algorithm": self.algorithm,
            "seed": self.seed,
            "scenario": self.scenario.to_dict(),
            "agent": self.agent_config.to_dict(),
            "history": self.history,
            "eval": ev,
            "timing": self.timing,
            "versions": package_versions(("numpy", "torch")),
        }

    def save_checkpoint(self, path: str | Path) -> None:
        if self.agent is None:
            raise ValueError(f"algorithm={self.algorithm!r} is a heuristic: nothing to checkpoint")
        self.agent.save(path)


def make_agent(learner: str, obs_dim: int, branch_sizes, config: AgentConfig, total_steps: int,
               seed: int, learning_starts: int, *, beam_branches: int = 0, gn_index=None):
    """``beam_branches``/``gn_index``: the codebook branches and the observation layout, used
    by the variants (``beam_head``, ``beam_credit``; docs/agents.md)."""
    from .agents import DDQNAgent, FDQNAgent

    cls = {"fdqn": FDQNAgent, "ddqn": DDQNAgent}[learner]
    return cls(obs_dim, branch_sizes, config, total_steps=total_steps, seed=seed,
               learning_starts=learning_starts, beam_branches=beam_branches, gn_index=gn_index)


def greedy_policy(agent) -> Callable[[np.ndarray, dict], np.ndarray]:
    """The learned policy with exploration off (noise-free means / epsilon 0)."""
    return lambda obs, info: agent.act(obs, explore=False)


def train(algorithm: str, scenario: Scenario, agent_config: AgentConfig, seed: int, *,
          beamformer: str | None = None, progress: Callable[[int, dict], None] | None = None) -> TrainResult:
    """Train ``algorithm`` for ``agent_config.episodes`` episodes and evaluate its greedy policy
    over ``agent_config.eval_episodes`` episodes on fresh fading.

    ``beamformer`` overrides the algorithm's inner loop (e.g. ``"sca"`` for RLA).
    ``progress(episode, row)`` is called after every training episode.
    """
    algo = get_algorithm(algorithm)
    if algo.agent_overrides:                                     # a named variant (ours)
        agent_config = agent_config.replace(**dict(algo.agent_overrides))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed={seed!r}: must be a non-negative integer")
    seed = int(seed)
    cfg = agent_config
    torch.set_num_threads(cfg.torch_threads)
    # children 0..2 keep their streams whatever is spawned after them
    train_ss, eval_ss, agent_ss, warmup_ss = np.random.SeedSequence(seed).spawn(4)
    train_seed = int(train_ss.generate_state(1)[0])
    eval_seed = int(eval_ss.generate_state(1)[0])
    agent_seed = int(agent_ss.generate_state(1)[0])

    # a heuristic that reads a particular observation (greedy_codebook: the compact channel
    # features) gets it whatever cfg.observation says; a learner sees cfg.observation
    observation = getattr(POLICIES.get(algo.policy), "required_observation", None) or cfg.observation

    def make_env() -> DataCollectionEnv:
        return DataCollectionEnv(scenario, beamformer or algo.beamformer, observation, layout_seed=seed)

    env = make_env()
    N = scenario.num_slots
    history: dict[str, list[float]] = {k: [] for k in
                                       ("reward", "sdc", "energy_efficiency", "jain", "loss", "exploration")}
    t0 = time.perf_counter()
    with threadpool_limits(limits=1):
        if algo.learner is None:  # heuristic reference: nothing to learn
            agent = None
            eval_policy = make_policy(algo.policy, env, seed=agent_seed)
        else:
            agent = make_agent(algo.learner, env.observation_space.shape[0], env.action_space.nvec.tolist(),
                               cfg, total_steps=cfg.episodes * N, seed=agent_seed,
                               learning_starts=cfg.learning_starts or max(N, cfg.episodes * N // 50),
                               beam_branches=scenario.num_gns if env.beamformer == "codebook" else 0,
                               gn_index=env.observation_layout.gn_index)
            per_gn_scale = cfg.reward_scale / scenario.reference_volume   # per-GN credit: D_k[n] / D_ref
            nvec = env.action_space.nvec
            warmup_rng = np.random.default_rng(warmup_ss)

            def explore(obs, info):
                if cfg.random_warmup and agent.steps < agent.learning_starts:
                    return warmup_rng.integers(0, nvec)  # uniform over every branch
                return agent.act(obs, explore=True)

            losses: list[float] = []

            def learn(obs, action, reward, next_obs, terminated, info):
                # store the transition in the replay, then, every `train_every` environment
                # steps, one minibatch update of the online network (the soft target update runs
                # inside the agent every `target_update_interval` updates)
                agent.store(obs, action, cfg.reward_scale * reward, next_obs, terminated,
                            per_gn_scale * info["data"] if agent.per_gn_credit else None)
                if agent.steps % cfg.train_every:
                    return
                loss = agent.update()
                if loss is not None:
                    losses.append(loss)

            # Algorithm 1: for each episode, for each slot: observe, act (outer loop), solve the
            # beamforming (inner loop, inside env.step), reward, store, sample, update.
            for episode in range(1, cfg.episodes + 1):
                losses.clear()
                ep = run_episode(env, explore, seed=train_seed if episode == 1 else None, on_step=learn)
                row = {"reward": ep.reward, "sdc": ep.sdc, "energy_efficiency": ep.energy_efficiency,
                       "jain": ep.jain, "loss": float(np.mean(losses)) if losses else None,
                       "exploration": float(agent.exploration)}
                for key, value in row.items():
                    history[key].append(value)
                if progress is not None:
                    progress(episode, row)
            eval_policy = greedy_policy(agent)
        t1 = time.perf_counter()
        evaluation = evaluate(eval_policy, make_env(), cfg.eval_episodes, seed=eval_seed)
    t2 = time.perf_counter()
    timing = {"train_seconds": t1 - t0, "eval_seconds": t2 - t1,
              "env_steps": (cfg.episodes * N if agent is not None else 0) + cfg.eval_episodes * N}
    return TrainResult(algo.name, seed, scenario, cfg, history, evaluation, env.gn_positions.copy(), timing, agent)


def run(algorithm: str, scenario: Scenario, agent: AgentConfig, seed: int, **kwargs) -> dict[str, Any]:
    """Train + evaluate one run and return its JSON-ready record (the sweep's job function)."""
    return train(algorithm, scenario, agent, seed, **kwargs).to_dict()


def config_from_dict(scenario: dict[str, Any], agent: dict[str, Any]) -> tuple[Scenario, AgentConfig]:
    """Rebuild validated configs from their ``to_dict`` forms (e.g. from a run JSON). A reading
    field missing from ``scenario`` is the value ``to_dict`` leaves out (``READING_FIELDS``: the
    code's behaviour before the field existed), not the current default."""
    scenario = {**READING_FIELDS, **scenario}
    agent = dict(agent)
    if "hidden" in agent:
        agent["hidden"] = tuple(agent["hidden"])
    names_s = {f.name for f in dataclasses.fields(Scenario)}
    names_a = {f.name for f in dataclasses.fields(AgentConfig)}
    bad = (set(scenario) - names_s) | (set(agent) - names_a)
    if bad:
        raise ValueError(f"unknown config field(s): {sorted(bad)}")
    return Scenario(**scenario), AgentConfig(**agent)

"""Training and evaluation of one run (Algorithms 1 and 2 of the paper).

One seed drives every random draw of a run: it fixes the GN layout, and a
``numpy.random.SeedSequence(seed)`` spawns the training fading stream, the evaluation fading
stream and the agent's stream (network initialisation, noise, replay sampling, epsilon).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from . import metrics
from .algorithms import BEAMFORMERS, check_agent_config, get_algorithm
from .config import AgentConfig, Scenario, check_count
from .evaluation import EpisodeResult, PerCopy, evaluate_stack, summarise
from .policies import POLICIES, make_policy
from .provenance import package_versions

__all__ = ["TrainResult", "train", "train_stack", "run", "run_stack", "greedy_policy", "make_agent"]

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
               seeds: Sequence[int], learning_starts: int, *, beam_branches: int = 0, gn_index=None,
               gn_names=None):
    """The :class:`~uavdc.agents.stacked.StackedAgent` of ``learner`` for the agent seeds
    ``seeds``. ``beam_branches``/``gn_index``/``gn_names``: the codebook branches and the
    observation layout, used by the variants (``beam_head``, ``beam_credit``; docs/agents.md)."""
    from .agents import StackedAgent

    return StackedAgent(learner, obs_dim, branch_sizes, config, total_steps, seeds,
                        learning_starts=learning_starts, beam_branches=beam_branches, gn_index=gn_index,
                        gn_names=gn_names)


def greedy_policy(agent) -> Callable[[np.ndarray, dict], np.ndarray]:
    """The learned policy of a stack of one (``StackedAgent.export``) with exploration off
    (noise-free means, no epsilon), for one observation ``[obs_dim]`` -> ``[nb]``."""
    return lambda obs, info: agent.greedy(np.asarray(obs)[None], training=False)[0]


def _run_seeds(seed: int) -> tuple[int, int, int, np.random.SeedSequence]:
    """The streams of one run: training fading, evaluation fading, agent, warm-up actions
    (children 0..2 keep their streams whatever is spawned after them)."""
    train_ss, eval_ss, agent_ss, warmup_ss = np.random.SeedSequence(seed).spawn(4)
    return (int(train_ss.generate_state(1)[0]), int(eval_ss.generate_state(1)[0]),
            int(agent_ss.generate_state(1)[0]), warmup_ss)


def _validation_seed(seed: int) -> int:
    """The validation fading stream of a run (``AgentConfig.validation_every``): the fifth child
    of ``SeedSequence(seed)``, so the four streams of :func:`_run_seeds` stay what they are."""
    return int(np.random.SeedSequence(seed).spawn(5)[4].generate_state(1)[0])


def _mean_over_rows(rows) -> np.ndarray:
    """The mean over the first axis of ``rows`` ``[n, S]`` (a list of ``[S]`` arrays or one
    array), each seed's column summed row by row. ``np.mean(axis=0)`` sums row by row when S >= 2
    but pairwise when S = 1 (one contiguous column), so from n = 8 rows on the last bit of a
    seed's mean would depend on the size of its stack; this is the S >= 2 order for every S."""
    rows = np.asarray(rows, dtype=float)
    total = rows[0].copy()
    for row in rows[1:]:
        total += row
    return total / len(rows)


def _validation_returns(stacked, venv, fading_seeds: list[int], episodes: int, gamma: float,
                        reward_scale: float) -> np.ndarray:
    """Per seed ``[S]``: the mean over ``episodes`` validation episodes of the discounted return
    (:func:`uavdc.evaluation.evaluate_stack`, the evaluation itself) of the stack's greedy policy
    (noise off). The fading streams restart from ``fading_seeds`` every round, so every round
    plays the same episodes; nothing is drawn from the training streams
    (``StackedAgent.greedy`` leaves the noise and its freshness flag as they were)."""
    results = evaluate_stack(lambda obs, infos: stacked.greedy(obs, training=False), venv, episodes,
                             fading_seeds, gamma=gamma, reward_scale=reward_scale)
    return _mean_over_rows([[r[e].discounted_return for r in results] for e in range(episodes)])


def train_stack(algorithm: str, scenario: Scenario, agent_config: AgentConfig, seeds: Sequence[int], *,
                beamformer: str | None = None,
                progress: Callable[[int, list[dict]], None] | None = None) -> list[TrainResult | Exception]:
    """Train ``algorithm`` for every seed of ``seeds`` in lockstep, one process (the
    seed-stacked trainer), and evaluate each seed's greedy policy over
    ``agent_config.eval_episodes`` episodes on fresh fading.

    Seed s trains on its own layout, fading, noise, replay and exploration streams; the stack
    only batches the arithmetic (:class:`uavdc.vec_env.VecDataCollectionEnv`,
    :class:`uavdc.agents.stacked.StackedAgent`), so a seed's result does not depend on which
    seeds share its stack (``tests/test_stacked.py`` checks it bit for bit). Returns one entry
    per seed, in order: its :class:`TrainResult`, or the exception that failed that seed alone
    (a non-finite reward or loss); the other seeds are unaffected.

    ``beamformer`` overrides the algorithm's inner loop (e.g. ``"sca"`` for RLA).
    ``progress(episode, rows)`` is called after every training episode with one history row
    per seed.
    """
    from .vec_env import VecDataCollectionEnv

    algo = get_algorithm(algorithm)
    check_agent_config(algorithm, agent_config)
    if algo.agent_overrides:                                     # a named variant (ours)
        agent_config = agent_config.replace(**dict(algo.agent_overrides))
    seeds = [check_count("seed", s, 0) for s in seeds]
    if not seeds:
        raise ValueError("seeds: need at least one")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds={seeds}: repeated seed")
    cfg = agent_config
    torch.set_num_threads(cfg.torch_threads)
    streams = [_run_seeds(s) for s in seeds]
    # a heuristic that reads a particular observation (greedy_codebook: the compact channel
    # features) gets it whatever cfg.observation says; a learner sees cfg.observation
    observation = getattr(POLICIES.get(algo.policy), "required_observation", None) or cfg.observation
    inner = beamformer or algo.beamformer

    N, S = scenario.num_slots, len(seeds)
    history = [{k: [] for k in ("reward", "sdc", "energy_efficiency", "jain", "loss", "exploration")}
               for _ in seeds]
    t0 = time.perf_counter()
    with threadpool_limits(limits=1):
        if algo.learner is None:  # heuristic reference: nothing to learn
            stacked = None
        else:
            venv = VecDataCollectionEnv(scenario, seeds, inner, observation)
            nvec = venv.single_action_space.nvec
            # E_max N training steps; learning from cfg.learning_starts transitions, 0 meaning 2% of
            # the training steps, at least one episode; beam branches with the codebook beamformer
            layout = venv.observation_layout
            stacked = make_agent(algo.learner, venv.single_observation_space.shape[0], nvec.tolist(), cfg,
                                 total_steps=cfg.episodes * N, seeds=[agent_seed for _, _, agent_seed, _ in streams],
                                 learning_starts=cfg.learning_starts or max(N, cfg.episodes * N // 50),
                                 beam_branches=scenario.num_gns if BEAMFORMERS[inner].agent_beams else 0,
                                 gn_index=layout.gn_index, gn_names=layout.gn_names)
            per_gn_scale = cfg.reward_scale / scenario.reference_volume   # per-GN credit: D_k[n] / D_ref
            warmup_rngs = [np.random.default_rng(w) for *_, w in streams]
            demonstrating = cfg.warmup_policy != "uniform"   # demonstrations (ours: DQfD-style)
            if demonstrating:
                demonstrators = PerCopy(make_policy(cfg.warmup_policy, venv.single(s)) for s in range(S))
            validating = cfg.validation_every > 0
            if validating:   # model selection on held-out episodes (ours; AgentConfig.validation_every)
                val_env = VecDataCollectionEnv(scenario, seeds, inner, observation)
                val_seeds = [_validation_seed(s) for s in seeds]
                best_score = np.full(S, -np.inf)
                best_episode = np.zeros(S, dtype=np.int64)
                best_online = stacked.online.flat.detach().clone()                 # [S, P]
                for h in history:
                    h["validation"] = []
            data = np.zeros((N, S, scenario.num_gns))
            powers = np.zeros((N, S, scenario.num_gns))
            # Algorithm 1: for each episode, for each slot: observe, act (outer loop), solve the
            # beamforming (inner loop, inside the env's step), reward, store, sample, update.
            for episode in range(1, cfg.episodes + 1):
                obs, infos = venv.reset(seed=[t for t, *_ in streams] if episode == 1 else None)
                if demonstrating:
                    demonstrators.reset(infos)
                returns = np.zeros(S)
                losses: list[np.ndarray] = []
                for n in range(N):
                    if cfg.random_warmup and stacked.steps < stacked.learning_starts:
                        if demonstrating:
                            actions = demonstrators(obs, infos)
                        else:
                            actions = np.stack([r.integers(0, nvec) for r in warmup_rngs])  # uniform
                    else:
                        actions = stacked.act(obs, explore=True)                         # [S, nb]
                    next_obs, reward, terminated, _, infos = venv.step(actions)
                    stacked.store(obs, actions, cfg.reward_scale * reward, next_obs, bool(terminated[0]),
                                  per_gn_scale * infos["data"] if stacked.per_gn_credit else None,
                                  gn_mask=infos["powers"] > 0 if stacked.buffer.gn_mask is not None else None)
                    if stacked.steps % cfg.train_every == 0:
                        for _ in range(cfg.updates_per_step):
                            loss = stacked.update()
                            if loss is not None:
                                losses.append(loss)
                    data[n], powers[n] = infos["data"], infos["powers"]
                    returns += reward
                    obs = next_obs
                exploration = stacked.exploration
                mean_loss = _mean_over_rows(losses) if losses else None
                rows = []
                for s in range(S):
                    per_gn = data[:, s].sum(axis=0)
                    row = {"reward": float(returns[s]), "sdc": metrics.sdc(data[:, s]),
                           "energy_efficiency": metrics.energy_efficiency(data[:, s], powers[:, s], scenario.tau),
                           "jain": metrics.jain_index(per_gn),
                           "loss": None if mean_loss is None else float(mean_loss[s]),
                           "exploration": float(exploration[s])}
                    for key, value in row.items():
                        history[s][key].append(value)
                    rows.append(row)
                if validating:
                    due = stacked.updates > 0 and (episode % cfg.validation_every == 0 or episode == cfg.episodes)
                    scores = (_validation_returns(stacked, val_env, val_seeds, cfg.validation_episodes, cfg.gamma,
                                                  cfg.reward_scale) if due else None)
                    for s in range(S):
                        if due and scores[s] > best_score[s] and s not in stacked.failures:
                            best_score[s], best_episode[s] = scores[s], episode
                            best_online[s] = stacked.online.flat.detach()[s]
                        history[s]["validation"].append(None if scores is None else float(scores[s]))
                        rows[s]["validation"] = history[s]["validation"][-1]
                if progress is not None:
                    progress(episode, rows)
            if validating:   # evaluate (and checkpoint) each seed's best-scoring online network
                with torch.no_grad():
                    for s in range(S):
                        if best_episode[s] > 0:
                            stacked.online.flat[s] = best_online[s]
        t1 = time.perf_counter()
        # evaluation: every seed's policy on its own layout and evaluation fading, the stack at once
        eval_env = VecDataCollectionEnv(scenario, seeds, inner, observation)
        if stacked is None:
            policy = PerCopy(make_policy(algo.policy, eval_env.single(s), seed=agent_seed)
                             for s, (_, _, agent_seed, _) in enumerate(streams))
        else:
            policy = lambda obs, infos: stacked.greedy(obs, training=False)  # noqa: E731
        evaluations = evaluate_stack(policy, eval_env, cfg.eval_episodes, [e for _, e, _, _ in streams],
                                     gamma=cfg.gamma, reward_scale=cfg.reward_scale)
        eval_seconds = (time.perf_counter() - t1) / S
        results: list[TrainResult | Exception] = []
        for s, seed in enumerate(seeds):
            if stacked is not None and s in stacked.failures:
                results.append(FloatingPointError(f"seed {seed}: {stacked.failures[s]}"))
                continue
            agent = None if stacked is None else stacked.export(s)
            timing = {"train_seconds": (t1 - t0) / S, "eval_seconds": eval_seconds,
                      "stack_size": S,
                      "env_steps": (cfg.episodes * N if agent is not None else 0) + cfg.eval_episodes * N}
            if agent is not None and cfg.validation_every > 0:
                timing["selected_episode"] = int(best_episode[s])   # 0: no round ran, the last weights
            results.append(TrainResult(algo.name, seed, scenario, cfg, history[s], evaluations[s],
                                       eval_env.gn_positions[s].copy(), timing, agent))
    return results


def train(algorithm: str, scenario: Scenario, agent_config: AgentConfig, seed: int, *,
          beamformer: str | None = None, progress: Callable[[int, dict], None] | None = None) -> TrainResult:
    """:func:`train_stack` with one seed (so a run alone has the numbers it has inside any
    stack): its :class:`TrainResult`, ``progress(episode, row)`` called with its row. Raises
    what failed the run (``FloatingPointError`` for a non-finite reward or loss)."""
    seed = check_count("seed", seed, 0)
    hook = None if progress is None else (lambda episode, rows: progress(episode, rows[0]))
    (result,) = train_stack(algorithm, scenario, agent_config, [seed], beamformer=beamformer, progress=hook)
    if isinstance(result, Exception):
        raise result
    return result


def run_stack(algorithm: str, scenario: Scenario, agent: AgentConfig, seeds: Sequence[int],
              **kwargs) -> list[dict[str, Any] | Exception]:
    """The sweep's stacked job function: :func:`train_stack` for ``seeds``, each entry the
    JSON-ready record of one seed or the exception that failed it. If the stack itself raises
    (an error no single seed could be blamed for), every seed is run again alone, so a
    healthy seed still finishes, with the numbers it would have had in the stack."""
    try:
        results = train_stack(algorithm, scenario, agent, seeds, **kwargs)
    except Exception:  # noqa: BLE001 - isolate the seed that broke the stack
        if len(seeds) == 1:
            raise
        results = []
        for seed in seeds:
            try:
                results.append(train_stack(algorithm, scenario, agent, [seed], **{
                    k: v for k, v in kwargs.items() if k != "progress"})[0])
            except Exception as exc:  # noqa: BLE001 - reported per seed
                results.append(exc)
    return [r if isinstance(r, Exception) else r.to_dict() for r in results]


def run(algorithm: str, scenario: Scenario, agent: AgentConfig, seed: int, **kwargs) -> dict[str, Any]:
    """Train + evaluate one run and return its JSON-ready record (the sweep's job function)."""
    return train(algorithm, scenario, agent, seed, **kwargs).to_dict()


def config_from_dict(scenario: dict[str, Any], agent: dict[str, Any]) -> tuple[Scenario, AgentConfig]:
    """Rebuild validated configs from their ``to_dict`` forms (e.g. from a run JSON or a run's
    params). A field the record lacks takes its neutral value (``uavdc.config.NEUTRAL_VALUES``:
    the record was written before the field existed, by code that computed as that value does);
    a missing field without one, or an unknown field, is an error naming it, never filled in
    with today's default."""
    from .config import NEUTRAL_VALUES

    records = {"scenario": dict(scenario), "agent": dict(agent)}
    if "hidden" in records["agent"]:
        records["agent"]["hidden"] = tuple(records["agent"]["hidden"])
    bad, missing = [], []
    for section, cls in (("scenario", Scenario), ("agent", AgentConfig)):
        names, record = {f.name for f in dataclasses.fields(cls)}, records[section]
        bad += [f"{section}.{n}" for n in sorted(set(record) - names)]
        for name in sorted(names - set(record)):
            if name in NEUTRAL_VALUES[section]:
                record[name] = NEUTRAL_VALUES[section][name]
            else:
                missing.append(f"{section}.{name}")
    if bad:
        raise ValueError(f"unknown config field(s): {bad}")
    if missing:
        raise ValueError(f"missing config field(s): {missing} (no neutral value to stand in for them)")
    return Scenario(**records["scenario"]), AgentConfig(**records["agent"])

"""One evaluator for every policy, learned or heuristic, over the copies of the vector env (a
grid point's seeds together; one Gymnasium env is a stack of one): raw per-episode results."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import metrics
from .config import check_count
from .vec_env import copy_info

__all__ = ["EpisodeResult", "evaluate", "evaluate_stack", "PerCopy", "summarise", "beam_hit_rates",
           "discounted_return"]


@dataclass
class EpisodeResult:
    reward: float  # undiscounted return
    sdc: float  # [bit]
    energy_efficiency: float  # [bit/J]
    jain: float
    fairness_fraction: float  # share of GNs with total >= D_th
    per_gn: np.ndarray  # (K,) [bit]
    trajectory: np.ndarray  # (N+1, 2) [m]: the start, then the position after each of the N moves
    out_of_area: int  # moves that hit the border
    coverage_return: float = 0.0  # the part of ``reward`` paid by the coverage bonus, omega * sum_n #served[n]
    served: int = 0  # GNs scheduled at least once in the episode
    extra: dict[str, Any] = field(default_factory=dict)
    rewards: np.ndarray | None = None  # (N,) r[n] of eq. (13) per slot, unscaled
    discounted_return: float | None = None  # sum_n gamma^(n-1) reward_scale r[n], set by evaluate(gamma=...)


def discounted_return(rewards, gamma: float, reward_scale: float = 1.0) -> float:
    """The return a learner trained with discount ``gamma`` on ``reward_scale * r`` maximises,
    from the first slot: sum_{n=1..N} gamma^(n-1) * reward_scale * r[n] (``rewards``: r[1..N]).
    Constant reward 1, gamma 0.5, N = 3: 1 + 0.5 + 0.25 = 1.75."""
    gamma, reward_scale = _check_discount(gamma, reward_scale)
    r = np.asarray(rewards, dtype=float).reshape(-1)
    return float(reward_scale * np.sum(gamma ** np.arange(r.size) * r))


def _check_discount(gamma, reward_scale) -> tuple[float, float]:
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.integer, np.floating)) \
            or not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma={gamma!r}: must be a number in [0, 1]")
    if isinstance(reward_scale, bool) or not isinstance(reward_scale, (int, float, np.integer, np.floating)) \
            or not np.isfinite(reward_scale):
        raise ValueError(f"reward_scale={reward_scale!r}: must be a finite number")
    return float(gamma), float(reward_scale)


class PerCopy:
    """A policy over a stack from one single-copy policy per copy: ``policy(obs [obs_dim], info)
    -> action`` with an optional ``reset(info)``, each called with its copy's observation and
    info (:func:`uavdc.vec_env.copy_info`)."""

    def __init__(self, policies):
        self.policies = list(policies)

    def reset(self, infos: dict[str, Any]) -> None:
        for s, policy in enumerate(self.policies):
            if hasattr(policy, "reset"):
                policy.reset(copy_info(infos, s))

    def __call__(self, obs: np.ndarray, infos: dict[str, Any]) -> np.ndarray:
        return np.stack([np.asarray(policy(obs[s], copy_info(infos, s)))
                         for s, policy in enumerate(self.policies)])


def evaluate_stack(policy, venv, episodes: int, seeds, *, gamma: float | None = None,
                   reward_scale: float = 1.0) -> list[list[EpisodeResult]]:
    """Run ``episodes`` episodes of every copy of the vector env ``venv``
    (:class:`uavdc.vec_env.VecDataCollectionEnv`) under ``policy(obs [S, obs_dim], infos) ->
    actions [S, n_branches]`` (with an optional ``reset(infos)`` after every reset; see
    :class:`PerCopy` for single-copy policies). The first reset seeds copy s with ``seeds[s]``
    (fresh fading), the rest continue its stream. Returns each copy's per-episode results.

    ``gamma``/``reward_scale``: the discount and reward scale a learner is trained with
    (``AgentConfig.gamma``, ``AgentConfig.reward_scale``); with ``gamma`` given every result's
    ``discounted_return`` is :func:`discounted_return` of its per-slot rewards, the objective
    the learner maximises (a heuristic evaluated with the same values is scored on it too).
    Without ``gamma`` it stays None. Neither changes an action or a draw."""
    episodes = check_count("episodes", episodes, 1)
    if gamma is not None:
        _check_discount(gamma, reward_scale)
    seeds = [int(s) for s in seeds]
    if len(seeds) != venv.num_envs:
        raise ValueError(f"seeds: need {venv.num_envs} (one per copy), got {len(seeds)}")
    sc = venv.scenario
    S, N, K = venv.num_envs, sc.num_slots, sc.num_gns
    results: list[list[EpisodeResult]] = [[] for _ in range(S)]
    for episode in range(episodes):
        obs, infos = venv.reset(seed=seeds if episode == 0 else None)
        if hasattr(policy, "reset"):
            policy.reset(infos)
        data, powers = np.zeros((N, S, K)), np.zeros((N, S, K))
        trajectory = np.zeros((N + 1, S, 2))
        trajectory[0] = infos["position"]
        rewards = np.zeros((N, S))
        ret, cover = np.zeros(S), np.zeros(S)                 # running sums, slot by slot
        outs = np.zeros(S, dtype=np.int64)
        beams = np.zeros((S, 3), dtype=np.int64)   # agent-picked beams: transmissions, hits on best, geometric
        for n in range(N):
            obs, reward, _, _, infos = venv.step(policy(obs, infos))
            data[n], powers[n], rewards[n] = infos["data"], infos["powers"], reward
            trajectory[n + 1] = infos["position"]
            ret += reward
            cover += infos["coverage_reward"]                                    # eq. (13)'s R_cover[n]
            outs += infos["out_of_area"]
            if "beam_chosen" in infos:
                chosen = infos["beam_chosen"]
                sent = chosen >= 0                                               # [S, K] transmitted
                beams += np.stack([sent.sum(axis=1), np.sum(sent & (chosen == infos["beam_best"]), axis=1),
                                   np.sum(sent & (chosen == infos["beam_geometric"]), axis=1)], axis=1)
        for s in range(S):
            per_gn = data[:, s].sum(axis=0)
            extra = {}
            if "beam_chosen" in infos:
                extra = {"beam_transmissions": int(beams[s, 0]), "beam_hits_best": int(beams[s, 1]),
                         "beam_hits_geometric": int(beams[s, 2]), "beam_codebook_size": int(sc.num_codebook_beams)}
            result = EpisodeResult(
                reward=float(ret[s]), sdc=metrics.sdc(data[:, s]),
                energy_efficiency=metrics.energy_efficiency(data[:, s], powers[:, s], sc.tau),
                jain=metrics.jain_index(per_gn), fairness_fraction=metrics.fairness_fraction(per_gn, sc.fairness_floor),
                per_gn=per_gn, trajectory=trajectory[:, s].copy(), out_of_area=int(outs[s]),
                coverage_return=float(cover[s]), served=int(np.sum(infos["served"][s])), extra=extra,
                rewards=rewards[:, s].copy())
            if gamma is not None:
                result.discounted_return = discounted_return(result.rewards, gamma, reward_scale)
            results[s].append(result)
    return results


def evaluate(policy, env, episodes: int, seed: int, *, gamma: float | None = None,
             reward_scale: float = 1.0) -> list[EpisodeResult]:
    """Run ``episodes`` episodes of one policy ``policy(obs, info) -> action`` (optional
    ``reset(info)``) on the Gymnasium env ``env`` (:class:`uavdc.env.DataCollectionEnv`,
    through its one-copy vector env, so with the numbers of :func:`evaluate_stack`); the first
    reset is seeded with ``seed`` (fresh fading), the rest continue its stream. Returns the raw
    per-episode results; ``gamma``/``reward_scale`` as in :func:`evaluate_stack`."""
    return evaluate_stack(PerCopy([policy]), env.unwrapped.vector, episodes, [seed], gamma=gamma,
                          reward_scale=reward_scale)[0]


def beam_hit_rates(results: list[EpisodeResult]) -> dict[str, Any]:
    """The codebook beam diagnostic over all transmissions of ``results`` (pooled, so each
    transmission counts once): ``beam_hit_best`` and ``beam_hit_geometric``, the fractions of
    transmissions whose chosen DFT beam is the strongest one on the slot's channel / the one
    nearest the geometric AoA; ``beam_chance`` = 1/|W|, what a uniform pick hits;
    ``beam_transmissions``. Empty for non-codebook runs; the rates are None without a
    transmission."""
    if not results or "beam_transmissions" not in results[0].extra:
        return {}
    total = sum(r.extra["beam_transmissions"] for r in results)
    best = sum(r.extra["beam_hits_best"] for r in results)
    geometric = sum(r.extra["beam_hits_geometric"] for r in results)
    return {"beam_hit_best": best / total if total else None,
            "beam_hit_geometric": geometric / total if total else None,
            "beam_chance": 1.0 / results[0].extra["beam_codebook_size"],
            "beam_transmissions": total}


def summarise(results: list[EpisodeResult]) -> dict[str, Any]:
    """Means over episodes plus the per-episode lists, the per-GN mean totals, the first
    episode's trajectory and, for codebook runs, the beam hit rates (:func:`beam_hit_rates`)
    (JSON-ready). ``discounted_return`` (mean over episodes) and
    ``discounted_return_per_episode`` when every result has one (``evaluate(..., gamma=...)``)."""
    def col(name):
        return [float(getattr(r, name)) for r in results]
    extra = {}
    if results and all(r.discounted_return is not None for r in results):
        extra = {"discounted_return": float(np.mean(col("discounted_return"))),
                 "discounted_return_per_episode": col("discounted_return")}
    return {
        "episodes": len(results),
        "sdc": float(np.mean(col("sdc"))),
        "energy_efficiency": float(np.mean(col("energy_efficiency"))),
        "jain": float(np.mean(col("jain"))),
        "fairness_fraction": float(np.mean(col("fairness_fraction"))),
        "reward": float(np.mean(col("reward"))),
        # share of the return paid by the coverage bonus (omega's weight against the data term)
        "coverage_return": float(np.mean(col("coverage_return"))),
        "served": float(np.mean(col("served"))),
        "sdc_per_episode": col("sdc"),
        "energy_efficiency_per_episode": col("energy_efficiency"),
        "jain_per_episode": col("jain"),
        "per_gn": np.mean([r.per_gn for r in results], axis=0).tolist(),
        "trajectory": results[0].trajectory.tolist(),
        **beam_hit_rates(results),
        **extra,
    }

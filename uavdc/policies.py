"""Heuristic reference policies. A policy is a callable ``policy(obs, info) -> action`` with an
optional ``reset(info)`` called after every ``env.reset``; learned agents are wrapped the same
way (see :func:`uavdc.training.greedy_policy`), so every policy goes through one evaluator
(:func:`uavdc.evaluation.evaluate`; over a stack, one policy per copy through
:class:`uavdc.evaluation.PerCopy`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from .beamforming import nearest_beam
from .env import DataCollectionEnv

__all__ = ["RandomPolicy", "GreedyPolicy", "GreedyCodebookPolicy", "POLICIES", "make_policy"]


class RandomPolicy:
    """Uniform over the MultiDiscrete action space, from its own seeded Generator."""

    def __init__(self, env: DataCollectionEnv, seed: int = 0):
        self._nvec = env.unwrapped.action_space.nvec
        self._rng = np.random.default_rng([int(seed), 0x5A])

    def reset(self, info: dict[str, Any]) -> None:
        pass

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        return self._rng.integers(0, self._nvec)


class GreedyPolicy:
    """Flies towards the nearest GN not yet served (then towards the GN with the least data so
    far), every GN at full power; beams are the env's (MMSE for ``mmse``; for ``codebook`` the DFT
    beam nearest each GN's geometric direction from where the slot transmits)."""

    AIMS = ("landing", "current")

    def __init__(self, env: DataCollectionEnv, seed: int = 0, aim: str = "landing"):
        """``aim`` (codebook only): pick each GN's beam from where this slot transmits
        (``landing``: where the move ends under ``move_then_transmit``, the current position
        under ``transmit_then_move``) or from the current position (``current``: what a beam
        chooser sees that cannot anticipate its own move; a diagnostic). The two coincide under
        ``transmit_then_move``."""
        if aim not in self.AIMS:
            raise ValueError(f"aim={aim!r}: must be one of {self.AIMS}")
        self.aim = aim
        self.env = env.unwrapped
        sc = self.env.scenario
        self._nvec = self.env.action_space.nvec
        self._full = sc.power_levels - 1
        self._delivered = np.zeros(sc.num_gns)
        headings = self.env.mover.headings
        self._heading_angles = np.arctan2(headings[:, 1], headings[:, 0])  # [Hd] rad

    def reset(self, info: dict[str, Any]) -> None:
        self._delivered = np.zeros(self.env.scenario.num_gns)

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        env, sc = self.env, self.env.scenario
        if "data" in info:
            self._delivered += info["data"]
        q, gns = np.asarray(info["position"]), env.gn_positions
        dist = np.linalg.norm(gns - q, axis=1)
        pending = ~np.asarray(info["served"])
        target = int(np.argmin(np.where(pending, dist, np.inf))) if pending.any() else int(np.argmin(self._delivered))
        offset = gns[target] - q
        heading = np.arctan2(offset[1], offset[0])
        h_level = int(np.argmin(np.abs(np.angle(np.exp(1j * (self._heading_angles - heading))))))
        d_level = int(np.argmin(np.abs(env.mover.distances - np.linalg.norm(offset))))
        action = np.zeros(self._nvec.shape, dtype=np.int64)
        action[0], action[1] = d_level, h_level
        action[2:2 + sc.num_gns] = self._full
        if env.rule.agent_beams:
            action[2 + sc.num_gns:] = self._beams(obs, info, q, d_level, h_level)
        return action

    def _beams(self, obs, info, q, d_level: int, h_level: int) -> np.ndarray:
        """[K] DFT beam per GN. Under ``move_then_transmit`` the slot's transmissions happen
        after this move (at q[n]): aim from where the move ends, not from where the UAV is now."""
        env = self.env
        moves_first = env.scenario.slot_timing == "move_then_transmit"
        landing = (env.mover.move(q, info.get("velocity"), d_level, h_level).position
                   if self.aim == "landing" and moves_first else q)
        sin_aoa = env.channel.links(landing, env.gn_positions).sin_aoa           # [K]
        return nearest_beam(sin_aoa, env.scenario.num_codebook_beams)


class GreedyCodebookPolicy(GreedyPolicy):
    """The greedy flight and full power of :class:`GreedyPolicy`, with each GN's beam the
    strongest DFT beam of its *observed* channel: the ``best_beam_sin`` feature of the
    ``compact`` observation (argmax_i |w_i^H h_k|^2). Under ``transmit_then_move`` that is the
    channel the slot transmits on; under ``move_then_transmit`` it is the previous slot's draw,
    at the previous position, so the gap between the two timings is what a stale channel costs.
    Needs the env's ``codebook`` beamformer and ``compact`` observation."""

    required_observation = "compact"

    def __init__(self, env: DataCollectionEnv, seed: int = 0):
        super().__init__(env, seed)
        base = self.env
        if not base.rule.agent_beams:
            raise ValueError(f"beamformer={base.beamformer!r}: policy greedy_codebook picks DFT beams; "
                             "it needs a beamformer whose beams the agent picks ('codebook')")
        if base.observation_mode != self.required_observation:
            raise ValueError(f"observation={base.observation_mode!r}: policy greedy_codebook reads the "
                             f"observed channel's strongest DFT beam; it needs observation "
                             f"{self.required_observation!r}")
        layout = base.observation_layout
        self._best_sin = layout.gn_index[:, layout.gn_names.index("best_beam_sin")]  # [K] obs entries

    def _beams(self, obs, info, q, d_level: int, h_level: int) -> np.ndarray:
        # the feature is the beam's direction sin(rho_i) (float32): the nearest direction is i
        return nearest_beam(np.asarray(obs, dtype=np.float64)[self._best_sin], self.env.scenario.num_codebook_beams)


POLICIES = {"random": RandomPolicy, "greedy": GreedyPolicy, "greedy_codebook": GreedyCodebookPolicy}


def make_policy(name: str, env: DataCollectionEnv, seed: int = 0):
    try:
        cls = POLICIES[name]
    except KeyError:
        raise ValueError(f"policy={name!r}: unknown; valid: {sorted(POLICIES)}") from None
    return cls(env, seed)

"""Heuristic reference policies. A policy is a callable ``policy(obs, info) -> action`` with an
optional ``reset(info)`` called after every ``env.reset``; learned agents are wrapped the same
way (see :func:`uavdc.training.greedy_policy`), so every policy goes through one evaluator."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from .beamforming import codebook_directions
from .env import DataCollectionEnv

__all__ = ["Policy", "RandomPolicy", "GreedyPolicy", "POLICIES", "make_policy"]


class Policy(Protocol):
    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray: ...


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
    beam nearest each GN's geometric direction)."""

    AIMS = ("landing", "current")

    def __init__(self, env: DataCollectionEnv, seed: int = 0, aim: str = "landing"):
        """``aim`` (codebook only): pick each GN's beam from where this slot's move ends
        (``landing``, the slot's actual geometry) or from the current position (``current``:
        what a beam chooser sees that cannot anticipate its own move; a diagnostic)."""
        if aim not in self.AIMS:
            raise ValueError(f"aim={aim!r}: must be one of {self.AIMS}")
        self.aim = aim
        self.env = env.unwrapped
        sc = self.env.scenario
        self._nvec = self.env.action_space.nvec
        self._full = sc.power_levels - 1
        self._delivered = np.zeros(sc.num_gns)
        self._cb_sin = codebook_directions(sc.num_codebook_beams)  # [|W|]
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
        if env.beamformer == "codebook":
            # the beams serve the slot's transmissions, which happen after this move (at q[n]):
            # aim them from where the move ends, not from where the UAV is now
            landing = (env.mover.move(q, info.get("velocity"), d_level, h_level).position
                       if self.aim == "landing" else q)
            sin_aoa = env.channel.links(landing, gns).sin_aoa                    # [K]
            action[2 + sc.num_gns:] = np.argmin(np.abs(sin_aoa[:, None] - self._cb_sin[None]), axis=1)
        return action


POLICIES = {"random": RandomPolicy, "greedy": GreedyPolicy}


def make_policy(name: str, env: DataCollectionEnv, seed: int = 0):
    try:
        cls = POLICIES[name]
    except KeyError:
        raise ValueError(f"policy={name!r}: unknown; valid: {sorted(POLICIES)}") from None
    return cls(env, seed)

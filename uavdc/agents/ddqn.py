"""DDQN, the benchmark of DDQN-ALO (docs/model.md, section 6).

Double DQN on the branching network without dueling or noise: epsilon-greedy exploration
drawn independently per branch, uniform replay, and the same BDQ double-DQN target, loss and
soft target update as FDQN (see :mod:`uavdc.agents.base`).
"""

from __future__ import annotations

import numpy as np

from .base import BranchingAgent

__all__ = ["DDQNAgent"]


class DDQNAgent(BranchingAgent):
    """Double DQN with per-branch Q heads, epsilon-greedy and uniform replay.

    When exploring, each branch independently takes a uniform random action with probability
    epsilon and its greedy action otherwise. Epsilon decays linearly from ``eps_start`` to
    ``eps_end`` over the first ``eps_decay_fraction * total_steps`` stored transitions.
    """

    dueling = False
    noisy = False
    prioritized = False

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        if not explore:
            return self._greedy(obs)
        explore_mask = self.rng.random(self.n_branches) < self.exploration   # [nb] bool
        random_actions = self.rng.integers(0, self._sizes)                    # [nb] int64
        if explore_mask.all():
            return random_actions
        return np.where(explore_mask, random_actions, self._greedy(obs))

    @property
    def exploration(self) -> float:
        """Current epsilon."""
        cfg = self.config
        decay_steps = cfg.eps_decay_fraction * self.total_steps
        frac = 1.0 if decay_steps <= 0 else min(1.0, self.steps / decay_steps)
        return cfg.eps_start + (cfg.eps_end - cfg.eps_start) * frac

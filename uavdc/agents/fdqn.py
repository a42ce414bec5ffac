"""FDQN, the outer-loop learner of the paper (Section III-A; docs/model.md, section 6).

Rainbow-style ingredients on a branching network: dueling heads, factorised noisy layers
(exploration comes from the noise, no epsilon), the double-DQN target combined over branches
as in BDQ (see :mod:`uavdc.agents.base`), proportional prioritised replay with beta annealed
to 1, and a soft target update.
"""

from __future__ import annotations

import numpy as np
import torch

from .base import BranchingAgent

__all__ = ["FDQNAgent"]


class FDQNAgent(BranchingAgent):
    """Dueling + noisy + double DQN + prioritised replay, one Q head per action branch.

    ``act(obs, explore=True)`` acts greedily on the noisy Q-values with a noise sample no
    earlier action used: the one the last ``update`` drew (and trained with), or a fresh one
    when no update ran since the last action (before ``learning_starts``, or with
    ``train_every > 1``), so every exploring step sees new noise at the cost of one draw per
    step. ``explore=False`` switches the network to eval mode and acts on the noise-free means.

    Acting never builds the noisy weights (``NoisyLinear.forward_one``: two matrix-vector
    products over mu and sigma). Caching the weights composed in ``update`` would not help:
    in the training loop every action follows an optimiser step that changed mu and sigma,
    and the next update draws new noise, so a cache would never be hit.

    ``exploration`` is the mean |sigma| over all noise scales (weights and biases) of the
    online network: it starts near sigma0/sqrt(fan_in) and shows how much noise is left.
    """

    dueling = True
    noisy = True
    prioritized = True

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        if self.online.training != explore:
            self.online.train(explore)
        if explore:
            if not self._fresh_noise:
                self.online.reset_noise()
            self._fresh_noise = False
        return self._greedy(obs)

    @property
    def exploration(self) -> float:
        with torch.no_grad():
            sigmas = self.online.sigma_parameters()
            total = sum(float(p.abs().sum()) for p in sigmas)
            return total / sum(p.numel() for p in sigmas)

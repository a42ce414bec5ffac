"""Multipath ULA channel, eq. (3): h_k[n] = sqrt(chi_k[n] / C) Theta_k[n] xi_k[n].

- chi_k = beta_0 d_k^-alpha, d_k the 3-D UAV-GN distance;
- Theta_k (M x C): steering vectors [1, e^{j pi sin rho}, ..., e^{j pi (M-1) sin rho}]^T of the C
  paths; path 1 arrives at the geometric angle sin(rho) = (s_x - q_x) / d, paths 2..C at the
  geometric angle + U(-spread, spread), redrawn every slot;
- xi_k (C,): i.i.d. CN(0, 1) small-scale coefficients, redrawn every slot.

Everything is vectorised over GNs, paths and antennas.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import Scenario

__all__ = ["ChannelState", "Channel", "distances"]


def distances(position: np.ndarray, gn_positions: np.ndarray, altitude: float) -> np.ndarray:
    """3-D distances UAV -> GNs. position (2,), gn_positions (K, 2); returns (K,) [m]."""
    dx = gn_positions[:, 0] - position[0]
    dy = gn_positions[:, 1] - position[1]
    return np.sqrt(dx * dx + dy * dy + altitude * altitude)


@dataclass(frozen=True)
class ChannelState:
    H: np.ndarray  # [M, K] complex channel matrix H_UAV[n]
    large_scale: np.ndarray  # [K] chi_k (linear power gain)
    distance: np.ndarray  # [K] 3-D distance [m]
    sin_aoa: np.ndarray  # [K] sin of the geometric AoA of path 1


class Channel:
    """Draws H_UAV[n] for a UAV position; all randomness from the Generator passed in."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._m = np.arange(scenario.num_antennas, dtype=np.float64)  # [M]
        self._spread = np.deg2rad(scenario.aoa_spread_deg)

    def draw(self, position: np.ndarray, gn_positions: np.ndarray, rng: np.random.Generator) -> ChannelState:
        sc = self.scenario
        K, C = gn_positions.shape[0], sc.num_paths
        d = distances(position, gn_positions, sc.altitude)                      # [K]
        chi = sc.beta0 * d ** (-sc.pathloss_exponent)                            # [K]
        sin_geo = (gn_positions[:, 0] - position[0]) / d                         # [K]
        rho = np.repeat(np.arcsin(sin_geo)[:, None], C, axis=1)                  # [K, C]
        if C > 1:
            rho[:, 1:] += rng.uniform(-self._spread, self._spread, size=(K, C - 1))
        # Theta: [M, K, C]; phase pi * m * sin(rho)
        theta = np.exp(1j * np.pi * self._m[:, None, None] * np.sin(rho)[None])
        xi = (rng.standard_normal((K, C)) + 1j * rng.standard_normal((K, C))) * np.sqrt(0.5)  # CN(0,1)
        H = np.einsum("mkc,kc->mk", theta, xi) * np.sqrt(chi / C)                # [M, K]
        return ChannelState(H=H, large_scale=chi, distance=d, sin_aoa=sin_geo)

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

__all__ = ["Links", "Channel", "distances"]


def distances(position: np.ndarray, gn_positions: np.ndarray, altitude: float) -> np.ndarray:
    """3-D distances UAV -> GNs. position (2,), gn_positions (K, 2); returns (K,) [m]."""
    dx = gn_positions[:, 0] - position[0]
    dy = gn_positions[:, 1] - position[1]
    return np.sqrt(dx * dx + dy * dy + altitude * altitude)


@dataclass(frozen=True)
class Links:
    """Large-scale, deterministic part of the channel for one UAV position (all K GNs)."""

    distance: np.ndarray  # [K] 3-D distance [m]
    large_scale: np.ndarray  # [K] chi_k = beta_0 d_k^-alpha (linear power gain)
    sin_aoa: np.ndarray  # [K] sin of the geometric AoA of path 1, (s_x - q_x) / d


class Channel:
    """Draws H_UAV[n]; all randomness from the Generator passed in.

    ``links(q, s)`` gives the large-scale part for all GNs; ``fading(links, rng, subset)`` draws
    the columns of H for the GNs in ``subset`` only. The environment asks for the transmitting
    GNs alone: the others neither transmit nor interfere, so their fading would never be used.
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._pi_m = np.pi * np.arange(scenario.num_antennas, dtype=np.float64)[:, None]  # [M, 1]
        self._spread = np.deg2rad(scenario.aoa_spread_deg)

    def links(self, position: np.ndarray, gn_positions: np.ndarray) -> Links:
        sc = self.scenario
        d = distances(position, gn_positions, sc.altitude)
        return Links(distance=d, large_scale=sc.beta0 * d ** (-sc.pathloss_exponent),
                     sin_aoa=(gn_positions[:, 0] - position[0]) / d)

    def fading(self, links: Links, rng: np.random.Generator, subset: np.ndarray | None = None) -> np.ndarray:
        """Columns of H for ``subset`` (default all GNs): [M, |subset|] complex."""
        C, M = self.scenario.num_paths, self.scenario.num_antennas
        idx = np.arange(links.distance.size) if subset is None else np.asarray(subset, dtype=np.intp)
        S = idx.size
        rho = np.repeat(np.arcsin(links.sin_aoa[idx])[:, None], C, axis=1)     # [S, C]
        if C > 1:
            rho[:, 1:] += rng.uniform(-self._spread, self._spread, size=(S, C - 1))
        xi = (rng.standard_normal((S, C)) + 1j * rng.standard_normal((S, C))) * np.sqrt(0.5)  # CN(0,1)
        # Theta: [M, S*C] steering vectors e^{j pi m sin(rho)} from cos/sin (cheaper than a
        # complex exp); then h_k = sqrt(chi_k / C) * sum_c theta_kc xi_kc
        phase = self._pi_m * np.sin(rho).reshape(1, -1)                        # [M, S*C]
        theta = np.empty(phase.shape, dtype=np.complex128)
        theta.real, theta.imag = np.cos(phase), np.sin(phase)
        return (theta * xi.reshape(1, -1)).reshape(M, S, C).sum(axis=2) * np.sqrt(links.large_scale[idx] / C)

    def draw(self, position: np.ndarray, gn_positions: np.ndarray, rng: np.random.Generator,
             subset: np.ndarray | None = None) -> tuple[Links, np.ndarray]:
        """Both parts at once: ``(links, H[:, subset])``."""
        links = self.links(position, gn_positions)
        return links, self.fading(links, rng, subset)

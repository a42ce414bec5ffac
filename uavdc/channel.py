"""Multipath ULA channel, eq. (3): h_k[n] = sqrt(chi_k[n] / C) Theta_k[n] xi_k[n].

- chi_k = beta_0 d_k^-alpha, d_k the 3-D UAV-GN distance;
- Theta_k (M x C): steering vectors [1, e^{j pi sin rho}, ..., e^{j pi (M-1) sin rho}]^T of the C
  paths; path 1 arrives at the geometric angle sin(rho) = (s_x - q_x) / d, paths 2..C at the
  geometric angle + U(-spread, spread), redrawn every slot;
- xi_k (C,): i.i.d. CN(0, 1) small-scale coefficients, redrawn every slot.

``Scenario.channel_model`` picks the model from :data:`CHANNELS` (``multipath``: this one;
docs/extending.md, "Add a channel model"). Everything is computed for a stack of S copies (S
UAVs over their own GN layouts, each with its own random stream), vectorised over copies, GNs,
paths and antennas; a copy's numbers never depend on the other copies.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .config import Scenario

__all__ = ["Links", "Channel", "CHANNELS", "register_channel", "make_channel"]


@dataclass(frozen=True)
class Links:
    """Large-scale, deterministic part of the channel at the UAV positions, all K GNs."""

    distance: np.ndarray  # [..., K] 3-D distance [m]
    large_scale: np.ndarray  # [..., K] chi_k = beta_0 d_k^-alpha (linear power gain)
    sin_aoa: np.ndarray  # [..., K] sin of the geometric AoA of path 1, (s_x - q_x) / d


class Channel:
    """Draws H_UAV[n] for S copies; all randomness from the Generators passed in, one per copy.

    ``links(q, s)`` gives the large-scale part for all GNs; ``fading(links, rngs, subsets)``
    draws the channel matrices ``[S, M, K]``, for each copy either all GNs or only a subset
    (the transmitting GNs: the others neither transmit nor interfere, so their fading would
    never be used).
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self._spread = np.deg2rad(scenario.aoa_spread_deg)

    def links(self, position: np.ndarray, gn_positions: np.ndarray) -> Links:
        """``position`` [..., 2] (S UAVs, or one as (2,)), ``gn_positions`` [..., K, 2]: the
        large-scale part [..., K] of every UAV-GN pair of the same copy."""
        sc = self.scenario
        delta = np.asarray(gn_positions) - np.asarray(position)[..., None, :]       # [..., K, 2]
        d = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2 + sc.altitude ** 2)     # [..., K] 3-D [m]
        return Links(distance=d, large_scale=sc.beta0 * d ** (-sc.pathloss_exponent), sin_aoa=delta[..., 0] / d)

    def fading(self, links: Links, rngs: Sequence[np.random.Generator],
               subsets: Sequence[np.ndarray] | None = None) -> np.ndarray:
        """Eq. (3) for every copy: H ``[S, M, K]`` complex from ``links`` ([S, K] arrays).
        ``subsets``: per copy the GN indices to draw, the other columns 0; None: all GNs. Copy s
        draws from ``rngs[s]``, uniform path offsets ([n, C - 1]) then the n x C real parts
        and n x C imaginary parts of xi, n the GNs it draws."""
        sc = self.scenario
        S, K = links.distance.shape
        C, M = sc.num_paths, sc.num_antennas
        offsets = np.zeros((C, S, K))                                                # [C, S, K] rad
        normal = np.zeros((2, C, S, K))                                              # real, imaginary parts
        for s, rng in enumerate(rngs):
            idx = slice(None) if subsets is None else subsets[s]
            n = K if subsets is None else len(subsets[s])
            if n == 0:
                continue
            if C > 1:
                offsets[1:, s, idx] = rng.uniform(-self._spread, self._spread, size=(n, C - 1)).T
            # two draws of n x C normals (real parts, then imaginary) as one call of 2 x n x C:
            # a Generator's normals do not depend on how a stream is cut into calls
            normal[:, :, s, idx] = rng.standard_normal((2, n, C)).transpose(0, 2, 1)
        xi = (normal[0] + 1j * normal[1]) * np.sqrt(0.5)                             # [C, S, K] CN(0, 1)
        amplitude = xi * np.sqrt(links.large_scale / C)                              # [C, S, K] sqrt(chi / C) xi
        sin_rho = np.sin(np.arcsin(links.sin_aoa) + offsets)                        # [C, S, K]
        # H[s, m, k] = sqrt(chi / C) sum_c xi_c z_c^m with z = e^{j pi sin rho} (the steering
        # entries e^{j pi m sin rho} are powers of z): one complex exponential per path, the
        # terms by doubling (the first 2^j antennas' terms times z^(2^j) give the next 2^j), so
        # about log2(M) multiplications of whole blocks, then the sum over the C paths
        z = np.empty(sin_rho.shape, dtype=np.complex128)
        z.real, z.imag = np.cos(np.pi * sin_rho), np.sin(np.pi * sin_rho)
        terms = np.empty((M, C, S, K), dtype=np.complex128)                         # [M, C, S, K]
        terms[0] = amplitude
        filled = 1
        while filled < M:
            n = min(filled, M - filled)
            np.multiply(terms[:n], z, out=terms[filled:filled + n])
            filled += n
            if filled < M:
                z = z * z
        H = np.empty((S, M, K), dtype=np.complex128)
        np.sum(terms, axis=1, out=H.transpose(1, 0, 2))                              # [S, M, K]
        if subsets is not None:
            drawn = np.zeros((S, K), dtype=bool)
            for s, idx in enumerate(subsets):
                drawn[s, idx] = True
            H *= drawn[:, None, :]
        return H


CHANNELS: dict[str, type] = {"multipath": Channel}
"""``Scenario.channel_model`` -> the channel class the environment builds, ``cls(scenario)``,
with :class:`Channel`'s ``links`` and ``fading``"""


def register_channel(name: str, cls: type) -> type:
    """Register the channel model ``cls`` under ``name`` (``Scenario(channel_model=name)`` then
    selects it). A name is registered once."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"name={name!r}: a channel model's name must be an identifier")
    if name in CHANNELS:
        raise ValueError(f"name={name!r}: a channel model of that name is registered already")
    if not (isinstance(cls, type) and callable(getattr(cls, "links", None)) and callable(getattr(cls, "fading", None))):
        raise ValueError(f"cls={cls!r}: must be a class with Channel's links and fading methods")
    CHANNELS[name] = cls
    return cls


def make_channel(scenario: Scenario):
    """The channel model ``scenario.channel_model`` for ``scenario``."""
    return CHANNELS[scenario.channel_model](scenario)

"""The one registry of receive beamformers, which the environment dispatches through for
training and evaluation alike (``docs/extending.md``, "Add a beamformer").

A beamformer is a function ``sinr(slot: Slot) -> [S, K]``: the SINR (eq. (5)) every GN of every
copy gets from the beams the rule picks for the slot described by :class:`Slot`. Entries of GNs
that do not transmit (power 0) are ignored. It is registered once, by name, with what the
environment must know of it: whether the agent picks the beams (``agent_beams``: one DFT
codebook index per GN is then part of the action).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .core import beam_power, fixed, mmse_sinr_unchecked, nearest_beam, sinr_from_gains, sinr_unchecked

__all__ = ["Slot", "Beamformer", "BEAMFORMERS", "register_beamformer", "get_beamformer"]


@dataclass(frozen=True, eq=False)
class Slot:
    """One slot's uplink for S copies (K GNs, M antennas), as a beamformer sees it."""

    channels: np.ndarray            # [S, M, K] complex: H of the slot (the transmitting GNs' columns)
    powers: np.ndarray              # [S, K] W, 0 for the GNs that do not transmit
    noise_power: float              # sigma^2 [W]
    sin_aoa: np.ndarray             # [S, K] sine of the geometric AoA from where the slot transmits
    observed_sin_aoa: np.ndarray    # [S, K] the same from the position the observation showed
    chosen_beams: np.ndarray | None  # [S, K] int: the agent's DFT beam per GN (agent_beams), else None
    codebook: np.ndarray            # [M, |W|] unit-norm DFT beams (uavdc.beamforming.codebook)
    fixed_beams: str                # Scenario.fixed_beams: how geometric beams are read
    options: dict[str, Any] = field(default_factory=dict)  # the beamformer's own options (sca_options)
    info: dict[str, np.ndarray] = field(default_factory=dict)  # diagnostics [S, ...] a rule reports
    beam_power: np.ndarray | None = None  # [S, |W|, K] |w_i^H h_k|^2 of the codebook, if the caller has it

    @property
    def transmitting(self) -> np.ndarray:
        """[S, K] bool: the GNs that transmit this slot."""
        return self.powers > 0

    def codebook_gains(self, beams: np.ndarray) -> np.ndarray:
        """[S, K, K]: row k the gains |w^H h_j|^2 of the codebook beam ``beams[s, k]`` ([S, K]
        int) on every GN j, read from the codebook's power table."""
        table = self.beam_power if self.beam_power is not None else beam_power(self.channels, self.codebook)
        return np.take_along_axis(table, beams[..., None], axis=-2)


@dataclass(frozen=True)
class Beamformer:
    name: str
    sinr: Callable[[Slot], np.ndarray]
    """the rule: Slot -> SINR [S, K]"""
    agent_beams: bool = False
    """the agent picks each GN's beam (one codebook index per GN in the action)"""


BEAMFORMERS: dict[str, Beamformer] = {}
"""name -> :class:`Beamformer`, in registration order; ``Algorithm.beamformer`` and the
environment's ``beamformer`` argument are keys of it"""


def register_beamformer(name: str, sinr: Callable[[Slot], np.ndarray], *, agent_beams: bool = False) -> Beamformer:
    """Register ``sinr`` (Slot -> [S, K]) under ``name``; the environment, the trainer, the
    evaluation and the CLI then accept ``name``. A name is registered once."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ValueError(f"name={name!r}: a beamformer's name must be an identifier")
    if name in BEAMFORMERS:
        raise ValueError(f"name={name!r}: a beamformer of that name is registered already")
    if not callable(sinr):
        raise ValueError(f"sinr={sinr!r}: must be a function Slot -> SINR [S, K]")
    BEAMFORMERS[name] = entry = Beamformer(name, sinr, bool(agent_beams))
    return entry


def get_beamformer(name: str) -> Beamformer:
    try:
        return BEAMFORMERS[name]
    except (KeyError, TypeError):
        raise ValueError(f"beamformer={name!r}: unknown; valid: {list(BEAMFORMERS)}") from None


def _mmse(slot: Slot) -> np.ndarray:
    """The closed-form optimum of the inner problem P2 (the MMSE receiver), without forming beams
    (the environment's arrays, valid by construction)."""
    return mmse_sinr_unchecked(slot.channels, slot.powers, slot.noise_power)


def _sca(slot: Slot) -> np.ndarray:
    """The paper's SCA-SDR per copy over its transmitting GNs; ``info['sca_failures']`` [S]."""
    from .sca_sdr import sca

    H, P = slot.channels, slot.powers
    gamma = np.zeros(P.shape)
    failures = np.zeros(P.shape[0], dtype=np.int64)
    for s in range(P.shape[0]):
        idx = np.flatnonzero(P[s] > 0)
        if idx.size:
            W, report = sca(H[s][:, idx], P[s, idx], slot.noise_power, return_info=True, **slot.options)
            gamma[s, idx] = sinr_unchecked(H[s][:, idx], P[s, idx], W, slot.noise_power)
            failures[s] = report.solver_failures
    slot.info["sca_failures"] = failures
    return gamma


def _codebook(slot: Slot) -> np.ndarray:
    """The DFT beams the agent picked (ALO); the codebook's beams are unit-norm."""
    return sinr_from_gains(slot.codebook_gains(slot.chosen_beams), slot.powers, slot.noise_power)


def _fixed(slot: Slot) -> np.ndarray:
    """Beams from the geometry alone (FBS): ``geometric``, steered at each GN's direction from
    where the slot transmits; ``codebook_geometric``, the DFT beam nearest its direction from
    the observed position (known before the slot's fading and, moving first, before the move)."""
    if slot.fixed_beams == "codebook_geometric":
        nearest = nearest_beam(slot.observed_sin_aoa, slot.codebook.shape[1])      # [S, K]
        return sinr_from_gains(slot.codebook_gains(nearest), slot.powers, slot.noise_power)
    return sinr_unchecked(slot.channels, slot.powers, fixed(slot.sin_aoa, slot.codebook.shape[0]), slot.noise_power)


register_beamformer("mmse", _mmse)
register_beamformer("sca", _sca)
register_beamformer("codebook", _codebook, agent_beams=True)
register_beamformer("fixed", _fixed)

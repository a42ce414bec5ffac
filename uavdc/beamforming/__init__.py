"""Receive beamformers behind one contract (:mod:`uavdc.beamforming.core`: eq. (5)'s
:func:`sinr`, the MMSE receiver, the optimum of (P2) and RLA's default, DFT codebook beams for ALO,
geometric beams for FBS), the paper's SCA-SDR (:mod:`uavdc.beamforming.sca_sdr`) and their one
registry (:mod:`uavdc.beamforming.registry`): ``BEAMFORMERS`` maps each name to the rule the
environment applies, in training and in evaluation.

Every function takes leading copy axes (``H [..., M, K]``) except :func:`sca` (one (M, K)
problem). ``sca`` and ``SCAInfo`` are imported on first use: cvxpy takes ~0.6 s to import and
only the SCA inner loop needs it.
"""

from .core import (
    beam_power,
    codebook,
    codebook_directions,
    fixed,
    mmse,
    mmse_sinr,
    nearest_beam,
    sinr,
    steering,
    strongest_beam,
)
from .registry import BEAMFORMERS, Beamformer, Slot, get_beamformer, register_beamformer

__all__ = ["sinr", "mmse", "mmse_sinr", "sca", "SCAInfo", "codebook", "codebook_directions",
           "nearest_beam", "beam_power", "strongest_beam", "fixed", "steering", "BEAMFORMERS",
           "Beamformer", "Slot", "get_beamformer", "register_beamformer"]


def __getattr__(name: str):
    if name in ("sca", "SCAInfo"):
        from . import sca_sdr

        return getattr(sca_sdr, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""Receive beamformers behind one contract (see :mod:`uavdc.beamforming.core`), and their one
registry (:mod:`uavdc.beamforming.registry`): ``BEAMFORMERS`` maps each name to the rule the
environment applies, in training and in evaluation.

- :func:`mmse`: closed-form max-SINR receiver, the exact optimum of (P2); RLA's default.
- :func:`sca`: the paper's SCA with semidefinite relaxation (eqs. (16)-(19a)) in cvxpy + Clarabel
  (module :mod:`uavdc.beamforming.sca_sdr`).
- :func:`codebook`: DFT beams for ALO; :func:`fixed`: geometric beams for FBS;
  :func:`nearest_beam` (the DFT beam nearest a direction), :func:`beam_power` (every beam's
  received power on every channel) and :func:`strongest_beam` (the DFT beam with the most
  received power on a channel).
- :func:`sinr`: eq. (5) for any beams.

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

"""Receive beamformers behind one contract (see :mod:`uavdc.beamforming.core`).

- :func:`mmse`: closed-form max-SINR receiver, the exact optimum of (P2); RLA's default.
- :func:`sca`: the paper's SCA with semidefinite relaxation (eqs. 17-20) in cvxpy + Clarabel.
- :func:`codebook`: DFT beams for ALO; :func:`fixed`: geometric beams for FBS.
- :func:`sinr`: eq. (5) for any beams.
"""

from .core import codebook, fixed, mmse, mmse_sinr, sinr, steering
from .sca import SCAInfo, sca

__all__ = ["sinr", "mmse", "mmse_sinr", "sca", "SCAInfo", "codebook", "fixed", "steering"]

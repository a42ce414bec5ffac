"""Input validation shared by the beamformers: shapes, dtypes and finiteness of the contract
``H [..., M, K] complex, powers [..., K] [W], noise_power [W]`` (any leading copy axes)."""

from __future__ import annotations

import numpy as np


def check_inputs(H: np.ndarray, powers: np.ndarray, noise_power: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Validate and return ``(H as complex128, powers as float64, noise_power as float)``."""
    H = np.asarray(H)
    if H.ndim < 2:
        raise ValueError(f"H: expected an (M, K) or stacked (..., M, K) array, got shape {H.shape}")
    if not np.all(np.isfinite(H)):
        raise ValueError("H: contains NaN or inf")
    powers = np.asarray(powers, dtype=np.float64)
    if powers.shape != H.shape[:-2] + H.shape[-1:]:
        raise ValueError(f"powers: expected shape {H.shape[:-2] + H.shape[-1:]} to match H {H.shape}, "
                         f"got {powers.shape}")
    if not np.all(np.isfinite(powers)):
        raise ValueError("powers: contains NaN or inf")
    if np.any(powers < 0):
        raise ValueError(f"powers: must be >= 0 W, got min {powers.min():g}")
    noise_power = float(noise_power)
    if not np.isfinite(noise_power) or noise_power <= 0:
        raise ValueError(f"noise_power={noise_power!r}: must be a finite number > 0 W")
    return H.astype(np.complex128, copy=False), powers, noise_power


def check_beams(W: np.ndarray, H: np.ndarray) -> np.ndarray:
    W = np.asarray(W)
    if W.shape != H.shape:
        raise ValueError(f"W: expected shape {H.shape} to match H, got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise ValueError("W: contains NaN or inf")
    return W.astype(np.complex128, copy=False)

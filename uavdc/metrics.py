"""Episode metrics: sum data collection (eq. (9)), energy efficiency, Jain index (eq. (21)) and the
fraction of GNs meeting the fairness floor D_th (constraint (8)).

Array contract: ``data`` is (N, K) [bit] per slot and GN; ``powers`` (N, K) [W] the transmit
power each GN actually used (0 when silent or unscheduled); ``tau`` [s].
"""

from __future__ import annotations

import numpy as np

__all__ = ["sdc", "energy_efficiency", "jain_index", "fairness_fraction"]


def sdc(data: np.ndarray) -> float:
    """Sum data collected over slots and GNs [bit]."""
    return float(np.sum(data))


def energy_efficiency(data: np.ndarray, powers: np.ndarray, tau: float) -> float:
    """SDC divided by the GNs' transmit energy sum_n sum_k P_k[n] tau [bit/J]; 0 if nothing was sent."""
    energy = float(np.sum(powers)) * tau
    return float(np.sum(data)) / energy if energy > 0 else 0.0


def jain_index(per_gn: np.ndarray) -> float:
    """Jain's index (sum x)^2 / (K sum x^2) of the per-GN totals (K,). 1 = perfectly even.

    All-zero loads (no GN served) give 0.0 by convention: nothing was collected from anyone.
    """
    x = np.asarray(per_gn, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"per_gn: expected a non-empty 1-D array, got shape {x.shape}")
    if np.any(x < 0) or not np.all(np.isfinite(x)):
        raise ValueError("per_gn: loads must be finite and >= 0")
    sq = float(np.sum(x * x))
    return float(np.sum(x) ** 2 / (x.size * sq)) if sq > 0 else 0.0


def fairness_fraction(per_gn: np.ndarray, floor: float) -> float:
    """Fraction of GNs whose total data meets D_th (constraint 8)."""
    x = np.asarray(per_gn, dtype=np.float64)
    return float(np.mean(x >= floor))

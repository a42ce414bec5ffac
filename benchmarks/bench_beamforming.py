"""The paper's SCA/SDR inner loop against the closed-form MMSE receiver on the same inputs.

Inputs as in :mod:`benchmarks.sca_timing`: M antennas, 3 scheduled GNs with channels
1e-6 CN(0, I), sigma^2 = 1.6e-12 W and powers set for single-user SNRs of 5, 15 and 25 dB;
several independent draws. ``sca_vs_mmse_time_ratio`` = median sca time / median mmse time
(the first sca call of a shape, which includes cvxpy's compilation, is left out and reported);
``sca_mmse_rate_gap`` = the largest relative rate shortfall (r_mmse - r_sca) / r_mmse over GNs
and draws (MMSE is the exact optimum, so the gap says how well SCA converges; the baseline is
mmse itself, gap 0).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from uavdc.beamforming import mmse, sinr

from ._common import measurement, median_seconds, pick

NOISE = 1.6e-12
"""sigma^2 [W]"""
SNRS_DB = (5.0, 15.0, 25.0)
"""single-user SNR of each scheduled GN [dB]"""


def draw_inputs(num_antennas: int, rng: np.random.Generator,
                snrs_db: tuple[float, ...] = SNRS_DB) -> tuple[np.ndarray, np.ndarray]:
    """Channels ``[M, K]`` complex and powers ``[K]`` [W] for the given single-user SNRs."""
    M, K = num_antennas, len(snrs_db)
    H = 1e-6 * (rng.standard_normal((M, K)) + 1j * rng.standard_normal((M, K))) / np.sqrt(2)
    P = 10 ** (np.asarray(snrs_db) / 10) * NOISE / np.linalg.norm(H, axis=0) ** 2
    return H, P


def sca_vs_mmse(num_antennas: int, draws: int, repeats: int, seed: int = 0) -> dict[str, Any]:
    """Times and rate gap of ``sca`` against ``mmse`` over ``draws`` input draws."""
    from uavdc.beamforming import sca

    rng = np.random.default_rng(seed)
    t_sca, t_mmse, gaps, iterations = [], [], [], []
    first_call = None
    for _ in range(draws):
        H, P = draw_inputs(num_antennas, rng)
        if first_call is None:
            t0 = time.perf_counter()
            sca(H, P, NOISE)
            first_call = time.perf_counter() - t0
        W, info = sca(H, P, NOISE, return_info=True)
        # the lambdas are timed at once, inside this iteration
        t_sca.append(median_seconds(lambda: sca(H, P, NOISE), repeats))  # noqa: B023
        t_mmse.append(median_seconds(lambda: mmse(H, P, NOISE), 200))  # noqa: B023
        r_opt = np.log2(1 + sinr(H, P, mmse(H, P, NOISE), NOISE))
        r_sca = np.log2(1 + sinr(H, P, W, NOISE))
        gaps.append(float(np.max((r_opt - r_sca) / r_opt)))
        iterations.append(int(np.sum(info.iterations)))
    return {"sca_s": float(np.median(t_sca)), "mmse_s": float(np.median(t_mmse)),
            "sca_first_call_s": first_call, "max_gap": max(gaps), "median_gap": float(np.median(gaps)),
            "sdps_per_call": float(np.mean(iterations))}


def run(budget: str) -> dict[str, Any]:
    draws, repeats = pick(budget, (1, 1), (3, 3), (10, 5))
    time_ratio, rate_gap = {}, {}
    for M in (8, 30):
        r = sca_vs_mmse(M, draws, repeats)
        key = f"M={M}"
        time_ratio[key] = measurement(
            r["sca_s"] / r["mmse_s"], "x", baseline="mmse (closed form), same inputs",
            baseline_value=1.0, ratio=r["sca_s"] / r["mmse_s"],
            note=f"sca {r['sca_s'] * 1e3:.1f} ms vs mmse {r['mmse_s'] * 1e6:.0f} us, K=3, {draws} draws",
            sca_ms=r["sca_s"] * 1e3, mmse_us=r["mmse_s"] * 1e6,
            sca_first_call_ms=r["sca_first_call_s"] * 1e3, sdps_per_call=r["sdps_per_call"])
        rate_gap[key] = measurement(
            r["max_gap"], "relative", baseline="mmse rate (exact optimum)", baseline_value=0.0,
            note=f"max over GNs and {draws} draws (median {r['median_gap']:.1e})",
            median_gap=r["median_gap"])
    return {"sca_vs_mmse_time_ratio": time_ratio, "sca_mmse_rate_gap": rate_gap}

"""The paper's SCA/SDR inner loop against the closed-form MMSE receiver on the same inputs.

Inputs as in :mod:`benchmarks.sca_timing`: M antennas, 3 scheduled GNs with channels
1e-6 CN(0, I), sigma^2 = 1.6e-12 W and powers set for single-user SNRs of 5, 15 and 25 dB;
several independent draws. ``sca_vs_mmse_time_ratio`` = median sca time / median mmse time
(the first sca call of a shape, which includes cvxpy's compilation, is left out and reported);
``sca_mmse_rate_gap`` = the largest relative rate shortfall (r_mmse - r_sca) / r_mmse over GNs
and draws (MMSE is the exact optimum, so the gap says how well SCA converges; the baseline is
mmse itself, gap 0).

``mmse_sinr_stack``: the environment's MMSE rule (``mmse_sinr``, an n x n solve over each
copy's n transmitting GNs, copies grouped by n) on a stack of S = 10 copies at the default
M = 30, K = 20, each GN transmitting with probability 0.1 (about the share of scheduled GNs
with nonzero power under random actions), against the M x M covariance solve of the same
inputs (a_k = P_k h_k^H R^{-1} h_k, ``numpy.linalg.solve`` of S x M x M systems), alternating
blocks; the largest relative SINR difference between the two rides along.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from uavdc.beamforming import mmse, mmse_sinr, sinr

from ._common import measurement, median_seconds, paired_rates, pick, timed_block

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


def covariance_sinr(H: np.ndarray, P: np.ndarray, noise_power: float) -> np.ndarray:
    """gamma_k = a_k / (1 - a_k), a_k = P_k h_k^H R^{-1} h_k with the M x M covariance
    R = H diag(P) H^H + sigma^2 I: the baseline of ``mmse_sinr_stack``. ``[S, K]``."""
    R = np.matmul(H * P[:, None, :], H.conj().transpose(0, 2, 1)) + noise_power * np.eye(H.shape[1])
    a = P * np.einsum("smk,smk->sk", H.conj(), np.linalg.solve(R, H)).real
    return a / np.maximum(1.0 - a, np.finfo(float).tiny)


def mmse_stack(calls: int, repeats: int, S: int = 10, M: int = 30, K: int = 20, seed: int = 0) -> dict[str, Any]:
    """``mmse_sinr`` against :func:`covariance_sinr` on 64 stacks of S copies (calls per second)."""
    rng = np.random.default_rng(seed)
    stacks = []
    for _ in range(64):
        H = 1e-6 * (rng.standard_normal((S, M, K)) + 1j * rng.standard_normal((S, M, K))) / np.sqrt(2)
        H *= 10.0 ** rng.uniform(-1.5, 1.5, (S, 1, K))              # GNs near and far
        stacks.append((H, np.where(rng.random((S, K)) < 0.1, 0.1, 0.0)))
    gap = max(float(np.max(np.abs(mmse_sinr(H, P, NOISE) - g) / np.where(P > 0, g, 1.0)))
              for H, P in stacks for g in [covariance_sinr(H, P, NOISE)])
    counter = iter(range(1 << 62))

    def block(fn):
        return timed_block(lambda: fn(*stacks[next(counter) % 64], NOISE))

    new, old, ratio = paired_rates(block(mmse_sinr), block(covariance_sinr), calls, repeats)
    return measurement(1e6 / new, "us per call", baseline="M x M covariance solve, same stacks",
                       baseline_value=1e6 / old, ratio=1.0 / ratio,
                       note=f"S={S}, M={M}, K={K}, P(transmit)=0.1; max relative SINR difference {gap:.1e}",
                       max_relative_difference=gap)


def run(budget: str) -> dict[str, Any]:
    draws, repeats = pick(budget, (1, 1), (3, 3), (10, 5))
    with threadpool_limits(limits=1):
        stack = mmse_stack(*pick(budget, (50, 1), (2000, 5), (5000, 9)))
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
    return {"sca_vs_mmse_time_ratio": time_ratio, "sca_mmse_rate_gap": rate_gap,
            "mmse_sinr_stack": stack}

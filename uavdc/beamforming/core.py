"""SINR (eq. (5)) and the closed-form beamformers: MMSE (exact optimum of P2), DFT codebook
(ALO) and fixed geometric beams (FBS).

Contract shared by every beamformer: ``H`` is complex ``[..., M, K]``, column k the channel of
the k-th GN; ``powers`` ``[..., K]`` in watts (0: the GN does not transmit, so it neither
delivers nor interferes); ``W`` ``[..., M, K]``, column k the receive beam of GN k;
``noise_power`` sigma^2 in watts. The leading axes ``...`` are copies of the problem (the
environment's stack of S seeds, or none): every copy's numbers are computed from that copy alone.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sinr", "sinr_from_gains", "mmse", "mmse_sinr", "mmse_sinr_unchecked", "codebook", "codebook_directions",
           "nearest_beam", "beam_power", "strongest_beam", "fixed", "steering"]


def check_inputs(H: np.ndarray, powers: np.ndarray, noise_power: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The contract's ``(H as complex128, powers as float64, noise_power as float)``, or a
    ``ValueError`` naming the argument with a bad shape, a non-finite entry or a negative power."""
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


def sinr(H: np.ndarray, powers: np.ndarray, W: np.ndarray, noise_power: float) -> np.ndarray:
    """Eq. (5): gamma_k = P_k |w_k^H h_k|^2 / (sum_{j!=k} P_j |w_k^H h_j|^2 + sigma^2 ||w_k||^2).

    Returns ``[..., K]`` float. A zero beam gives SINR 0.
    """
    H, powers, noise_power = check_inputs(H, powers, noise_power)
    W = np.asarray(W)
    if W.shape != H.shape:
        raise ValueError(f"W: expected shape {H.shape} to match H, got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise ValueError("W: contains NaN or inf")
    return sinr_unchecked(H, powers, W.astype(np.complex128, copy=False), noise_power)


def sinr_unchecked(H: np.ndarray, powers: np.ndarray, W: np.ndarray, noise_power: float) -> np.ndarray:
    """:func:`sinr` without its input checks, for the environment's rules, whose arrays are
    valid by construction (complex128 H and W, float64 powers >= 0)."""
    gains = np.abs(np.matmul(W.conj().swapaxes(-1, -2), H)) ** 2   # [..., K, K]: row k = beam k, col j = GN j
    beam_energy = np.einsum("...mk,...mk->...k", W.conj(), W).real   # [..., K] ||w_k||^2
    return sinr_from_gains(gains, powers, noise_power, beam_energy)


def sinr_from_gains(gains: np.ndarray, powers: np.ndarray, noise_power: float,
                    beam_energy: np.ndarray | None = None) -> np.ndarray:
    """Eq. (5) from the beam gains ``[..., K, K]`` (row k: |w_k^H h_j|^2 for every GN j) and the
    beams' energies ``[..., K]`` ||w_k||^2 (None: unit-norm beams). Returns ``[..., K]``; a zero
    beam gives SINR 0."""
    received = gains * powers[..., None, :]                          # P_j |w_k^H h_j|^2
    signal = np.diagonal(received, axis1=-2, axis2=-1)               # [..., K]
    interference = received.sum(axis=-1) - signal                    # [..., K]
    if beam_energy is None:
        return signal / (interference + noise_power)
    out = np.zeros_like(signal)
    np.divide(signal, interference + noise_power * beam_energy, out=out, where=beam_energy > 0)
    return out


def mmse(H: np.ndarray, powers: np.ndarray, noise_power: float) -> np.ndarray:
    """The max-SINR (MMSE) receiver, unit-norm columns ``[..., M, K]``.

    w_k ∝ R_{-k}^{-1} h_k with R_{-k} = sum_{j!=k} P_j h_j h_j^H + sigma^2 I. By Sherman-Morrison
    R_{-k}^{-1} h_k ∝ R^{-1} h_k with the full R = H diag(P) H^H + sigma^2 I, so one Hermitian
    solve serves every GN: O(M^3 + M^2 K).
    """
    H, powers, noise_power = check_inputs(H, powers, noise_power)
    R = np.matmul(H * powers[..., None, :], H.conj().swapaxes(-1, -2))   # [..., M, M] sum_j P_j h_j h_j^H
    R += noise_power * np.eye(H.shape[-2])
    W = np.linalg.solve(R, H)                                        # [..., M, K]
    norms = np.linalg.norm(W, axis=-2, keepdims=True)
    norms[norms == 0] = 1.0
    return W / norms


def mmse_sinr(H: np.ndarray, powers: np.ndarray, noise_power: float) -> np.ndarray:
    """Optimal SINR without forming the beams: gamma_k* = a_k / (1 - a_k), a_k = P_k h_k^H R^{-1} h_k.

    (Matrix inversion lemma on R = R_{-k} + P_k h_k h_k^H.) Returns ``[..., K]``, 0 for the GNs
    that do not transmit. See :func:`mmse_sinr_unchecked` for how it is computed.
    """
    H, powers, noise_power = check_inputs(H, powers, noise_power)
    return mmse_sinr_unchecked(H, powers, noise_power)


def mmse_sinr_unchecked(H: np.ndarray, powers: np.ndarray, noise_power: float) -> np.ndarray:
    """:func:`mmse_sinr` on inputs known to be valid (complex128 H, float64 powers >= 0).

    Only the n transmitting GNs (P_k > 0) enter R. With G = H_tx diag(sqrt(P_tx)) / sigma
    ``[M, n]`` (noise units) and its Gram matrix T = G^H G ``[n, n]``, the push-through identity
    G^H (G G^H + I)^{-1} G = (T + I)^{-1} T gives every a_k as a diagonal entry of one n x n
    solve instead of the M x M one: a_k = [(T + I)^{-1} T]_kk (n = 1: gamma = T_11, the SNR).
    Copies are grouped by their n and each group is solved as one stack of n x n systems, so a
    copy's numbers come from its own channels alone, whichever copies share the call.
    """
    M, K = H.shape[-2:]
    G = (H * np.sqrt(powers / noise_power)[..., None, :]).reshape(-1, M, K)   # [B, M, K], B copies
    tx = powers.reshape(-1, K) > 0                                  # [B, K]
    counts = tx.sum(axis=1)                                         # [B] n of each copy
    order = np.argsort(~tx, axis=1, kind="stable")                  # [B, K] transmitting GNs first
    gamma = np.zeros(tx.shape)
    for n in np.unique(counts[counts > 0]):
        rows = np.flatnonzero(counts == n)[:, None]                 # [b, 1] the copies with n transmitters
        cols = order[rows[:, 0], :n]                                # [b, n] their GNs
        Gt = G[rows, :, cols]                                       # [b, n, M] G^T
        T = np.matmul(Gt.conj(), Gt.transpose(0, 2, 1))             # [b, n, n] Gram G^H G
        if n == 1:
            gamma[rows, cols] = T[:, :, 0].real
        else:
            a = np.diagonal(np.linalg.solve(T + np.eye(n), T), axis1=-2, axis2=-1).real   # [b, n]
            gamma[rows, cols] = a / np.maximum(1.0 - a, np.finfo(float).tiny)
    return gamma.reshape(powers.shape)


def steering(sin_aoa: np.ndarray, num_antennas: int) -> np.ndarray:
    """Half-wavelength ULA steering vectors [1, e^{j pi s}, ..., e^{j pi (M-1) s}]^T.

    ``sin_aoa`` any shape S; returns shape (M, *S) complex (cos and sin of the phase pi m s).
    """
    sin_aoa = np.asarray(sin_aoa, dtype=np.float64)
    pi_m = (np.pi * np.arange(num_antennas, dtype=np.float64)).reshape((num_antennas,) + (1,) * sin_aoa.ndim)
    phase = pi_m * sin_aoa                                                   # [M, *S] rad
    out = np.empty(phase.shape, dtype=np.complex128)
    out.real, out.imag = np.cos(phase), np.sin(phase)
    return out


def codebook(num_antennas: int, size: int | None = None) -> np.ndarray:
    """DFT codebook: ``size`` (default M) unit-norm beams steered at sin(rho_i) = -1 + (2i+1)/size,
    i = 0..size-1, evenly tiling the visible region [-1, 1). Returns (M, size) complex."""
    if int(num_antennas) < 1:
        raise ValueError(f"num_antennas={num_antennas!r}: must be >= 1")
    size = num_antennas if size is None else int(size)
    if size < 1:
        raise ValueError(f"size={size!r}: must be >= 1")
    return steering(codebook_directions(size), num_antennas) / np.sqrt(num_antennas)


def codebook_directions(size: int) -> np.ndarray:
    """sin(rho_i) = -1 + (2i+1)/size, i = 0..size-1: where the DFT codebook's beams point. (size,)"""
    return -1.0 + (2.0 * np.arange(size) + 1.0) / size


def nearest_beam(sin_aoa: np.ndarray, size: int) -> np.ndarray:
    """Index of the DFT beam (of a ``size``-beam codebook) whose direction is nearest each
    ``sin_aoa`` ``[..., K]``; ties go to the lower index. Returns ``[..., K]`` int."""
    directions = codebook_directions(int(size))                              # [|W|]
    sin_aoa = np.asarray(sin_aoa, dtype=np.float64)
    return np.argmin(np.abs(sin_aoa[..., None] - directions), axis=-1)


def beam_power(H: np.ndarray, beams: np.ndarray) -> np.ndarray:
    """|w_i^H h_k|^2 ``[..., |W|, K]`` of every beam of ``beams`` (M, |W|) on every column of
    ``H`` ``[..., M, K]``."""
    y = np.matmul(np.ascontiguousarray(beams.conj().T), H)                  # [..., |W|, K]
    power = y.real ** 2
    power += y.imag ** 2
    return power


def strongest_beam(H: np.ndarray, beams: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each column h_k of ``H`` ``[..., M, K]``, the beam of ``beams`` (M, |W|, unit-norm
    columns) with the largest received power |w^H h_k|^2, and that power. Returns
    (``[..., K]`` int, ``[..., K]`` float).

    With no interference this beam is also the max-SNR one: SNR = P |w^H h|^2 / sigma^2."""
    power = beam_power(H, beams)                                             # [..., |W|, K]
    best = np.argmax(power, axis=-2)                                         # [..., K]
    return best, np.take_along_axis(power, best[..., None, :], axis=-2)[..., 0, :]


def fixed(sin_aoa: np.ndarray, num_antennas: int) -> np.ndarray:
    """FBS: one unit-norm beam steered at each GN's geometric direction (no channel knowledge,
    no interference handling). ``sin_aoa`` ``[..., K]`` = (s_x - q_x) / d; returns
    ``[..., M, K]`` complex."""
    sin_aoa = np.asarray(sin_aoa, dtype=np.float64)
    if sin_aoa.ndim < 1:
        raise ValueError(f"sin_aoa: expected shape (..., K), got {sin_aoa.shape}")
    if not np.all(np.isfinite(sin_aoa)) or np.any(np.abs(sin_aoa) > 1):
        raise ValueError("sin_aoa: entries must be finite and in [-1, 1]")
    return np.moveaxis(steering(sin_aoa, num_antennas), 0, -2) / np.sqrt(num_antennas)

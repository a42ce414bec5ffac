"""The paper's inner loop: successive convex approximation (SCA) with semidefinite relaxation
(SDR) for the receive beams, eqs. (16)-(19a) and Proposition 1, in cvxpy + Clarabel.

Formulation
-----------
With ``W_k = w_k w_k^H`` the rate of GN k (eq. (16)) is

    R_k(W_k) = log2 tr(A_k W_k) - log2 tr(B_k W_k),
    A_k = sum_{i in K} P_i h_i h_i^H + sigma^2 I,   B_k = sum_{j != k} P_j h_j h_j^H + sigma^2 I,

concave minus concave. Iteration l of SCA replaces the second log by its first-order Taylor
bound at ``W_k^(l)`` (eq. (17), ``a_k^(l) = tr(B_k W_k^(l))``) and drops the rank constraint (SDR),
giving the convex problem (P3l.SDR), per GN and in natural-log units up to constants

    max_{W_k}  log tr(A_k W_k) - tr(B_k W_k) / tr(B_k W_k^(l))
    s.t.       tr(W_k) <= 1,  W_k >= 0 (Hermitian PSD).

With ``D_th = 0`` (our default, no fairness constraint (18a)) the objective and the constraints
of (P3l.SDR) separate over the GNs, so it is exactly K independent small SDPs; this module
solves them one GN at a time, each GN with its own SCA sequence. The surrogate touches R_k at
``W_k^(l)`` and lower-bounds it, so the exact rate never decreases (a step that does not improve
it, e.g. through solver inaccuracy, is discarded: the best iterate is always kept). Each GN
starts from the matched filter ``h_k / ||h_k||`` and stops when its exact rate improves by less
than ``tol`` (relative) or after ``max_iters`` SDPs.

Expansion point (``expansion``)
-------------------------------
R_k is invariant to the scale of W, so any feasible multiple of the current beam is a valid
expansion point; the paper leaves the scale implicit. Two choices:

- ``"normalised"`` (default): ``W^(l) = v v^H / (2 v^H B_k v / sigma^2)``, i.e.
  ``tr(B_k W^(l)) = sigma^2 / 2``. The surrogate's maximiser over the whole PSD cone is then the
  max-SINR beam scaled to ``tr(B_k W) / tr(B_k W^(l)) = 1`` (``log x - x`` peaks at x = 1 and
  ``tr(A W) / tr(B W)`` is at most the top generalised eigenvalue), whose trace is
  ``(1/2) sigma^2 / (v*^H B_k v*) <= 1/2``: the trace constraint is slack, so the first SDP already
  returns the optimum of (P2) and the second confirms it (2 solves per GN).
- ``"sdr"``: ``W^(l+1)`` is the rank-one SDR solution itself (Prop. 1 beam at its own scale,
  the unit matched filter at l = 0), the literal reading of the paper. The trace constraint is
  then often active and SCA converges only linearly: tens to hundreds of SDPs at low SNR, and
  from a matched filter that points at a strong interferer (a -20 dB GN next to a +40 dB one)
  the per-step gain is so small that it stops far from the optimum. Kept for comparison.

Exact subspace reduction (``subspace=True``, the default)
--------------------------------------------------------
Every A_k, B_k equals ``sigma^2 I`` outside S = span{h_i : P_i > 0}. Any PSD W maps to one
supported on S plus a single complement direction with the same traces, so (P3l.SDR) in M
dimensions has the same optimal value and rank-one optimisers as the same SDP for the reduced
channels ``G = Q^H H`` in n = min(M, rank(S) + 1) dimensions, Q (M, n) an orthonormal basis of S
plus one unit complement vector. Beams map back by ``w = Q v`` with ``||w|| = ||v||`` and the
same SINRs. This is a reformulation, not an approximation: at M = 30 it replaces a 30 x 30
complex SDP (a 60 x 60 real PSD cone, ~3 s per Clarabel solve here) by a (K+1)-dim one
(milliseconds). ``subspace=False`` solves the literal M x M SDP (same answer; for checking).

Scaling
-------
The channels are ~1e-6 and sigma^2 ~ 1e-12 W, so raw traces are ~1e-12 and Clarabel would stall.
All data are first expressed in units of the noise (channels times sqrt(P)/sigma, so the
noise term is I). Each solve then uses ``A_k / tr(A_k W^(l))`` and ``B_k / tr(B_k W^(l))``:
the second is eq. (17)'s own coefficient, and rescaling A_k only shifts the surrogate by a
constant (log of a scale), so the maximiser is unchanged. At the expansion point the log's
argument and the linear term both equal 1, whatever the absolute power level, and the data span
at most the SINR range (~1e-2 .. ~1e5 for SNRs of -20..+40 dB).

cvxpy / DPP
-----------
One :class:`cvxpy.Problem` per SDP dimension n is built once, checked with
``is_dcp(dpp=True)`` and kept in the module-level dict :data:`_PROBLEMS`; new data go in through
two real :class:`cvxpy.Parameter` s, so a re-solve skips canonicalisation. The Hermitian W is
carried in the standard real embedding ``X = [[Re W, -Im W], [Im W, Re W]] >= 0`` (symmetric
2n x 2n, block structure by linear equalities, ``tr(D W) = tr(emb(D) X) / 2``). cvxpy's own
complex Hermitian variable compiles to an equivalent problem that Clarabel solved markedly less
reliably (about 1 in 4 of our subproblems 'optimal_inaccurate' or failed, against ~1 in 100).
Clarabel is called with ``warm_start=False`` so each solve equilibrates its own data.

Rank-one extraction (Proposition 1)
-----------------------------------
From the SDR solution W*: ``w_bar = (a^H W* a)^(-1/2) W* a`` with ``a = h_k`` (it preserves the
desired-signal term ``h_k^H W h_k``). Its exact rate is compared with the rate of the relaxed W*
itself (``log2 tr(A W*) / tr(B W*)``, never above the best rank-one rate); if it trails by more
than 1e-9 bit, the principal eigenvector of W* is tried too and the better beam is kept. Returned
beams are unit-norm (SINR is scale invariant).

Failures
--------
A solve that raises :class:`cvxpy.error.SolverError` or ends with a status other than
``optimal`` counts in :attr:`SCAInfo.solver_failures` and is retried with other Clarabel
settings (:data:`_CLARABEL_RETRIES`). The first 'optimal' solution is used, else an
'optimal_inaccurate' one (kept only if it improves the exact rate); if no attempt gives a
solution that GN's iterations stop. The caller always gets the best beam so far (at worst the
matched filter), never an exception from the solver.
"""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from ..config import check_count
from .core import check_inputs, sinr

__all__ = ["sca", "SCAInfo"]

_NORMALISED_LEVEL = 0.5  # 'normalised' expansion point: tr(B_k W^(l)) = 0.5 sigma^2
_EXTRACT_TOL = 1e-9      # bit: the Prop. 1 beam may trail the relaxed W*'s rate by this much
# Clarabel settings tried, in order, after a solve that did not end 'optimal' (about 1 subproblem
# in 100 with the defaults, mostly with a +40 dB GN in the mix; a retry fixes nearly all).
_CLARABEL_RETRIES = ({"equilibrate_enable": False}, {"max_step_fraction": 0.9})


@dataclass
class SCAInfo:
    """Diagnostics of one :func:`sca` call (``return_info=True``).

    Per-GN arrays have length K in the caller's GN order. Rates are in bit/s/Hz, exact
    (``log2(1 + SINR)`` of the returned beams via eq. (5)), not surrogate values.
    """

    iterations: np.ndarray            # (K,) int: SCA iterations (SDPs) per GN (0 if skipped)
    solver_failures: int              # solver calls that raised SolverError or were not 'optimal'
    statuses: list[list[str]]         # per GN, the status of every solver call, retries included
                                      # ('error' if it raised)
    converged: bool                   # every GN stopped on the tolerance (not max_iters/failure)
    converged_per_gn: np.ndarray      # (K,) bool
    rates: np.ndarray                 # (K,) final exact rates of the returned beams
    initial_rates: np.ndarray         # (K,) rates of the matched-filter starting beams
    rate_history: list[list[float]]   # per GN, exact rate after init and after each accepted step
    subspace_dim: int                 # n, the dimension of the SDPs actually solved


class _Cached:
    """(P3l.SDR) for one GN in dimension n, compiled once (DPP), in the real embedding.

    X = [[Re W, -Im W], [Im W, Re W]] (symmetric 2n x 2n, PSD iff W is), block structure by
    linear equalities; for Hermitian D, tr(D W) = tr(emb(D) X) / 2 and tr(W) = tr(X) / 2.
    """

    def __init__(self, n: int):
        self.n = n
        self.X = cp.Variable((2 * n, 2 * n), symmetric=True, name="X")
        self.A = cp.Parameter((2 * n, 2 * n), name="A_emb")   # emb(A_k / tr(A_k W^(l)))
        self.B = cp.Parameter((2 * n, 2 * n), name="B_emb")   # emb(B_k / tr(B_k W^(l)))
        X = self.X
        tr_A = cp.sum(cp.multiply(self.A, X)) / 2
        tr_B = cp.sum(cp.multiply(self.B, X)) / 2
        constraints = [
            X >> 0,
            cp.trace(X) / 2 <= 1,
            X[:n, :n] == X[n:, n:],
            X[:n, n:] == -X[n:, :n],
        ]
        self.problem = cp.Problem(cp.Maximize(cp.log(tr_A) - tr_B), constraints)
        if not self.problem.is_dcp(dpp=True):  # pragma: no cover - a construction bug
            raise RuntimeError("SCA subproblem is not DPP; it would be recompiled on every solve")
        self.lock = threading.Lock()

    def solve(self, A: np.ndarray, B: np.ndarray, solver: str,
              solver_opts: dict) -> tuple[str, np.ndarray | None]:
        """Solve with data A, B (Hermitian n x n, already scaled). Returns (status, W or None);
        status 'error' if the solver raised SolverError."""
        n = self.n
        with self.lock:
            self.A.value = _embed(A)
            self.B.value = _embed(B)
            try:
                with warnings.catch_warnings():
                    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                    self.problem.solve(solver=solver, warm_start=False, **solver_opts)
            except (cp.error.SolverError, ArithmeticError):
                return "error", None
            status = str(self.problem.status)
            X = self.X.value
            if X is None or not np.all(np.isfinite(X)):
                return status, None
            # average the two copies of each block (they agree up to the solver's tolerance)
            W = 0.5 * (X[:n, :n] + X[n:, n:]) + 0.5j * (X[n:, :n] - X[:n, n:])
            return status, np.asarray(W, dtype=np.complex128)


def _embed(D: np.ndarray) -> np.ndarray:
    """Real embedding [[Re D, -Im D], [Im D, Re D]] of a Hermitian D (symmetrised)."""
    D = 0.5 * (D + D.conj().T)
    return np.block([[D.real, -D.imag], [D.imag, D.real]])


_PROBLEMS: dict[int, _Cached] = {}
_PROBLEMS_LOCK = threading.Lock()


def _get_problem(n: int) -> _Cached:
    with _PROBLEMS_LOCK:
        entry = _PROBLEMS.get(n)
        if entry is None:
            entry = _PROBLEMS[n] = _Cached(n)
        return entry


def _rates_of_beams(G: np.ndarray, k: int, V: np.ndarray) -> np.ndarray:
    """Exact rates (bits) of GN k for candidate beams V (n, C), channels G scaled so sigma^2 = 1."""
    gains = np.abs(G.conj().T @ V) ** 2               # [K, C]
    signal = gains[k]
    interference = gains.sum(axis=0) - signal
    energy = np.einsum("nc,nc->c", V.conj(), V).real
    denom = interference + energy
    gamma = np.zeros_like(signal)
    np.divide(signal, denom, out=gamma, where=denom > 0)
    return np.log2(1.0 + gamma)


def _subspace(G_act: np.ndarray, M: int) -> np.ndarray:
    """Orthonormal basis (M, n) of span(G_act) plus one complement direction (if any)."""
    norms = np.linalg.norm(G_act, axis=0)
    U, s, _ = np.linalg.svd(G_act / norms, full_matrices=True)
    r = int(np.sum(s > s[0] * max(G_act.shape) * np.finfo(float).eps)) if s.size else 0
    return U[:, : min(M, r + 1)]


def sca(
    H: np.ndarray,
    powers: np.ndarray,
    noise_power: float,
    *,
    max_iters: int = 30,
    tol: float = 1e-6,
    solver: str = "CLARABEL",
    solver_opts: dict | None = None,
    subspace: bool = True,
    expansion: str = "normalised",
    return_info: bool = False,
):
    """SCA + SDR receive beamformer (paper eqs. (16)-(19a), Proposition 1); see the module docstring.

    Parameters
    ----------
    H : (M, K) complex, column k the channel of the k-th scheduled GN.
    powers : (K,) transmit powers in W (zero allowed: that GN's rate is 0 whatever the beam).
    noise_power : sigma^2 in W, > 0.
    max_iters : SCA iterations (SDPs, not counting solver retries) per GN at most.
    tol : stop a GN when its exact rate improves by no more than ``tol * rate`` (relative).
    solver : cvxpy solver name (Clarabel by default); ``solver_opts`` are passed to it.
    subspace : solve the exactly equivalent SDP in span(H) (+1 dim) instead of the M x M one.
    expansion : ``"normalised"`` (default) or ``"sdr"`` (paper-literal, slow): the scale of the
        expansion point W^(l), see the module docstring.
    return_info : also return the :class:`SCAInfo`.

    Returns
    -------
    W : (M, K) complex, unit-norm columns; or ``(W, info)`` if ``return_info``.

    The problem separates per GN because the fairness constraint is off (D_th = 0), so each GN's
    beam is optimised by its own sequence of small SDPs, initialised at the matched filter
    ``h_k / ||h_k||``. A GN with zero power (rate 0 whatever the beam) keeps the matched filter,
    a zero channel gets e_1; neither costs a solve. Solver failures never raise (see SCAInfo).
    """
    H, powers, noise_power = check_inputs(H, powers, noise_power)
    max_iters = check_count("max_iters", max_iters, 0)
    tol = float(tol)
    if not np.isfinite(tol) or tol < 0:
        raise ValueError(f"tol={tol!r}: must be a finite number >= 0")
    if expansion not in ("normalised", "sdr"):
        raise ValueError(f"expansion={expansion!r}: must be 'normalised' or 'sdr'")
    solver_opts = dict(solver_opts or {})
    M, K = H.shape

    # Starting beams: matched filter, e_1 for a zero channel.
    col_norms = np.linalg.norm(H, axis=0)
    W_out = np.zeros((M, K), dtype=np.complex128)
    nz = col_norms > 0
    W_out[:, nz] = H[:, nz] / col_norms[nz]
    if M:
        W_out[0, ~nz] = 1.0

    active = np.flatnonzero(nz & (powers > 0))
    iterations = np.zeros(K, dtype=int)
    statuses: list[list[str]] = [[] for _ in range(K)]
    history: list[list[float]] = [[] for _ in range(K)]
    converged = np.ones(K, dtype=bool)
    failures = 0
    n = 0

    if active.size:
        # Channels in units of the noise: g_i = sqrt(P_i) h_i / sigma, so A = G G^H + I.
        G_full = H[:, active] * (np.sqrt(powers[active]) / np.sqrt(noise_power))
        Q = _subspace(G_full, M) if subspace else np.eye(M, dtype=np.complex128)
        n = Q.shape[1]
        G = Q.conj().T @ G_full                      # (n, Ka); exact: every g_i lies in span(Q)
        R_all = G @ G.conj().T                       # sum_i g_i g_i^H
        eye = np.eye(n)
        # n == 1: every beam is the same up to a phase, nothing to optimise
        prob = _get_problem(n) if max_iters > 0 and n > 1 else None

        for idx, k in enumerate(active):
            g = G[:, idx]
            A = R_all + eye                          # A_k / sigma^2 (same for every k)
            B = A - np.outer(g, g.conj())            # B_k / sigma^2
            B = 0.5 * (B + B.conj().T)
            v = g / np.linalg.norm(g)                # matched filter in reduced coordinates
            Wl = _expansion_point(v, B, expansion)   # W_k^(0)
            best_v = v
            best_rate = float(_rates_of_beams(G, idx, v[:, None])[0])
            history[k].append(best_rate)
            if prob is None:
                converged[k] = n == 1
                W_out[:, k] = Q @ best_v
                continue
            converged[k] = False
            for _ in range(max_iters):
                a = float(np.real(np.vdot(A, Wl)))   # tr(A W^(l)) (A, W Hermitian)
                b = float(np.real(np.vdot(B, Wl)))   # tr(B W^(l))
                tried, status, Wstar = _solve_with_retries(prob, A / a, B / b, solver, solver_opts)
                iterations[k] += 1
                statuses[k].extend(tried)
                failures += sum(st != "optimal" for st in tried)
                if Wstar is None:
                    break
                Wstar = 0.5 * (Wstar + Wstar.conj().T)
                cand = _extract(Wstar, g, A, B, G, idx)
                if cand is None:                     # W* numerically zero: nothing to use
                    break
                rate = float(_rates_of_beams(G, idx, cand[:, None])[0])
                improvement = rate - best_rate
                if improvement > 0:
                    best_rate, best_v = rate, cand / np.linalg.norm(cand)
                    history[k].append(rate)
                    Wl = _expansion_point(cand, B, expansion)
                if improvement <= tol * best_rate:
                    converged[k] = status == "optimal"
                    break
                # an improving optimal_inaccurate step is accepted and the iterations go on
            W_out[:, k] = Q @ best_v
            W_out[:, k] /= np.linalg.norm(W_out[:, k])

    rates = np.log2(1.0 + sinr(H, powers, W_out, noise_power)) if K else np.zeros(0)
    init = np.array([h[0] if h else 0.0 for h in history])
    info = SCAInfo(
        iterations=iterations,
        solver_failures=failures,
        statuses=statuses,
        converged=bool(converged.all()),
        converged_per_gn=converged,
        rates=rates,
        initial_rates=init,
        rate_history=history,
        subspace_dim=n,
    )
    return (W_out, info) if return_info else W_out


def _solve_with_retries(prob: _Cached, A: np.ndarray, B: np.ndarray, solver: str,
                        solver_opts: dict) -> tuple[list[str], str, np.ndarray | None]:
    """Solve once; if the status is not 'optimal', retry with the Clarabel settings of
    :data:`_CLARABEL_RETRIES` (caller's options win). Returns (all statuses, status of the solution
    used, W or None): the first 'optimal' solution, else the first 'optimal_inaccurate' one."""
    tried: list[str] = []
    fallback: tuple[str, np.ndarray] | None = None
    ladder = [{}] + (list(_CLARABEL_RETRIES) if solver.upper() == "CLARABEL" else [])
    for extra in ladder:
        status, W = prob.solve(A, B, solver, {**extra, **solver_opts})
        tried.append(status)
        if W is None or status not in ("optimal", "optimal_inaccurate"):
            continue
        if status == "optimal":
            return tried, status, W
        if fallback is None:
            fallback = (status, W)
    if fallback is None:
        return tried, tried[-1], None
    return tried, fallback[0], fallback[1]


def _expansion_point(v: np.ndarray, B: np.ndarray, expansion: str) -> np.ndarray:
    """W^(l) from a beam v: 'sdr' keeps v's own scale (the Prop. 1 beam of the last SDR solution,
    or the unit matched filter at l = 0); 'normalised' rescales so that
    tr(B_k W^(l)) = _NORMALISED_LEVEL * sigma^2."""
    Wl = np.outer(v, v.conj())
    if expansion == "normalised":
        Wl *= _NORMALISED_LEVEL / float(np.real(np.vdot(B, Wl)))  # B in units of sigma^2, B >= I
    return Wl


def _extract(Wstar: np.ndarray, g: np.ndarray, A: np.ndarray, B: np.ndarray,
             G: np.ndarray, idx: int) -> np.ndarray | None:
    """Proposition 1 with a = h_k; principal eigenvector if that loses rate vs the relaxed W*.

    Returns the candidate beam at its natural scale (||w||^2 <= lambda_max(W*) <= 1).
    """
    relaxed = float(np.log2(max(np.real(np.vdot(A, Wstar)), 1e-300)
                            / max(np.real(np.vdot(B, Wstar)), 1e-300)))
    Wa = Wstar @ g
    q = float(np.real(np.vdot(g, Wa)))
    prop1 = Wa / np.sqrt(q) if q > 0 else None
    if prop1 is not None and np.all(np.isfinite(prop1)):
        r1 = float(_rates_of_beams(G, idx, prop1[:, None])[0])
        if r1 >= relaxed - _EXTRACT_TOL:
            return prop1
    else:
        r1 = -np.inf
    lam, vecs = np.linalg.eigh(Wstar)
    eig = vecs[:, -1] * np.sqrt(max(lam[-1], 0.0))
    r2 = float(_rates_of_beams(G, idx, eig[:, None])[0]) if lam[-1] > 0 else -np.inf
    if r1 == r2 == -np.inf:
        return None
    return prop1 if r1 >= r2 else eig


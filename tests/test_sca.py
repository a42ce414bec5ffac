"""SCA + SDR receive beamformer (uavdc.beamforming.sca_sdr): reaches the MMSE optimum, contract,
DPP problem cache, validation and solver-failure handling."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from uavdc.beamforming import SCAInfo, mmse, sca, sinr
from uavdc.beamforming import sca_sdr as scamod

NOISE = 1.6e-12  # W


def _channels(rng, M, K, scale=1e-6):
    return scale * (rng.standard_normal((M, K)) + 1j * rng.standard_normal((M, K))) / np.sqrt(2)


def _powers_for_snr(H, snr_db):
    """Powers giving each GN the single-user SNR P ||h||^2 / sigma^2 = snr_db."""
    return 10 ** (np.asarray(snr_db, dtype=float) / 10) * NOISE / np.linalg.norm(H, axis=0) ** 2


def _rates(H, P, W):
    return np.log2(1 + sinr(H, P, W, NOISE))


def _assert_matches_mmse(H, P, W, rel=1e-3):
    r, r_opt = _rates(H, P, W), _rates(H, P, mmse(H, P, NOISE))
    assert np.all(r >= r_opt * (1 - rel)), (r, r_opt)
    assert np.all(r <= r_opt * (1 + 1e-9) + 1e-12)  # nobody beats the optimum
    return r, r_opt


@pytest.fixture
def fresh_cache(monkeypatch):
    cache: dict = {}
    monkeypatch.setattr(scamod, "_PROBLEMS", cache)
    return cache


# ---------------------------------------------------------------------------------------------
# Optimality


@pytest.mark.parametrize("seed", range(8))
def test_reaches_mmse_rates_on_random_instances(seed):
    rng = np.random.default_rng(seed)
    M, K = int(rng.integers(2, 9)), int(rng.integers(1, 5))
    H = _channels(rng, M, K)
    P = _powers_for_snr(H, rng.uniform(-20, 40, K))
    W, info = sca(H, P, NOISE, return_info=True)
    assert isinstance(info, SCAInfo)
    r, _ = _assert_matches_mmse(H, P, W)
    assert info.converged and np.all(info.converged_per_gn)
    np.testing.assert_allclose(info.rates, r, rtol=1e-12)
    assert np.all(info.iterations >= 1)


def test_sca_climbs_from_the_matched_filter_under_strong_interference():
    """A -10 dB GN next to two +40 dB interferers whose channels are close to its own: the
    matched-filter start is far from optimal; SCA must find the interference-nulling beam."""
    rng = np.random.default_rng(42)
    M = 6
    h0 = _channels(rng, M, 1)[:, 0]
    near = [h0 + 0.3 * _channels(rng, M, 1)[:, 0] for _ in range(2)]
    H = np.stack([h0, *near], axis=1)
    P = _powers_for_snr(H, [-10, 40, 40])
    W, info = sca(H, P, NOISE, return_info=True)
    r, r_opt = _assert_matches_mmse(H, P, W)
    matched = _rates(H, P, H / np.linalg.norm(H, axis=0))
    np.testing.assert_allclose(info.initial_rates, matched, rtol=1e-9)
    assert matched[0] < 0.01 * r_opt[0]      # the start really is bad for the weak GN
    assert info.converged


@pytest.mark.parametrize("snr_db", [-20.0, 0.0, 40.0])
def test_single_gn_reaches_snr_bound(snr_db):
    rng = np.random.default_rng(3)
    H = _channels(rng, 5, 1)
    P = _powers_for_snr(H, [snr_db])
    W = sca(H, P, NOISE)
    bound = P[0] * np.linalg.norm(H[:, 0]) ** 2 / NOISE
    assert sinr(H, P, W, NOISE)[0] == pytest.approx(bound, rel=1e-9)


def test_full_sdp_agrees_with_subspace_sdp():
    rng = np.random.default_rng(7)
    H = _channels(rng, 4, 2)
    P = _powers_for_snr(H, [5, 25])
    W_sub, info_sub = sca(H, P, NOISE, return_info=True)
    W_full, info_full = sca(H, P, NOISE, subspace=False, return_info=True)
    assert info_sub.subspace_dim == 3 and info_full.subspace_dim == 4
    np.testing.assert_allclose(_rates(H, P, W_full), _rates(H, P, W_sub), rtol=1e-6)
    _assert_matches_mmse(H, P, W_full)


def test_paper_literal_expansion_point_also_climbs():
    """expansion='sdr' (W^(l+1) = the SDR solution) converges, more slowly, to the same beams."""
    rng = np.random.default_rng(11)
    H = _channels(rng, 4, 2)
    P = _powers_for_snr(H, [10, 20])
    W, info = sca(H, P, NOISE, expansion="sdr", max_iters=200, tol=1e-9, return_info=True)
    _assert_matches_mmse(H, P, W)
    for hist in info.rate_history:
        assert np.all(np.diff(hist) > 0)     # only improving steps are accepted
    assert max(len(h) for h in info.rate_history) > 2


# ---------------------------------------------------------------------------------------------
# Contract


def test_shape_dtype_and_unit_columns():
    rng = np.random.default_rng(0)
    H = _channels(rng, 7, 3)
    P = _powers_for_snr(H, [0, 10, 30])
    W = sca(H, P, NOISE)
    assert W.shape == (7, 3) and np.iscomplexobj(W)
    assert np.all(np.isfinite(W))
    assert np.all(np.linalg.norm(W, axis=0) <= 1 + 1e-12)
    W_again, info = sca(H, P, NOISE, return_info=True)
    np.testing.assert_array_equal(W_again, W)
    assert isinstance(info, SCAInfo) and info.rates.shape == (3,)


def test_zero_power_and_zero_channel_gns():
    rng = np.random.default_rng(5)
    H = _channels(rng, 4, 3)
    H[:, 2] = 0.0
    P = _powers_for_snr(H[:, :2], [20, 20])
    P = np.array([0.0, P[1], 0.1])
    W, info = sca(H, P, NOISE, return_info=True)
    assert W.shape == (4, 3) and np.all(np.isfinite(W))
    np.testing.assert_allclose(np.linalg.norm(W, axis=0), 1.0)
    g = sinr(H, P, W, NOISE)
    assert g[0] == 0.0 and g[2] == 0.0
    # the zero-power GN does not interfere: GN 1 alone, so the SNR bound
    assert g[1] == pytest.approx(P[1] * np.linalg.norm(H[:, 1]) ** 2 / NOISE, rel=1e-9)
    assert info.iterations[0] == 0 and info.iterations[2] == 0


def test_all_zero_power():
    rng = np.random.default_rng(6)
    H = _channels(rng, 3, 2)
    W, info = sca(H, np.zeros(2), NOISE, return_info=True)
    np.testing.assert_allclose(W, H / np.linalg.norm(H, axis=0))
    assert info.iterations.sum() == 0 and info.solver_failures == 0


# ---------------------------------------------------------------------------------------------
# DPP problem cache


def test_compiled_problem_is_reused_for_same_shape(fresh_cache, monkeypatch):
    built = []
    original_init = scamod._Cached.__init__

    def counting_init(self, n):
        built.append(n)
        original_init(self, n)

    monkeypatch.setattr(scamod._Cached, "__init__", counting_init)
    rng = np.random.default_rng(1)
    for _ in range(2):
        H = _channels(rng, 6, 3)
        sca(H, _powers_for_snr(H, [10, 15, 20]), NOISE)
    assert len(fresh_cache) == 1 and built == [4]  # (K = 3) + 1 dims, built once
    entry = next(iter(fresh_cache.values()))
    assert entry.problem.is_dcp(dpp=True)
    # the full-size variant is keyed by M
    for _ in range(2):
        H = _channels(rng, 5, 2)
        sca(H, _powers_for_snr(H, [10, 15]), NOISE, subspace=False)
    assert sorted(fresh_cache) == [4, 5] and built == [4, 5]


# ---------------------------------------------------------------------------------------------
# Validation


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda H, P, s: (np.where(np.arange(H.size).reshape(H.shape) == 0, np.nan, H), P, s), "H"),
        (lambda H, P, s: (np.where(np.arange(H.size).reshape(H.shape) == 1, np.inf, H), P, s), "H"),
        (lambda H, P, s: (H[:, 0], P, s), "H"),
        (lambda H, P, s: (H, P[:1], s), "powers"),
        (lambda H, P, s: (H, np.array([np.nan, P[1]]), s), "powers"),
        (lambda H, P, s: (H, np.array([np.inf, P[1]]), s), "powers"),
        (lambda H, P, s: (H, np.array([-1e-3, P[1]]), s), "powers"),
        (lambda H, P, s: (H, P, 0.0), "noise_power"),
        (lambda H, P, s: (H, P, -s), "noise_power"),
        (lambda H, P, s: (H, P, np.nan), "noise_power"),
    ],
)
def test_invalid_inputs_raise_value_error(mutate, match):
    rng = np.random.default_rng(0)
    H = _channels(rng, 3, 2)
    P = _powers_for_snr(H, [10, 10])
    with pytest.raises(ValueError, match=match):
        sca(*mutate(H, P, NOISE))


def test_invalid_options_raise_value_error():
    rng = np.random.default_rng(0)
    H = _channels(rng, 3, 2)
    P = _powers_for_snr(H, [10, 10])
    with pytest.raises(ValueError, match="max_iters"):
        sca(H, P, NOISE, max_iters=-1)
    with pytest.raises(ValueError, match="tol"):
        sca(H, P, NOISE, tol=np.nan)
    with pytest.raises(ValueError, match="expansion"):
        sca(H, P, NOISE, expansion="nope")


# ---------------------------------------------------------------------------------------------
# Solver failures


def _instance(seed=2):
    rng = np.random.default_rng(seed)
    H = _channels(rng, 5, 3)
    return H, _powers_for_snr(H, [0, 10, 30])


def test_solver_error_returns_initial_iterate_and_reports(fresh_cache, monkeypatch):
    H, P = _instance()
    entry = scamod._get_problem(4)

    def boom(*args, **kwargs):
        raise cp.error.SolverError("forced failure")

    monkeypatch.setattr(entry.problem, "solve", boom)
    W, info = sca(H, P, NOISE, return_info=True)
    np.testing.assert_allclose(W, H / np.linalg.norm(H, axis=0))  # the matched-filter start
    attempts = 1 + len(scamod._CLARABEL_RETRIES)
    assert info.solver_failures == 3 * attempts
    assert info.statuses == [["error"] * attempts] * 3
    assert not info.converged and not info.converged_per_gn.any()
    np.testing.assert_allclose(info.rates, info.initial_rates)


def test_one_failed_solve_is_retried_and_counted(fresh_cache, monkeypatch):
    H, P = _instance()
    entry = scamod._get_problem(4)
    real_solve = entry.problem.solve
    calls = []

    def flaky(*args, **kwargs):
        calls.append(kwargs)
        if len(calls) == 1:
            raise cp.error.SolverError("forced failure")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(entry.problem, "solve", flaky)
    W, info = sca(H, P, NOISE, return_info=True)
    assert info.solver_failures == 1 and info.statuses[0][0] == "error"
    assert calls[1].get("equilibrate_enable") is False  # the first retry's settings
    _assert_matches_mmse(H, P, W)
    assert info.converged


def test_inaccurate_solutions_are_used_but_counted(fresh_cache, monkeypatch):
    """A solver that only ever reports 'optimal_inaccurate' still yields the optimum (its
    solution improves the rate) but every call is counted as a failure."""
    H, P = _instance()
    entry = scamod._get_problem(4)
    real = scamod._Cached.solve

    def inaccurate(self, A, B, solver, opts):
        status, W = real(self, A, B, solver, opts)
        return "optimal_inaccurate", W

    monkeypatch.setattr(scamod._Cached, "solve", inaccurate)
    W, info = sca(H, P, NOISE, return_info=True)
    _assert_matches_mmse(H, P, W)
    n_calls = sum(len(s) for s in info.statuses)
    assert info.solver_failures == n_calls > 0
    assert not info.converged
    assert entry is scamod._get_problem(4)

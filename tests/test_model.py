"""System model: config validation, geometry, channel, beamformers (closed forms), metrics."""

import math

import numpy as np
import pytest
import scipy.linalg

from uavdc import beamforming as bf
from uavdc import metrics
from uavdc.channel import Channel
from uavdc.config import PRESETS, AgentConfig, Scenario
from uavdc.geometry import Mover, gn_layout


def random_instance(rng, M=8, K=3, scale=1e-6):
    H = scale * (rng.standard_normal((M, K)) + 1j * rng.standard_normal((M, K))) / np.sqrt(2)
    P = rng.uniform(0.01, 0.1, K)
    return H, P, 1.6e-12


# -- config -----------------------------------------------------------------------------------
@pytest.mark.parametrize("field,value", [
    ("num_gns", 0), ("num_antennas", -1), ("num_slots", 0), ("v_min", 0.0), ("v_min", 20.0),
    ("a_max", 0.0), ("bandwidth", -1.0), ("mission_time", 0.0), ("coverage_radius", 0.0),
    ("p_max", 0.0), ("area", -5.0), ("num_gns", 2.5), ("p_max", float("nan")), ("power_levels", 1),
    ("start_x", 2000.0), ("num_gns", True), ("slot_timing", "literal"), ("fixed_beams", "oracle"),
    ("codebook_size", -1),
])
def test_invalid_scenario_names_field_and_value(field, value):
    with pytest.raises(ValueError) as err:
        Scenario(**{field: value})
    assert field in str(err.value) and repr(value) in str(err.value)


@pytest.mark.parametrize("field,value", [("episodes", 0), ("lr", -1.0), ("gamma", 1.5),
                                         ("hidden", (0, 3)), ("observation", "pixels")])
def test_invalid_agent_config(field, value):
    with pytest.raises(ValueError, match=field):
        AgentConfig(**{field: value})


def test_defaults_match_design():
    sc = Scenario()
    assert (sc.num_gns, sc.num_antennas, sc.num_slots, sc.altitude) == (20, 30, 30, 50.0)
    assert sc.tau == 10.0
    # -174 dBm/Hz + 10 log10(80 MHz) + 7 dB = -87.97 dBm
    assert 10 * math.log10(sc.noise_power * 1e3) == pytest.approx(-87.97, abs=0.01)
    assert set(PRESETS) == {"smoke", "quick", "paper"} and PRESETS["paper"].agent.episodes == 500
    with pytest.raises(ValueError, match="unknown scenario field"):
        sc.replace(num_gnss=3)


# -- geometry ---------------------------------------------------------------------------------
def test_random_moves_respect_speed_acceleration_and_area():
    sc = Scenario()
    mover, rng = Mover(sc), np.random.default_rng(0)
    for _ in range(40):
        q, v_prev = np.array([sc.start_x, sc.start_y]), None
        for _n in range(sc.num_slots):
            res = mover.move(q, v_prev, rng.integers(sc.distance_levels), rng.integers(sc.heading_levels))
            v = (res.position - q) / sc.tau  # realised velocity
            speed = np.linalg.norm(v)
            assert sc.v_min - 1e-6 <= speed <= sc.v_max + 1e-6  # (1)
            if v_prev is not None:
                assert np.linalg.norm(v - v_prev) / sc.tau <= sc.a_max + 1e-6  # (2)
            assert np.all(res.position >= 0) and np.all(res.position <= sc.area)
            q, v_prev = res.position, v


def test_acceleration_projection_and_border():
    sc = Scenario()
    mover = Mover(sc)
    q = np.array([500.0, 500.0])
    # full reversal at top speed asks |dv| = 34 m/s > a_max tau = 30 m/s: projected
    res = mover.move(q, np.array([17.0, 0.0]), sc.distance_levels - 1, sc.heading_levels // 2)
    assert res.acceleration_projected and not res.out_of_area
    assert np.linalg.norm(res.velocity - [17.0, 0.0]) == pytest.approx(sc.a_max * sc.tau)
    # at the start corner heading outwards: penalised, kept inside, still admissible
    res = mover.move(np.zeros(2), None, 0, sc.heading_levels // 2)
    assert res.out_of_area
    assert np.all(res.position >= 0) and sc.v_min - 1e-9 <= np.linalg.norm(res.velocity) <= sc.v_max


def test_layout_is_seeded():
    sc = Scenario()
    a = gn_layout(sc, np.random.default_rng(1))
    assert a.shape == (20, 2) and np.all((a >= 0) & (a <= sc.area))
    assert np.array_equal(a, gn_layout(sc, np.random.default_rng(1)))


# -- channel ----------------------------------------------------------------------------------
def test_channel_shape_and_mean_gain():
    """Eq. (3) over a stack of copies: E ||h_k||^2 = M chi_k, a subset draws only its columns,
    and a copy's draws come from its own Generator alone."""
    sc = Scenario(num_gns=3)
    ch = Channel(sc)
    gns = np.array([[100.0, 0.0], [300.0, 400.0], [0.0, 0.0]])
    links = ch.links(np.zeros((2, 2)), np.stack([gns, gns]))                 # two copies, [2, K]
    rngs = [np.random.default_rng(0), np.random.default_rng(1)]
    gains = []
    for _ in range(1500):
        H = ch.fading(links, rngs)                                             # [2, M, K]
        gains += list(np.sum(np.abs(H) ** 2, axis=1))
    assert H.shape == (2, sc.num_antennas, 3) and H.dtype == np.complex128
    sub = ch.fading(links, rngs, [np.array([2]), np.array([], dtype=int)])
    assert np.all(sub[0, :, :2] == 0) and np.all(sub[0, :, 2] != 0) and np.all(sub[1] == 0)
    d = np.sqrt(np.sum(gns ** 2, axis=1) + sc.altitude ** 2)
    chi = sc.beta0 * d ** -sc.pathloss_exponent
    # E ||h_k||^2 = chi_k / C * M * C = M chi_k
    np.testing.assert_allclose(np.mean(gains, axis=0), sc.num_antennas * chi, rtol=0.06)
    np.testing.assert_allclose(links.sin_aoa[0], gns[:, 0] / d)
    # copy 1's matrix is the same whatever copy 0 draws: each copy reads only its own stream
    a = ch.fading(links, [np.random.default_rng(5), np.random.default_rng(7)])
    b = ch.fading(links, [np.random.default_rng(6), np.random.default_rng(7)])
    assert np.array_equal(a[1], b[1]) and not np.array_equal(a[0], b[0])
    np.testing.assert_array_equal(ch.links(np.zeros(2), gns).distance, links.distance[1])  # one UAV: no copy axis


def test_single_path_channel_is_steering_vector():
    sc = Scenario(num_paths=1, num_gns=1)
    ch = Channel(sc)
    links = ch.links(np.array([[10.0, 20.0]]), np.array([[[200.0, 20.0]]]))
    H = ch.fading(links, [np.random.default_rng(3)])[0]
    ratio = H[:, 0] / H[0, 0]
    np.testing.assert_allclose(ratio, bf.steering(links.sin_aoa[0], sc.num_antennas)[:, 0], atol=1e-12)


# -- beamforming ------------------------------------------------------------------------------
def test_sinr_single_gn_equals_snr():
    rng = np.random.default_rng(0)
    H, P, noise = random_instance(rng, M=6, K=1)
    w = H / np.linalg.norm(H)  # matched filter
    snr = P[0] * np.linalg.norm(H) ** 2 / noise
    assert bf.sinr(H, P, w, noise)[0] == pytest.approx(snr, rel=1e-12)
    assert bf.sinr(H, P, bf.mmse(H, P, noise), noise)[0] == pytest.approx(snr, rel=1e-10)


def test_sinr_hand_case():
    H = np.array([[1.0, 0.0], [0.0, 1.0]], dtype=complex)
    W = np.array([[1.0, 1.0], [0.0, 1.0]], dtype=complex) / np.array([1.0, np.sqrt(2)])
    P = np.array([2.0, 3.0])
    g = bf.sinr(H, P, W, 0.5)
    # beam 0 = e1: signal 2, no interference, noise 0.5 -> 4; beam 1 = (e1+e2)/sqrt2: 1.5 / (1 + 0.5)
    np.testing.assert_allclose(g, [4.0, 1.0])


@pytest.mark.parametrize("seed", range(5))
def test_mmse_is_generalised_eigen_optimum(seed):
    rng = np.random.default_rng(seed)
    H, P, noise = random_instance(rng, M=8, K=4)
    W = bf.mmse(H, P, noise)
    np.testing.assert_allclose(np.linalg.norm(W, axis=0), 1.0)
    got = bf.sinr(H, P, W, noise)
    for k in range(4):
        A = P[k] * np.outer(H[:, k], H[:, k].conj())
        B = sum(P[j] * np.outer(H[:, j], H[:, j].conj()) for j in range(4) if j != k) + noise * np.eye(8)
        best = scipy.linalg.eigh(A, B, eigvals_only=True)[-1]  # max generalised Rayleigh quotient
        assert got[k] == pytest.approx(best, rel=1e-8)
    np.testing.assert_allclose(bf.mmse_sinr(H, P, noise), got, rtol=1e-8)
    # any other beam does no better
    other = bf.sinr(H, P, H / np.linalg.norm(H, axis=0), noise)
    assert np.all(other <= got * (1 + 1e-12))


def test_mmse_sinr_over_the_transmitting_gns_is_the_m_by_m_formula_copy_by_copy():
    """The n x n solve over the transmitting GNs against a_k = P_k h_k^H R^{-1} h_k with the
    M x M covariance (rtol 1e-9, channels from -30 to +40 dB); silent GNs get 0; a stack of
    copies with different numbers of transmitters gives each copy's numbers bit for bit."""
    rng = np.random.default_rng(4)
    S, M, K, noise = 7, 12, 6, 1.6e-12
    H = 1e-6 * (rng.standard_normal((S, M, K)) + 1j * rng.standard_normal((S, M, K))) / np.sqrt(2)
    H *= 10.0 ** rng.uniform(-1.0, 2.5, (S, 1, K))
    P = rng.uniform(0.01, 0.1, (S, K)) * (rng.random((S, K)) < np.linspace(0.0, 1.0, S)[:, None])
    P[-1] = 0.1                                                  # every GN transmits
    got = bf.mmse_sinr(H, P, noise)
    for s in range(S):
        R = (H[s] * P[s]) @ H[s].conj().T + noise * np.eye(M)
        a = P[s] * np.einsum("mk,mk->k", H[s].conj(), np.linalg.solve(R, H[s])).real
        np.testing.assert_allclose(got[s], np.where(P[s] > 0, a / (1 - a), 0.0), rtol=1e-9, atol=0)
        assert np.array_equal(bf.mmse_sinr(H[s:s + 1], P[s:s + 1], noise)[0], got[s])
        assert np.array_equal(bf.mmse_sinr(H[s], P[s], noise), got[s])
    assert len({int(n) for n in (P > 0).sum(axis=1)}) >= 4


@pytest.mark.parametrize("table", [False, True])
def test_codebook_rules_from_the_power_table_are_eq_5(table):
    """The codebook rules read |w^H h|^2 from the codebook's power table (given by the caller
    or computed): the SINR of eq. (5) with the picked beams formed explicitly, to rounding."""
    rng = np.random.default_rng(5)
    S, M, K, noise = 3, 8, 5, 1.6e-12
    H = 1e-6 * (rng.standard_normal((S, M, K)) + 1j * rng.standard_normal((S, M, K)))
    P = rng.uniform(0.0, 0.1, (S, K)) * (rng.random((S, K)) < 0.7)
    W = bf.codebook(M, 12)
    chosen = rng.integers(0, 12, (S, K))
    sin_aoa = rng.uniform(-1.0, 1.0, (S, K))
    for name, fixed_beams, beams in [("codebook", "geometric", chosen),
                                     ("fixed", "codebook_geometric", bf.nearest_beam(sin_aoa, 12))]:
        slot = bf.Slot(H, P, noise, sin_aoa, sin_aoa, chosen, W, fixed_beams,
                       beam_power=bf.beam_power(H, W) if table else None)
        want = bf.sinr(H, P, np.moveaxis(W[:, beams], 0, -2), noise)
        np.testing.assert_allclose(bf.get_beamformer(name).sinr(slot), want, rtol=1e-12, atol=0)


def test_codebook_and_fixed_beams():
    C = bf.codebook(8)
    assert C.shape == (8, 8)
    np.testing.assert_allclose(C.conj().T @ C, np.eye(8), atol=1e-12)  # DFT beams orthonormal
    assert bf.codebook(8, 16).shape == (8, 16)
    s = np.array([0.3, -0.5])
    F = bf.fixed(s, 8)
    np.testing.assert_allclose(np.linalg.norm(F, axis=0), 1.0)
    # a beam steered at a LoS GN collects the full array gain M
    h = bf.steering(s, 8)
    assert np.abs(F[:, 0].conj() @ h[:, 0]) ** 2 == pytest.approx(8.0)


@pytest.mark.parametrize("case", ["nan_H", "inf_P", "neg_P", "shape", "noise", "1d"])
def test_beamformer_inputs_rejected(case):
    rng = np.random.default_rng(0)
    H, P, noise = random_instance(rng)
    if case == "nan_H":
        H[0, 0] = np.nan
    elif case == "inf_P":
        P[1] = np.inf
    elif case == "neg_P":
        P[0] = -1.0
    elif case == "shape":
        P = P[:2]
    elif case == "noise":
        noise = 0.0
    elif case == "1d":
        H = H[:, 0]
    name = {"nan_H": "H", "inf_P": "powers", "neg_P": "powers", "shape": "powers",
            "noise": "noise_power", "1d": "H"}[case]
    for fn in (lambda: bf.mmse(H, P, noise), lambda: bf.sinr(H, P, np.ones_like(H), noise)):
        with pytest.raises(ValueError, match=name):
            fn()
    with pytest.raises(ValueError, match="W"):
        bf.sinr(*random_instance(rng)[:2], np.full((8, 3), np.nan), 1.0)


def test_to_dict_writes_every_field_at_every_value_and_config_from_dict_needs_them_all():
    """Run records, MLflow params and run keys hold the whole configuration: every Scenario and
    AgentConfig field at any value (slot_timing and fixed_beams at move_then_transmit /
    geometric and the variant fields at their defaults too), and config_from_dict rebuilds it.
    A record that lacks a field without a neutral value (uavdc.config.NEUTRAL_VALUES) is
    refused by name, not completed with today's default."""
    import dataclasses

    from uavdc.training import config_from_dict
    names_s = {f.name for f in dataclasses.fields(Scenario)}
    names_a = {f.name for f in dataclasses.fields(AgentConfig)}
    agent = AgentConfig()
    assert set(agent.to_dict()) == names_a and agent.to_dict()["beam_head"] == "per_branch"
    for sc in (Scenario(), Scenario(slot_timing="move_then_transmit", fixed_beams="geometric"),
               Scenario(fixed_beams="codebook_geometric")):
        assert set(sc.to_dict()) == names_s
        assert config_from_dict(sc.to_dict(), agent.to_dict()) == (sc, agent)
    older = Scenario(slot_timing="move_then_transmit").to_dict()
    del older["slot_timing"]
    with pytest.raises(ValueError, match=r"missing config field.*scenario\.slot_timing"):
        config_from_dict(older, agent.to_dict())
    with pytest.raises(ValueError, match=r"missing config field.*agent\.lr"):
        config_from_dict(Scenario().to_dict(), {k: v for k, v in agent.to_dict().items() if k != "lr"})


def test_nearest_and_strongest_beam_hand_cases():
    # 4 beams point at sin = -0.75, -0.25, 0.25, 0.75
    assert list(bf.nearest_beam(np.array([-1.0, -0.3, 0.0, 0.26, 0.9]), 4)) == [0, 1, 1, 2, 3]
    M = 8
    W = bf.codebook(M, 4)
    # a single-path channel along beam 2's direction is received best by beam 2, with all of
    # its energy: |w^H h|^2 = ||h||^2 = M |a|^2 for h = a * steering
    h = 0.5 * bf.steering(np.array([0.25]), M)                               # [M, 1]
    best, power = bf.strongest_beam(h, W)
    assert list(best) == [2] and power[0] == pytest.approx(M * 0.25)
    # the strongest beam of a two-GN channel is chosen per column
    H = np.concatenate([h, 2.0 * bf.steering(np.array([-0.75]), M)], axis=1)
    assert list(bf.strongest_beam(H, W)[0]) == [2, 0]


FIGURE_ANTENNAS = (10, 20, 30, 40, 50)  # fig_antenna's grid (sweeps/figures.py)


@pytest.mark.parametrize("M", FIGURE_ANTENNAS)
@pytest.mark.parametrize("codebook_size", [0, 8, 64])
def test_codebook_size_works_at_every_figure_antenna_count(M, codebook_size):
    """|W| = codebook_size (0: M) beams at each M of the antenna figure: the action space, the
    beams the env applies, the diagnostic's ranges and the compact features follow it."""
    from uavdc.env import DataCollectionEnv

    sc = Scenario(num_antennas=M, num_gns=5, num_slots=4, mission_time=40.0, area=300.0,
                  coverage_radius=400.0, codebook_size=codebook_size)
    size = codebook_size or M
    assert sc.num_codebook_beams == size
    W = bf.codebook(M, size)
    assert W.shape == (M, size) and np.allclose(np.linalg.norm(W, axis=0), 1.0)
    env = DataCollectionEnv(sc, "codebook", "compact")
    K = sc.num_gns
    assert list(env.action_space.nvec[2 + K:]) == [size] * K
    obs, info = env.reset(seed=0)
    layout = env.observation_layout
    sin_col = layout.gn_index[:, layout.gn_names.index("best_beam_sin")]
    rng = np.random.default_rng(M)
    for _ in range(sc.num_slots):
        action = rng.integers(0, env.action_space.nvec)
        action[2:2 + K] = sc.power_levels - 1
        directions = bf.codebook_directions(size)
        assert np.all(np.isin(np.round(obs[sin_col], 5), np.round(directions.astype(np.float32), 5)))
        obs, _, _, _, info = env.step(action)
        sent = info["beam_chosen"] >= 0
        assert sent.any()
        for key in ("beam_chosen", "beam_best", "beam_geometric"):
            assert np.all((info[key][sent] >= 0) & (info[key][sent] < size))
        assert np.array_equal(info["beam_chosen"][sent], action[2 + K:][sent])


def test_fixed_beams_codebook_geometric_is_the_dft_beam_nearest_the_observed_direction():
    """FBS's non-oracle reading: each transmitting GN's beam is the DFT beam nearest its
    geometric direction from the observed position (q[n-1] under move_then_transmit, before
    the move; q[n] under transmit_then_move); ``geometric`` keeps the exact direction."""
    from uavdc.env import DataCollectionEnv
    from uavdc.policies import RandomPolicy

    for timing in ("move_then_transmit", "transmit_then_move"):
        sc = Scenario(num_gns=5, num_antennas=16, num_slots=6, mission_time=60.0, area=300.0,
                      coverage_radius=400.0, slot_timing=timing, fixed_beams="codebook_geometric")
        env = DataCollectionEnv(sc, "fixed", "full", layout_seed=1)
        policy = RandomPolicy(env, seed=0)
        obs, info = env.reset(seed=2)
        for _ in range(sc.num_slots):
            observed_q = info["position"]
            action = policy(obs, info)
            action[2:2 + sc.num_gns] = sc.power_levels - 1
            H_before = env.observed_channel
            obs, _, _, _, info = env.step(action)
            H = H_before if timing == "transmit_then_move" else env.observed_channel
            tx = np.flatnonzero(info["scheduled"])
            sin_obs = env.channel.links(observed_q, env.gn_positions).sin_aoa[tx]
            W = bf.codebook(16, 16)[:, bf.nearest_beam(sin_obs, 16)]
            gamma = bf.sinr(H[:, tx], info["powers"][tx], W, sc.noise_power)
            assert np.allclose(info["data"][tx], sc.tau * sc.bandwidth * np.log2(1 + gamma), rtol=1e-12)
            sin_tx = env.channel.links(info["transmit_position"], env.gn_positions).sin_aoa[tx]
            exact = bf.sinr(H[:, tx], info["powers"][tx], bf.fixed(sin_tx, 16), sc.noise_power)
            if timing == "move_then_transmit" and tx.size:  # the oracle would differ
                assert not np.allclose(gamma, exact)


# -- metrics ----------------------------------------------------------------------------------
def test_metrics_hand_cases():
    assert metrics.jain_index(np.full(7, 3.0)) == pytest.approx(1.0)
    assert metrics.jain_index(np.array([1.0, 0.0, 0.0, 0.0])) == pytest.approx(0.25)
    assert metrics.jain_index(np.zeros(3)) == 0.0
    data = np.array([[1.0, 2.0], [3.0, 0.0]])
    powers = np.array([[0.1, 0.1], [0.2, 0.0]])
    assert metrics.sdc(data) == 6.0
    assert metrics.energy_efficiency(data, powers, tau=10.0) == pytest.approx(6.0 / 4.0)
    assert metrics.fairness_fraction(np.array([4.0, 2.0]), 3.0) == 0.5
    with pytest.raises(ValueError, match="per_gn"):
        metrics.jain_index(np.array([1.0, -1.0]))

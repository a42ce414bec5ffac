"""Slot timing (``Scenario.slot_timing``): what a slot does first, and that both readings keep
the movement constraints, eq. (13) and N transmissions."""

import numpy as np
import pytest

from uavdc import beamforming as bf
from uavdc.config import SLOT_TIMINGS, Scenario
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import evaluate
from uavdc.policies import GreedyPolicy, RandomPolicy

SMALL = Scenario(num_gns=4, num_antennas=6, num_slots=8, mission_time=80.0)
LITERAL = "transmit_then_move"
OLD = "move_then_transmit"

# Numbers of the code before slot_timing existed (commit 39454cc), from
#   evaluate(policy, DataCollectionEnv(GOLDEN_SCENARIO, beamformer, observation, layout_seed=3),
#            episodes=2, seed=11)
# with RandomPolicy(env, seed=5) or GreedyPolicy(env): per episode (SDC [bit], return).
GOLDEN_SCENARIO = Scenario(num_gns=6, num_antennas=8, num_slots=12, mission_time=120.0, area=600.0,
                           slot_timing=OLD)
GOLDEN = {
    ("mmse", "summary", "random"): ([43258203893.78882, 38310623161.51601], [107.2032057098177, 101.99552652254938]),
    ("mmse", "summary", "greedy"): ([71060037816.89832, 68834662338.6003], [278.39181718661365, 295.9786832840302]),
    ("mmse", "full", "greedy"): ([63969244338.81513, 67965356127.59221], [263.5690546628741, 275.4285574562044]),
    ("codebook", "summary", "greedy"): ([42179070827.292534, 47424397543.061386],
                                        [199.32611957587, 211.43076369107564]),
    ("codebook", "full", "random"): ([11766810221.8296, 4166941673.721278], [61.31392092891274, -14.96130803659128]),
    ("fixed", "summary", "random"): ([30034338848.201565, 29895511768.124214], [71.2752860792549, 74.13058452265469]),
    ("fixed", "full", "greedy"): ([41063815401.545685, 47336670764.684906], [178.64996562980215, 213.18378739422369]),
}


@pytest.mark.parametrize("key", sorted(GOLDEN))
def test_move_then_transmit_reproduces_the_numbers_from_before(key):
    beamformer, observation, policy_name = key
    env = DataCollectionEnv(GOLDEN_SCENARIO, beamformer, observation, layout_seed=3)
    policy = RandomPolicy(env, seed=5) if policy_name == "random" else GreedyPolicy(env)
    results = evaluate(policy, env, episodes=2, seed=11)
    sdc, ret = GOLDEN[key]
    assert [r.sdc for r in results] == pytest.approx(sdc, rel=1e-12)
    assert [r.reward for r in results] == pytest.approx(ret, rel=1e-12)


def test_unknown_slot_timing_lists_the_valid_ones():
    with pytest.raises(ValueError, match="slot_timing='literal'") as err:
        SMALL.replace(slot_timing="literal")
    assert all(t in str(err.value) for t in SLOT_TIMINGS)


@pytest.mark.parametrize("timing", SLOT_TIMINGS)
def test_every_trajectory_keeps_speed_and_acceleration_bounds(timing):
    """Constraints (1) and (2) on every realised trajectory under random actions: N moves per
    episode in both timings, speed in [V_min, V_max], ||v[n] - v[n-1]|| / tau <= a_max from the
    second move on, inside the area."""
    sc = Scenario(num_gns=5, num_antennas=4, slot_timing=timing)
    env = DataCollectionEnv(sc, "fixed", layout_seed=1)
    for r in evaluate(RandomPolicy(env, seed=2), env, episodes=15, seed=3):
        q = r.trajectory
        assert q.shape == (sc.num_slots + 1, 2) and np.array_equal(q[0], [sc.start_x, sc.start_y])
        v = np.diff(q, axis=0) / sc.tau                                          # [N, 2] m/s
        speed = np.linalg.norm(v, axis=1)
        assert np.all(speed >= sc.v_min - 1e-6) and np.all(speed <= sc.v_max + 1e-6)
        accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / sc.tau
        assert np.all(accel <= sc.a_max + 1e-6)
        assert np.all((q >= 0) & (q <= sc.area))


@pytest.mark.parametrize("timing", SLOT_TIMINGS)
def test_reward_is_eq_15_by_hand(timing):
    sc = SMALL.replace(slot_timing=timing, coverage_bonus=2.5, out_penalty=7.0)
    env = DataCollectionEnv(sc, "mmse")
    policy = RandomPolicy(env, seed=4)
    obs, info = env.reset(seed=1)
    delivered, ever = 0.0, np.zeros(sc.num_gns, dtype=bool)
    outs = 0
    for n in range(sc.num_slots):
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        delivered += info["data"].sum()
        d = np.linalg.norm(env.gn_positions - info["transmit_position"], axis=1)
        covered = np.sqrt(d ** 2 + sc.altitude ** 2) <= sc.coverage_radius
        assert np.array_equal(info["scheduled"], covered)
        ever |= covered
        outs += info["out_of_area"]
        expect = delivered / sc.reference_volume + 2.5 * ever.sum() - 7.0 * info["out_of_area"]
        assert reward == pytest.approx(expect, rel=1e-12)
        assert terminated == (n == sc.num_slots - 1) and not truncated
    assert outs > 0  # random flight from the corner hits the border: P_out was exercised


def hand_rates(sc, H, powers):
    """eqs. (5)-(7) with MMSE beams, written out: D_k = tau B log2(1 + SINR_k) [bit]."""
    R = (H * powers) @ H.conj().T + sc.noise_power * np.eye(H.shape[0])
    out = []
    for k in range(H.shape[1]):
        R_minus = R - powers[k] * np.outer(H[:, k], H[:, k].conj())
        sinr = powers[k] * np.real(H[:, k].conj() @ np.linalg.solve(R_minus, H[:, k]))
        out.append(sc.tau * sc.bandwidth * np.log2(1 + sinr))
    return np.array(out)


@pytest.mark.parametrize("observation", ["summary", "full", "compact"])
def test_literal_timing_transmits_on_the_observed_channel(observation):
    """transmit_then_move: the SINR of slot n uses exactly the channel the observation before
    it holds, at the position it shows; under move_then_transmit it does not."""
    sc = SMALL.replace(slot_timing=LITERAL, num_gns=6, area=400.0, coverage_radius=250.0)
    env = DataCollectionEnv(sc, "mmse", observation, layout_seed=0)
    policy = GreedyPolicy(env)
    obs, info = env.reset(seed=5)
    policy.reset(info)
    transmissions = 0
    layout = env.observation_layout
    covered_feature = layout.gn_index[:, layout.gn_names.index("covered")]     # [K]
    for _ in range(sc.num_slots):
        H, q, covered = env.observed_channel, info["position"], obs[covered_feature] == 1
        action = policy(obs, info)
        obs, _, _, _, info = env.step(action)
        assert np.array_equal(info["transmit_position"], q)
        assert np.array_equal(info["scheduled"], covered)
        tx = np.flatnonzero(covered)  # greedy: full power everywhere
        assert np.allclose(info["data"][tx], hand_rates(sc, H[:, tx], info["powers"][tx]), rtol=1e-9)
        transmissions += tx.size
    assert transmissions > sc.num_slots  # several GNs at once: interference was exercised

    # the old timing transmits on fresh fading at the new position: the observed draw is stale
    env = DataCollectionEnv(sc.replace(slot_timing="move_then_transmit"), "mmse", "full", layout_seed=0)
    obs, info = env.reset(seed=5)
    H = env.observed_channel
    obs, _, _, _, info = env.step(policy(obs, info))
    tx = np.flatnonzero(info["scheduled"])
    assert tx.size and not np.allclose(info["data"][tx], hand_rates(sc, H[:, tx], info["powers"][tx]))


def test_first_and_last_slot():
    """Literal timing: slot 1 transmits at the start with the coverage reset reported, slot N
    transmits at q[N] and then flies the N-th move; N transmissions, none doubled. The old
    timing's slot 1 transmits after the first move."""
    sc = SMALL.replace(slot_timing=LITERAL)
    start = np.array([sc.start_x, sc.start_y])
    env = DataCollectionEnv(sc, "mmse")
    policy = RandomPolicy(env, seed=0)
    positions, tx_positions = [], []
    obs, info = env.reset(seed=3)
    terminated = False
    while not terminated:
        obs, _, terminated, _, info = env.step(policy(obs, info))
        positions.append(info["position"])
        tx_positions.append(info["transmit_position"])
    (result,) = evaluate(RandomPolicy(env, seed=0), env, 1, seed=3)
    assert len(tx_positions) == sc.num_slots
    assert np.array_equal(tx_positions[0], start)
    # transmission n happens where move n-1 ended: q[1] = start, q[n] = position after step n-1
    assert np.array_equal(np.array(tx_positions[1:]), np.array(positions[:-1]))
    assert not np.array_equal(positions[-1], tx_positions[-1])  # the N-th move is flown
    assert np.array_equal(result.trajectory[-1], positions[-1])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(policy(None, {}))

    env = DataCollectionEnv(SMALL.replace(slot_timing=OLD), "mmse")
    _, info = env.reset(seed=3)
    _, _, _, _, info = env.step(RandomPolicy(env, seed=0)(None, info))
    assert np.array_equal(info["transmit_position"], info["position"])
    assert not np.array_equal(info["transmit_position"], start)


def test_literal_timing_draws_the_same_fading_in_every_observation_mode():
    """Under transmit_then_move the whole channel is drawn every slot whatever the observation
    shows, so the modes see the same fading for the same seed (common random numbers)."""
    sc = SMALL.replace(slot_timing=LITERAL)

    def sdcs(observation):
        env = DataCollectionEnv(sc, "mmse", observation, layout_seed=2)
        return [r.sdc for r in evaluate(RandomPolicy(env, seed=1), env, episodes=3, seed=9)]
    assert sdcs("summary") == sdcs("full") == sdcs("compact")
    assert sum(sdcs("summary")) > 0


def test_literal_codebook_uses_the_agents_beams_on_the_observed_channel():
    """ALO under the literal timing: the beams of action a serve slot n's transmission on H[n]."""
    sc = SMALL.replace(slot_timing=LITERAL, coverage_radius=400.0)
    env = DataCollectionEnv(sc, "codebook", "compact", layout_seed=1)
    obs, info = env.reset(seed=0)
    W_all = bf.codebook(sc.num_antennas, sc.num_codebook_beams)
    rng = np.random.default_rng(0)
    layout = env.observation_layout
    covered_feature = layout.gn_index[:, layout.gn_names.index("covered")]     # [K]
    for _ in range(sc.num_slots):
        H, covered = env.observed_channel, obs[covered_feature] == 1
        action = rng.integers(0, env.action_space.nvec)
        action[2:2 + sc.num_gns] = sc.power_levels - 1
        obs, _, _, _, info = env.step(action)
        tx = np.flatnonzero(covered)
        beams = action[2 + sc.num_gns:][tx]
        gamma = bf.sinr(H[:, tx], info["powers"][tx], W_all[:, beams], sc.noise_power)
        assert np.allclose(info["data"][tx], sc.tau * sc.bandwidth * np.log2(1 + gamma), rtol=1e-12)
        assert np.array_equal(info["beam_chosen"][tx], beams)

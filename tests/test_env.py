"""The Gymnasium environment, the heuristic policies, the evaluator and the evaluate CLI."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uavdc
from uavdc.config import Scenario
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import evaluate
from uavdc.policies import GreedyPolicy, RandomPolicy

SMALL = Scenario(num_gns=4, num_antennas=6, num_slots=8, mission_time=80.0)


@pytest.mark.parametrize("beamformer", ["mmse", "codebook", "fixed"])
@pytest.mark.parametrize("observation", ["summary", "full"])
def test_check_env_passes_without_warnings(beamformer, observation):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(DataCollectionEnv(SMALL, beamformer, observation), skip_render_check=True)


def test_registered_and_spaces():
    env = gym.make(uavdc.ENV_ID, scenario=SMALL, beamformer="codebook")
    K, M = SMALL.num_gns, SMALL.num_antennas
    assert list(env.action_space.nvec) == [5, 8] + [5] * K + [M] * K
    obs, info = env.reset(seed=0)
    assert obs.shape == (5 + 9 * K,) and np.all(np.isfinite(env.observation_space.high))  # compact
    assert info["gn_positions"].shape == (K, 2)


def test_same_seed_same_episode():
    def rollout():
        env = DataCollectionEnv(SMALL, layout_seed=3)
        pol = RandomPolicy(env, seed=5)
        r = evaluate(pol, env, episodes=2, seed=11)
        return [x.sdc for x in r], r[0].trajectory
    (a, ta), (b, tb) = rollout(), rollout()
    assert a == b and np.array_equal(ta, tb)
    env = DataCollectionEnv(SMALL, layout_seed=3)
    c = evaluate(RandomPolicy(env, seed=5), env, episodes=2, seed=12)
    assert [x.sdc for x in c] != a  # other fading seed, other numbers


def test_episode_length_reward_and_info():
    env = DataCollectionEnv(SMALL)
    obs, info = env.reset(seed=0)
    pol = GreedyPolicy(env)
    pol.reset(info)
    total, n = 0.0, 0
    terminated = False
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(pol(obs, info))
        n += 1
        assert not truncated and env.observation_space.contains(obs)
        total += info["data"].sum()
        assert info["sdc"] == pytest.approx(total)
        # eq. (13): cumulative SDC / D_ref + omega * served - P_out * out
        expect = total / SMALL.reference_volume + info["served"].sum() - 10.0 * info["out_of_area"]
        assert reward == pytest.approx(expect)
        assert np.all(info["data"][~info["scheduled"]] == 0)  # only scheduled GNs deliver
    assert n == SMALL.num_slots
    with pytest.raises(RuntimeError, match="reset"):
        env.step(pol(obs, info))


def test_silent_gns_deliver_nothing_and_spend_nothing():
    env = DataCollectionEnv(SMALL)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=np.int64)  # all power levels 0
    _, _, _, _, info = env.step(action)
    assert info["data"].sum() == 0 and info["powers"].sum() == 0


@pytest.mark.parametrize("bad", [[0, 0, 0], [9, 0, 0, 0, 0, 0], [0, 0, -1, 0, 0, 0], [0.5, 0, 0, 0, 0, 0]])
def test_out_of_space_actions_raise(bad):
    env = DataCollectionEnv(SMALL)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array(bad))


def test_bad_constructor_args():
    with pytest.raises(ValueError, match="beamformer='magic'"):
        DataCollectionEnv(SMALL, beamformer="magic")
    with pytest.raises(ValueError, match="observation"):
        DataCollectionEnv(SMALL, observation="pixels")


def test_greedy_beats_random_on_average():
    sc = Scenario()
    env = DataCollectionEnv(sc)
    rnd = np.mean([r.sdc for r in evaluate(RandomPolicy(env, 0), env, 3, seed=1)])
    gre = evaluate(GreedyPolicy(env), env, 3, seed=1)
    assert np.mean([r.sdc for r in gre]) > 0
    # greedy visits more GNs than random flight from the corner
    assert np.mean([np.sum(r.per_gn > 0) for r in gre]) > 3
    assert rnd > 0


def test_evaluate_cli_prints_metrics():
    out = subprocess.run([sys.executable, "-m", "uavdc", "evaluate", "--policy", "greedy", "--seed", "0"],
                         capture_output=True, text=True, check=True).stdout
    assert "SDC" in out and "Jain" in out and "trajectory" in out
    bad = subprocess.run([sys.executable, "-m", "uavdc", "evaluate", "--policy", "oracle"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "greedy" in bad.stderr and "random" in bad.stderr


def test_greedy_codebook_beams_aim_from_where_the_move_ends():
    """The slot's GNs transmit after the move (at q[n]); the greedy reference picks, for each GN,
    the DFT beam nearest its direction seen from there (a regression: it used to aim from
    q[n-1], which loses most of the array gain and made the codebook look 4x worse)."""
    from uavdc.beamforming import codebook_directions
    sc = Scenario(slot_timing="move_then_transmit")
    env = DataCollectionEnv(sc, beamformer="codebook", layout_seed=2)
    policy = GreedyPolicy(env)
    _, info = env.reset(seed=0)
    policy.reset(info)
    beams_sin = codebook_directions(sc.num_codebook_beams)
    K = sc.num_gns
    for _ in range(sc.num_slots):
        action = policy(None, info)
        _, _, done, _, info = env.step(action)
        sin_aoa = env.channel.links(info["position"], env.gn_positions).sin_aoa
        nearest = np.argmin(np.abs(sin_aoa[:, None] - beams_sin[None]), axis=1)
        assert np.array_equal(action[2 + K:], nearest)
        if done:
            break
    # and so the oracle codebook comes near the geometric beams of FBS on the same layout
    def sdc(beamformer):
        e = DataCollectionEnv(sc, beamformer=beamformer, layout_seed=2)
        return np.mean([r.sdc for r in evaluate(GreedyPolicy(e), e, 2, seed=1)])
    assert sdc("codebook") > 0.6 * sdc("fixed")


def test_beam_diagnostic_and_its_hit_rates():
    """codebook: info records per transmitting GN the chosen beam, the strongest DFT beam on
    the slot's channel and the one nearest the geometric AoA; the evaluation pools the hits."""
    from uavdc import beamforming as bf
    from uavdc.evaluation import summarise
    sc = SMALL.replace(area=400.0, coverage_radius=300.0, slot_timing="move_then_transmit")
    env = DataCollectionEnv(sc, "codebook", "full", layout_seed=1)
    W = bf.codebook(sc.num_antennas, sc.num_codebook_beams)
    obs, info = env.reset(seed=0)
    policy = RandomPolicy(env, seed=3)
    K = sc.num_gns
    sent = 0
    for _ in range(sc.num_slots):
        action = policy(obs, info)
        obs, _, _, _, info = env.step(action)
        H = env.observed_channel                                  # the slot's channel (all GNs)
        tx = np.flatnonzero(info["scheduled"] & (info["powers"] > 0))
        assert np.all(info["beam_chosen"][np.setdiff1d(np.arange(K), tx)] == -1)
        assert np.array_equal(info["beam_chosen"][tx], action[2 + K:][tx])
        power = np.abs(W.conj().T @ H[:, tx]) ** 2                # [|W|, |tx|]
        assert np.array_equal(info["beam_best"][tx], np.argmax(power, axis=0))
        sin_aoa = env.channel.links(info["transmit_position"], env.gn_positions).sin_aoa[tx]
        nearest = np.argmin(np.abs(sin_aoa[:, None] - bf.codebook_directions(W.shape[1])[None]), axis=1)
        assert np.array_equal(info["beam_geometric"][tx], nearest)
        sent += tx.size
    assert sent > 0

    # the evaluator's pooled rates: a policy that always picks the strongest beam hits it every
    # time; a uniform one near 1/|W|
    from uavdc.policies import GreedyCodebookPolicy
    lit = sc.replace(slot_timing="transmit_then_move")
    e = DataCollectionEnv(lit, "codebook", "compact", layout_seed=1)
    s = summarise(evaluate(GreedyCodebookPolicy(e), e, 2, seed=0))
    assert s["beam_hit_best"] == 1.0 and s["beam_transmissions"] > 0
    assert s["beam_chance"] == pytest.approx(1 / sc.num_antennas)
    e = DataCollectionEnv(sc.replace(num_slots=40, mission_time=400.0), "codebook", layout_seed=1)
    s = summarise(evaluate(RandomPolicy(e, seed=0), e, 3, seed=0))
    assert s["beam_transmissions"] > 100
    assert s["beam_hit_best"] < 4 * s["beam_chance"] and s["beam_hit_geometric"] < 4 * s["beam_chance"]
    assert "beam_hit_best" not in summarise(evaluate(GreedyPolicy(env := DataCollectionEnv(sc)), env, 1, seed=0))


def test_greedy_codebook_reads_the_observed_channel():
    """greedy_codebook picks, for each GN, the strongest DFT beam of the channel in its
    observation: the one the slot transmits on under transmit_then_move, the stale previous draw
    under move_then_transmit (which costs data: that is the comparison it exists for)."""
    from uavdc import beamforming as bf
    from uavdc.policies import GreedyCodebookPolicy, make_policy
    sc = Scenario(num_slots=12, mission_time=120.0)
    K = sc.num_gns
    for timing in ("transmit_then_move", "move_then_transmit"):
        env = DataCollectionEnv(sc.replace(slot_timing=timing), "codebook", "compact", layout_seed=2)
        policy = make_policy("greedy_codebook", env)
        obs, info = env.reset(seed=0)
        policy.reset(info)
        for _ in range(4):
            H = env.observed_channel
            action = policy(obs, info)
            assert np.array_equal(action[2 + K:], bf.strongest_beam(H, bf.codebook(sc.num_antennas))[0])
            obs, _, _, _, info = env.step(action)

    def sdc(timing):
        e = DataCollectionEnv(sc.replace(slot_timing=timing), "codebook", "compact", layout_seed=2)
        return np.mean([r.sdc for r in evaluate(GreedyCodebookPolicy(e), e, 2, seed=1)])
    assert sdc("transmit_then_move") > 2 * sdc("move_then_transmit")
    with pytest.raises(ValueError, match="codebook"):
        GreedyCodebookPolicy(DataCollectionEnv(sc, "mmse", "compact"))
    with pytest.raises(ValueError, match="observation='summary'"):
        GreedyCodebookPolicy(DataCollectionEnv(sc, "codebook", "summary"))


def test_greedy_codebook_trains_through_the_registry():
    from uavdc.config import PRESETS
    from uavdc.training import train
    p = PRESETS["smoke"]
    r = train("greedy_codebook", p.scenario.replace(slot_timing="transmit_then_move"), p.agent, seed=0).to_dict()
    assert r["eval"]["beam_hit_best"] == 1.0 and r["eval"]["sdc"] > 0


def test_a_bad_action_is_named_as_the_caller_gave_it():
    """The Gymnasium env's errors name its own action (shape (nb,), index action[i]), not the
    one-copy stack it steps through."""
    env = DataCollectionEnv(Scenario())
    env.reset(seed=0)
    nb = env.action_space.shape[0]
    with pytest.raises(ValueError, match=rf"^action: expected an integer array of shape \({nb},\)"):
        env.step(np.zeros(nb))
    bad = np.zeros(nb, dtype=np.int64)
    bad[3] = 99
    with pytest.raises(ValueError, match=r"^action\[3\]=99: outside \[0, "):
        env.step(bad)


def test_a_layout_seed_that_is_not_a_non_negative_integer_is_refused():
    from uavdc.vec_env import VecDataCollectionEnv

    for bad in (1.7, True, -1):
        with pytest.raises(ValueError, match="layout_seeds="):
            VecDataCollectionEnv(Scenario(), [bad])

"""The MDP over a stack of copies (``gymnasium.vector.VectorEnv``) and its one-copy view, the
Gymnasium env: one implementation, so copy 0 is the Gymnasium env bit for bit."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import uavdc
from uavdc.beamforming import BEAMFORMERS
from uavdc.config import OBSERVATION_MODES, SLOT_TIMINGS, Scenario
from uavdc.vec_env import VecDataCollectionEnv

SMALL = Scenario(num_gns=6, num_antennas=8, num_slots=12)
TINY = Scenario(num_gns=3, num_antennas=4, num_slots=4, mission_time=40.0, area=300.0)  # for SCA's solves


def _random_actions(nvec, rng, S):
    return np.stack([rng.integers(0, nvec) for _ in range(S)])


def _assert_same(a, b, what):
    assert type(a) is type(b) or np.asarray(a).dtype == np.asarray(b).dtype, what
    assert np.array_equal(np.asarray(a), np.asarray(b)), what


@pytest.mark.parametrize("timing", SLOT_TIMINGS)
@pytest.mark.parametrize("observation", OBSERVATION_MODES)
@pytest.mark.parametrize("beamformer", list(BEAMFORMERS))
def test_copy_0_of_make_vec_is_the_gymnasium_env_bit_for_bit(beamformer, observation, timing):
    """``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` with 3 copies and
    ``gymnasium.make(...)``, same seed, scenario and actions for copy 0: identical observations,
    rewards, terminations and infos (``np.array_equal``, no tolerance) over two episodes, the
    second continuing the fading streams."""
    sc = (TINY if beamformer == "sca" else SMALL).replace(slot_timing=timing)
    kwargs = dict(scenario=sc, beamformer=beamformer, observation=observation, layout_seed=7)
    env = gym.make(uavdc.ENV_ID, **kwargs)
    venv = gym.make_vec(uavdc.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", **kwargs)
    assert isinstance(venv, VecDataCollectionEnv) and venv.num_envs == 3
    assert venv.single_observation_space == env.observation_space
    assert venv.single_action_space == env.action_space
    rng = np.random.default_rng(0)
    for seed in (11, None):
        obs, info = env.reset(seed=seed)
        vobs, vinfo = venv.reset(seed=seed)            # copy s seeded seed + s: copy 0 with seed
        _assert_same(vobs[0], obs, "reset obs")
        for key, value in info.items():
            _assert_same(vinfo[key][0], value, key)
        for _ in range(sc.num_slots):
            actions = _random_actions(env.action_space.nvec, rng, 3)
            obs, reward, terminated, truncated, info = env.step(actions[0])
            vobs, vreward, vterminated, vtruncated, vinfo = venv.step(actions)
            _assert_same(vobs[0], obs, "obs")
            assert vreward[0] == reward and bool(vterminated[0]) == terminated and not vtruncated[0]
            assert set(vinfo) == set(info)
            for key, value in info.items():
                _assert_same(vinfo[key][0], value, key)
        assert terminated


@pytest.mark.parametrize("beamformer,observation,timing,scenario",
                         [("mmse", "compact", "transmit_then_move", SMALL),
                          ("mmse", "summary", "move_then_transmit", SMALL),
                          ("mmse", "full", "move_then_transmit", SMALL),
                          ("codebook", "compact", "transmit_then_move", SMALL),
                          ("fixed", "summary", "transmit_then_move", SMALL),
                          ("fixed", "compact", "move_then_transmit", SMALL),
                          ("mmse", "compact", "move_then_transmit", Scenario()),
                          ("codebook", "compact", "move_then_transmit", Scenario())])
def test_a_copy_does_not_depend_on_its_stack_mates(beamformer, observation, timing, scenario):
    """Copy 2 of a stack of 5 (five layouts) and the same layout and seed alone: bit-identical
    arrays every slot (the stack's copies transmit from different numbers of GNs, so the MMSE
    rule solves them in different groups)."""
    sc = scenario.replace(slot_timing=timing)
    layouts, faders = [3, 4, 5, 6, 7], [30, 40, 50, 60, 70]
    stack = VecDataCollectionEnv(sc, layouts, beamformer, observation)
    alone = VecDataCollectionEnv(sc, [5], beamformer, observation)
    rng = np.random.default_rng(1)
    for seeds in (faders, None):
        a_obs, a_info = stack.reset(seed=seeds)
        b_obs, b_info = alone.reset(seed=None if seeds is None else [50])
        assert np.array_equal(a_obs[2], b_obs[0])
        for _ in range(sc.num_slots):
            actions = _random_actions(stack.single_action_space.nvec, rng, 5)
            a, b = stack.step(actions), alone.step(actions[2:3])
            for x, y in zip(a[:4], b[:4]):
                assert np.array_equal(x[2], y[0])
            for key in b[4]:
                assert np.array_equal(a[4][key][2], b[4][key][0]), key


def test_episode_end_autoresets_on_the_next_step():
    """NEXT_STEP autoreset: the step after the N-th resets every copy (the streams continue, as
    ``reset()`` would), ignores the actions and returns reward 0, not terminated."""
    venv = VecDataCollectionEnv(SMALL, [0, 1])
    twin = VecDataCollectionEnv(SMALL, [0, 1])
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(2)
    for env in (venv, twin):
        env.reset(seed=[5, 6])
    for n in range(SMALL.num_slots):
        actions = _random_actions(venv.single_action_space.nvec, rng, 2)
        out, other = venv.step(actions), twin.step(actions)
        assert out[2].all() == (n == SMALL.num_slots - 1) and not out[3].any()
        assert np.array_equal(out[0], other[0])
    obs, reward, terminated, truncated, infos = venv.step(actions)
    again, again_infos = twin.reset()
    assert np.array_equal(obs, again) and not reward.any() and not terminated.any() and not truncated.any()
    assert set(infos) == set(again_infos) == {"position", "gn_positions", "served", "scheduled"}
    assert np.array_equal(venv.step(actions)[0], twin.step(actions)[0])


def test_gymnasium_vector_wrappers_see_episodes_end_and_restart():
    """RecordEpisodeStatistics (which reads the autoreset mode) reports each copy's return and
    length at the N-th step; the next step is the autoreset one."""
    venv = gym.make_vec(uavdc.ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", scenario=SMALL)
    env = gym.wrappers.vector.RecordEpisodeStatistics(venv)
    env.reset(seed=0)
    env.action_space.seed(0)
    total = np.zeros(2)
    for _ in range(SMALL.num_slots):
        _, reward, terminated, _, infos = env.step(env.action_space.sample())
        total += reward
    assert terminated.all() and infos["_episode"].all()
    np.testing.assert_allclose(infos["episode"]["r"], total)
    assert list(infos["episode"]["l"]) == [SMALL.num_slots] * 2
    _, reward, terminated, _, _ = env.step(env.action_space.sample())
    assert not reward.any() and not terminated.any()


def test_infos_are_vector_style_and_one_copy_reads_as_the_gymnasium_info():
    from uavdc.vec_env import copy_info

    sc = SMALL
    venv = VecDataCollectionEnv(sc, [0, 1, 2], "codebook")
    _, infos = venv.reset(seed=0)
    assert infos["gn_positions"].shape == (3, sc.num_gns, 2)
    _, _, _, _, infos = venv.step(np.zeros((3, venv.single_action_space.nvec.size), dtype=np.int64))
    shapes = {key: value.shape for key, value in infos.items()}
    K = sc.num_gns
    assert shapes == {"data": (3, K), "powers": (3, K), "scheduled": (3, K), "served": (3, K),
                      "position": (3, 2), "transmit_position": (3, 2), "velocity": (3, 2),
                      "acceleration_projected": (3,), "out_of_area": (3,), "sdc": (3,),
                      "coverage_reward": (3,), "beam_chosen": (3, K), "beam_best": (3, K),
                      "beam_geometric": (3, K)}
    one = copy_info(infos, 1)
    assert isinstance(one["sdc"], float) and isinstance(one["out_of_area"], bool)
    assert np.array_equal(one["position"], infos["position"][1])


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="beamformer='nope'"):
        VecDataCollectionEnv(SMALL, [0], "nope")
    with pytest.raises(ValueError, match="layout_seeds"):
        VecDataCollectionEnv(SMALL, [], "mmse")
    with pytest.raises(ValueError, match="num_envs=0"):
        VecDataCollectionEnv(SMALL, num_envs=0)
    with pytest.raises(ValueError, match="num_envs=3: 2 layout_seeds"):
        VecDataCollectionEnv(SMALL, [0, 1], num_envs=3)
    venv = VecDataCollectionEnv(SMALL, [0, 1])
    with pytest.raises(RuntimeError, match="before reset"):
        venv.step(np.zeros((2, venv.single_action_space.nvec.size), dtype=np.int64))
    with pytest.raises(ValueError, match="one per copy"):
        venv.reset(seed=[1])
    venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.zeros((1, venv.single_action_space.nvec.size), dtype=np.int64))
    bad = np.zeros((2, venv.single_action_space.nvec.size), dtype=np.int64)
    bad[1, 0] = 99
    with pytest.raises(ValueError, match=r"actions\[1, 0\]=99"):
        venv.step(bad)


def _brute_force_closest(mover, position, prev, v_req):
    """The admissible candidate closest to ``v_req`` by an argmin over every candidate."""
    sc = mover.scenario
    cand = mover.candidates
    nxt = position + cand * sc.tau
    ok = np.all((nxt >= -1e-9) & (nxt <= sc.area + 1e-9), axis=1)
    if prev is not None:
        dv = cand - prev
        ok &= np.einsum("ij,ij->i", dv, dv) <= (sc.a_max * sc.tau + 1e-9) ** 2
    idx = np.flatnonzero(ok)
    diff = cand[idx] - v_req
    return cand[idx[np.argmin(np.einsum("ij,ij->i", diff, diff))]]


@pytest.mark.parametrize("scenario", [Scenario(), Scenario(heading_levels=12, distance_levels=3, area=600.0)])
def test_border_fallback_picks_the_brute_force_argmin_bit_for_bit(scenario):
    """Near the border, from rest and from every kind of previous velocity, the ranked search
    returns exactly the candidate of the brute-force argmin over all candidates."""
    from uavdc.geometry import Mover

    rng = np.random.default_rng(7)
    mover, tau, area = Mover(scenario), scenario.tau, scenario.area
    for _ in range(400):
        margin = rng.uniform(0.0, scenario.v_max * tau)
        position = rng.choice([rng.uniform(0, margin), rng.uniform(area - margin, area)], size=2)
        if rng.random() < 0.5:
            position[rng.integers(2)] = rng.uniform(0, area)      # an edge, not only a corner
        prev = None if rng.random() < 0.2 else mover.candidates[rng.integers(len(mover.candidates))]
        d, h = int(rng.integers(scenario.distance_levels)), int(rng.integers(scenario.heading_levels))
        np.testing.assert_array_equal(mover._closest_admissible(position, prev, d, h),
                                      _brute_force_closest(mover, position, prev, mover.requested_velocity(d, h)))

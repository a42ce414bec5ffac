"""The seed-stacked environment: the Gymnasium env's model for S seeds at once."""

import numpy as np
import pytest

from uavdc.config import Scenario
from uavdc.env import DataCollectionEnv
from uavdc.vec_env import VecDataCollectionEnv

SMALL = Scenario(num_gns=6, num_antennas=8, num_slots=12)


def _random_actions(nvec, rng, S):
    return np.stack([rng.integers(0, nvec) for _ in range(S)])


CASES = [("mmse", "compact", "transmit_then_move"), ("mmse", "summary", "move_then_transmit"),
         ("mmse", "full", "move_then_transmit"), ("codebook", "compact", "transmit_then_move"),
         ("fixed", "summary", "transmit_then_move"), ("fixed", "compact", "move_then_transmit")]


@pytest.mark.parametrize("beamformer,observation,timing", CASES)
def test_one_copy_matches_the_gymnasium_env(beamformer, observation, timing):
    """S = 1 with the same actions: the Gymnasium env's observations, rewards, data and powers
    to float rounding, over two episodes (the second continues the fading stream)."""
    sc = Scenario(**{**SMALL.__dict__, "slot_timing": timing})
    env = DataCollectionEnv(sc, beamformer, observation, layout_seed=7)
    venv = VecDataCollectionEnv(sc, [7], beamformer, observation)
    rng = np.random.default_rng(0)
    for seed in (11, None):
        obs, _ = env.reset(seed=seed)
        vobs = venv.reset(None if seed is None else [seed])
        np.testing.assert_allclose(vobs[0], obs, rtol=0, atol=1e-6)
        for _ in range(sc.num_slots):
            a = rng.integers(0, env.action_space.nvec)
            obs, reward, terminated, _, info = env.step(a)
            out = venv.step(a[None])
            np.testing.assert_allclose(out.data[0], info["data"], rtol=1e-9, atol=1e-3)
            np.testing.assert_allclose(out.powers[0], info["powers"], rtol=0, atol=0)
            np.testing.assert_allclose(out.reward[0], reward, rtol=1e-9)
            np.testing.assert_allclose(out.obs[0], obs, rtol=0, atol=1e-6)
            assert bool(out.out_of_area[0]) == info["out_of_area"]
            assert out.terminated == terminated


@pytest.mark.parametrize("beamformer,observation,timing", CASES)
def test_a_copy_does_not_depend_on_its_stack_mates(beamformer, observation, timing):
    """Copy 2 of a stack of 5 and the same seed alone: bit-identical arrays every slot."""
    sc = Scenario(**{**SMALL.__dict__, "slot_timing": timing})
    layouts, faders = [3, 4, 5, 6, 7], [30, 40, 50, 60, 70]
    stack = VecDataCollectionEnv(sc, layouts, beamformer, observation)
    alone = VecDataCollectionEnv(sc, [5], beamformer, observation)
    rng = np.random.default_rng(1)
    for seeds in (faders, None):
        a_obs = stack.reset(seeds)
        b_obs = alone.reset(None if seeds is None else [50])
        assert np.array_equal(a_obs[2], b_obs[0])
        for _ in range(sc.num_slots):
            actions = _random_actions(stack.action_space.nvec, rng, 5)
            a, b = stack.step(actions), alone.step(actions[2:3])
            for name in ("obs", "reward", "data", "powers", "out_of_area"):
                assert np.array_equal(getattr(a, name)[2], getattr(b, name)[0]), name


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="beamformer"):
        VecDataCollectionEnv(SMALL, [0], "nope")
    with pytest.raises(ValueError, match="layout_seeds"):
        VecDataCollectionEnv(SMALL, [], "mmse")
    venv = VecDataCollectionEnv(SMALL, [0, 1])
    with pytest.raises(ValueError, match="seeds=None"):
        venv.reset(None)
    with pytest.raises(ValueError, match="one per copy"):
        venv.reset([1])
    venv.reset([1, 2])
    with pytest.raises(ValueError, match="actions"):
        venv.step(np.zeros((1, venv.action_space.nvec.size), dtype=np.int64))


@pytest.mark.parametrize("scenario", [Scenario(), Scenario(heading_levels=12, distance_levels=3, area=600.0)])
def test_border_fallback_picks_the_brute_force_argmin_bit_for_bit(scenario):
    """Near the border, from rest and from every kind of previous velocity, the ranked search
    returns exactly the candidate of the brute-force argmin over all candidates
    (``Mover._closest_admissible``, the Gymnasium env's)."""
    rng = np.random.default_rng(7)
    venv = VecDataCollectionEnv(scenario, [0])
    venv.reset([0])
    mover, tau, area = venv.mover, scenario.tau, scenario.area
    for _ in range(400):
        margin = rng.uniform(0.0, scenario.v_max * tau)
        position = rng.choice([rng.uniform(0, margin), rng.uniform(area - margin, area)], size=2)
        if rng.random() < 0.5:
            position[rng.integers(2)] = rng.uniform(0, area)      # an edge, not only a corner
        prev = None if rng.random() < 0.2 else mover._candidates[rng.integers(len(mover._candidates))]
        action = np.array([rng.integers(scenario.distance_levels), rng.integers(scenario.heading_levels)])
        v_req = (mover.distances[action[0]] / tau) * mover.headings[action[1]]
        venv._position = position[None].copy()
        venv._has_velocity = prev is not None
        venv._velocity = (prev if prev is not None else np.zeros(2))[None].copy()
        np.testing.assert_array_equal(venv._closest_admissible(0, action),
                                      mover._closest_admissible(position, prev, v_req))

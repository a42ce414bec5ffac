"""The registered env as an outside agent sees it: ``gymnasium.make`` passes Gymnasium's own
checker, and stable-baselines3's PPO trains on it unchanged."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uavdc
from uavdc.config import Scenario

SMALL = Scenario(num_gns=4, num_antennas=6, num_slots=8, mission_time=80.0)


@pytest.mark.parametrize("beamformer", ["mmse", "codebook"])
def test_gymnasium_make_passes_check_env(beamformer):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(uavdc.ENV_ID, scenario=SMALL, beamformer=beamformer)
        check_env(env.unwrapped, skip_render_check=True)


def test_stable_baselines3_ppo_trains_on_the_registered_env():
    """A few hundred PPO steps through SB3's own vectorisation (DummyVecEnv over gymnasium.make),
    its policy then acting in the env; SB3's env checker finds nothing to warn about."""
    sb3 = pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(uavdc.ENV_ID, scenario=SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(env.unwrapped)
    model = sb3.PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(np.asarray(action, dtype=np.int64))
    env.step(action)

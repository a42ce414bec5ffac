"""Observation modes and their layout: which entries belong to which GN, what the channel
features hold, in both slot timings."""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from uavdc import beamforming as bf
from uavdc.config import OBSERVATION_MODES, SLOT_TIMINGS, Scenario
from uavdc.env import DataCollectionEnv
from uavdc.policies import RandomPolicy

SMALL = Scenario(num_gns=4, num_antennas=6, num_slots=8, mission_time=80.0)


def rollout_observations(env, steps=5, seed=0):
    """obs after reset and after ``steps`` random steps, with the env's observed channel."""
    policy = RandomPolicy(env, seed=seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, env.observed_channel, info)]
    for _ in range(steps):
        obs, _, _, _, info = env.step(policy(obs, info))
        out.append((obs, env.observed_channel, info))
    return out


@pytest.mark.parametrize("timing", SLOT_TIMINGS)
@pytest.mark.parametrize("mode", OBSERVATION_MODES)
def test_layout_covers_every_entry_once(mode, timing):
    env = DataCollectionEnv(SMALL.replace(slot_timing=timing), "codebook", mode)
    layout = env.observation_layout
    K = SMALL.num_gns
    assert layout.gn_index.shape == (K, len(layout.gn_names))
    assert layout.global_index.shape == (len(layout.global_names),)
    every = np.concatenate([layout.global_index, layout.gn_index.reshape(-1)])
    assert np.array_equal(np.sort(every), np.arange(env.observation_space.shape[0]))


@pytest.mark.parametrize("timing", SLOT_TIMINGS)
@pytest.mark.parametrize("mode", OBSERVATION_MODES)
def test_layout_points_at_each_gns_own_features(mode, timing):
    """obs[layout.gn_index[k]] are GN k's features: its position, its geometric angle and
    coverage from the UAV's position, and (full / compact) its column of the observed channel."""
    sc = SMALL.replace(slot_timing=timing)
    env = DataCollectionEnv(sc, "mmse", mode, layout_seed=4)
    layout = env.observation_layout
    names = list(layout.gn_names)
    M = sc.num_antennas
    for obs, H, info in rollout_observations(env):
        q = info["position"]
        links = env.channel.links(q, env.gn_positions)
        g = obs[layout.global_index]
        assert np.allclose(g[:2], q / sc.area, atol=1e-6)
        for k in range(sc.num_gns):
            f = obs[layout.gn_index[k]]
            assert np.allclose([f[names.index("position_x")], f[names.index("position_y")]],
                               env.gn_positions[k] / sc.area, atol=1e-6)
            assert f[names.index("sin_aoa")] == pytest.approx(links.sin_aoa[k], abs=1e-6)
            assert f[names.index("covered")] == float(links.distance[k] <= sc.coverage_radius)
            if mode == "full":
                z = H[:, k] * np.sqrt(sc.p_max / sc.noise_power)
                re = [f[names.index(f"channel_re_{m}")] for m in range(M)]
                im = [f[names.index(f"channel_im_{m}")] for m in range(M)]
                assert np.allclose(re, z.real / (1 + np.abs(z.real)), atol=1e-6)
                assert np.allclose(im, z.imag / (1 + np.abs(z.imag)), atol=1e-6)
            if mode == "compact":
                power = np.abs(bf.codebook(M, sc.num_codebook_beams).conj().T @ H[:, k]) ** 2
                best = int(np.argmax(power))
                sin_best = bf.codebook_directions(sc.num_codebook_beams)[best]
                assert f[names.index("best_beam_sin")] == pytest.approx(sin_best, abs=1e-6)
                share = power[best] / np.vdot(H[:, k], H[:, k]).real
                assert f[names.index("best_beam_share")] == pytest.approx(share, abs=1e-6)
                snr_db = 10 * np.log10(sc.p_max * np.vdot(H[:, k], H[:, k]).real / sc.noise_power)
                assert f[names.index("channel_gain")] == pytest.approx(
                    np.clip((snr_db + 30) / 80, 0, 1), abs=1e-6)


@pytest.mark.parametrize("timing", SLOT_TIMINGS)
def test_compact_passes_check_env(timing):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for beamformer in ("mmse", "codebook"):
            check_env(DataCollectionEnv(SMALL.replace(slot_timing=timing), beamformer, "compact"),
                      skip_render_check=True)


def test_summary_mode_holds_no_channel_under_the_old_timing():
    env = DataCollectionEnv(SMALL.replace(slot_timing="move_then_transmit"), "mmse", "summary")
    env.reset(seed=0)
    assert env.observed_channel is None
    env = DataCollectionEnv(SMALL.replace(slot_timing="transmit_then_move"), "mmse", "summary")
    env.reset(seed=0)
    assert env.observed_channel.shape == (SMALL.num_antennas, SMALL.num_gns)

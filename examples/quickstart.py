"""uavdc in a few lines: the Gymnasium environment, the greedy reference policy, one trained agent.

    python examples/quickstart.py

1. builds the data-collection MDP as a Gymnasium env (``uavdc/DataCollection-v0``) on the smoke
   preset's scenario (N = 10 slots, K = 20 GNs, M = 30 antennas, MMSE receive beams);
2. flies one episode with the greedy reference policy (nearest unserved GN, full power) and
   prints its sum data collection (SDC);
3. trains RLA (the paper's fusion DQN with the MMSE inner loop) on the smoke budget (3 episodes:
   seconds, far too few to learn anything) and prints its evaluation SDC on fresh fading.

Every number is in Gbit; the model and its units are in docs/model.md.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

import uavdc  # registers uavdc/DataCollection-v0
from uavdc.policies import GreedyPolicy
from uavdc.training import train

GBIT = 1e9


def greedy_episode(scenario: uavdc.Scenario, seed: int = 0) -> float:
    """One episode of the greedy policy in the Gymnasium env; its SDC [bit]."""
    env = gym.make(uavdc.ENV_ID, scenario=scenario, beamformer="mmse", layout_seed=seed)
    policy = GreedyPolicy(env, seed=seed)
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    sdc, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(policy(obs, info))
        sdc += float(np.sum(info["data"]))  # D_k[n] of every GN this slot [bit], eq. (7)
        done = terminated or truncated
    env.close()
    return sdc


def main() -> None:
    preset = uavdc.get_preset("smoke")
    sc = preset.scenario
    print(f"scenario: K = {sc.num_gns} GNs, M = {sc.num_antennas} antennas, N = {sc.num_slots} slots")
    print(f"greedy reference, one episode: SDC = {greedy_episode(sc) / GBIT:.1f} Gbit")

    result = train("rla", sc, preset.agent, seed=0)
    sdc = [episode.sdc for episode in result.evaluation]
    print(f"RLA after {preset.agent.episodes} training episodes: SDC = {np.mean(sdc) / GBIT:.1f} Gbit "
          f"(mean of {len(sdc)} evaluation episodes, {result.timing['train_seconds']:.1f} s of training)")


if __name__ == "__main__":
    main()

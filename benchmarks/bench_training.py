"""RLA training steps per second (environment step + act + store + one FDQN update), one core.

The loop is the trainer's (``uavdc.training.train``): default scenario, the paper's agent
configuration (trunk 256 x 256, batch 64, replay 100,000), one update per environment step,
one torch thread; measured after learning starts. Two baselines from the same run:

- the issue's target, 500 steps/s;
- the floor: a bare DQN step on the same environment and layer sizes (a plain 3-layer MLP to
  one flat Q head, ``torch.optim.Adam(fused=True)``, uniform replay in numpy; no noise, no
  dueling, no branching, no prioritised replay). It shows how close the FDQN step is to what
  the matrix products and the optimiser of a network this size cost by themselves (the FDQN
  network has twice the parameters: a mean and a noise scale per weight).

Blocks of the two alternate (the ratio is the median of the per-pair ratios), so a burst of
load on a shared machine hits both.

Also reported: the split of our step into act / environment / store + update, and the one-off
cost of the first ``torch.optim`` optimiser of a process (it imports ``torch._dynamo``;
measured in a fresh interpreter), which the agents no longer pay (``uavdc.agents.optim``).
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from threadpoolctl import threadpool_limits
from torch import nn

from uavdc.config import AgentConfig, Scenario
from uavdc.env import DataCollectionEnv

from ._common import measurement, paired_rates, pick

TARGET_STEPS_PER_S = 500.0
"""issue 3 / issue 6"""


def _env(scenario: Scenario, seed: int) -> tuple[DataCollectionEnv, np.ndarray]:
    env = DataCollectionEnv(scenario, "mmse", "summary", layout_seed=seed)
    obs, _ = env.reset(seed=seed)
    return env, obs


def rla_block(seed: int = 0, config: AgentConfig | None = None
              ) -> tuple[Callable[[int], float], np.ndarray]:
    """``block(n)``: n steps of the RLA training loop (after one episode without updates and
    a warm-up), returning steps per second; and the accumulated split [act, env, store +
    update] in seconds (zeroed after the warm-up)."""
    from uavdc.training import make_agent

    scenario, cfg = Scenario(), config or AgentConfig()
    env, obs = _env(scenario, seed)
    N = scenario.num_slots
    agent = make_agent("fdqn", env.observation_space.shape[0], env.action_space.nvec.tolist(), cfg,
                       total_steps=cfg.episodes * N, seed=seed, learning_starts=N)
    split = np.zeros(3)                                                 # act, env, store + update

    def block(n: int) -> float:
        nonlocal obs
        t_start = time.perf_counter()
        for _ in range(n):
            t0 = time.perf_counter()
            action = agent.act(obs)
            t1 = time.perf_counter()
            next_obs, reward, terminated, truncated, _ = env.step(action)
            t2 = time.perf_counter()
            agent.store(obs, action, reward, next_obs, terminated)
            agent.update()
            t3 = time.perf_counter()
            split[:] += (t1 - t0, t2 - t1, t3 - t2)
            obs = next_obs
            if terminated or truncated:
                obs, _ = env.reset()
        return n / (time.perf_counter() - t_start)

    block(max(N, cfg.batch_size) + 200)                                # updates start, warm-up
    split[:] = 0
    return block, split


def bare_dqn_block(seed: int = 0, hidden: tuple[int, int] = (256, 256), batch_size: int = 64,
                   lr: float = 5e-4) -> Callable[[int], float]:
    """``block(n)``: n steps of a bare MLP DQN on the same environment and sizes (the floor),
    returning steps per second."""
    scenario = Scenario()
    env, obs = _env(scenario, seed)
    nvec = env.action_space.nvec
    offsets = np.concatenate([[0], np.cumsum(nvec)[:-1]])
    n_in, n_out = env.observation_space.shape[0], int(nvec.sum()) + 1  # + 1: as many outputs as dueling
    gen = torch.Generator().manual_seed(seed)

    def mlp() -> nn.Module:
        net = nn.Sequential(nn.Linear(n_in, hidden[0]), nn.ReLU(), nn.Linear(*hidden), nn.ReLU(),
                            nn.Linear(hidden[1], n_out))
        with torch.no_grad():
            for p in net.parameters():
                p.uniform_(-0.05, 0.05, generator=gen)
        return net

    online, target = mlp(), mlp()
    target.requires_grad_(False)
    optimizer = torch.optim.Adam(online.parameters(), lr=lr, fused=True)
    capacity = 100_000
    store_obs = np.zeros((capacity, n_in), np.float32)
    store_next = np.zeros((capacity, n_in), np.float32)
    store_act = np.zeros(capacity, np.int64)
    store_rew = np.zeros(capacity, np.float32)
    rng = np.random.default_rng(seed)
    size = 0

    def block(n: int) -> float:
        nonlocal obs, size
        t_start = time.perf_counter()
        for _ in range(n):
            with torch.no_grad():
                q = online(torch.as_tensor(obs).view(1, -1))[0].numpy()   # [n_out]
            action = np.array([q[o:o + k].argmax() for o, k in zip(offsets, nvec)])
            next_obs, reward, terminated, truncated, _ = env.step(action)
            i = size % capacity
            store_obs[i], store_next[i], store_act[i], store_rew[i] = obs, next_obs, action[0], reward
            size += 1
            idx = rng.integers(0, min(size, capacity), batch_size)
            o, o2 = torch.from_numpy(store_obs[idx]), torch.from_numpy(store_next[idx])
            a, r = torch.from_numpy(store_act[idx]), torch.from_numpy(store_rew[idx])
            q_sa = online(o).gather(1, a.unsqueeze(1)).squeeze(1)
            with torch.no_grad():
                a2 = online(o2).argmax(1, keepdim=True)
                y = r + 0.9 * target(o2).gather(1, a2).squeeze(1)
            loss = F.smooth_l1_loss(q_sa, y)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            loss.item()
            obs = next_obs
            if terminated or truncated:
                obs, _ = env.reset()
        return n / (time.perf_counter() - t_start)

    block(batch_size + 200)                                            # warm-up
    return block


def first_optimizer_seconds() -> float:
    """Wall time of the first ``torch.optim.Adam(fused=True)`` of a fresh interpreter."""
    code = ("import time, torch; p = [torch.nn.Parameter(torch.zeros(3))]; t = time.perf_counter(); "
            "torch.optim.Adam(p, lr=1e-3, fused=True); print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def run(budget: str) -> dict[str, Any]:
    steps, repeats = pick(budget, (40, 1), (1000, 7), (3000, 9))
    torch.set_num_threads(1)
    with threadpool_limits(limits=1):
        ours, split = rla_block()
        ours_rate, floor_rate, ratio = paired_rates(ours, bare_dqn_block(), steps, repeats)
    act_ms, env_ms, update_ms = split / (steps * repeats) * 1e3
    return {"train_steps_per_s": measurement(
        ours_rate, "steps/s", baseline="bare MLP DQN step, same env and sizes (floor)",
        baseline_value=floor_rate, ratio=ratio,
        note=(f"RLA, default scenario, paper agent config, 1 torch thread; target "
              f"{TARGET_STEPS_PER_S:.0f}/s; split act {act_ms:.2f} / env {env_ms:.2f} / "
              f"store+update {update_ms:.2f} ms"),
        ratio_vs_target=ours_rate / TARGET_STEPS_PER_S, act_ms=act_ms, env_ms=env_ms,
        update_ms=update_ms, floor_step_ms=1e3 / floor_rate,
        torch_optim_first_construction_s=first_optimizer_seconds() if budget != "tiny" else None)}

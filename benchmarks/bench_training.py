"""One seed's training step per second (environment step + act + store + one FDQN update), one
core: the one-seed baseline of the ``train`` group.

What it measures: the loop of a stack of one, :class:`~uavdc.agents.StackedAgent` with one seed
as ``uavdc.training.make_agent`` builds it (``act``, ``env.step`` of the Gymnasium env,
``store``, ``update``), one update per environment step. Runs train S seeds at once
(``uavdc.training.train_stack``; ``train(seed)`` is a stack of one; docs/agents.md, "The
seed-stacked trainer"), whose cost per seed-step at S = 1, 5, 10 is the ``stacked`` group's
``stacked_train_cost`` (:mod:`benchmarks.bench_stacked`) and whose seconds per run are the
``runs`` group's (:mod:`benchmarks.bench_runs`). This group is what one network's step costs,
against the floor below. Set-up: the default scenario and the default agent configuration
(``AgentConfig()``, which is the paper preset's: trunk 64 x 64, batch 32, replay 100,000, the
``compact`` observation), one torch thread; measured after learning starts. Two baselines from
the same run:

- the issue's target, 500 steps/s;
- the floor: a bare DQN step on the same environment and layer sizes (a plain 3-layer MLP to
  one flat Q head, ``torch.optim.Adam(fused=True)``, uniform replay in numpy; no noise, no
  dueling, no branching, no prioritised replay). It shows how close the FDQN step is to what
  the matrix products and the optimiser of a network this size cost by themselves (the FDQN
  network has twice the parameters: a mean and a noise scale per weight).

Blocks of the two alternate (the ratio is the median of the per-pair ratios), so a burst of
load on a shared machine hits both.

More figures of the same one-seed loop, each against a baseline measured in the same run
with alternating blocks:

- ``train_steps_per_s_by_size``: RLA at trunk widths 256 x 256, 128 x 128, 64 x 64 and
  batch 64 and 32 (64 x 64 / batch 32 is the default, = ``train_steps_per_s``), each against
  the bare MLP DQN of the same widths and batch (ratio = ours / floor, so "within 1.3x of a
  bare MLP DQN of the same sizes" reads as ratio >= 1/1.3 = 0.77);
- ``train_steps_per_s_by_observation``: RLA with each observation mode (``summary``,
  ``compact``, ``full``: Re/Im of the channel, ~1,300 inputs at the defaults) against RLA with
  ``summary`` (ratio < 1: the mode costs more per step), and the bare DQN on that input;
- ``alo_train_steps_per_s``: ALO (K codebook branches of M = 30 beams) against RLA, the same
  loop, blocks alternating (ratio < 1: ALO's step costs more; ``alo_step_over_rla`` is the
  inverse).

Also reported: the split of the step into act / environment / store + update, and the one-off
cost of the first ``torch.optim`` optimiser of a process (it imports ``torch._dynamo``;
measured in a fresh interpreter), which every process that trains pays once.
"""


from __future__ import annotations

import statistics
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

from ._common import interleaved_rates, measurement, median_ratio, paired_rates, pick

TARGET_STEPS_PER_S = 500.0
"""issue 3 / issue 6"""


def _env(scenario: Scenario, seed: int, beamformer: str = "mmse", observation: str | None = None
         ) -> tuple[DataCollectionEnv, np.ndarray]:
    """The default scenario's env; ``observation`` None: the default agent's (``AgentConfig``)."""
    env = DataCollectionEnv(scenario, beamformer, observation or AgentConfig().observation, layout_seed=seed)
    obs, _ = env.reset(seed=seed)
    return env, obs


def learner_block(algorithm: str = "rla", seed: int = 0, config: AgentConfig | None = None, *,
                  observation: str | None = None, warmup: int = 200
                  ) -> tuple[Callable[[int], float], np.ndarray]:
    """``block(n)``: n steps of ``algorithm``'s one-seed training loop (``act``, ``env.step``,
    ``store``, ``update`` of a :class:`~uavdc.agents.StackedAgent` of one seed; after one
    episode without updates and a warm-up), returning steps per second; and the accumulated
    split [act, env, store + update] in seconds (zeroed after the warm-up). ``observation``
    None: the config's."""
    from uavdc.algorithms import get_algorithm
    from uavdc.training import make_agent

    algo = get_algorithm(algorithm)
    scenario, cfg = Scenario(), config or AgentConfig()
    env, obs = _env(scenario, seed, algo.beamformer, observation or cfg.observation)
    N = scenario.num_slots
    agent = make_agent(algo.learner, env.observation_space.shape[0], env.action_space.nvec.tolist(), cfg,
                       total_steps=cfg.episodes * N, seeds=[seed], learning_starts=N)
    split = np.zeros(3)                                                 # act, env, store + update

    def block(n: int) -> float:
        nonlocal obs
        t_start = time.perf_counter()
        for _ in range(n):
            t0 = time.perf_counter()
            action = agent.act(obs[None])                                # [1, nb]
            t1 = time.perf_counter()
            next_obs, reward, terminated, truncated, _ = env.step(action[0])
            t2 = time.perf_counter()
            agent.store(obs[None], action, [reward], next_obs[None], terminated)
            agent.update()
            t3 = time.perf_counter()
            split[:] += (t1 - t0, t2 - t1, t3 - t2)
            obs = next_obs
            if terminated or truncated:
                obs, _ = env.reset()
        return n / (time.perf_counter() - t_start)

    block(max(N, cfg.batch_size) + warmup)                             # updates start, warm-up
    split[:] = 0
    return block, split


def rla_block(seed: int = 0, config: AgentConfig | None = None
              ) -> tuple[Callable[[int], float], np.ndarray]:
    """:func:`learner_block` of RLA (the config's observation)."""
    return learner_block("rla", seed, config)


def bare_dqn_block(seed: int = 0, hidden: tuple[int, int] | None = None, batch_size: int | None = None,
                   lr: float = 5e-4, observation: str | None = None, warmup: int = 200) -> Callable[[int], float]:
    """``block(n)``: n steps of a bare MLP DQN on the same environment and sizes (the floor),
    returning steps per second; None: the default agent's widths, batch and observation."""
    hidden = hidden or AgentConfig().hidden
    batch_size = batch_size or AgentConfig().batch_size
    scenario = Scenario()
    env, obs = _env(scenario, seed, "mmse", observation)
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

    block(batch_size + warmup)                                         # warm-up
    return block


def first_optimizer_seconds() -> float:
    """Wall time of the first ``torch.optim.Adam(fused=True)`` of a fresh interpreter."""
    code = ("import time, torch; p = [torch.nn.Parameter(torch.zeros(3))]; t = time.perf_counter(); "
            "torch.optim.Adam(p, lr=1e-3, fused=True); print(time.perf_counter() - t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


SIZES = ((256, 256, 64), (128, 128, 64), (64, 64, 64), (256, 256, 32), (128, 128, 32), (64, 64, 32))
"""(hidden[0], hidden[1], batch) of ``train_steps_per_s_by_size``; the default's entry is
``train_steps_per_s`` itself"""


def _size_key(h0: int, h1: int, batch: int) -> str:
    return f"{h0}x{h1}/b{batch}"


def run(budget: str) -> dict[str, Any]:
    from uavdc.config import OBSERVATION_MODES

    steps, repeats = pick(budget, (40, 1), (1000, 7), (3000, 9))
    extra_steps, extra_repeats = pick(budget, (20, 1), (300, 5), (1000, 7))   # the extra tables
    w = pick(budget, 5, 200, 200)                                      # warm-up steps after learning starts
    torch.set_num_threads(1)
    out: dict[str, Any] = {}
    with threadpool_limits(limits=1):
        ours, split = rla_block()
        ours_rate, floor_rate, ratio = paired_rates(ours, bare_dqn_block(), steps, repeats)
        act_ms, env_ms, update_ms = split / (steps * repeats) * 1e3
        out["train_steps_per_s"] = measurement(
            ours_rate, "steps/s", baseline="bare MLP DQN step, same env and sizes (floor)",
            baseline_value=floor_rate, ratio=ratio,
            note=(f"RLA, a stack of one seed, default scenario and agent config, "
                  f"1 torch thread; target "
                  f"{TARGET_STEPS_PER_S:.0f}/s; split act {act_ms:.2f} / env {env_ms:.2f} / "
                  f"store+update {update_ms:.2f} ms"),
            ratio_vs_target=ours_rate / TARGET_STEPS_PER_S, act_ms=act_ms, env_ms=env_ms,
            update_ms=update_ms, floor_step_ms=1e3 / floor_rate,
            torch_optim_first_construction_s=first_optimizer_seconds() if budget != "tiny" else None)

        default = AgentConfig()
        by_size: dict[str, Any] = {}
        for h0, h1, batch in SIZES:
            if (h0, h1) == tuple(default.hidden) and batch == default.batch_size:
                by_size[_size_key(h0, h1, batch)] = measurement(
                    ours_rate, "steps/s", baseline="bare MLP DQN, same widths and batch", baseline_value=floor_rate,
                    ratio=ratio, note="the default: = train_steps_per_s", within_1_3x=ratio >= 1 / 1.3)
                continue
            config = AgentConfig(hidden=(h0, h1), batch_size=batch)
            block, _ = learner_block("rla", config=config, warmup=w)
            a, b, r = paired_rates(block, bare_dqn_block(hidden=(h0, h1), batch_size=batch, warmup=w),
                                   extra_steps, extra_repeats)
            by_size[_size_key(h0, h1, batch)] = measurement(
                a, "steps/s", baseline="bare MLP DQN, same widths and batch", baseline_value=b, ratio=r,
                note=f"RLA, trunk {h0} x {h1}, batch {batch}; ratio >= 0.77 is within 1.3x of the floor",
                within_1_3x=r >= 1 / 1.3, step_ms=1e3 / a, floor_step_ms=1e3 / b)
        out["train_steps_per_s_by_size"] = by_size

        by_obs: dict[str, Any] = {}
        for mode in OBSERVATION_MODES:
            blocks = {"mode": learner_block("rla", observation=mode, warmup=w)[0],
                      "floor": bare_dqn_block(observation=mode, warmup=w)}
            if mode != "summary":
                blocks["summary"] = learner_block("rla", observation="summary", warmup=w)[0]
            rates = interleaved_rates(blocks, extra_steps, extra_repeats)
            env = DataCollectionEnv(Scenario(), "mmse", mode)
            value = statistics.median(rates["mode"])
            vs_summary = median_ratio(rates["mode"], rates["summary"]) if mode != "summary" else 1.0
            by_obs[mode] = measurement(
                value, "steps/s", baseline="RLA with the summary observation, same run",
                baseline_value=statistics.median(rates.get("summary", rates["mode"])), ratio=vs_summary,
                note=(f"RLA, observation {mode!r} ({env.observation_space.shape[0]} inputs), default "
                      f"agent config; {median_ratio(rates['mode'], rates['floor']):.2f} x the bare DQN on "
                      f"the same input"),
                inputs=int(env.observation_space.shape[0]), step_ms=1e3 / value,
                floor_steps_per_s=statistics.median(rates["floor"]),
                ratio_vs_floor=median_ratio(rates["mode"], rates["floor"]))
        out["train_steps_per_s_by_observation"] = by_obs

        rates = interleaved_rates({"alo": learner_block("alo", warmup=w)[0],
                                   "rla": learner_block("rla", warmup=w)[0]}, extra_steps, extra_repeats)
        alo_rate, rla_rate = statistics.median(rates["alo"]), statistics.median(rates["rla"])
        alo_over_rla = median_ratio(rates["rla"], rates["alo"])          # ALO's step cost / RLA's
        out["alo_train_steps_per_s"] = measurement(
            alo_rate, "steps/s", baseline="RLA, the same one-seed loop, same run", baseline_value=rla_rate,
            ratio=median_ratio(rates["alo"], rates["rla"]),
            note=(f"ALO (K codebook branches of M = 30 beams), default agent config; {1e3 / alo_rate:.2f} "
                  f"ms/step against RLA's {1e3 / rla_rate:.2f}: ALO costs {alo_over_rla:.2f} x RLA per step"),
            step_ms=1e3 / alo_rate, rla_step_ms=1e3 / rla_rate, alo_step_over_rla=alo_over_rla)
    return out

"""The seed-stacked trainer: cost per seed-step at S = 1, 5, 10, the vectorised environment's
steps per second per seed, the paper preset in hours from stacked runs, and the peak memory
of a stack.

``stacked_train_cost`` (RLA), ``stacked_train_cost_alo`` (ALO) and ``stacked_train_cost_alo_plus``
(ALO+, the largest share of the preset; both S = 1 and 10):
``uavdc.training.train_stack`` on the paper preset's scenario and
agent, for S seeds at once, timed per training episode with its ``progress`` callback over
the learning episodes only (after the warm-up episodes, so set-up and the uniform warm-up do
not count). Each S is run in ``repeats`` rounds, the S values interleaved within a round so
they see the same load; the figure is the median seconds per seed-step, and the ratio is
against S = 1 of the same trainer in the same run (the target: S = 10 at most 1/3).

``vec_env_cost``: ``VecDataCollectionEnv.step`` with uniform random actions (RLA's default
scenario, MMSE inner loop), seconds per seed-step at S = 1, 5, 10, against S = 1 (target: S =
10 at most 1/4), and the Gymnasium env's single step as a second baseline.

``paper_preset_hours_stacked``: what ``dvc repro`` of the paper preset takes, from probes of
every distinct stack (:mod:`benchmarks.preset_estimate`).

``stack_peak_rss_mb``: a stack of 10 RLA seeds of the paper preset, a few learning episodes,
in a fresh interpreter that reports its peak RSS (``VmHWM``), against one seed alone.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

from uavdc.config import get_preset

from ._common import measurement, pick
from .preset_estimate import paper_preset_hours_stacked, probe_stack

STACK_SIZES = (1, 5, 10)


def _stack_episode_seconds(algorithm: str, S: int, episodes: int, first_seed: int = 100) -> dict[str, float]:
    """Per-episode wall time of a stack of S seeds of the paper preset: set-up plus warm-up
    (the episodes before learning starts) and the mean learning episode, plus one evaluation
    episode per seed (:func:`benchmarks.preset_estimate.probe_stack`)."""
    preset = get_preset("paper")
    m = probe_stack(algorithm, preset.scenario, preset.agent, range(first_seed, first_seed + S), episodes)
    return {"head_s": m["head_s"], "learning_episode_s": float(np.mean(m["episode_s"])),
            "eval_episode_s": m["eval_episode_s"], "warm_episodes": m["warm_episodes"]}


def stacked_train_cost(budget: str, algorithm: str = "rla", sizes: tuple[int, ...] = STACK_SIZES) -> dict[str, Any]:
    episodes, repeats = pick(budget, (3, 1), (14, 3), (30, 3))
    N = get_preset("paper").scenario.num_slots
    _stack_episode_seconds(algorithm, 1, 3)                          # imports, first-call costs
    per_step: dict[int, list[float]] = {S: [] for S in sizes}
    for _ in range(repeats):
        for S in sizes:
            m = _stack_episode_seconds(algorithm, S, episodes)
            per_step[S].append(m["learning_episode_s"] / (S * N))
    base = statistics.median(per_step[1])
    out = {}
    for S in sizes:
        value = statistics.median(per_step[S])
        out[f"S={S}"] = measurement(value * 1e3, "ms per seed-step", baseline="S=1", baseline_value=base * 1e3,
                                    note=f"{algorithm}, paper preset, learning episodes, median of {repeats}"
                                         + ("; target <= 0.333" if S == 10 else ""))
    return out


def vec_env_cost(budget: str) -> dict[str, Any]:
    from uavdc.config import Scenario
    from uavdc.env import DataCollectionEnv
    from uavdc.vec_env import VecDataCollectionEnv

    steps, repeats = pick(budget, (30, 1), (300, 3), (900, 5))
    sc = Scenario()
    rng = np.random.default_rng(0)

    def block(S: int) -> float:
        venv = VecDataCollectionEnv(sc, list(range(S)))
        venv.reset(seed=list(range(S)))
        nvec = venv.single_action_space.nvec
        actions = [np.stack([rng.integers(0, nvec) for _ in range(S)]) for _ in range(sc.num_slots)]
        t0 = time.perf_counter()
        for i in range(steps):
            if i and i % sc.num_slots == 0:
                venv.reset()
            venv.step(actions[i % sc.num_slots])
        return (time.perf_counter() - t0) / (steps * S)

    def gym_block() -> float:
        env = DataCollectionEnv(sc, "mmse", layout_seed=0)
        env.reset(seed=0)
        nvec = env.action_space.nvec
        actions = [rng.integers(0, nvec) for _ in range(sc.num_slots)]
        t0 = time.perf_counter()
        for i in range(steps):
            if i and i % sc.num_slots == 0:
                env.reset()
            env.step(actions[i % sc.num_slots])
        return (time.perf_counter() - t0) / steps

    block(1)
    per_step: dict[Any, list[float]] = {S: [] for S in STACK_SIZES}
    per_step["gym"] = []
    for _ in range(repeats):
        per_step["gym"].append(gym_block())
        for S in STACK_SIZES:
            per_step[S].append(block(S))
    base = statistics.median(per_step[1])
    out = {"gymnasium": measurement(statistics.median(per_step["gym"]) * 1e6, "us per step", baseline="S=1",
                                    baseline_value=base * 1e6, note="DataCollectionEnv.step, one seed")}
    for S in STACK_SIZES:
        value = statistics.median(per_step[S])
        out[f"S={S}"] = measurement(value * 1e6, "us per seed-step", baseline="S=1", baseline_value=base * 1e6,
                                    note=f"{1 / value:,.0f} seed-steps/s" + ("; target <= 0.25" if S == 10 else ""))
    return out


_RSS_CHILD = """
import json, sys
from uavdc.config import get_preset
from uavdc.training import train_stack
S, episodes = int(sys.argv[1]), int(sys.argv[2])
p = get_preset("paper")
train_stack("rla", p.scenario, p.agent.replace(episodes=episodes, eval_episodes=1), list(range(S)))
with open("/proc/self/status") as f:
    hwm = next(int(line.split()[1]) for line in f if line.startswith("VmHWM"))
print(json.dumps({"peak_rss_mb": hwm / 1024}))
"""


def stack_peak_rss(budget: str) -> dict[str, Any]:
    episodes, S = pick(budget, (3, 2), (12, 10), (30, 10))

    def child(S: int) -> float:
        out = subprocess.run([sys.executable, "-c", _RSS_CHILD, str(S), str(episodes)], check=True,
                             capture_output=True, text=True).stdout
        return json.loads(out.strip().splitlines()[-1])["peak_rss_mb"]

    one, many = child(1), child(S)
    return {"stack_peak_rss_mb": measurement(
        many, "MB", baseline="S=1", baseline_value=one,
        note=f"rla, paper preset, S={S}, {episodes} episodes, peak RSS of the process; "
             f"{(many - one) / (S - 1):.0f} MB per extra seed")}


def run(budget: str) -> dict[str, Any]:
    results = {"stacked_train_cost": stacked_train_cost(budget),
               # the codebook learner: a head of K x M more outputs, more arithmetic per update
               "stacked_train_cost_alo": stacked_train_cost(budget, "alo", (1, 10)),
               # the shared beam head with per-GN credit, on the transmitting GNs' rows
               "stacked_train_cost_alo_plus": stacked_train_cost(budget, "alo_plus", (1, 10)),
               "vec_env_cost": vec_env_cost(budget)}
    results.update(paper_preset_hours_stacked(budget))
    results.update(stack_peak_rss(budget))
    return results

"""Environment steps per second: the default scenario with the ``mmse`` inner loop and the
``summary`` observation, one core (the ``env`` group of ``python -m benchmarks``).

Actions are drawn up front (uniform over the MultiDiscrete space, seeded) so the figure is the
environment alone; resets at episode ends are included, as in a rollout. The baseline is the
same environment with the ``fixed`` beamformer (geometric beams, no solve): the ratio
mmse / fixed is the share of the step left after the inner loop's cost, and tells whether the
MMSE solve or the rest of the step (movement, channel draw, reward, observation) dominates.
The issue's target (5,000 steps/s) is reported as a second ratio. Blocks of the two alternate
(the ratio is the median of the per-pair ratios), so a burst of load hits both.

The observation modes' step cost rides along in the same record (``observation_modes``): for
``full`` and ``compact``, in both slot timings, steps per second of the ``mmse`` env against
the ``summary`` mode in the same timing, alternating blocks as above (``ratio`` < 1: slower);
the default observation (``AgentConfig().observation``, ``compact``) is one of them.
``python -m benchmarks --only env`` prints them with the table
(``env_steps_per_s.observation_modes[<timing>/<mode>]``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from uavdc.config import OBSERVATION_MODES, SLOT_TIMINGS, Scenario
from uavdc.env import DataCollectionEnv

from ._common import measurement, paired_rates, pick, timed_block

TARGET_STEPS_PER_S = 5000.0
"""issue 6"""


def env_block(beamformer: str, scenario: Scenario | None = None, seed: int = 0,
              observation: str = "summary") -> Callable[[int], float]:
    """``block(n)``: n steps of :class:`DataCollectionEnv` with ``beamformer`` and
    ``observation`` on random actions (warmed up), returning steps per second."""
    env = DataCollectionEnv(scenario or Scenario(), beamformer, observation, layout_seed=seed)
    rng = np.random.default_rng(seed)
    actions = rng.integers(0, env.action_space.nvec, size=(1024, len(env.action_space.nvec)))
    env.reset(seed=seed)
    i = 0

    def step() -> None:
        nonlocal i
        _, _, terminated, truncated, _ = env.step(actions[i % 1024])
        i += 1
        if terminated or truncated:
            env.reset()

    block = timed_block(step)
    block(200)                                                         # warm-up
    return block


def observation_costs(steps: int, repeats: int) -> dict[str, dict[str, Any]]:
    """``{"<timing>/<mode>": measurement}``: steps/s of the default ``mmse`` env observing
    ``mode`` against ``summary`` in the same timing (alternating blocks, same run)."""
    out = {}
    for timing in SLOT_TIMINGS:
        scenario = Scenario(slot_timing=timing)
        for mode in OBSERVATION_MODES:
            if mode == "summary":
                continue
            rate, base, ratio = paired_rates(env_block("mmse", scenario, observation=mode),
                                             env_block("mmse", scenario, observation="summary"), steps, repeats)
            out[f"{timing}/{mode}"] = measurement(
                rate, "steps/s", baseline=f"summary observation, {timing}", baseline_value=base, ratio=ratio,
                note="default Scenario, mmse, random actions", step_ms=1e3 / rate, baseline_step_ms=1e3 / base)
    return out


def run(budget: str) -> dict[str, Any]:
    steps, repeats = pick(budget, (200, 1), (2000, 7), (5000, 11))
    with threadpool_limits(limits=1):
        mmse, fixed, ratio = paired_rates(env_block("mmse"), env_block("fixed"), steps, repeats)
        modes = observation_costs(*pick(budget, (100, 1), (1000, 5), (2000, 7)))
    return {"env_steps_per_s": measurement(
        mmse, "steps/s", baseline="same env, fixed beams (no inner-loop solve)", baseline_value=fixed,
        ratio=ratio, note=(f"default Scenario (K=20, M=30), summary observation, random actions; "
                           f"target {TARGET_STEPS_PER_S:.0f}/s"),
        ratio_vs_target=mmse / TARGET_STEPS_PER_S, step_ms=1e3 / mmse, fixed_step_ms=1e3 / fixed,
        observation_modes=modes)}


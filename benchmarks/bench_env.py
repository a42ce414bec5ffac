"""Environment steps per second: the default scenario with the ``mmse`` inner loop, one core.

Actions are drawn up front (uniform over the MultiDiscrete space, seeded) so the figure is the
environment alone; resets at episode ends are included, as in a rollout. The baseline is the
same environment with the ``fixed`` beamformer (geometric beams, no solve): the ratio
mmse / fixed is the share of the step left after the inner loop's cost, and tells whether the
MMSE solve or the rest of the step (movement, channel draw, reward, observation) dominates.
The issue's target (5,000 steps/s) is reported as a second ratio. Blocks of the two alternate
(the ratio is the median of the per-pair ratios), so a burst of load hits both.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from uavdc.config import Scenario
from uavdc.env import DataCollectionEnv

from ._common import measurement, paired_rates, pick, timed_block

TARGET_STEPS_PER_S = 5000.0
"""issue 6"""


def env_block(beamformer: str, scenario: Scenario | None = None, seed: int = 0) -> Callable[[int], float]:
    """``block(n)``: n steps of :class:`DataCollectionEnv` with ``beamformer`` on random actions
    (warmed up), returning steps per second."""
    env = DataCollectionEnv(scenario or Scenario(), beamformer, "summary", layout_seed=seed)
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


def run(budget: str) -> dict[str, Any]:
    steps, repeats = pick(budget, (200, 1), (2000, 7), (5000, 11))
    with threadpool_limits(limits=1):
        mmse, fixed, ratio = paired_rates(env_block("mmse"), env_block("fixed"), steps, repeats)
    return {"env_steps_per_s": measurement(
        mmse, "steps/s", baseline="same env, fixed beams (no inner-loop solve)", baseline_value=fixed,
        ratio=ratio, note=f"default Scenario (K=20, M=30), random actions; target {TARGET_STEPS_PER_S:.0f}/s",
        ratio_vs_target=mmse / TARGET_STEPS_PER_S, step_ms=1e3 / mmse, fixed_step_ms=1e3 / fixed)}

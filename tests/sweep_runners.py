"""Stand-ins for ``uavdc.training.run`` with the same signature and result contract, for the
harness's own tests (``--runner sweep_runners:NAME``; ``tests/conftest.py`` puts this folder on
PYTHONPATH so sweep subprocesses and their workers can import it). They live under tests/ on
purpose: numbers they return are not results and must never reach a real tracking store.

``fake_run`` computes nothing (microseconds) and returns deterministic numbers from the job's
configuration; the others add a delay, a failure or a dying worker on top of it or of the real
runner.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from typing import Any

import numpy as np

__all__ = ["fake_run", "sleepy_run", "fail_odd_seeds", "die_on_seed_one", "slow_real_run",
           "episodic_run", "stacked_fake_run", "stacked_fake_run_stack"]

HEURISTICS = ("random", "greedy")


def fake_run(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """A result dict shaped like ``uavdc.training.run``'s, seeded by the whole configuration."""
    key = json.dumps([algorithm, scenario.to_dict(), agent.to_dict(), seed], sort_keys=True)
    rng = np.random.default_rng(int(hashlib.sha256(key.encode()).hexdigest()[:16], 16))
    episodes = 0 if algorithm in HEURISTICS else agent.episodes
    k, n = scenario.num_gns, scenario.num_slots
    per_gn = rng.uniform(1e6, 1e8, size=k)
    sdc = float(per_gn.sum())
    series = lambda: rng.normal(size=episodes).tolist()  # noqa: E731
    return {
        "algorithm": algorithm, "seed": seed, "scenario": scenario.to_dict(), "agent": agent.to_dict(),
        "history": {name: series() for name in ("reward", "sdc", "energy_efficiency", "jain", "loss",
                                                "exploration")},
        "eval": {"sdc": sdc, "energy_efficiency": sdc / (scenario.p_max * scenario.mission_time * k),
                 "jain": float(per_gn.sum() ** 2 / (k * (per_gn ** 2).sum())),
                 "sdc_per_episode": (rng.uniform(0.9, 1.1, size=agent.eval_episodes) * sdc).tolist(),
                 "per_gn": per_gn.tolist(),
                 "trajectory": rng.uniform(0, scenario.area, size=(n + 1, 2)).tolist(),
                 "gn_positions": rng.uniform(0, scenario.area, size=(k, 2)).tolist()},
        "timing": {"train_seconds": 0.0, "eval_seconds": 0.0, "env_steps": episodes * n},
    }


def sleepy_run(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """``fake_run`` after 0.3 s, so a sweep lasts long enough to be killed mid-way."""
    time.sleep(0.3)
    return fake_run(algorithm, scenario, agent, seed)


def fail_odd_seeds(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """Raises for odd seeds, ``fake_run`` otherwise."""
    if seed % 2:
        raise RuntimeError(f"injected failure for seed {seed}")
    return fake_run(algorithm, scenario, agent, seed)


def die_on_seed_one(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """The worker process exits abruptly for seed 1 (as on a segfault or an OOM kill)."""
    if seed == 1:
        os._exit(3)
    return fake_run(algorithm, scenario, agent, seed)


def fake_run_refactored(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """``fake_run`` reached another way: a pure refactor, same numbers (fingerprint tests)."""
    result = dict(fake_run(algorithm, scenario, agent, seed))
    return result


def fake_run_changed(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """``fake_run`` with every training reward and the evaluation SDC 1% higher: a behaviour
    change behind the same configuration, as a code change would make (fingerprint tests)."""
    result = fake_run(algorithm, scenario, agent, seed)
    result["history"]["reward"] = [1.01 * r for r in result["history"]["reward"]]
    result["eval"]["sdc"] *= 1.01
    return result


def chained_failure(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """Raises a chained exception whose root cause is a full disk, for seed 1."""
    if seed == 1:
        try:
            raise OSError(28, "No space left on device")
        except OSError as exc:
            raise RuntimeError("could not write the checkpoint\n(after 3 retries)") from exc
    return fake_run(algorithm, scenario, agent, seed)


def slow_real_run(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """The real ``uavdc.training.run`` after 0.3 s."""
    from uavdc.training import run

    time.sleep(0.3)
    return run(algorithm, scenario, agent, seed)


def episodic_run(algorithm: str, scenario: Any, agent: Any, seed: int, progress=None) -> dict[str, Any]:
    """``fake_run`` after ``agent.episodes`` "episodes" of 0.05 s, each reported to ``progress``
    like ``uavdc.training.train`` does (references: none)."""
    for episode in range(1, (0 if algorithm in HEURISTICS else agent.episodes) + 1):
        time.sleep(0.05)
        if progress is not None:
            progress(episode, {"reward": 0.0, "sdc": 0.0})
    return fake_run(algorithm, scenario, agent, seed)


def stacked_fake_run(algorithm: str, scenario: Any, agent: Any, seed: int) -> dict[str, Any]:
    """``fake_run``, failing a learner's seed 3 (the single-seed form of :func:`stacked_fake_run_stack`)."""
    if seed == 3 and algorithm not in HEURISTICS:
        raise FloatingPointError("injected non-finite loss for seed 3")
    return fake_run(algorithm, scenario, agent, seed)


def stacked_fake_run_stack(algorithm: str, scenario: Any, agent: Any, seeds: list[int]) -> list:
    """The stacked form the sweep looks up (``<runner>_stack``): one entry per seed, seed 3 an
    exception; appends the seeds of each call as a JSON line to ``$UAVDC_STACK_LOG``."""
    log = os.environ.get("UAVDC_STACK_LOG")
    if log:
        with open(log, "a") as f:
            f.write(json.dumps({"algorithm": algorithm, "seeds": list(seeds)}) + "\n")
    out = []
    for seed in seeds:
        try:
            out.append(stacked_fake_run(algorithm, scenario, agent, seed))
        except FloatingPointError as exc:
            out.append(exc)
    return out

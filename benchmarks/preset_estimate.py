"""What a user waits for ``dvc repro`` of the paper preset, predicted from short probes.

``paper_preset_hours_stacked``: the sweep stages of ``dvc.yaml`` in their order (the four
figure stages and ``fig_trajectory`` in one MLflow experiment, so a run that several figures
share is paid once, by the first stage that lists it; ``variants`` in its own experiment with
the algorithms of ``params.yaml``; ``fig_inner_loop`` on its own small preset), each expanded
into the sweep's own job list and stacks (:func:`sweeps.jobs.expand_jobs`,
:func:`sweeps.jobs.longest_first`, :func:`sweeps.jobs.stack_jobs`, stacks of 10).

Every distinct stack is probed: :func:`uavdc.training.train_stack` on its own scenario, agent
and seeds for a few episodes, two probes at a time in two processes (the sweep's two workers
slow each other on two cores; a probe alone would not see it). A stack's seconds are then

    set-up and warm-up + (E - warm - 1) x learning episode + validations x validation
    + seeds x V x evaluation episode

with E the job's training episodes, V its evaluation episodes, "validation" the cost of one
model-selection pass (``AgentConfig.validation_every``; the probe's last episode runs one) and
the learning episode the median of the probe's. A heuristic reference is run whole, one seed
per grid point. Each stage's wall time is the sweep's schedule replayed with those seconds:
its stacks in the sweep's order, each to the first free worker of two. Not included: the
``diagnostics`` and ``diag_alo`` stages (tables of their own, not sweeps), and each sweep's
start-up and export (seconds).

The tiny budget probes the default point's stacks alone, two seeds each, and takes every other
point to cost as much (numbers meaningless; it checks the machinery).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from joblib import Parallel, delayed

from uavdc.algorithms import get_algorithm

from ._common import measurement, pick

WORKERS = 2
STACK_SIZE = 10
PREVIOUS_PRESET_HOURS = 3.84
"""the whole paper preset rerun before the speed-ups of the one path (``docs/results.md``)"""
ROOT = Path(__file__).resolve().parents[1]


def sweep_stages(root: Path = ROOT) -> list[dict[str, Any]]:
    """The sweep stages of ``dvc repro`` in its order: name, figures, preset, seeds, algorithms
    (None: the figures' own) and experiment, with the values of ``params.yaml``."""
    params = yaml.safe_load((root / "params.yaml").read_text())
    preset, seeds = params["preset"], params["seeds"] or None
    main = [{"name": f, "figures": [f], "preset": preset, "seeds": seeds, "algorithms": None,
             "experiment": "uavdc"} for f in ("fig_training", "fig_antenna", "fig_power", "fig_jain")]
    variants = {"name": "variants", "figures": ["fig_antenna", "fig_power", "fig_jain"], "preset": preset,
                "seeds": seeds, "algorithms": params["variants"]["algorithms"].split(","),
                "experiment": "uavdc-variants"}
    trajectory = {"name": "fig_trajectory", "figures": ["fig_trajectory"], "preset": preset, "seeds": seeds,
                  "algorithms": None, "experiment": "uavdc"}
    inner = {"name": "fig_inner_loop", "figures": ["fig_inner_loop"], "preset": params["inner_loop"]["preset"],
             "seeds": params["inner_loop"]["seeds"], "algorithms": None, "experiment": "uavdc"}
    return [*main, variants, trajectory, inner]


def stage_stacks(stages: Sequence[dict[str, Any]]) -> list[tuple[str, list[tuple]]]:
    """Per stage, the stacks it trains, in the sweep's order; a run an earlier stage of the
    same experiment has trained is resumed, not run again."""
    from sweeps.jobs import expand_jobs, longest_first, stack_jobs

    done: dict[str, set[str]] = {}
    out = []
    for stage in stages:
        jobs = expand_jobs(stage["figures"], stage["preset"], seeds=stage["seeds"], algorithms=stage["algorithms"])
        seen = done.setdefault(stage["experiment"], set())
        pending = [j for j in jobs if j.run_key not in seen]
        seen.update(j.run_key for j in pending)
        out.append((stage["name"], stack_jobs(longest_first(pending), STACK_SIZE)))
    return out


def probe_stack(algorithm: str, scenario, agent, seeds: Sequence[int], episodes: int) -> dict[str, Any]:
    """A short run of :func:`uavdc.training.train_stack`: ``episodes`` training episodes of
    ``seeds`` on ``scenario`` and ``agent`` (the algorithm's own overrides applied by the trainer),
    one evaluation episode each. Returns ``head_s`` (set-up and the warm-up episodes before the
    updates start), ``episode_s`` (the learning episodes' durations [s]), ``eval_episode_s`` (per
    seed) and ``warm_episodes``."""
    from uavdc.training import train_stack

    effective = agent.replace(**dict(get_algorithm(algorithm).agent_overrides))
    stamps: list[float] = []
    t0 = time.perf_counter()
    results = train_stack(algorithm, scenario, agent.replace(episodes=episodes, eval_episodes=1), list(seeds),
                          progress=lambda e, rows: stamps.append(time.perf_counter()))
    N = scenario.num_slots
    warm_steps = effective.learning_starts or max(N, episodes * N // 50)   # the trainer's rule
    warm = min(-(-warm_steps // N), len(stamps) - 2)
    evals = [r.timing["eval_seconds"] for r in results if not isinstance(r, Exception)]
    return {"head_s": stamps[warm] - t0, "episode_s": np.diff(stamps[warm:]),
            "eval_episode_s": float(np.mean(evals)), "warm_episodes": warm}


def _probe(stack: tuple, episodes: int, seeds: int | None) -> dict[str, float]:
    """Seconds of ``stack`` (one of :func:`stage_stacks`) extrapolated from a probe of
    ``episodes`` training episodes over ``seeds`` of its seeds (None: all)."""
    import torch

    from uavdc.training import train

    job = stack[0]
    torch.set_num_threads(job.agent.torch_threads)
    if get_algorithm(job.algorithm).learner is None:           # a reference: evaluation only
        t0 = time.perf_counter()
        train(job.algorithm, job.scenario, job.agent, job.seed)
        return {"seconds": time.perf_counter() - t0}
    members = [j.seed for j in stack][:seeds or len(stack)]
    m = probe_stack(job.algorithm, job.scenario, job.agent, members, episodes)
    durations = m["episode_s"]
    learn = float(np.median(durations[:-1]))
    # the trainer validates at its last episode too, so a probe shorter than validation_every
    # runs exactly one model-selection pass, in its last episode
    every = job.agent.replace(**dict(get_algorithm(job.algorithm).agent_overrides)).validation_every
    validation = max(0.0, float(durations[-1]) - learn) if every else 0.0
    E, V = job.agent.episodes, job.agent.eval_episodes
    passes = -(-E // every) if every else 0
    scale = len(stack) / len(members)
    seconds = (m["head_s"] + (E - m["warm_episodes"] - 1) * learn + passes * validation) * scale
    seconds += len(stack) * V * m["eval_episode_s"]
    return {"seconds": seconds}


def _schedule(seconds: Sequence[float], workers: int = WORKERS) -> float:
    """Wall time of tasks started in the given order, each on the first free worker."""
    free = [0.0] * workers
    for s in seconds:
        i = int(np.argmin(free))
        free[i] += s
    return max(free, default=0.0)


def paper_preset_hours_stacked(budget: str) -> dict[str, Any]:
    episodes = pick(budget, 4, 6, 12)
    per_stage = stage_stacks(sweep_stages())
    probes: dict[Any, tuple] = {}                 # one probe per distinct (algorithm, scenario, agent)
    for _, stacks in per_stage:
        for stack in stacks:
            job = stack[0]
            is_default = all(getattr(job.scenario, f) == getattr(type(job.scenario)(), f)
                             for f in ("num_antennas", "p_max", "num_gns"))
            if budget == "tiny" and not is_default:
                continue
            probes.setdefault((job.algorithm, job.scenario, job.agent), stack)
    keys = list(probes)
    seeds = 2 if budget == "tiny" else None
    t0 = time.perf_counter()
    measured = Parallel(n_jobs=WORKERS)(delayed(_probe)(probes[k], episodes, seeds) for k in keys)
    probe_wall = time.perf_counter() - t0
    cost = {k: m["seconds"] for k, m in zip(keys, measured)}
    fallback = {}                                   # tiny: every point costs the default point
    for (algorithm, _, agent), value in cost.items():
        fallback.setdefault((algorithm, agent.episodes), value)
    stage_seconds = {}
    for name, stacks in per_stage:
        seconds = [cost.get((s[0].algorithm, s[0].scenario, s[0].agent),
                            fallback.get((s[0].algorithm, s[0].agent.episodes), 0.0)) for s in stacks]
        stage_seconds[name] = _schedule(seconds)
    hours = sum(stage_seconds.values()) / 3600
    learners = {}
    for (algorithm, _, _), value in cost.items():
        learners.setdefault(algorithm, []).append(value)
    return {"paper_preset_hours_stacked": measurement(
        hours, "h", baseline="the whole preset rerun before the speed-ups (recorded)",
        baseline_value=PREVIOUS_PRESET_HOURS,
        note=f"the sweep stages of dvc.yaml on {WORKERS} workers, {len(keys)} distinct stacks probed "
             f"for {episodes} episodes two at a time ({probe_wall:.0f} s); target <= 1.5 h",
        stage_seconds={k: round(v, 1) for k, v in stage_seconds.items()},
        median_stack_seconds={k: round(statistics.median(v), 1) for k, v in learners.items()})}

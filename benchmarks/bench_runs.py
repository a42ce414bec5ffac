"""Whole runs: seconds per paper-preset run per algorithm, the paper preset in hours, and the
peak memory of one run.

The ``runs`` group of ``python -m benchmarks``; ``python -m benchmarks.bench_runs --set
agent.FIELD=VALUE`` runs the two extrapolations for another agent configuration.

``seconds_per_paper_run`` is an extrapolation, not a full run: a few episodes of the paper
preset (default scenario, E_max = 500 episodes of N = 30 slots, 10 evaluation episodes) through
``uavdc.training.train`` (the seed-stacked trainer with one seed), timed per episode with its
``progress`` callback, then

    T = (time to the end of episode 3: set-up, the warm-up and the first updates)
        + (500 - 3) x (mean time of a learning episode) + 10 x (time of one eval episode).

Updates start once the replay holds max(learning_starts, batch) transitions, learning_starts
defaulting to max(N, E_max N / 50): in the shortened run max(30, 32) = 32, in episode 2; in a
paper run 300, after 10 episodes of uniformly random warm-up. The extrapolation so charges
7 of those cheap warm-up episodes as learning episodes (an overestimate of at most 7 / 497 of
the learning time). The per-step cost does not grow with the buffer's fill (sampling is
O(log capacity)), so the extrapolation is linear. The schedules (PER beta, DDQN epsilon) run
over the shortened budget, which makes DDQN's early steps a little cheaper (random branches
skip no work, though).

``paper_preset_hours`` = 130 runs per learner (13 distinct grid points x 10 seeds) of every
learner the comparison figures run (``FIGURE_ALGORITHMS``: the paper's four, 520 runs, and our
extra line ``alo_plus``, 130 more), on 2 workers: 130 x sum of their ``seconds_per_paper_run``
/ worker scaling (the steady-state figure of ``worker_scaling``, or 2 if it was not measured),
against the 2 h target, which was set for the paper's four (``paper_four_hours`` in the note and
the entry). The runs of the other grid points (M, P_max and K varied) are taken to cost what
the default point costs. The references train nothing (about 1 s a run) and are left out. It
is the figure of one seed per process (``sweeps.run --stack-size 1``); sweeps train the 10
seeds of a grid point as one stack by default, and what ``dvc repro`` of the preset takes so is
``paper_preset_hours_stacked`` (:mod:`benchmarks.preset_estimate`).

``peak_rss_mb_per_run``: one RLA run of the paper preset with a reduced episode count in a
fresh interpreter, which reports its own peak RSS at exit (``VmHWM`` of ``/proc/self/status``:
``getrusage``'s ``ru_maxrss`` would not do, it survives ``execve`` and so starts at the RSS of
the benchmark process that forked it), at two episode counts past the start of the updates (the
first update allocates the gradients, Adam's state and the allocator's working set: about 10 MB at once); the slope
between them gives the growth per episode, and the extrapolation to E_max grows by at least
what the replay writes per episode. The replay buffer
(capacity 100,000, preallocated with ``np.zeros``, whose pages become resident only when
written) grows by N transitions per episode: a paper run writes 15,000 of its 100,000 slots.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from typing import Any

from uavdc.algorithms import FIGURE_ALGORITHMS, PAPER_ALGORITHMS
from uavdc.config import AgentConfig, get_preset

from ._common import measurement, pick

RUNS_PER_LEARNER = 130
"""distinct runs of the paper preset per learner (docs/model.md, section 11): 13 grid points x 10 seeds"""
PAPER_RUNS = RUNS_PER_LEARNER * len(PAPER_ALGORITHMS)
"""the paper's four learners' runs (520)"""
TARGET_HOURS = 2.0
"""issue 6"""
MEMORY_TARGET_MB = 1024.0
"""issue 3: under 1 GB"""


def paper_run_seconds(algorithm: str, episodes: int, eval_episodes: int, seed: int = 0,
                      agent: AgentConfig | None = None) -> dict[str, float]:
    """Extrapolated wall time of one paper-preset run of ``algorithm`` (see the module doc),
    with ``agent`` (default: the paper preset's, = ``AgentConfig()``) as its agent configuration;
    its ``episodes`` and ``eval_episodes`` are the budget extrapolated to."""
    from uavdc.training import train

    preset = get_preset("paper")
    full = agent or preset.agent
    agent = full.replace(episodes=episodes, eval_episodes=eval_episodes)
    stamps: list[float] = []
    t0 = time.perf_counter()
    result = train(algorithm, preset.scenario, agent, seed, progress=lambda e, row: stamps.append(time.perf_counter()))
    head = stamps[2] - t0                                             # set-up + episodes 1-3
    learn = (stamps[-1] - stamps[2]) / (len(stamps) - 3)              # one learning episode
    eval_ep = result.timing["eval_seconds"] / eval_episodes
    E, V = full.episodes, full.eval_episodes
    return {"seconds": head + (E - 3) * learn + V * eval_ep, "head_s": head, "learning_episode_s": learn,
            "eval_episode_s": eval_ep, "measured_s": time.perf_counter() - t0}


_RSS_CHILD = """
import json, resource, sys
from uavdc.config import AgentConfig, get_preset
from uavdc.training import train
algorithm, episodes = sys.argv[1], int(sys.argv[2])
if episodes > 0:
    p = get_preset("paper")
    train(algorithm, p.scenario, p.agent.replace(episodes=episodes, eval_episodes=1), 0)
try:    # the peak of this process image; ru_maxrss survives execve and starts at the parent's RSS
    with open("/proc/self/status") as f:
        peak = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024
except OSError:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"peak_rss_mb": peak}))
"""


def peak_rss_mb(algorithm: str, episodes: int) -> float:
    """Peak RSS [MB] of a fresh interpreter that trains ``algorithm`` for ``episodes`` paper
    episodes (0: imports only)."""
    out = subprocess.run([sys.executable, "-c", _RSS_CHILD, algorithm, str(episodes)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])["peak_rss_mb"]


def replay_mb(algorithm: str, transitions: int) -> float:
    """Bytes of the replay storage for ``transitions`` slots [MB]: obs and next obs (float32),
    one int64 action per branch, reward and done (float32), and for FDQN the sum tree's float64
    nodes, two per slot (up to four with its power-of-two padding)."""
    from uavdc.algorithms import get_algorithm
    from uavdc.env import DataCollectionEnv

    preset = get_preset("paper")
    env = DataCollectionEnv(preset.scenario, get_algorithm(algorithm).beamformer, preset.agent.observation)
    obs_dim, branches = env.observation_space.shape[0], len(env.action_space.nvec)
    per = 2 * 4 * obs_dim + 8 * branches + 4 + 4 + (16 if get_algorithm(algorithm).learner == "fdqn" else 0)
    return transitions * per / 2**20


def seconds_per_paper_run(budget: str, agent: AgentConfig | None = None,
                          algorithms: tuple[str, ...] = FIGURE_ALGORITHMS) -> dict[str, Any]:
    """``seconds_per_paper_run``: one extrapolated measurement per algorithm, for the agent
    configuration ``agent`` (default: the paper preset's)."""
    episodes, eval_episodes = pick(budget, (4, 1), (10, 2), (25, 3))
    label = "paper agent config" if agent is None else f"agent {_config_diff(agent)}"
    per_alg: dict[str, Any] = {}
    for algorithm in algorithms:
        r = paper_run_seconds(algorithm, episodes, eval_episodes, agent=agent)
        per_alg[algorithm] = measurement(
            r["seconds"], "s", baseline="issue 6 budget per run (2 h x 2 workers / 520 runs)",
            baseline_value=TARGET_HOURS * 3600 * 2 / PAPER_RUNS,
            note=f"EXTRAPOLATED from {episodes} episodes ({r['measured_s']:.1f} s measured); {label}",
            learning_episode_s=r["learning_episode_s"], eval_episode_s=r["eval_episode_s"], head_s=r["head_s"])
    return per_alg


def paper_preset_hours(per_alg: dict[str, Any], scaling: float | None = None) -> dict[str, Any]:
    """``paper_preset_hours`` from ``seconds_per_paper_run`` (any agent configuration): 130
    runs per learner of ``per_alg`` (at least the paper's four), on 2 workers with ``scaling``
    (None or NaN: assume 2)."""
    missing = [a for a in PAPER_ALGORITHMS if a not in per_alg]
    if missing:
        raise ValueError(f"paper_preset_hours needs seconds_per_paper_run of {list(PAPER_ALGORITHMS)} "
                         f"(and any extra figure lines), got {list(per_alg)}")
    assumed = scaling is None or scaling != scaling                   # missing or NaN
    scaling = 2.0 if assumed else scaling
    total = RUNS_PER_LEARNER * sum(m["value"] for m in per_alg.values())
    paper_four = RUNS_PER_LEARNER * sum(per_alg[a]["value"] for a in PAPER_ALGORITHMS) / scaling / 3600
    hours = total / scaling / 3600
    extras = [a for a in per_alg if a not in PAPER_ALGORITHMS]
    return measurement(
        hours, "h", baseline="target (2 h, set for the paper's four learners)", baseline_value=TARGET_HOURS,
        note=(f"{RUNS_PER_LEARNER * len(per_alg)} runs ({RUNS_PER_LEARNER} per learner: "
              f"{', '.join(per_alg)}) on 2 workers, worker scaling {scaling:.2f}"
              + (" (assumed: not measured)" if assumed else " (measured, steady state)")
              + f"; the paper's four alone {paper_four:.2f} h"
              + (f" (the rest is our extra line {', '.join(extras)})" if extras else "")
              + "; extrapolated from seconds_per_paper_run"),
        cpu_hours=total / 3600, worker_scaling_used=scaling, paper_four_hours=paper_four, learners=list(per_alg))


def _config_diff(agent: AgentConfig) -> str:
    """The fields of ``agent`` that differ from the paper preset's, as ``k=v`` pairs."""
    base = get_preset("paper").agent.to_dict()
    changed = {k: v for k, v in agent.to_dict().items() if base.get(k) != v}
    return ", ".join(f"{k}={v}" for k, v in changed.items()) or "(= paper)"


def run(budget: str, results: dict[str, Any], agent: AgentConfig | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    per_alg = seconds_per_paper_run(budget, agent)
    out["seconds_per_paper_run"] = per_alg
    out["paper_preset_hours"] = paper_preset_hours(per_alg, results.get("worker_scaling", {}).get("steady_state"))

    if budget == "tiny":
        return out
    small, large = pick(budget, None, (10, 30), (20, 80))          # both after updates start
    imports = peak_rss_mb("rla", 0)
    rss_small, rss_large = peak_rss_mb("rla", small), peak_rss_mb("rla", large)
    slope = (rss_large - rss_small) / (large - small)
    E, N = get_preset("paper").agent.episodes, get_preset("paper").scenario.num_slots
    # grow by the measured slope, but at least by what the replay writes per episode
    at_paper = rss_large + max(slope, replay_mb("rla", N)) * (E - large)
    full_replay = replay_mb("rla", get_preset("paper").agent.buffer_capacity)
    out["peak_rss_mb_per_run"] = measurement(
        rss_large, "MB", baseline="issue 3 target (1 GB)", baseline_value=MEMORY_TARGET_MB,
        note=(f"RLA, paper preset, {large} episodes (+1 eval); {rss_small:.0f} MB at {small}; "
              f"{slope * 1024:.0f} kB/episode measured (replay: {replay_mb('rla', N) * 1024:.0f}) -> "
              f"{at_paper:.0f} MB at E={E} (extrapolated); "
              f"replay 100k slots = {full_replay:.0f} MB if full, a paper run writes {E * N} of them "
              f"({replay_mb('rla', E * N):.1f} MB)"),
        episodes=large, rss_small_mb=rss_small, episodes_small=small, imports_only_mb=imports,
        mb_per_episode=slope, extrapolated_mb_at_paper_episodes=at_paper,
        replay_full_mb=full_replay, replay_written_mb_at_paper_episodes=replay_mb("rla", E * N),
        replay_mb_per_episode=replay_mb("rla", N))
    return out


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks.bench_runs [--quick] [--set agent.FIELD=VALUE ...]``: the two
    extrapolations for one agent configuration (e.g. another trunk width), worker scaling
    assumed 2."""
    import argparse

    from uavdc.algorithms import get_algorithm
    from uavdc.overrides import parse_overrides, split_overrides

    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_runs", description=main.__doc__)
    parser.add_argument("--quick", action="store_true", help="10 episodes per algorithm (default 25)")
    parser.add_argument("--budget", choices=("tiny", "quick", "full"), default=None)
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="agent.FIELD=VALUE",
                        help="agent field override, the syntax of every CLI (e.g. --set agent.hidden=[128,128]); "
                             "repeatable")
    parser.add_argument("--agent-set", action="append", default=[], metavar="FIELD=VALUE",
                        help="deprecated alias of --set agent.FIELD=VALUE")
    parser.add_argument("--algorithms", default=",".join(FIGURE_ALGORITHMS),
                        help="learners to time (default: the comparison figures' learners)")
    args = parser.parse_args(argv)
    budget = args.budget or ("quick" if args.quick else "full")
    try:
        overrides = parse_overrides(args.overrides)
        overrides.update(parse_overrides(args.agent_set, option="--agent-set", section="agent"))
        scenario_changes, agent_changes = split_overrides(overrides)
        if scenario_changes:
            raise ValueError(f"--set {sorted(scenario_changes)}: this benchmark takes agent fields only "
                             f"(--set agent.FIELD=VALUE)")
        agent = get_preset("paper").agent.replace(**agent_changes)
        algorithms = tuple(a.strip() for a in args.algorithms.split(",") if a.strip())
        for name in algorithms:
            get_algorithm(name)
    except (TypeError, ValueError) as exc:
        parser.error(str(exc))
    per_alg = seconds_per_paper_run(budget, agent, algorithms)
    for name, m in per_alg.items():
        print(f"seconds_per_paper_run[{name}]  {m['value']:.1f} s  ({m['note']})")
    if set(PAPER_ALGORITHMS) <= set(per_alg):
        hours = paper_preset_hours(per_alg)
        print(f"paper_preset_hours  {hours['value']:.2f} h  ({hours['note']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

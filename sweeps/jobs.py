"""A sweep is an explicit list of jobs (the figures and grids: docs/model.md section 11).

A :class:`Job` is one training-and-evaluation run: algorithm, scenario, agent configuration and
seed, plus the figures and preset it is recorded under. Its ``run_key`` hashes the configuration
(:func:`canonical_config`) and nothing else (not the figure, not the preset name), so a
configuration that several figures share, such as the default point, is one job that knows all
its figures.

Everything here is pure: building a job list touches neither MLflow nor worker processes, and
every bad input raises ``ValueError`` naming the field and the value before any job starts.
The last section groups a job list into the stacks that run in one process each.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from uavdc.algorithms import ALGORITHMS, check_agent_config, get_algorithm
from uavdc.beamforming import BEAMFORMERS
from uavdc.config import NEUTRAL_VALUES, AgentConfig, Scenario, get_preset
from uavdc.overrides import apply_overrides, coerce_value, parse_value, preset_label

from .figures import FIGURES, GRID_COLUMNS, resolve_figures

__all__ = ["Job", "run_key", "canonical_config", "preset_label", "expand_jobs", "parse_grid",
           "training_episodes", "estimated_cost", "longest_first", "stack_jobs", "LEARNER_FACTOR",
           "DEFAULT_LEARNER_FACTOR"]


Section = Scenario | AgentConfig | Mapping[str, Any]
"""a configuration section: the dataclass, or its ``to_dict`` form (a run's record)"""


def canonical_config(algorithm: str, scenario: Section, agent: Section, seed: int) -> dict:
    """What a run's result depends on, as plain JSON data: the algorithm, the seed and every
    Scenario and AgentConfig field except those at their neutral value
    (``uavdc.config.NEUTRAL_VALUES``), which compute what the code computes without them. So a
    new field whose default is its neutral value changes no key, and setting it does."""
    config: dict[str, Any] = {"algorithm": algorithm, "seed": seed}
    for section, values in (("scenario", scenario), ("agent", agent)):
        values = values if isinstance(values, Mapping) else values.to_dict()
        neutral = NEUTRAL_VALUES[section]
        config[section] = {k: v for k, v in values.items() if not (k in neutral and v == neutral[k])}
    return config


def run_key(algorithm: str, scenario: Section, agent: Section, seed: int) -> str:
    """sha256 (hex) of the canonical JSON (sorted keys, no whitespace) of :func:`canonical_config`."""
    text = json.dumps(canonical_config(algorithm, scenario, agent, seed), sort_keys=True,
                      separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass(frozen=True)
class Job:
    algorithm: str
    scenario: Scenario
    agent: AgentConfig
    seed: int
    preset: str
    """preset label recorded as a tag (the preset name, ``name-<hash>`` with overrides)"""
    figures: tuple[str, ...]
    """every figure this run belongs to"""

    @cached_property
    def run_key(self) -> str:
        return run_key(self.algorithm, self.scenario, self.agent, self.seed)

    @property
    def grid_point(self) -> dict[str, Any]:
        """``{"M": ..., "P_max": ..., "K": ...}``: the values the figures' x-axes read."""
        return {column: getattr(self.scenario, name) for name, column in GRID_COLUMNS.items()}

    @property
    def name(self) -> str:
        g = self.grid_point
        return f"{self.algorithm}-s{self.seed}-M{g['M']}-P{g['P_max']:g}-K{g['K']}"

    def to_json(self) -> dict[str, Any]:
        return {"run_key": self.run_key, "algorithm": self.algorithm, "seed": self.seed,
                "figures": list(self.figures), "preset": self.preset, **self.grid_point,
                "scenario": self.scenario.to_dict(), "agent": self.agent.to_dict()}


# -- parsing CLI values (the override syntax itself lives in uavdc.overrides) ---------------

def parse_grid(text: str) -> list[Any]:
    """``"10,20,60"`` -> ``[10, 20, 60]``."""
    values = [parse_value(tok.strip()) for tok in text.split(",") if tok.strip()]
    if not values:
        raise ValueError(f"--grid={text!r}: give at least one value, e.g. --grid 10,20,30")
    return values


# -- expansion -------------------------------------------------------------------------------

def _build(make, what: str) -> Any:
    try:
        return make()
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None


def expand_jobs(figures: Sequence[str], preset: str = "paper", *, seeds: int | None = None,
                algorithms: Sequence[str] | None = None, grid: Sequence[Any] | None = None,
                overrides: Mapping[str, Any] | None = None, first_seed: int = 0) -> list[Job]:
    """The job list of ``figures`` under ``preset``: grid x algorithms x seeds
    ``first_seed..first_seed+seeds-1`` (0.. by default: the evaluation seeds of the figures;
    tuning studies start elsewhere, e.g. 100, so they never see the seeds they are judged on).

    ``algorithms`` replaces every figure's own list and its reference heuristics (fig_trajectory
    included); ``grid`` replaces
    the x values of the (single) grid figure asked for; ``overrides`` (``"scenario.f"`` /
    ``"agent.f"`` -> value) change the preset's base configuration. Jobs with the same run key
    are merged, their figures united. Order: figure, grid value, algorithm, seed.
    """
    names = resolve_figures(figures)
    base = get_preset(preset)
    seeds = base.seeds if seeds is None else seeds
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"--seeds={seeds!r}: must be an integer >= 1")
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise ValueError(f"--first-seed={first_seed!r}: must be an integer >= 0")
    if algorithms is not None:
        algorithms, valid = list(dict.fromkeys(algorithms)), ", ".join(sorted(ALGORITHMS))
        if not algorithms:
            raise ValueError(f"--algorithms: give at least one algorithm; valid: {valid}")
        for name in algorithms:
            if name not in ALGORITHMS:
                raise ValueError(f"algorithm={name!r}: unknown algorithm; valid: {valid}")

    overrides = dict(overrides or {})
    scenario, agent = _build(lambda: apply_overrides(base.scenario, base.agent, overrides), "--set")
    label = preset_label(base.name, overrides)

    grid_fields = {FIGURES[n].field for n in names if FIGURES[n].field is not None}
    if grid is not None and len(grid_fields) != 1:
        raise ValueError(f"--grid: needs exactly one grid figure (fig_antenna, fig_power/fig_energy "
                         f"or fig_jain); got {', '.join(names)}")

    jobs: dict[str, Job] = {}
    for fig_name in names:
        fig = FIGURES[fig_name]
        if fig.field is None:
            points = [scenario]
        else:
            values = fig.values(base.name) if grid is None else grid
            field = fig.field
            points = [_build(lambda v=v, field=field: scenario.replace(**{field: coerce_value(Scenario, field, v)}),
                             f"{fig_name} grid {GRID_COLUMNS[field]}={v!r}") for v in values]
        for point in points:
            for algorithm in (algorithms or (*fig.algorithms, *fig.references)):
                check_agent_config(algorithm, agent)       # before any job runs
                for seed in range(first_seed, first_seed + seeds):
                    job = Job(algorithm, point, agent, seed, label, (fig_name,))
                    seen = jobs.get(job.run_key)
                    if seen is not None:
                        merged = set(seen.figures) | {fig_name}
                        job = dataclasses.replace(seen, figures=tuple(f for f in FIGURES if f in merged))
                    jobs[job.run_key] = job
    return list(jobs.values())


# -- schedule --------------------------------------------------------------------------------

OUTPUTS_PER_STEP_UNIT = 300.0
"""branch outputs that cost as much as the rest of a training step (environment, trunk,
replay); fitted to the paper preset's ``train_seconds`` (RLA at K = 10 / 30, ALO at M = 10 / 50)"""
LEARNER_FACTOR = {"fdqn": 1.0, "ddqn": 0.5}
"""per-step cost relative to FDQN: the double DQN has no noisy layers and no prioritised replay
(DDQN-ALO ran at ~0.5x ALO's seconds on the paper grids). A learner of ``uavdc.algorithms.LEARNERS``
without an entry costs ``DEFAULT_LEARNER_FACTOR`` (FDQN's): the estimate only orders the jobs, so a
new learner runs without one, and gets one here once its timings are known (docs/extending.md)"""
DEFAULT_LEARNER_FACTOR = 1.0
"""the per-step factor of a learner missing from ``LEARNER_FACTOR``"""
BEAMFORMER_FACTOR = {"sca": 5.0}
"""per-step cost relative to the others: one SCA + SDR call (~15 ms) is about four training
steps of the default network (README, ``python -m benchmarks.sca_timing``)"""
SHARED_BEAM_HEAD_FACTOR = 1.7
"""per-step cost of a learner with the shared beam head (``alo_plus``: 86 s a paper run against
ALO's 51 s at the 64 x 64 trunk)"""
REFERENCE_STEP_COST = 0.01
"""a heuristic's evaluation step against a training step (a reference run is ~1 s)"""


def training_episodes(job: Job) -> int:
    """Episodes a job trains (0 for a heuristic reference, which only evaluates)."""
    return 0 if get_algorithm(job.algorithm).learner is None else job.agent.episodes


def estimated_cost(job: Job) -> float:
    """Relative wall time of a job, in training steps of a 113-output FDQN head (RLA at K = 20
    costs 1.38 per step): (training + evaluation episodes) x slots x (1 + branch outputs / 300)
    x learner and beamformer factors; a reference costs 0.01 per evaluation step. Only the order matters.

    Branch outputs: distance levels + heading levels + power levels x K, plus codebook beams x K
    for the learners that pick the beams (ALO, DDQN-ALO: 713 at M = 30, K = 20, against RLA's 113)."""
    algorithm, sc = get_algorithm(job.algorithm), job.scenario
    if algorithm.learner is None:
        return REFERENCE_STEP_COST * job.agent.eval_episodes * sc.num_slots
    outputs = sc.distance_levels + sc.heading_levels + sc.power_levels * sc.num_gns
    if BEAMFORMERS[algorithm.beamformer].agent_beams:
        outputs += sc.num_codebook_beams * sc.num_gns
    learner_factor = LEARNER_FACTOR.get(algorithm.learner, DEFAULT_LEARNER_FACTOR)
    per_step = ((1.0 + outputs / OUTPUTS_PER_STEP_UNIT) * learner_factor
                * BEAMFORMER_FACTOR.get(algorithm.beamformer, 1.0))
    if dict(algorithm.agent_overrides).get("beam_head", job.agent.beam_head) == "shared":
        per_step *= SHARED_BEAM_HEAD_FACTOR
    return (job.agent.episodes + job.agent.eval_episodes) * sc.num_slots * per_step


def longest_first(jobs: Iterable[Job]) -> list[Job]:
    """``jobs`` by decreasing :func:`estimated_cost`, ties by name then run key, so the order is
    a function of the job set alone. Workers take jobs in this order: the long ones start
    first and the short ones fill the end, so no worker waits long for the last job."""
    return sorted(jobs, key=lambda j: (-estimated_cost(j), j.name, j.run_key))


def stack_jobs(jobs: Iterable[Job], stack_size: int) -> list[tuple[Job, ...]]:
    """Group ``jobs`` into stacks for the seed-stacked trainer: learning jobs that differ only
    in their seed (same algorithm, scenario, agent configuration and preset), at most
    ``stack_size`` seeds each, in increasing seed order; heuristic references and everything
    with ``stack_size`` 1 stay alone. Stacks come in the order of their first job in
    ``jobs`` (the caller's longest-first schedule: the seeds of a group cost alike)."""
    if isinstance(stack_size, bool) or not isinstance(stack_size, int) or stack_size < 1:
        raise ValueError(f"--stack-size={stack_size!r}: must be an integer >= 1")
    groups: dict[Any, list[Job]] = {}
    for job in jobs:
        learns = stack_size > 1 and get_algorithm(job.algorithm).learner is not None
        key = (job.algorithm, job.scenario, job.agent, job.preset) if learns else ("single", job.run_key)
        groups.setdefault(key, []).append(job)
    stacks = []
    for members in groups.values():
        members = sorted(members, key=lambda j: j.seed)
        stacks += [tuple(members[i:i + stack_size]) for i in range(0, len(members), stack_size)]
    return stacks

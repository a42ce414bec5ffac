"""A sweep is an explicit list of jobs (the figures and grids: docs/model.md section 11).

A :class:`Job` is one training-and-evaluation run: algorithm, scenario, agent configuration and
seed, plus the figures and preset it is recorded under. Its ``run_key`` hashes the whole
configuration (every field, under :data:`RUN_KEY_SCHEMA`) and nothing else (not the figure, not
the preset name), so a configuration that several figures share, such as the default point, is
one job that knows all its figures.

Everything here is pure: building a job list touches neither MLflow nor worker processes, and
every bad input raises ``ValueError`` naming the field and the value before any job starts.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

from uavdc.algorithms import check_agent_config
from uavdc.config import AgentConfig, Scenario, get_preset
from uavdc.overrides import coerce_value, parse_overrides, parse_value

from .figures import FIGURES, GRID_COLUMNS, resolve_figures

__all__ = ["RUN_KEY_SCHEMA", "SCHEMA_VERSION", "SCHEMA_ADDITIONS", "ADOPTABLE_SCHEMAS", "Job", "run_key",
           "canonical_config", "legacy_run_keys", "expand_jobs",
           "valid_algorithms", "parse_value", "parse_overrides", "parse_grid",
           "training_episodes", "estimated_cost", "longest_first"]

RUN_KEY_SCHEMA = 6
"""the version of what a run key hashes (:func:`canonical_config`), hashed with it and recorded
on every run as the tag ``schema_version``. Bump it whenever a Scenario or AgentConfig field is
added, removed or renamed or changes its meaning or unit (tests/test_sweeps.py pins the field
list to it, and :data:`SCHEMA_ADDITIONS` records a bump that only adds fields): runs of another
schema match no job and are not exported, unless a sweep adopts them (:func:`legacy_run_keys`,
:mod:`sweeps.resume`). 1: reading and variant
fields left out at their former values; 2: every field at every value; 3: ``beam_input``,
``beam_loss``, ``warmup_policy``; 4: ``updates_per_step``; 5: ``validation_every``,
``validation_episodes``; 6: ``demo_loss_weight``, ``demo_margin``."""
SCHEMA_VERSION = RUN_KEY_SCHEMA
"""the same number under its older name (the ``schema_version`` tag)"""

SCHEMA_ADDITIONS: dict[int, dict[str, dict[str, Any]]] = {
    4: {"agent": {"updates_per_step": 1}},
    5: {"agent": {"validation_every": 0, "validation_episodes": 5}},
    6: {"agent": {"demo_loss_weight": 0.0, "demo_margin": 0.8}},
}
"""the bumps that only added fields: schema -> section -> field -> the value the code before
the bump computed with (the added field's default, which reproduces the old loop). A job whose
added fields all hold those values is the computation an older schema's run with the rest of
its configuration was; :func:`legacy_run_keys` gives that run's key, so a sweep can adopt it
(:mod:`sweeps.resume`) instead of training it again."""


def _adoptable_schemas() -> tuple[int, ...]:
    first = RUN_KEY_SCHEMA
    while first in SCHEMA_ADDITIONS:                 # the unbroken run of additive bumps up to now
        first -= 1
    return tuple(range(first, RUN_KEY_SCHEMA))


ADOPTABLE_SCHEMAS = _adoptable_schemas()
"""the older schemas whose runs a sweep may adopt: every bump after them, up to the current
one, is in :data:`SCHEMA_ADDITIONS` (empty once a bump that is not additive lands; schema 3
changed what earlier keys hashed, so nothing before it)"""


def canonical_config(algorithm: str, scenario: Scenario, agent: AgentConfig, seed: int) -> dict:
    """What a run's result depends on, as plain JSON data: the schema, the algorithm, the seed
    and every Scenario and AgentConfig field (``to_dict`` writes each one at every value)."""
    return {"schema": RUN_KEY_SCHEMA, "algorithm": algorithm, "seed": seed,
            "scenario": scenario.to_dict(), "agent": agent.to_dict()}


def _digest(config: dict) -> str:
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def run_key(algorithm: str, scenario: Scenario, agent: AgentConfig, seed: int) -> str:
    """sha256 (hex) of the canonical JSON (sorted keys, no whitespace) of
    :func:`canonical_config`."""
    return _digest(canonical_config(algorithm, scenario, agent, seed))


def legacy_run_keys(algorithm: str, scenario: Scenario, agent: AgentConfig, seed: int) -> dict[int, str]:
    """Older schema -> the key this job's run had under it, for each schema of
    :data:`ADOPTABLE_SCHEMAS` whose later bumps' fields the job holds at their earlier values
    (:data:`SCHEMA_ADDITIONS`); a job that sets any of them (two updates per step, say) has no
    run under that schema. Walking back from the current schema, each step drops the fields
    its bump added from the canonical configuration, as the older code wrote it."""
    config = canonical_config(algorithm, scenario, agent, seed)
    keys: dict[int, str] = {}
    for schema in sorted(ADOPTABLE_SCHEMAS, reverse=True):
        for section, fields in SCHEMA_ADDITIONS[schema + 1].items():
            for name, value in fields.items():
                if config[section].pop(name) != value:
                    return keys                                        # nor any older schema
        config["schema"] = schema
        keys[schema] = _digest(config)
    return keys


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

    @cached_property
    def legacy_run_keys(self) -> dict[int, str]:
        """:func:`legacy_run_keys` of this job: older schema -> its key there."""
        return legacy_run_keys(self.algorithm, self.scenario, self.agent, self.seed)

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

def valid_algorithms() -> list[str]:
    """Names in the algorithm registry ``uavdc.algorithms.ALGORITHMS``."""
    from uavdc.algorithms import ALGORITHMS
    return sorted(ALGORITHMS)


def preset_label(preset: str, overrides: Mapping[str, Any]) -> str:
    """The preset name, or ``name-<8 hex>`` when ``--set`` changed its configuration, so runs of
    a modified preset are never exported as if they were the named one."""
    if not overrides:
        return preset
    digest = hashlib.sha256(json.dumps(dict(overrides), sort_keys=True).encode()).hexdigest()
    return f"{preset}-{digest[:8]}"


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
    if seeds is None:
        seeds = base.seeds
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"--seeds={seeds!r}: must be an integer >= 1")
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise ValueError(f"--first-seed={first_seed!r}: must be an integer >= 0")
    if algorithms is not None:
        algorithms = list(dict.fromkeys(algorithms))
        if not algorithms:
            raise ValueError("--algorithms: give at least one algorithm; valid: "
                             + ", ".join(valid_algorithms()))
        valid = valid_algorithms()
        for name in algorithms:
            if name not in valid:
                raise ValueError(f"algorithm={name!r}: unknown algorithm; valid: {', '.join(valid)}")

    overrides = dict(overrides or {})
    scenario_changes = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("scenario.")}
    agent_changes = {k.split(".", 1)[1]: v for k, v in overrides.items() if k.startswith("agent.")}
    scenario = _build(lambda: base.scenario.replace(**scenario_changes), "--set")
    agent = _build(lambda: base.agent.replace(**agent_changes), "--set")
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
ALO's 51 s at the 64 x 64 trunk, tuning round 5)"""
REFERENCE_STEP_COST = 0.01
"""a heuristic's evaluation step against a training step (a reference run is ~1 s)"""


def training_episodes(job: Job) -> int:
    """Episodes a job trains (0 for a heuristic reference, which only evaluates)."""
    from uavdc.algorithms import get_algorithm

    return 0 if get_algorithm(job.algorithm).learner is None else job.agent.episodes


def estimated_cost(job: Job) -> float:
    """Relative wall time of a job, in training steps of a 113-output FDQN head (RLA at K = 20
    costs 1.38 per step): (training + evaluation episodes) x slots x (1 + branch outputs / 300)
    x learner and beamformer factors; a reference costs 0.01 per evaluation step. Only the order matters.

    Branch outputs: distance levels + heading levels + power levels x K, plus codebook beams x K
    for the codebook learners (ALO, DDQN-ALO: 713 at M = 30, K = 20, against RLA's 113)."""
    from uavdc.algorithms import get_algorithm

    algorithm, sc = get_algorithm(job.algorithm), job.scenario
    if algorithm.learner is None:
        return REFERENCE_STEP_COST * job.agent.eval_episodes * sc.num_slots
    outputs = sc.distance_levels + sc.heading_levels + sc.power_levels * sc.num_gns
    if algorithm.beamformer == "codebook":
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

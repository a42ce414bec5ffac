"""The algorithms of the paper and its benchmarks: one registry by name (docs/model.md, section 7,
tabulates each one's outer loop and beamforming).

Everything that names an algorithm reads it from here: the CLI and the training loop (what to
build), the sweeps (which algorithms a figure runs), the reports (labels, legend order, which
algorithms a claim compares). Adding an algorithm is one :class:`Algorithm` line appended to
the tuple that builds :data:`ALGORITHMS` (``docs/extending.md``).

Roles: ``proposal`` (the paper's own algorithms), ``benchmark`` (what the paper compares them
with), ``reference`` (heuristics that do not train, not in the paper; drawn grey and dashed),
``extra`` (our variants, run by name and never part of the paper's claims; one marked
``figure_line``, ``alo_plus``, is drawn as an extra labelled line in every comparison figure).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from .beamforming import BEAMFORMERS  # the beamformer registry: name -> rule

__all__ = ["Algorithm", "ALGORITHMS", "ROLES", "BEAMFORMERS", "LEARNERS", "PAPER_ALGORITHMS",
           "PROPOSALS", "BENCHMARKS", "REFERENCE_ALGORITHMS", "EXTRA_ALGORITHMS", "FIGURE_EXTRAS",
           "FIGURE_ALGORITHMS",
           "ALGORITHM_ORDER", "get_algorithm", "check_agent_config", "algorithm_label", "order_algorithms",
           "algorithms_with_role"]

ROLES = ("proposal", "benchmark", "extra", "reference")
"""an algorithm's part in the comparisons; also the rank of its group in tables and legends"""
LEARNERS = ("fdqn", "ddqn")
"""outer-loop learners (``uavdc.agents``); ``None`` is a heuristic policy"""


@dataclass(frozen=True)
class Algorithm:
    name: str
    """registry key: CLI ``--algorithm``, the ``algorithm`` column of every table"""
    beamformer: str
    """the env's beamformer: mmse | sca | codebook | fixed"""
    learner: str | None
    """fdqn | ddqn, or None for a heuristic policy"""
    policy: str | None = None
    """heuristic policy name (``uavdc.policies``) when ``learner`` is None"""
    label: str = ""
    """name in figures and tables (the ``name`` if empty)"""
    role: str = "extra"
    """proposal | benchmark | extra | reference (see the module docstring)"""
    agent_overrides: tuple[tuple[str, object], ...] = ()
    """AgentConfig fields this algorithm sets on top of the run's agent config (our learner
    variants, docs/agents.md)"""
    figure_line: bool = False
    """an ``extra`` drawn as one more labelled line in every comparison figure of the paper
    (``FIGURE_EXTRAS``); never part of the paper's claims"""

    def __post_init__(self) -> None:
        if self.beamformer not in BEAMFORMERS:
            raise ValueError(f"Algorithm {self.name!r}: beamformer={self.beamformer!r}; "
                             f"valid: {', '.join(BEAMFORMERS)}")
        if self.learner is not None and self.learner not in LEARNERS:
            raise ValueError(f"Algorithm {self.name!r}: learner={self.learner!r}; "
                             f"valid: {', '.join(LEARNERS)} or None")
        if (self.learner is None) == (self.policy is None):
            raise ValueError(f"Algorithm {self.name!r}: learner={self.learner!r}, "
                             f"policy={self.policy!r}; give exactly one of them")
        if self.role not in ROLES:
            raise ValueError(f"Algorithm {self.name!r}: role={self.role!r}; "
                             f"valid: {', '.join(ROLES)}")
        if self.figure_line and self.role != "extra":
            raise ValueError(f"Algorithm {self.name!r}: figure_line=True is for role 'extra' "
                             f"(the paper's own lines are drawn anyway), got role={self.role!r}")
        if not self.label:
            object.__setattr__(self, "label", self.name)


ALGORITHMS: dict[str, Algorithm] = {a.name: a for a in (
    Algorithm("rla", "mmse", "fdqn", label="RLA", role="proposal"),
    Algorithm("rla_sca", "sca", "fdqn", label="RLA (SCA)", role="extra"),
    Algorithm("alo", "codebook", "fdqn", label="ALO", role="proposal"),
    Algorithm("ddqn_alo", "codebook", "ddqn", label="DDQN-ALO", role="benchmark"),
    Algorithm("fbs", "fixed", "fdqn", label="FBS", role="benchmark"),
    Algorithm("greedy", "mmse", None, policy="greedy", label="greedy (ref.)", role="reference"),
    Algorithm("random", "mmse", None, policy="random", label="random (ref.)", role="reference"),
    Algorithm("greedy_codebook", "codebook", None, policy="greedy_codebook", label="greedy-CB (ref.)",
              role="reference"),
    # append new algorithms here, one line each (role "extra" for our own variants)
    Algorithm("alo_vdn", "codebook", "fdqn", label="ALO-VDN (ours)",
              agent_overrides=(("q_decomposition", "vdn"),)),
    # ALO with beam branches that learn, drawn beside the paper's lines in every comparison
    # figure: a beam head shared across GNs with per-GN credit, which reads each GN's observed
    # strongest beam as a one-hot and learns only from GNs that transmitted, its noisy layers'
    # scales floored at 0.5, warmed up on the greedy_codebook reference's flights instead of
    # uniform actions (docs/agents.md; its tuning: results/tuning/README.md)
    Algorithm("alo_plus", "codebook", "fdqn", label="ALO+ (ours)", figure_line=True,
              agent_overrides=(("beam_head", "shared"), ("beam_credit", "per_gn"), ("noisy_sigma_floor", 0.5),
                               ("beam_input", "onehot"), ("beam_loss", "transmitting"),
                               ("warmup_policy", "greedy_codebook"))),
    # RLA with four updates per environment step (a replay ratio of 4) and model selection: every
    # 10 episodes the greedy policy plays 10 validation episodes and the best network is the
    # one evaluated (docs/agents.md; its tuning: results/tuning/README.md)
    Algorithm("rla_plus", "mmse", "fdqn", label="RLA+ (ours)",
              agent_overrides=(("updates_per_step", 4), ("validation_every", 10),
                               ("validation_episodes", 10))),
)}


def algorithms_with_role(*roles: str) -> tuple[str, ...]:
    """Names of the registered algorithms whose role is one of ``roles``, in registry order."""
    bad = [r for r in roles if r not in ROLES]
    if bad:
        raise ValueError(f"role={bad[0]!r}: unknown; valid: {', '.join(ROLES)}")
    return tuple(name for name, a in ALGORITHMS.items() if a.role in roles)


PROPOSALS = algorithms_with_role("proposal")
"""the paper's proposals: ("rla", "alo")"""
BENCHMARKS = algorithms_with_role("benchmark")
"""the paper's benchmarks: ("ddqn_alo", "fbs")"""
PAPER_ALGORITHMS = algorithms_with_role("proposal", "benchmark")
"""the four algorithms every comparison figure of the paper shows"""
REFERENCE_ALGORITHMS = algorithms_with_role("reference")
"""heuristic references run beside them (no training: a run is its evaluation, ~1 s)"""
EXTRA_ALGORITHMS = algorithms_with_role("extra")
"""our variants, run by name"""
FIGURE_EXTRAS = tuple(name for name in EXTRA_ALGORITHMS if ALGORITHMS[name].figure_line)
"""our variants drawn as extra, labelled lines in every comparison figure: ("alo_plus",)"""
FIGURE_ALGORITHMS = PAPER_ALGORITHMS + FIGURE_EXTRAS
"""the learners every comparison figure runs: the paper's four, then our extra lines"""
_ORDER_RANK = {"proposal": 0, "extra": 0, "benchmark": 1, "reference": 2}
ALGORITHM_ORDER = tuple(sorted(ALGORITHMS, key=lambda n: _ORDER_RANK[ALGORITHMS[n].role]))
"""legend and table order: proposals and extras in registry order, then benchmarks, then
references (``sorted`` is stable), so an appended variant lands before the benchmarks"""


def check_agent_config(name: str, agent) -> None:
    """Refuse, before any work, an agent configuration that algorithm ``name`` cannot train
    once its own overrides are applied (the variants' preconditions: ``beam_input='onehot'``
    needs the shared beam head, ``beam_loss='transmitting'`` the per-GN beam credit, both the
    codebook's beam branches). ``ValueError`` naming the field and the algorithm."""
    algorithm = get_algorithm(name)
    if algorithm.learner is None:
        return                                               # a heuristic trains nothing
    cfg = agent.replace(**dict(algorithm.agent_overrides)) if algorithm.agent_overrides else agent
    cfg.check_variants(beam_branches=BEAMFORMERS[algorithm.beamformer].agent_beams, what=f"algorithm {name!r}")


def get_algorithm(name: str) -> Algorithm:
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"algorithm={name!r}: unknown; valid: {sorted(ALGORITHMS)}") from None


def algorithm_label(name: str) -> str:
    """Display label of an algorithm key (``ddqn_alo`` -> ``DDQN-ALO``); unknown keys as is."""
    algorithm = ALGORITHMS.get(name)
    return algorithm.label if algorithm else name


def order_algorithms(names: Iterable[str]) -> list[str]:
    """Distinct ``names`` in :data:`ALGORITHM_ORDER`, unknown ones after, alphabetically."""
    names = list(dict.fromkeys(names))
    known = [a for a in ALGORITHM_ORDER if a in names]
    return known + sorted(a for a in names if a not in ALGORITHM_ORDER)

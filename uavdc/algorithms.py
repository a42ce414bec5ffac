"""The algorithms of the paper and its benchmarks, one registry by name (DESIGN.md section 3).

| name      | outer loop                           | beamforming                       |
|-----------|--------------------------------------|-----------------------------------|
| rla       | FDQN                                 | inner loop, closed-form MMSE      |
| rla_sca   | FDQN                                 | inner loop, the paper's SCA-SDR   |
| alo       | FDQN with K codebook branches        | DFT codebook index per GN         |
| ddqn_alo  | double DQN, epsilon-greedy, uniform  | DFT codebook index per GN         |
| fbs       | FDQN                                 | fixed geometric beams             |
| random    | uniform random actions (reference)   | MMSE                              |
| greedy    | nearest unserved GN, full power      | MMSE                              |
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Algorithm", "ALGORITHMS", "PAPER_ALGORITHMS", "get_algorithm"]


@dataclass(frozen=True)
class Algorithm:
    name: str
    beamformer: str  # the env's beamformer: mmse | sca | codebook | fixed
    learner: str | None  # fdqn | ddqn | None for a heuristic policy
    policy: str | None = None  # heuristic policy name when learner is None
    label: str = ""  # name in figures


ALGORITHMS: dict[str, Algorithm] = {
    "rla": Algorithm("rla", "mmse", "fdqn", label="RLA"),
    "rla_sca": Algorithm("rla_sca", "sca", "fdqn", label="RLA (SCA inner loop)"),
    "alo": Algorithm("alo", "codebook", "fdqn", label="ALO"),
    "ddqn_alo": Algorithm("ddqn_alo", "codebook", "ddqn", label="DDQN-ALO"),
    "fbs": Algorithm("fbs", "fixed", "fdqn", label="FBS"),
    "random": Algorithm("random", "mmse", None, policy="random", label="random (ref.)"),
    "greedy": Algorithm("greedy", "mmse", None, policy="greedy", label="greedy (ref.)"),
}

PAPER_ALGORITHMS = ("rla", "alo", "ddqn_alo", "fbs")


def get_algorithm(name: str) -> Algorithm:
    try:
        return ALGORITHMS[name]
    except KeyError:
        raise ValueError(f"algorithm={name!r}: unknown; valid: {sorted(ALGORITHMS)}") from None

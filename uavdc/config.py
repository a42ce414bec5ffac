"""Configuration as data: the scenario (the paper's system model) and the agent.

Every field carries its unit and its source. ``Scenario`` and ``AgentConfig`` are frozen
dataclasses validated at construction: a bad value raises ``ValueError`` naming the field and
the value, before any work starts. Nothing downstream re-checks.

A :class:`Preset` bundles one scenario, one agent configuration and a default number of seeds;
``PRESETS`` holds the named instances ``smoke``, ``quick`` and ``paper``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Scenario", "AgentConfig", "Preset", "PRESETS", "get_preset", "OBSERVATION_MODES",
           "SLOT_TIMINGS", "FIXED_BEAMS"]

OBSERVATION_MODES = ("summary", "full", "compact")
"""the environment's observation vectors (``uavdc.env.DataCollectionEnv``, docs/readings.md)"""
SLOT_TIMINGS = ("move_then_transmit", "transmit_then_move")
"""what a slot does first (docs/readings.md): fly, then transmit on fresh fading at q[n]; or
Algorithm 1 literally: transmit at q[n] on the observed channel, then fly"""
FIXED_BEAMS = ("geometric", "codebook_geometric")
"""FBS's beams (docs/readings.md): steered exactly at each GN's geometric direction from the
transmitting position (an oracle of the slot's geometry); or the DFT beam nearest the geometric
direction seen from the position the agent observed"""


def _fail(name: str, value: Any, why: str) -> None:
    raise ValueError(f"{name}={value!r}: {why}")


def _check_int(obj: Any, name: str, minimum: int) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int):
        _fail(name, value, "must be an integer")
    if value < minimum:
        _fail(name, value, f"must be >= {minimum}")


def _check_real(obj: Any, name: str, *, positive: bool = False, nonnegative: bool = False) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(name, value, "must be a real number")
    if not math.isfinite(value):
        _fail(name, value, "must be finite")
    if positive and value <= 0:
        _fail(name, value, "must be > 0")
    if nonnegative and value < 0:
        _fail(name, value, "must be >= 0")


@dataclass(frozen=True)
class Scenario:
    """The system model of Section II. Defaults are the paper's values where it gives them,
    ours where it is silent; docs/model.md, section 8, lists each with its source."""

    area: float = 1000.0
    """side of the square flying region [m] (paper)"""
    num_gns: int = 20
    """K, number of ground nodes, fixed and uniform in the area (paper)"""
    num_antennas: int = 30
    """M, UAV receive antennas, half-wavelength ULA (paper)"""
    altitude: float = 50.0
    """H, UAV flying altitude [m] (paper)"""
    num_slots: int = 30
    """N, time slots per episode (paper)"""
    bandwidth: float = 80e6
    """B, system bandwidth [Hz] (paper)"""
    v_min: float = 5.0
    """V_min, minimum UAV speed [m/s] (paper)"""
    v_max: float = 17.0
    """V_max, maximum UAV speed [m/s] (paper)"""
    mission_time: float = 300.0
    """T, mission duration [s]; slot length tau = T / N (ours)"""
    a_max: float = 3.0
    """a_max, maximum UAV acceleration [m/s^2] (ours)"""
    start_x: float = 0.0
    """x of the start position q[1] [m] (ours: the (0, 0) corner)"""
    start_y: float = 0.0
    """y of the start position q[1] [m]"""
    beta0_db: float = -60.0
    """beta_0, large-scale gain at 1 m [dB] (ours)"""
    pathloss_exponent: float = 2.2
    """alpha, path-loss exponent, chi = beta_0 d^-alpha with d the 3-D distance (ours)"""
    num_paths: int = 4
    """C, multipath components per GN (ours)"""
    aoa_spread_deg: float = 15.0
    """paths 2..C arrive at the geometric AoA + U(-spread, spread) [deg] (ours)"""
    noise_psd_dbm_hz: float = -174.0
    """thermal noise density [dBm/Hz] (ours)"""
    noise_figure_db: float = 7.0
    """receiver noise figure [dB] (ours)"""
    p_max: float = 0.1
    """P_max, GN transmit power cap [W] (ours: 20 dBm)"""
    coverage_radius: float = 200.0
    """d_th, a GN is scheduled iff its 3-D distance to the UAV is <= d_th [m] (ours)"""
    fairness_floor: float = 0.0
    """D_th, per-GN data floor of constraint (8) [bit]; reported, not enforced (ours)"""
    distance_levels: int = 5
    """discrete flight distances per slot, evenly from V_min*tau to V_max*tau (ours)"""
    heading_levels: int = 8
    """discrete headings per slot, evenly over 360 deg (ours: every 45 deg)"""
    power_levels: int = 5
    """G, discrete power levels g/(G-1) * P_max, g = 0..G-1; level 0 is silent (ours)"""
    codebook_size: int = 0
    """DFT codebook size for ALO; 0 means M beams (ours)"""
    coverage_bonus: float = 1.0
    """omega, reward per GN scheduled at least once so far (ours)"""
    out_penalty: float = 10.0
    """P_out, reward penalty for a move that would leave the area (ours)"""
    slot_timing: str = "move_then_transmit"
    """order within a slot, one of SLOT_TIMINGS: ``move_then_transmit`` (fly q[n-1] -> q[n],
    redraw the fading, transmit at q[n]) or ``transmit_then_move`` (Algorithm 1 read literally:
    transmit at q[n] on the channel H[n] the observation holds, then fly) (ours; docs/readings.md)"""
    fixed_beams: str = "geometric"
    """FBS's beams, one of FIXED_BEAMS: ``geometric`` (exact geometric direction from the
    transmitting position) or ``codebook_geometric`` (the DFT beam nearest the geometric
    direction from the observed position) (ours; docs/readings.md)"""

    def __post_init__(self) -> None:
        for name in ("num_gns", "num_antennas", "num_slots", "num_paths"):
            _check_int(self, name, 1)
        _check_int(self, "distance_levels", 1)
        _check_int(self, "heading_levels", 1)
        _check_int(self, "power_levels", 2)
        _check_int(self, "codebook_size", 0)
        for name in ("area", "bandwidth", "v_min", "v_max", "mission_time", "a_max",
                     "p_max", "coverage_radius", "pathloss_exponent"):
            _check_real(self, name, positive=True)
        for name in ("altitude", "aoa_spread_deg", "fairness_floor", "coverage_bonus", "out_penalty"):
            _check_real(self, name, nonnegative=True)
        for name in ("beta0_db", "noise_psd_dbm_hz", "noise_figure_db", "start_x", "start_y"):
            _check_real(self, name)
        if self.v_min > self.v_max:
            _fail("v_min", self.v_min, f"must be <= v_max={self.v_max}")
        for name in ("start_x", "start_y"):
            value = getattr(self, name)
            if not 0.0 <= value <= self.area:
                _fail(name, value, f"must lie in [0, area={self.area}]")
        # The movement projection (uavdc.geometry) needs a feasible velocity to exist in every
        # state: any heading reachable from any admissible velocity (a_max*tau >= V_max + V_min),
        # and room for one slot at V_min towards the far side of the area from anywhere.
        if self.a_max * self.tau < self.v_max + self.v_min:
            _fail("a_max", self.a_max, f"a_max*tau={self.a_max * self.tau:g} m/s must be >= "
                  f"v_max+v_min={self.v_max + self.v_min:g} m/s so every heading stays reachable")
        if self.v_min * self.tau > self.area / 2:
            _fail("area", self.area, f"must be >= 2*v_min*tau={2 * self.v_min * self.tau:g} m")
        if self.aoa_spread_deg > 90:
            _fail("aoa_spread_deg", self.aoa_spread_deg, "must be <= 90")
        if self.slot_timing not in SLOT_TIMINGS:
            _fail("slot_timing", self.slot_timing, f"must be one of {SLOT_TIMINGS}")
        if self.fixed_beams not in FIXED_BEAMS:
            _fail("fixed_beams", self.fixed_beams, f"must be one of {FIXED_BEAMS}")

    # -- derived quantities --------------------------------------------------------------
    @property
    def tau(self) -> float:
        """slot length [s]"""
        return self.mission_time / self.num_slots

    @property
    def noise_power(self) -> float:
        """sigma^2 [W]: kTB plus the noise figure"""
        dbm = self.noise_psd_dbm_hz + 10.0 * math.log10(self.bandwidth) + self.noise_figure_db
        return 10.0 ** ((dbm - 30.0) / 10.0)

    @property
    def beta0(self) -> float:
        """beta_0 as a linear power gain"""
        return 10.0 ** (self.beta0_db / 10.0)

    @property
    def num_codebook_beams(self) -> int:
        return self.codebook_size or self.num_antennas

    @property
    def reference_volume(self) -> float:
        """D_ref [bit]: what one GN delivers in one slot at distance d_th, full power, no
        interference, with the expected array gain M (E||h||^2 = M chi). Scales the reward."""
        chi = self.beta0 * self.coverage_radius ** (-self.pathloss_exponent)
        snr = self.p_max * chi * self.num_antennas / self.noise_power
        return self.tau * self.bandwidth * math.log2(1.0 + snr)

    def replace(self, **changes: Any) -> "Scenario":
        """A validated copy with ``changes`` applied (unknown fields are an error)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown scenario field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class AgentConfig:
    """Outer-loop learner and training budget (docs/model.md, section 9)."""

    episodes: int = 500
    """E_max, training episodes"""
    hidden: tuple[int, int] = (256, 256)
    """widths of the two hidden ReLU layers of the shared trunk"""
    lr: float = 5e-4
    """Adam learning rate (paper)"""
    gamma: float = 0.9
    """discount factor (paper)"""
    batch_size: int = 64
    """minibatch size of one update"""
    buffer_capacity: int = 100_000
    """replay capacity [transitions]"""
    learning_starts: int = 0
    """transitions collected before the first update; 0 means 2% of the training steps
    (E_max * N / 50), at least one episode (N): 300 for the paper budget (tuned on seeds
    100-103, never the evaluation seeds; results/tuning/)"""
    random_warmup: bool = True
    """act uniformly at random (every branch) until ``learning_starts`` transitions are stored,
    as Stable-Baselines3's DQN does. False: the untrained network acts, whose noisy-net argmax
    is nearly deterministic, so the first replay holds one trajectory over and over (on tuning
    seed 100 RLA then never left a 112 Gbit policy; with the warm-up: 507 Gbit)"""
    reward_scale: float = 1.0
    """the learner stores ``reward_scale * r``: the same optimal policy, Q-values on another
    scale (what the Huber loss's unit threshold and Adam see); histories report r itself"""
    train_every: int = 1
    """environment steps between updates (1: one update per step, Algorithm 1)"""
    target_update_interval: int = 10
    """updates between soft target updates (paper: 10)"""
    target_tau: float = 0.05
    """soft target update rate, theta' <- tau*theta + (1-tau)*theta' (paper: 0.05)"""
    noisy_sigma0: float = 0.5
    """initial noise scale sigma_0 of the factorised-Gaussian noisy layers"""
    per_alpha: float = 0.6
    """prioritisation exponent of prioritised replay"""
    per_beta0: float = 0.4
    """initial importance-sampling exponent, annealed linearly to 1 over training"""
    per_eps: float = 1e-6
    """added to |TD error| so no transition gets priority 0"""
    eps_start: float = 1.0
    """DDQN epsilon-greedy: initial epsilon"""
    eps_end: float = 0.05
    """DDQN epsilon-greedy: final epsilon"""
    eps_decay_fraction: float = 0.5
    """DDQN epsilon-greedy: fraction of training steps over which epsilon decays linearly"""
    grad_clip: float = 10.0
    """max global gradient norm per update"""
    eval_episodes: int = 10
    """greedy evaluation episodes on fresh fading after training"""
    observation: str = "summary"
    """one of OBSERVATION_MODES: 'summary' (per-GN large-scale features), 'full' (summary +
    Re/Im of the M x K channel), 'compact' (summary + per-GN gain, strongest DFT beam and its
    share of the observed channel)"""
    torch_threads: int = 1
    """torch intra-op threads per run (results must not depend on machine load)"""

    def __post_init__(self) -> None:
        for name in ("episodes", "batch_size", "buffer_capacity", "train_every",
                     "target_update_interval", "eval_episodes", "torch_threads"):
            _check_int(self, name, 1)
        _check_int(self, "learning_starts", 0)
        if (not isinstance(self.hidden, tuple) or len(self.hidden) != 2
                or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.hidden)):
            _fail("hidden", self.hidden, "must be a tuple of two positive integers")
        for name in ("lr", "grad_clip", "reward_scale"):
            _check_real(self, name, positive=True)
        if not isinstance(self.random_warmup, bool):
            _fail("random_warmup", self.random_warmup, "must be true or false")
        for name in ("noisy_sigma0", "per_alpha", "per_eps"):
            _check_real(self, name, nonnegative=True)
        for name in ("gamma", "target_tau", "per_beta0", "eps_start", "eps_end", "eps_decay_fraction"):
            _check_real(self, name)
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                _fail(name, value, "must lie in [0, 1]")
        if self.target_tau == 0:
            _fail("target_tau", self.target_tau, "must be > 0")
        if self.observation not in OBSERVATION_MODES:
            _fail("observation", self.observation, f"must be one of {OBSERVATION_MODES}")

    def replace(self, **changes: Any) -> "AgentConfig":
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown agent field(s): {sorted(unknown)}")
        if "hidden" in changes and isinstance(changes["hidden"], list):
            changes["hidden"] = tuple(changes["hidden"])
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        return out


@dataclass(frozen=True)
class Preset:
    """A named scenario + agent budget + default seed count."""

    name: str
    scenario: Scenario = field(default_factory=Scenario)
    agent: AgentConfig = field(default_factory=AgentConfig)
    seeds: int = 10


PRESETS: dict[str, Preset] = {
    # seconds per run: for tests and CI
    "smoke": Preset(
        "smoke",
        Scenario(num_slots=10, mission_time=100.0),
        AgentConfig(episodes=3, hidden=(64, 64), batch_size=16, eval_episodes=2,
                    buffer_capacity=5_000),
        seeds=2,
    ),
    # minutes for a whole figure on 2 cores
    "quick": Preset("quick", Scenario(), AgentConfig(episodes=60, eval_episodes=5), seeds=3),
    # the paper: E_max = 500, the defaults of docs/model.md, 10 seeds
    "paper": Preset("paper", Scenario(), AgentConfig(), seeds=10),
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"preset={name!r}: unknown preset; valid: {sorted(PRESETS)}") from None

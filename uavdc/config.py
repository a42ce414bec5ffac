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

import numpy as np

from .channel import CHANNELS

__all__ = ["Scenario", "AgentConfig", "Preset", "PRESETS", "get_preset", "OBSERVATION_MODES",
           "Range", "SCENARIO_RANGES", "AGENT_RANGES", "MAX_PEAK_SNR_DB", "MIN_REFERENCE_SNR_DB",
           "SLOT_TIMINGS", "FIXED_BEAMS", "check_count"]

OBSERVATION_MODES = ("summary", "full", "compact")
Q_DECOMPOSITIONS = ("branch_mean", "vdn")
BEAM_HEADS = ("per_branch", "shared")
BEAM_CREDITS = ("joint", "per_gn")
BEAM_INPUTS = ("features", "onehot")
WARMUP_POLICIES = ("uniform", "greedy", "greedy_codebook")
BEAM_LOSSES = ("all", "transmitting")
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


def check_count(name: str, value: Any, minimum: int) -> int:
    """``int(value)`` for an integer (Python or numpy, not ``bool``) >= ``minimum``; otherwise
    ``ValueError`` naming ``name`` and ``value``. The check of every count argument (seeds,
    episodes, copies, sizes) outside the dataclasses."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        _fail(name, value, f"must be an integer >= {minimum}")
    return int(value)


@dataclass(frozen=True)
class Range:
    """The admissible values of a numeric field: ``[lo, hi]``, each end open or closed. Its
    text, e.g. ``(0, 100]``, is what the field's docstring quotes (tests/test_validation.py
    checks that they agree)."""

    lo: float
    hi: float
    lo_open: bool = False
    hi_open: bool = False
    unit: str = ""

    def __str__(self) -> str:
        return (f"{'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
                + (f" {self.unit}" if self.unit else ""))

    def check(self, name: str, value: Any, *, integer: bool = False) -> None:
        """``ValueError`` naming ``name`` and ``value`` unless ``value`` is a number in range
        (an ``int`` when ``integer``; ``bool`` is neither)."""
        if isinstance(value, bool) or not isinstance(value, int if integer else (int, float)):
            _fail(name, value, "must be an integer" if integer else "must be a real number")
        if not math.isfinite(value):
            _fail(name, value, "must be finite")
        unit = f" {self.unit}" if self.unit else ""
        if value < self.lo or (self.lo_open and value == self.lo):
            _fail(name, value, f"must be {'>' if self.lo_open else '>='} {self.lo:g}{unit} (range {self})")
        if value > self.hi or (self.hi_open and value == self.hi):
            _fail(name, value, f"must be {'<' if self.hi_open else '<='} {self.hi:g}{unit} (range {self})")


def _db(x: float) -> str:
    """A linear power ratio in dB for messages."""
    return f"{10.0 * math.log10(x):.1f}" if math.isfinite(x) and x > 0 else repr(x)


def _check_ranges(obj: Any, ranges: dict[str, Range]) -> None:
    types = {f.name: str(f.type) for f in dataclasses.fields(obj)}
    for name, rng in ranges.items():
        rng.check(name, getattr(obj, name), integer=types[name] == "int")


def _check_choices(obj: Any, choices: dict[str, tuple[str, ...]]) -> None:
    for name, valid in choices.items():
        if getattr(obj, name) not in valid:
            _fail(name, getattr(obj, name), f"must be one of {valid}")


def _replace(obj: Any, section: str, changes: dict[str, Any]) -> Any:
    """A validated copy of the dataclass ``obj`` with ``changes`` (unknown fields are an error)."""
    unknown = set(changes) - {f.name for f in dataclasses.fields(obj)}
    if unknown:
        raise ValueError(f"unknown {section} field(s): {sorted(unknown)}")
    return dataclasses.replace(obj, **changes)


SCENARIO_RANGES: dict[str, Range] = {
    "area": Range(1.0, 1e5, unit="m"),
    "num_gns": Range(1, 1000),
    "num_antennas": Range(1, 1024),
    "altitude": Range(1.0, 1e4, unit="m"),
    "num_slots": Range(1, 10_000),
    "bandwidth": Range(1e3, 1e11, unit="Hz"),
    "v_min": Range(0.0, 200.0, lo_open=True, unit="m/s"),
    "v_max": Range(0.0, 200.0, lo_open=True, unit="m/s"),
    "mission_time": Range(0.0, 1e6, lo_open=True, unit="s"),
    "a_max": Range(0.0, 1000.0, lo_open=True, unit="m/s^2"),
    "beta0_db": Range(-200.0, 0.0, unit="dB"),
    "pathloss_exponent": Range(1.0, 8.0),
    "num_paths": Range(1, 64),
    "aoa_spread_deg": Range(0.0, 90.0, unit="deg"),
    "noise_psd_dbm_hz": Range(-200.0, -100.0, unit="dBm/Hz"),
    "noise_figure_db": Range(0.0, 30.0, unit="dB"),
    "p_max": Range(0.0, 100.0, lo_open=True, unit="W"),
    "coverage_radius": Range(0.0, 1e5, lo_open=True, unit="m"),
    "fairness_floor": Range(0.0, 1e18, unit="bit"),
    "distance_levels": Range(1, 100),
    "heading_levels": Range(1, 360),
    "power_levels": Range(2, 101),
    "codebook_size": Range(0, 4096),
    "coverage_bonus": Range(0.0, 1e6),
    "out_penalty": Range(0.0, 1e6),
}
"""the documented range of every numeric Scenario field (``start_x``, ``start_y``: [0, area])"""

MAX_PEAK_SNR_DB = 130.0
"""upper bound on :attr:`Scenario.peak_snr` [dB]. The MMSE receiver solves with
R = sigma^2 I + sum_j P_j h_j h_j^H, whose condition number is about 1 + the array SNR; in
float64 the SINR it reaches is exact to 1e-13 at 80 dB per antenna, 1e-5 at 120 dB, and off by
4 % at 140 dB (10 dB more and it is garbage: without this bound p_max=1e200 gives SDC 0)"""
MIN_REFERENCE_SNR_DB = -90.0
"""lower bound on :attr:`Scenario.reference_snr` [dB]: D_ref, the reward's unit, is
tau B log2(1 + that SNR); below -90 dB 1 + SNR keeps fewer than 7 significant digits of SNR in
float64 (at about -157 dB it rounds to 1 and D_ref to 0), and no GN at the coverage edge is
heard anyway"""


@dataclass(frozen=True)
class Scenario:
    """The system model of Section II. Defaults are the paper's values where it gives them,
    ours where it is silent; docs/model.md, section 8, lists each with its source."""

    area: float = 1000.0
    """L, side of the square flying region [m], range [1, 100000] (paper)"""
    num_gns: int = 20
    """K, number of ground nodes, fixed and uniform in the area, range [1, 1000] (paper)"""
    num_antennas: int = 30
    """M, UAV receive antennas, half-wavelength ULA, range [1, 1024] (paper)"""
    altitude: float = 50.0
    """H, UAV flying altitude [m], range [1, 10000]: at least the 1 m where beta_0 is defined, so
    chi <= beta_0 stays finite (paper)"""
    num_slots: int = 30
    """N, time slots per episode, range [1, 10000] (paper)"""
    bandwidth: float = 80e6
    """B, system bandwidth [Hz], range [1000, 1e+11] (paper)"""
    v_min: float = 5.0
    """V_min, minimum UAV speed [m/s], range (0, 200], <= v_max (paper)"""
    v_max: float = 17.0
    """V_max, maximum UAV speed [m/s], range (0, 200] (paper)"""
    mission_time: float = 300.0
    """T, mission duration [s], range (0, 1e+06]; slot length tau = T / N (ours)"""
    a_max: float = 3.0
    """a_max, maximum UAV acceleration [m/s^2], range (0, 1000], with a_max tau >= V_max + V_min (ours)"""
    start_x: float = 0.0
    """x of the start position q[1], every episode [m], range [0, area] (ours: the (0, 0) corner)"""
    start_y: float = 0.0
    """y of the start position q[1], every episode [m], range [0, area] (ours: the (0, 0) corner)"""
    beta0_db: float = -60.0
    """beta_0, large-scale gain at 1 m [dB], range [-200, 0] (ours: common in UAV papers)"""
    pathloss_exponent: float = 2.2
    """alpha, path-loss exponent, chi = beta_0 d^-alpha with d the 3-D distance, range [1, 8]
    (ours: common in UAV papers)"""
    num_paths: int = 4
    """C, multipath components per GN, range [1, 64] (ours)"""
    aoa_spread_deg: float = 15.0
    """paths 2..C arrive at the geometric AoA + U(-spread, spread) [deg], range [0, 90] (ours)"""
    noise_psd_dbm_hz: float = -174.0
    """thermal noise density [dBm/Hz], range [-200, -100] (ours; -174 is kT at 290 K)"""
    noise_figure_db: float = 7.0
    """receiver noise figure [dB], range [0, 30] (ours)"""
    p_max: float = 0.1
    """P_max, GN transmit power cap [W], range (0, 100] (ours: 20 dBm)"""
    coverage_radius: float = 200.0
    """d_th, a GN is scheduled iff its 3-D distance to the UAV is <= d_th [m], range (0, 100000],
    > altitude (else no GN is ever scheduled) (ours)"""
    fairness_floor: float = 0.0
    """D_th, per-GN data floor of constraint (8) [bit], range [0, 1e+18]; reported, not enforced (ours)"""
    distance_levels: int = 5
    """discrete flight distances per slot, evenly from V_min*tau to V_max*tau, range [1, 100] (ours)"""
    heading_levels: int = 8
    """discrete headings per slot, evenly over 360 deg, range [1, 360] (ours: every 45 deg)"""
    power_levels: int = 5
    """G, discrete power levels g/(G-1) * P_max, g = 0..G-1; level 0 is silent, range [2, 101] (ours)"""
    codebook_size: int = 0
    """|W|, number of beams of the DFT receive codebook (the beams the codebook learners and
    ``greedy_codebook`` pick from); 0 means M beams, range [0, 4096] (ours)"""
    coverage_bonus: float = 1.0
    """omega, reward per GN scheduled at least once so far [D_ref units], range [0, 1e+06]
    (ours; tuning studies results/tuning/omega*)"""
    out_penalty: float = 10.0
    """P_out, reward penalty for a move that would leave the area [D_ref units], range [0, 1e+06] (ours)"""
    slot_timing: str = "transmit_then_move"
    """order within a slot, one of SLOT_TIMINGS: ``transmit_then_move`` (Algorithm 1 read
    literally: transmit at q[n] on the channel H[n] the observation holds, then fly) or
    ``move_then_transmit`` (fly q[n-1] -> q[n], redraw the fading, transmit at q[n]) (ours: a
    reading of Algorithm 1, chosen on tuning seeds 100-105, results/tuning/readings and final;
    docs/readings.md)"""
    fixed_beams: str = "geometric"
    """FBS's beams, one of FIXED_BEAMS: ``geometric`` (exact geometric direction from the
    transmitting position) or ``codebook_geometric`` (the DFT beam nearest the geometric
    direction from the observed position) (ours; docs/readings.md)"""
    channel_model: str = "multipath"
    """the channel model, a key of ``uavdc.channel.CHANNELS``: ``multipath`` is eq. (3) (paper);
    others are registered with ``uavdc.channel.register_channel`` (docs/extending.md)"""

    def __post_init__(self) -> None:
        _check_ranges(self, SCENARIO_RANGES)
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
        if self.coverage_radius <= self.altitude:
            _fail("coverage_radius", self.coverage_radius, f"must be > altitude={self.altitude:g} m "
                  "(the 3-D distance to any GN is >= the altitude: none would ever be scheduled)")
        _check_choices(self, {"slot_timing": SLOT_TIMINGS, "fixed_beams": FIXED_BEAMS,
                              "channel_model": tuple(CHANNELS)})
        self._check_link_budget()

    def _check_link_budget(self) -> None:
        """Derived quantities the model computes with: finite and in the range where float64
        represents them (see MAX_PEAK_SNR_DB, MIN_REFERENCE_SNR_DB). The fields' ranges keep
        every value below finite; the bounds on the two SNRs are what a combination of them can
        still break."""
        sigma2 = self.noise_power
        if not (math.isfinite(sigma2) and sigma2 > 0):
            _fail("noise_psd_dbm_hz", self.noise_psd_dbm_hz, f"noise power sigma^2={sigma2!r} W "
                  "must be finite and > 0 (with bandwidth and noise_figure_db)")
        budget = (f"p_max={self.p_max:g} W, num_antennas={self.num_antennas}, "
                  f"beta0_db={self.beta0_db:g}, pathloss_exponent={self.pathloss_exponent:g}, "
                  f"sigma^2={sigma2:.3g} W")
        peak = self.peak_snr
        if not (math.isfinite(peak) and peak <= 10.0 ** (MAX_PEAK_SNR_DB / 10.0)):
            _fail("p_max", self.p_max, f"the full-power array SNR right below the UAV (d = "
                  f"altitude={self.altitude:g} m) is {_db(peak)} dB, above the {MAX_PEAK_SNR_DB:g} dB "
                  f"where the receiver's float64 solve stays accurate ({budget}); lower p_max "
                  f"or beta0_db, or raise the altitude or the noise")
        ref = self.reference_snr
        if not (math.isfinite(ref) and ref >= 10.0 ** (MIN_REFERENCE_SNR_DB / 10.0)):
            _fail("coverage_radius", self.coverage_radius, f"the full-power array SNR at the "
                  f"coverage edge is {_db(ref)} dB, below {MIN_REFERENCE_SNR_DB:g} dB, so D_ref, "
                  f"the reward's unit, is not representable ({budget}); shrink coverage_radius "
                  f"or raise p_max or beta0_db")
        d_ref = self.reference_volume
        if not (math.isfinite(d_ref) and d_ref > 0 and math.isfinite(1.0 / d_ref)):
            _fail("coverage_radius", self.coverage_radius, f"D_ref={d_ref!r} bit must be finite "
                  f"and > 0 (reward scale 1/D_ref)")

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

    def mrc_snr(self, distance: float) -> float:
        """Expected full-power MRC SNR P_max M chi(d) / sigma^2 of one GN at 3-D ``distance`` [m]
        with no interference (E||h||^2 = M chi, chi = beta_0 d^-alpha); linear."""
        chi = self.beta0 * distance ** (-self.pathloss_exponent)
        return self.p_max * chi * self.num_antennas / self.noise_power

    @property
    def peak_snr(self) -> float:
        """:meth:`mrc_snr` right below the UAV (d = altitude, the closest any GN gets); linear"""
        return self.mrc_snr(self.altitude)

    @property
    def reference_snr(self) -> float:
        """:meth:`mrc_snr` at the coverage edge d_th; linear"""
        return self.mrc_snr(self.coverage_radius)

    @property
    def reference_volume(self) -> float:
        """D_ref [bit]: what one GN delivers in one slot at distance d_th, full power, no
        interference, with the expected array gain M (E||h||^2 = M chi). Scales the reward."""
        return self.tau * self.bandwidth * math.log2(1.0 + self.reference_snr)

    def replace(self, **changes: Any) -> Scenario:
        """A validated copy with ``changes`` applied (unknown fields are an error)."""
        return _replace(self, "scenario", changes)

    def to_dict(self) -> dict[str, Any]:
        """Every field, at every value, as plain JSON data: what run records, MLflow params and
        run keys (``sweeps.jobs.canonical_config``) hold."""
        return dataclasses.asdict(self)


AGENT_RANGES: dict[str, Range] = {
    "episodes": Range(1, 1_000_000),
    "lr": Range(0.0, 1.0, lo_open=True),
    "gamma": Range(0.0, 1.0),
    "batch_size": Range(1, 65536),
    "buffer_capacity": Range(1, 10_000_000),
    "learning_starts": Range(0, 1_000_000_000),
    "reward_scale": Range(1e-6, 1e6),
    "train_every": Range(1, 10_000),
    "updates_per_step": Range(1, 64),
    "target_update_interval": Range(1, 1_000_000),
    "target_tau": Range(0.0, 1.0, lo_open=True),
    "noisy_sigma0": Range(0.0, 10.0),
    "per_alpha": Range(0.0, 1.0),
    "per_beta0": Range(0.0, 1.0),
    "per_eps": Range(0.0, 1.0, lo_open=True),
    "eps_start": Range(0.0, 1.0),
    "eps_end": Range(0.0, 1.0),
    "eps_decay_fraction": Range(0.0, 1.0),
    "grad_clip": Range(0.0, 1e6, lo_open=True),
    "eval_episodes": Range(1, 100_000),
    "torch_threads": Range(1, 256),
    "beam_head_hidden": Range(1, 8192),
    "noisy_sigma_floor": Range(0.0, 1.0),
    "validation_every": Range(0, 1_000_000),
    "validation_episodes": Range(1, 100_000),
    "demo_loss_weight": Range(0.0, 1e6),
    "demo_margin": Range(0.0, 1e6, lo_open=True),
}
"""the documented range of every numeric AgentConfig field (``hidden``: two widths in [1, MAX_HIDDEN])"""
MAX_HIDDEN = 8192


@dataclass(frozen=True)
class AgentConfig:
    """Outer-loop learner and training budget (docs/model.md, section 9)."""

    episodes: int = 500
    """E_max, training episodes, range [1, 1e+06] (ours: the paper names E_max, no value)"""
    hidden: tuple[int, int] = (64, 64)
    """g_1, g_2, widths (units) of the two hidden ReLU layers of the shared trunk, each in
    [1, 8192] (paper: two hidden ReLU layers; the widths ours, chosen on tuning seeds 100-105,
    results/tuning/netsize and final, docs/readings.md)"""
    lr: float = 5e-4
    """Adam learning rate, range (0, 1] (paper)"""
    gamma: float = 0.9
    """discount factor, range [0, 1] (paper)"""
    batch_size: int = 32
    """minibatch size of one update [transitions], range [1, 65536], <= buffer_capacity (ours:
    chosen on tuning seeds 100-105, results/tuning/netsize and final)"""
    buffer_capacity: int = 100_000
    """replay capacity [transitions], range [1, 1e+07] (ours)"""
    learning_starts: int = 0
    """transitions collected before the first update [transitions], range [0, 1e+09]; 0 means
    2% of the training steps (E_max * N / 50), at least one episode (N): 300 for the paper
    budget (ours: tuned on seeds 100-103, never the evaluation seeds; results/tuning/warmup)"""
    random_warmup: bool = True
    """True: act uniformly at random (every branch) until ``learning_starts`` transitions are
    stored, as Stable-Baselines3's DQN does; False: the untrained network acts, whose noisy-net
    argmax is nearly deterministic, so the first replay holds one trajectory over and over
    (ours: tuned on seeds 100-103, results/tuning/base and warmup)"""
    warmup_policy: str = "uniform"
    """one of WARMUP_POLICIES: who acts during the warm-up (with ``random_warmup``):
    'uniform' (every branch uniformly at random) or 'greedy' (the greedy flyer of
    ``uavdc.policies``, full power, so the replay starts with demonstrations, as in DQfD,
    Hester et al. 2018; its supervised loss is ``demo_loss_weight``), or 'greedy_codebook' (codebook learners
    with the compact observation: the greedy flight with each GN's observed strongest DFT beam,
    the ``greedy_codebook`` reference) (ours: a variant; docs/agents.md)"""
    reward_scale: float = 1.0
    """the learner stores ``reward_scale * r``: the same optimal policy, Q-values on another
    scale (what the Huber loss's unit threshold and Adam see); histories report r itself;
    range [1e-06, 1e+06] (with the scenario's bounds every stored reward stays far inside
    float32) (ours; tuning studies results/tuning/scale and alo_scale)"""
    train_every: int = 1
    """environment steps between updates [steps], range [1, 10000]; 1: one update per step
    (paper: Algorithm 1)"""
    updates_per_step: int = 1
    """gradient updates each time an update is due (every ``train_every`` steps), range [1, 64];
    1: Algorithm 1's one update per step; above 1 a replay ratio above one, as data-efficient
    Rainbow (van Hasselt et al. 2019) uses (ours: a variant; docs/agents.md)"""
    target_update_interval: int = 10
    """updates between soft target updates [updates], range [1, 1e+06] (paper)"""
    target_tau: float = 0.05
    """tau_bar, soft target update rate, theta' <- tau*theta + (1-tau)*theta', range (0, 1] (paper)"""
    noisy_sigma0: float = 0.5
    """sigma_0, initial noise scale of the factorised-Gaussian noisy layers, range [0, 10]
    (ours: NoisyNet's factorised value)"""
    per_alpha: float = 0.6
    """prioritisation exponent of prioritised replay, range [0, 1]; 0: uniform (ours: Schaul
    et al.'s proportional value)"""
    per_beta0: float = 0.4
    """initial importance-sampling exponent, annealed linearly to 1 over training, range [0, 1]
    (ours: Schaul et al.)"""
    per_eps: float = 1e-6
    """added to |TD error| so no transition gets priority 0, range (0, 1] (ours)"""
    eps_start: float = 1.0
    """DDQN epsilon-greedy: initial epsilon, range [0, 1] (ours)"""
    eps_end: float = 0.05
    """DDQN epsilon-greedy: final epsilon, range [0, 1] (ours)"""
    eps_decay_fraction: float = 0.5
    """DDQN epsilon-greedy: fraction of training steps over which epsilon decays linearly, range
    [0, 1] (ours)"""
    grad_clip: float = 10.0
    """max global gradient norm per update, range (0, 1e+06] (ours)"""
    eval_episodes: int = 10
    """greedy evaluation episodes on fresh fading after training [episodes], range [1, 100000] (ours)"""
    observation: str = "compact"
    """the state vector, one of OBSERVATION_MODES: 'compact' (summary + per-GN gain, strongest
    DFT beam and its share of the observed channel: a compact feature of the paper's H_UAV),
    'summary' (per-GN large-scale features only), 'full' (summary + Re/Im of the M x K channel,
    the paper's state taken literally) (ours: chosen on tuning seeds 100-105,
    results/tuning/readings and final; docs/readings.md)"""
    torch_threads: int = 1
    """torch intra-op threads per run, range [1, 256] (ours: 1, so results do not depend on
    machine load)"""
    # -- our variants (not in the paper; off by default, docs/agents.md) ---------------------
    q_decomposition: str = "branch_mean"
    """one of Q_DECOMPOSITIONS: 'branch_mean' (BDQ: every branch regresses on
    y = r + gamma mean_b Q'_b) or 'vdn' (Q(s, a) = V + sum_b centred A_b(s, a_b), one TD error
    per transition on the joint Q) (ours: a variant; docs/agents.md)"""
    beam_head: str = "per_branch"
    """one of BEAM_HEADS: 'per_branch' (the K beam branches are columns of the head) or
    'shared' (one small network applied to each GN's features and the trunk's state embedding
    gives that GN's beam values); codebook learners only (ours: a variant; docs/agents.md)"""
    beam_head_hidden: int = 64
    """hidden width (units) of the shared beam head, range [1, 8192] (ours: a variant; docs/agents.md)"""
    beam_credit: str = "joint"
    """one of BEAM_CREDITS: 'joint' (beam branches learn from the joint reward) or 'per_gn'
    (GN k's beam branch regresses on reward_scale * D_k[n] / D_ref, the data GN k delivers in
    the slot); codebook learners only (ours: a variant; docs/agents.md)"""
    beam_input: str = "features"
    """one of BEAM_INPUTS: what the shared beam head reads per GN: 'features' (GN k's
    observation entries) or 'onehot' (those and a one-hot of the DFT beam the compact
    observation names as the strongest, |W| entries); needs beam_head='shared' and the
    compact observation (ours: a variant; docs/agents.md)"""
    beam_loss: str = "all"
    """one of BEAM_LOSSES: which per-GN beam TD terms count: 'all' (every GN, every slot) or
    'transmitting' (only GNs that transmitted in the slot; a silent GN's beam changes
    nothing, its target is 0); needs beam_credit='per_gn' (ours: a variant; docs/agents.md)"""
    noisy_sigma_floor: float = 0.0
    """after every update each noise scale keeps |sigma| >= floor * sigma0 / sqrt(fan_in)
    (this fraction of its initial value), range [0, 1]; 0 = off (ours: a variant; docs/agents.md)"""
    validation_every: int = 0
    """training episodes between validation rounds [episodes], range [0, 1e+06]; 0 = off: the
    weights at the end of training are evaluated (paper: Algorithm 1 returns the last
    network). Above 0, once learning has started, every that many episodes and after the last
    one, each seed's greedy policy (noise off) plays ``validation_episodes`` episodes on its
    own layout with a validation fading stream of its own (the same episodes every round, apart
    from the training and evaluation streams) and is scored by the discounted return it is
    trained on (gamma, reward_scale); evaluation and the checkpoint take the best-scoring
    online network (the target network and optimiser state are the end of training's).
    Training itself is unchanged: the rounds draw nothing from its streams
    (ours: a variant, model selection on held-out episodes; docs/agents.md)"""
    validation_episodes: int = 5
    """episodes per validation round [episodes], range [1, 100000]; read only with
    ``validation_every`` > 0 (ours: a variant; docs/agents.md)"""
    demo_loss_weight: float = 0.0
    """lambda_E, weight of DQfD's large-margin supervised loss (Hester et al. 2018) on the
    warm-up's demonstrations, range [0, 1e+06]; 0 = off. Above 0 each update adds
    lambda_E * mean over the batch of [demonstration] * mean_b (max_a [Q_b(s, a) + l (a !=
    a_E,b)] - Q_b(s, a_E,b)): every branch's value of the demonstrated action is pushed at least
    ``demo_margin`` above the others on the states the demonstrator visited, beside the TD loss.
    Needs demonstrations: ``warmup_policy`` 'greedy' or 'greedy_codebook' with ``random_warmup``
    (the first ``learning_starts`` transitions of the replay are the demonstrator's, never
    overwritten: ``buffer_capacity`` must hold every training step) (ours: a variant; docs/agents.md)"""
    demo_margin: float = 0.8
    """l, the margin of the demonstration loss in the units of the stored Q values (reward_scale
    * r summed with gamma), range (0, 1e+06]; read only with ``demo_loss_weight`` > 0 (ours:
    DQfD's 0.8)"""

    def __post_init__(self) -> None:
        _check_ranges(self, AGENT_RANGES)
        if (not isinstance(self.hidden, tuple) or len(self.hidden) != 2
                or any(isinstance(h, bool) or not isinstance(h, int) or not 1 <= h <= MAX_HIDDEN
                       for h in self.hidden)):
            _fail("hidden", self.hidden, f"must be a tuple of two integers in [1, {MAX_HIDDEN}]")
        if not isinstance(self.random_warmup, bool):
            _fail("random_warmup", self.random_warmup, "must be true or false")
        if self.batch_size > self.buffer_capacity:
            _fail("batch_size", self.batch_size, f"must be <= buffer_capacity={self.buffer_capacity} "
                  "(the replay would never hold one batch, so no update would ever run)")
        _check_choices(self, {"observation": OBSERVATION_MODES, "q_decomposition": Q_DECOMPOSITIONS,
                              "beam_head": BEAM_HEADS, "beam_credit": BEAM_CREDITS, "beam_input": BEAM_INPUTS,
                              "beam_loss": BEAM_LOSSES, "warmup_policy": WARMUP_POLICIES})
        if self.demo_loss_weight > 0 and (self.warmup_policy == "uniform" or not self.random_warmup):
            _fail("demo_loss_weight", self.demo_loss_weight,
                  f"needs demonstrations: warmup_policy 'greedy' or 'greedy_codebook' and random_warmup=true (got "
                  f"warmup_policy={self.warmup_policy!r}, random_warmup={self.random_warmup})")

    def check_variants(self, *, beam_branches: bool, what: str = "this learner") -> None:
        """The variants' preconditions, for a learner with or without codebook beam branches:
        ``beam_head='shared'`` and ``beam_credit='per_gn'`` need beam branches,
        ``beam_input='onehot'`` the shared head, ``beam_loss='transmitting'`` the per-GN credit.
        Not checked at construction: an algorithm's overrides (``alo_plus``'s shared head, say)
        apply on top of the run's configuration. ``ValueError`` naming the field."""
        needs = (("beam_head", "shared", None), ("beam_credit", "per_gn", None),
                 ("beam_input", "onehot", ("beam_head", "shared")),
                 ("beam_loss", "transmitting", ("beam_credit", "per_gn")))
        for name, value, requires in needs:
            if getattr(self, name) != value:
                continue
            if not beam_branches:
                _fail(name, value, f"needs beam branches (a codebook learner; {what} has none)")
            if requires and getattr(self, requires[0]) != requires[1]:
                _fail(name, value, f"needs {requires[0]}={requires[1]!r} ({what} has {getattr(self, requires[0])!r})")
        if self.warmup_policy == "greedy_codebook" and (not beam_branches or self.observation != "compact"):
            _fail("warmup_policy", self.warmup_policy, f"needs a codebook learner with observation='compact' "
                  f"({what}: {'codebook' if beam_branches else 'no codebook'}, observation={self.observation!r})")

    def check_demo_replay(self, training_steps: int) -> None:
        """With ``demo_loss_weight`` > 0 the demonstrations are the first ``learning_starts``
        replay slots, so the replay must never wrap over the run's ``training_steps``
        (E_max N): ``ValueError`` naming ``buffer_capacity`` otherwise."""
        if self.demo_loss_weight > 0 and self.buffer_capacity < training_steps:
            _fail("buffer_capacity", self.buffer_capacity,
                  f"demo_loss_weight={self.demo_loss_weight} needs it >= the {training_steps} training steps, "
                  "so the demonstrations at the head of the replay are never overwritten")

    def replace(self, **changes: Any) -> AgentConfig:
        """A validated copy with ``changes`` applied (``hidden`` may be a list; unknown fields
        are an error)."""
        if isinstance(changes.get("hidden"), list):
            changes["hidden"] = tuple(changes["hidden"])
        return _replace(self, "agent", changes)

    def to_dict(self) -> dict[str, Any]:
        """Every field, at every value, as plain JSON data (``hidden`` as a list): what run
        records, MLflow params and run keys (``sweeps.jobs.canonical_config``) hold."""
        out = dataclasses.asdict(self)
        out["hidden"] = list(self.hidden)
        return out


NEUTRAL_VALUES: dict[str, dict[str, Any]] = {
    "scenario": {"channel_model": "multipath"},
    "agent": {"warmup_policy": "uniform", "updates_per_step": 1, "q_decomposition": "branch_mean",
              "beam_head": "per_branch", "beam_head_hidden": 64, "beam_credit": "joint",
              "beam_input": "features", "beam_loss": "all", "noisy_sigma_floor": 0.0,
              "validation_every": 0, "validation_episodes": 5, "demo_loss_weight": 0.0,
              "demo_margin": 0.8},
}
"""section -> field -> its neutral value: the value under which the code computes exactly what it
computes without the field (the variant switched off). Declared once and never changed: a run key
leaves out every field at its neutral value (``sweeps.jobs.canonical_config``), so a new field
listed here with its neutral value as default changes no key, and a record without such a field
holds it at this value (``uavdc.training.config_from_dict``). Fields not listed are hashed at
every value (docs/tracking.md, "Run keys")."""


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

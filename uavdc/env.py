"""The Gymnasium environment of the data-collection MDP (Section III-A of the paper)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import beamforming as bf
from .algorithms import BEAMFORMERS
from .beamforming.core import _mmse, _sinr
from .channel import Channel, Links
from .config import OBSERVATION_MODES, Scenario
from .geometry import Mover, gn_layout

__all__ = ["DataCollectionEnv", "BEAMFORMERS", "ObservationLayout"]

# BEAMFORMERS (imported above) is the one list of the beamformers this env dispatches on: it lives
# in uavdc.algorithms, beside the registry that checks every Algorithm against it

# channel-gain feature: full-power MRC SNR 10 log10(P_max ||h_k||^2 / sigma^2) mapped from
# [_GAIN_DB_LO, _GAIN_DB_HI] dB onto [0, 1] (clipped)
_GAIN_DB_LO, _GAIN_DB_HI = -30.0, 50.0


@dataclass(frozen=True, eq=False)
class ObservationLayout:
    """Where each entry of the observation vector sits, for a learner that treats GNs alike
    (a head shared across GNs, attention over GNs, ...).

    ``obs[global_index]`` are the entries that belong to no GN (``global_names`` in order);
    ``obs[gn_index[k]]`` are GN k's F features, in the order of ``gn_names``, for every k.
    Together the two index arrays cover every entry of the observation exactly once.
    """

    global_index: np.ndarray  # [F_global] int
    gn_index: np.ndarray  # [K, F] int
    global_names: tuple[str, ...]  # (F_global,)
    gn_names: tuple[str, ...]  # (F,)

    @property
    def num_gns(self) -> int:
        return int(self.gn_index.shape[0])

    @property
    def size(self) -> int:
        """length of the observation vector"""
        return int(self.global_index.size + self.gn_index.size)


class DataCollectionEnv(gym.Env):
    """
    ## Description

    A UAV with an M-antenna half-wavelength ULA flies at altitude H over K fixed ground nodes
    (GNs) in an L x L area for N slots of tau seconds, collecting uplink data. Each slot the
    agent picks the UAV's move and every GN's transmit power; the GNs within the coverage radius
    d_th of the UAV are scheduled and transmit; the UAV separates them with a receive beamformer
    (``mmse``: closed-form optimum of the inner problem P2; ``sca``: the paper's SCA-SDR;
    ``codebook``: DFT beams picked by the agent (ALO); ``fixed``: beams from the geometry alone
    (FBS), see ``Scenario.fixed_beams``).

    ## Slot timing (``Scenario.slot_timing``; docs/readings.md)

    ``transmit_then_move`` (default, Algorithm 1 literally): the observation before slot n holds q[n]
    and the channel H[n] drawn there (all K columns); step(a) transmits at q[n] on exactly that
    H[n] with a's powers (and beams), coverage decided at q[n], scores eq. (13), then flies a's
    move to q[n+1] and draws H[n+1] there for the next observation. ``reset`` draws H[1] at
    q[1] = start. Both timings make N transmissions and N moves: here the N-th move is flown
    and constrained like any other (its P_out counts) but nothing transmits after it, since the
    mission has ended; the terminal observation (q[N+1], H[N+1]) is never acted on.

    ``move_then_transmit`` (the default until tuning round 5): slot n flies the UAV from q[n-1] to q[n] (q[0] = start,
    see :mod:`uavdc.geometry` for the projection onto the speed and acceleration limits),
    redraws the small-scale fading, and every GN covered at q[n] with nonzero power transmits;
    interference is among those GNs only. The observation before slot n holds q[n-1], so a
    channel in it is the previous slot's draw, independent of the one slot n transmits on.

    ## Action Space

    ``MultiDiscrete([D, Hd] + [G] * K (+ [|W|] * K for codebook))``: distance level (D levels,
    V_min tau .. V_max tau), heading level (Hd levels over 360 deg), one power level per GN
    (P = g / (G - 1) * P_max; level 0 is silent), and for ``codebook`` one DFT beam index per GN
    (|W| = ``Scenario.num_codebook_beams``).

    ## Observation Space

    ``Box`` with finite bounds, float32. Every mode starts with ``summary`` (5 + 6K entries):
    UAV position q / L (2), previous velocity v / V_max (2), elapsed fraction n / N (1), then
    per GN: position s_k / L (2K, x and y interleaved), large-scale channel gain at the current
    position (expected full-power MRC SNR 10 log10(P_max M chi_k / sigma^2) mapped from
    [-30, 50] dB to [0, 1]) (K), sin of the geometric AoA (K), coverage flag (K), data delivered
    so far D_k / (D_k + D_ref) (K).

    The other modes append features of the *observed channel* H (M x K, all GNs): under
    ``transmit_then_move`` the channel this slot transmits on, under ``move_then_transmit`` the
    last slot's draw (stale: with fading i.i.d. per slot it says nothing about the next draw).

    - ``full`` (+ 2MK): Re, then Im, of every entry of H, GN-major (entry k*M + m is
      antenna m of GN k), normalised by sqrt(sigma^2 / P_max) and squashed x / (1 + |x|):
      the paper's state taken literally.
    - ``compact`` (+ 3K): per GN the instantaneous gain ||h_k||^2 as a full-power MRC SNR
      mapped like the large-scale gain ([-30, 50] dB onto [0, 1]) (K); the strongest DFT beam
      of h_k, argmax_i |w_i^H h_k|^2 over the |W|-beam codebook, given by its direction
      sin(rho_i) in [-1, 1] (K); and that beam's share |w_i^H h_k|^2 / ||h_k||^2 in [0, 1] (K).

    ``observation_layout`` (:class:`ObservationLayout`) says which entries belong to which GN
    in every mode (``gn_names`` name the per-GN features).

    ## Rewards

    Eq. (13): r[n] = (sum_{i<=n} sum_k D_k[i]) / D_ref + omega * #{GNs scheduled at least once so
    far} - P_out * 1{the requested move would have left the area}. D_ref is the volume one GN
    delivers in one slot at distance d_th at full power without interference
    (:attr:`Scenario.reference_volume`).

    ## Starting State

    The UAV starts at (start_x, start_y) with no previous velocity. The GN layout is drawn
    once from ``layout_seed`` and stays fixed over episodes; ``reset(seed=...)`` seeds the fading.

    ## Episode End

    Terminates after N slots (time is part of the observation, so this is a true terminal).
    No truncation.

    ## Info

    ``data`` (K,) bits this slot, ``powers`` (K,) W actually transmitted, ``scheduled`` (K,) bool
    (covered where this slot transmitted), ``served`` (K,) bool (scheduled at least once),
    ``position`` (2,) where the UAV is after the step, ``transmit_position`` (2,) where this
    slot transmitted, ``velocity`` (2,), ``acceleration_projected`` and ``out_of_area`` (bool),
    ``sdc`` cumulative bits, ``coverage_reward`` the coverage term of this slot's reward; on
    reset ``position``, ``gn_positions`` (K, 2), ``served`` and
    ``scheduled`` (coverage at the start). With ``sca`` also ``sca_failures`` this slot. With
    ``codebook`` the beam diagnostic, (K,) int, -1 for GNs that did not transmit:
    ``beam_chosen`` (the agent's DFT beam), ``beam_best`` (the DFT beam with the largest
    |w^H h_k|^2 on this slot's channel, i.e. the max-SNR beam ignoring interference) and
    ``beam_geometric`` (the DFT beam nearest the geometric AoA from the transmitting position).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: Scenario | None = None, beamformer: str = "mmse",
                 observation: str = "compact", layout_seed: int = 0,
                 sca_options: dict[str, Any] | None = None):
        super().__init__()
        if scenario is None:
            scenario = Scenario()
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario: expected a uavdc.Scenario, got {type(scenario).__name__}")
        if beamformer not in BEAMFORMERS:
            raise ValueError(f"beamformer={beamformer!r}: unknown; valid: {list(BEAMFORMERS)}")
        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation={observation!r}: unknown; valid: {list(OBSERVATION_MODES)}")
        self.scenario = sc = scenario
        self.beamformer = beamformer
        self.observation_mode = observation
        self.slot_timing = sc.slot_timing
        self.sca_options = dict(sca_options or {})
        K, M = sc.num_gns, sc.num_antennas

        self.mover = Mover(sc)
        self.channel = Channel(sc)
        self.gn_positions = gn_layout(sc, np.random.default_rng([int(layout_seed), 0x6E]))  # [K, 2]
        self._power_table = np.linspace(0.0, sc.p_max, sc.power_levels)  # [G] W
        self._noise = sc.noise_power
        self._d_ref = sc.reference_volume
        self._gain_scale = sc.p_max * M / self._noise  # chi -> expected full-power MRC SNR
        self._num_beams = sc.num_codebook_beams
        self._codebook = bf.codebook(M, self._num_beams)                 # [M, |W|] unit-norm DFT beams
        self._beam_sin = bf.codebook_directions(self._num_beams)         # [|W|] where they point
        self._literal = sc.slot_timing == "transmit_then_move"
        # the whole M x K channel is drawn per slot when an observation shows it, or when the
        # slot transmits on the channel observed before it (then the fading stream is the same
        # in every observation mode); otherwise only the transmitting GNs' columns
        self._draw_all = self._literal or observation != "summary"

        nvec = [sc.distance_levels, sc.heading_levels] + [sc.power_levels] * K
        if beamformer == "codebook":
            nvec += [self._num_beams] * K
        self.action_space = spaces.MultiDiscrete(np.array(nvec, dtype=np.int64))
        self._nvec = self.action_space.nvec

        low = np.concatenate([np.zeros(2), -np.ones(2), np.zeros(1),
                              np.zeros(2 * K), np.zeros(K), -np.ones(K), np.zeros(K), np.zeros(K)])
        high = np.concatenate([np.ones(2), np.ones(2), np.ones(1),
                               np.ones(2 * K), np.ones(K), np.ones(K), np.ones(K), np.ones(K)])
        if observation == "full":
            low = np.concatenate([low, -np.ones(2 * M * K)])
            high = np.concatenate([high, np.ones(2 * M * K)])
        elif observation == "compact":
            low = np.concatenate([low, np.zeros(K), -np.ones(K), np.zeros(K)])
            high = np.concatenate([high, np.ones(K), np.ones(K), np.ones(K)])
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.observation_layout = self._layout()
        self._static_obs = (self.gn_positions / sc.area).reshape(-1)  # [2K], fixed per layout

        # episode state, set in reset(); _position, _links and _scheduled describe where the
        # UAV is now (what the observation shows), _H_obs the channel the observation holds
        self._n = 0
        self._position = np.zeros(2)
        self._velocity: np.ndarray | None = None
        self._delivered = np.zeros(K)
        self._served = np.zeros(K, dtype=bool)
        self._sdc = 0.0
        self._links: Links | None = None
        self._H_obs: np.ndarray | None = None  # [M, K] complex, when _draw_all
        self._scheduled = np.zeros(K, dtype=bool)

    @property
    def observed_channel(self) -> np.ndarray | None:
        """The M x K channel the current observation describes (a copy): under
        ``transmit_then_move`` the one the next step transmits on; under ``move_then_transmit``
        the last slot's draw (None in ``summary`` mode, which draws only transmitting GNs)."""
        return None if self._H_obs is None else self._H_obs.copy()

    # -- Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        sc = self.scenario
        self._n = 0
        self._position = np.array([sc.start_x, sc.start_y], dtype=np.float64)
        self._velocity = None
        self._delivered = np.zeros(sc.num_gns)
        self._sdc = 0.0
        self._links = self.channel.links(self._position, self.gn_positions)
        if self._draw_all:
            self._H_obs = self.channel.fading(self._links, self.np_random)     # [M, K] H[1] at q[1]
        self._scheduled = self._links.distance <= sc.coverage_radius
        self._served = np.zeros(sc.num_gns, dtype=bool)
        info = {"position": self._position.copy(), "gn_positions": self.gn_positions.copy(),
                "served": self._served.copy(), "scheduled": self._scheduled.copy()}
        return self._observe(), info

    def step(self, action):
        if self._links is None:
            raise RuntimeError("step() called before reset()")
        if self._n >= self.scenario.num_slots:
            raise RuntimeError("step() called after the episode terminated; call reset()")
        a = self._check_action(action)
        sc = self.scenario
        K = sc.num_gns
        requested = self._power_table[a[2:2 + K]]                                # [K] W
        observed_links = self._links                                             # at the observed q
        info: dict[str, Any] = {}

        if self._literal:
            # Algorithm 1: transmit at q[n] on the observed H[n], then fly to q[n+1], draw H[n+1]
            tx_position, links, scheduled = self._position, self._links, self._scheduled
            data, powers = self._transmit(self._H_obs, links, scheduled, requested, a, observed_links, info)
            move = self.mover.move(self._position, self._velocity, int(a[0]), int(a[1]))
            next_links = self.channel.links(move.position, self.gn_positions)
            self._H_obs = self.channel.fading(next_links, self.np_random)        # [M, K] H[n+1]
            next_scheduled = next_links.distance <= sc.coverage_radius
        else:
            # fly q[n-1] -> q[n], redraw the fading there, transmit at q[n]
            move = self.mover.move(self._position, self._velocity, int(a[0]), int(a[1]))
            tx_position = move.position
            links = next_links = self.channel.links(move.position, self.gn_positions)
            scheduled = next_scheduled = links.distance <= sc.coverage_radius    # [K] 1_k[n]
            if self._draw_all:
                self._H_obs = self.channel.fading(links, self.np_random)         # [M, K]
            data, powers = self._transmit(self._H_obs, links, scheduled, requested, a, observed_links, info)

        self._n += 1
        self._position, self._velocity = move.position, move.velocity
        self._links, self._scheduled = next_links, next_scheduled
        self._served |= scheduled
        self._delivered += data
        self._sdc += float(data.sum())
        coverage_reward = sc.coverage_bonus * float(self._served.sum())           # R_cover[n]
        reward = (self._sdc / self._d_ref + coverage_reward
                  - (sc.out_penalty if move.out_of_area else 0.0))
        terminated = self._n >= sc.num_slots
        info.update(data=data, powers=powers, scheduled=scheduled, served=self._served.copy(),
                    position=self._position.copy(), transmit_position=np.array(tx_position, dtype=np.float64),
                    velocity=self._velocity.copy(), acceleration_projected=move.acceleration_projected,
                    out_of_area=move.out_of_area, sdc=self._sdc, coverage_reward=coverage_reward)
        return self._observe(), float(reward), terminated, False, info

    # -- internals ---------------------------------------------------------------------------
    def _check_action(self, action) -> np.ndarray:
        a = np.asarray(action)
        if a.shape != self._nvec.shape or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"action: expected an integer array of shape {self._nvec.shape}, "
                             f"got {a.dtype} array of shape {a.shape}")
        bad = (a < 0) | (a >= self._nvec)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"action[{i}]={int(a[i])}: outside [0, {int(self._nvec[i]) - 1}] "
                             f"(action space {self.action_space})")
        return a

    def _transmit(self, H_all, links: Links, scheduled, requested, a, observed_links: Links,
                  info) -> tuple[np.ndarray, np.ndarray]:
        """One slot's uplink at the position ``links`` describe: eqs. (5)-(7) for the scheduled
        GNs with nonzero power. ``H_all`` [M, K] or None (then only their columns are drawn)."""
        sc = self.scenario
        K = sc.num_gns
        tx = np.flatnonzero(scheduled & (requested > 0))                         # transmitting GNs
        data = np.zeros(K)                                                       # [K] bit
        powers = np.zeros(K)                                                     # [K] W
        if self.beamformer == "codebook":
            for key in ("beam_chosen", "beam_best", "beam_geometric"):
                info[key] = np.full(K, -1, dtype=np.int64)
        if tx.size:
            H = (H_all[:, tx] if H_all is not None
                 else self.channel.fading(links, self.np_random, tx))            # [M, |tx|]
            P = requested[tx]                                                    # [|tx|] W
            W = self._beams(H, P, links, tx, a, observed_links, info)
            gamma = _sinr(H, P, W, self._noise)                                  # eq. (5)
            data[tx] = sc.tau * sc.bandwidth * np.log2(1.0 + gamma)              # eqs. (6), (7)
            powers[tx] = P
        return data, powers

    def _beams(self, H, P, links: Links, tx, a, observed_links: Links, info) -> np.ndarray:
        if self.beamformer == "mmse":
            return _mmse(H, P, self._noise)
        if self.beamformer == "sca":
            W, sca_info = bf.sca(H, P, self._noise, return_info=True, **self.sca_options)
            info["sca_failures"] = sca_info.solver_failures
            return W
        if self.beamformer == "codebook":
            chosen = a[2 + self.scenario.num_gns:][tx]                           # [|tx|]
            info["beam_chosen"][tx] = chosen
            info["beam_best"][tx] = bf.strongest_beam(H, self._codebook)[0]
            info["beam_geometric"][tx] = bf.nearest_beam(links.sin_aoa[tx], self._num_beams)
            return self._codebook[:, chosen]
        if self.scenario.fixed_beams == "codebook_geometric":
            # the DFT beam nearest each GN's direction from the observed position: known before
            # the slot's fading and, under move_then_transmit, before the move too
            return self._codebook[:, bf.nearest_beam(observed_links.sin_aoa[tx], self._num_beams)]
        return bf.fixed(links.sin_aoa[tx], self.scenario.num_antennas)

    def _layout(self) -> ObservationLayout:
        """Index map of the observation vector built by :meth:`_observe` (block by block)."""
        K, M = self.scenario.num_gns, self.scenario.num_antennas
        k = np.arange(K)
        columns = [5 + 2 * k, 5 + 2 * k + 1]                                     # s_k x, y
        names = ["position_x", "position_y"]
        offset = 5 + 2 * K
        for name in ("large_scale_gain", "sin_aoa", "covered", "delivered"):
            columns.append(offset + k)
            names.append(name)
            offset += K
        if self.observation_mode == "full":
            m = np.arange(M)
            for part in ("re", "im"):
                columns += list((offset + k[:, None] * M + m[None]).T)           # M columns of [K]
                names += [f"channel_{part}_{i}" for i in range(M)]
                offset += K * M
        elif self.observation_mode == "compact":
            for name in ("channel_gain", "best_beam_sin", "best_beam_share"):
                columns.append(offset + k)
                names.append(name)
                offset += K
        gn_index = np.stack(columns, axis=1).astype(np.intp)                     # [K, F]
        return ObservationLayout(global_index=np.arange(5, dtype=np.intp), gn_index=gn_index,
                                 global_names=("uav_x", "uav_y", "velocity_x", "velocity_y", "time"),
                                 gn_names=tuple(names))

    def _observe(self) -> np.ndarray:
        sc, links = self.scenario, self._links
        vel = self._velocity if self._velocity is not None else np.zeros(2)
        gain_db = 10.0 * np.log10(links.large_scale * self._gain_scale)       # [K] expected MRC SNR
        gain_feat = (gain_db - _GAIN_DB_LO) / (_GAIN_DB_HI - _GAIN_DB_LO)
        parts = [self._position / sc.area, vel / sc.v_max,
                 [self._n / sc.num_slots], self._static_obs, gain_feat,
                 links.sin_aoa, self._scheduled.astype(np.float64),
                 self._delivered / (self._delivered + self._d_ref)]
        if self.observation_mode == "full":
            z = self._H_obs.T.reshape(-1) * np.sqrt(sc.p_max / self._noise)    # [K*M]
            parts += [z.real / (1.0 + np.abs(z.real)), z.imag / (1.0 + np.abs(z.imag))]
        elif self.observation_mode == "compact":
            H = self._H_obs                                                    # [M, K]
            energy = np.maximum(np.einsum("mk,mk->k", H.conj(), H).real, np.finfo(float).tiny)  # ||h_k||^2
            inst_db = 10.0 * np.log10(energy * sc.p_max / self._noise)         # [K] full-power MRC SNR
            best, best_power = bf.strongest_beam(H, self._codebook)            # [K], [K]
            parts += [(inst_db - _GAIN_DB_LO) / (_GAIN_DB_HI - _GAIN_DB_LO),
                      self._beam_sin[best], best_power / energy]
        obs = np.concatenate(parts).astype(np.float32)
        # one clip bounds every feature to the Box (gain features to [0, 1], velocity and angle
        # to [-1, 1], share to [0, 1] against rounding; the rest are in range by construction)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

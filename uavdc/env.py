"""The Gymnasium environment of the data-collection MDP (Section III-A of the paper)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import beamforming as bf
from .beamforming.core import _mmse, _sinr
from .channel import Channel, Links
from .config import OBSERVATION_MODES, Scenario
from .geometry import Mover, gn_layout

__all__ = ["DataCollectionEnv", "BEAMFORMERS"]

BEAMFORMERS = ("mmse", "sca", "codebook", "fixed")

# channel-gain feature: full-power MRC SNR 10 log10(P_max ||h_k||^2 / sigma^2) mapped from
# [_GAIN_DB_LO, _GAIN_DB_HI] dB onto [0, 1] (clipped)
_GAIN_DB_LO, _GAIN_DB_HI = -30.0, 50.0


class DataCollectionEnv(gym.Env):
    """
    ## Description

    A UAV with an M-antenna half-wavelength ULA flies at altitude H over K fixed ground nodes
    (GNs) in an L x L area for N slots of tau seconds, collecting uplink data. Each slot the
    agent picks the UAV's move and every GN's transmit power; the GNs within the coverage radius
    d_th of the UAV are scheduled and transmit; the UAV separates them with a receive beamformer
    (``mmse``: closed-form optimum of the inner problem P2; ``sca``: the paper's SCA-SDR;
    ``codebook``: DFT beams picked by the agent (ALO); ``fixed``: geometric beams (FBS)).

    Slot n: the UAV flies from q[n-1] to q[n] (q[0] = start, see :mod:`uavdc.geometry` for the
    projection onto the speed and acceleration limits), small-scale fading is redrawn, and every
    GN covered at q[n] with nonzero power transmits; interference is among those GNs only.

    ## Action Space

    ``MultiDiscrete([D, Hd] + [G] * K (+ [|W|] * K for codebook))``: distance level (D levels,
    V_min tau .. V_max tau), heading level (Hd levels over 360 deg), one power level per GN
    (P = g / (G - 1) * P_max; level 0 is silent), and for ``codebook`` one DFT beam index per GN.

    ## Observation Space

    ``Box`` with finite bounds, float32. ``summary`` (default, 5 + 6K entries):
    UAV position q / L (2), previous velocity v / V_max (2), elapsed fraction n / N (1), then
    per GN: position s_k / L (2K), large-scale channel gain at the current position (expected
    full-power MRC SNR 10 log10(P_max M chi_k / sigma^2) mapped from [-30, 50] dB to [0, 1]) (K),
    sin of the geometric AoA (K), coverage flag (K), data delivered so far D_k / (D_k + D_ref) (K).
    Small-scale fading is left out of ``summary`` on purpose: it is redrawn every slot, so the
    last draw says nothing about the next slot's channel. ``full`` appends Re and Im of every
    entry of the last slot's M x K channel (all GNs), normalised by sqrt(sigma^2 / P_max) and
    squashed x / (1 + |x|) (2MK), the paper's state taken literally.

    ## Rewards

    Eq. (15): r[n] = (sum_{i<=n} sum_k D_k[i]) / D_ref + omega * #{GNs scheduled at least once so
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

    ``data`` (K,) bits this slot, ``powers`` (K,) W actually transmitted, ``scheduled`` (K,) bool,
    ``served`` (K,) bool (scheduled at least once), ``position`` (2,), ``velocity`` (2,),
    ``acceleration_projected`` and ``out_of_area`` (bool), ``sdc`` cumulative bits;
    on reset also ``gn_positions`` (K, 2). With ``sca`` also ``sca_failures`` this slot.
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: Scenario | None = None, beamformer: str = "mmse",
                 observation: str = "summary", layout_seed: int = 0,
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
        self.sca_options = dict(sca_options or {})
        K, M = sc.num_gns, sc.num_antennas

        self.mover = Mover(sc)
        self.channel = Channel(sc)
        self.gn_positions = gn_layout(sc, np.random.default_rng([int(layout_seed), 0x6E]))  # [K, 2]
        self._power_table = np.linspace(0.0, sc.p_max, sc.power_levels)  # [G] W
        self._noise = sc.noise_power
        self._d_ref = sc.reference_volume
        self._gain_scale = sc.p_max * M / self._noise  # chi -> expected full-power MRC SNR
        self._codebook = bf.codebook(M, sc.num_codebook_beams) if beamformer == "codebook" else None

        nvec = [sc.distance_levels, sc.heading_levels] + [sc.power_levels] * K
        if beamformer == "codebook":
            nvec += [sc.num_codebook_beams] * K
        self.action_space = spaces.MultiDiscrete(np.array(nvec, dtype=np.int64))
        self._nvec = self.action_space.nvec

        low = np.concatenate([np.zeros(2), -np.ones(2), np.zeros(1),
                              np.zeros(2 * K), np.zeros(K), -np.ones(K), np.zeros(K), np.zeros(K)])
        high = np.concatenate([np.ones(2), np.ones(2), np.ones(1),
                               np.ones(2 * K), np.ones(K), np.ones(K), np.ones(K), np.ones(K)])
        if observation == "full":
            low = np.concatenate([low, -np.ones(2 * M * K)])
            high = np.concatenate([high, np.ones(2 * M * K)])
        self.observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._static_obs = (self.gn_positions / sc.area).reshape(-1)  # [2K], fixed per layout

        # episode state, set in reset()
        self._n = 0
        self._position = np.zeros(2)
        self._velocity: np.ndarray | None = None
        self._delivered = np.zeros(K)
        self._served = np.zeros(K, dtype=bool)
        self._sdc = 0.0
        self._links: Links | None = None
        self._H_all: np.ndarray | None = None  # [M, K] last full channel ('full' observations only)
        self._scheduled = np.zeros(K, dtype=bool)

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
        if self.observation_mode == "full":
            self._H_all = self.channel.fading(self._links, self.np_random)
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

        move = self.mover.move(self._position, self._velocity, int(a[0]), int(a[1]))
        self._position, self._velocity = move.position, move.velocity
        links = self.channel.links(self._position, self.gn_positions)
        scheduled = links.distance <= sc.coverage_radius                         # [K] 1_k[n]
        requested = self._power_table[a[2:2 + K]]                                # [K] W
        tx = np.flatnonzero(scheduled & (requested > 0))                         # transmitting GNs
        if self.observation_mode == "full":
            self._H_all = self.channel.fading(links, self.np_random)             # [M, K]

        data = np.zeros(K)                                                       # [K] bit
        powers = np.zeros(K)
        info: dict[str, Any] = {}
        if tx.size:
            H = (self._H_all[:, tx] if self._H_all is not None
                 else self.channel.fading(links, self.np_random, tx))            # [M, |tx|]
            P = requested[tx]                                                    # [|tx|] W
            W = self._beams(H, P, links, tx, a, info)
            gamma = _sinr(H, P, W, self._noise)                                  # eq. (5)
            data[tx] = sc.tau * sc.bandwidth * np.log2(1.0 + gamma)              # eqs. (6), (7)
            powers[tx] = P

        self._n += 1
        self._links, self._scheduled = links, scheduled
        self._served |= scheduled
        self._delivered += data
        self._sdc += float(data.sum())
        reward = (self._sdc / self._d_ref + sc.coverage_bonus * float(self._served.sum())
                  - (sc.out_penalty if move.out_of_area else 0.0))
        terminated = self._n >= sc.num_slots
        info.update(data=data, powers=powers, scheduled=scheduled, served=self._served.copy(),
                    position=self._position.copy(), velocity=self._velocity.copy(),
                    acceleration_projected=move.acceleration_projected,
                    out_of_area=move.out_of_area, sdc=self._sdc)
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

    def _beams(self, H, P, links: Links, tx, a, info) -> np.ndarray:
        if self.beamformer == "mmse":
            return _mmse(H, P, self._noise)
        if self.beamformer == "sca":
            W, sca_info = bf.sca(H, P, self._noise, return_info=True, **self.sca_options)
            info["sca_failures"] = sca_info.solver_failures
            return W
        if self.beamformer == "codebook":
            K = self.scenario.num_gns
            return self._codebook[:, a[2 + K:][tx]]
        return bf.fixed(links.sin_aoa[tx], self.scenario.num_antennas)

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
            z = self._H_all.T.reshape(-1) * np.sqrt(sc.p_max / self._noise)    # [K*M]
            parts += [z.real / (1.0 + np.abs(z.real)), z.imag / (1.0 + np.abs(z.imag))]
        obs = np.concatenate(parts).astype(np.float32)
        # one clip bounds every feature to the Box (gain feature to [0, 1], velocity and angle
        # to [-1, 1]; the rest are in range by construction)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

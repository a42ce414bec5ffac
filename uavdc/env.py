"""The Gymnasium environment of the data-collection MDP (Section III-A of the paper): the
one-copy view of :class:`uavdc.vec_env.VecDataCollectionEnv`, where the MDP is written."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .beamforming import BEAMFORMERS
from .config import Scenario
from .vec_env import ObservationLayout, VecDataCollectionEnv, copy_info

__all__ = ["DataCollectionEnv", "BEAMFORMERS", "ObservationLayout"]


class DataCollectionEnv(gym.Env):
    """
    ## Description

    A UAV with an M-antenna half-wavelength ULA flies at altitude H over K fixed ground nodes
    (GNs) in an L x L area for N slots of tau seconds, collecting uplink data. Each slot the
    agent picks the UAV's move and every GN's transmit power; the GNs within the coverage radius
    d_th of the UAV are scheduled and transmit; the UAV separates them with a receive beamformer
    (``mmse``: closed-form optimum of the inner problem P2; ``sca``: the paper's SCA-SDR;
    ``codebook``: DFT beams picked by the agent (ALO); ``fixed``: beams from the geometry alone
    (FBS), see ``Scenario.fixed_beams``; or any rule registered in
    :data:`uavdc.beamforming.BEAMFORMERS`).

    This env is the one-copy view of :class:`uavdc.vec_env.VecDataCollectionEnv`, where the MDP
    is written (``self.vector``): ``reset`` starts its one copy on this env's ``np_random`` and
    ``step`` steps it, so a copy of the vector env given the same seed, layout and actions is
    this env bit for bit.

    ## Slot timing (``Scenario.slot_timing``; docs/readings.md)

    ``transmit_then_move`` (default, Algorithm 1 literally): the observation before slot n holds q[n]
    and the channel H[n] drawn there (all K columns); step(a) transmits at q[n] on exactly that
    H[n] with a's powers (and beams), coverage decided at q[n], scores eq. (13), then flies a's
    move to q[n+1] and draws H[n+1] there for the next observation. ``reset`` draws H[1] at
    q[1] = start. Both timings make N transmissions and N moves: here the N-th move is flown
    and constrained like any other (its P_out counts) but nothing transmits after it, since the
    mission has ended; the terminal observation (q[N+1], H[N+1]) is never acted on.

    ``move_then_transmit``: slot n flies the UAV from q[n-1] to q[n] (q[0] = start,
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
    ``scheduled`` (coverage at the start). With ``sca`` also ``sca_failures`` this slot (a
    registered rule may report its own diagnostics the same way). With a beamformer whose beams
    the agent picks (``codebook``) the beam diagnostic, (K,) int, -1 for GNs that did not transmit:
    ``beam_chosen`` (the agent's DFT beam), ``beam_best`` (the DFT beam with the largest
    |w^H h_k|^2 on this slot's channel, i.e. the max-SNR beam ignoring interference) and
    ``beam_geometric`` (the DFT beam nearest the geometric AoA from the transmitting position).
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: Scenario | None = None, beamformer: str = "mmse",
                 observation: str = "compact", layout_seed: int = 0,
                 sca_options: dict[str, Any] | None = None):
        super().__init__()
        self.vector = VecDataCollectionEnv(scenario, [layout_seed], beamformer, observation, sca_options)
        """the one-copy vector env this env is a view of (every step goes through it)"""
        v = self.vector
        self.scenario, self.beamformer, self.observation_mode = v.scenario, v.beamformer, v.observation_mode
        self.rule, self.mover, self.channel = v.rule, v.mover, v.channel
        self.gn_positions = v.gn_positions[0]                                    # [K, 2] m
        self.action_space = v.single_action_space
        self.observation_space = v.single_observation_space
        self.observation_layout = v.observation_layout
        self._state = "unset"                                                    # unset | running | done

    @property
    def observed_channel(self) -> np.ndarray | None:
        """The M x K channel the current observation describes: the one copy of
        :attr:`uavdc.vec_env.VecDataCollectionEnv.observed_channel`."""
        H = self.vector.observed_channel
        return None if H is None else H[0]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, infos = self.vector.begin([self.np_random])
        self._state = "running"
        return obs[0], copy_info(infos, 0)

    def step(self, action):
        if self._state != "running":
            raise RuntimeError("step() called before reset()" if self._state == "unset" else
                               "step() called after the episode terminated; call reset()")
        obs, reward, terminated, _, infos = self.vector.step(self.vector.check_actions(action, "action", single=True))
        if terminated[0]:
            self._state = "done"
        return obs[0], float(reward[0]), bool(terminated[0]), False, copy_info(infos, 0)

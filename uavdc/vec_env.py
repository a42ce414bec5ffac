"""The data-collection MDP, written once over a stack of S copies: a ``gymnasium.vector.VectorEnv``.

:class:`VecDataCollectionEnv` is the model of Section III-A (docs/model.md; the equations, the
slot timings, the spaces and the reward are described on :class:`uavdc.env.DataCollectionEnv`,
its one-copy view) with a leading copy axis on every array: S GN layouts, S UAVs, S fading
streams. Copy s has its own ``numpy.random.Generator``, seeded exactly as Gymnasium seeds an
env's ``np_random`` in ``reset(seed=...)``; everything after the draws (links, channel, beams,
SINR, rates, reward, observation) is array arithmetic over ``[S, ...]`` in which no copy's
numbers read another copy's. So a copy's trajectory does not depend on which copies share its
stack, and copy 0 given the seed, layout and actions of a :class:`DataCollectionEnv` is that
env bit for bit (the env is this class with S = 1).

Links and fading come from the channel model (:class:`uavdc.channel.Channel` unless
``Scenario.channel_model`` names another), moves from
:class:`uavdc.geometry.Mover`, and the SINR from the beamformer registry
(:data:`uavdc.beamforming.BEAMFORMERS`), the same rule in training and in evaluation.

``gymnasium.make_vec("uavdc/DataCollection-v0", num_envs=S, vectorization_mode="vector_entry_point")``
builds one with S copies of one layout (``layout_seed``, as S ``gymnasium.make`` copies would
have); the trainer gives each copy its own (``layout_seeds``).

Episode end and autoreset: every episode has N slots, so the copies start and end their episodes
in lockstep. The autoreset mode is ``AutoresetMode.NEXT_STEP`` (``metadata["autoreset_mode"]``):
the step after the N-th resets every copy (continuing its fading stream), ignores the actions and
returns the first observation with reward 0, ``terminated`` and ``truncated`` False and the reset
infos. Calling ``reset`` yourself at episode end (as the trainer and the evaluation do) is the same.

Infos are vector-style: a dict of arrays with the leading copy axis, every key present for every
copy (so there are no ``_key`` masks): the keys of the Gymnasium env's ``info`` (its "Info"
section), each ``[S, ...]``; :func:`copy_info` takes one copy's dict, that env's ``info``.

Shapes: S copies, K GNs, M antennas, obs_dim observation entries.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import beamforming as bf
from .channel import make_channel
from .config import OBSERVATION_MODES, Scenario, check_count
from .geometry import Mover, gn_layout

__all__ = ["VecDataCollectionEnv", "ObservationLayout", "copy_info", "GAIN_DB_RANGE"]

GAIN_DB_RANGE = (-30.0, 50.0)
"""channel-gain features: a full-power MRC SNR in dB, mapped from this range onto [0, 1] (clipped)"""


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


def copy_info(infos: dict[str, Any], index: int) -> dict[str, Any]:
    """Copy ``index``'s entries of vector-style ``infos`` (scalars as Python numbers)."""
    out = {}
    for key, value in infos.items():
        v = value[index]
        out[key] = v.item() if isinstance(v, np.generic) else v.copy()
    return out


class VecDataCollectionEnv(VectorEnv):
    """S copies of the data-collection MDP, stepped together.

    ``layout_seeds`` [S]: the GN layout of each copy (``gn_layout`` from
    ``default_rng([seed, 0x6E])``); without them ``num_envs`` copies (default 1) of
    ``layout_seed``'s layout. ``reset(seed=...)`` seeds the fading streams: an int seeds copy s
    with ``seed + s`` (Gymnasium's convention), a list one seed per copy (None: that copy
    continues its stream), None continues every stream. ``step(actions)`` takes int
    ``[S, n_branches]`` in the single env's ``MultiDiscrete`` layout.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, scenario: Scenario | None = None, layout_seeds=None, beamformer: str = "mmse",
                 observation: str = "compact", sca_options: dict[str, Any] | None = None, *,
                 num_envs: int | None = None, layout_seed: int = 0) -> None:
        if scenario is None:
            scenario = Scenario()
        if not isinstance(scenario, Scenario):
            raise TypeError(f"scenario: expected a uavdc.Scenario, got {type(scenario).__name__}")
        rule = bf.get_beamformer(beamformer)
        if observation not in OBSERVATION_MODES:
            raise ValueError(f"observation={observation!r}: unknown; valid: {list(OBSERVATION_MODES)}")
        if layout_seeds is None:
            layout_seeds = [layout_seed] * (1 if num_envs is None else check_count("num_envs", num_envs, 1))
        seeds = [check_count("layout_seeds", s, 0) for s in np.atleast_1d(layout_seeds).tolist()]
        if not seeds:
            raise ValueError(f"layout_seeds={layout_seeds!r}: need >= 1 non-negative seed")
        if num_envs is not None and num_envs != len(seeds):
            raise ValueError(f"num_envs={num_envs!r}: {len(seeds)} layout_seeds given")
        self.scenario = sc = scenario
        self.beamformer = beamformer
        self.rule = rule
        """the registered :class:`~uavdc.beamforming.Beamformer` of ``beamformer`` (its SINR rule and
        whether the agent picks beams)"""
        self.observation_mode = observation
        self.sca_options = dict(sca_options or {})
        self.layout_seeds = tuple(seeds)
        self.num_envs = S = len(seeds)
        K, M = sc.num_gns, sc.num_antennas

        self.mover = Mover(sc)
        self.channel = make_channel(sc)
        self.gn_positions = np.stack([gn_layout(sc, np.random.default_rng([s, 0x6E])) for s in seeds])  # [S, K, 2] m
        self._static_obs = (self.gn_positions / sc.area).reshape(S, 2 * K)           # [S, 2K], fixed per layout
        self._power_table = np.linspace(0.0, sc.p_max, sc.power_levels)              # [G] W
        self._noise = sc.noise_power
        self._d_ref = sc.reference_volume
        self._gain_scale = sc.p_max * M / self._noise      # chi -> expected full-power MRC SNR
        self._num_beams = sc.num_codebook_beams
        self._codebook = bf.codebook(M, self._num_beams)                             # [M, |W|] unit-norm DFT beams
        self._beam_sin = bf.codebook_directions(self._num_beams)                     # [|W|] where they point
        self._literal = sc.slot_timing == "transmit_then_move"
        # the whole M x K channel is drawn per slot when an observation shows it, or when the
        # slot transmits on the channel observed before it (then the fading stream is the same
        # in every observation mode); otherwise only the transmitting GNs' columns
        self._draw_all = self._literal or observation != "summary"

        nvec = [sc.distance_levels, sc.heading_levels] + [sc.power_levels] * K
        if rule.agent_beams:
            nvec += [self._num_beams] * K
        self.single_action_space = spaces.MultiDiscrete(np.array(nvec, dtype=np.int64))
        self.action_space = batch_space(self.single_action_space, S)
        self._nvec = self.single_action_space.nvec
        low, high = self._bounds()
        self.single_observation_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, S)
        self._obs_low, self._obs_high = self.single_observation_space.low, self.single_observation_space.high
        self.observation_layout = self._layout()

        self._rngs: list[np.random.Generator] | None = None      # one per copy, set by reset
        self._beams_of: np.ndarray | None = None                  # the channels _beams last read
        self._n = 0
        self._started = False

    # -- Gymnasium API ----------------------------------------------------------------------------
    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        """Start an episode in every copy (see the class docstring for ``seed``); returns
        (obs [S, obs_dim], infos)."""
        S = self.num_envs
        if seed is None:
            seeds = [None] * S
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds = [int(seed) + s for s in range(S)]
        else:
            seeds = list(seed)
            if len(seeds) != S:
                raise ValueError(f"seed: need {S} seeds (one per copy), got {len(seeds)}")
        rngs = list(self._rngs) if self._rngs is not None else [None] * S
        for s, value in enumerate(seeds):
            if value is not None or rngs[s] is None:           # an unseeded first reset: OS entropy
                rngs[s] = seeding.np_random(None if value is None else int(value))[0]
        return self.begin(rngs)

    def begin(self, generators: list[np.random.Generator]):
        """Start an episode in every copy drawing from ``generators`` (one per copy, kept and
        used as they are: the Gymnasium env passes its ``np_random``). Returns (obs, infos)."""
        sc = self.scenario
        S, K = self.num_envs, sc.num_gns
        if len(generators) != S:
            raise ValueError(f"generators: need {S} (one per copy), got {len(generators)}")
        self._rngs = list(generators)
        self._n = 0
        self._position = np.tile([sc.start_x, sc.start_y], (S, 1)).astype(np.float64)  # [S, 2]
        self._velocity = np.zeros((S, 2))
        self._has_velocity = False                 # the first move is only speed-bounded
        self._delivered = np.zeros((S, K))
        self._sdc = np.zeros(S)
        self._served = np.zeros((S, K), dtype=bool)
        self._links = self.channel.links(self._position, self.gn_positions)
        self._H_obs = self.channel.fading(self._links, self._rngs) if self._draw_all else None  # H[1] at q[1]
        self._scheduled = self._links.distance <= sc.coverage_radius
        self._started = True
        infos = {"position": self._position.copy(), "gn_positions": self.gn_positions.copy(),
                 "served": self._served.copy(), "scheduled": self._scheduled.copy()}
        return self._observe(), infos

    def step(self, actions):
        if not self._started:
            raise RuntimeError("step() called before reset()")
        sc = self.scenario
        if self._n >= sc.num_slots:                # NEXT_STEP autoreset
            obs, infos = self.reset()
            S = self.num_envs
            return obs, np.zeros(S), np.zeros(S, dtype=bool), np.zeros(S, dtype=bool), infos
        a = self.check_actions(actions)
        K = sc.num_gns
        requested = self._power_table[a[:, 2:2 + K]]                                 # [S, K] W
        observed_sin = self._links.sin_aoa
        infos: dict[str, Any] = {}
        if self._literal:      # Algorithm 1: transmit at q[n] on the observed H[n], then fly and draw H[n+1]
            tx_position, links, scheduled = self._position, self._links, self._scheduled
            data, powers = self._transmit(self._H_obs, links, scheduled, requested, a, observed_sin, infos)
            move = self._move(a)
            self._links = self.channel.links(move.position, self.gn_positions)
            self._H_obs = self.channel.fading(self._links, self._rngs)
            self._scheduled = self._links.distance <= sc.coverage_radius
        else:                  # fly q[n-1] -> q[n], redraw the fading there, transmit at q[n]
            move = self._move(a)
            tx_position = move.position
            links = self._links = self.channel.links(move.position, self.gn_positions)
            scheduled = self._scheduled = links.distance <= sc.coverage_radius          # [S, K] 1_k[n]
            if self._draw_all:
                self._H_obs = self.channel.fading(links, self._rngs)
            data, powers = self._transmit(self._H_obs, links, scheduled, requested, a, observed_sin, infos)
        self._n += 1
        self._position, self._velocity, self._has_velocity = move.position, move.velocity, True
        self._served |= scheduled
        self._delivered += data
        self._sdc += data.sum(axis=1)
        coverage_reward = sc.coverage_bonus * self._served.sum(axis=1)                # [S] R_cover[n]
        reward = self._sdc / self._d_ref + coverage_reward - np.where(move.out_of_area, sc.out_penalty, 0.0)
        terminated = np.full(self.num_envs, self._n >= sc.num_slots)
        infos.update(data=data, powers=powers, scheduled=scheduled, served=self._served.copy(),
                     position=self._position.copy(), transmit_position=np.array(tx_position, dtype=np.float64),
                     velocity=self._velocity.copy(), acceleration_projected=move.acceleration_projected,
                     out_of_area=move.out_of_area, sdc=self._sdc.copy(), coverage_reward=coverage_reward)
        return self._observe(), reward, terminated, np.zeros(self.num_envs, dtype=bool), infos

    @property
    def observed_channel(self) -> np.ndarray | None:
        """The [S, M, K] channels the current observations describe (a copy): under
        ``transmit_then_move`` the ones the next step transmits on; under ``move_then_transmit``
        the last slot's draws (None in ``summary`` mode, which draws only transmitting GNs)."""
        return None if self._H_obs is None else self._H_obs.copy()

    def single(self, index: int):
        """The Gymnasium env of copy ``index`` (its layout; fresh episode state), e.g. for a
        heuristic policy that reads the env it acts in."""
        from .env import DataCollectionEnv

        return DataCollectionEnv(self.scenario, self.beamformer, self.observation_mode,
                                 layout_seed=self.layout_seeds[index], sca_options=self.sca_options)

    def check_actions(self, actions, name: str = "actions", single: bool = False) -> np.ndarray:
        """``actions`` as an int array [S, n_branches], or a ValueError naming the bad entry.
        ``single``: ``actions`` is one copy's action [n_branches] (the Gymnasium env's), named
        and indexed as such in the error, and returned as [1, n_branches]."""
        a = np.asarray(actions)
        shape = (self._nvec.size,) if single else (self.num_envs, self._nvec.size)
        if a.shape != shape or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"{name}: expected an integer array of shape {shape}, "
                             f"got {a.dtype} array of shape {a.shape}")
        bad = (a < 0) | (a >= self._nvec)
        if bad.any():
            where = tuple(int(x) for x in np.argwhere(bad)[0])
            i = where[-1]
            raise ValueError(f"{name}[{', '.join(map(str, where))}]={int(a[where])}: outside "
                             f"[0, {int(self._nvec[i]) - 1}] (action space {self.single_action_space})")
        return a[None] if single else a

    # -- internals --------------------------------------------------------------------------------
    def _move(self, a: np.ndarray):
        return self.mover.move_stack(self._position, self._velocity if self._has_velocity else None,
                                     a[:, 0], a[:, 1])

    def _transmit(self, H, links, scheduled, requested, a, observed_sin, infos):
        """Eqs. (5)-(7) for every copy: data and powers [S, K] of the scheduled GNs with
        nonzero power; the silent GNs carry power 0, so they neither transmit nor interfere.
        The rule runs every slot, transmissions or not, so its infos have the same keys in
        every slot."""
        sc = self.scenario
        S, K = self.num_envs, sc.num_gns
        tx = scheduled & (requested > 0)                                             # [S, K]
        P = np.where(tx, requested, 0.0)                                             # [S, K] W
        chosen = a[:, 2 + K:] if self.rule.agent_beams else None                   # [S, K]
        if self.rule.agent_beams:
            for key in ("beam_chosen", "beam_best", "beam_geometric"):
                infos[key] = np.full((S, K), -1, dtype=np.int64)
        if H is None:                                   # summary mode, moved first: draw tx only
            H = self.channel.fading(links, self._rngs, [np.flatnonzero(t) for t in tx])
        # the codebook's power table when the rule or the observation reads it (once per draw)
        table = self._beams(H)[0] if self.rule.agent_beams or self.observation_mode == "compact" else None
        slot = bf.Slot(H, P, self._noise, links.sin_aoa, observed_sin, chosen, self._codebook,
                       sc.fixed_beams, self.sca_options, beam_power=table)
        gamma = self.rule.sinr(slot)                                                # [S, K] eq. (5)
        infos.update(slot.info)
        if self.rule.agent_beams:
            infos["beam_chosen"][tx] = chosen[tx]
            infos["beam_best"][tx] = self._beams(H)[1][tx]
            infos["beam_geometric"][tx] = bf.nearest_beam(links.sin_aoa, self._num_beams)[tx]
        data = np.where(tx, sc.tau * sc.bandwidth * np.log2(1.0 + gamma), 0.0)      # [S, K] bit, eqs. (6), (7)
        return data, P

    def _beams(self, H: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The codebook on the channels ``H`` [S, M, K]: the power table |w_i^H h_k|^2
        [S, |W|, K], the strongest beam [S, K] and its power [S, K]; computed once per channel
        draw (the transmission and the observation of a slot read the same draw)."""
        if self._beams_of is not H:
            table = bf.beam_power(H, self._codebook)
            best = np.argmax(table, axis=1)                                          # [S, K]
            self._beams_of = H
            self._beams_read = table, best, np.take_along_axis(table, best[:, None], axis=1)[:, 0]
        return self._beams_read

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The Box of one observation, block by block as :meth:`_observe` builds it."""
        K, M = self.scenario.num_gns, self.scenario.num_antennas
        low = np.concatenate([np.zeros(2), -np.ones(2), np.zeros(1),
                              np.zeros(2 * K), np.zeros(K), -np.ones(K), np.zeros(K), np.zeros(K)])
        high = np.ones(5 + 6 * K)
        if self.observation_mode == "full":
            low, high = np.concatenate([low, -np.ones(2 * M * K)]), np.concatenate([high, np.ones(2 * M * K)])
        elif self.observation_mode == "compact":
            low = np.concatenate([low, np.zeros(K), -np.ones(K), np.zeros(K)])
            high = np.concatenate([high, np.ones(3 * K)])
        return low, high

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
        """Every copy's observation: [S, obs_dim] float32, clipped to the Box."""
        sc = self.scenario
        S = self.num_envs
        lo, hi = GAIN_DB_RANGE
        gain_feat = (10.0 * np.log10(self._links.large_scale * self._gain_scale) - lo) / (hi - lo)  # [S, K]
        parts = [self._position / sc.area, self._velocity / sc.v_max,
                 np.full((S, 1), self._n / sc.num_slots), self._static_obs, gain_feat, self._links.sin_aoa,
                 self._scheduled.astype(np.float64), self._delivered / (self._delivered + self._d_ref)]
        if self.observation_mode == "full":
            z = self._H_obs.transpose(0, 2, 1).reshape(S, -1) * np.sqrt(sc.p_max / self._noise)  # [S, K*M]
            parts += [z.real / (1.0 + np.abs(z.real)), z.imag / (1.0 + np.abs(z.imag))]
        elif self.observation_mode == "compact":
            H = self._H_obs                                                          # [S, M, K]
            energy = np.maximum(np.einsum("smk,smk->sk", H.conj(), H).real, np.finfo(float).tiny)  # ||h_k||^2
            inst_db = 10.0 * np.log10(energy * sc.p_max / self._noise)               # [S, K] full-power MRC SNR
            _, best, best_power = self._beams(H)                                     # [S, K], [S, K]
            parts += [(inst_db - lo) / (hi - lo), self._beam_sin[best], best_power / energy]
        obs = np.concatenate(parts, axis=1).astype(np.float32)
        # one clip bounds every feature to the Box (gain features to [0, 1], velocity and angle
        # to [-1, 1], share to [0, 1] against rounding; the rest are in range by construction)
        return np.clip(obs, self._obs_low, self._obs_high)

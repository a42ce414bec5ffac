"""The data-collection MDP over a stack of S seeds at once, for the seed-stacked trainer.

:class:`VecDataCollectionEnv` is the model of :class:`uavdc.env.DataCollectionEnv` (same
equations, same defaults, both slot timings, every beamformer and observation mode) with a
leading seed axis on every array: S GN layouts, S UAVs, S fading streams. Seed s has its own
``numpy.random.Generator``, seeded exactly as the Gymnasium env seeds ``np_random`` in
``reset(seed=...)``, and draws from it in the same order and sizes; everything after the draws
(links, channel, beams, SINR, rates, reward, observation) is array arithmetic over
``[S, ...]`` in which no seed's numbers read another seed's. So:

- a seed's trajectory does not depend on which seeds share its stack (tested bit for bit);
- with S = 1 and the same actions it matches the Gymnasium env to float rounding (tested; the
  order of a few sums differs: here the MMSE solve and the SINR run over all K columns with
  zero power on the silent GNs, the Gymnasium env over the transmitting columns only).

The Gymnasium env stays the interface for outside agents and for evaluation; this class is a
plain object (``reset`` / ``step`` on arrays), not a ``gymnasium.vector.VectorEnv``: every
seed's episode has N slots, so the stack starts and ends its episodes in lockstep and there is
no autoreset to handle. It returns what the trainer needs and nothing more: observation,
reward, and the per-GN data and powers of the slot (no beam diagnostics).

Shapes: S seeds, K GNs, M antennas, C paths, obs_dim observation entries.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium.utils import seeding

from . import beamforming as bf
from .config import Scenario
from .env import _GAIN_DB_HI, _GAIN_DB_LO, DataCollectionEnv
from .geometry import _SLACK, Mover, gn_layout

__all__ = ["VecDataCollectionEnv", "VecStep"]


@dataclass
class VecStep:
    """What one lockstep slot returns, every array with the leading seed axis."""

    obs: np.ndarray          # [S, obs_dim] float32, the next observation
    reward: np.ndarray       # [S] eq. (13)
    terminated: bool         # the N-th slot (all seeds at once)
    data: np.ndarray         # [S, K] bit delivered this slot
    powers: np.ndarray       # [S, K] W actually transmitted
    out_of_area: np.ndarray  # [S] bool: the requested move would have left the area


class VecDataCollectionEnv:
    """S copies of the data-collection MDP, one per layout seed, stepped together.

    ``layout_seeds`` ``[S]``: GN layout of copy s, as ``DataCollectionEnv(layout_seed=...)``.
    ``reset(seeds)`` seeds every copy's fading stream (a list of S ints, or None to continue
    the streams); ``step(actions)`` takes int ``[S, n_branches]`` in the Gymnasium env's
    ``MultiDiscrete`` layout. ``single(s)`` is the Gymnasium env of copy s (same layout),
    whose ``observation_space``, ``action_space`` and ``observation_layout`` this stack
    shares.
    """

    def __init__(self, scenario: Scenario, layout_seeds, beamformer: str = "mmse",
                 observation: str = "compact", sca_options: dict | None = None) -> None:
        seeds = [int(s) for s in np.atleast_1d(layout_seeds)]
        if not seeds or min(seeds) < 0:
            raise ValueError(f"layout_seeds={layout_seeds!r}: need >= 1 non-negative seed")
        # the spaces and the observation layout are the Gymnasium env's (which also checks
        # the scenario, the beamformer and the observation mode, naming the bad one)
        template = DataCollectionEnv(scenario, beamformer, observation, layout_seed=seeds[0])
        self.scenario = sc = scenario
        self.beamformer = beamformer
        self.observation_mode = observation
        self.sca_options = dict(sca_options or {})
        self.layout_seeds = tuple(seeds)
        self.num_envs = S = len(seeds)
        K, M, C = sc.num_gns, sc.num_antennas, sc.num_paths
        self.observation_space = template.observation_space
        self.action_space = template.action_space
        self.observation_layout = template.observation_layout
        self._nvec = self.action_space.nvec
        self._obs_low = self.observation_space.low
        self._obs_high = self.observation_space.high

        self.mover = Mover(sc)
        # The border fallback picks the admissible candidate velocity closest to the requested
        # one. Requested velocities come from a table (distance level x heading level), so
        # every candidate's squared distance to each is computed once, with the same einsum as
        # the brute-force argmin, and the candidates are ranked by it (stable: ties keep the
        # lower index, as argmin does); a step then takes the first admissible one in rank order.
        cand = self.mover._candidates                                                # [Q, 2] m/s
        v_table = (self.mover.distances / sc.tau)[:, None, None] * self.mover.headings[None]  # [D, H, 2]
        diff = cand[None] - v_table.reshape(-1, 1, 2)                               # [D*H, Q, 2]
        self._cand_rank = np.argsort(np.einsum("nqi,nqi->nq", diff, diff), axis=1,
                                     kind="stable").astype(np.int32)                 # [D*H, Q]
        self._cand_step = np.ascontiguousarray((cand * sc.tau).T)                    # [2, Q] m per slot
        self.gn_positions = np.stack([                                               # [S, K, 2] [m]
            gn_layout(sc, np.random.default_rng([s, 0x6E])) for s in seeds])
        self._static_obs = (self.gn_positions / sc.area).reshape(S, 2 * K)           # [S, 2K]
        self._power_table = np.linspace(0.0, sc.p_max, sc.power_levels)              # [G] W
        self._noise = sc.noise_power
        self._d_ref = sc.reference_volume
        self._gain_scale = sc.p_max * M / self._noise
        self._num_beams = sc.num_codebook_beams
        self._codebook = bf.codebook(M, self._num_beams)                             # [M, |W|]
        self._codebook_h = np.ascontiguousarray(self._codebook.conj().T)              # [|W|, M]
        self._beam_sin = bf.codebook_directions(self._num_beams)                     # [|W|]
        self._pi_m = np.pi * np.arange(M, dtype=np.float64)                          # [M]
        self._spread = np.deg2rad(sc.aoa_spread_deg)
        self._eye = np.eye(M)
        self._literal = sc.slot_timing == "transmit_then_move"
        self._draw_all = self._literal or observation != "summary"                   # as the Gymnasium env
        self._C = C
        self._rngs: list[np.random.Generator] | None = None   # per copy, set by reset(seeds)
        self._n = 0
        self._started = False

    def info(self, index: int) -> dict:
        """Copy ``index``'s state as the Gymnasium env's ``info`` after its last step (or reset):
        ``position``, ``served``, ``velocity`` (None before the first move), for heuristic
        policies acting inside the stack (the greedy warm-up)."""
        return {"position": self._position[index].copy(), "served": self._served[index].copy(),
                "velocity": self._velocity[index].copy() if self._has_velocity else None}

    def single(self, index: int) -> DataCollectionEnv:
        """The Gymnasium env of copy ``index`` (its layout; fresh episode state)."""
        return DataCollectionEnv(self.scenario, self.beamformer, self.observation_mode,
                                 layout_seed=self.layout_seeds[index], sca_options=self.sca_options)

    # -- channel ------------------------------------------------------------------------------
    def _links(self, position: np.ndarray):
        """Large-scale part at ``position`` [S, 2]: distance, chi, sin(AoA), each [S, K]."""
        sc = self.scenario
        delta = self.gn_positions - position[:, None, :]                             # [S, K, 2]
        d = np.sqrt(delta[..., 0] ** 2 + delta[..., 1] ** 2 + sc.altitude ** 2)     # [S, K] 3-D [m]
        return d, sc.beta0 * d ** (-sc.pathloss_exponent), delta[..., 0] / d

    def _fading(self, large_scale: np.ndarray, sin_aoa: np.ndarray, subsets=None) -> np.ndarray:
        """Eq. (3) for every copy: H ``[S, M, K]`` complex. ``subsets``: per copy the GN indices
        to draw (the Gymnasium env's ``fading(..., subset)``), the other columns 0; None: all."""
        S, K, C = self.num_envs, self.scenario.num_gns, self._C
        offsets = np.zeros((S, K, C))                                                # [S, K, C] rad
        normal = np.zeros((2, S, K, C))                                              # real, imaginary parts
        for s, rng in enumerate(self._rngs):           # the draws, per seed, in the env's order
            idx = slice(None) if subsets is None else subsets[s]
            n = K if subsets is None else len(subsets[s])
            if n == 0:
                continue
            if C > 1:
                offsets[s, idx, 1:] = rng.uniform(-self._spread, self._spread, size=(n, C - 1))
            # the env's two draws of n x C normals (real parts, then imaginary) as one call of
            # 2 x n x C: a Generator's normals do not depend on how a stream is cut into calls
            normal[:, s, idx] = rng.standard_normal((2, n, C))
        xi = (normal[0] + 1j * normal[1]) * np.sqrt(0.5)                             # [S, K, C] CN(0, 1)
        sin_rho = np.sin(np.arcsin(sin_aoa)[..., None] + offsets)                   # [S, K, C]
        # steering entries e^{j pi m sin rho} = z^m with z = e^{j pi sin rho}: one complex
        # exponential per path and a running product over the M antennas (about M ulp of
        # rounding, instead of M cos/sin per path)
        z = np.empty(sin_rho.shape, dtype=np.complex128)
        z.real, z.imag = np.cos(np.pi * sin_rho), np.sin(np.pi * sin_rho)
        theta = np.empty((self.scenario.num_antennas, *z.shape), dtype=np.complex128)   # [M, S, K, C]
        theta[0] = 1.0
        theta[1:] = z
        np.cumprod(theta, axis=0, out=theta)
        H = np.einsum("mskc,skc->smk", theta, xi) * np.sqrt(large_scale / C)[:, None, :]  # [S, M, K]
        if subsets is not None:
            drawn = np.zeros((S, K), dtype=bool)
            for s, idx in enumerate(subsets):
                drawn[s, idx] = True
            H *= drawn[:, None, :]
        return H

    # -- API ------------------------------------------------------------------------------------
    def reset(self, seeds=None) -> np.ndarray:
        """Start an episode in every copy; ``seeds`` [S] re-seeds the fading streams (as
        ``DataCollectionEnv.reset(seed=...)``), None continues them. Returns obs [S, obs_dim]."""
        sc = self.scenario
        S, K = self.num_envs, sc.num_gns
        if seeds is not None:
            seeds = [int(s) for s in np.atleast_1d(seeds)]
            if len(seeds) != S:
                raise ValueError(f"seeds: need {S} (one per copy), got {len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        elif self._rngs is None:
            raise ValueError("reset(seeds=None) before the first seeded reset: every draw of a "
                             "run comes from its seed, so the first reset needs seeds")
        self._n = 0
        self._position = np.tile([sc.start_x, sc.start_y], (S, 1)).astype(np.float64)  # [S, 2]
        self._velocity = np.zeros((S, 2))
        self._has_velocity = False                 # the first move is only speed-bounded
        self._delivered = np.zeros((S, K))
        self._sdc = np.zeros(S)
        self._served = np.zeros((S, K), dtype=bool)
        self._dist, self._chi, self._sin = self._links(self._position)
        self._H_obs = self._fading(self._chi, self._sin) if self._draw_all else None
        self._scheduled = self._dist <= sc.coverage_radius
        self._started = True
        return self._observe()

    def step(self, actions) -> VecStep:
        if not self._started:
            raise RuntimeError("step() called before reset()")
        sc = self.scenario
        if self._n >= sc.num_slots:
            raise RuntimeError("step() called after the episode terminated; call reset()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs, self._nvec.size) or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"actions: expected an integer array of shape "
                             f"{(self.num_envs, self._nvec.size)}, got {a.dtype} {a.shape}")
        if ((a < 0) | (a >= self._nvec)).any():
            raise ValueError(f"actions: outside the action space {self.action_space}")
        K = sc.num_gns
        requested = self._power_table[a[:, 2:2 + K]]                                 # [S, K] W
        observed_sin = self._sin
        if self._literal:      # transmit at q[n] on the observed H[n], then fly and draw H[n+1]
            scheduled = self._scheduled
            data, powers = self._transmit(self._H_obs, self._chi, self._sin, scheduled, requested, a,
                                          observed_sin)
            position, velocity, out = self._move(a)
            self._dist, self._chi, self._sin = self._links(position)
            self._H_obs = self._fading(self._chi, self._sin)
            self._scheduled = self._dist <= sc.coverage_radius
        else:                  # fly q[n-1] -> q[n], redraw the fading there, transmit at q[n]
            position, velocity, out = self._move(a)
            self._dist, self._chi, self._sin = self._links(position)
            scheduled = self._scheduled = self._dist <= sc.coverage_radius
            H = None
            if self._draw_all:
                H = self._H_obs = self._fading(self._chi, self._sin)
            data, powers = self._transmit(H, self._chi, self._sin, scheduled, requested, a, observed_sin)
        self._n += 1
        self._position, self._velocity, self._has_velocity = position, velocity, True
        self._served |= scheduled
        self._delivered += data
        self._sdc += data.sum(axis=1)
        reward = (self._sdc / self._d_ref + sc.coverage_bonus * self._served.sum(axis=1)
                  - np.where(out, sc.out_penalty, 0.0))                              # [S] eq. (13)
        return VecStep(self._observe(), reward, self._n >= sc.num_slots, data, powers, out)

    # -- internals --------------------------------------------------------------------------------
    def _move(self, a: np.ndarray):
        """The discrete move of every copy, projected as :class:`uavdc.geometry.Mover` does:
        the acceleration bound (2) from the second move on, then the area (slide along the
        border; the rare corner case per copy through the Mover itself)."""
        sc, mover = self.scenario, self.mover
        tau, area = sc.tau, sc.area
        v_req = (mover.distances[a[:, 0]] / tau)[:, None] * mover.headings[a[:, 1]]   # [S, 2] m/s
        v = v_req.copy()
        if self._has_velocity:
            prev = self._velocity
            dv = v - prev                                                            # [S, 2]
            dv_norm = np.hypot(dv[:, 0], dv[:, 1])                                   # [S]
            limit = sc.a_max * tau
            hit = dv_norm > limit + _SLACK
            if hit.any():
                v[hit] = prev[hit] + dv[hit] * (limit / dv_norm[hit])[:, None]
        new_pos = self._position + v * tau                                           # [S, 2]
        out = ~np.all((new_pos >= 0.0) & (new_pos <= area), axis=1)                 # [S]
        if out.any():
            # slide along the border: the componentwise clip of the move, kept where it is
            # admissible (speed (1), acceleration (2)); elsewhere the admissible candidate
            # velocity closest to the requested one (Mover._closest_admissible, for all at once)
            idx = np.flatnonzero(out)
            pos = self._position[idx]
            v_box = (np.clip(new_pos[idx], 0.0, area) - pos) / tau                  # [n, 2]
            speed = np.hypot(v_box[:, 0], v_box[:, 1])
            ok = (sc.v_min - _SLACK <= speed) & (speed <= sc.v_max + _SLACK)
            if self._has_velocity:
                prev = self._velocity[idx]
                ok &= np.hypot(v_box[:, 0] - prev[:, 0], v_box[:, 1] - prev[:, 1]) <= sc.a_max * tau + _SLACK
            v[idx] = v_box
            for b in idx[~ok]:
                v[b] = self._closest_admissible(b, a[b])
            new_pos[idx] = np.clip(self._position[idx] + v[idx] * tau, 0.0, area)
        return new_pos, v, out

    def _closest_admissible(self, b: int, action: np.ndarray) -> np.ndarray:
        """The admissible candidate velocity [2] closest to copy ``b``'s requested one (the
        argmin of ``Mover._closest_admissible``): the first in the requested velocity's rank
        order whose next position stays in the area (with slack) and, from the second move on,
        within the acceleration bound of the previous velocity. Every check is the brute-force
        argmin's, elementwise, so the pick is the same bit for bit (tested)."""
        sc = self.scenario
        position = self._position[b]
        nx = position[0] + self._cand_step[0]                                       # [Q] m
        ny = position[1] + self._cand_step[1]
        lo, hi = -_SLACK, sc.area + _SLACK
        feasible = (nx >= lo) & (nx <= hi) & (ny >= lo) & (ny <= hi)                 # [Q]
        if self._has_velocity:
            dv = (self.mover._candidates - self._velocity[b])[None]                  # [1, Q, 2]
            feasible &= np.einsum("nqi,nqi->nq", dv, dv)[0] <= (sc.a_max * sc.tau + _SLACK) ** 2
        rank = self._cand_rank[action[0] * sc.heading_levels + action[1]]            # [Q]
        first = int(np.argmax(feasible[rank]))           # the first admissible in rank order
        if not feasible[rank[first]]:   # unreachable under Scenario validation
            raise RuntimeError(f"no admissible velocity from position {position} with "
                               f"v[n-1]={self._velocity[b] if self._has_velocity else None}")
        return self.mover._candidates[rank[first]]

    def _transmit(self, H, chi, sin_aoa, scheduled, requested, a, observed_sin):
        """Eqs. (5)-(7) for every copy: data and powers [S, K] of the scheduled GNs with
        nonzero power; the silent GNs carry power 0, so they neither transmit nor interfere."""
        sc = self.scenario
        S, K = self.num_envs, sc.num_gns
        tx = scheduled & (requested > 0)                                             # [S, K]
        P = np.where(tx, requested, 0.0)                                             # [S, K] W
        if not tx.any():
            return np.zeros((S, K)), P
        if H is None:                                   # summary mode, moved first: draw tx only
            H = self._fading(chi, sin_aoa, [np.flatnonzero(t) for t in tx])
        if self.beamformer == "sca":
            gamma = np.zeros((S, K))
            for s in range(S):
                idx = np.flatnonzero(tx[s])
                if idx.size:
                    W = bf.sca(H[s][:, idx], P[s, idx], self._noise, **self.sca_options)
                    gamma[s, idx] = bf.sinr(H[s][:, idx], P[s, idx], W, self._noise)
        elif self.beamformer == "mmse":
            gamma = self._mmse_sinr(H, P)
        else:
            gamma = self._sinr(H, P, self._beams(H, P, a, sin_aoa, observed_sin))
        data = np.where(tx, sc.tau * sc.bandwidth * np.log2(1.0 + gamma), 0.0)      # [S, K] bit
        return data, P

    def _mmse_sinr(self, H, P) -> np.ndarray:
        """The MMSE receiver's SINR without forming its beams (``bf.mmse_sinr``): gamma_k =
        a_k / (1 - a_k), a_k = P_k h_k^H R^{-1} h_k, R = H diag(P) H^H + sigma^2 I. [S, K]."""
        R = np.matmul(H * P[:, None, :], H.conj().transpose(0, 2, 1))               # [S, M, M]
        R += self._noise * self._eye
        X = np.linalg.solve(R, H)                                                    # [S, M, K] R^{-1} h_k
        a = P * np.einsum("smk,smk->sk", H.conj(), X).real                          # [S, K]
        return a / np.maximum(1.0 - a, np.finfo(float).tiny)

    def _beams(self, H, P, a, sin_aoa, observed_sin) -> np.ndarray:
        """Receive beams W [S, M, K] (unit-norm columns) of the codebook and fixed beamformers."""
        sc = self.scenario
        if self.beamformer == "codebook":
            chosen = a[:, 2 + sc.num_gns:]                                           # [S, K]
            return self._codebook[:, chosen].transpose(1, 0, 2)                      # [S, M, K]
        if sc.fixed_beams == "codebook_geometric":
            nearest = np.argmin(np.abs(observed_sin[..., None] - self._beam_sin), axis=2)  # [S, K]
            return self._codebook[:, nearest].transpose(1, 0, 2)
        phase = self._pi_m[None, :, None] * sin_aoa[:, None, :]                      # [S, M, K]
        return (np.cos(phase) + 1j * np.sin(phase)) / np.sqrt(sc.num_antennas)

    def _sinr(self, H, P, W) -> np.ndarray:
        """Eq. (5) for every copy and GN: [S, K]."""
        gains = np.abs(np.matmul(W.conj().transpose(0, 2, 1), H)) ** 2             # [S, K, K] |w_k^H h_j|^2
        received = gains * P[:, None, :]
        signal = np.diagonal(received, axis1=1, axis2=2)                             # [S, K]
        interference = received.sum(axis=2) - signal
        beam_energy = np.einsum("smk,smk->sk", W.conj(), W).real                     # [S, K]
        out = np.zeros_like(signal)
        np.divide(signal, interference + self._noise * beam_energy, out=out, where=beam_energy > 0)
        return out

    def _observe(self) -> np.ndarray:
        """The Gymnasium env's observation for every copy: [S, obs_dim] float32, clipped to the Box."""
        sc = self.scenario
        S = self.num_envs
        gain_feat = (10.0 * np.log10(self._chi * self._gain_scale) - _GAIN_DB_LO) / (_GAIN_DB_HI - _GAIN_DB_LO)
        parts = [self._position / sc.area, self._velocity / sc.v_max,
                 np.full((S, 1), self._n / sc.num_slots), self._static_obs, gain_feat, self._sin,
                 self._scheduled.astype(np.float64), self._delivered / (self._delivered + self._d_ref)]
        if self.observation_mode == "full":
            z = self._H_obs.transpose(0, 2, 1).reshape(S, -1) * np.sqrt(sc.p_max / self._noise)  # [S, K*M]
            parts += [z.real / (1.0 + np.abs(z.real)), z.imag / (1.0 + np.abs(z.imag))]
        elif self.observation_mode == "compact":
            H = self._H_obs                                                          # [S, M, K]
            energy = np.maximum(np.einsum("smk,smk->sk", H.conj(), H).real, np.finfo(float).tiny)
            inst_db = 10.0 * np.log10(energy * sc.p_max / self._noise)               # [S, K]
            power = np.abs(np.matmul(self._codebook_h, H)) ** 2                      # [S, |W|, K]
            best = np.argmax(power, axis=1)                                          # [S, K]
            best_power = power.max(axis=1)                                           # [S, K] power at best
            parts += [(inst_db - _GAIN_DB_LO) / (_GAIN_DB_HI - _GAIN_DB_LO),
                      self._beam_sin[best], best_power / energy]
        obs = np.concatenate(parts, axis=1).astype(np.float32)
        return np.clip(obs, self._obs_low, self._obs_high)

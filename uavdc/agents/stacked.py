"""The outer-loop learner: S seeds of one configuration trained in lockstep, their parameters
stacked on a leading seed axis. One seed is a stack of one.

Learners (docs/model.md, section 6): ``fdqn``, the paper's FDQN (dueling heads, factorised
noisy layers that do the exploring, proportional prioritised replay with beta annealed to 1);
``ddqn``, the DDQN benchmark (no dueling, no noise, epsilon-greedy drawn independently per
branch, uniform replay). Both share the target, the loss and the soft target update.

Target (BDQ, Tavakoli et al. 2018, with the double-DQN argmax of van Hasselt et al. 2016):

    a*_b = argmax_a Q_b(s', a; theta)                     online net picks, per branch
    y    = r + gamma * (1 - done) * mean_b Q'_b(s', a*_b; theta')   target net evaluates
    L    = mean_batch w_i * mean_b Huber(y_i - Q_b(s_i, a_ib; theta))

One target y is shared by every branch because the environment returns one reward for the
joint action: each branch's Q_b estimates the value of the whole joint action, not a share of
it. Averaging the branches' next-state values (rather than summing them, or giving each branch
its own max) keeps the target on the scale of one return whatever the number of branches
(2 + K, or 2 + 2K for ALO: up to 62), and BDQ found the mean operator the most stable of the
variants it tried. The loss averages over branches for the same reason; the prioritised-replay
priority of a transition is the mean over its TD terms of |y - Q_b| (+ eps). Our variants
(docs/agents.md) change the TD terms: ``q_decomposition='vdn'`` one joint term y - Q_joint,
``beam_credit='per_gn'`` one more term r_k - Q_k per beam branch (no bootstrap), masked to the
GNs that transmitted with ``beam_loss='transmitting'``, and ``demo_loss_weight`` adds DQfD's
margin loss on the demonstrations. With per-GN credit on the shared beam head the update runs
that head only where the loss reads it: not on the next state (the beam terms take no
bootstrap) and, on the current state, on the counted GNs' rows only (:meth:`StackedAgent._beam_rows`).

Huber loss (smooth L1, delta = 1) weighted by the importance weights: the reward (cumulative
SDC so far plus a coverage bonus) makes early TD errors large; the linear tail keeps one bad
transition from dominating a minibatch, and Adam rescales the gradient anyway. Each update
clips seed s's gradient to global norm ``grad_clip`` (``clip_grad_norm_`` semantics, with
seed s's own norm), then takes one ``torch.optim.Adam(fused=True)`` step over the stacked
parameters; the soft target update theta' <- tau theta + (1 - tau) theta' runs every
``target_update_interval`` updates. Gradients come from autograd on the sum of the per-seed
losses, so seed s's gradient is that of its own loss.

Why stacked: at the default sizes one update is a few MFLOP, and a training step costs
milliseconds of per-operation overhead, not arithmetic. Stacking S seeds turns S small matrix
products into one batched one and S optimiser steps into one, so the overhead is paid once
per stack, and a seed's numbers stay its own:

- randomness: seed s owns one ``torch.Generator`` seeded with its agent seed (initial weights,
  then all noise: :class:`~uavdc.agents.networks.StackedQNetwork` draws the online network,
  then the target network, which starts as a copy of the online one) and, via
  ``numpy.random.SeedSequence(seed).spawn(2)``, two numpy generators (replay sampling,
  exploration), drawn seed by seed; no global RNG is read;
- every number: a batched matmul computes each slice as the plain matmul of that slice
  (``tests/test_stacked.py`` checks a seed alone against the same seed in a stack, bit for
  bit), clipping uses seed s's norm, and Adam is elementwise;
- failure: a seed whose reward, loss or gradient turns non-finite is marked failed (its error
  kept in ``failures``), its gradient is zeroed and its replay no longer updated, and the other
  seeds go on unchanged.

Schedules run on environment steps (calls to ``store``): PER beta goes linearly from
``per_beta0`` to 1 over ``total_steps``; epsilon from ``eps_start`` to ``eps_end`` over
``eps_decay_fraction * total_steps``. ``update`` does nothing until the buffers hold
``max(learning_starts, batch_size)`` transitions; how often it is called (``train_every``,
``updates_per_step``) is the trainer's business.

Shapes: S seeds, B batch, nb branches, n_head head outputs, K GNs.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from ..config import AgentConfig, check_count
from .networks import StackedQNetwork, greedy_runs, size_runs
from .replay import StackedReplay

__all__ = ["Learner", "LEARNER_KINDS", "StackedAgent"]


@dataclass(frozen=True)
class Learner:
    """What distinguishes one outer-loop learner from another; exploration is the noise when
    ``noisy``, epsilon-greedy per branch otherwise."""

    dueling: bool
    noisy: bool
    prioritized: bool


LEARNER_KINDS = {
    "fdqn": Learner(dueling=True, noisy=True, prioritized=True),
    "ddqn": Learner(dueling=False, noisy=False, prioritized=False),
}
"""learner name (``uavdc.algorithms.LEARNERS``) -> its ingredients"""


class StackedAgent:
    """S seeds of one learner on one environment shape: ``act``, ``greedy``, ``store`` and
    ``update`` take and return arrays with a leading seed axis (``[S, obs_dim]`` observations,
    ``[S, nb]`` actions); ``export(s)`` is seed s alone, a stack of one.

    ``seeds``: one agent seed per stacked seed (its generators). ``learning_starts`` overrides
    ``config.learning_starts`` (whose 0 means "the caller decides"). ``beam_branches``: the last
    branches pick one codebook beam per GN (ALO: K), for the variants; ``gn_index`` and
    ``gn_names`` (``env.observation_layout``) place each GN's features in the observation, for
    the shared beam head and its one-hot input. ``save`` / ``load`` cover the networks, the
    optimiser, the counters and every RNG state, not the replay buffer.
    """

    BEAM_CHUNK = 32
    """rows of one chunk of the shared beam head's counted rows (:meth:`_beam_rows`)"""

    def __init__(self, learner: str, obs_dim: int, branch_sizes: Sequence[int], config: AgentConfig,
                 total_steps: int, seeds: Sequence[int], *, learning_starts: int | None = None,
                 beam_branches: int = 0, gn_index: np.ndarray | None = None,
                 gn_names: Sequence[str] | None = None) -> None:
        if learner not in LEARNER_KINDS:
            raise ValueError(f"learner={learner!r}: valid: {', '.join(LEARNER_KINDS)}")
        check_count("obs_dim", obs_dim, 1)
        sizes = [int(n) for n in branch_sizes]
        if not sizes or min(sizes) < 1:
            raise ValueError(f"branch_sizes={list(branch_sizes)!r}: need >= 1 branch, each of size >= 1")
        check_count("total_steps", total_steps, 1)
        seeds = [check_count("seed", seed, 0) for seed in seeds]
        if not seeds:
            raise ValueError("seeds: need at least one")
        if learning_starts is not None:
            check_count("learning_starts", learning_starts, 0)
        check_count("beam_branches", beam_branches, 0)
        if beam_branches >= len(sizes):
            raise ValueError(f"beam_branches={beam_branches}: must leave >= 1 of the "
                             f"{len(sizes)} branches to the joint reward")
        config.check_variants(beam_branches=beam_branches > 0)
        if config.beam_head == "shared" and gn_index is None:
            raise ValueError("beam_head='shared': needs gn_index (env.observation_layout.gn_index)")
        onehot_feature = None
        if config.beam_input == "onehot":
            if gn_names is None or "best_beam_sin" not in gn_names:
                raise ValueError("beam_input='onehot': needs gn_names with 'best_beam_sin' "
                                 "(env.observation_layout.gn_names of the compact observation)")
            onehot_feature = list(gn_names).index("best_beam_sin")
        config.check_demo_replay(total_steps)        # the demonstrations' replay slots never wrap

        self.learner = learner
        kind = LEARNER_KINDS[learner]
        self.dueling, self.noisy, self.prioritized = kind.dueling, kind.noisy, kind.prioritized
        self.obs_dim, self.branch_sizes, self.n_branches = int(obs_dim), tuple(sizes), len(sizes)
        self._sizes = np.asarray(sizes, dtype=np.int64)                          # [nb]
        self.config = cfg = config
        self.total_steps = int(total_steps)
        self.seeds = seeds
        self.S = len(seeds)
        self.learning_starts = int(config.learning_starts if learning_starts is None else learning_starts)
        self.beam_branches = int(beam_branches)
        self.gn_index = None if gn_index is None else np.asarray(gn_index, dtype=np.int64)
        self.gn_names = None if gn_names is None else tuple(gn_names)
        self.per_gn_credit = cfg.beam_credit == "per_gn"
        self._joint = slice(0, len(sizes) - (self.beam_branches if self.per_gn_credit else 0))
        """the branches of the joint reward (all but the beam branches under per-GN credit)"""
        self._joint_runs = size_runs(sizes[:self._joint.stop], int(self.dueling))
        """(first head column, branches, size) of the runs of equal-size joint-reward branches"""
        self._shared_per_gn = self.per_gn_credit and cfg.beam_head == "shared"
        """per-GN credit on the shared beam head: the update reads the beam head on counted rows only"""

        # -- randomness, networks, optimiser ----------------------------------------------------
        self.generators = [torch.Generator().manual_seed(s) for s in self.seeds]
        streams = [np.random.SeedSequence(s).spawn(2) for s in self.seeds]     # replay, exploration
        self.rngs = [np.random.default_rng(explore) for _, explore in streams]

        def network(requires_grad: bool) -> StackedQNetwork:
            return StackedQNetwork(self.obs_dim, sizes, self.generators, hidden=cfg.hidden, dueling=self.dueling,
                                   noisy=self.noisy, sigma0=cfg.noisy_sigma0,
                                   gn_index=self.gn_index if cfg.beam_head == "shared" else None,
                                   beam_hidden=cfg.beam_head_hidden, onehot_feature=onehot_feature,
                                   requires_grad=requires_grad)

        self.online = network(True)
        self.target = network(False)
        self.target.load_(self.online.flat.detach(), self.online.noise)
        self.optimizer = torch.optim.Adam([self.online.flat], lr=cfg.lr, fused=True)
        self._grad = torch.zeros_like(self.online.flat)

        # -- replay: C capped at the transitions the run stores (a buffer that never wraps
        # behaves alike) -------------------------------------------------------------------------
        self.buffer = StackedReplay(min(cfg.buffer_capacity, self.total_steps), self.obs_dim, self.n_branches,
                                    [np.random.default_rng(replay) for replay, _ in streams],
                                    prioritized=self.prioritized, alpha=cfg.per_alpha, eps=cfg.per_eps,
                                    gn_rewards=self.beam_branches if self.per_gn_credit else 0,
                                    gn_masks=cfg.beam_loss == "transmitting")
        self.steps = 0
        """transitions stored (environment steps); drives the beta and epsilon schedules"""
        self.updates = 0
        """gradient updates done"""
        self._fresh_noise = False
        """the online net's noise sample is unused by any action (set by ``update``)"""
        self.failures: dict[int, str] = {}
        """seed index -> why it failed; a failed seed keeps running but is no longer trained"""

    # -- acting -----------------------------------------------------------------------------------
    @property
    def epsilon(self) -> float:
        """The epsilon-greedy schedule: linear from ``eps_start`` to ``eps_end`` over the first
        ``eps_decay_fraction * total_steps`` stored transitions."""
        cfg = self.config
        decay_steps = cfg.eps_decay_fraction * self.total_steps
        frac = 1.0 if decay_steps <= 0 else min(1.0, self.steps / decay_steps)
        return cfg.eps_start + (cfg.eps_end - cfg.eps_start) * frac

    @property
    def exploration(self) -> np.ndarray:
        """Per seed ``[S]``: with noise, the mean |sigma| over every noise scale of the online
        net (it starts near sigma0 / sqrt(fan-in) and shows how much noise is left); otherwise
        epsilon."""
        if self.noisy:
            return self.online.mean_abs_sigma()
        return np.full(self.S, self.epsilon)

    @torch.no_grad()
    def greedy(self, obs: np.ndarray, training: bool = False) -> np.ndarray:
        """argmax_a Q_b per seed and branch ``[S, nb]`` int64 for obs ``[S, obs_dim]``: on the
        current noise sample when ``training``, on the noise-free means otherwise. Draws
        nothing and leaves the noise as it is."""
        x = torch.as_tensor(obs, dtype=torch.float32).reshape(self.S, 1, self.obs_dim)   # [S, 1, obs_dim]
        out = self.online.head_output(x, self.online.weights("factorised" if training else "mean"))
        return greedy_runs(out.reshape(self.S, -1).numpy(), self.online.size_runs)    # [S, nb]

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """One action per seed and branch, int64 ``[S, nb]``, for obs ``[S, obs_dim]``.

        Exploring with noise: greedy on a noise sample no earlier action used (the one the last
        ``update`` drew and trained with, or a fresh draw when no update ran since the last
        action). Exploring without noise: epsilon-greedy, each branch independently a uniform
        random action with probability epsilon, from seed s's exploration stream. Not exploring:
        :meth:`greedy` on the means."""
        if not explore:
            return self.greedy(obs, training=False)
        if self.noisy:
            if not self._fresh_noise:
                self.online.reset_noise(self.generators)
            self._fresh_noise = False
            return self.greedy(obs, training=True)
        greedy = self.greedy(obs, training=False)
        eps = self.epsilon
        actions = np.empty_like(greedy)
        for s, rng in enumerate(self.rngs):
            mask = rng.random(self.n_branches) < eps                             # [nb] bool
            random_actions = rng.integers(0, self._sizes)                        # [nb]
            actions[s] = np.where(mask, random_actions, greedy[s])
        return actions

    # -- learning ---------------------------------------------------------------------------------
    @property
    def beta(self) -> float:
        """PER importance exponent, linear from ``per_beta0`` to 1 over ``total_steps``."""
        frac = min(1.0, self.steps / self.total_steps)
        return self.config.per_beta0 + (1.0 - self.config.per_beta0) * frac

    def store(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
              terminated: bool, gn_rewards: np.ndarray | None = None, gn_mask: np.ndarray | None = None) -> None:
        """One transition per seed: obs/next_obs ``[S, obs_dim]``, actions ``[S, nb]``, rewards
        ``[S]``, ``gn_rewards`` ``[S, K]`` (per-GN credit; ignored otherwise), ``gn_mask``
        ``[S, K]`` bool (GN k transmitted; kept with ``beam_loss='transmitting'``).
        ``terminated`` (not truncated) cuts the bootstrap. A non-finite reward fails its seed."""
        actions = np.asarray(actions)
        if actions.shape != (self.S, self.n_branches) or (actions < 0).any() or (actions >= self._sizes).any():
            raise ValueError(f"actions={actions!r}: need [S={self.S}, {self.n_branches}] indices, 0 <= a_b < "
                             f"branch_sizes[b]={list(self.branch_sizes)}")
        rewards = np.asarray(rewards, dtype=np.float64).reshape(self.S)
        finite = np.isfinite(rewards)
        if self.per_gn_credit:
            if gn_rewards is None or np.shape(gn_rewards) != (self.S, self.beam_branches):
                raise ValueError(f"gn_rewards={gn_rewards!r}: beam_credit='per_gn' needs one reward per "
                                 f"seed and beam branch [{self.S}, {self.beam_branches}]")
            finite &= np.all(np.isfinite(gn_rewards), axis=1)
        else:
            gn_rewards = None
        for s in np.flatnonzero(~finite):
            self.failures.setdefault(int(s), f"non-finite reward {rewards[s]!r} at environment step {self.steps}")
        if self.failures:                     # a failed seed's slots hold zeros from here on
            rewards = np.where(finite, rewards, 0.0)
            if gn_rewards is not None:
                gn_rewards = np.where(finite[:, None], gn_rewards, 0.0)
        if self.buffer.gn_mask is not None and gn_mask is None:
            raise ValueError("beam_loss='transmitting': store() needs gn_mask, the GNs that transmitted")
        self.buffer.add(obs, actions, rewards, next_obs, terminated, gn_rewards, gn_mask)
        self.steps += 1

    def update(self) -> np.ndarray | None:
        """One gradient step for every seed; the per-seed losses ``[S]`` (NaN for failed
        seeds), or None until the buffers hold ``max(learning_starts, batch_size)``."""
        cfg = self.config
        S, B = self.S, cfg.batch_size
        live = [s for s in range(S) if s not in self.failures]
        if not live or len(self.buffer) < max(self.learning_starts, B):
            return None
        batch = self.buffer.sample(B, self.beta)                                 # [S, B, ...]
        obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
        actions, rewards = torch.from_numpy(batch.actions), torch.from_numpy(batch.rewards)
        dones, is_weights = torch.from_numpy(batch.dones), torch.from_numpy(batch.weights)
        gn_rewards = torch.from_numpy(batch.gn_rewards) if self.per_gn_credit else None   # [S, B, K]
        if self.noisy:                        # a new noise sample, online then target
            self.online.reset_noise(self.generators)
            self.target.reset_noise(self.generators)
            self._fresh_noise = True

        online_w = self.online.weights("composed")                                # with autograd
        # per-GN credit on the shared beam head: the beam branches take no bootstrap and their
        # loss reads only the stored beam of the GNs it counts, so the next state needs no beam
        # head and, with the loss masked to the transmitting GNs, the current state only their
        # rows (DQfD's margin term reads every row)
        rows_only = self._shared_per_gn and batch.gn_mask is not None and cfg.demo_loss_weight == 0
        J = self._joint.stop
        with torch.no_grad():
            if self._shared_per_gn:
                gn_next, beams_next, next_runs = None, False, self._joint_runs
            else:
                gn_next = self.online.gn_features(next_obs) if self.online.gn_index is not None else None
                beams_next, next_runs = True, self.online.size_runs
            out_next = self.online.head_output(next_obs, online_w, gn_next, beams_next)   # [S, B, n_out]
            next_actions = torch.from_numpy(greedy_runs(
                out_next.reshape(S * B, -1).numpy(), next_runs)).view(S, B, -1)
            target_out = self.target.head_output(next_obs, self.target.weights("factorised"), gn_next, beams_next)
            q_next, joint_next = self.branch_values(target_out, next_actions)
        out = self.online.head_output(obs, online_w, beams=not rows_only)        # [S, B, n_out]
        q, joint = self.branch_values(out, actions[..., :J] if self._shared_per_gn else actions)
        not_done = 1.0 - dones
        if cfg.q_decomposition == "vdn":
            y = rewards + cfg.gamma * not_done * joint_next                       # [S, B]
            terms = [(joint - y).unsqueeze(2)]                                    # [S, B, 1]
        else:
            y = rewards + cfg.gamma * not_done * q_next[..., self._joint].mean(2)
            terms = [q[..., self._joint] - y.unsqueeze(2)]                        # [S, B, |J|]
        if self.per_gn_credit:
            if rows_only:
                beam_q = self._beam_rows(obs, actions[..., J:], batch.gn_mask, online_w)     # [S, B, K]
            elif self._shared_per_gn:
                beam_q = out.gather(2, actions[..., J:] + self.online.branch_offset[J:])
            else:
                beam_q = q[..., J:]
            beam_terms = beam_q - gn_rewards                                      # [S, B, K]
            if batch.gn_mask is not None:                                         # transmitting GNs only
                beam_terms = beam_terms * torch.from_numpy(batch.gn_mask)
            terms.append(beam_terms)
        diff = torch.cat(terms, dim=2) if len(terms) > 1 else terms[0]           # [S, B, terms]
        elementwise = F.smooth_l1_loss(diff, torch.zeros_like(diff), reduction="none")
        losses = (elementwise.mean(2) * is_weights).mean(1)                       # [S]
        if cfg.demo_loss_weight > 0:                 # DQfD's margin loss on the demonstrations
            demo = torch.from_numpy(batch.indices < self.learning_starts).to(out.dtype)   # [S, B]
            losses = losses + cfg.demo_loss_weight * (self._margin_terms(out, actions) * demo).mean(1)
        # gradients of the parameter views, gathered into one [S, P] buffer (differentiating
        # the flat leaf instead would make every view's backward write a zero-filled [S, P])
        grads = torch.autograd.grad(losses.sum(), self.online.params, allow_unused=True)
        grad = self._grad                                                         # [S, P], padding 0
        with torch.no_grad():
            for (a, b, _), g in zip(self.online.spans, grads):
                if g is not None:
                    grad[:, a:b].view(g.shape).copy_(g)

        with torch.no_grad():
            # clip_grad_norm_ per seed: g * max_norm / (norm + 1e-6) where norm > max_norm
            norms = torch.linalg.vector_norm(grad, dim=1).double()                # [S]
            loss_values = losses.detach().double()
            scale = torch.where(norms > cfg.grad_clip, cfg.grad_clip / (norms + 1e-6),
                                torch.ones_like(norms)).float()                   # [S]
            pairs = torch.stack([loss_values, norms], dim=1).tolist()            # one transfer: [S][2]
            for s in live:
                loss_s, norm_s = pairs[s]
                if not (math.isfinite(loss_s) and math.isfinite(norm_s)):
                    self.failures.setdefault(s, f"non-finite loss {loss_s} (gradient norm {norm_s}) at update "
                                                f"{self.updates + 1} (environment step {self.steps}); check "
                                                f"rewards, observations and the learning rate")
            dead = None
            if self.failures:
                dead = torch.zeros(self.S, dtype=torch.bool)
                dead[list(self.failures)] = True
                scale[dead] = 0.0
                torch.nan_to_num(grad, nan=0.0, posinf=0.0, neginf=0.0, out=grad)
            self.online.flat.grad = grad.mul_(scale.unsqueeze(1))
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        self.updates += 1
        with torch.no_grad():
            if cfg.noisy_sigma_floor > 0:
                self.online.floor_sigmas(cfg.noisy_sigma_floor)
            if self.prioritized:
                td_abs = diff.detach().abs().mean(2).numpy()                      # [S, B]
                if dead is not None:
                    td_abs = np.where(dead.numpy()[:, None], 0.0, td_abs)
                self.buffer.update_priorities(batch.indices, td_abs)
            if self.updates % cfg.target_update_interval == 0:
                self.target.flat.lerp_(self.online.flat, cfg.target_tau)
        loss_values = loss_values.numpy().copy()
        if dead is not None:
            loss_values[dead.numpy()] = np.nan
        return loss_values

    def _margin_terms(self, out: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """DQfD's large-margin term per transition ``[S, B]``, the branch mean of
        max_a [Q_b(a) + l (a != a_b)] - Q_b(a_b) for the stored actions a_b ``[S, B, nb]``.
        Q_b's state-only parts (V and the mean advantage under dueling) cancel in the
        difference, so it is computed on the head columns of each branch."""
        margin = self.config.demo_margin
        terms, first = [], 0
        for c, k, n in self.online.size_runs:                                    # k branches of n actions
            values = out[..., c:c + k * n].unflatten(-1, (k, n))                 # [S, B, k, n]
            taken = actions[..., first:first + k].unsqueeze(-1)                  # [S, B, k, 1]
            shifted = values + margin * (torch.arange(n) != taken).to(values.dtype)
            terms.append(shifted.amax(-1) - values.gather(-1, taken).squeeze(-1))  # [S, B, k]
            first += k
        return torch.cat(terms, dim=-1).mean(-1)

    def branch_values(self, out: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """From a head output ``out`` ``[S, B, n_out]`` and int64 ``actions`` ``[S, B, nb]``: the
        Q of each taken branch action ``[S, B, nb]`` and the joint Q ``[S, B]`` of the VDN variant.
        ``actions`` of every branch, or (per-GN credit, ``out`` without the shared beam head's
        blocks) of the joint-reward branches J only.

        Dueling: Q_b = V + A_b(a_b) - mean_a A_b and Q_joint = V + sum_{b in J} (A_b(a_b) -
        mean_a A_b) over the joint-reward branches J; without dueling Q_b = its head column and
        Q_joint = sum_{b in J} Q_b. With per-GN credit the beam branches' Q is their raw
        column (no V: it estimates GN k's reward, not the joint return)."""
        nb = actions.shape[-1]
        taken = out.gather(2, actions + self.online.branch_offset[:nb])           # [S, B, nb]
        if not self.dueling:
            return taken, taken[..., self._joint].sum(2)
        runs = self.online.size_runs if nb == self.n_branches else self._joint_runs
        value = out[..., 0]                                                       # [S, B]
        means = torch.cat([out[..., c:c + k * n].unflatten(-1, (k, n)).mean(-1)
                           for c, k, n in runs], dim=-1)                          # [S, B, nb] mean_a A_b
        centred = taken - means                                                   # A_b(a_b) - mean_a A_b
        q = centred + value.unsqueeze(-1)                                         # Q_b = V + centred A_b
        # Q_joint = V + sum_J centred A_b, summed without V inside (a sum over an expanded V
        # in the backward reduces differently at different S)
        joint = value + centred[..., self._joint].sum(2)
        if self.per_gn_credit and nb > self._joint.stop:
            q = torch.cat([q[..., self._joint], taken[..., self._joint.stop:]], dim=2)
        return q, joint

    def _beam_rows(self, obs: torch.Tensor, beam_actions: torch.Tensor, gn_mask: np.ndarray,
                   weights) -> torch.Tensor:
        """Q_k(s, a_k) of the stored beams ``beam_actions`` ``[S, B, K]`` from the shared beam
        head, computed on the rows the loss counts only (GN k of transition i where ``gn_mask``
        ``[S, B, K]`` is set: it transmitted), zeros elsewhere ``[S, B, K]``.

        Seed s's counted rows, in order, fill ``ceil(R_s / C)`` chunks of C = ``BEAM_CHUNK`` rows
        (the last padded with zero rows, which reach no loss term), and the chunks of all seeds
        run as one batch (:meth:`StackedQNetwork.beam_chunks`): the work follows the counted rows
        (the transmitting GNs, a small share of B K), and a seed's numbers stay its own."""
        net, C = self.online, self.BEAM_CHUNK
        S, B, K = beam_actions.shape
        n = B * K
        counted = gn_mask.reshape(S, n) > 0
        seed_of, row = np.nonzero(counted)                                        # sorted by seed, then row
        counts = counted.sum(1)                                                   # [S] R_s
        chunks = -(-counts // C)                                                  # [S]
        first_slot = np.concatenate([[0], np.cumsum(chunks * C)[:-1]])            # [S]
        rank = np.arange(len(row)) - np.concatenate([[0], np.cumsum(counts)[:-1]])[seed_of]
        index = np.full(int(chunks.sum()) * C, S * n, dtype=np.int64)             # padding: the zero row S n
        index[first_slot[seed_of] + rank] = seed_of * n + row
        index = torch.from_numpy(index)                                           # [T C]
        g = net.gn_features(obs).reshape(S * n, -1)                               # [S B K, F']
        g = torch.cat([g, g.new_zeros(1, g.shape[1])])[index].view(-1, C, g.shape[1])   # [T, C, F']
        chunk_seed = torch.from_numpy(np.repeat(np.arange(S), chunks))            # [T]
        values = net.beam_chunks(g, chunk_seed, weights).view(-1, net.n_beams)    # [T C, n_beams]
        taken = torch.cat([beam_actions.reshape(-1), beam_actions.new_zeros(1)])[index]
        picked = values.gather(1, taken.unsqueeze(1)).squeeze(1)                  # [T C]
        q = values.new_zeros(S * n + 1).index_put((index,), picked)               # padding lands on S n
        return q[:S * n].view(S, B, K)

    # -- one seed, persistence ----------------------------------------------------------------------
    def _arguments(self, seeds: Sequence[int]) -> dict[str, Any]:
        return {"learner": self.learner, "obs_dim": self.obs_dim, "branch_sizes": list(self.branch_sizes),
                "config": self.config.to_dict(), "total_steps": self.total_steps, "seeds": list(seeds),
                "learning_starts": self.learning_starts, "beam_branches": self.beam_branches,
                "gn_index": None if self.gn_index is None else self.gn_index.tolist(),
                "gn_names": None if self.gn_names is None else list(self.gn_names)}

    @classmethod
    def _build(cls, a: dict[str, Any], config: AgentConfig | None = None) -> StackedAgent:
        """An agent from :meth:`_arguments` (fresh state), with ``config`` instead of the saved one."""
        return cls(a["learner"], a["obs_dim"], a["branch_sizes"], config or AgentConfig().replace(**a["config"]),
                   a["total_steps"], a["seeds"], learning_starts=a["learning_starts"],
                   beam_branches=a["beam_branches"],
                   gn_index=None if a["gn_index"] is None else np.asarray(a["gn_index"]), gn_names=a["gn_names"])

    @torch.no_grad()
    def state_dict(self, rows: Sequence[int] | None = None) -> dict[str, Any]:
        """Networks, noise, optimiser state, counters and RNG states of the seeds ``rows``
        (default all; not the replay buffer, not the failures)."""
        rows = list(range(self.S)) if rows is None else list(rows)
        st = self.optimizer.state.get(self.online.flat)
        noise = {name: None if net.noise is None else net.noise[rows].clone()
                 for name, net in (("online_noise", self.online), ("target_noise", self.target))}
        return {
            "online": self.online.flat.detach()[rows].clone(), "target": self.target.flat[rows].clone(), **noise,
            "optimizer": None if not st else {"step": st["step"].clone(), "exp_avg": st["exp_avg"][rows].clone(),
                                              "exp_avg_sq": st["exp_avg_sq"][rows].clone()},
            "steps": self.steps, "updates": self.updates, "fresh_noise": self._fresh_noise,
            "torch_rng": [self.generators[s].get_state() for s in rows],
            "explore_rng": [self.rngs[s].bit_generator.state for s in rows],
            "replay_rng": [self.buffer.rngs[s].bit_generator.state for s in rows],
        }

    @torch.no_grad()
    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.online.load_(state["online"], state["online_noise"])
        self.target.load_(state["target"], state["target_noise"])
        own = self.optimizer.state_dict()
        own["state"] = {} if state["optimizer"] is None else {0: {k: v.clone() for k, v in state["optimizer"].items()}}
        self.optimizer.load_state_dict(own)
        self.steps, self.updates = int(state["steps"]), int(state["updates"])
        self._fresh_noise = bool(state["fresh_noise"])
        for g, rng, replay, t, e, r in zip(self.generators, self.rngs, self.buffer.rngs, state["torch_rng"],
                                           state["explore_rng"], state["replay_rng"]):
            g.set_state(t)
            rng.bit_generator.state = e
            replay.bit_generator.state = r

    def export(self, s: int) -> StackedAgent:
        """Seed ``s`` alone: a stack of one holding its networks, noise, optimiser state,
        counters, RNG states and replay contents, which goes on as seed s would in the stack.
        What evaluation, checkpoints and diagnostics read."""
        if not 0 <= s < self.S:
            raise IndexError(f"seed index {s}: the stack holds {self.S} seeds")
        one = self._build(self._arguments([self.seeds[s]]), self.config)
        one.load_state_dict(self.state_dict([s]))
        one.buffer.copy_row(self.buffer, s)
        return one

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the construction arguments and ``state_dict()`` to ``path`` (torch format)."""
        torch.save({**self._arguments(self.seeds), "state": self.state_dict()}, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, config: AgentConfig | None = None) -> StackedAgent:
        """Rebuild an agent saved by :meth:`save` (``torch.load(weights_only=True)``).

        ``config`` overrides the saved configuration (it must describe the same networks).
        The replay buffer is not saved: a loaded agent starts with an empty one."""
        payload = torch.load(path, weights_only=True)
        state = payload.pop("state")
        agent = cls._build(payload, config)
        agent.load_state_dict(state)
        return agent

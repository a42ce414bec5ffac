"""S branching agents of one configuration trained in lockstep, their parameters stacked on a
leading seed axis (the seed-stacked trainer's learner).

Why: at the default sizes (64 x 64 trunk, batch 32) one update is a few MFLOP, and a training
step costs milliseconds of per-operation overhead, not arithmetic. Stacking S seeds turns S
small matrix products into one batched one (``torch.baddbmm`` over ``[S, B, in] x [S, in,
out]``) and S optimiser steps into one, so the overhead is paid once per stack.

What stays per seed (so a seed's numbers never depend on its stack-mates):

- construction: each seed's :class:`~uavdc.agents.base.BranchingAgent` is built as it would
  be alone (initial weights from its own ``torch.Generator``, its own replay buffer and numpy
  streams), then its parameters are stacked; nothing is re-drawn;
- every random draw: noise from seed s's generator (online then target, as the single agent
  draws them), replay sampling and epsilon from seed s's numpy generators, seed by seed;
- every number: a batched matmul computes each slice as the plain matmul of that slice
  (checked bit for bit by ``tests/test_stacked.py``), the loss is a sum of per-seed losses (so
  seed s's gradient is that of its own loss), gradient clipping uses seed s's own norm, and
  Adam is elementwise;
- failure: a seed whose reward, loss or gradient turns non-finite is marked failed (its error
  kept in ``failures``), its gradient is zeroed and its replay no longer updated, and the other
  seeds go on unchanged.

The update is the one of :mod:`uavdc.agents.base` (BDQ target with the double-DQN argmax,
Huber loss weighted by the importance weights, the variants' TD terms) written with a leading
seed axis and differentiated by autograd; the optimiser is ``torch.optim.Adam(fused=True)``
over the stacked tensors. ``export(s)`` writes seed s's trained state back into its
single-seed agent, which is what evaluation, checkpoints and diagnostics use.

Shapes: S seeds, B batch, nb branches, n_head head outputs, K GNs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from .base import BranchingAgent
from .networks import NoisyLinear, SharedBeamQNetwork, greedy_runs
from .replay import StackedReplay

__all__ = ["StackedAgent"]


_ALIGN = 16
"""floats per seed block are padded to a multiple of this (64 bytes: one AVX-512 vector)"""


def _padded(n: int) -> int:
    return -(-n // _ALIGN) * _ALIGN


class _StackedNet:
    """The stacked parameters and noise of S copies of one network architecture.

    All parameters of seed s live in row s of one buffer ``flat`` ``[S, P]``, P padded to a
    multiple of 16 floats; ``params`` are views ``[S, *shape]`` into it, in the single
    network's ``parameters()`` order. Why one padded buffer: an elementwise kernel over a
    contiguous ``[S, n]`` tensor runs as one loop over S n elements, so with n not a multiple
    of the SIMD width a seed's elements would fall on different vector lanes, or in the scalar
    tail, depending on S, and a fused multiply-add there rounds differently from the scalar
    path (measured: Adam on a [S, 10] bias gave seed 1 other bits at S = 3 than alone). With
    every seed's block starting on a 64-byte boundary, element j of every seed sits on the
    same lane whatever S is. The optimiser and the soft target update work on ``flat``, one
    tensor. Weight matrices are stored transposed, ``[S, in, out]`` (the single layer's
    ``[out, in]``), so that ``x @ W^T`` is one ``baddbmm`` on contiguous operands and autograd
    returns their gradients contiguous. ``noise`` ``[S, sum(in + out)]``: the single network's
    layout (each layer's eps_in, then eps_out), a view into a padded buffer likewise."""

    def __init__(self, nets: Sequence[torch.nn.Module], requires_grad: bool) -> None:
        net = nets[0]
        S = len(nets)
        self.template = net
        self.layers = net.layers
        self.noisy = net.noisy
        self.shared_beams = isinstance(net, SharedBeamQNetwork)
        assert [p for m in net.layers for p in m.parameters()] == list(net.parameters())
        def stored(p: torch.Tensor) -> torch.Tensor:                             # weights as [in, out]
            return p.detach().t() if p.dim() == 2 else p.detach()

        shapes = [stored(p).shape for p in net.parameters()]
        offsets = np.concatenate([[0], np.cumsum([p.numel() for p in net.parameters()])]).tolist()
        self.flat = torch.zeros(S, _padded(offsets[-1]))                          # [S, P]
        with torch.no_grad():
            for s, n in enumerate(nets):
                torch.cat([stored(p).reshape(-1) for p in n.parameters()], out=self.flat[s, :offsets[-1]])
        self.flat.requires_grad_(requires_grad)
        self.spans = list(zip(offsets, offsets[1:], shapes))
        """(start, end, stored shape) of each parameter in a row of ``flat``"""
        self.params = [self.flat[:, a:b].view(S, *shape) for a, b, shape in self.spans]
        self.noise = None
        if self.noisy:
            n_noise = net.noise.numel()
            self._noise_buffer = torch.zeros(S, _padded(n_noise))
            self.noise = self._noise_buffer[:, :n_noise]                          # [S, n_noise]
            self.noise.copy_(torch.stack([n.noise for n in nets]))
        # per layer: (first parameter index, noise start, in, out)
        self._layout = []
        i = start = 0
        for m in self.layers:
            self._layout.append((i, start, m.in_features, m.out_features))
            i += 4 if isinstance(m, NoisyLinear) else 2
            start += m.in_features + m.out_features

    def reset_noise(self, generators: Sequence[torch.Generator]) -> None:
        """Each seed's resample from its own generator (as ``BranchingQNetwork.reset_noise``)."""
        n = self.noise.shape[1]
        for s, g in enumerate(generators):
            torch.randn(n, generator=g, out=self.noise[s])
        x = self._noise_buffer                                                   # padding stays 0
        torch.copysign(x.abs().sqrt_(), x, out=x)

    def weights(self, mode: str) -> list[tuple[torch.Tensor, ...]]:
        """Per layer, what :meth:`head_output` multiplies by, in one of three modes:

        - ``"mean"``: (W^T ``[S, in, out]``, b ``[S, out]``): the plain layer, or a noisy
          layer's means (eval mode);
        - ``"composed"``: noisy layers as (mu + sigma * eps)^T and b, built once, differentiable
          in mu and sigma (the update's online net);
        - ``"factorised"``: noisy layers as (mu^T, sigma^T, b, eps_in, eps_out), for
          x W^T = x mu^T + eps_out * ((x * eps_in) sigma^T) without building W (acting and the
          target net: no gradient, and two products are cheaper than building W).
        Without noise every mode is ``"mean"``."""
        out = []
        for i, start, n_in, n_out in self._layout:
            if not self.noisy or mode == "mean":
                k = 2 if self.noisy else 1
                out.append((self.params[i], self.params[i + k]))
                continue
            w_mu, w_sigma, b_mu, b_sigma = self.params[i:i + 4]
            eps_in = self.noise[:, start:start + n_in]                            # [S, in]
            eps_out = self.noise[:, start + n_in:start + n_in + n_out]            # [S, out]
            bias = torch.addcmul(b_mu, b_sigma, eps_out)                          # [S, out]
            if mode == "composed":
                eps_w = eps_in.unsqueeze(2) * eps_out.unsqueeze(1)                # [S, in, out]
                out.append((torch.addcmul(w_mu, w_sigma, eps_w), bias))
            else:
                out.append((w_mu, w_sigma, bias, eps_in.unsqueeze(1), eps_out.unsqueeze(1)))
        return out

    def head_output(self, obs: torch.Tensor, weights, gn_features=None) -> torch.Tensor:
        """``[S, B, obs_dim]`` -> the flat head output ``[S, B, n_head]`` (V, the advantages,
        then for the shared beam head the K beam blocks), as the single network's.
        ``gn_features``: the shared beam head's ``template.gn_features(obs)``, when the caller
        has them already (the online and target passes over the same next states)."""
        def linear(x, layer):
            if len(layer) == 2:
                w_t, b = layer
                return torch.baddbmm(b.unsqueeze(1), x, w_t)                      # [S, B, out]
            mu_t, sigma_t, b, eps_in, eps_out = layer
            return torch.baddbmm(b.unsqueeze(1), x, mu_t).addcmul_(torch.bmm(x * eps_in, sigma_t), eps_out)

        h = F.relu(linear(F.relu(linear(obs, weights[0])), weights[1]))          # [S, B, H2]
        main = linear(h, weights[2])
        if not self.shared_beams:
            return main
        S, B = obs.shape[:2]
        K = self.template.gn_index.shape[0]
        g = self.template.gn_features(obs) if gn_features is None else gn_features   # [S, B, K, F']
        g = g.reshape(S, B * K, -1).contiguous()                                  # [S, B*K, F']
        beams = linear(F.relu(linear(g, weights[3])), weights[4])                 # [S, B*K, n_beams]
        return torch.cat([main, beams.reshape(S, B, -1)], dim=2)


class StackedAgent:
    """Lockstep training of the single-seed agents ``agents`` (one configuration, one
    environment shape, different seeds): ``act``, ``store`` and ``update`` take and return
    arrays with a leading seed axis; ``export(s)`` hands seed s's state back to ``agents[s]``.
    """

    def __init__(self, agents: Sequence[BranchingAgent]) -> None:
        if not agents:
            raise ValueError("StackedAgent: need at least one agent")
        first = agents[0]
        for a in agents[1:]:
            if (type(a) is not type(first) or a.config != first.config or a.obs_dim != first.obs_dim
                    or a.branch_sizes != first.branch_sizes or a.total_steps != first.total_steps
                    or a.learning_starts != first.learning_starts or a.beam_branches != first.beam_branches):
                raise ValueError("StackedAgent: every agent must share the class, configuration and sizes")
        self.agents = list(agents)
        self.S = len(agents)
        self.config = cfg = first.config
        self.dueling, self.noisy, self.prioritized = first.dueling, first.noisy, first.prioritized
        self.learning_starts = first.learning_starts
        self.total_steps = first.total_steps
        self.per_gn_credit = first.per_gn_credit
        self._joint = first._joint
        self._sizes = first._sizes
        self.n_branches = first.n_branches
        self.generators = [a.generator for a in agents]
        self.online = _StackedNet([a.online for a in agents], requires_grad=True)
        self.target = _StackedNet([a.target for a in agents], requires_grad=False)
        net = first.online
        self._size_runs = net.size_runs       # (first head column, branches, size) per run
        self._n_head = int(net.centre.shape[0])
        self._branch_offset = net.branch_offset                                  # [nb]
        self.optimizer = torch.optim.Adam([self.online.flat], lr=cfg.lr, fused=True)
        self._grad = torch.zeros_like(self.online.flat)
        self._sigma_floors = []
        if cfg.noisy_sigma_floor > 0:
            for i, _, n_in, _ in self.online._layout:
                floor = cfg.noisy_sigma_floor * cfg.noisy_sigma0 / math.sqrt(n_in)
                self._sigma_floors += [(self.online.params[i + 1], floor), (self.online.params[i + 3], floor)]
        cfg.check_demo_replay(self.total_steps)     # the demonstrations' replay slots never wrap
        # one [S, C, ...] store for the stack, each seed sampling with its own replay stream; C
        # is capped at the transitions the run stores (a buffer that never wraps behaves alike)
        self.buffer = StackedReplay(min(cfg.buffer_capacity, self.total_steps), first.obs_dim, self.n_branches,
                                    [a.buffer.rng for a in agents], prioritized=self.prioritized,
                                    alpha=cfg.per_alpha, eps=cfg.per_eps,
                                    gn_rewards=first.beam_branches if self.per_gn_credit else 0,
                                    gn_masks=cfg.beam_loss == "transmitting")
        self.steps = first.steps
        self.updates = first.updates
        self._fresh_noise = first._fresh_noise
        self.failures: dict[int, str] = {}
        """seed index -> why it failed; a failed seed keeps running but is no longer trained"""

    # -- acting -----------------------------------------------------------------------------------
    @property
    def exploration(self) -> np.ndarray:
        """Per seed ``[S]``: FDQN's mean |sigma| of the online net, DDQN's epsilon."""
        if self.noisy:
            with torch.no_grad():
                sigmas = [self.online.params[i + k] for i, _, _, _ in self.online._layout for k in (1, 3)]
                total = sum(p.abs().reshape(self.S, -1).sum(1, dtype=torch.float64) for p in sigmas)
                return (total / sum(p[0].numel() for p in sigmas)).numpy()
        return np.full(self.S, self._epsilon())

    def _epsilon(self) -> float:
        cfg = self.config
        decay_steps = cfg.eps_decay_fraction * self.total_steps
        frac = 1.0 if decay_steps <= 0 else min(1.0, self.steps / decay_steps)
        return cfg.eps_start + (cfg.eps_end - cfg.eps_start) * frac

    @torch.no_grad()
    def greedy(self, obs: np.ndarray, training: bool) -> np.ndarray:
        """argmax_a Q_b per seed and branch ``[S, nb]`` int64 for obs ``[S, obs_dim]``."""
        x = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(1)              # [S, 1, obs_dim]
        out = self.online.head_output(x, self.online.weights("factorised" if training else "mean"))
        return greedy_runs(out.reshape(self.S, -1).numpy(), self._size_runs)    # [S, nb]

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """One action per seed and branch, int64 ``[S, nb]`` (FDQN: greedy on a noise sample no
        earlier action used; DDQN: epsilon-greedy per branch from each seed's stream)."""
        if not self.noisy:
            greedy = self.greedy(obs, training=False)
            if not explore:
                return greedy
            eps = self._epsilon()
            actions = np.empty_like(greedy)
            for s, agent in enumerate(self.agents):
                mask = agent.rng.random(self.n_branches) < eps                    # [nb] bool
                random_actions = agent.rng.integers(0, self._sizes)               # [nb]
                actions[s] = np.where(mask, random_actions, greedy[s])
            return actions
        if explore and not self._fresh_noise:
            self.online.reset_noise(self.generators)
        self._fresh_noise = False
        return self.greedy(obs, training=explore)

    # -- learning ---------------------------------------------------------------------------------
    @property
    def beta(self) -> float:
        frac = min(1.0, self.steps / self.total_steps)
        return self.config.per_beta0 + (1.0 - self.config.per_beta0) * frac

    def _fail(self, s: int, message: str) -> None:
        self.failures.setdefault(s, message)

    def store(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray,
              terminated: bool, gn_rewards: np.ndarray | None = None, gn_mask: np.ndarray | None = None) -> None:
        """One transition per seed: obs/next_obs ``[S, obs_dim]``, actions ``[S, nb]``, rewards
        ``[S]``, ``gn_rewards`` ``[S, K]`` (per-GN credit), ``gn_mask`` ``[S, K]`` bool (GN k
        transmitted; kept with ``beam_loss='transmitting'``). A non-finite reward fails its seed."""
        rewards = np.asarray(rewards, dtype=np.float64)
        finite = np.isfinite(rewards)
        if gn_rewards is not None and self.per_gn_credit:
            finite &= np.all(np.isfinite(gn_rewards), axis=1)
        else:
            gn_rewards = None
        for s in np.flatnonzero(~finite):
            self._fail(int(s), f"non-finite reward {rewards[s]!r} at environment step {self.steps}")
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
        B = cfg.batch_size
        live = [s for s in range(self.S) if s not in self.failures]
        if not live or len(self.buffer) < max(self.learning_starts, B):
            return None
        batch = self.buffer.sample(B, self.beta)                                 # [S, B, ...]
        obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
        actions, rewards = torch.from_numpy(batch.actions), torch.from_numpy(batch.rewards)
        dones, is_weights = torch.from_numpy(batch.dones), torch.from_numpy(batch.weights)
        gn_rewards = torch.from_numpy(batch.gn_rewards) if self.per_gn_credit else None   # [S, B, K]
        if self.noisy:
            self.online.reset_noise(self.generators)
            self.target.reset_noise(self.generators)
            self._fresh_noise = True

        online_w = self.online.weights("composed")                                # with autograd
        with torch.no_grad():
            gn_next = self.online.template.gn_features(next_obs) if self.online.shared_beams else None
            out_next = self.online.head_output(next_obs, online_w, gn_next)      # [S, B, n_head]
            next_actions = torch.from_numpy(greedy_runs(
                out_next.reshape(-1, self._n_head).numpy(), self._size_runs)).view(self.S, B, -1)
            target_out = self.target.head_output(next_obs, self.target.weights("factorised"), gn_next)
            q_next, joint_next = self._branch_values(target_out, next_actions)
        out = self.online.head_output(obs, online_w)                            # [S, B, n_head]
        q, joint = self._branch_values(out, actions)
        not_done = 1.0 - dones
        if cfg.q_decomposition == "vdn":
            y = rewards + cfg.gamma * not_done * joint_next                       # [S, B]
            terms = [(joint - y).unsqueeze(2)]                                    # [S, B, 1]
        else:
            y = rewards + cfg.gamma * not_done * q_next[..., self._joint].mean(2)
            terms = [q[..., self._joint] - y.unsqueeze(2)]                        # [S, B, |J|]
        if self.per_gn_credit:
            beam_terms = q[..., self._joint.stop:] - gn_rewards                   # [S, B, K]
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
                    self._fail(s, f"non-finite loss {loss_s} (gradient norm {norm_s}) at update "
                                  f"{self.updates + 1} (environment step {self.steps}); check rewards, "
                                  f"observations and the learning rate")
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
            for sigma, floor in self._sigma_floors:
                torch.copysign(sigma.abs().clamp_min_(floor), sigma, out=sigma)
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
        for c, k, n in self._size_runs:                                          # k branches of n actions
            values = out[..., c:c + k * n].unflatten(-1, (k, n))                 # [S, B, k, n]
            taken = actions[..., first:first + k].unsqueeze(-1)                  # [S, B, k, 1]
            shifted = values + margin * (torch.arange(n) != taken).to(values.dtype)
            terms.append(shifted.amax(-1) - values.gather(-1, taken).squeeze(-1))  # [S, B, k]
            first += k
        return torch.cat(terms, dim=-1).mean(-1)

    def _branch_values(self, out: torch.Tensor, actions: torch.Tensor):
        """:meth:`BranchingAgent.branch_values` with the seed axis: Q of the taken branch
        actions ``[S, B, nb]`` and the joint Q ``[S, B]``, from ``out`` ``[S, B, n_head]``."""
        taken = out.gather(2, actions + self._branch_offset)                      # [S, B, nb]
        if not self.dueling:
            return taken, taken[..., self._joint].sum(2)
        value = out[..., 0]                                                       # [S, B]
        means = torch.cat([out[..., c:c + k * n].unflatten(-1, (k, n)).mean(-1) for c, k, n in self._size_runs],
                          dim=-1)                                                 # [S, B, nb] mean_a A_b
        centred = taken - means                                                   # A_b(a_b) - mean_a A_b
        q = centred + value.unsqueeze(-1)                                         # Q_b = V + centred A_b
        # Q_joint = V + sum_J centred A_b, summed without V inside (a sum over an expanded V
        # in the backward reduced differently at different S)
        joint = value + centred[..., self._joint].sum(2)
        if self.per_gn_credit:
            q = torch.cat([q[..., self._joint], taken[..., self._joint.stop:]], dim=2)
        return q, joint

    # -- hand-back ----------------------------------------------------------------------------------
    @torch.no_grad()
    def export(self, s: int) -> BranchingAgent:
        """Write seed ``s``'s networks, noise, optimiser state and counters into ``agents[s]``
        (its generators and replay stream are the ones the stack used; its own replay buffer
        stays empty, as a loaded checkpoint's) and return it."""
        agent = self.agents[s]
        for single, stacked in ((agent.online, self.online), (agent.target, self.target)):
            for p, q in zip(single.parameters(), stacked.params):
                p.copy_(q[s].t() if p.dim() == 2 else q[s])
            if stacked.noise is not None:
                single.noise.copy_(stacked.noise[s])
        st = self.optimizer.state.get(self.online.flat)
        state = {}
        if st:                                   # torch.optim.Adam's per-parameter layout
            def single(buf, a, b, shape):                                     # [out, in] for weights
                x = buf[s, a:b].reshape(shape)
                return (x.t() if x.dim() == 2 else x).contiguous()

            for i, (a, b, shape) in enumerate(self.online.spans):
                state[i] = {"step": st["step"].clone().float().reshape(()),
                            "exp_avg": single(st["exp_avg"], a, b, shape),
                            "exp_avg_sq": single(st["exp_avg_sq"], a, b, shape)}
        own = agent.optimizer.state_dict()
        own["state"] = state
        agent.optimizer.load_state_dict(own)
        agent.steps, agent.updates, agent._fresh_noise = self.steps, self.updates, self._fresh_noise
        agent.online.train(True)
        self._export_replay(s, agent.buffer)
        return agent

    def _export_replay(self, s: int, buf) -> None:
        """Seed ``s``'s stored transitions (and priorities) into its single-seed buffer ``buf``,
        which the stack left empty: the exported agent holds what it learned from."""
        src = self.buffer
        n = len(src)                                      # <= buf.capacity: the stack's C is capped
        buf.obs[:n], buf.next_obs[:n] = src.obs[s, :n], src.next_obs[s, :n]
        buf.actions[:n], buf.rewards[:n], buf.dones[:n] = src.actions[s, :n], src.rewards[s, :n], src.dones[s, :n]
        if buf.gn_rewards is not None and src.gn_rewards is not None:
            buf.gn_rewards[:n] = src.gn_rewards[s, :n]
        buf._size, buf._pos = n, src._pos if buf.capacity == src.capacity else n % buf.capacity
        if self.prioritized and n:
            buf.tree.update(np.arange(n), src.tree.leaves(np.tile(np.arange(n), (self.S, 1)))[s])
            buf.max_priority = float(src.max_priority[s])

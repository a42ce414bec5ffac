"""Shared machinery of the branching value-based agents (FDQN and the DDQN benchmark).

Target (BDQ, Tavakoli et al. 2018, with the double-DQN argmax of van Hasselt et al. 2016):

    a*_b = argmax_a Q_b(s', a; theta)                     online net picks, per branch
    y    = r + gamma * (1 - done) * mean_b Q_b(s', a*_b; theta')   target net evaluates
    L    = mean_batch w_i * mean_b Huber(y_i - Q_b(s_i, a_ib; theta))

One target y is shared by every branch because the environment returns one reward for the
joint action: each branch's Q_b estimates the value of the whole joint action, not a share of
it. Averaging the branches' next-state values (rather than summing them, or giving each branch
its own max) keeps the target on the scale of one return whatever the number of branches
(2 + K, or 2 + 2K for ALO: up to 62), and BDQ found the mean operator the most stable of the variants it
tried. The loss averages over branches for the same reason; the prioritised-replay priority
of a transition is the branch mean of |y - Q_b| (+ eps).

Loss: Huber (smooth L1, delta = 1) weighted by the importance weights. The reward (cumulative
SDC so far plus a coverage bonus) makes early TD errors large; the linear tail of the Huber
loss keeps one bad transition from dominating a minibatch, and Adam rescales the gradient
anyway, so the bounded tail costs little speed.

Each update clips the gradient to global norm ``grad_clip`` (``clip_grad_norm_`` semantics);
the loss and the gradient norm reach Python in one ``tolist()``, and a non-finite value raises
``FloatingPointError`` naming the update before the optimiser step.

How an update is computed (the numbers are those of the textbook autograd step, checked by
``tests/test_agents.py::test_update_matches_an_autograd_reference``; at the default sizes the
step is bound by memory traffic and per-op overhead, not by arithmetic):

- the noisy weights W = mu + sigma * eps of each network are built once per update, outside
  autograd (``BranchingQNetwork.effective_weights``);
- the online net runs once over ``[s; s']`` (``train_forward``): Q(s, a) for the loss and
  the double-DQN argmax at s'; the target net scores that argmax;
- the backward is written out (``backward_taken``: three linear layers, two ReLUs, the gather
  and the dueling centring), and the chain rule through the noisy composition gives
  dL/dmu = dL/dW, dL/dsigma = dL/dW * eps in one ``_foreach_mul``;
- Adam is the fused kernel called directly (:class:`~uavdc.agents.optim.FusedAdam`, the same
  numbers as ``torch.optim.Adam(fused=True)``), and the clipping factor is applied inside it.

Acting computes Q for one observation without building the noisy weights
(``NoisyLinear.forward_one``), under ``torch.inference_mode``.

Schedules run on environment steps (calls to ``store``): PER beta goes linearly from
``per_beta0`` to 1 over ``total_steps``; DDQN's epsilon from ``eps_start`` to ``eps_end`` over
``eps_decay_fraction * total_steps``. The soft target update theta' <- tau theta + (1-tau)
theta' runs every ``target_update_interval`` gradient updates. How often ``update`` is called
(``train_every``) is the trainer's business.

Randomness: ``seed`` seeds one ``torch.Generator`` (initial weights and all noise) and, via
``numpy.random.SeedSequence(seed).spawn(2)``, two numpy generators (replay sampling,
exploration). No global RNG is read after construction, so two agents with one seed fed the
same transitions take the same actions and report the same losses.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any, ClassVar, Self

import numpy as np
import torch
import torch.nn.functional as F

from ..config import AgentConfig
from .networks import BranchingQNetwork, NoisyLinear, SharedBeamQNetwork
from .optim import FusedAdam
from .replay import PrioritizedReplay, UniformReplay

__all__ = ["BranchingAgent"]


def _check_count(name: str, value: Any, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name}={value!r}: must be an integer >= {minimum}")


class BranchingAgent:
    """Double-DQN learner over a :class:`BranchingQNetwork`; subclasses pick the variant.

    Subclasses set ``dueling``, ``noisy`` and ``prioritized`` and implement ``act`` and
    ``exploration``.

    ``learning_starts`` (keyword) overrides ``config.learning_starts``, whose 0 means "the
    caller decides" (the trainer passes one episode, N); ``update`` does nothing until the
    buffer holds ``max(learning_starts, batch_size)`` transitions. ``state_dict`` / ``save``
    cover the networks, the optimiser, the counters and every RNG state, not the replay buffer.
    """

    dueling: ClassVar[bool]
    noisy: ClassVar[bool]
    prioritized: ClassVar[bool]

    def __init__(self, obs_dim: int, branch_sizes: Sequence[int], config: AgentConfig,
                 total_steps: int, seed: int, *, learning_starts: int | None = None,
                 beam_branches: int = 0, gn_index: np.ndarray | None = None,
                 gn_names: Sequence[str] | None = None) -> None:
        _check_count("obs_dim", obs_dim, 1)
        sizes = [int(n) for n in branch_sizes]
        if not sizes or min(sizes) < 1:
            raise ValueError(f"branch_sizes={list(branch_sizes)!r}: need >= 1 branch, each of size >= 1")
        _check_count("total_steps", total_steps, 1)
        _check_count("seed", seed, 0)
        if learning_starts is not None:
            _check_count("learning_starts", learning_starts, 0)
        self.obs_dim = int(obs_dim)
        self.branch_sizes = tuple(sizes)
        self.n_branches = len(sizes)
        self._sizes = np.asarray(sizes, dtype=np.int64)                    # [nb]
        self.config = config
        self.total_steps = int(total_steps)
        self.seed = int(seed)
        if learning_starts is None:
            learning_starts = config.learning_starts
        self.learning_starts = int(learning_starts)
        # -- the variants' branch roles (docs/agents.md) ----------------------------------
        _check_count("beam_branches", beam_branches, 0)
        if beam_branches >= len(sizes):
            raise ValueError(f"beam_branches={beam_branches}: must leave >= 1 of the "
                             f"{len(sizes)} branches to the joint reward")
        config.check_variants(beam_branches=beam_branches > 0)
        if config.beam_head == "shared" and gn_index is None:
            raise ValueError("beam_head='shared': needs gn_index (env.observation_layout.gn_index)")
        self.beam_branches = int(beam_branches)
        """the last ``beam_branches`` branches pick one codebook beam per GN (ALO: K)"""
        self.gn_index = None if gn_index is None else np.asarray(gn_index, dtype=np.int64)
        self.gn_names = None if gn_names is None else tuple(gn_names)
        onehot_feature = None
        if config.beam_input == "onehot":
            if self.gn_names is None or "best_beam_sin" not in self.gn_names:
                raise ValueError("beam_input='onehot': needs gn_names with 'best_beam_sin' "
                                 "(env.observation_layout.gn_names of the compact observation)")
            onehot_feature = self.gn_names.index("best_beam_sin")
        self.per_gn_credit = config.beam_credit == "per_gn"
        n_joint = len(sizes) - (self.beam_branches if self.per_gn_credit else 0)
        self._joint = slice(0, n_joint)                                    # branches of the joint reward

        # -- randomness -------------------------------------------------------------------
        self.generator = torch.Generator().manual_seed(self.seed)
        replay_seq, explore_seq = np.random.SeedSequence(self.seed).spawn(2)
        self.rng = np.random.default_rng(explore_seq)

        # -- networks and optimiser ---------------------------------------------------------
        def network() -> BranchingQNetwork:
            if config.beam_head == "shared":
                return SharedBeamQNetwork(self.obs_dim, sizes, self.gn_index, config.hidden,
                                          dueling=self.dueling, noisy=self.noisy,
                                          sigma0=config.noisy_sigma0, generator=self.generator,
                                          beam_hidden=config.beam_head_hidden, onehot_feature=onehot_feature)
            return BranchingQNetwork(self.obs_dim, sizes, config.hidden, dueling=self.dueling,
                                     noisy=self.noisy, sigma0=config.noisy_sigma0,
                                     generator=self.generator)

        self.online = network()
        self.target = network()
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        self._online_params = list(self.online.parameters())
        self._target_params = list(self.target.parameters())
        self.optimizer = FusedAdam(self._online_params, lr=config.lr)     # = torch.optim.Adam(fused=True)

        # -- replay -----------------------------------------------------------------------
        replay_rng = np.random.default_rng(replay_seq)
        gn_rewards = self.beam_branches if self.per_gn_credit else 0
        if self.prioritized:
            self.buffer: PrioritizedReplay | UniformReplay = PrioritizedReplay(
                config.buffer_capacity, self.obs_dim, self.n_branches, config.per_alpha,
                rng=replay_rng, eps=config.per_eps, gn_rewards=gn_rewards)
        else:
            self.buffer = UniformReplay(config.buffer_capacity, self.obs_dim, self.n_branches,
                                        rng=replay_rng, gn_rewards=gn_rewards)
        # |sigma| floor per noise scale: noisy_sigma_floor x its initial value sigma0 / sqrt(fan_in)
        self._sigma_floors = [
            (p, config.noisy_sigma_floor * m.sigma0 / math.sqrt(m.in_features))
            for m in self.online.modules() if isinstance(m, NoisyLinear)
            for p in (m.weight_sigma, m.bias_sigma)] if config.noisy_sigma_floor > 0 else []

        self.steps = 0
        """transitions stored (environment steps); drives the beta and epsilon schedules"""
        self.updates = 0
        """gradient updates done"""
        self._fresh_noise = False
        """the online net's noise sample is unused by any action (set by ``update``)"""

    # -- acting ---------------------------------------------------------------------------
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """One action per branch, int64 ``(n_branches,)``."""
        raise NotImplementedError

    @property
    def exploration(self) -> float:
        raise NotImplementedError

    def _greedy(self, obs: np.ndarray) -> np.ndarray:
        """argmax_a Q_b(obs, a) per branch with the online net in its current mode."""
        x = torch.as_tensor(obs, dtype=torch.float32).view(self.obs_dim)     # [obs_dim]
        with torch.inference_mode():
            return self.online.greedy_one(x)                                   # [nb] int64

    # -- learning -------------------------------------------------------------------------
    @property
    def beta(self) -> float:
        """PER importance exponent, linear from ``per_beta0`` to 1 over ``total_steps``."""
        frac = min(1.0, self.steps / self.total_steps)
        return self.config.per_beta0 + (1.0 - self.config.per_beta0) * frac

    def store(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
              terminated: bool, gn_rewards: np.ndarray | None = None) -> None:
        """Add one transition; ``terminated`` (not truncated) cuts the bootstrap.
        ``gn_rewards`` ``[K]``: the per-GN rewards, required with ``beam_credit='per_gn'``."""
        if not math.isfinite(reward):
            raise FloatingPointError(f"non-finite reward {reward!r} at environment step {self.steps}")
        action = np.asarray(action)
        if action.shape != (self.n_branches,) or (action < 0).any() or (action >= self._sizes).any():
            raise ValueError(f"action={action!r}: need one index per branch, 0 <= a_b < "
                             f"branch_sizes[b]={list(self.branch_sizes)}")
        if self.per_gn_credit:
            if gn_rewards is None or np.shape(gn_rewards) != (self.beam_branches,):
                raise ValueError(f"gn_rewards={gn_rewards!r}: beam_credit='per_gn' needs one "
                                 f"reward per beam branch ({self.beam_branches})")
            if not np.all(np.isfinite(gn_rewards)):
                raise FloatingPointError(f"non-finite gn_rewards {gn_rewards!r} at environment step {self.steps}")
        elif gn_rewards is not None:
            gn_rewards = None                                              # not used by this learner
        self.buffer.add(obs, action, reward, next_obs, terminated, gn_rewards)
        self.steps += 1

    @torch.no_grad()
    def update(self) -> float | None:
        """One gradient step on a minibatch; None until the buffer holds enough transitions."""
        cfg = self.config
        if cfg.beam_loss != "all":
            raise NotImplementedError("beam_loss='transmitting' trains in the seed-stacked trainer "
                                      "(uavdc.agents.stacked.StackedAgent), which stores the transmit masks")
        if cfg.demo_loss_weight > 0:
            raise NotImplementedError("demo_loss_weight > 0 trains in the seed-stacked trainer "
                                      "(uavdc.agents.stacked.StackedAgent)")
        batch_size = cfg.batch_size
        if len(self.buffer) < max(self.learning_starts, batch_size):
            return None
        batch = self.buffer.sample(batch_size, self.beta)
        obs = torch.from_numpy(batch.obs)                                  # [B, obs_dim]
        next_obs = torch.from_numpy(batch.next_obs)                        # [B, obs_dim]
        actions = torch.from_numpy(batch.actions)                          # [B, nb]
        rewards = torch.from_numpy(batch.rewards)                          # [B]
        dones = torch.from_numpy(batch.dones)                              # [B]
        is_weights = torch.from_numpy(batch.weights)                       # [B] importance weights

        if not self.online.training:
            self.online.train()
        if self.noisy:
            self.online.reset_noise()
            self.target.reset_noise()
            self._fresh_noise = True

        if cfg.variant:
            gn_rewards = None if batch.gn_rewards is None else torch.from_numpy(batch.gn_rewards)
            loss, diff, grads = self._variant_step(obs, actions, rewards, next_obs, dones, is_weights, gn_rewards)
        else:
            # Online net, one pass over [s; s']: Q(s, a) and the double-DQN argmax at s', from
            # one build of the noisy weights; the target net scores the argmax. The backward
            # is written out (BranchingQNetwork.backward_taken): no autograd graph is recorded.
            weights, noise = self.online.effective_weights()              # [W1, b1, W2, b2, W3, b3]
            layers = list(zip(weights[0::2], weights[1::2]))
            q_sa, next_actions, saved = self.online.train_forward(obs, next_obs, actions, layers)  # [B, nb] x 2
            target = self.td_target(rewards, dones, next_obs, next_actions).unsqueeze(1)  # [B, 1]
            elementwise = F.smooth_l1_loss(q_sa, target.expand_as(q_sa), reduction="none")  # [B, nb]
            loss = (elementwise.mean(1) * is_weights).mean()
            # dL/dQ_b(s, a_b) = w_i / (B nb) * Huber'(Q - y), Huber' = clamp(Q - y, -1, 1)
            diff = q_sa - target                                           # [B, nb]
            grad_q = diff.clamp(-1.0, 1.0).mul_(is_weights.unsqueeze(1)).div_(diff.numel())
            grads = self.online.backward_taken(grad_q, saved, layers)     # dL/d[W1, b1, ...]
            if noise is not None:
                # W = mu + sigma * eps: dL/dmu = dL/dW, dL/dsigma = dL/dW * eps; interleaved in
                # the order of parameters() (weight_mu, weight_sigma, bias_mu, bias_sigma)
                grads = [g for pair in zip(grads, torch._foreach_mul(grads, noise)) for g in pair]
        # the loss and the per-tensor gradient norms reach Python in one tolist()
        loss_value, *norms = torch.stack([loss, *torch._foreach_norm(grads)]).tolist()
        grad_norm_value = math.hypot(*norms)
        if not (math.isfinite(loss_value) and math.isfinite(grad_norm_value)):
            raise FloatingPointError(
                f"non-finite loss {loss_value} (gradient norm {grad_norm_value}) at update "
                f"{self.updates + 1} (environment step {self.steps}); parameters left unchanged; "
                f"check rewards, observations and the learning rate")
        # clip_grad_norm_ semantics (g * max_norm / (norm + 1e-6)), applied inside the Adam kernel
        clip = (grad_norm_value + 1e-6) / cfg.grad_clip if grad_norm_value > cfg.grad_clip else None
        self.optimizer.step(grads, grad_scale=clip)
        self.updates += 1
        for sigma, floor in self._sigma_floors:                            # noisy_sigma_floor > 0
            torch.copysign(sigma.abs().clamp_min_(floor), sigma, out=sigma)

        if self.prioritized:
            td_abs = diff.abs_().mean(1)                                   # [B] |Q - y|
            self.buffer.update_priorities(batch.indices, td_abs.numpy())
        if self.updates % cfg.target_update_interval == 0:
            self.soft_update()
        return loss_value

    @torch.no_grad()
    def td_target(self, rewards: torch.Tensor, dones: torch.Tensor, next_obs: torch.Tensor,
                  next_actions: torch.Tensor | None = None) -> torch.Tensor:
        """y = r + gamma (1 - done) mean_b Q'_b(s', argmax_a Q_b(s', a)), shape ``[B]``.

        Uses both networks in their current mode and noise (``update`` resamples it first);
        ``next_actions`` ``[B, nb]`` is the online net's argmax at s' if already computed.
        """
        if next_actions is None:
            next_actions = self.online.greedy(self.online.head_output(next_obs))   # [B, nb]
        weights, _ = self.target.effective_weights()
        out = self.target.head_output(next_obs, list(zip(weights[0::2], weights[1::2])))  # [B, n_head]
        q_next = self.target.q_taken(out, next_actions)                   # [B, nb]
        return torch.addcmul(rewards, 1.0 - dones, q_next.mean(1), value=self.config.gamma)  # [B]

    def branch_values(self, network: BranchingQNetwork, out: torch.Tensor, actions: torch.Tensor
                      ) -> tuple[torch.Tensor, torch.Tensor]:
        """From a head output ``out`` ``[B, n_head]`` and int64 ``actions`` ``[B, nb]``: the Q
        of each taken branch action ``[B, nb]`` and the joint Q ``[B]`` of the VDN variant.

        Dueling: Q_b = V + A_b(a_b) - mean_a A_b and Q_joint = V + sum_{b in J} (A_b(a_b) -
        mean_a A_b) over the joint-reward branches J; without dueling Q_b = out column and
        Q_joint = sum_{b in J} Q_b. With per-GN credit the beam branches' Q is their raw
        column (no V: it estimates GN k's reward, not the joint return)."""
        taken = out.gather(1, actions + network.branch_offset)               # [B, nb]
        if not self.dueling:
            return taken, taken[:, self._joint].sum(1)
        shift = out @ network.centre                                         # [B, nb] V - mean_a A_b
        q = taken + shift
        value = out[:, 0]
        joint = value + (q[:, self._joint] - value.unsqueeze(1)).sum(1)     # V + sum centred A_b
        if self.per_gn_credit:
            q = torch.cat([q[:, self._joint], taken[:, self._joint.stop:]], dim=1)
        return q, joint

    def _variant_step(self, obs, actions, rewards, next_obs, dones, is_weights, gn_rewards):
        """Loss, TD errors ``[B, terms]`` and gradients of the variants (autograd).

        TD terms per transition: ``branch_mean``, one per joint branch b, y - Q_b with
        y = r + gamma (1 - d) mean_{b in J} Q'_b(s', a*_b); ``vdn``, one, y - Q_joint with
        y = r + gamma (1 - d) Q'_joint(s', a*); per-GN credit adds one per beam branch k,
        r_k - Q_k (no bootstrap: the beam of slot n changes only D_k[n]). a*_b is the online
        net's argmax at s', scored by the target net. L = mean_i w_i mean_terms Huber."""
        gamma = self.config.gamma
        not_done = 1.0 - dones                                               # [B]
        next_actions = self.online.greedy(self.online.head_output(next_obs))   # [B, nb]
        q_next, joint_next = self.branch_values(self.target, self.target.head_output(next_obs), next_actions)
        with torch.enable_grad():
            q, joint = self.branch_values(self.online, self.online.head_output(obs), actions)
            if self.config.q_decomposition == "vdn":
                y = rewards + gamma * not_done * joint_next                  # [B]
                terms = [(joint - y).unsqueeze(1)]                           # [B, 1]
            else:
                y = rewards + gamma * not_done * q_next[:, self._joint].mean(1)
                terms = [q[:, self._joint] - y.unsqueeze(1)]                 # [B, |J|]
            if self.per_gn_credit:
                terms.append(q[:, self._joint.stop:] - gn_rewards)           # [B, K]
            diff = torch.cat(terms, dim=1)                                   # [B, terms]
            elementwise = F.smooth_l1_loss(diff, torch.zeros_like(diff), reduction="none")
            loss = (elementwise.mean(1) * is_weights).mean()
            grads = torch.autograd.grad(loss, self._online_params, allow_unused=True)
        grads = [torch.zeros_like(p) if g is None else g for p, g in zip(self._online_params, grads)]
        return loss.detach(), diff.detach(), grads

    @torch.no_grad()
    def soft_update(self) -> None:
        """theta' <- tau theta + (1 - tau) theta' on every parameter."""
        torch._foreach_lerp_(self._target_params, self._online_params, self.config.target_tau)

    # -- persistence ----------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Networks, optimiser, counters and RNG states (not the replay buffer)."""
        return {
            "online": self.online.state_dict(),
            "target": self.target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "steps": self.steps,
            "updates": self.updates,
            "fresh_noise": self._fresh_noise,
            "torch_rng": self.generator.get_state(),
            "explore_rng": self.rng.bit_generator.state,
            "replay_rng": self.buffer.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.online.load_state_dict(state["online"])
        self.target.load_state_dict(state["target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.steps = int(state["steps"])
        self.updates = int(state["updates"])
        self._fresh_noise = bool(state["fresh_noise"])
        self.generator.set_state(state["torch_rng"])
        self.rng.bit_generator.state = state["explore_rng"]
        self.buffer.rng.bit_generator.state = state["replay_rng"]

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the construction arguments and ``state_dict()`` to ``path`` (torch format)."""
        torch.save({
            "algorithm": type(self).__name__,
            "obs_dim": self.obs_dim,
            "branch_sizes": list(self.branch_sizes),
            "config": self.config.to_dict(),
            "total_steps": self.total_steps,
            "seed": self.seed,
            "learning_starts": self.learning_starts,
            "beam_branches": self.beam_branches,
            "gn_index": None if self.gn_index is None else self.gn_index.tolist(),
            "gn_names": None if self.gn_names is None else list(self.gn_names),
            "state": self.state_dict(),
        }, path)

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, config: AgentConfig | None = None) -> Self:
        """Rebuild an agent saved by :meth:`save` (``torch.load(weights_only=True)``).

        ``config`` overrides the saved configuration (it must describe the same networks).
        The replay buffer is not saved: a loaded agent starts with an empty one.
        """
        payload = torch.load(path, weights_only=True)
        if payload["algorithm"] != cls.__name__:
            raise ValueError(f"{os.fspath(path)!r} holds a {payload['algorithm']}, "
                             f"not a {cls.__name__}")
        if config is None:
            config = AgentConfig().replace(**payload["config"])
        agent = cls(payload["obs_dim"], payload["branch_sizes"], config, payload["total_steps"],
                    payload["seed"], learning_starts=payload["learning_starts"],
                    beam_branches=payload.get("beam_branches", 0),
                    gn_index=None if payload.get("gn_index") is None else np.asarray(payload["gn_index"]),
                    gn_names=payload.get("gn_names"))
        agent.load_state_dict(payload["state"])
        return agent

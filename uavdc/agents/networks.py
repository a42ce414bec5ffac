"""Q-networks of the outer loop: factorised noisy linear layers and the branching dueling net.

``BranchingQNetwork`` is the BDQ-style network of docs/model.md section 6 (Tavakoli et al. 2018;
Tianshou's ``BranchingNet``): a shared trunk of two hidden ReLU layers and, per action branch
b, Q_b(s, a) = V(s) + A_b(s, a) - mean_a' A_b(s, a'). Branches may have different sizes; the
output is padded to ``[B, n_branches, G]`` with G = max branch size, padding entries -inf so an
argmax never picks them (and a gather of a real action never reads them).

All randomness (initial weights, noise) comes from one ``torch.Generator``, passed in or owned
by the network, never torch's global RNG, so two networks built from equally seeded
generators are identical and draw identical noise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["NoisyLinear", "BranchingQNetwork", "SharedBeamHead", "SharedBeamQNetwork", "beam_onehot"]


def _own_generator() -> torch.Generator:
    """A generator seeded once from torch's global RNG (only at construction)."""
    seed = int(torch.randint(0, 2**62, ()).item())
    return torch.Generator().manual_seed(seed)


def _scaled_noise(n: int, generator: torch.Generator, out: torch.Tensor | None = None) -> torch.Tensor:
    """f(x) = sign(x) sqrt(|x|) of x ~ N(0, 1)^n (Fortunato et al. 2018, factorised noise),
    written into ``out`` ``[n]`` when given."""
    x = torch.randn(n, generator=generator, out=out)                   # [n]
    return torch.copysign(x.abs().sqrt_(), x, out=x)


class NoisyLinear(nn.Module):
    """Linear layer with factorised Gaussian noise (Fortunato et al. 2018, NoisyNet).

    y = (mu_W + sigma_W * eps_W) x + mu_b + sigma_b * eps_out with eps_W = eps_out eps_in^T,
    eps_in = f(z_in) ``[in]``, eps_out = f(z_out) ``[out]``, z ~ N(0, 1), f(x) = sign(x)
    sqrt(|x|): only ``in + out`` Gaussian draws per resample. Initialisation:
    mu ~ U(-1/sqrt(p), 1/sqrt(p)), sigma = sigma0/sqrt(p), p = ``in_features``.

    In training mode the forward uses the current noise; ``reset_noise()`` draws a new sample.
    In eval mode (``module.eval()``) it uses the means only, deterministically.
    """

    def __init__(self, in_features: int, out_features: int, sigma0: float = 0.5,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        if in_features < 1 or out_features < 1:
            raise ValueError(f"in_features={in_features}, out_features={out_features}: must be >= 1")
        if not sigma0 >= 0:
            raise ValueError(f"sigma0={sigma0!r}: must be >= 0")
        self.in_features = in_features
        self.out_features = out_features
        self.sigma0 = float(sigma0)
        self.generator = generator if generator is not None else _own_generator()
        self.weight_mu = nn.Parameter(torch.empty(out_features, in_features))    # [out, in]
        self.weight_sigma = nn.Parameter(torch.empty(out_features, in_features))  # [out, in]
        self.bias_mu = nn.Parameter(torch.empty(out_features))                    # [out]
        self.bias_sigma = nn.Parameter(torch.empty(out_features))                 # [out]
        self.register_buffer("epsilon_in", torch.zeros(in_features))              # [in]
        self.register_buffer("epsilon_out", torch.zeros(out_features))            # [out]
        self.reset_parameters()
        self.reset_noise()

    def reset_parameters(self) -> None:
        bound = 1.0 / math.sqrt(self.in_features)
        with torch.no_grad():
            self.weight_mu.uniform_(-bound, bound, generator=self.generator)
            self.bias_mu.uniform_(-bound, bound, generator=self.generator)
            self.weight_sigma.fill_(self.sigma0 * bound)
            self.bias_sigma.fill_(self.sigma0 * bound)

    @torch.no_grad()
    def reset_noise(self) -> None:
        """Resample eps_in and eps_out from ``self.generator``."""
        self.set_noise(_scaled_noise(self.in_features + self.out_features, self.generator))

    def set_noise(self, noise: torch.Tensor) -> None:
        """Use ``noise`` ``[in + out]``, already scaled by f, as (eps_in, eps_out)."""
        self.epsilon_in.copy_(noise[: self.in_features])
        self.epsilon_out.copy_(noise[self.in_features:])

    @property
    def weight_epsilon(self) -> torch.Tensor:
        """eps_W = eps_out eps_in^T ``[out, in]``, built when needed (not stored)."""
        return torch.outer(self.epsilon_out, self.epsilon_in)

    def weight_and_bias(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The effective weight ``[out, in]`` and bias ``[out]`` in the current mode."""
        if not self.training:
            return self.weight_mu, self.bias_mu
        weight = torch.addcmul(self.weight_mu, self.weight_sigma, self.weight_epsilon)  # [out, in]
        bias = torch.addcmul(self.bias_mu, self.bias_sigma, self.epsilon_out)           # [out]
        return weight, bias

    def forward(self, x: torch.Tensor) -> torch.Tensor:                # [B, in] -> [B, out]
        return F.linear(x, *self.weight_and_bias())

    def forward_one(self, x: torch.Tensor) -> torch.Tensor:            # [in] -> [out]
        """The forward of one input without building the noisy weight: the factorised noise
        gives (sigma_W * eps_out eps_in^T) x = eps_out * (sigma_W (eps_in * x)), two
        matrix-vector products over mu and sigma instead of composing an ``[out, in]`` weight.
        Equal to ``forward(x[None])[0]`` up to float rounding (for acting, not for gradients)."""
        y = torch.addmv(self.bias_mu, self.weight_mu, x)                  # [out]
        if self.training:
            s = torch.addmv(self.bias_sigma, self.weight_sigma, x * self.epsilon_in)  # [out]
            y.addcmul_(s, self.epsilon_out)
        return y

    def extra_repr(self) -> str:
        return f"in_features={self.in_features}, out_features={self.out_features}, sigma0={self.sigma0}"


def _linear(in_features: int, out_features: int, generator: torch.Generator) -> nn.Linear:
    """``nn.Linear`` with PyTorch's default init bound 1/sqrt(in), drawn from ``generator``."""
    layer = nn.utils.skip_init(nn.Linear, in_features, out_features)
    bound = 1.0 / math.sqrt(in_features)
    with torch.no_grad():
        layer.weight.uniform_(-bound, bound, generator=generator)
        layer.bias.uniform_(-bound, bound, generator=generator)
    return layer


def _size_runs(sizes: Sequence[int], first_column: int) -> tuple[tuple[int, int, int], ...]:
    """Runs of consecutive equal branch sizes as (first column, branches, size), for branches
    laid side by side from ``first_column`` on (``[5, 8, 5, 5]`` -> (c, 1, 5), (c+5, 1, 8),
    (c+13, 2, 5))."""
    runs: list[list[int]] = []
    column = first_column
    for n in sizes:
        if runs and runs[-1][2] == n:
            runs[-1][1] += 1
        else:
            runs.append([column, 1, n])
        column += n
    return tuple((c, k, n) for c, k, n in runs)


def greedy_runs(out: np.ndarray, runs: Sequence[tuple[int, int, int]]) -> np.ndarray:
    """Per-branch argmax ``[B, nb]`` int64 of flat per-branch values ``out`` ``[B, columns]``
    (C-contiguous rows), one numpy argmax over a ``[B, branches, size]`` view per run."""
    B = out.shape[0]
    parts = [out[:, c:c + k * n].reshape(B, k, n).argmax(2) for c, k, n in runs]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)


class BranchingQNetwork(nn.Module):
    """Branching (dueling) Q-network: one Q vector per action branch.

    Layers: ``fc1`` (obs_dim -> hidden[0]) and ``fc2`` (hidden[0] -> hidden[1]) with ReLU form
    the shared trunk; ``head`` is one linear layer to ``1 + sum(branch_sizes)`` outputs when
    ``dueling`` (output 0 is V, the rest are the advantages of all branches side by side) or
    ``sum(branch_sizes)`` plain Q-values otherwise. With ``noisy=True`` all three layers are
    :class:`NoisyLinear` (NoisyNet puts noise in every layer); otherwise ``nn.Linear``.

    Aggregation without a Python loop over branches: the head output, with one -inf column
    appended, is gathered by a precomputed index ``pad_index`` ``[n_branches * G]`` into the
    padded layout (padding entries read the -inf column); for dueling, one small matmul with
    ``centre`` ``[n_head, n_branches]`` gives V - mean(A_b) per branch, broadcast over actions.
    (A dense map straight to the padded layout would cost B * n_head * n_branches * G
    multiply-adds, 32M per forward for ALO's 42 branches padded to 30.) The loss needs only
    the Q of the taken actions: :meth:`forward_pair` gathers those from the head output
    directly (``branch_offset + a_b``), so the backward never touches the padded tensor. The
    training and acting paths never build it either: their argmax (:meth:`greedy`,
    :meth:`greedy_one`) reads each run of equal-size branches as a view (``size_runs``), which
    matters for ALO, whose 42 branches padded to 30 would be 1,260 entries for 713 outputs.

    ``forward(obs)`` maps ``[B, obs_dim]`` to ``[B, n_branches, G]``; entries ``a >=
    branch_sizes[b]`` are -inf (``action_mask`` ``[n_branches, G]`` is True on real actions).
    """

    def __init__(self, obs_dim: int, branch_sizes: Sequence[int], hidden: Sequence[int] = (256, 256),
                 dueling: bool = True, noisy: bool = False, sigma0: float = 0.5,
                 generator: torch.Generator | None = None) -> None:
        super().__init__()
        sizes = [int(n) for n in branch_sizes]
        if obs_dim < 1:
            raise ValueError(f"obs_dim={obs_dim}: must be >= 1")
        if not sizes or min(sizes) < 1:
            raise ValueError(f"branch_sizes={list(branch_sizes)}: need at least one branch, each >= 1")
        if len(hidden) != 2 or min(hidden) < 1:
            raise ValueError(f"hidden={tuple(hidden)}: must be two positive widths")
        self.obs_dim = obs_dim
        self.branch_sizes = tuple(sizes)
        self.n_branches = len(sizes)
        self.max_size = max(sizes)
        self.dueling = dueling
        self.noisy = noisy
        self.generator = generator if generator is not None else _own_generator()

        def layer(n_in: int, n_out: int) -> nn.Module:
            if noisy:
                return NoisyLinear(n_in, n_out, sigma0, self.generator)
            return _linear(n_in, n_out, self.generator)

        n_flat = sum(sizes)
        n_head = 1 + n_flat if dueling else n_flat
        self.fc1 = layer(obs_dim, hidden[0])
        self.fc2 = layer(hidden[0], hidden[1])
        self.head = layer(hidden[1], n_head)
        self.layers = (self.fc1, self.fc2, self.head)
        self._tie_noise()

        # Index and centring matrix, built once (the only loop over branches).
        G, nb = self.max_size, self.n_branches
        pad_index = torch.full((nb, G), n_head, dtype=torch.int64)         # [nb, G]; n_head: -inf column
        centre = torch.zeros(n_head, nb)                                   # [n_head, nb]
        mask = torch.zeros(nb, G, dtype=torch.bool)                        # [nb, G]
        branch_offset = torch.zeros(nb, dtype=torch.int64)                 # [nb] head column of a = 0
        offset = 1 if dueling else 0
        for b, n in enumerate(sizes):
            branch_offset[b] = offset
            pad_index[b, :n] = torch.arange(offset, offset + n)
            if dueling:
                centre[0, b] = 1.0                                         # + V
                centre[offset:offset + n, b] = -1.0 / n                    # - mean(A_b)
            mask[b, :n] = True
            offset += n
        self.register_buffer("pad_index", pad_index.reshape(nb * G), persistent=False)
        self.size_runs = _size_runs(sizes, 1 if dueling else 0)
        """(first head column, branches, size) of each run of consecutive equal-size branches"""
        self.register_buffer("centre", centre, persistent=False)
        self.register_buffer("branch_offset", branch_offset, persistent=False)
        self.register_buffer("action_mask", mask, persistent=False)

    def _tie_noise(self) -> None:
        """One noise vector ``noise`` for the whole network [sum(in + out)], of which each
        layer's eps_in and eps_out are views, so a resample is one draw written in place."""
        if not self.noisy:
            return
        noise = torch.cat([t for m in self.layers for t in (m.epsilon_in, m.epsilon_out)])
        self.register_buffer("noise", noise, persistent=False)
        start = 0
        for m in self.layers:
            m.epsilon_in = noise[start:start + m.in_features]
            m.epsilon_out = noise[start + m.in_features:start + m.in_features + m.out_features]
            start += m.in_features + m.out_features

    def _apply(self, fn, recurse: bool = True):                          # .to(), .double(), ...
        super()._apply(fn, recurse)
        self._tie_noise()                                                  # conversions copy buffers
        return self

    def _trunk(self, obs: torch.Tensor) -> torch.Tensor:                 # [B, obs_dim] -> [B, H]
        return F.relu(self.fc2(F.relu(self.fc1(obs))))

    def layer_weights(self) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(weight, bias) of fc1, fc2, head in the current mode (noise applied once), with
        autograd through the noisy composition (what ``forward`` uses)."""
        return [m.weight_and_bias() if self.noisy else (m.weight, m.bias) for m in self.layers]

    def effective_weights(self) -> tuple[list[torch.Tensor], list[torch.Tensor] | None]:
        """The weights and biases ``[W1, b1, W2, b2, W3, b3]`` in the current mode and, for
        noisy layers in training mode, the noise they were built with.

        Noisy, training: W = mu_W + sigma_W * eps_W and b = mu_b + sigma_b * eps_out (one
        ``_foreach_addcmul`` for all six, outside autograd), returned with ``[eps_W1, eps_out1,
        ...]``. By the chain rule dL/dmu = dL/dW and dL/dsigma = dL/dW * eps, so a caller can
        differentiate with respect to the returned tensors and map the gradients back to the
        parameters (``update`` does) without autograd recording the composition. Otherwise
        the parameters themselves (mu in eval mode) and ``None``.
        """
        if not self.noisy:
            return [t for m in self.layers for t in (m.weight, m.bias)], None
        mus = [t for m in self.layers for t in (m.weight_mu, m.bias_mu)]
        if not self.training:
            return mus, None
        sigmas = [t for m in self.layers for t in (m.weight_sigma, m.bias_sigma)]
        noise = [t for m in self.layers for t in (m.weight_epsilon, m.epsilon_out)]
        with torch.no_grad():
            return torch._foreach_addcmul(mus, sigmas, noise), noise

    def head_output(self, obs: torch.Tensor,
                    weights: list[tuple[torch.Tensor, torch.Tensor]] | None = None) -> torch.Tensor:
        """The head's raw output ``[B, n_head]`` (V then the advantages when dueling), with
        ``weights`` from :meth:`layer_weights` (built here when not given)."""
        (w1, b1), (w2, b2), (w3, b3) = self.layer_weights() if weights is None else weights
        h = F.relu(F.linear(obs, w1, b1))                                  # [B, H1]
        h = F.relu(F.linear(h, w2, b2))                                    # [B, H2]
        return F.linear(h, w3, b3)                                         # [B, n_head]

    def q_taken(self, out: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q_b(s, a_b) ``[B, nb]`` of int64 ``actions`` ``[B, nb]`` from the head output
        ``out`` ``[B, n_head]``: one gather, plus V - mean_a A_b when dueling (the padded
        ``[B, nb, G]`` tensor is never built)."""
        q = out.gather(1, actions + self.branch_offset)                    # [B, nb]
        if self.dueling:
            q = q + out @ self.centre                                      # + (V - mean_a A_b)
        return q

    def greedy(self, out: torch.Tensor) -> torch.Tensor:                 # [B, n_head] -> [B, nb]
        """argmax_a Q_b(s, a) per branch (int64) from the head output. With dueling, Q_b and
        A_b differ by V - mean_a A_b, constant over a, so the argmax is taken on A_b alone.

        No padding: each run of consecutive equal-size branches (ALO: distance, heading, K
        powers, K beams) is a ``[B, branches, size]`` view of the head output, and numpy's
        argmax over it is 2-4x faster than torch's small-dimension argmax of the padded
        ``[B, nb, G]`` tensor (same indices: both return the first maximum)."""
        return torch.from_numpy(greedy_runs(out.detach().numpy(), self.size_runs))

    def greedy_one(self, obs: torch.Tensor) -> np.ndarray:               # [obs_dim] -> [nb]
        """:meth:`greedy` for one observation in the current mode, as int64 numpy: the layers
        through :meth:`NoisyLinear.forward_one` (no noisy weight is built), the per-branch
        argmax in numpy (cheaper than torch's at this size). For acting: call it under
        ``torch.inference_mode()``."""
        x = obs
        for i, m in enumerate(self.layers):
            x = m.forward_one(x) if self.noisy else torch.addmv(m.bias, m.weight, x)
            if i < 2:
                x = x.relu_()
        return greedy_runs(x.numpy()[None], self.size_runs)[0]            # [nb]

    def train_forward(self, obs: torch.Tensor, next_obs: torch.Tensor, actions: torch.Tensor,
                      layers: list[tuple[torch.Tensor, torch.Tensor]]
                      ) -> tuple[torch.Tensor, torch.Tensor, tuple[torch.Tensor, ...]]:
        """The update's forward, one pass over ``[obs; next_obs]`` ``[2B, obs_dim]`` with
        ``layers`` = (weight, bias) x 3: Q_b(s, a_b) ``[B, nb]`` of int64 ``actions`` ``[B, nb]``,
        the double-DQN argmax_a Q_b(s', a) ``[B, nb]``, and what :meth:`backward_taken` needs.
        No autograd graph (call it under ``torch.no_grad()``)."""
        B = obs.shape[0]
        (w1, b1), (w2, b2), (w3, b3) = layers
        x = torch.cat([obs, next_obs])                                     # [2B, obs_dim]
        h1 = F.relu(F.linear(x, w1, b1))                                   # [2B, H1]
        h2 = F.relu(F.linear(h1, w2, b2))                                  # [2B, H2]
        out = F.linear(h2, w3, b3)                                         # [2B, n_head]
        columns = actions + self.branch_offset                             # [B, nb] head column of a_b
        q = out[:B].gather(1, columns)                                     # [B, nb]
        if self.dueling:
            q += out[:B] @ self.centre                                     # + (V - mean_a A_b)
        return q, self.greedy(out[B:]), (x[:B], h1[:B], h2[:B], columns)

    def backward_taken(self, grad_q: torch.Tensor, saved: tuple[torch.Tensor, ...],
                       layers: list[tuple[torch.Tensor, torch.Tensor]]) -> list[torch.Tensor]:
        """The gradients ``[dW1, db1, dW2, db2, dW3, db3]`` of a loss L with respect to
        ``layers``, from dL/dQ_b(s, a_b) ``grad_q`` ``[B, nb]`` and ``saved`` by
        :meth:`train_forward`: the backward of its obs half written out (three linear layers,
        two ReLUs, the gather and the dueling centring), the same kernels autograd runs without
        its per-node bookkeeping, which at these sizes costs about a quarter of the backward.
        ``tests/test_networks.py`` checks it against autograd."""
        x, h1, h2, columns = saved
        (w1, _), (w2, _), (w3, _) = layers
        if self.dueling:
            grad_out = grad_q @ self.centre.t()                            # [B, n_head] via V - mean A_b
        else:
            grad_out = grad_q.new_zeros(grad_q.shape[0], self.centre.shape[0])
        grad_out.scatter_add_(1, columns, grad_q)                          # via the gather
        grad_h2 = torch.ops.aten.threshold_backward(grad_out @ w3, h2, 0)  # [B, H2], ReLU'
        grad_h1 = torch.ops.aten.threshold_backward(grad_h2 @ w2, h1, 0)   # [B, H1]
        return [grad_h1.t() @ x, grad_h1.sum(0), grad_h2.t() @ h1, grad_h2.sum(0),
                grad_out.t() @ h2, grad_out.sum(0)]

    def _q(self, out: torch.Tensor) -> torch.Tensor:                     # [B, n_head] -> [B, nb, G]
        q = self._padded(out, float("-inf"))                               # [B, nb, G]
        if self.dueling:
            q = q + (out @ self.centre).unsqueeze(2)                       # + (V - mean A_b) [B, nb, 1]
        return q

    def _padded(self, out: torch.Tensor, pad_value: float) -> torch.Tensor:
        """Head output ``[B, n_head]`` rearranged to ``[B, nb, G]``, padding = ``pad_value``."""
        padded = F.pad(out, (0, 1), value=pad_value).index_select(1, self.pad_index)  # [B, nb * G]
        return padded.view(-1, self.n_branches, self.max_size)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:                # [B, obs_dim] -> [B, nb, G]
        return self._q(self.head_output(obs))

    def forward_pair(self, obs: torch.Tensor, actions: torch.Tensor,
                     next_obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Q_b(obs, actions_b) ``[B, nb]`` with autograd, and Q(next_obs) ``[B', nb, G]``
        without, from one noise sample (the noisy weights are built once). ``actions`` is
        int64 ``[B, nb]``. Cheaper than one forward of ``cat([obs, next_obs])``, whose backward
        would run over both halves."""
        weights = self.layer_weights()
        q_taken = self.q_taken(self.head_output(obs, weights), actions)   # [B, nb]
        with torch.no_grad():
            q_next = self._q(self.head_output(next_obs, weights))          # [B', nb, G]
        return q_taken, q_next

    def value_and_advantages(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The dueling streams before aggregation: V ``[B]`` and A ``[B, nb, G]`` (0 on padding)."""
        if not self.dueling:
            raise ValueError("value_and_advantages: network was built with dueling=False")
        out = self.head(self._trunk(obs))                                  # [B, 1 + sum sizes]
        return out[:, 0], self._padded(out, 0.0)

    @torch.no_grad()
    def reset_noise(self) -> None:
        """Resample the noise of every :class:`NoisyLinear` layer (no-op when not noisy).

        One Gaussian draw for the whole network, written in place into ``noise``, of which
        the layers' (eps_in, eps_out) are consecutive views."""
        if self.noisy:
            _scaled_noise(self.noise.numel(), self.generator, out=self.noise)   # [sum(in + out)]

    def sigma_parameters(self) -> list[nn.Parameter]:
        """The noise scales (weight and bias sigma) of the noisy layers; empty when not noisy."""
        return [p for name, p in self.named_parameters() if name.endswith("_sigma")]


def beam_onehot(sin_beam: torch.Tensor, n_beams: int) -> torch.Tensor:
    """One-hot ``[..., n_beams]`` of the DFT beam whose direction is ``sin_beam`` ``[...]``:
    beam i points at sin(rho_i) = -1 + (2i + 1) / n_beams (``beamforming.codebook_directions``),
    so i = (sin + 1) n_beams / 2 - 1/2, rounded (the directions lie 2 / n_beams apart)."""
    index = torch.round((sin_beam + 1.0) * (n_beams / 2) - 0.5).long().clamp_(0, n_beams - 1)
    return F.one_hot(index, n_beams).to(sin_beam.dtype)


def _make_layer(n_in: int, n_out: int, noisy: bool, sigma0: float, generator: torch.Generator) -> nn.Module:
    return NoisyLinear(n_in, n_out, sigma0, generator) if noisy else _linear(n_in, n_out, generator)


class SharedBeamHead(nn.Module):
    """Ours: one small ReLU network applied to every GN, so the map from a GN's features
    (its angle, gain, observed strongest beam, ...) to beam values is learned once from every
    GN's data.

    ``forward(h, g)``: the trunk's state embedding ``h`` ``[B, H]`` and the per-GN features
    ``g`` ``[B, K, F]`` -> ``[B, K, n_beams]``, GN k's values computed with the same weights for
    every k (so permuting the GNs of ``g`` permutes the output rows). By default GN k's values
    read ``g_k`` alone (``embed_dim=0``): a beam changes only its own GN's data, and feeding the
    256-wide trunk embedding beside 9 GN features let the trunk's drift, driven by the joint
    TD error, push every hidden unit of this small head negative (measured: a dead head whose
    output no longer depended on its input, the same beam for every GN and slot). With
    ``embed_dim > 0`` the input is ``[h ; g_k]``.
    """

    def __init__(self, embed_dim: int, gn_features: int, n_beams: int, hidden: int, noisy: bool,
                 sigma0: float, generator: torch.Generator) -> None:
        super().__init__()
        self.uses_state = embed_dim > 0
        self.fc = _make_layer(embed_dim + gn_features, hidden, noisy, sigma0, generator)
        self.out = _make_layer(hidden, n_beams, noisy, sigma0, generator)

    def forward(self, h: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        x = torch.cat([h.unsqueeze(1).expand(-1, g.shape[1], -1), g], dim=2) if self.uses_state else g
        return self.out(F.relu(self.fc(x)))                                     # [B, K, n_beams]


class SharedBeamQNetwork(BranchingQNetwork):
    """:class:`BranchingQNetwork` whose last K branches (the beam branches, all of size
    ``n_beams``) come from a :class:`SharedBeamHead` instead of K blocks of head columns.

    ``gn_index`` ``[K, F]``: the observation entries of GN k (``env.observation_layout``). The
    head output keeps the parent's flat layout (V, the other branches' advantages, then the K
    beam blocks), so the index helpers, ``q_taken``, ``greedy`` and ``forward`` are the
    parent's. The written-out update (``train_forward`` / ``backward_taken``) does not cover
    this network: agents train it through autograd.
    """

    def __init__(self, obs_dim: int, branch_sizes: Sequence[int], gn_index: np.ndarray,
                 hidden: Sequence[int] = (256, 256), dueling: bool = True, noisy: bool = False,
                 sigma0: float = 0.5, generator: torch.Generator | None = None,
                 beam_hidden: int = 64, onehot_feature: int | None = None) -> None:
        gn_index = np.asarray(gn_index)
        if gn_index.ndim != 2 or gn_index.size == 0:
            raise ValueError(f"gn_index shape {gn_index.shape}: need [K, F] with K, F >= 1")
        K = gn_index.shape[0]
        beams = [int(n) for n in branch_sizes][-K:]
        if len(branch_sizes) <= K or len(set(beams)) != 1:
            raise ValueError(f"branch_sizes={list(branch_sizes)}: the last K={K} branches must be "
                             f"the beam branches, all of one size")
        if gn_index.min() < 0 or gn_index.max() >= obs_dim:
            raise ValueError(f"gn_index: entries must lie in [0, {obs_dim})")
        super().__init__(obs_dim, branch_sizes, hidden, dueling, noisy, sigma0, generator)
        n_main = self.head.out_features - K * beams[0]
        self.head = _make_layer(hidden[1], n_main, noisy, sigma0, self.generator)
        if onehot_feature is not None and not 0 <= onehot_feature < gn_index.shape[1]:
            raise ValueError(f"onehot_feature={onehot_feature}: must index one of the {gn_index.shape[1]} GN features")
        self.onehot_feature = onehot_feature
        """GN feature holding the observed strongest beam's sin(rho), read as a one-hot (or None)"""
        self.n_beams = beams[0]
        self.beam_head = SharedBeamHead(0, gn_index.shape[1] + (beams[0] if onehot_feature is not None else 0),
                                        beams[0], beam_hidden, noisy, sigma0, self.generator)
        self.layers = (self.fc1, self.fc2, self.head, self.beam_head.fc, self.beam_head.out)
        self._tie_noise()
        self.register_buffer("gn_index", torch.as_tensor(gn_index, dtype=torch.int64), persistent=False)

    def head_output(self, obs: torch.Tensor, weights=None) -> torch.Tensor:   # [B, obs] -> [B, n_head]
        """The flat head output, through the modules (autograd-friendly; ``weights`` unused)."""
        h = self._trunk(obs)                                                    # [B, H2]
        beams = self.beam_head(h, self.gn_features(obs))                       # [B, K, n_beams]
        return torch.cat([self.head(h), beams.flatten(1)], dim=1)

    def gn_features(self, obs: torch.Tensor) -> torch.Tensor:                # [..., obs] -> [..., K, F']
        """What the beam head reads per GN: GN k's observation entries, and with
        ``onehot_feature`` the one-hot of its observed strongest beam (F' = F + n_beams)."""
        g = obs[..., self.gn_index]                                             # [..., K, F]
        if self.onehot_feature is None:
            return g
        return torch.cat([g, beam_onehot(g[..., self.onehot_feature], self.n_beams)], dim=-1)

    def greedy_one(self, obs: torch.Tensor) -> np.ndarray:                   # [obs_dim] -> [nb]
        return greedy_runs(self.head_output(obs[None]).numpy(), self.size_runs)[0]

    def train_forward(self, *args, **kwargs):
        raise NotImplementedError("SharedBeamQNetwork trains through autograd (agents' variant update)")

    def effective_weights(self):
        raise NotImplementedError("SharedBeamQNetwork trains through autograd (agents' variant update)")

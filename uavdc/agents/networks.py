"""The outer loop's Q-network for S seeds at once: S copies of one branching dueling network
(BDQ, Tavakoli et al. 2018; Tianshou's ``BranchingNet``; docs/model.md section 6) whose
parameters carry a leading seed axis.

Architecture: a trunk of two hidden ReLU layers (``obs_dim -> hidden[0] -> hidden[1]``) and a
linear head to ``1 + sum(branch_sizes)`` outputs with dueling (column 0 is V, then every
branch's advantages side by side) or ``sum(branch_sizes)`` plain Q-values. The learner turns the
head output into Q_b(s, a) = V(s) + A_b(s, a) - mean_a' A_b(s, a')
(:meth:`uavdc.agents.stacked.StackedAgent.branch_values`). With a shared beam head
(``gn_index``, ours), the last K branches, the codebook beams, are not head columns but one
small ReLU network applied to every GN's features (:meth:`StackedQNetwork.head_output`).

Noisy layers (Fortunato et al. 2018, factorised NoisyNet): y = (mu_W + sigma_W * eps_out
eps_in^T) x + mu_b + sigma_b * eps_out, eps = f(z), f(z) = sign(z) sqrt(|z|), z ~ N(0, 1):
``in + out`` Gaussian draws per layer and sample. Initialisation: mu ~ U(-1/sqrt(in),
1/sqrt(in)), sigma = sigma0 / sqrt(in); plain layers: weight and bias ~ U(-1/sqrt(in),
1/sqrt(in)) (PyTorch's ``nn.Linear`` bound).

Randomness: seed s's parameters and noise come from its own ``torch.Generator``, never torch's
global RNG: each layer draws its weight, then its bias, then (noisy) one noise sample. The
shared-beam network draws the per-branch network first (trunk and full head) and then its own
head and beam layers, which replace the full head. A seed's numbers therefore never depend on
its stack-mates.

Storage: all parameters of seed s live in row s of one buffer ``flat`` ``[S, P]``, P padded to a
multiple of 16 floats; ``params`` are views ``[S, *shape]`` into it, per layer (weight, bias) or,
noisy, (weight mu, weight sigma, bias mu, bias sigma). An elementwise kernel over a contiguous
``[S, n]`` tensor runs as one loop over S n elements, so with n not a multiple of the SIMD width
a seed's elements would fall on different vector lanes, or in the scalar tail, depending on S,
and a fused multiply-add there rounds differently from the scalar path; with every seed's block
starting on a 64-byte boundary, element j of every seed sits on the same lane whatever S is.
Weight matrices are stored transposed, ``[S, in, out]``, so that ``x W^T`` is one ``baddbmm`` on
contiguous operands (each seed's slice computed as the plain matmul of that slice). ``noise``
``[S, sum(in + out)]``: each layer's eps_in then eps_out, a view into a padded buffer likewise.

Shapes: S seeds, B batch, K GNs, F features per GN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
import torch.nn.functional as F

from ..config import check_count

__all__ = ["StackedQNetwork", "greedy_runs", "beam_onehot"]

_ALIGN = 16
"""floats per seed block are padded to a multiple of this (64 bytes: one AVX-512 vector)"""


def _padded(n: int) -> int:
    return -(-n // _ALIGN) * _ALIGN


def _scaled_noise(n: int, generator: torch.Generator) -> torch.Tensor:
    """f(z) = sign(z) sqrt(|z|) of z ~ N(0, 1)^n ``[n]``."""
    z = torch.randn(n, generator=generator)
    return torch.copysign(z.abs().sqrt_(), z, out=z)


def _draw_layer(n_in: int, n_out: int, noisy: bool, sigma0: float, generator: torch.Generator
                ) -> tuple[list[torch.Tensor], torch.Tensor | None]:
    """One layer's initial parameters ``[out, in]`` / ``[out]`` (noisy: mu_W, sigma_W, mu_b,
    sigma_b) and, noisy, its first noise sample ``[in + out]``."""
    bound = 1.0 / math.sqrt(n_in)
    weight = torch.empty(n_out, n_in).uniform_(-bound, bound, generator=generator)
    bias = torch.empty(n_out).uniform_(-bound, bound, generator=generator)
    if not noisy:
        return [weight, bias], None
    sigma = sigma0 * bound
    return ([weight, torch.full_like(weight, sigma), bias, torch.full_like(bias, sigma)],
            _scaled_noise(n_in + n_out, generator))


def size_runs(sizes: Sequence[int], first_column: int) -> tuple[tuple[int, int, int], ...]:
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
    (C-contiguous rows), one numpy argmax over a ``[B, branches, size]`` view per run of
    equal-size branches: no padded ``[B, nb, max size]`` tensor is built (branches of unequal
    sizes, as ALO's power and beam branches, would pad most of it). Ties: the first maximum."""
    B = out.shape[0]
    parts = [out[:, c:c + k * n].reshape(B, k, n).argmax(2) for c, k, n in runs]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)


def _linear(x: torch.Tensor, layer: tuple[torch.Tensor, ...]) -> torch.Tensor:
    """``[N, R, in]`` -> ``[N, R, out]`` for one layer of :meth:`StackedQNetwork.weights`:
    x W^T + b, or noisy x mu^T + ((x * eps_in) sigma^T) * eps_out + b."""
    if len(layer) == 2:
        w_t, b = layer
        return torch.baddbmm(b.unsqueeze(1), x, w_t)
    mu_t, sigma_t, b, eps_in, eps_out = layer
    return torch.baddbmm(b.unsqueeze(1), x, mu_t).addcmul_(torch.bmm(x * eps_in, sigma_t), eps_out)


def beam_onehot(sin_beam: torch.Tensor, n_beams: int) -> torch.Tensor:
    """One-hot ``[..., n_beams]`` of the DFT beam whose direction is ``sin_beam`` ``[...]``:
    beam i points at sin(rho_i) = -1 + (2i + 1) / n_beams (``beamforming.codebook_directions``),
    so i = (sin + 1) n_beams / 2 - 1/2, rounded (the directions lie 2 / n_beams apart)."""
    index = torch.round((sin_beam + 1.0) * (n_beams / 2) - 0.5).long().clamp_(0, n_beams - 1)
    return F.one_hot(index, n_beams).to(sin_beam.dtype)


class StackedQNetwork:
    """S branching Q-networks of one architecture, drawn from ``generators`` (one per seed).

    ``gn_index`` ``[K, F]`` (the observation entries of GN k, ``env.observation_layout``) turns
    on the shared beam head: the last K branches, all of one size (the codebook's beams), get
    their values from one ReLU layer of ``beam_hidden`` units and a linear output layer applied
    to each GN's features alone (so permuting the GNs permutes their beam values), with
    ``onehot_feature`` (the index of the observed strongest beam's sin among the F features)
    also read as a one-hot of that beam. A beam changes only its own GN's data, and the small
    head reads no trunk embedding: the trunk's drift under the joint TD error would otherwise
    reach it. The head output keeps the flat layout (V, the other branches, then the K beam
    blocks), so the learner reads both networks alike.
    """

    def __init__(self, obs_dim: int, branch_sizes: Sequence[int], generators: Sequence[torch.Generator], *,
                 hidden: Sequence[int], dueling: bool, noisy: bool, sigma0: float = 0.5,
                 gn_index: np.ndarray | None = None, beam_hidden: int = 64, onehot_feature: int | None = None,
                 requires_grad: bool = True) -> None:
        sizes = [int(n) for n in branch_sizes]
        check_count("obs_dim", obs_dim, 1)
        if not sizes or min(sizes) < 1:
            raise ValueError(f"branch_sizes={list(branch_sizes)}: need at least one branch, each >= 1")
        if len(hidden) != 2 or min(hidden) < 1:
            raise ValueError(f"hidden={tuple(hidden)}: must be two positive widths")
        if not sigma0 >= 0:
            raise ValueError(f"sigma0={sigma0!r}: must be >= 0")
        if not generators:
            raise ValueError("generators: need one per seed")
        self.S = len(generators)
        self.obs_dim, self.branch_sizes = int(obs_dim), tuple(sizes)
        self.dueling, self.noisy, self.sigma0 = bool(dueling), bool(noisy), float(sigma0)
        self.n_head = sum(sizes) + int(dueling)
        """head output columns: V (dueling) and one per branch action"""
        self.size_runs = size_runs(sizes, int(dueling))
        """(first head column, branches, size) of each run of consecutive equal-size branches"""
        self.branch_offset = torch.as_tensor(np.cumsum([int(dueling), *sizes[:-1]]), dtype=torch.int64)
        """[nb] head column of action 0 of each branch"""
        drawn = [(obs_dim, hidden[0]), (hidden[0], hidden[1]), (hidden[1], self.n_head)]
        kept = [0, 1, 2]
        self.gn_index = None
        if gn_index is not None:
            gn_index = np.asarray(gn_index)
            if gn_index.ndim != 2 or gn_index.size == 0:
                raise ValueError(f"gn_index shape {gn_index.shape}: need [K, F] with K, F >= 1")
            K, n_features = gn_index.shape
            beams = sizes[-K:]
            if len(sizes) <= K or len(set(beams)) != 1:
                raise ValueError(f"branch_sizes={sizes}: the last K={K} branches must be the beam "
                                 "branches, all of one size")
            if gn_index.min() < 0 or gn_index.max() >= obs_dim:
                raise ValueError(f"gn_index: entries must lie in [0, {obs_dim})")
            if onehot_feature is not None and not 0 <= onehot_feature < n_features:
                raise ValueError(f"onehot_feature={onehot_feature}: must index one of the {n_features} GN features")
            self.gn_index = torch.as_tensor(gn_index, dtype=torch.int64)             # [K, F]
            self.n_beams, self.onehot_feature = beams[0], onehot_feature
            n_in = n_features + (self.n_beams if onehot_feature is not None else 0)
            drawn += [(hidden[1], self.n_head - K * self.n_beams), (n_in, beam_hidden), (beam_hidden, self.n_beams)]
            kept = [0, 1, 3, 4, 5]
        self.layers = [drawn[i] for i in kept]
        """(in, out) of each layer: fc1, fc2, head, and with the shared beam head its two layers"""

        rows, noises = [], []
        for g in generators:
            layers = [_draw_layer(n_in, n_out, noisy, sigma0, g) for n_in, n_out in drawn]
            rows.append([p.t() if p.dim() == 2 else p for i in kept for p in layers[i][0]])
            noises.append([layers[i][1] for i in kept])
        shapes = [p.shape for p in rows[0]]
        offsets = np.concatenate([[0], np.cumsum([p.numel() for p in rows[0]])]).tolist()
        self.spans = list(zip(offsets, offsets[1:], shapes))
        """(start, end, stored shape) of each parameter in a row of ``flat``"""
        self.flat = torch.zeros(self.S, _padded(offsets[-1]))                         # [S, P]
        for s, row in enumerate(rows):
            torch.cat([p.reshape(-1) for p in row], out=self.flat[s, :offsets[-1]])
        self.flat.requires_grad_(requires_grad)
        self.params = [self.flat[:, a:b].view(self.S, *shape) for a, b, shape in self.spans]
        self.noise = None
        if noisy:
            n_noise = sum(n_in + n_out for n_in, n_out in self.layers)
            self._noise_buffer = torch.zeros(self.S, _padded(n_noise))
            self.noise = self._noise_buffer[:, :n_noise]                             # [S, n_noise]
            self.noise.copy_(torch.stack([torch.cat(n) for n in noises]))
        # per layer: (first parameter index, noise start, in, out)
        self._layout = []
        i = start = 0
        for n_in, n_out in self.layers:
            self._layout.append((i, start, n_in, n_out))
            i += 4 if noisy else 2
            start += n_in + n_out

    @torch.no_grad()
    def load_(self, flat: torch.Tensor, noise: torch.Tensor | None) -> None:
        """Overwrite the parameters ``[S, P]`` and the noise ``[S, n_noise]`` in place."""
        self.flat.copy_(flat)
        if self.noisy:
            self.noise.copy_(noise)

    def layer(self, i: int) -> dict[str, torch.Tensor]:
        """Layer ``i``'s parameter views: ``weight`` ``[S, in, out]`` (W^T; noisy: mu_W^T) and
        ``bias`` ``[S, out]`` (mu_b), and for a noisy layer ``weight_sigma``, ``bias_sigma``."""
        first = self._layout[i][0]
        if not self.noisy:
            return {"weight": self.params[first], "bias": self.params[first + 1]}
        names = ("weight", "weight_sigma", "bias", "bias_sigma")
        return dict(zip(names, self.params[first:first + 4]))

    def sigmas(self) -> list[tuple[torch.Tensor, int]]:
        """(noise scale view, fan-in) of every noisy layer's weight and bias sigma; empty when
        not noisy."""
        return [(self.params[i + k], n_in) for i, _, n_in, _ in self._layout for k in (1, 3)] if self.noisy else []

    @torch.no_grad()
    def mean_abs_sigma(self) -> np.ndarray:
        """Per seed ``[S]``: the mean |sigma| over every noise scale (float64)."""
        sigmas = [p for p, _ in self.sigmas()]
        total = sum(p.abs().reshape(self.S, -1).sum(1, dtype=torch.float64) for p in sigmas)
        return (total / sum(p[0].numel() for p in sigmas)).numpy()

    @torch.no_grad()
    def floor_sigmas(self, fraction: float) -> None:
        """|sigma| >= ``fraction`` x its initial value sigma0 / sqrt(fan-in), sign kept."""
        for sigma, n_in in self.sigmas():
            floor = fraction * self.sigma0 / math.sqrt(n_in)
            torch.copysign(sigma.abs().clamp_min_(floor), sigma, out=sigma)

    @torch.no_grad()
    def reset_noise(self, generators: Sequence[torch.Generator]) -> None:
        """Each seed's resample from its own generator, one draw for the whole network."""
        n = self.noise.shape[1]
        for s, g in enumerate(generators):
            torch.randn(n, generator=g, out=self.noise[s])
        x = self._noise_buffer                                                   # padding stays 0
        torch.copysign(x.abs().sqrt_(), x, out=x)

    def weights(self, mode: str) -> list[tuple[torch.Tensor, ...]]:
        """Per layer, what :meth:`head_output` multiplies by, in one of three modes:

        - ``"mean"``: (W^T ``[S, in, out]``, b ``[S, out]``): the plain layer, or a noisy
          layer's means (acting without noise);
        - ``"composed"``: noisy layers as (mu + sigma * eps_out eps_in^T)^T and b = mu_b +
          sigma_b * eps_out, built once, differentiable in mu and sigma (the update's online
          net: one product per layer and pass, and W serves both of its passes);
        - ``"factorised"``: noisy layers as (mu^T, sigma^T, b, eps_in ``[S, 1, in]``, eps_out
          ``[S, 1, out]``), for x W^T = x mu^T + ((x * eps_in) sigma^T) * eps_out without
          building W (acting and the target net: no gradient, and for one row or one pass two
          products cost less than building W).
        Without noise every mode is ``"mean"``."""
        if mode not in ("mean", "composed", "factorised"):
            raise ValueError(f"mode={mode!r}: 'mean', 'composed' or 'factorised'")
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

    def gn_features(self, obs: torch.Tensor) -> torch.Tensor:                # [..., obs] -> [..., K, F']
        """What the shared beam head reads per GN: GN k's observation entries, and with
        ``onehot_feature`` the one-hot of its observed strongest beam (F' = F + n_beams)."""
        g = obs[..., self.gn_index]                                             # [..., K, F]
        if self.onehot_feature is None:
            return g
        return torch.cat([g, beam_onehot(g[..., self.onehot_feature], self.n_beams)], dim=-1)

    def head_output(self, obs: torch.Tensor, weights, gn_features=None, beams: bool = True) -> torch.Tensor:
        """``[S, B, obs_dim]`` -> the flat head output ``[S, B, n_head]`` (V, the advantages,
        then for the shared beam head the K beam blocks), with ``weights`` from :meth:`weights`.
        ``gn_features``: :meth:`gn_features` of ``obs``, when the caller has them already;
        ``beams=False``: without the shared beam head's K blocks (``[S, B, n_head - K n_beams]``)."""
        h = F.relu(_linear(F.relu(_linear(obs, weights[0])), weights[1]))        # [S, B, H2]
        main = _linear(h, weights[2])
        if self.gn_index is None or not beams:
            return main
        S, B = obs.shape[:2]
        g = self.gn_features(obs) if gn_features is None else gn_features        # [S, B, K, F']
        g = g.reshape(S, B * self.gn_index.shape[0], -1).contiguous()            # [S, B*K, F']
        beam_out = _linear(F.relu(_linear(g, weights[3])), weights[4])            # [S, B*K, n_beams]
        return torch.cat([main, beam_out.reshape(S, B, -1)], dim=2)

    def beam_chunks(self, rows: torch.Tensor, chunk_seed: torch.Tensor, weights) -> torch.Tensor:
        """The shared beam head on chunks of GN feature rows: ``rows`` ``[T, C, F']``, chunk t
        a block of C rows of seed ``chunk_seed[t]`` (int64 ``[T]``) -> ``[T, C, n_beams]``.

        Each chunk is the plain product of its rows with its seed's weights (gathered per
        chunk), so a row's value depends on its chunk alone; in the backward, seed s's weight
        gradient is the sum of its own chunks' gradients, added chunk by chunk in order
        (``index_select``'s backward is a sequential ``index_add_``). Neither depends on how many
        chunks the other seeds of the stack have."""
        def pick(layer):
            return tuple(torch.index_select(p, 0, chunk_seed) for p in layer)
        return _linear(F.relu(_linear(rows, pick(weights[3]))), pick(weights[4]))

"""Replay buffers: a vectorised sum tree, proportional prioritised replay and uniform replay.

Transitions live in preallocated numpy arrays (no allocation per stored step); a sample is a
typed :class:`ReplaySamples` record of fresh arrays, which ``torch.from_numpy`` wraps without a
copy. Both buffers draw from a ``numpy.random.Generator`` they are given, never numpy's global
state.

Prioritised replay (Schaul et al. 2016, proportional variant): transition i is drawn with
probability P(i) = p_i / sum_j p_j, p_i = (|delta_i| + eps)^alpha; a new transition gets the
largest priority seen so far so it is replayed at least once soon. The minibatch is
stratified: the total mass is cut into ``batch_size`` equal segments and one prefix sum is
drawn uniformly in each. Importance weights w_i = (N P(i))^-beta are divided by their
maximum over the minibatch, so they only ever scale the loss down.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["SumTree", "ReplaySamples", "PrioritizedReplay", "UniformReplay"]


class SumTree:
    """Binary sum tree over ``capacity`` non-negative leaves, array-backed.

    ``tree[1]`` is the root; node i has children 2i and 2i+1; leaf j sits at ``size + j`` with
    ``size`` the capacity rounded up to a power of two (unused leaves hold 0). Batch
    operations loop over the tree depth only (about 17 levels for 100,000 leaves), never over
    the batch, and treat the levels of at most ``COARSE`` nodes as one: ``find`` searches the
    cumulative sums of that level (``np.searchsorted``) instead of descending to it, and
    ``update`` recomputes those levels whole with slices. Fewer numpy calls; every internal
    node is still the exact sum of its two children, recomputed, never accumulated.
    """

    COARSE = 2048
    """nodes of the coarse level (a power of two); smaller trees search their leaves directly"""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be >= 1")
        self.capacity = int(capacity)
        self._leaf0 = 1 << max(0, (self.capacity - 1).bit_length())   # first leaf's node index
        self._depth = self._leaf0.bit_length() - 1                     # levels below the root
        self._tree = np.zeros(2 * self._leaf0, dtype=np.float64)       # [2 * leaf0]
        self._pairs = self._tree.reshape(-1, 2)                        # [leaf0, 2]: children of node n
        self._coarse = min(self.COARSE, self._leaf0)                   # first node of the coarse level
        self._below = (self._leaf0 // self._coarse).bit_length() - 1   # levels from it to the leaves
        self._cumsum = np.zeros(self._coarse + 1)                      # [coarse + 1], 0 then cumsums

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self._tree[1])

    @property
    def max(self) -> float:
        """Largest leaf (O(capacity); not on the sampling path)."""
        return float(self._tree[self._leaf0:self._leaf0 + self.capacity].max())

    def __getitem__(self, indices: np.ndarray | int) -> np.ndarray | float:
        """Leaf value(s) at data index(es)."""
        return self._tree[self._leaf0 + np.asarray(indices)]

    def set(self, index: int, priority: float) -> None:
        """Set one leaf (the per-step path: plain Python over the depth, no array allocation)."""
        tree = self._tree
        node = self._leaf0 + index
        tree[node] = priority
        node >>= 1
        while node:
            tree[node] = tree[2 * node] + tree[2 * node + 1]
            node >>= 1

    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Set leaves ``indices`` ``[B]`` to ``priorities`` ``[B]`` (duplicates: the last wins)."""
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= self.capacity):
            raise IndexError(f"indices must lie in [0, {self.capacity}); "
                             f"got {indices.min()}..{indices.max()}")
        tree, pairs = self._tree, self._pairs
        nodes = indices + self._leaf0                                  # [B]
        tree[nodes] = priorities
        level = self._leaf0 >> 1                                       # first node of the parents' level
        # Parents are recomputed from their children, so duplicate indices are harmless. A level
        # of no more nodes than the batch or the coarse level is recomputed whole with one slice.
        while level > max(nodes.size, self._coarse >> 1):
            nodes >>= 1
            children = pairs[nodes]                                    # [B, 2]
            tree[nodes] = children[:, 0] + children[:, 1]
            level >>= 1
        while level:
            tree[level:2 * level] = tree[2 * level:4 * level:2] + tree[2 * level + 1:4 * level:2]
            level >>= 1

    def find(self, prefix_sums: np.ndarray) -> np.ndarray:
        """Data index i of each prefix sum v ``[B]``: the leaf with cumsum[i-1] <= v < cumsum[i]."""
        values = np.array(prefix_sums, dtype=np.float64)               # [B], a copy we consume
        # the coarse level: the node k with cum[k] <= v < cum[k + 1], cum[k] = sum of nodes < k
        coarse, cum = self._coarse, self._cumsum
        np.cumsum(self._tree[coarse:2 * coarse], out=cum[1:])
        k = np.searchsorted(cum[1:], values, side="right")             # [B]
        np.minimum(k, coarse - 1, out=k)                               # v >= total: the last node
        values -= cum[k]
        nodes = k + coarse                                             # [B]
        for _ in range(self._below):                                   # descend to the leaves
            nodes <<= 1                                                # left child
            left_sum = self._tree[nodes]                               # [B]
            go_right = values >= left_sum                              # [B] bool
            np.subtract(values, left_sum, out=values, where=go_right)
            nodes += go_right
        return nodes - self._leaf0


class ReplaySamples(NamedTuple):
    """One minibatch. B = batch size."""

    obs: np.ndarray
    """[B, obs_dim] float32"""
    actions: np.ndarray
    """[B, n_branches] int64"""
    rewards: np.ndarray
    """[B] float32"""
    next_obs: np.ndarray
    """[B, obs_dim] float32"""
    dones: np.ndarray
    """[B] float32, 1.0 where the episode terminated at next_obs"""
    weights: np.ndarray
    """[B] float32 importance weights (all ones for uniform replay)"""
    indices: np.ndarray
    """[B] int64 buffer slots, for ``update_priorities``"""
    gn_rewards: np.ndarray | None = None
    """[B, K] float32 per-GN rewards (buffers built with ``gn_rewards=K``), else None"""
    gn_mask: np.ndarray | None = None
    """[B, K] float32, 1 where GN k transmitted (stacked buffers built with ``gn_masks=True``)"""


class _Storage:
    """Circular preallocated transition storage shared by both buffers."""

    def __init__(self, capacity: int, obs_dim: int, n_branches: int, rng: np.random.Generator,
                 gn_rewards: int = 0) -> None:
        if capacity < 1:
            raise ValueError(f"capacity={capacity}: must be >= 1")
        if obs_dim < 1 or n_branches < 1:
            raise ValueError(f"obs_dim={obs_dim}, n_branches={n_branches}: must be >= 1")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng={rng!r}: must be a numpy.random.Generator")
        self.capacity = int(capacity)
        self.rng = rng
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)        # [C, obs_dim]
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)   # [C, obs_dim]
        self.actions = np.zeros((capacity, n_branches), dtype=np.int64)   # [C, n_branches]
        self.rewards = np.zeros(capacity, dtype=np.float32)               # [C]
        self.dones = np.zeros(capacity, dtype=np.float32)                 # [C]
        self.gn_rewards = np.zeros((capacity, gn_rewards), dtype=np.float32) if gn_rewards else None  # [C, K]
        self._pos = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def _write(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
               done: bool, gn_rewards: np.ndarray | None = None) -> int:
        i = self._pos
        if self.gn_rewards is not None:
            if gn_rewards is None or np.shape(gn_rewards) != self.gn_rewards.shape[1:]:
                raise ValueError(f"gn_rewards={gn_rewards!r}: this buffer stores "
                                 f"{self.gn_rewards.shape[1]} per-GN rewards per transition")
            self.gn_rewards[i] = gn_rewards
        self.obs[i] = obs
        self.actions[i] = action
        self.rewards[i] = reward
        self.next_obs[i] = next_obs
        self.dones[i] = float(done)
        self._pos = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)
        return i

    def _gather(self, indices: np.ndarray, weights: np.ndarray) -> ReplaySamples:
        return ReplaySamples(
            obs=self.obs[indices], actions=self.actions[indices], rewards=self.rewards[indices],
            next_obs=self.next_obs[indices], dones=self.dones[indices], weights=weights,
            indices=indices, gn_rewards=None if self.gn_rewards is None else self.gn_rewards[indices],
        )

    def _check_sample(self, batch_size: int) -> None:
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        if batch_size < 1:
            raise ValueError(f"batch_size={batch_size}: must be >= 1")


class UniformReplay(_Storage):
    """Uniform replay with replacement; ``sample`` returns unit weights."""

    def __init__(self, capacity: int, obs_dim: int, n_branches: int, *,
                 rng: np.random.Generator, gn_rewards: int = 0) -> None:
        super().__init__(capacity, obs_dim, n_branches, rng, gn_rewards)

    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
            done: bool, gn_rewards: np.ndarray | None = None) -> None:
        self._write(obs, action, reward, next_obs, done, gn_rewards)

    def sample(self, batch_size: int, beta: float = 1.0) -> ReplaySamples:
        """``batch_size`` transitions drawn uniformly with replacement (``beta`` is ignored)."""
        self._check_sample(batch_size)
        indices = self.rng.integers(0, self._size, size=batch_size)   # [B] int64
        return self._gather(indices, np.ones(batch_size, dtype=np.float32))

    def update_priorities(self, indices: np.ndarray, td_abs: np.ndarray) -> None:
        """No-op, so the agent's update reads the same for both buffers."""


class PrioritizedReplay(_Storage):
    """Proportional prioritised replay over a :class:`SumTree` (see the module docstring)."""

    def __init__(self, capacity: int, obs_dim: int, n_branches: int, alpha: float = 0.6, *,
                 rng: np.random.Generator, eps: float = 1e-6, gn_rewards: int = 0) -> None:
        super().__init__(capacity, obs_dim, n_branches, rng, gn_rewards)
        if not alpha >= 0:
            raise ValueError(f"alpha={alpha!r}: must be >= 0")
        if not eps >= 0:
            raise ValueError(f"eps={eps!r}: must be >= 0")
        self.alpha = float(alpha)
        self.eps = float(eps)
        self.tree = SumTree(capacity)
        self.max_priority = 1.0
        """largest p = (|delta| + eps)^alpha seen so far; given to every new transition"""

    def add(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray,
            done: bool, gn_rewards: np.ndarray | None = None) -> None:
        i = self._write(obs, action, reward, next_obs, done, gn_rewards)
        self.tree.set(i, self.max_priority)

    def sample(self, batch_size: int, beta: float = 1.0) -> ReplaySamples:
        """Stratified proportional sample with importance weights (N P(i))^-beta / max."""
        self._check_sample(batch_size)
        total = self.tree.total
        segment = total / batch_size
        prefix = (np.arange(batch_size) + self.rng.random(batch_size)) * segment   # [B]
        indices = self.tree.find(prefix)                               # [B]
        # Float rounding in the tree can walk past the last stored leaf; clamp to it.
        np.minimum(indices, self._size - 1, out=indices)
        probs = self.tree[indices] / total                             # [B] P(i)
        weights = (self._size * probs) ** (-beta)                      # [B]
        weights /= weights.max()
        return self._gather(indices, weights.astype(np.float32))

    def update_priorities(self, indices: np.ndarray, td_abs: np.ndarray) -> None:
        """Set p_i = (|delta_i| + eps)^alpha for the sampled ``indices`` ``[B]``."""
        priorities = (np.asarray(td_abs, dtype=np.float64) + self.eps) ** self.alpha   # [B]
        if not np.all(np.isfinite(priorities)):
            raise FloatingPointError(f"non-finite TD error in update_priorities: {td_abs!r}")
        self.tree.update(indices, priorities)
        self.max_priority = max(self.max_priority, float(priorities.max()))


# -- the seed-stacked buffers ---------------------------------------------------------------------

class StackedSumTree:
    """S sum trees of one capacity as the rows of one array ``[S, 2 * leaf0]``: the
    operations of :class:`SumTree`, element for element the same arithmetic, for every row at
    once (a row's numbers never depend on the other rows)."""

    def __init__(self, num_trees: int, capacity: int) -> None:
        if num_trees < 1:
            raise ValueError(f"num_trees={num_trees}: must be >= 1")
        self._one = SumTree(capacity)                                  # the shape constants
        self.capacity = self._one.capacity
        self._leaf0, self._coarse, self._below = self._one._leaf0, self._one._coarse, self._one._below
        self.S = int(num_trees)
        self._tree = np.zeros((self.S, 2 * self._leaf0))               # [S, 2 * leaf0]
        self._rows = np.arange(self.S)[:, None]                        # [S, 1]

    @property
    def total(self) -> np.ndarray:
        return self._tree[:, 1].copy()                                 # [S]

    def leaves(self, indices: np.ndarray) -> np.ndarray:
        """Leaf values at data indices ``[S, B]``."""
        return self._tree[self._rows, self._leaf0 + indices]

    def set(self, index: int, priorities: np.ndarray) -> None:
        """Leaf ``index`` of every tree to ``priorities`` ``[S]`` (the per-step path)."""
        tree = self._tree
        node = self._leaf0 + index
        tree[:, node] = priorities
        node >>= 1
        while node:
            tree[:, node] = tree[:, 2 * node] + tree[:, 2 * node + 1]
            node >>= 1

    def update(self, indices: np.ndarray, priorities: np.ndarray) -> None:
        """Per row s, leaves ``indices[s]`` to ``priorities[s]`` (``[S, B]``; duplicates: the
        last wins), parents recomputed level by level as in :meth:`SumTree.update`."""
        tree, rows = self._tree, self._rows
        nodes = np.asarray(indices, dtype=np.int64) + self._leaf0      # [S, B]
        tree[rows, nodes] = priorities
        level = self._leaf0 >> 1
        while level > max(nodes.shape[1], self._coarse >> 1):
            nodes >>= 1
            tree[rows, nodes] = tree[rows, 2 * nodes] + tree[rows, 2 * nodes + 1]
            level >>= 1
        while level:
            tree[:, level:2 * level] = tree[:, 2 * level:4 * level:2] + tree[:, 2 * level + 1:4 * level:2]
            level >>= 1

    def find(self, prefix_sums: np.ndarray) -> np.ndarray:
        """Per row, the data index of each prefix sum ``[S, B]`` (:meth:`SumTree.find`)."""
        values = np.array(prefix_sums, dtype=np.float64)               # [S, B]
        coarse = self._coarse
        cum = np.zeros((self.S, coarse + 1))
        np.cumsum(self._tree[:, coarse:2 * coarse], axis=1, out=cum[:, 1:])
        k = np.stack([np.searchsorted(cum[s, 1:], values[s], side="right") for s in range(self.S)])
        np.minimum(k, coarse - 1, out=k)
        values -= np.take_along_axis(cum, k, axis=1)
        nodes = k + coarse                                             # [S, B]
        for _ in range(self._below):
            nodes <<= 1
            left_sum = self._tree[self._rows, nodes]
            go_right = values >= left_sum
            np.subtract(values, left_sum, out=values, where=go_right)
            nodes += go_right
        return nodes - self._leaf0


class StackedReplay:
    """S replay buffers of one shape, stored as ``[S, C, ...]`` arrays and written in lockstep
    (every seed adds one transition per step, so all share the write position).

    Seed s draws its minibatch from its own generator ``rngs[s]``, with the arithmetic of
    :class:`PrioritizedReplay` (``prioritized=True``: stratified proportional sampling over a
    :class:`StackedSumTree` row, importance weights (N P(i))^-beta over the row's maximum, new
    transitions at the row's largest priority) or :class:`UniformReplay`; ``tests/test_stacked.py``
    checks that one row draws what the single buffer draws. ``sample`` returns a
    :class:`ReplaySamples` whose arrays carry the leading seed axis (``[S, B, ...]``)."""

    def __init__(self, capacity: int, obs_dim: int, n_branches: int, rngs, *, prioritized: bool,
                 alpha: float = 0.6, eps: float = 1e-6, gn_rewards: int = 0, gn_masks: bool = False) -> None:
        self.rngs = list(rngs)
        S = len(self.rngs)
        if S < 1 or capacity < 1:
            raise ValueError(f"StackedReplay: need >= 1 generator and capacity >= 1 (got {S}, {capacity})")
        self.S, self.capacity = S, int(capacity)
        self.obs = np.zeros((S, capacity, obs_dim), dtype=np.float32)        # [S, C, obs_dim]
        self.next_obs = np.zeros((S, capacity, obs_dim), dtype=np.float32)
        self.actions = np.zeros((S, capacity, n_branches), dtype=np.int64)   # [S, C, nb]
        self.rewards = np.zeros((S, capacity), dtype=np.float32)             # [S, C]
        self.dones = np.zeros((S, capacity), dtype=np.float32)
        self.gn_rewards = np.zeros((S, capacity, gn_rewards), dtype=np.float32) if gn_rewards else None
        self.gn_mask = np.zeros((S, capacity, gn_rewards), dtype=np.float32) if gn_rewards and gn_masks else None
        self.prioritized = prioritized
        self.alpha, self.eps = float(alpha), float(eps)
        self.tree = StackedSumTree(S, capacity) if prioritized else None
        self.max_priority = np.ones(S)                                       # [S]
        self._rows = np.arange(S)[:, None]
        self._pos = 0
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def add(self, obs, actions, rewards, next_obs, done: bool, gn_rewards=None, gn_mask=None) -> None:
        i = self._pos
        if self.gn_mask is not None:
            self.gn_mask[:, i] = gn_mask
        self.obs[:, i], self.next_obs[:, i] = obs, next_obs
        self.actions[:, i], self.rewards[:, i], self.dones[:, i] = actions, rewards, float(done)
        if self.gn_rewards is not None:
            self.gn_rewards[:, i] = gn_rewards
        if self.prioritized:
            self.tree.set(i, self.max_priority)
        self._pos = (i + 1) % self.capacity
        self._size = min(self._size + 1, self.capacity)

    def sample(self, batch_size: int, beta: float = 1.0) -> ReplaySamples:
        if self._size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        B = int(batch_size)
        if self.prioritized:
            total = self.tree.total                                          # [S]
            segment = total / B
            draws = np.stack([rng.random(B) for rng in self.rngs])           # [S, B], seed by seed
            indices = self.tree.find((np.arange(B) + draws) * segment[:, None])
            np.minimum(indices, self._size - 1, out=indices)
            probs = self.tree.leaves(indices) / total[:, None]               # [S, B] P(i)
            weights = (self._size * probs) ** (-beta)
            weights /= weights.max(axis=1, keepdims=True)
            weights = weights.astype(np.float32)
        else:
            indices = np.stack([rng.integers(0, self._size, size=B) for rng in self.rngs])
            weights = np.ones((self.S, B), dtype=np.float32)
        r = self._rows
        return ReplaySamples(
            obs=self.obs[r, indices], actions=self.actions[r, indices], rewards=self.rewards[r, indices],
            next_obs=self.next_obs[r, indices], dones=self.dones[r, indices], weights=weights,
            indices=indices, gn_rewards=None if self.gn_rewards is None else self.gn_rewards[r, indices],
            gn_mask=None if self.gn_mask is None else self.gn_mask[r, indices])

    def update_priorities(self, indices: np.ndarray, td_abs: np.ndarray) -> None:
        """p = (|delta| + eps)^alpha for the sampled ``indices`` ``[S, B]`` (no-op when uniform)."""
        if not self.prioritized:
            return
        priorities = (np.asarray(td_abs, dtype=np.float64) + self.eps) ** self.alpha
        if not np.all(np.isfinite(priorities)):
            raise FloatingPointError("non-finite TD error in update_priorities")
        self.tree.update(indices, priorities)
        np.maximum(self.max_priority, priorities.max(axis=1), out=self.max_priority)

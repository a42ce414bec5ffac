"""Replay for S seeds at once: S buffers of one shape, stored as ``[S, C, ...]`` arrays and written
in lockstep, each seed sampling from its own ``numpy.random.Generator``, never numpy's global
state. A sample is a typed :class:`ReplaySamples` record of fresh arrays, which
``torch.from_numpy`` wraps without a copy.

Prioritised replay (Schaul et al. 2016, proportional variant): transition i is drawn with
probability P(i) = p_i / sum_j p_j, p_i = (|delta_i| + eps)^alpha; a new transition gets the
largest priority seen so far so it is replayed at least once soon. The minibatch is
stratified: the total mass is cut into ``batch_size`` equal segments and one prefix sum is
drawn uniformly in each. Importance weights w_i = (N P(i))^-beta are divided by their
maximum over the minibatch, so they only ever scale the loss down. Uniform replay draws with
replacement and returns unit weights.

A seed's numbers never depend on the other rows: every operation is elementwise over rows or
loops over them, with the same arithmetic for every row.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..config import check_count

__all__ = ["ReplaySamples", "StackedSumTree", "StackedReplay"]


class ReplaySamples(NamedTuple):
    """One minibatch per seed. S = seeds, B = batch size."""

    obs: np.ndarray
    """[S, B, obs_dim] float32"""
    actions: np.ndarray
    """[S, B, n_branches] int64"""
    rewards: np.ndarray
    """[S, B] float32"""
    next_obs: np.ndarray
    """[S, B, obs_dim] float32"""
    dones: np.ndarray
    """[S, B] float32, 1.0 where the episode terminated at next_obs"""
    weights: np.ndarray
    """[S, B] float32 importance weights (all ones for uniform replay)"""
    indices: np.ndarray
    """[S, B] int64 buffer slots, for ``update_priorities``"""
    gn_rewards: np.ndarray | None = None
    """[S, B, K] float32 per-GN rewards (buffers built with ``gn_rewards=K``), else None"""
    gn_mask: np.ndarray | None = None
    """[S, B, K] float32, 1 where GN k transmitted (buffers built with ``gn_masks=True``), else None"""


class StackedSumTree:
    """S binary sum trees over ``capacity`` non-negative leaves each, the rows of one array
    ``[S, 2 * leaf0]``.

    In a row, node 1 is the root, node i has children 2i and 2i + 1, and leaf j sits at
    ``leaf0 + j`` with ``leaf0`` the capacity rounded up to a power of two (unused leaves hold
    0). Batch operations loop over the tree depth only (about 17 levels for 100,000 leaves),
    never over the batch, and treat the levels of at most ``COARSE`` nodes as one: ``find``
    searches the cumulative sums of that level (``np.searchsorted``) instead of descending to
    it, and ``update`` recomputes those levels whole with slices. Every internal node is the
    exact sum of its two children, recomputed, never accumulated.
    """

    COARSE = 2048
    """nodes of the coarse level (a power of two); smaller trees search their leaves directly"""

    def __init__(self, num_trees: int, capacity: int) -> None:
        self.S = check_count("num_trees", num_trees, 1)
        self.capacity = check_count("capacity", capacity, 1)
        self._leaf0 = 1 << max(0, (self.capacity - 1).bit_length())   # first leaf's node index
        self._coarse = min(self.COARSE, self._leaf0)                   # first node of the coarse level
        self._below = (self._leaf0 // self._coarse).bit_length() - 1   # levels from it to the leaves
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
        last wins), parents recomputed from their children level by level (a level of no more
        nodes than the batch or the coarse level whole, with one slice)."""
        indices = np.asarray(indices, dtype=np.int64)
        if indices.size and (indices.min() < 0 or indices.max() >= self.capacity):
            raise IndexError(f"indices must lie in [0, {self.capacity}); got {indices.min()}..{indices.max()}")
        tree, rows = self._tree, self._rows
        nodes = indices + self._leaf0                                  # [S, B]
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
        """Per row, the data index i of each prefix sum v ``[S, B]``: the leaf with
        cumsum[i-1] <= v < cumsum[i] (float rounding can carry a v near the total past the last
        stored leaf: ``StackedReplay.sample`` clamps to it)."""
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

    Seed s draws its minibatch from its own generator ``rngs[s]``: ``prioritized=True``,
    stratified proportional sampling over row s of a :class:`StackedSumTree`, importance
    weights (N P(i))^-beta over the row's maximum, new transitions at the row's largest
    priority; otherwise uniform with replacement. ``sample`` returns a :class:`ReplaySamples`
    whose arrays carry the leading seed axis (``[S, B, ...]``)."""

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

    def copy_row(self, source: StackedReplay, s: int) -> None:
        """Hold what row ``s`` of ``source`` (a buffer of the same capacity) holds, in this
        buffer's first row: its transitions, priorities and write position."""
        n = len(source)
        for name in ("obs", "next_obs", "actions", "rewards", "dones", "gn_rewards", "gn_mask"):
            mine = getattr(self, name)
            if mine is not None:
                mine[0, :n] = getattr(source, name)[s, :n]
        self._size, self._pos = n, source._pos
        if self.prioritized:
            self.tree._tree[0] = source.tree._tree[s]
            self.max_priority[0] = source.max_priority[s]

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

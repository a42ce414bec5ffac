"""SumTree, prioritised and uniform replay: hand-computable sampling, weights, storage."""

import numpy as np
import pytest

from uavdc.agents.replay import PrioritizedReplay, ReplaySamples, SumTree, UniformReplay


def tree_1234(capacity=4):
    tree = SumTree(capacity)
    tree.update(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    return tree


@pytest.mark.parametrize("capacity", [4, 5, 13])
def test_find_on_exact_prefix_sums(capacity):
    tree = tree_1234(capacity)
    # cumsum = [1, 3, 6, 10]: v in [cumsum[i-1], cumsum[i]) maps to i
    prefix = np.array([0.0, 0.5, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99])
    np.testing.assert_array_equal(tree.find(prefix), [0, 0, 1, 1, 2, 2, 3, 3])


def test_totals_follow_updates():
    tree = tree_1234(5)
    assert tree.total == 10.0 and tree.max == 4.0
    tree.update(np.array([1]), np.array([5.0]))
    assert tree.total == 13.0 and tree.max == 5.0
    tree.update(np.array([0, 3, 0]), np.array([7.0, 0.0, 2.0]))   # duplicate index: last wins
    assert tree.total == 2.0 + 5.0 + 3.0 + 0.0
    tree.set(4, 1.5)
    assert tree.total == 11.5
    np.testing.assert_array_equal(tree[np.arange(5)], [2.0, 5.0, 3.0, 0.0, 1.5])


def test_proportional_frequencies():
    tree = tree_1234(6)
    rng = np.random.default_rng(0)
    draws = tree.find(rng.random(200_000) * tree.total)
    freq = np.bincount(draws, minlength=6) / draws.size
    np.testing.assert_allclose(freq, [0.1, 0.2, 0.3, 0.4, 0.0, 0.0], atol=0.005)


def fill(buffer, n, obs_dim=3, n_branches=2):
    for i in range(n):
        buffer.add(np.full(obs_dim, i), np.arange(n_branches) + i, float(i), np.full(obs_dim, i + 0.5),
                   i % 2 == 1)


def per_1234(alpha=1.0):
    buffer = PrioritizedReplay(8, 3, 2, alpha=alpha, rng=np.random.default_rng(0), eps=0.0)
    fill(buffer, 4)
    buffer.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    return buffer


def test_prioritized_sampling_frequencies():
    buffer = per_1234()
    counts = np.zeros(4)
    for _ in range(5000):
        np.add.at(counts, buffer.sample(8, beta=0.4).indices, 1)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4], atol=0.01)


def test_importance_weights_hand_case():
    buffer = per_1234()
    beta = 0.5
    batch = buffer.sample(8, beta=beta)
    probs = np.array([0.1, 0.2, 0.3, 0.4])
    raw = (4 * probs[batch.indices]) ** -beta               # (N P(i))^-beta
    np.testing.assert_allclose(batch.weights, raw / raw.max(), rtol=1e-6)
    # beta = 1 and a batch that holds index 0: w_i = p_0 / p_i
    batch = buffer.sample(8, beta=1.0)
    if 0 in batch.indices:
        np.testing.assert_allclose(batch.weights, 1.0 / (batch.indices + 1), rtol=1e-6)


def test_alpha_and_eps_shape_the_priorities():
    buffer = PrioritizedReplay(4, 3, 2, alpha=0.5, rng=np.random.default_rng(0), eps=0.25)
    fill(buffer, 2)
    buffer.update_priorities(np.array([0, 1]), np.array([0.0, 8.75]))
    np.testing.assert_allclose(buffer.tree[np.arange(2)], [0.5, 3.0])


def test_new_transitions_get_the_max_priority():
    buffer = per_1234()
    assert buffer.max_priority == 4.0
    buffer.update_priorities(np.array([0]), np.array([0.5]))
    fill(buffer, 1)                                         # slot 4
    assert buffer.tree[4] == 4.0
    assert np.isclose(buffer.tree.total, 0.5 + 2 + 3 + 4 + 4)


def test_samples_carry_the_stored_transitions():
    buffer = per_1234()
    batch = buffer.sample(16, beta=0.4)
    assert isinstance(batch, ReplaySamples)
    i = batch.indices
    assert batch.obs.dtype == np.float32 and batch.obs.shape == (16, 3)
    assert batch.actions.dtype == np.int64 and batch.actions.shape == (16, 2)
    np.testing.assert_array_equal(batch.obs[:, 0], i)
    np.testing.assert_array_equal(batch.next_obs[:, 0], i + 0.5)
    np.testing.assert_array_equal(batch.actions[:, 1], i + 1)
    np.testing.assert_array_equal(batch.rewards, i)
    np.testing.assert_array_equal(batch.dones, i % 2)
    assert batch.weights.dtype == np.float32


def test_circular_overwrite():
    buffer = UniformReplay(3, 3, 2, rng=np.random.default_rng(0))
    fill(buffer, 5)
    assert len(buffer) == 3
    np.testing.assert_array_equal(np.sort(buffer.rewards), [2, 3, 4])


def test_uniform_replay():
    a = UniformReplay(10, 3, 2, rng=np.random.default_rng(1))
    b = UniformReplay(10, 3, 2, rng=np.random.default_rng(1))
    fill(a, 6)
    fill(b, 6)
    state = np.random.get_state()
    sa, sb = a.sample(32), b.sample(32)
    assert np.random.get_state()[1].tolist() == state[1].tolist()     # no global numpy RNG
    np.testing.assert_array_equal(sa.indices, sb.indices)
    assert sa.indices.min() >= 0 and sa.indices.max() < 6
    np.testing.assert_array_equal(sa.weights, np.ones(32, dtype=np.float32))


def test_empty_buffer_cannot_sample():
    with pytest.raises(ValueError, match="empty"):
        PrioritizedReplay(4, 3, 2, rng=np.random.default_rng(0)).sample(2)


@pytest.mark.parametrize("capacity", [1000, 20_000])       # 20,000: above the coarse level
def test_tree_matches_brute_force_on_random_updates(capacity):
    rng = np.random.default_rng(0)
    tree, leaves = SumTree(capacity), np.zeros(capacity)
    for batch in (1, 7, 64, 300):
        for _ in range(5):
            idx = rng.integers(0, capacity, batch)
            prio = rng.random(batch)
            tree.update(idx, prio)
            leaves[idx] = prio                        # numpy fancy assignment: last duplicate wins
    np.testing.assert_allclose(tree.total, leaves.sum())
    cumsum = np.cumsum(leaves)
    prefix = rng.random(500) * cumsum[-1] * (1 - 1e-9)
    np.testing.assert_array_equal(tree.find(prefix), np.searchsorted(cumsum, prefix, side="right"))


def test_internal_nodes_are_exact_sums_of_their_children():
    rng = np.random.default_rng(1)
    tree = SumTree(20_000)                                    # fancy-indexed and sliced levels
    for batch in (1, 64, 64, 500):
        tree.update(rng.integers(0, 20_000, batch), rng.random(batch))
    tree.set(19_999, 0.25)
    t = tree._tree
    np.testing.assert_array_equal(t[1:tree._leaf0], t[2:2 * tree._leaf0:2] + t[3:2 * tree._leaf0:2])


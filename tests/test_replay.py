"""StackedSumTree and StackedReplay: hand-computable sampling, weights, storage; a row's draws
never depend on the other rows."""

import numpy as np
import pytest

from uavdc.agents.replay import ReplaySamples, StackedReplay, StackedSumTree


def tree_1234(capacity=4, rows=1):
    tree = StackedSumTree(rows, capacity)
    tree.update(np.tile(np.arange(4), (rows, 1)), np.tile([1.0, 2.0, 3.0, 4.0], (rows, 1)))
    return tree


@pytest.mark.parametrize("capacity", [4, 5, 13])
def test_find_on_exact_prefix_sums(capacity):
    tree = tree_1234(capacity)
    # cumsum = [1, 3, 6, 10]: v in [cumsum[i-1], cumsum[i]) maps to i
    prefix = np.array([[0.0, 0.5, 1.0, 2.99, 3.0, 5.99, 6.0, 9.99]])
    np.testing.assert_array_equal(tree.find(prefix), [[0, 0, 1, 1, 2, 2, 3, 3]])


def test_totals_follow_updates_row_by_row():
    tree = tree_1234(5, rows=2)
    assert tree.total.tolist() == [10.0, 10.0]
    tree.update(np.array([[1], [0]]), np.array([[5.0], [0.0]]))
    assert tree.total.tolist() == [13.0, 9.0]
    tree.update(np.array([[0, 3, 0], [1, 1, 1]]), np.array([[7.0, 0.0, 2.0], [1.0, 1.0, 1.0]]))  # last wins
    assert tree.total.tolist() == [2.0 + 5.0 + 3.0 + 0.0, 0.0 + 1.0 + 3.0 + 4.0]
    tree.set(4, np.array([1.5, 0.5]))
    assert tree.total.tolist() == [11.5, 8.5]
    np.testing.assert_array_equal(tree.leaves(np.tile(np.arange(5), (2, 1)))[0], [2.0, 5.0, 3.0, 0.0, 1.5])
    with pytest.raises(IndexError, match="indices"):
        tree.update(np.array([[5], [0]]), np.array([[1.0], [1.0]]))


def test_proportional_frequencies():
    tree = tree_1234(6)
    draws = tree.find(np.random.default_rng(0).random((1, 200_000)) * tree.total[0])[0]
    freq = np.bincount(draws, minlength=6) / draws.size
    np.testing.assert_allclose(freq, [0.1, 0.2, 0.3, 0.4, 0.0, 0.0], atol=0.005)


def fill(buffer, n, obs_dim=3, n_branches=2):
    S = buffer.S
    for i in range(n):
        buffer.add(np.full((S, obs_dim), i), np.tile(np.arange(n_branches) + i, (S, 1)), np.full(S, float(i)),
                   np.full((S, obs_dim), i + 0.5), i % 2 == 1)


def per_1234(alpha=1.0, eps=0.0):
    buffer = StackedReplay(8, 3, 2, [np.random.default_rng(0)], prioritized=True, alpha=alpha, eps=eps)
    fill(buffer, 4)
    buffer.update_priorities(np.arange(4)[None], np.array([[1.0, 2.0, 3.0, 4.0]]))
    return buffer


def test_prioritized_sampling_frequencies():
    buffer = per_1234()
    counts = np.zeros(4)
    for _ in range(5000):
        np.add.at(counts, buffer.sample(8, beta=0.4).indices[0], 1)
    np.testing.assert_allclose(counts / counts.sum(), [0.1, 0.2, 0.3, 0.4], atol=0.01)


def test_importance_weights_hand_case():
    buffer = per_1234()
    beta = 0.5
    batch = buffer.sample(8, beta=beta)
    probs = np.array([0.1, 0.2, 0.3, 0.4])
    raw = (4 * probs[batch.indices[0]]) ** -beta               # (N P(i))^-beta
    np.testing.assert_allclose(batch.weights[0], raw / raw.max(), rtol=1e-6)
    for _ in range(20):                                         # beta = 1, index 0 drawn: w_i = p_0 / p_i
        batch = buffer.sample(8, beta=1.0)
        if 0 in batch.indices[0]:
            np.testing.assert_allclose(batch.weights[0], 1.0 / (batch.indices[0] + 1), rtol=1e-6)
            break
    else:
        pytest.fail("index 0 never drawn")


def test_alpha_and_eps_shape_the_priorities():
    buffer = StackedReplay(4, 3, 2, [np.random.default_rng(0)], prioritized=True, alpha=0.5, eps=0.25)
    fill(buffer, 2)
    buffer.update_priorities(np.array([[0, 1]]), np.array([[0.0, 8.75]]))
    np.testing.assert_allclose(buffer.tree.leaves(np.array([[0, 1]]))[0], [0.5, 3.0])
    with pytest.raises(FloatingPointError, match="non-finite"):
        buffer.update_priorities(np.array([[0]]), np.array([[np.nan]]))


def test_new_transitions_get_the_max_priority():
    buffer = per_1234()
    assert buffer.max_priority.tolist() == [4.0]
    buffer.update_priorities(np.array([[0]]), np.array([[0.5]]))
    fill(buffer, 1)                                         # slot 4
    assert buffer.tree.leaves(np.array([[4]]))[0, 0] == 4.0
    assert np.isclose(buffer.tree.total[0], 0.5 + 2 + 3 + 4 + 4)


def test_samples_carry_the_stored_transitions():
    buffer = per_1234()
    batch = buffer.sample(16, beta=0.4)
    assert isinstance(batch, ReplaySamples)
    i = batch.indices[0]
    assert batch.obs.dtype == np.float32 and batch.obs.shape == (1, 16, 3)
    assert batch.actions.dtype == np.int64 and batch.actions.shape == (1, 16, 2)
    np.testing.assert_array_equal(batch.obs[0, :, 0], i)
    np.testing.assert_array_equal(batch.next_obs[0, :, 0], i + 0.5)
    np.testing.assert_array_equal(batch.actions[0, :, 1], i + 1)
    np.testing.assert_array_equal(batch.rewards[0], i)
    np.testing.assert_array_equal(batch.dones[0], i % 2)
    assert batch.weights.dtype == np.float32


def test_circular_overwrite():
    buffer = StackedReplay(3, 3, 2, [np.random.default_rng(0)], prioritized=False)
    fill(buffer, 5)
    assert len(buffer) == 3
    np.testing.assert_array_equal(np.sort(buffer.rewards[0]), [2, 3, 4])


def test_uniform_replay():
    a = StackedReplay(10, 3, 2, [np.random.default_rng(1)], prioritized=False)
    b = StackedReplay(10, 3, 2, [np.random.default_rng(1)], prioritized=False)
    fill(a, 6)
    fill(b, 6)
    state = np.random.get_state()
    sa, sb = a.sample(32), b.sample(32)
    assert np.random.get_state()[1].tolist() == state[1].tolist()     # no global numpy RNG
    np.testing.assert_array_equal(sa.indices, sb.indices)
    assert sa.indices.min() >= 0 and sa.indices.max() < 6
    np.testing.assert_array_equal(sa.weights, np.ones((1, 32), dtype=np.float32))
    a.update_priorities(sa.indices, np.ones((1, 32)))                 # a no-op without priorities


def test_empty_buffer_cannot_sample():
    with pytest.raises(ValueError, match="empty"):
        StackedReplay(4, 3, 2, [np.random.default_rng(0)], prioritized=True).sample(2)


@pytest.mark.parametrize("prioritized", [True, False])
def test_one_row_draws_what_it_draws_alone(prioritized):
    """Row 1 of a stack of two, given row-1 transitions and TD errors, draws the indices and
    weights a buffer of that row alone draws (same generator)."""
    alone = StackedReplay(5000, 7, 3, [np.random.default_rng(3)], prioritized=prioritized)
    stacked = StackedReplay(5000, 7, 3, [np.random.default_rng(9), np.random.default_rng(3)],
                            prioritized=prioritized)
    g = np.random.default_rng(0)
    for t in range(1500):
        o, n = g.random(7).astype(np.float32), g.random(7).astype(np.float32)
        a, r = g.integers(0, 3, 3), g.random()
        alone.add(o[None], a[None], np.array([r]), n[None], False)
        stacked.add(np.stack([n, o]), np.stack([a, a]), np.array([0.5, r]), np.stack([o, n]), False)
        if t > 50:
            b1, b2 = alone.sample(32, 0.5), stacked.sample(32, 0.5)
            assert np.array_equal(b1.indices[0], b2.indices[1]) and np.array_equal(b1.weights[0], b2.weights[1])
            assert np.array_equal(b1.obs[0], b2.obs[1]) and np.array_equal(b1.rewards[0], b2.rewards[1])
            td = g.random((2, 32)) * 3
            alone.update_priorities(b1.indices, td[1:])
            stacked.update_priorities(b2.indices, td)


@pytest.mark.parametrize("capacity", [1000, 20_000])       # 20,000: above the coarse level
def test_tree_matches_brute_force_on_random_updates(capacity):
    rng = np.random.default_rng(0)
    tree, leaves = StackedSumTree(2, capacity), np.zeros((2, capacity))
    for batch in (1, 7, 64, 300):
        for _ in range(5):
            idx = rng.integers(0, capacity, (2, batch))
            prio = rng.random((2, batch))
            tree.update(idx, prio)
            for s in range(2):
                leaves[s, idx[s]] = prio[s]            # numpy fancy assignment: last duplicate wins
    np.testing.assert_allclose(tree.total, leaves.sum(1))
    for s in range(2):
        cumsum = np.cumsum(leaves[s])
        prefix = rng.random(500) * cumsum[-1] * (1 - 1e-9)
        found = tree.find(np.stack([prefix, prefix * 0]) if s == 0 else np.stack([prefix * 0, prefix]))[s]
        np.testing.assert_array_equal(found, np.searchsorted(cumsum, prefix, side="right"))


def test_internal_nodes_are_exact_sums_of_their_children():
    rng = np.random.default_rng(1)
    tree = StackedSumTree(2, 20_000)                          # fancy-indexed and sliced levels
    for batch in (1, 64, 64, 500):
        tree.update(rng.integers(0, 20_000, (2, batch)), rng.random((2, batch)))
    tree.set(19_999, np.array([0.25, 0.5]))
    t, leaf0 = tree._tree, tree._leaf0
    np.testing.assert_array_equal(t[:, 1:leaf0], t[:, 2:2 * leaf0:2] + t[:, 3:2 * leaf0:2])


def test_copy_row_holds_the_rows_transitions_and_priorities():
    source = StackedReplay(8, 3, 2, [np.random.default_rng(0), np.random.default_rng(1)], prioritized=True)
    fill(source, 5)
    source.update_priorities(np.array([[0, 1], [2, 3]]), np.array([[1.0, 2.0], [3.0, 4.0]]))
    one = StackedReplay(8, 3, 2, [np.random.default_rng(1)], prioritized=True)
    one.copy_row(source, 1)
    assert len(one) == 5 and one.max_priority[0] == source.max_priority[1]
    np.testing.assert_array_equal(one.obs[0], source.obs[1])
    np.testing.assert_array_equal(one.tree._tree[0], source.tree._tree[1])

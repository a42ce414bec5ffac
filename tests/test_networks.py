"""NoisyLinear and BranchingQNetwork: noise, determinism, dueling aggregation, padding."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from uavdc.agents.networks import BranchingQNetwork, NoisyLinear, _scaled_noise

SIZES = [5, 8, 5, 5, 3]


def gen(seed=0):
    return torch.Generator().manual_seed(seed)


# -- NoisyLinear ---------------------------------------------------------------------------
def test_noisy_init_ranges():
    layer = NoisyLinear(16, 4, sigma0=0.5, generator=gen())
    bound = 1 / math.sqrt(16)
    assert layer.weight_mu.abs().max() <= bound and layer.bias_mu.abs().max() <= bound
    assert torch.allclose(layer.weight_sigma, torch.full((4, 16), 0.5 * bound))
    assert torch.allclose(layer.bias_sigma, torch.full((4,), 0.5 * bound))


def test_noise_is_sign_sqrt_of_a_gaussian():
    z = torch.randn(1000, generator=gen(4))
    torch.testing.assert_close(_scaled_noise(1000, gen(4)), z.sign() * z.abs().sqrt())
    eps = NoisyLinear(2000, 1, generator=gen()).epsilon_in
    assert 0.9 < (eps ** 4).mean() < 1.1                      # E[f(z)^4] = E[z^2] = 1
    assert (eps.abs() < 0.5).float().mean() > 0.1             # not just +-1


def test_noise_is_factorised():
    layer = NoisyLinear(7, 3, generator=gen())
    assert layer.epsilon_in.shape == (7,)
    assert layer.epsilon_out.shape == (3,)
    assert torch.equal(layer.weight_epsilon, torch.outer(layer.epsilon_out, layer.epsilon_in))


def test_noisy_eval_mode_uses_means_only():
    layer = NoisyLinear(6, 4, generator=gen()).eval()
    x = torch.randn(5, 6, generator=gen(1))
    y1 = layer(x)
    layer.reset_noise()
    y2 = layer(x)
    assert torch.equal(y1, y2)
    assert torch.allclose(y1, F.linear(x, layer.weight_mu, layer.bias_mu))


def test_noisy_train_mode_is_noisy():
    layer = NoisyLinear(6, 4, generator=gen())
    x = torch.randn(5, 6, generator=gen(1))
    y1 = layer(x)
    assert torch.equal(y1, layer(x))                   # same noise until resampled
    layer.reset_noise()
    y2 = layer(x)
    assert not torch.allclose(y1, y2)
    assert not torch.allclose(y1, layer.eval()(x))
    w = layer.weight_mu + layer.weight_sigma * torch.outer(layer.epsilon_out, layer.epsilon_in)
    b = layer.bias_mu + layer.bias_sigma * layer.epsilon_out
    assert torch.allclose(layer.train()(x), F.linear(x, w, b))


def test_noise_comes_from_the_generator_not_global_rng():
    a, b = NoisyLinear(5, 3, generator=gen(7)), NoisyLinear(5, 3, generator=gen(7))
    state = torch.get_rng_state()
    a.reset_noise()
    b.reset_noise()
    assert torch.equal(torch.get_rng_state(), state)
    for (name, pa), (_, pb) in zip(a.state_dict().items(), b.state_dict().items()):
        assert torch.equal(pa, pb), name


def test_noisy_gradients_reach_mu_and_sigma():
    layer = NoisyLinear(4, 2, generator=gen())
    layer(torch.ones(3, 4)).sum().backward()
    assert layer.weight_mu.grad is not None and layer.weight_sigma.grad is not None
    # d/d sigma_ij = eps_ij * d/d mu_ij for the factorised noise
    assert torch.allclose(layer.weight_sigma.grad, layer.weight_mu.grad * layer.weight_epsilon)


# -- BranchingQNetwork ---------------------------------------------------------------------
@pytest.mark.parametrize("dueling", [True, False])
@pytest.mark.parametrize("noisy", [True, False])
def test_output_shape_and_padding(dueling, noisy):
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), dueling=dueling, noisy=noisy, generator=gen())
    q = net(torch.randn(4, 10, generator=gen(1)))
    assert q.shape == (4, len(SIZES), max(SIZES))
    for b, n in enumerate(SIZES):
        assert torch.isfinite(q[:, b, :n]).all()
        assert torch.isneginf(q[:, b, n:]).all()
    assert (q.argmax(2) < torch.tensor(SIZES)).all()


def test_dueling_mean_over_actions_equals_value():
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), dueling=True, generator=gen())
    x = torch.randn(6, 10, generator=gen(1))
    q = net(x)
    value, adv = net.value_and_advantages(x)
    for b, n in enumerate(SIZES):
        assert torch.allclose(q[:, b, :n].mean(1), value, atol=1e-5)
        expected = value[:, None] + adv[:, b, :n] - adv[:, b, :n].mean(1, keepdim=True)
        assert torch.allclose(q[:, b, :n], expected, atol=1e-5)


@pytest.mark.parametrize("dueling", [True, False])
def test_forward_pair_matches_forward(dueling):
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), dueling=dueling, noisy=True, generator=gen())
    obs, next_obs = torch.randn(6, 10, generator=gen(1)), torch.randn(4, 10, generator=gen(2))
    actions = torch.stack([torch.randint(0, n, (6,), generator=gen(3)) for n in SIZES], 1)  # [6, nb]
    q_taken, q_next = net.forward_pair(obs, actions, next_obs)
    expected = net(obs).gather(2, actions.unsqueeze(2)).squeeze(2)
    torch.testing.assert_close(q_taken, expected)
    torch.testing.assert_close(q_next, net(next_obs))
    assert q_taken.requires_grad and not q_next.requires_grad


def test_plain_heads_are_the_head_outputs():
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), dueling=False, generator=gen())
    x = torch.randn(3, 10, generator=gen(1))
    flat = net.head(F.relu(net.fc2(F.relu(net.fc1(x)))))
    assert torch.allclose(net(x)[:, net.action_mask], flat)


def test_noisy_network_layers_and_eval_determinism():
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), noisy=True, generator=gen())
    assert all(isinstance(m, NoisyLinear) for m in (net.fc1, net.fc2, net.head))
    assert len(net.sigma_parameters()) == 6
    x = torch.randn(3, 10, generator=gen(1))
    train_q = net(x)
    net.reset_noise()
    assert not torch.allclose(train_q[torch.isfinite(train_q)], net(x)[torch.isfinite(train_q)])
    net.eval()
    q1 = net(x)
    net.reset_noise()
    assert torch.equal(q1, net(x))


def test_same_generator_seed_same_network():
    a = BranchingQNetwork(10, SIZES, hidden=(16, 16), noisy=True, generator=gen(3))
    b = BranchingQNetwork(10, SIZES, hidden=(16, 16), noisy=True, generator=gen(3))
    x = torch.randn(3, 10)
    assert torch.equal(a(x), b(x))


def test_gradients_finite_through_padding():
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), generator=gen())
    q = net(torch.randn(4, 10, generator=gen(1)))
    actions = torch.zeros(4, len(SIZES), 1, dtype=torch.int64)
    q.gather(2, actions).sum().backward()
    assert all(torch.isfinite(p.grad).all() for p in net.parameters())


def test_bad_arguments():
    with pytest.raises(ValueError, match="branch_sizes"):
        BranchingQNetwork(10, [])
    with pytest.raises(ValueError, match="branch_sizes"):
        BranchingQNetwork(10, [3, 0])


# -- the agents' fast paths ------------------------------------------------------------------
def pairs(weights):
    return list(zip(weights[0::2], weights[1::2]))


def test_noise_is_one_buffer_viewed_by_the_layers():
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), noisy=True, generator=gen())
    before = [m.epsilon_in.clone() for m in net.layers]
    net.reset_noise()
    assert all(not torch.equal(m.epsilon_in, b) for m, b in zip(net.layers, before))
    assert all(m.epsilon_in.untyped_storage().data_ptr() == net.noise.untyped_storage().data_ptr()
               for m in net.layers)
    torch.testing.assert_close(net.noise, torch.cat([t for m in net.layers for t in (m.epsilon_in, m.epsilon_out)]))
    other = BranchingQNetwork(10, SIZES, hidden=(16, 16), noisy=True, generator=gen(5))
    other.load_state_dict(net.state_dict())                     # loads into the views
    torch.testing.assert_close(other.noise, net.noise)
    net.double()                                                # a conversion keeps them tied
    net.reset_noise()
    torch.testing.assert_close(net.noise, torch.cat([t for m in net.layers for t in (m.epsilon_in, m.epsilon_out)]))
    assert net.noise.dtype == torch.float64


@pytest.mark.parametrize("noisy", [True, False])
def test_effective_weights_are_the_layer_weights(noisy):
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), noisy=noisy, generator=gen())
    for mode in (True, False):
        net.train(mode)
        weights, noise = net.effective_weights()
        expected = [t for w_b in net.layer_weights() for t in w_b]
        for w, e in zip(weights, expected):
            torch.testing.assert_close(w, e)
        assert (noise is not None) == (noisy and mode)


@pytest.mark.parametrize("dueling", [True, False])
@pytest.mark.parametrize("noisy", [True, False])
def test_greedy_one_matches_forward(dueling, noisy):
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), dueling=dueling, noisy=noisy, generator=gen())
    x = torch.randn(20, 10, generator=gen(1))
    for mode in (True, False):
        net.train(mode)
        with torch.inference_mode():
            one = [net.greedy_one(row) for row in x]
        assert all(a.dtype == np.int64 for a in one)
        np.testing.assert_array_equal(np.stack(one), net(x).argmax(2).numpy())


@pytest.mark.parametrize("dueling", [True, False])
@pytest.mark.parametrize("noisy", [True, False])
def test_train_forward_and_backward_match_autograd(dueling, noisy):
    net = BranchingQNetwork(10, SIZES, hidden=(16, 16), dueling=dueling, noisy=noisy, generator=gen())
    obs, next_obs = torch.randn(6, 10, generator=gen(1)), torch.randn(6, 10, generator=gen(2))
    actions = torch.stack([torch.randint(0, n, (6,), generator=gen(3)) for n in SIZES], 1)  # [6, nb]
    grad_q = torch.randn(6, len(SIZES), generator=gen(4))
    weights, noise = net.effective_weights()
    with torch.no_grad():
        q, next_actions, saved = net.train_forward(obs, next_obs, actions, pairs(weights))
        grads = net.backward_taken(grad_q, saved, pairs(weights))
    if noise is not None:
        grads = [g for pair in zip(grads, torch._foreach_mul(grads, noise)) for g in pair]
    # autograd through the module's own forward (noisy composition included)
    q_ref, q_next_ref = net.forward_pair(obs, actions, next_obs)
    reference = torch.autograd.grad(q_ref, list(net.parameters()), grad_q)
    torch.testing.assert_close(q, q_ref.detach())
    torch.testing.assert_close(next_actions, q_next_ref.argmax(2))
    assert len(grads) == len(reference)
    for g, r in zip(grads, reference):
        torch.testing.assert_close(g, r, rtol=1e-5, atol=1e-6)


def padded_argmax(network):
    """Give ``network`` the per-branch argmax the agents used before the run-view argmax (the
    reference of the test below, from public attributes only): over the head output padded to
    ``[B, n_branches, G]`` with -inf (torch ``argmax``), and at act time over a numpy copy
    padded the same way."""
    pad_index = network.pad_index.numpy()
    nb, G = network.n_branches, network.max_size

    def greedy(out):
        padded = F.pad(out, (0, 1), value=float("-inf")).index_select(1, network.pad_index)
        return padded.view(-1, nb, G).argmax(2)

    def greedy_one(obs):
        x = obs
        for i, m in enumerate(network.layers):
            x = m.forward_one(x) if network.noisy else torch.addmv(m.bias, m.weight, x)
            if i < 2:
                x = x.relu_()
        return np.append(x.numpy(), -np.inf)[pad_index].reshape(nb, G).argmax(1)

    network.greedy, network.greedy_one = greedy, greedy_one


def test_run_argmax_equals_the_padded_argmax_in_training():
    """The run-view argmax (greedy, greedy_one) takes the actions and reports the losses of
    the padded argmax it replaced, bit for bit, on ALO-like branches (runs of 5, 8, 5 x 3, 7 x 3)."""
    from uavdc.agents import FDQNAgent
    from uavdc.config import AgentConfig

    sizes, obs_dim = [5, 8, 5, 5, 5, 7, 7, 7], 9
    config = AgentConfig(hidden=(16, 16), batch_size=8, buffer_capacity=200)

    def trajectory(legacy):
        agent = FDQNAgent(obs_dim, sizes, config, 100, 4, learning_starts=8)
        if legacy:
            padded_argmax(agent.online)
        rng = np.random.default_rng(0)
        actions, losses = [], []
        for _ in range(40):
            obs, nxt = rng.standard_normal((2, obs_dim)).astype(np.float32)
            actions.append(agent.act(obs))
            agent.store(obs, actions[-1], float(rng.standard_normal()), nxt, False)
            losses.append(agent.update())
        return np.array(actions), losses

    (a_new, l_new), (a_old, l_old) = trajectory(False), trajectory(True)
    np.testing.assert_array_equal(a_new, a_old)
    assert l_new == l_old and l_new[-1] is not None

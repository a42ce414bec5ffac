"""StackedQNetwork: initial draws, factorised noise, the three weight modes, the shared beam
head, the run-view argmax; a seed's row never depends on its stack-mates."""

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from uavdc.agents.networks import StackedQNetwork, greedy_runs

SIZES = [5, 8, 5, 5, 3]
OBS = 10


def gens(*seeds):
    return [torch.Generator().manual_seed(s) for s in seeds]


def net(*seeds, noisy=True, dueling=True, sizes=SIZES, **kwargs):
    return StackedQNetwork(OBS, sizes, gens(*seeds), hidden=(16, 16), dueling=dueling, noisy=noisy, **kwargs)


def dense_head(network, s, obs, mode):
    """Seed s's head output ``[B, n_head]`` written the plain way: weights ``[out, in]`` built
    in full (``mode='mean'``: the means; otherwise mu + sigma * eps_out eps_in^T)."""
    x = obs
    for i, (n_in, n_out) in enumerate(network.layers[:3]):
        p = network.layer(i)
        weight, bias = p["weight"][s].t(), p["bias"][s]
        if network.noisy and mode != "mean":
            start = sum(a + b for a, b in network.layers[:i])
            eps_in, eps_out = network.noise[s, start:start + n_in], network.noise[s, start + n_in:start + n_in + n_out]
            weight = weight + p["weight_sigma"][s].t() * torch.outer(eps_out, eps_in)
            bias = bias + p["bias_sigma"][s] * eps_out
        x = F.linear(x, weight, bias)
        x = F.relu(x) if i < 2 else x
    return x


# -- initialisation --------------------------------------------------------------------------
def test_initial_draws_are_the_documented_ones():
    """Per layer, from the seed's generator: weight, then bias, uniform in +-1/sqrt(in); noisy:
    sigma = sigma0 / sqrt(in) and one sign-sqrt Gaussian noise sample of in + out."""
    network = net(4, sigma0=0.5)
    g = torch.Generator().manual_seed(4)
    start = 0
    for i, (n_in, n_out) in enumerate(network.layers):
        bound = 1 / math.sqrt(n_in)
        weight = torch.empty(n_out, n_in).uniform_(-bound, bound, generator=g)
        bias = torch.empty(n_out).uniform_(-bound, bound, generator=g)
        z = torch.randn(n_in + n_out, generator=g)
        p = network.layer(i)
        assert torch.equal(p["weight"][0], weight.t()) and torch.equal(p["bias"][0], bias)
        assert torch.equal(p["weight_sigma"][0], torch.full((n_in, n_out), 0.5 * bound))
        assert torch.equal(p["bias_sigma"][0], torch.full((n_out,), 0.5 * bound))
        torch.testing.assert_close(network.noise[0, start:start + n_in + n_out], z.sign() * z.abs().sqrt())
        start += n_in + n_out
    plain = net(4, noisy=False)
    g = torch.Generator().manual_seed(4)
    n_in, n_out = plain.layers[0]
    weight = torch.empty(n_out, n_in).uniform_(-1 / math.sqrt(n_in), 1 / math.sqrt(n_in), generator=g)
    assert torch.equal(plain.layer(0)["weight"][0], weight.t()) and plain.noise is None


def test_a_seeds_row_is_the_network_it_gets_alone():
    stack, alone = net(7, 3, 9), net(3)
    assert torch.equal(stack.flat[1], alone.flat[0]) and torch.equal(stack.noise[1], alone.noise[0])
    assert not torch.equal(stack.flat[0], stack.flat[1])
    state = torch.get_rng_state()
    stack.reset_noise(gens(7, 3, 9))
    alone.reset_noise(gens(3))
    assert torch.equal(torch.get_rng_state(), state)                 # never the global RNG
    assert torch.equal(stack.noise[1], alone.noise[0])


def test_noise_is_sign_sqrt_of_a_gaussian():
    network = StackedQNetwork(2000, [3], gens(0), hidden=(4, 4), dueling=True, noisy=True)
    eps = network.noise[0, :2000]
    assert 0.9 < (eps ** 4).mean() < 1.1                      # E[f(z)^4] = E[z^2] = 1
    assert (eps.abs() < 0.5).float().mean() > 0.1             # not just +-1


def test_every_block_starts_on_a_64_byte_boundary():
    network = net(0, 1)
    assert network.flat.shape[1] % 16 == 0 and network._noise_buffer.shape[1] % 16 == 0
    assert network.flat.shape[1] - network.spans[-1][1] < 16


# -- forward ---------------------------------------------------------------------------------
@pytest.mark.parametrize("noisy", [True, False])
@pytest.mark.parametrize("dueling", [True, False])
def test_the_weight_modes_compute_the_plain_network(noisy, dueling):
    network = net(0, 1, noisy=noisy, dueling=dueling)
    obs = torch.randn(2, 6, OBS, generator=torch.Generator().manual_seed(1))
    n_head = sum(SIZES) + dueling
    for mode in ("mean", "composed", "factorised"):
        out = network.head_output(obs, network.weights(mode))
        assert out.shape == (2, 6, n_head)
        for s in range(2):
            torch.testing.assert_close(out[s], dense_head(network, s, obs[s], mode), rtol=1e-5, atol=1e-6)
    if noisy:   # the noise matters in training modes, not in the means
        mean = network.head_output(obs, network.weights("mean"))
        assert not torch.allclose(network.head_output(obs, network.weights("factorised")), mean)
        network.reset_noise(gens(5, 6))
        assert torch.equal(network.head_output(obs, network.weights("mean")), mean)


def test_noisy_gradients_reach_mu_and_sigma_by_the_chain_rule():
    """d/d sigma_ij = eps_ij * d/d mu_ij for the factorised noise."""
    network = net(0)
    out = network.head_output(torch.ones(1, 3, OBS), network.weights("composed"))
    grads = torch.autograd.grad(out.sum(), network.params)
    n_in, n_out = network.layers[2]
    start = sum(a + b for a, b in network.layers[:2])
    eps_w = torch.outer(network.noise[0, start:start + n_in], network.noise[0, start + n_in:start + n_in + n_out])
    first = network._layout[2][0]
    torch.testing.assert_close(grads[first + 1][0], grads[first][0] * eps_w)


def test_sigma_floor_and_mean_sigma():
    network = net(0, 1, sigma0=0.5)
    with torch.no_grad():
        for sigma, _ in network.sigmas():
            sigma.mul_(-0.01)
    network.floor_sigmas(0.8)
    for sigma, n_in in network.sigmas():
        assert torch.allclose(sigma, torch.full_like(sigma, -0.8 * 0.5 / math.sqrt(n_in)))
    total = sum(p.numel() / 2 for p, _ in network.sigmas())
    expected = sum(p.numel() / 2 * 0.4 / math.sqrt(n) for p, n in network.sigmas()) / total
    np.testing.assert_allclose(network.mean_abs_sigma(), [expected, expected], rtol=1e-6)


def test_shared_beam_head_is_gn_permutation_equivariant_and_reads_the_gn_features():
    """K = 3 GNs with 2 features each at observation entries 2..7; the last 3 branches (of 5
    beams) come from the shared head: permuting the GNs' features permutes their beam blocks."""
    gn_index = np.arange(2, 8).reshape(3, 2)
    sizes = [4, 5, 5, 5]
    network = StackedQNetwork(8, sizes, gens(2), hidden=(8, 8), dueling=True, noisy=True, gn_index=gn_index,
                              beam_hidden=6)
    assert network.layers[2] == (8, 1 + 4) and network.layers[3:] == [(2, 6), (6, 5)]
    obs = torch.randn(1, 4, 8, generator=torch.Generator().manual_seed(0))
    h = network.head_output(obs, network.weights("factorised"))
    assert h.shape == (1, 4, 1 + 4 + 3 * 5)
    swapped = obs.clone()
    swapped[..., 2:4], swapped[..., 4:6] = obs[..., 4:6], obs[..., 2:4]          # GN 0 <-> GN 1
    g_swapped = network.gn_features(swapped)
    beams = network.head_output(obs, network.weights("factorised"), network.gn_features(swapped))[..., 5:]
    assert torch.equal(g_swapped[..., 0, :], network.gn_features(obs)[..., 1, :])
    torch.testing.assert_close(beams[..., 0:5], h[..., 10:15])
    torch.testing.assert_close(beams[..., 5:10], h[..., 5:10])
    torch.testing.assert_close(beams[..., 10:15], h[..., 15:20])


def test_onehot_beam_input_and_bad_layouts():
    gn_index = np.arange(2, 8).reshape(3, 2)
    network = StackedQNetwork(8, [4, 5, 5, 5], gens(0), hidden=(8, 8), dueling=True, noisy=False,
                              gn_index=gn_index, onehot_feature=1)
    assert network.layers[3][0] == 2 + 5
    with pytest.raises(ValueError, match="beam branches"):
        StackedQNetwork(8, [4, 5, 6, 5], gens(0), hidden=(8, 8), dueling=True, noisy=False, gn_index=gn_index)
    with pytest.raises(ValueError, match="gn_index"):
        StackedQNetwork(4, [4, 5, 5, 5], gens(0), hidden=(8, 8), dueling=True, noisy=False, gn_index=gn_index)
    with pytest.raises(ValueError, match="branch_sizes"):
        StackedQNetwork(8, [3, 0], gens(0), hidden=(8, 8), dueling=True, noisy=False)
    with pytest.raises(ValueError, match="hidden"):
        StackedQNetwork(8, [3], gens(0), hidden=(8,), dueling=True, noisy=False)


# -- the run-view argmax -----------------------------------------------------------------------
def test_run_argmax_equals_the_padded_argmax():
    """greedy_runs over views of equal-size runs (5, 8, 5 x 3, 7 x 3) picks what an argmax over
    the head output padded to [B, nb, max size] with -inf picks, ties included (the first)."""
    sizes = [5, 8, 5, 5, 5, 7, 7, 7]
    network = StackedQNetwork(OBS, sizes, gens(0), hidden=(8, 8), dueling=True, noisy=False)
    out = torch.randn(50, 1 + sum(sizes), generator=torch.Generator().manual_seed(3))
    out[:5] = out[:5].round()                                            # ties
    G, offsets = max(sizes), network.branch_offset.tolist()
    padded = torch.full((50, len(sizes), G), float("-inf"))
    for b, (o, n) in enumerate(zip(offsets, sizes)):
        padded[:, b, :n] = out[:, o:o + n]
    np.testing.assert_array_equal(greedy_runs(out.numpy(), network.size_runs), padded.argmax(2).numpy())

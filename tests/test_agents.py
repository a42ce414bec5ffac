"""The FDQN and DDQN learner (StackedAgent): acting, schedules, the double-DQN target, soft
update, determinism, failure, persistence, and the update against a textbook autograd step."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from uavdc.agents import StackedAgent
from uavdc.config import AgentConfig

OBS_DIM = 6
SIZES = [5, 8, 3, 3]
CONFIG = AgentConfig(hidden=(32, 32), batch_size=8, buffer_capacity=500, target_update_interval=2)
LEARNERS = ["fdqn", "ddqn"]


@pytest.fixture(autouse=True)
def one_torch_thread():
    """torch on one thread, as the trainer runs it (``AgentConfig.torch_threads``): a stack's
    per-seed numbers are its own on one thread; with several, a product of one seed's slice
    may be split between threads differently from the same product in a stack."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def make(learner, seeds=(0,), config=CONFIG, total_steps=200, sizes=SIZES, obs_dim=OBS_DIM, **kwargs):
    return StackedAgent(learner, obs_dim, sizes, config, total_steps, list(seeds), **kwargs)


def transitions(n, S=1, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        obs = rng.standard_normal((S, OBS_DIM)).astype(np.float32)
        next_obs = rng.standard_normal((S, OBS_DIM)).astype(np.float32)
        yield obs, next_obs, rng.standard_normal(S), bool(rng.random() < 0.1)


def run(agent, n=60):
    """Act, store and update for ``n`` steps; return the actions and losses."""
    actions, losses = [], []
    for obs, next_obs, reward, done in transitions(n, agent.S):
        action = agent.act(obs)
        agent.store(obs, action, reward, next_obs, done)
        actions.append(action)
        loss = agent.update()
        losses.append(None if loss is None else loss.tolist())
    return np.array(actions), losses


def set_constant_head(net, head_bias):
    """Zero every parameter so the head output is ``head_bias`` whatever the state."""
    with torch.no_grad():
        net.flat.zero_()
        net.layer(2)["bias"].copy_(torch.tensor(head_bias))
        if net.noisy:
            net.noise.zero_()


# -- acting --------------------------------------------------------------------------------
@pytest.mark.parametrize("learner", LEARNERS)
def test_act_shape_dtype_and_range(learner):
    agent = make(learner, seeds=(0, 1))
    obs = np.ones((2, OBS_DIM), dtype=np.float32)
    for explore in (True, False):
        action = agent.act(obs, explore=explore)
        assert action.dtype == np.int64 and action.shape == (2, len(SIZES))
        assert (action >= 0).all() and (action < np.array(SIZES)).all()


def test_fdqn_greedy_is_deterministic_and_explore_is_noisy():
    agent = make("fdqn")
    obs = np.random.default_rng(0).standard_normal((30, 1, OBS_DIM)).astype(np.float32)
    greedy = [agent.act(o, explore=False) for o in obs]
    assert all((agent.act(o, explore=False) == g).all() for o, g in zip(obs, greedy))
    noisy = [agent.act(o, explore=True) for o in obs]
    assert any((n != g).any() for n, g in zip(noisy, greedy))


def test_ddqn_epsilon_greedy_per_branch():
    always = make("ddqn", config=CONFIG.replace(eps_start=1.0, eps_end=1.0))
    obs = np.zeros((1, OBS_DIM), dtype=np.float32)
    draws = np.concatenate([always.act(obs) for _ in range(400)])
    for b, n in enumerate(SIZES):
        assert set(draws[:, b]) == set(range(n))
    never = make("ddqn", config=CONFIG.replace(eps_start=0.0, eps_end=0.0))
    assert (never.act(obs) == never.act(obs, explore=False)).all()


def test_ddqn_explores_as_the_textbook_epsilon_greedy_on_each_seeds_stream():
    """Per seed and branch: a uniform action where the seed's exploration stream draws u < eps,
    else the greedy one; first the [nb] mask draws, then the [nb] random actions."""
    cfg = CONFIG.replace(eps_start=0.5, eps_end=0.5)
    agent = make("ddqn", seeds=(3, 4), config=cfg)
    streams = [np.random.default_rng(np.random.SeedSequence(s).spawn(2)[1]) for s in (3, 4)]
    obs = np.random.default_rng(1).standard_normal((2, OBS_DIM)).astype(np.float32)
    for _ in range(20):
        greedy = agent.greedy(obs)
        actions = agent.act(obs)
        for s, rng in enumerate(streams):
            mask = rng.random(len(SIZES)) < 0.5
            np.testing.assert_array_equal(actions[s], np.where(mask, rng.integers(0, SIZES), greedy[s]))


def test_ddqn_epsilon_schedule():
    cfg = CONFIG.replace(eps_start=1.0, eps_end=0.1, eps_decay_fraction=0.5)
    agent = make("ddqn", config=cfg, total_steps=200)     # decays over 100 steps
    assert agent.exploration.tolist() == [1.0]
    agent.steps = 50
    assert np.isclose(agent.exploration[0], 0.55)
    agent.steps = 150
    assert np.isclose(agent.exploration[0], 0.1)


def test_fdqn_exploration_is_mean_sigma_and_beta_anneals():
    agent = make("fdqn", config=CONFIG.replace(noisy_sigma0=0.5, per_beta0=0.4), total_steps=100)
    layers = agent.online.layers
    n = sum(i * o + o for i, o in layers)
    expected = sum((i * o + o) * 0.5 / np.sqrt(i) for i, o in layers) / n
    assert np.isclose(agent.exploration[0], expected)
    assert np.isclose(agent.beta, 0.4)
    agent.steps = 50
    assert np.isclose(agent.beta, 0.7)
    agent.steps = 500
    assert agent.beta == 1.0


# -- learning ------------------------------------------------------------------------------
@pytest.mark.parametrize("learner", LEARNERS)
def test_update_waits_for_learning_starts(learner):
    agent = make(learner, learning_starts=20)
    for i, (obs, next_obs, reward, done) in enumerate(transitions(25)):
        agent.store(obs, agent.act(obs), reward, next_obs, done)
        loss = agent.update()
        assert (loss is None) == (i + 1 < 20)
    assert loss.shape == (1,) and agent.updates == 6
    small = make(learner)                                     # config 0: batch size decides
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size - 1):
        small.store(obs, small.act(obs), reward, next_obs, done)
    assert small.update() is None


def test_double_dqn_target_hand_case():
    """Online picks a* per branch at s', the target net scores it, the branches are averaged."""
    agent = make("ddqn", config=CONFIG.replace(gamma=0.9, batch_size=4), sizes=[2, 3], obs_dim=1)
    set_constant_head(agent.online, [1.0, 2.0, 3.0, 0.0, 1.0])     # argmax: branch0 -> 1, branch1 -> 0
    set_constant_head(agent.target, [5.0, -1.0, 0.0, 7.0, 2.0])   # target's own argmax: 0 and 1
    # y = r + 0.9 * mean(Q'_0(1), Q'_1(0)) = 1 + 0.9 * mean(-1, 0) = 0.55; Q(s, a) = 1 on both
    # branches for a = (0, 2): loss = Huber(0.55 - 1), weights 1
    for _ in range(4):
        agent.store(np.ones((1, 1)), np.array([[0, 2]]), [1.0], np.ones((1, 1)), False)
    assert np.isclose(agent.update()[0], 0.5 * 0.45 ** 2)
    # a terminal s' gives y = r: Huber(1 - 1) = 0
    terminal = make("ddqn", config=CONFIG.replace(gamma=0.9, batch_size=4), sizes=[2, 3], obs_dim=1)
    set_constant_head(terminal.online, [1.0, 2.0, 3.0, 0.0, 1.0])
    set_constant_head(terminal.target, [5.0, -1.0, 0.0, 7.0, 2.0])
    for _ in range(4):
        terminal.store(np.ones((1, 1)), np.array([[0, 2]]), [1.0], np.ones((1, 1)), True)
    assert terminal.update()[0] == 0.0


def test_soft_update_every_interval_and_its_arithmetic():
    """theta' <- 0.05 theta + 0.95 theta' after every third update, untouched in between."""
    agent = make("ddqn", config=CONFIG.replace(target_update_interval=3, target_tau=0.05))
    with torch.no_grad():
        agent.target.flat.normal_(generator=torch.Generator().manual_seed(1))
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size + 6):
        agent.store(obs, agent.act(obs), reward, next_obs, done)
        before = agent.target.flat.clone()
        if agent.update() is None:
            continue
        if agent.updates % 3:
            assert torch.equal(agent.target.flat, before), agent.updates
        else:
            torch.testing.assert_close(agent.target.flat, 0.05 * agent.online.flat.detach() + 0.95 * before)
    assert agent.updates == 7


@pytest.mark.parametrize("learner", LEARNERS)
def test_training_reduces_loss_on_a_fixed_batch(learner):
    agent = make(learner, config=CONFIG.replace(lr=1e-3, gamma=0.0))
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size):
        agent.store(obs, np.zeros((1, len(SIZES)), dtype=np.int64), reward, next_obs, done)
    losses = [agent.update()[0] for _ in range(150)]
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])


# -- determinism and failure ---------------------------------------------------------------
@pytest.mark.parametrize("learner", LEARNERS)
def test_same_seed_same_actions_and_losses(learner):
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()
    actions_a, losses_a = run(make(learner, seeds=(3,)))
    torch.manual_seed(123)                                   # global state must not matter
    np.random.seed(123)
    actions_b, losses_b = run(make(learner, seeds=(3,)))
    np.testing.assert_array_equal(actions_a, actions_b)
    assert losses_a == losses_b and losses_a[-1] is not None
    actions_c, _ = run(make(learner, seeds=(4,)))
    assert (actions_a != actions_c).any()
    torch.set_rng_state(torch_state)
    np.random.set_state(np_state)


@pytest.mark.parametrize("learner", LEARNERS)
def test_agent_leaves_global_rng_alone(learner):
    agent = make(learner)
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()[1].copy()
    run(agent, 20)
    assert torch.equal(torch.get_rng_state(), torch_state)
    np.testing.assert_array_equal(np.random.get_state()[1], np_state)


@pytest.mark.parametrize("learner", LEARNERS)
def test_nan_reward_fails_its_seed_alone(learner):
    agent = make(learner, seeds=(0, 1))
    obs = np.zeros((2, OBS_DIM), dtype=np.float32)
    agent.store(obs, agent.act(obs), [0.0, float("nan")], obs, False)
    assert list(agent.failures) == [1] and "non-finite reward" in agent.failures[1]


def test_bad_action_is_rejected():
    agent = make("ddqn")
    obs = np.zeros((1, OBS_DIM), dtype=np.float32)
    for bad in ([[0, 8, 0, 0]], [[0, 0, 0]], [[-1, 0, 0, 0]], [0, 0, 0, 0]):    # branch 1 has 8 actions
        with pytest.raises(ValueError, match="actions"):
            agent.store(obs, np.array(bad), [0.0], obs, False)


@pytest.mark.parametrize("learner", LEARNERS)
def test_nan_loss_names_the_update(learner):
    agent = make(learner, seeds=(0, 1))
    good = np.zeros(OBS_DIM, dtype=np.float32)
    bad = np.full(OBS_DIM, np.nan, dtype=np.float32)
    for _ in range(CONFIG.batch_size):
        agent.store(np.stack([good, bad]), np.zeros((2, len(SIZES)), dtype=np.int64), [0.0, 0.0],
                    np.stack([good, bad]), False)
    losses = agent.update()
    assert np.isfinite(losses[0]) and np.isnan(losses[1])
    assert list(agent.failures) == [1] and "at update 1" in agent.failures[1]


# -- one seed, persistence -----------------------------------------------------------------
@pytest.mark.parametrize("learner", LEARNERS)
def test_an_exported_seed_goes_on_as_it_would_in_the_stack(learner):
    """``export(s)`` holds seed s's whole state (networks, optimiser, streams, replay): acting and
    learning on, it takes the actions and reports the losses seed s takes in the stack."""
    stack = make(learner, seeds=(5, 6, 7))
    run(stack, 30)
    one = stack.export(1)
    assert one.S == 1 and one.seeds == [6] and len(one.buffer) == len(stack.buffer)
    for obs, next_obs, reward, done in transitions(15, 3, seed=1):
        a_stack, a_one = stack.act(obs), one.act(obs[1:2])
        np.testing.assert_array_equal(a_stack[1:2], a_one)
        stack.store(obs, a_stack, reward, next_obs, done)
        one.store(obs[1:2], a_one, reward[1:2], next_obs[1:2], done)
        assert stack.update()[1] == one.update()[0]
    assert torch.equal(stack.online.flat[1], one.online.flat[0])


@pytest.mark.parametrize("learner", LEARNERS)
def test_save_load_round_trip(learner, tmp_path):
    agent = make(learner, seeds=(5,))
    run(agent, 40)
    path = tmp_path / "agent.pt"
    agent.save(path)
    loaded = StackedAgent.load(path)
    assert loaded.steps == agent.steps and loaded.updates == agent.updates
    assert loaded.config == agent.config and loaded.learner == learner
    obs = np.random.default_rng(9).standard_normal((20, 1, OBS_DIM)).astype(np.float32)
    for o in obs:
        np.testing.assert_array_equal(loaded.act(o, explore=False), agent.act(o, explore=False))
    for o in obs:                                            # RNG states travel too
        np.testing.assert_array_equal(loaded.act(o), agent.act(o))
    assert len(loaded.buffer) == 0                           # the replay is not saved


def test_bad_arguments():
    with pytest.raises(ValueError, match="total_steps"):
        make("fdqn", total_steps=0)
    with pytest.raises(ValueError, match="branch_sizes"):
        make("ddqn", sizes=[])
    with pytest.raises(ValueError, match="learning_starts"):
        make("ddqn", learning_starts=-1)
    with pytest.raises(ValueError, match="learner='ppo'"):
        make("ppo")
    with pytest.raises(ValueError, match="seeds"):
        make("fdqn", seeds=())
    with pytest.raises(ValueError, match="seed=-1"):
        make("fdqn", seeds=(0, -1))


# -- the update is the textbook one ---------------------------------------------------------
def _reference_q(params, noise, layers, noisy, obs):
    """Q-head output ``[B, n_head]`` of one seed written the textbook way: F.linear per layer,
    noisy weights W = mu + sigma * eps_out eps_in^T built explicitly; ``params`` in the
    network's order with weights ``[out, in]``."""
    x, k, start = obs, 4 if noisy else 2, 0
    for i, (n_in, n_out) in enumerate(layers):
        p = params[i * k:(i + 1) * k]
        if noisy:
            eps_in, eps_out = noise[start:start + n_in], noise[start + n_in:start + n_in + n_out]
            weight, bias = p[0] + p[1] * torch.outer(eps_out, eps_in), p[2] + p[3] * eps_out
        else:
            weight, bias = p
        start += n_in + n_out
        x = F.linear(x, weight, bias)
        if i < len(layers) - 1:
            x = F.relu(x)
    return x


@pytest.mark.parametrize("learner", LEARNERS)
@pytest.mark.parametrize("grad_clip", [10.0, 1e-3])              # 1e-3: the clipping path
def test_update_matches_an_autograd_reference(learner, grad_clip):
    """One update of a stack of two seeds equals, per seed, the same step written with
    autograd through a plain network, clip_grad_norm_ and torch.optim.Adam(fused=True), on
    the same batch and noise."""
    config = CONFIG.replace(grad_clip=grad_clip)
    seeds = (2, 9)
    agent, ref = make(learner, seeds, config), make(learner, seeds, config)
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size + 3, S=2):
        action = np.random.default_rng(len(agent.buffer)).integers(0, SIZES, (2, len(SIZES)))
        for a in (agent, ref):
            a.store(obs, action, reward, next_obs, done)
    losses = agent.update()

    batch = ref.buffer.sample(CONFIG.batch_size, ref.beta)          # the same draws
    if ref.noisy:
        ref.online.reset_noise(ref.generators)
        ref.target.reset_noise(ref.generators)
    dueling = learner == "fdqn"
    offsets = np.cumsum([int(dueling), *SIZES[:-1]])
    for s in range(2):
        def stored_to_plain(net, s=s):
            return [(p[s].t() if p.dim() == 3 else p[s]).detach().clone() for p in net.params]

        params = [torch.nn.Parameter(p) for p in stored_to_plain(ref.online)]
        target = stored_to_plain(ref.target)
        noise = [None if n.noise is None else n.noise[s] for n in (ref.online, ref.target)]

        def q_values(head):                                          # [B, n_head] -> per branch
            return [head[:, 0:1] * dueling + head[:, o:o + n] - head[:, o:o + n].mean(1, keepdim=True) * dueling
                    for o, n in zip(offsets, SIZES)]

        obs, next_obs = torch.from_numpy(batch.obs[s]), torch.from_numpy(batch.next_obs[s])
        acts = torch.from_numpy(batch.actions[s])
        q = q_values(_reference_q(params, noise[0], ref.online.layers, ref.noisy, obs))
        q_sa = torch.stack([qb.gather(1, acts[:, b:b + 1]).squeeze(1) for b, qb in enumerate(q)], 1)
        with torch.no_grad():
            q_next_online = q_values(_reference_q(params, noise[0], ref.online.layers, ref.noisy, next_obs))
            q_next_target = q_values(_reference_q(target, noise[1], ref.online.layers, ref.noisy, next_obs))
            q_target = torch.stack([qt.gather(1, qo.argmax(1, keepdim=True)).squeeze(1)
                                    for qo, qt in zip(q_next_online, q_next_target)], 1)
            y = (torch.from_numpy(batch.rewards[s])
                 + config.gamma * (1 - torch.from_numpy(batch.dones[s])) * q_target.mean(1))
        elementwise = F.smooth_l1_loss(q_sa, y[:, None].expand_as(q_sa), reduction="none")
        loss_ref = (elementwise.mean(1) * torch.from_numpy(batch.weights[s])).mean()
        optimizer = torch.optim.Adam(params, lr=config.lr, fused=True)
        loss_ref.backward()
        torch.nn.utils.clip_grad_norm_(params, grad_clip)
        optimizer.step()

        assert np.isclose(losses[s], loss_ref.item(), rtol=1e-6)
        for p, r in zip(stored_to_plain(agent.online), params):
            torch.testing.assert_close(p, r.detach(), rtol=1e-5, atol=1e-7)
        if agent.prioritized:
            td = (q_sa.detach() - y[:, None]).abs().mean(1).numpy()
            last = {i: k for k, i in enumerate(batch.indices[s])}     # duplicates: the last wins
            expected = [(td[k] + config.per_eps) ** config.per_alpha for k in last.values()]
            leaves = agent.buffer.tree.leaves(np.array([list(last)] * 2))[s]
            np.testing.assert_allclose(leaves, expected, rtol=1e-5)


def test_a_new_combination_of_ingredients_is_one_entry_and_one_name(monkeypatch):
    """A learner is a ``Learner`` in ``LEARNER_KINDS`` and its name in ``LEARNERS``
    (docs/extending.md, "Add a learner"): a dueling, prioritised, epsilon-greedy DQN trains
    through ``train`` with nothing else registered, and explores by epsilon, not noise."""
    import uavdc.algorithms as reg
    from uavdc.agents.stacked import LEARNER_KINDS, Learner
    from uavdc.config import get_preset
    from uavdc.training import train

    monkeypatch.setitem(LEARNER_KINDS, "dueling_ddqn", Learner(dueling=True, noisy=False, prioritized=True))
    monkeypatch.setattr(reg, "LEARNERS", (*reg.LEARNERS, "dueling_ddqn"))
    monkeypatch.setitem(reg.ALGORITHMS, "rla_dd", reg.Algorithm("rla_dd", "mmse", "dueling_ddqn"))
    p = get_preset("smoke")
    result = train("rla_dd", p.scenario, p.agent, 0)
    agent = result.agent
    assert (agent.dueling, agent.noisy, agent.prioritized) == (True, False, True) and agent.updates > 0
    assert agent.online.noise is None and agent.online.n_head == 1 + sum(agent.branch_sizes)
    assert result.history["exploration"][-1] == pytest.approx(agent.epsilon)
    assert agent.buffer.tree is not None

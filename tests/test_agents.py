"""FDQN and DDQN agents: double-DQN target, soft update, schedules, determinism, persistence."""

import numpy as np
import pytest
import torch

from uavdc.agents import DDQNAgent, FDQNAgent
from uavdc.agents.optim import FusedAdam
from uavdc.config import AgentConfig

OBS_DIM = 6
SIZES = [5, 8, 3, 3]
CONFIG = AgentConfig(hidden=(32, 32), batch_size=8, buffer_capacity=500, target_update_interval=2)
AGENTS = [FDQNAgent, DDQNAgent]


def make(cls, seed=0, config=CONFIG, total_steps=200, **kwargs):
    return cls(OBS_DIM, SIZES, config, total_steps, seed, **kwargs)


def transitions(n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        obs = rng.standard_normal(OBS_DIM).astype(np.float32)
        next_obs = rng.standard_normal(OBS_DIM).astype(np.float32)
        yield obs, next_obs, float(rng.standard_normal()), bool(rng.random() < 0.1)


def run(agent, n=60):
    """Act, store and update for ``n`` steps; return the actions and losses."""
    actions, losses = [], []
    for obs, next_obs, reward, done in transitions(n):
        action = agent.act(obs)
        agent.store(obs, action, reward, next_obs, done)
        actions.append(action)
        losses.append(agent.update())
    return np.array(actions), losses


def set_constant_q(net, q_flat):
    """Zero every weight so Q(s) = the head bias, whatever s."""
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.head.bias.copy_(torch.tensor(q_flat))


# -- acting --------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", AGENTS)
def test_act_shape_dtype_and_range(cls):
    agent = make(cls)
    obs = np.ones(OBS_DIM, dtype=np.float32)
    for explore in (True, False):
        action = agent.act(obs, explore=explore)
        assert action.dtype == np.int64 and action.shape == (len(SIZES),)
        assert (action >= 0).all() and (action < np.array(SIZES)).all()


def test_fdqn_greedy_is_deterministic_and_explore_is_noisy():
    agent = make(FDQNAgent)
    obs = np.random.default_rng(0).standard_normal((30, OBS_DIM)).astype(np.float32)
    greedy = [agent.act(o, explore=False) for o in obs]
    assert all((agent.act(o, explore=False) == g).all() for o, g in zip(obs, greedy))
    noisy = [agent.act(o, explore=True) for o in obs]
    assert any((n != g).any() for n, g in zip(noisy, greedy))


def test_ddqn_epsilon_greedy_per_branch():
    always = make(DDQNAgent, config=CONFIG.replace(eps_start=1.0, eps_end=1.0))
    obs = np.zeros(OBS_DIM, dtype=np.float32)
    draws = np.array([always.act(obs) for _ in range(400)])
    for b, n in enumerate(SIZES):
        assert set(draws[:, b]) == set(range(n))
    never = make(DDQNAgent, config=CONFIG.replace(eps_start=0.0, eps_end=0.0))
    assert (never.act(obs) == never.act(obs, explore=False)).all()


def test_ddqn_epsilon_schedule():
    cfg = CONFIG.replace(eps_start=1.0, eps_end=0.1, eps_decay_fraction=0.5)
    agent = make(DDQNAgent, config=cfg, total_steps=200)     # decays over 100 steps
    assert agent.exploration == 1.0
    agent.steps = 50
    assert np.isclose(agent.exploration, 0.55)
    agent.steps = 150
    assert np.isclose(agent.exploration, 0.1)


def test_fdqn_exploration_is_mean_sigma_and_beta_anneals():
    agent = make(FDQNAgent, config=CONFIG.replace(noisy_sigma0=0.5, per_beta0=0.4), total_steps=100)
    layers = (agent.online.fc1, agent.online.fc2, agent.online.head)
    n = sum(m.weight_sigma.numel() + m.bias_sigma.numel() for m in layers)
    expected = sum((m.weight_sigma.numel() + m.out_features) * 0.5 / np.sqrt(m.in_features)
                   for m in layers) / n
    assert np.isclose(agent.exploration, expected)
    assert np.isclose(agent.beta, 0.4)
    agent.steps = 50
    assert np.isclose(agent.beta, 0.7)
    agent.steps = 500
    assert agent.beta == 1.0


# -- learning ------------------------------------------------------------------------------
@pytest.mark.parametrize("cls", AGENTS)
def test_update_waits_for_learning_starts(cls):
    agent = make(cls, learning_starts=20)
    for i, (obs, next_obs, reward, done) in enumerate(transitions(25)):
        agent.store(obs, agent.act(obs), reward, next_obs, done)
        loss = agent.update()
        assert (loss is None) == (i + 1 < 20)
    assert isinstance(loss, float) and agent.updates == 6
    small = make(cls)                                        # config 0: batch size decides
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size - 1):
        small.store(obs, small.act(obs), reward, next_obs, done)
    assert small.update() is None


def test_double_dqn_target_hand_case():
    """Online picks a* per branch at s', the target net scores it, the branches are averaged."""
    agent = DDQNAgent(1, [2, 3], CONFIG.replace(gamma=0.9, batch_size=4), 100, 0)
    set_constant_q(agent.online, [1.0, 2.0, 3.0, 0.0, 1.0])     # argmax: branch0 -> 1, branch1 -> 0
    set_constant_q(agent.target, [5.0, -1.0, 0.0, 7.0, 2.0])   # target's own argmax: 0 and 1
    rewards, dones, next_obs = torch.tensor([1.0, 1.0]), torch.tensor([0.0, 1.0]), torch.ones(2, 1)
    y = agent.td_target(rewards, dones, next_obs)
    # y = r + 0.9 * mean(Q'_0(1), Q'_1(0)) = 1 + 0.9 * mean(-1, 0) = 0.55; a terminal s' gives r
    torch.testing.assert_close(y, torch.tensor([0.55, 1.0]))
    # the same number through update(): Q(s, a) = 1 on both branches for a = (0, 2)
    for _ in range(4):
        agent.store(np.ones(1), np.array([0, 2]), 1.0, np.ones(1), False)
    loss = agent.update()
    assert np.isclose(loss, 0.5 * 0.45 ** 2)                 # Huber(0.55 - 1), weights 1


def test_soft_update_arithmetic():
    agent = make(FDQNAgent, config=CONFIG.replace(target_tau=0.05))
    with torch.no_grad():
        for p in agent.target.parameters():
            p.normal_(generator=torch.Generator().manual_seed(1))
    online = [p.detach().clone() for p in agent.online.parameters()]
    target = [p.detach().clone() for p in agent.target.parameters()]
    agent.soft_update()
    for p, q, new in zip(online, target, agent.target.parameters()):
        torch.testing.assert_close(new, 0.05 * p + 0.95 * q)


def test_soft_update_every_interval():
    agent = make(DDQNAgent, config=CONFIG.replace(target_update_interval=3))
    before = [p.clone() for p in agent.target.parameters()]
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size + 3):
        agent.store(obs, agent.act(obs), reward, next_obs, done)
        agent.update()
        same = all(torch.equal(a, b) for a, b in zip(before, agent.target.parameters()))
        assert same == (agent.updates < 3), agent.updates


@pytest.mark.parametrize("cls", AGENTS)
def test_training_reduces_loss_on_a_fixed_batch(cls):
    agent = make(cls, config=CONFIG.replace(lr=1e-3, gamma=0.0))
    data = list(transitions(CONFIG.batch_size))
    for obs, next_obs, reward, done in data:
        agent.store(obs, np.zeros(len(SIZES), dtype=np.int64), reward, next_obs, done)
    losses = [agent.update() for _ in range(150)]
    assert np.mean(losses[-10:]) < 0.5 * np.mean(losses[:10])


# -- determinism and failure ---------------------------------------------------------------
@pytest.mark.parametrize("cls", AGENTS)
def test_same_seed_same_actions_and_losses(cls):
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()
    actions_a, losses_a = run(make(cls, seed=3))
    torch.manual_seed(123)                                   # global state must not matter
    np.random.seed(123)
    actions_b, losses_b = run(make(cls, seed=3))
    np.testing.assert_array_equal(actions_a, actions_b)
    assert losses_a == losses_b and losses_a[-1] is not None
    actions_c, _ = run(make(cls, seed=4))
    assert (actions_a != actions_c).any()
    torch.set_rng_state(torch_state)
    np.random.set_state(np_state)


@pytest.mark.parametrize("cls", AGENTS)
def test_agent_leaves_global_rng_alone(cls):
    agent = make(cls)
    torch_state, np_state = torch.get_rng_state(), np.random.get_state()[1].copy()
    run(agent, 20)
    assert torch.equal(torch.get_rng_state(), torch_state)
    np.testing.assert_array_equal(np.random.get_state()[1], np_state)


@pytest.mark.parametrize("cls", AGENTS)
def test_nan_reward_is_rejected(cls):
    agent = make(cls)
    obs = np.zeros(OBS_DIM, dtype=np.float32)
    with pytest.raises(FloatingPointError, match="reward"):
        agent.store(obs, agent.act(obs), float("nan"), obs, False)


def test_bad_action_is_rejected():
    agent = make(DDQNAgent)
    obs = np.zeros(OBS_DIM, dtype=np.float32)
    for bad in ([0, 8, 0, 0], [0, 0, 0], [-1, 0, 0, 0]):           # branch 1 has 8 actions
        with pytest.raises(ValueError, match="action"):
            agent.store(obs, np.array(bad), 0.0, obs, False)


@pytest.mark.parametrize("cls", AGENTS)
def test_nan_loss_names_the_update(cls):
    agent = make(cls)
    bad = np.full(OBS_DIM, np.nan, dtype=np.float32)
    for _ in range(CONFIG.batch_size):
        agent.store(bad, np.zeros(len(SIZES), dtype=np.int64), 0.0, bad, False)
    with pytest.raises(FloatingPointError, match="at update 1"):
        agent.update()


# -- persistence ---------------------------------------------------------------------------
@pytest.mark.parametrize("cls", AGENTS)
def test_save_load_round_trip(cls, tmp_path):
    agent = make(cls, seed=5)
    run(agent, 40)
    path = tmp_path / "agent.pt"
    agent.save(path)
    loaded = cls.load(path)
    assert loaded.steps == agent.steps and loaded.updates == agent.updates
    assert loaded.config == agent.config
    obs = np.random.default_rng(9).standard_normal((20, OBS_DIM)).astype(np.float32)
    for o in obs:
        np.testing.assert_array_equal(loaded.act(o, explore=False), agent.act(o, explore=False))
    for o in obs:                                            # RNG states travel too
        np.testing.assert_array_equal(loaded.act(o), agent.act(o))
    with pytest.raises(ValueError, match="not a"):
        (DDQNAgent if cls is FDQNAgent else FDQNAgent).load(path)


def test_state_dict_round_trip_between_agents():
    a, b = make(FDQNAgent, seed=1), make(FDQNAgent, seed=2)
    run(a, 30)
    b.load_state_dict(a.state_dict())
    obs = np.ones(OBS_DIM, dtype=np.float32)
    np.testing.assert_array_equal(a.act(obs, explore=False), b.act(obs, explore=False))


def test_bad_arguments():
    with pytest.raises(ValueError, match="total_steps"):
        FDQNAgent(OBS_DIM, SIZES, CONFIG, 0, 0)
    with pytest.raises(ValueError, match="branch_sizes"):
        DDQNAgent(OBS_DIM, [], CONFIG, 10, 0)
    with pytest.raises(ValueError, match="learning_starts"):
        DDQNAgent(OBS_DIM, SIZES, CONFIG, 10, 0, learning_starts=-1)


# -- the fast update is the textbook one ---------------------------------------------------
@pytest.mark.parametrize("cls", AGENTS)
@pytest.mark.parametrize("grad_clip", [10.0, 1e-3])              # 1e-3: the clipping path
def test_update_matches_an_autograd_reference(cls, grad_clip):
    """One update equals the same step written with autograd, clip_grad_norm_ and
    torch.optim.Adam(fused=True), on the same batch and noise."""
    config = CONFIG.replace(grad_clip=grad_clip)
    agent, ref = make(cls, seed=2, config=config), make(cls, seed=2, config=config)
    for obs, next_obs, reward, done in transitions(CONFIG.batch_size + 3):
        for a in (agent, ref):
            a.store(obs, np.zeros(len(SIZES), dtype=np.int64), reward, next_obs, done)
    loss = agent.update()

    batch = ref.buffer.sample(CONFIG.batch_size, ref.beta)          # the same draw
    ref.online.train()
    ref.online.reset_noise()
    ref.target.reset_noise()
    obs, next_obs = torch.from_numpy(batch.obs), torch.from_numpy(batch.next_obs)
    q_sa, q_next = ref.online.forward_pair(obs, torch.from_numpy(batch.actions), next_obs)
    with torch.no_grad():
        q_target = ref.target(next_obs).gather(2, q_next.argmax(2, keepdim=True)).squeeze(2)
        y = torch.from_numpy(batch.rewards) + config.gamma * (1 - torch.from_numpy(batch.dones)) * q_target.mean(1)
    elementwise = torch.nn.functional.smooth_l1_loss(q_sa, y[:, None].expand_as(q_sa), reduction="none")
    loss_ref = (elementwise.mean(1) * torch.from_numpy(batch.weights)).mean()
    params = list(ref.online.parameters())
    optimizer = torch.optim.Adam(params, lr=config.lr, fused=True)
    loss_ref.backward()
    torch.nn.utils.clip_grad_norm_(params, grad_clip)
    optimizer.step()

    assert np.isclose(loss, loss_ref.item(), rtol=1e-6)
    for p, r in zip(agent.online.parameters(), params):
        torch.testing.assert_close(p, r, rtol=1e-5, atol=1e-7)
    if cls is FDQNAgent:
        td = (q_sa.detach() - y[:, None]).abs().mean(1).numpy()
        leaves = agent.buffer.tree[batch.indices]
        last = {i: k for k, i in enumerate(batch.indices)}           # duplicates: the last wins
        expected = [(td[k] + config.per_eps) ** config.per_alpha for k in last.values()]
        np.testing.assert_allclose(agent.buffer.tree[np.array(list(last))], expected, rtol=1e-5)
        assert leaves.shape == batch.indices.shape


# -- FusedAdam -----------------------------------------------------------------------------
def test_fused_adam_is_torch_adam_bit_for_bit():
    g = torch.Generator().manual_seed(0)
    shapes = [(5, 3), (5,), (2, 5)]
    ours = [torch.nn.Parameter(torch.randn(*s, generator=g)) for s in shapes]
    theirs = [torch.nn.Parameter(p.detach().clone()) for p in ours]
    scaled = [torch.nn.Parameter(p.detach().clone()) for p in ours]
    a, b, c = FusedAdam(ours, lr=5e-3), torch.optim.Adam(theirs, lr=5e-3, fused=True), FusedAdam(scaled, lr=5e-3)
    for _ in range(5):
        grads = [torch.randn(*s, generator=g) for s in shapes]
        a.step([x.clone() for x in grads])
        for p, x in zip(theirs, grads):
            p.grad = x.clone()
        b.step()
        c.step([4 * x for x in grads], grad_scale=4.0)                # divided in the kernel
    for p, q, r in zip(ours, theirs, scaled):
        assert torch.equal(p, q) and torch.equal(p, r)
    # the state dicts are interchangeable
    d = torch.optim.Adam([torch.nn.Parameter(p.detach().clone()) for p in ours], lr=1.0, fused=True)
    d.load_state_dict(a.state_dict())
    e = FusedAdam([torch.nn.Parameter(p.detach().clone()) for p in ours], lr=1.0)
    e.load_state_dict(b.state_dict())
    assert d.param_groups[0]["lr"] == e.lr == 5e-3 and float(e._step) == 5.0
    for i in range(len(shapes)):
        torch.testing.assert_close(d.state[d.param_groups[0]["params"][i]]["exp_avg_sq"], e.exp_avg_sqs[i])

"""Our learner variants (docs/agents.md): VDN joint loss, shared beam head, per-GN beam credit,
the sigma floor; each against a hand-checkable case, plus a toy where a learned shared beam head
beats chance."""

import numpy as np
import pytest
import torch

from uavdc.agents import StackedAgent
from uavdc.config import AgentConfig

CONFIG = AgentConfig(hidden=(16, 16), batch_size=4, buffer_capacity=100)


def agent_of(learner, obs_dim, sizes, cfg, **kwargs):
    return StackedAgent(learner, obs_dim, sizes, cfg, 100, [0], learning_starts=4, **kwargs)


def set_constant_head(net, head_bias):
    """Zero every parameter (and the noise) so the head output is ``head_bias`` whatever the state."""
    with torch.no_grad():
        net.flat.zero_()
        net.layer(2)["bias"].copy_(torch.tensor(head_bias))
        if net.noisy:
            net.noise.zero_()


def fill(agent, action, reward, gn_rewards=None, n=4):
    for _ in range(n):
        agent.store(np.ones((1, 1)), np.array([action]), [reward], np.ones((1, 1)), False,
                    None if gn_rewards is None else np.asarray(gn_rewards)[None])


def test_vdn_loss_on_a_two_branch_toy_equals_the_closed_form():
    """Dueling, branches of 2 and 3 actions, head output [V, A_0(0..1), A_1(0..2)] constant."""
    cfg = CONFIG.replace(q_decomposition="vdn", gamma=0.5, noisy_sigma0=0.0, per_alpha=0.0)
    agent = agent_of("fdqn", 1, [2, 3], cfg)
    set_constant_head(agent.online, [1.0, 2.0, 0.0, 3.0, 0.0, 0.0])     # V=1; A_0=(2,0); A_1=(3,0,0)
    set_constant_head(agent.target, [0.5, 0.0, 4.0, 1.0, 1.0, 4.0])     # V'=.5; A'_0=(0,4); A'_1=(1,1,4)
    fill(agent, [1, 0], reward=2.0)
    # Q(s, a=(1, 0)) = V + (A_0(1) - mean A_0) + (A_1(0) - mean A_1) = 1 + (0 - 1) + (3 - 1) = 2
    # a* at s' from the online net: (0, 0); Q'(s', a*) = 0.5 + (0 - 2) + (1 - 2) = -2.5
    # y = 2 + 0.5 * -2.5 = 0.75; TD = 2 - 0.75 = 1.25 -> Huber = 1.25 - 0.5 = 0.75
    assert np.isclose(agent.update()[0], 0.75)
    # the BDQ mean target on the same toy differs: per-branch Q = (1+(0-1), 1+(3-1)) = (0, 3),
    # Q'_b(a*) = (0.5 - 2, 0.5 - 1) = (-1.5, -0.5), y = 2 + 0.5 * -1 = 1.5,
    # Huber(0 - 1.5) = 1.0, Huber(3 - 1.5) = 1.0 -> 1.0
    bdq = agent_of("fdqn", 1, [2, 3], cfg.replace(q_decomposition="branch_mean"))
    set_constant_head(bdq.online, [1.0, 2.0, 0.0, 3.0, 0.0, 0.0])
    set_constant_head(bdq.target, [0.5, 0.0, 4.0, 1.0, 1.0, 4.0])
    fill(bdq, [1, 0], reward=2.0)
    assert np.isclose(bdq.update()[0], 1.0)


def test_vdn_without_dueling_sums_the_branch_q():
    cfg = CONFIG.replace(q_decomposition="vdn", gamma=0.5)
    agent = agent_of("ddqn", 1, [2, 3], cfg)
    set_constant_head(agent.online, [1.0, 0.0, 0.0, 2.0, 0.0])          # Q_0=(1,0), Q_1=(0,2,0)
    set_constant_head(agent.target, [3.0, 0.0, 1.0, 1.0, 0.0])
    fill(agent, [0, 1], reward=0.0)
    # Q(s, (0, 1)) = 1 + 2 = 3; a* = (0, 1), Q'(s', a*) = 3 + 1 = 4; y = 0 + 0.5 * 4 = 2; Huber(1) = 0.5
    assert np.isclose(agent.update()[0], 0.5)


def test_dueling_branch_values_centre_the_advantages():
    """Q_b(a) = V + A_b(a) - mean A_b, so the mean of Q_b over b's actions is V."""
    agent = agent_of("fdqn", 3, [2, 3, 3], CONFIG)
    out = torch.randn(1, 5, 1 + 8, generator=torch.Generator().manual_seed(0))      # [S, B, n_head]
    for b, n in enumerate([2, 3, 3]):
        q = torch.stack([agent.branch_values(out, torch.full((1, 5, 3), a))[0][..., b] for a in range(n)], -1)
        torch.testing.assert_close(q.mean(-1), out[..., 0])
        offset = 1 + sum([2, 3, 3][:b])
        torch.testing.assert_close(q - q.mean(-1, keepdim=True),
                                   out[..., offset:offset + n] - out[..., offset:offset + n].mean(-1, keepdim=True))


def test_per_gn_credit_beam_branch_k_regresses_on_reward_k():
    """Branches [2 flight, 2 beam branches of 3]: beam k's TD error is gn_reward_k - Q_k."""
    cfg = CONFIG.replace(beam_credit="per_gn", gamma=0.5)
    agent = agent_of("ddqn", 1, [2, 3, 3], cfg, beam_branches=2)
    set_constant_head(agent.online, [1.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 2.0])   # Q_f=(1,0); beams (0,.5,0), (0,0,2)
    set_constant_head(agent.target, [4.0, 0.0, 9.0, 9.0, 9.0, 9.0, 9.0, 9.0])
    fill(agent, [0, 1, 2], reward=1.0, gn_rewards=[0.5, 3.0])
    # flight: y = 1 + 0.5 * Q'_f(argmax online = 0) = 3, TD = 1 - 3 = -2 -> Huber 1.5
    # beam 0: Q = 0.5, r_0 = 0.5 -> 0; beam 1: Q = 2, r_1 = 3 -> Huber(1) = 0.5 (no bootstrap)
    assert np.isclose(agent.update()[0], (1.5 + 0.0 + 0.5) / 3)
    with pytest.raises(ValueError, match="gn_rewards"):
        agent.store(np.ones((1, 1)), np.array([[0, 0, 0]]), [0.0], np.ones((1, 1)), False)


def test_sigma_floor_keeps_the_noise():
    cfg = CONFIG.replace(noisy_sigma_floor=0.8, lr=0.05)
    agent = agent_of("fdqn", 3, [2, 3], cfg)
    rng = np.random.default_rng(0)
    for _ in range(60):
        o = rng.standard_normal((1, 3)).astype(np.float32)
        agent.store(o, agent.act(o), [float(rng.standard_normal())], o, False)
        agent.update()
    assert agent.updates > 50
    for sigma, n_in in agent.online.sigmas():
        assert sigma.abs().min() >= 0.8 * 0.5 / np.sqrt(n_in) * (1 - 1e-6)


def test_variant_fields_are_validated_and_default_off():
    assert AgentConfig().to_dict()["beam_head"] == "per_branch"
    with pytest.raises(ValueError, match="q_decomposition"):
        AgentConfig(q_decomposition="sum")
    with pytest.raises(ValueError, match="beam_credit"):
        agent_of("fdqn", 3, [2, 3], CONFIG.replace(beam_credit="per_gn"))              # no beam branches
    with pytest.raises(ValueError, match="gn_index"):
        agent_of("fdqn", 3, [2, 3], CONFIG.replace(beam_head="shared"), beam_branches=1)


def test_shared_beam_head_learns_angle_to_beam_on_a_toy():
    """Contextual bandit: K = 4 GNs, each with a feature u_k in [0, 1); the best of 6 beams is
    floor(6 u_k) and pays 1 (others 0), as a per-GN reward. A shared head trained with per-GN
    credit picks the right beam at least twice as often as chance (1/6) on fresh states
    (400 updates)."""
    K, W, rng = 4, 6, np.random.default_rng(0)
    gn_index = np.arange(K).reshape(K, 1)
    cfg = AgentConfig(hidden=(16, 16), batch_size=32, buffer_capacity=4000, lr=5e-3, gamma=0.0,
                      beam_head="shared", beam_credit="per_gn", beam_head_hidden=16, eps_start=1.0,
                      eps_end=1.0, target_update_interval=1, target_tau=1.0)
    agent = StackedAgent("ddqn", K, [2] + [W] * K, cfg, 10_000, [0], learning_starts=64, beam_branches=K,
                         gn_index=gn_index)
    for _ in range(400):
        u = rng.random((1, K)).astype(np.float32)
        action = agent.act(u)                                            # epsilon 1: uniform
        hits = (action[:, 1:] == np.floor(u * W)).astype(np.float32)
        agent.store(u, action, hits.sum(1), u, True, hits)
        agent.update()
    test = rng.random((200, 1, K)).astype(np.float32)
    picks = np.concatenate([agent.act(u, explore=False)[:, 1:] for u in test])
    accuracy = (picks == np.floor(test[:, 0] * W)).mean()
    assert accuracy > 2 / W, accuracy                                     # chance: 1/6


@pytest.mark.slow
def test_alo_plus_beams_follow_the_channel_in_the_literal_timing():
    """End to end on the real environment: ALO+ (shared beam head, per-GN credit) under the
    literal timing with the compact observation, after 100 short episodes, picks beams near each
    slot's best DFT beam: the mean index distance is well below a uniform pick's (about M/3).
    With the trunk embedding fed into the small shared head its hidden units all died, and it
    picked one beam for every GN and slot whatever the channel."""
    from uavdc.config import get_preset
    from uavdc.env import DataCollectionEnv
    from uavdc.training import train

    p = get_preset("quick")
    scenario = p.scenario.replace(slot_timing="transmit_then_move")
    agent = p.agent.replace(observation="compact", episodes=100, eval_episodes=1)
    trained = train("alo_plus", scenario, agent, seed=100).agent
    env = DataCollectionEnv(scenario, beamformer="codebook", observation="compact", layout_seed=100)
    chosen, best = [], []
    for episode in range(3):
        obs, _ = env.reset(seed=1000 + episode)
        done = False
        while not done:
            obs, _, done, _, info = env.step(trained.act(obs[None], explore=False)[0])
            sent = info["beam_chosen"] >= 0
            chosen += info["beam_chosen"][sent].tolist()
            best += info["beam_best"][sent].tolist()
    M = scenario.num_antennas
    uniform_distance = (M * M - 1) / (3 * M)  # E|X - b| for X uniform on 0..M-1, averaged over b
    assert len(chosen) > 50 and len(set(chosen)) > 3
    assert np.mean(np.abs(np.subtract(chosen, best))) < 0.6 * uniform_distance

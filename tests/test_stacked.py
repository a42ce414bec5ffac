"""The seed-stacked trainer: a seed's numbers never depend on which seeds share its stack."""

import numpy as np
import pytest
import torch

from uavdc.algorithms import ALGORITHMS
from uavdc.config import get_preset
from uavdc.training import train, train_stack
from uavdc.vec_env import VecDataCollectionEnv

LEARNERS = [name for name, a in ALGORITHMS.items() if a.learner is not None and a.beamformer != "sca"]
SMOKE = get_preset("smoke")
SMOKE = SMOKE.__class__(**{**SMOKE.__dict__, "agent": SMOKE.agent.replace(episodes=5)})  # ~35 updates
SEEDS = list(range(20, 30))


def _same(a, b) -> bool:
    a, b = a.to_dict(), b.to_dict()
    return a["history"] == b["history"] and a["eval"] == b["eval"]


@pytest.fixture(scope="module")
def stacks():
    """Every learner trained once as a stack of 10 seeds (smoke budget)."""
    return {name: train_stack(name, SMOKE.scenario, SMOKE.agent, SEEDS) for name in LEARNERS}


@pytest.mark.parametrize("algorithm", LEARNERS)
def test_a_seed_alone_equals_the_same_seed_in_a_stack_of_ten(stacks, algorithm):
    """Bit for bit: the training history (rewards, SDC, losses, exploration per episode), the
    evaluation on fresh fading and the final networks."""
    index = 3
    alone = train(algorithm, SMOKE.scenario, SMOKE.agent, SEEDS[index])
    in_stack = stacks[algorithm][index]
    assert _same(alone, in_stack)
    assert all(h is not None for h in alone.history["loss"][-1:])            # it did learn
    assert torch.equal(alone.agent.online.flat, in_stack.agent.online.flat)
    assert torch.equal(alone.agent.target.flat, in_stack.agent.target.flat)


def test_seeds_of_a_stack_differ(stacks):
    """The stack is not one seed copied ten times."""
    sdc = [r.to_dict()["eval"]["sdc"] for r in stacks["rla"]]
    assert len(set(sdc)) == len(sdc)


def test_a_failing_seed_leaves_its_stack_mates_unchanged(monkeypatch, stacks):
    """Seed index 2 gets a NaN reward mid-training: it alone fails, with the reason; the others
    finish with the numbers of the stack without the fault."""
    original = VecDataCollectionEnv.step
    calls = {"n": 0}

    def faulty(self, actions):
        obs, reward, terminated, truncated, infos = original(self, actions)
        calls["n"] += 1
        if calls["n"] == 20:
            reward = reward.copy()
            reward[2] = np.nan
        return obs, reward, terminated, truncated, infos

    monkeypatch.setattr(VecDataCollectionEnv, "step", faulty)
    results = train_stack("rla", SMOKE.scenario, SMOKE.agent, SEEDS)
    assert isinstance(results[2], FloatingPointError) and "non-finite reward" in str(results[2])
    for i, r in enumerate(results):
        if i != 2:
            assert _same(r, stacks["rla"][i]), i


def test_exported_agent_acts_as_the_stack_and_checkpoints(stacks, tmp_path):
    """A run's agent is its seed's stack of one; its checkpoint loads into a stack of one that
    acts as it does, greedy and exploring (the RNG states travel)."""
    from uavdc.agents import StackedAgent

    result = stacks["alo_plus"][0]
    agent = result.agent
    assert agent.S == 1 and agent.updates > 0 and len(agent.buffer) == agent.steps
    path = tmp_path / "agent.pt"
    result.save_checkpoint(path)
    loaded = StackedAgent.load(path)
    obs = np.random.default_rng(0).random((1, agent.obs_dim)).astype(np.float32)
    assert np.array_equal(agent.act(obs, explore=False), loaded.act(obs, explore=False))
    assert np.array_equal(agent.act(obs), loaded.act(obs))


def test_bad_stacks_are_refused():
    with pytest.raises(ValueError, match="repeated"):
        train_stack("rla", SMOKE.scenario, SMOKE.agent, [1, 1])
    with pytest.raises(ValueError, match="seed"):
        train_stack("rla", SMOKE.scenario, SMOKE.agent, [1, -2])
    with pytest.raises(ValueError, match="at least one"):
        train_stack("rla", SMOKE.scenario, SMOKE.agent, [])


def test_beam_onehot_names_each_codebook_direction():
    from uavdc.agents.networks import beam_onehot
    from uavdc.beamforming import codebook_directions

    for n in (8, 30, 50):
        sin = torch.as_tensor(codebook_directions(n), dtype=torch.float32)
        assert torch.equal(beam_onehot(sin, n), torch.eye(n))


@pytest.mark.parametrize("extra", [{"beam_input": "onehot"},
                                   {"beam_input": "onehot", "beam_loss": "transmitting"}])
def test_alo_plus_beam_variants_keep_a_seed_its_own(extra):
    cfg = SMOKE.agent.replace(**extra)
    stack = train_stack("alo_plus", SMOKE.scenario, cfg, [5, 6, 7])
    alone = train("alo_plus", SMOKE.scenario, cfg, 6)
    assert _same(stack[1], alone)
    assert alone.agent.online.layers[3][0] == len(alone.agent.gn_names) + SMOKE.scenario.num_codebook_beams


def test_beam_variants_name_what_they_need():
    with pytest.raises(ValueError, match="beam_input='onehot': needs beam_head='shared'"):
        train("alo", SMOKE.scenario, SMOKE.agent.replace(beam_input="onehot"), 0)
    with pytest.raises(ValueError, match="beam_loss='transmitting': needs beam_credit='per_gn'"):
        train("alo", SMOKE.scenario, SMOKE.agent.replace(beam_loss="transmitting"), 0)
    with pytest.raises(ValueError, match="beam_input"):
        SMOKE.agent.replace(beam_input="nope")


def test_masked_beam_loss_ignores_silent_gns():
    """With beam_loss='transmitting' a transition in which no GN transmitted moves no beam-head
    weight: its per-GN targets are masked out."""
    from uavdc.training import make_agent

    cfg = SMOKE.agent.replace(beam_head="shared", beam_credit="per_gn", beam_input="onehot",
                              beam_loss="transmitting", batch_size=4, learning_starts=4)
    venv = VecDataCollectionEnv(SMOKE.scenario, [0], "codebook", "compact")
    layout = venv.observation_layout
    stacked = make_agent("fdqn", venv.single_observation_space.shape[0], venv.single_action_space.nvec.tolist(),
                         cfg, 100, [0], 4, beam_branches=SMOKE.scenario.num_gns, gn_index=layout.gn_index,
                         gn_names=layout.gn_names)
    obs, _ = venv.reset(seed=[0])
    K = SMOKE.scenario.num_gns
    for _ in range(4):
        actions = np.stack([np.random.default_rng(0).integers(0, venv.single_action_space.nvec)])
        next_obs, reward, *_ = venv.step(actions)
        stacked.store(obs, actions, reward, next_obs, False, np.ones((1, K)), gn_mask=np.zeros((1, K), bool))
        obs = next_obs
    before = [p.detach().clone() for p in stacked.online.params]
    stacked.update()
    beam_params = range(12, 20)                       # beam_head.fc, beam_head.out: mu, sigma, bias
    # Adam's first step moves a parameter by lr * sign(g) unless g == 0 exactly
    assert all(torch.equal(before[i], stacked.online.params[i]) for i in beam_params)
    assert not torch.equal(before[0], stacked.online.params[0])


def test_greedy_warmup_fills_the_replay_with_the_greedy_flight():
    """warmup_policy='greedy': the warm-up episodes are the greedy flyer's (same SDC as the
    greedy reference on the training fading), and a seed stays its own."""
    from uavdc.evaluation import evaluate
    from uavdc.policies import make_policy
    from uavdc.training import _run_seeds

    cfg = SMOKE.agent.replace(warmup_policy="greedy", learning_starts=10 * SMOKE.scenario.num_slots)
    stack = train_stack("rla", SMOKE.scenario, cfg, [4, 5])
    alone = train("rla", SMOKE.scenario, cfg, 5)
    assert _same(stack[1], alone)
    env = VecDataCollectionEnv(SMOKE.scenario, [5]).single(0)
    greedy = make_policy("greedy", env)
    train_seed = _run_seeds(5)[0]
    (first,) = evaluate(greedy, env, 1, seed=train_seed)
    assert alone.history["sdc"][0] == pytest.approx(first.sdc, rel=1e-9)


def test_greedy_codebook_warmup_demonstrates_the_observed_strongest_beams():
    """warmup_policy='greedy_codebook' (codebook learners): the warm-up episodes are the
    greedy_codebook reference's on the training fading; other learners are refused before any
    work, naming the field."""
    from uavdc.evaluation import evaluate
    from uavdc.policies import make_policy
    from uavdc.training import _run_seeds

    cfg = SMOKE.agent.replace(warmup_policy="greedy_codebook", learning_starts=10 * SMOKE.scenario.num_slots)
    alone = train("alo_plus", SMOKE.scenario, cfg, 5)
    env = VecDataCollectionEnv(SMOKE.scenario, [5], "codebook").single(0)
    (first,) = evaluate(make_policy("greedy_codebook", env), env, 1, seed=_run_seeds(5)[0])
    assert alone.history["sdc"][0] == pytest.approx(first.sdc, rel=1e-9)
    with pytest.raises(ValueError, match="warmup_policy='greedy_codebook'.*codebook"):
        train("rla", SMOKE.scenario, cfg, 5)


def test_a_sweep_refuses_a_variant_its_algorithm_cannot_train_before_any_job():
    from sweeps.jobs import expand_jobs
    from uavdc.overrides import parse_overrides

    with pytest.raises(ValueError, match=r"beam_input='onehot'.*'rla'"):
        expand_jobs(["fig_training"], "smoke", overrides=parse_overrides(["agent.beam_input=onehot"]))
    jobs = expand_jobs(["fig_training"], "smoke", algorithms=["alo_plus", "greedy_codebook"],
                       overrides=parse_overrides(["agent.beam_input=onehot", "agent.beam_loss=transmitting"]))
    assert {j.algorithm for j in jobs} == {"alo_plus", "greedy_codebook"}


@pytest.mark.parametrize("algorithm", ["rla", "ddqn_alo"])
def test_validation_selects_the_best_round_and_leaves_training_alone(stacks, algorithm):
    """``validation_every``: the training history is the plain run's bit for bit (the rounds
    draw from no training stream), the selected episode is the round with the highest
    validation return, its network is what evaluation scores, and a seed alone selects what it
    selects inside the stack."""
    from uavdc.env import DataCollectionEnv
    from uavdc.evaluation import evaluate
    from uavdc.training import _run_seeds, greedy_policy

    cfg = SMOKE.agent.replace(validation_every=2, validation_episodes=2)
    index = 3
    results = train_stack(algorithm, SMOKE.scenario, cfg, SEEDS)
    plain = stacks[algorithm]
    for r, p in zip(results, plain):
        history = dict(r.history)
        scores = history.pop("validation")
        assert history == p.history
        ran = [(e, v) for e, v in enumerate(scores, start=1) if v is not None]
        # a round after the updates start, every 2 episodes and after the last one
        assert [e for e, _ in ran] == [e for e in range(1, cfg.episodes + 1)
                                      if p.history["loss"][e - 1] is not None and (e % 2 == 0 or e == cfg.episodes)]
        best = max(ran, key=lambda ev: ev[1])
        assert r.timing["selected_episode"] == best[0]
        if best[0] == cfg.episodes:                   # the last round won: the plain run's network
            assert r.to_dict()["eval"] == p.to_dict()["eval"]
    assert {r.timing["selected_episode"] for r in results} != {cfg.episodes}  # selection did choose
    changed = next(i for i, r in enumerate(results) if r.timing["selected_episode"] != cfg.episodes)
    assert not torch.equal(results[changed].agent.online.flat, plain[changed].agent.online.flat)  # an earlier network
    # the evaluation is the selected network's: replaying it on the eval stream gives the record
    r = results[changed]
    env = DataCollectionEnv(SMOKE.scenario, ALGORITHMS[algorithm].beamformer, cfg.observation,
                            layout_seed=SEEDS[changed])
    again = evaluate(greedy_policy(r.agent), env, cfg.eval_episodes, seed=_run_seeds(SEEDS[changed])[1])
    assert [e.sdc for e in again] == [e.sdc for e in r.evaluation]
    alone = train(algorithm, SMOKE.scenario, cfg, SEEDS[index])
    assert _same(alone, results[index])
    assert alone.timing["selected_episode"] == results[index].timing["selected_episode"]


def test_validation_options_are_checked():
    from uavdc.config import AgentConfig

    with pytest.raises(ValueError, match="validation_every"):
        AgentConfig(validation_every=-1)
    with pytest.raises(ValueError, match="validation_episodes"):
        AgentConfig(validation_episodes=0)


def test_the_demonstration_margin_term_is_dqfds():
    """max_a [Q_b(a) + l (a != a_E)] - Q_b(a_E), averaged over branches: 0 where the demonstrated
    action leads every other by at least the margin, else the shortfall (two runs of branches,
    sizes 3 and 2; dueling's V column 0 is not read)."""
    from types import SimpleNamespace

    from uavdc.agents.stacked import StackedAgent

    me = SimpleNamespace(config=SimpleNamespace(demo_margin=1.0),
                         online=SimpleNamespace(size_runs=((1, 2, 3), (7, 1, 2))))
    out = torch.tensor([[[9.0, 5.0, 1.0, 0.0, 0.0, 0.5, 2.0, 3.0, 3.5]]])       # [S=1, B=1, 9]
    actions = torch.tensor([[[0, 2, 1]]])                # branch 0 takes 5.0, branch 1 2.0, branch 2 3.5
    terms = StackedAgent._margin_terms(me, out, actions)
    # branch 0: max(5, 1+1, 0+1) - 5 = 0; branch 1: max(0+1, 0.5+1, 2) - 2 = 0;
    # branch 2: max(3+1, 3.5) - 3.5 = 0.5
    assert torch.allclose(terms, torch.tensor([[0.5 / 3]]))
    actions = torch.tensor([[[1, 0, 0]]])                # 1.0 (max 5+1 -> 5), 0.0 (2+1 -> 3), 3.0 (3.5+1 -> 1.5)
    assert torch.allclose(StackedAgent._margin_terms(me, out, actions), torch.tensor([[(5 + 3 + 1.5) / 3]]))


def test_demonstration_loss_keeps_a_seed_its_own_and_needs_demonstrations():
    cfg = SMOKE.agent.replace(warmup_policy="greedy", demo_loss_weight=1.0, demo_margin=2.0)
    stack = train_stack("rla", SMOKE.scenario, cfg, SEEDS[:3])
    alone = train("rla", SMOKE.scenario, cfg, SEEDS[1])
    assert _same(alone, stack[1])
    plain = train("rla", SMOKE.scenario, cfg.replace(demo_loss_weight=0.0), SEEDS[1])
    assert alone.history["loss"] != plain.history["loss"]                      # the term is in the loss
    with pytest.raises(ValueError, match="demo_loss_weight"):
        SMOKE.agent.replace(demo_loss_weight=1.0)                              # uniform warm-up: no demos
    with pytest.raises(ValueError, match="buffer_capacity"):
        train("rla", SMOKE.scenario, cfg.replace(buffer_capacity=20), 0)


def test_a_seeds_mean_over_episodes_or_updates_does_not_depend_on_its_stack():
    """The per-episode loss and the validation score average n rows of [S]; a seed's column
    alone (S = 1) gives the bits it gives inside a stack of 10, from n = 8 rows on too, where
    ``np.mean(axis=0)`` sums one column pairwise and a stack row by row."""
    from uavdc.training import _mean_over_rows

    rng = np.random.default_rng(0)
    pairwise_differs = False
    for n in (1, 7, 8, 9, 10, 33, 120):
        rows = rng.standard_normal((n, 10)) * 1e3
        for s in (0, 3, 9):
            alone = _mean_over_rows(list(rows[:, s:s + 1]))
            assert alone.shape == (1,) and alone[0] == _mean_over_rows(rows)[s]
            pairwise_differs |= np.mean(rows[:, s:s + 1], axis=0)[0] != np.mean(rows, axis=0)[s]
    assert pairwise_differs      # what the helper is for: numpy's own mean does differ here


def test_the_counted_beam_rows_are_the_full_beam_heads_values_and_gradients():
    """ALO+'s update reads the shared beam head on the counted rows only (the transmitting GNs,
    in per-seed chunks): the stored beams' values there are the full head's, zero elsewhere,
    and a loss on them has the full head's gradient, to float rounding (same mathematics). One
    seed counts no row, one more rows than a chunk holds."""
    from uavdc.training import make_agent

    cfg = SMOKE.agent.replace(beam_head="shared", beam_credit="per_gn", beam_input="onehot",
                              beam_loss="transmitting", batch_size=8)
    venv = VecDataCollectionEnv(SMOKE.scenario, [0], "codebook", "compact")
    layout, nvec = venv.observation_layout, venv.single_action_space.nvec
    K, S, B = SMOKE.scenario.num_gns, 3, 8
    agent = make_agent("fdqn", venv.single_observation_space.shape[0], nvec.tolist(), cfg, 100, [1, 2, 3], 4,
                       beam_branches=K, gn_index=layout.gn_index, gn_names=layout.gn_names)
    rng = np.random.default_rng(0)
    obs = torch.from_numpy(rng.uniform(-1, 1, (S, B, venv.single_observation_space.shape[0])).astype(np.float32))
    actions = torch.from_numpy(np.stack([[rng.integers(0, nvec) for _ in range(B)] for _ in range(S)]))
    mask = (rng.random((S, B, K)) < np.array([0.0, 0.2, 0.9])[:, None, None]).astype(np.float32)
    assert mask[0].sum() == 0 and mask[2].sum() > agent.BEAM_CHUNK
    J = agent._joint.stop
    weights = agent.online.weights("composed")
    rows = agent._beam_rows(obs, actions[..., J:], mask, weights)
    full = agent.online.head_output(obs, weights).gather(2, actions[..., J:] + agent.online.branch_offset[J:])
    full = full * torch.from_numpy(mask)
    torch.testing.assert_close(rows, full, rtol=1e-5, atol=1e-6)
    assert torch.equal(rows[torch.from_numpy(mask) == 0], torch.zeros(int((mask == 0).sum())))
    w = torch.from_numpy(rng.standard_normal((S, B, K)).astype(np.float32))
    g_rows = torch.autograd.grad((rows * w).sum(), agent.online.params, allow_unused=True, retain_graph=True)
    g_full = torch.autograd.grad((full * w).sum(), agent.online.params, allow_unused=True)
    for p, a, b in zip(agent.online.params, g_rows, g_full):              # None: no gradient at all
        torch.testing.assert_close(torch.zeros_like(p) if a is None else a, torch.zeros_like(p) if b is None else b,
                                   rtol=1e-4, atol=1e-6)
    assert g_rows[-1].abs().sum() > 0                                       # the beam head does learn

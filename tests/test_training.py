"""Training: every algorithm through the CLI, determinism, bad input, learning."""

import json
import subprocess
import sys

import numpy as np
import pytest

from uavdc.algorithms import ALGORITHMS
from uavdc.config import AgentConfig, Scenario, get_preset
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import evaluate
from uavdc.policies import RandomPolicy
from uavdc.training import config_from_dict, train


def cli(*args, check=True):
    return subprocess.run([sys.executable, "-m", "uavdc", *args], capture_output=True, text=True, check=check)


CLI_ALGORITHMS = sorted(set(ALGORITHMS) - {"rla_sca"})


def check_record(rec: dict, algorithm: str) -> None:
    """A run record of ``algorithm`` on the smoke preset, seed 0."""
    sc = get_preset("smoke").scenario
    assert rec["algorithm"] == algorithm and rec["seed"] == 0
    assert rec["scenario"] == sc.to_dict()
    episodes = get_preset("smoke").agent.episodes if ALGORITHMS[algorithm].learner else 0
    assert len(rec["history"]["reward"]) == len(rec["history"]["sdc"]) == episodes
    ev = rec["eval"]
    assert ev["sdc"] >= 0 and ev["energy_efficiency"] >= 0 and 0 <= ev["jain"] <= 1
    assert len(ev["trajectory"]) == sc.num_slots + 1 and len(ev["trajectory"][0]) == 2
    assert len(ev["gn_positions"]) == sc.num_gns


@pytest.mark.parametrize("algorithm", CLI_ALGORITHMS)
def test_every_algorithm_trains_and_records(algorithm):
    """In this process (the CLI of each is the slow tier's, rla's below)."""
    p = get_preset("smoke")
    check_record(json.loads(json.dumps(train(algorithm, p.scenario, p.agent, 0).to_dict())), algorithm)


@pytest.mark.parametrize("algorithm", [a if a == "rla" else pytest.param(a, marks=pytest.mark.slow)
                                       for a in CLI_ALGORITHMS])
def test_every_algorithm_runs_through_the_cli(algorithm, tmp_path):
    out = tmp_path / "run.json"
    res = cli("train", "--algorithm", algorithm, "--preset", "smoke", "--seed", "0", "--out", str(out))
    assert "SDC" in res.stdout
    check_record(json.loads(out.read_text()), algorithm)


def test_rla_with_sca_inner_loop_runs():
    sc = Scenario(num_gns=3, num_antennas=4, num_slots=4, mission_time=40.0, area=300.0)
    res = train("rla", sc, AgentConfig(episodes=1, eval_episodes=1, hidden=(16, 16), batch_size=2), 0,
                beamformer="sca")
    assert len(res.history["sdc"]) == 1 and res.evaluation[0].sdc >= 0


def test_same_seed_identical_record_in_process():
    """The fast tier's version of the next test: one process, two trainings of one seed."""
    p = get_preset("smoke")

    def record(seed):
        rec = train("rla", p.scenario, p.agent, seed).to_dict()
        rec.pop("timing")
        return json.loads(json.dumps(rec))

    first = record(3)
    assert record(3) == first and record(4)["eval"]["sdc"] != first["eval"]["sdc"]


@pytest.mark.slow
def test_same_seed_identical_json(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for path in (a, b):
        cli("train", "--algorithm", "rla", "--preset", "smoke", "--seed", "3", "--out", str(path))
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    for rec in (ra, rb):
        rec.pop("timing")
    assert ra == rb
    c = tmp_path / "c.json"
    cli("train", "--algorithm", "rla", "--preset", "smoke", "--seed", "4", "--out", str(c))
    assert json.loads(c.read_text())["eval"]["sdc"] != ra["eval"]["sdc"]


def test_unknown_algorithm_lists_valid_names():
    res = cli("train", "--algorithm", "ppo", check=False)
    assert res.returncode == 2
    for name in ALGORITHMS:
        assert name in res.stderr


@pytest.mark.parametrize("flag", [["--episodes", "0"], ["--episodes", "-3"], ["--eval-episodes", "0"]])
def test_non_positive_budget_is_an_error(flag):
    res = cli("train", "--algorithm", "rla", *flag, check=False)
    assert res.returncode == 2 and "episodes" in res.stderr and "must be >= 1" in res.stderr


def test_bad_override_names_field():
    res = cli("train", "--algorithm", "rla", "--set", "num_antennas=0", check=False)
    assert res.returncode == 2 and "num_antennas=0" in res.stderr


def test_diverging_training_stops_with_clear_error(monkeypatch, capsys):
    # No in-range configuration diverges (the config's ranges refuse e.g. out_penalty=1e300 with
    # exit 2), so make the environment's reward overflow float32 replay storage instead: the
    # loss turns non-finite and `train` must stop with exit 3 and say why.
    from uavdc import __main__ as cli_main
    from uavdc.vec_env import VecDataCollectionEnv as Env  # what training steps

    real_step = Env.step

    def overflowing_step(self, actions):
        obs, reward, terminated, truncated, infos = real_step(self, actions)
        return obs, reward * 0 + 1e300, terminated, truncated, infos

    monkeypatch.setattr(Env, "step", overflowing_step)
    code = cli_main.main(["train", "--algorithm", "rla", "--preset", "smoke", "--no-progress"])
    assert code == 3 and "non-finite loss" in capsys.readouterr().err


def test_out_of_range_penalty_is_refused_before_training():
    res = cli("train", "--algorithm", "rla", "--set", "out_penalty=1e300", check=False)
    assert res.returncode == 2 and "out_penalty" in res.stderr


def test_checkpoint_round_trip(tmp_path):
    from uavdc.agents import StackedAgent
    from uavdc.training import greedy_policy

    preset = get_preset("smoke")
    res = train("rla", preset.scenario, preset.agent, 0)
    path = tmp_path / "agent.pt"
    res.save_checkpoint(path)
    loaded = StackedAgent.load(path)
    env = DataCollectionEnv(preset.scenario, layout_seed=0)
    obs, _ = env.reset(seed=1)
    assert np.array_equal(greedy_policy(loaded)(obs, {}), greedy_policy(res.agent)(obs, {}))
    assert greedy_policy(loaded)(obs, {}).shape == env.action_space.shape


def test_config_round_trip():
    preset = get_preset("quick")
    sc, ag = config_from_dict(preset.scenario.to_dict(), preset.agent.to_dict())
    assert sc == preset.scenario and ag == preset.agent
    with pytest.raises(ValueError, match="unknown config field"):
        config_from_dict({"warp": 9}, {})


# a small world where flying matters: 5 GNs in 600 m x 600 m, coverage 150 m
LEARNING_SCENARIO = Scenario(area=600.0, num_gns=5, num_antennas=8, coverage_radius=150.0,
                             num_slots=20, mission_time=200.0)


@pytest.mark.slow
def test_rla_learns_to_beat_random():
    agent = get_preset("quick").agent
    learned, rand = [], []
    for seed in range(3):
        res = train("rla", LEARNING_SCENARIO, agent, seed)
        learned.append(np.mean([r.sdc for r in res.evaluation]))
        env = DataCollectionEnv(LEARNING_SCENARIO, layout_seed=seed)
        rand.append(np.mean([r.sdc for r in evaluate(RandomPolicy(env, seed), env, agent.eval_episodes, seed)]))
    assert np.mean(learned) > 1.3 * np.mean(rand), (learned, rand)


def _smoke(**agent_changes):
    preset = get_preset("smoke")
    return preset.scenario, preset.agent.replace(**agent_changes)


def test_reward_scale_scales_what_the_learner_stores_not_the_history():
    scenario, agent = _smoke(reward_scale=0.25, episodes=1)
    result = train("rla", scenario, agent, seed=3)
    n = scenario.num_slots
    stored = result.agent.buffer.rewards[0, :n].astype(np.float64)
    assert len(result.agent.buffer) == n
    # the history keeps the environment's reward; the replay holds 0.25 of it
    assert stored.sum() == pytest.approx(0.25 * result.history["reward"][0], rel=1e-5)


def test_random_warmup_acts_uniformly_then_hands_over_to_the_network():
    scenario, agent = _smoke(random_warmup=True, learning_starts=12, episodes=2)
    a = train("rla", scenario, agent, seed=5)
    b = train("rla", scenario, agent, seed=5)
    off = train("rla", scenario, agent.replace(random_warmup=False), seed=5)
    acts = lambda r: r.agent.buffer.actions[0, :len(r.agent.buffer)].copy()  # noqa: E731
    assert np.array_equal(acts(a), acts(b))  # one seed drives the warm-up draws too
    warm, net = acts(a)[:12], acts(off)[:12]
    assert not np.array_equal(warm, net)
    # the untrained network repeats itself; uniform draws cover many levels of every branch
    sizes = np.asarray(a.agent.branch_sizes)
    assert all(len(set(warm[:, b])) > 1 for b in range(len(sizes)) if sizes[b] > 1)
    # after the warm-up the two runs share nothing but the seed: the network acts again
    assert len(a.agent.buffer) == 2 * scenario.num_slots


def test_agent_options_checked():
    with pytest.raises(ValueError, match="reward_scale"):
        AgentConfig(reward_scale=-1.0)
    with pytest.raises(ValueError, match="random_warmup"):
        AgentConfig(random_warmup="yes")


def test_train_every_sets_how_many_updates_a_run_makes():
    """`train_every=k` updates once every k environment steps after the warm-up; 1 (the default)
    updates every step."""
    preset = get_preset("smoke")
    agent = preset.agent.replace(episodes=4)
    every_step = train("rla", preset.scenario, agent, 0).agent.updates
    every_other = train("rla", preset.scenario, agent.replace(train_every=2), 0).agent.updates
    assert every_step > 10
    assert every_other == pytest.approx(every_step / 2, abs=1)


def test_updates_per_step_repeats_each_update():
    """`updates_per_step=k` makes k gradient updates whenever one is due (a replay ratio of k),
    each on its own minibatch; at 1 (the default) the run is the one-update run bit for bit."""
    preset = get_preset("smoke")
    agent = preset.agent.replace(episodes=4)
    once = train("rla", preset.scenario, agent, 0)
    twice = train("rla", preset.scenario, agent.replace(updates_per_step=2), 0)
    assert once.agent.updates > 10 and twice.agent.updates == 2 * once.agent.updates
    assert twice.history["sdc"] != once.history["sdc"]
    again = train("rla", preset.scenario, agent.replace(updates_per_step=1), 0)
    assert again.history == once.history

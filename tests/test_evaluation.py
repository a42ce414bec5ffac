"""uavdc.evaluation's discounted return (the learner's own objective), how it reaches MLflow and
the runs tables, and the premise of pairing learners with heuristics by seed: one seed, one GN
layout and one evaluation fading stream, whatever the policy."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from sweeps.export import RESULT_COLUMNS, _result_row
from sweeps.tracking import result_metrics
from uavdc import training
from uavdc.config import Scenario, get_preset
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import EpisodeResult, discounted_return, evaluate, summarise
from uavdc.policies import GreedyCodebookPolicy, GreedyPolicy, RandomPolicy

SMALL = Scenario(num_gns=5, num_antennas=4, num_slots=8, mission_time=80.0)


# -- the discounted return ------------------------------------------------------------------

def test_discounted_return_hand_computed():
    assert discounted_return([1.0, 1.0, 1.0], 0.5) == pytest.approx(1.75)
    assert discounted_return([1.0, 2.0, 4.0], 0.5, reward_scale=0.1) == pytest.approx(0.1 * (1 + 1 + 1))
    assert discounted_return([3.0, 5.0], 0.0) == pytest.approx(3.0)          # gamma 0: r[1] only
    assert discounted_return([3.0, 5.0], 1.0) == pytest.approx(8.0)          # gamma 1: the sum
    assert discounted_return([], 0.9) == 0.0
    for bad in (-0.1, 1.5, True, "0.9"):
        with pytest.raises(ValueError, match="gamma="):
            discounted_return([1.0], bad)
    with pytest.raises(ValueError, match="reward_scale="):
        discounted_return([1.0], 0.9, reward_scale=float("nan"))


def _result(rewards, discounted=None) -> EpisodeResult:
    return EpisodeResult(reward=float(sum(rewards)), sdc=1.0, energy_efficiency=1.0, jain=1.0,
                         fairness_fraction=1.0, per_gn=np.ones(2), trajectory=np.zeros((2, 2)),
                         out_of_area=0, rewards=np.asarray(rewards, dtype=float),
                         discounted_return=discounted)


def test_summarise_discounted_return_is_the_results_own_or_absent():
    results = [_result([1.0, 1.0, 1.0]), _result([2.0, 2.0, 2.0])]
    assert "discounted_return" not in summarise(results)
    assert "discounted_return_per_episode" not in summarise(results)
    assert "discounted_return" not in summarise([_result([1.0], 10.0), _result([1.0])])   # one lacks it
    s = summarise([_result([1.0], 10.0), _result([1.0], 20.0)])
    assert s["discounted_return"] == pytest.approx(15.0)
    assert s["discounted_return_per_episode"] == [10.0, 20.0]


def test_evaluate_records_per_slot_rewards_and_the_discounted_return():
    env = DataCollectionEnv(SMALL, layout_seed=3)
    plain = evaluate(GreedyPolicy(env), env, 2, seed=5)
    scored = evaluate(GreedyPolicy(env), env, 2, seed=5, gamma=0.9, reward_scale=0.01)
    for a, b in zip(plain, scored):
        assert a.rewards.shape == (SMALL.num_slots,)
        assert a.rewards.sum() == pytest.approx(a.reward)
        assert a.discounted_return is None
        np.testing.assert_array_equal(a.rewards, b.rewards)                 # the discount changes no draw
        assert a.sdc == b.sdc
        assert b.discounted_return == pytest.approx(
            0.01 * sum(0.9 ** n * r for n, r in enumerate(b.rewards)))
    s = summarise(scored)
    assert s["discounted_return"] == pytest.approx(np.mean([r.discounted_return for r in scored]))
    assert s["discounted_return_per_episode"] == [discounted_return(r.rewards, 0.9, 0.01) for r in plain]
    assert set(summarise(scored)) - set(summarise(plain)) == {"discounted_return",
                                                              "discounted_return_per_episode"}
    with pytest.raises(ValueError, match="gamma="):
        evaluate(GreedyPolicy(env), env, 1, seed=5, gamma=2.0)


def test_discounted_return_is_logged_and_exported_nan_for_old_runs():
    ev = {"sdc": 1e9, "energy_efficiency": 1e6, "jain": 0.5, "discounted_return": 12.5}
    logged = {key: value for key, value, _ in result_metrics({"eval": ev}, 1.0)}
    assert logged["discounted_return"] == 12.5
    old = {key for key, _, _ in result_metrics({"eval": {k: v for k, v in ev.items()
                                                         if k != "discounted_return"}}, 1.0)}
    assert "discounted_return" not in old
    assert "discounted_return" in RESULT_COLUMNS

    def run(metrics):
        return SimpleNamespace(
            data=SimpleNamespace(metrics=metrics, tags={"algorithm": "rla", "run_key": "k"},
                                 params={"seed": "0", "scenario.num_antennas": "30",
                                         "scenario.p_max": "0.1", "scenario.num_gns": "20"}),
            info=SimpleNamespace(run_id="r"))
    rows = pd.DataFrame([_result_row(run(logged), "fig_antenna", "smoke"),
                         _result_row(run({"sdc": 1e9}), "fig_antenna", "smoke")], columns=RESULT_COLUMNS)
    assert rows["discounted_return"].iloc[0] == 12.5
    assert pd.isna(rows["discounted_return"].iloc[1])


# -- one seed, one layout and one fading stream whatever the policy --------------------------

def _fading_calls(env) -> list:
    """Wrap ``env.channel.fading`` (a Gymnasium env's or a vector env's): each call appends
    (the subsets, every copy's generator state before it, the draws' shape), so two episodes
    that record equal lists drew equal random numbers."""
    calls, original = [], env.channel.fading

    def fading(links, rngs, subsets=None):
        states = [repr(rng.bit_generator.state["state"]) for rng in rngs]
        H = original(links, rngs, subsets)
        calls.append((None if subsets is None else [tuple(int(i) for i in idx) for idx in subsets], states, H.shape))
        return H
    env.channel.fading = fading
    return calls


@pytest.mark.parametrize("beamformer,observation,policy", [
    ("codebook", "compact", GreedyCodebookPolicy),   # the codebook learners and greedy_codebook
    ("fixed", "compact", GreedyPolicy),              # FBS's environment
    ("mmse", "summary", GreedyPolicy)])              # literal timing draws all K even in summary
def test_same_seed_two_policies_draw_identical_channels(beamformer, observation, policy):
    sc = get_preset("smoke").scenario
    assert sc.slot_timing == "transmit_then_move"                          # the default timing
    draws = []
    for make in (lambda env: RandomPolicy(env, seed=7), policy):
        env = DataCollectionEnv(sc, beamformer, observation, layout_seed=4)
        calls = _fading_calls(env)
        results = evaluate(make(env), env, 2, seed=11)
        draws.append((calls, env.gn_positions.copy(), [r.trajectory for r in results]))
    (calls_a, gns_a, path_a), (calls_b, gns_b, path_b) = draws
    np.testing.assert_array_equal(gns_a, gns_b)
    assert not all(np.array_equal(a, b) for a, b in zip(path_a, path_b))   # they fly differently
    assert len(calls_a) == 2 * (sc.num_slots + 1)                            # reset + every slot, per episode
    assert all(subset is None for subset, _, _ in calls_a)                   # the whole channel every time
    assert calls_a == calls_b


def test_move_then_transmit_with_summary_draws_depend_on_the_actions():
    """The one case the pairing shares the layout but not every draw (the report says so)."""
    sc = get_preset("smoke").scenario.replace(slot_timing="move_then_transmit")
    recorded = []
    for make in (lambda env: RandomPolicy(env, seed=7), GreedyPolicy):
        env = DataCollectionEnv(sc, "mmse", "summary", layout_seed=4)
        calls = _fading_calls(env)
        evaluate(make(env), env, 2, seed=11)
        recorded.append(calls)
    assert recorded[0] != recorded[1]


def test_a_learner_and_greedy_of_one_seed_are_evaluated_on_the_same_layout_and_fading(monkeypatch):
    """Through ``train``: the evaluation env of a learner and of a heuristic at seed s has the
    same GN layout, the same evaluation seed and the same sequence of fading draws."""
    seen = {}
    real = training.evaluate_stack

    def recording(policy, venv, episodes, seeds, **kwargs):
        calls = _fading_calls(venv)
        out = real(policy, venv, episodes, seeds, **kwargs)
        seen[len(seen)] = (list(seeds), venv.gn_positions.copy(), calls)
        return out
    monkeypatch.setattr(training, "evaluate_stack", recording)
    preset = get_preset("smoke")
    agent = preset.agent.replace(episodes=1, eval_episodes=2)
    for algorithm in ("alo", "greedy", "greedy_codebook"):   # codebook learner, both references
        training.train(algorithm, preset.scenario, agent, 3)
    (seed_l, gns_l, calls_l) = seen[0]
    assert len(calls_l) == 2 * (preset.scenario.num_slots + 1)
    for seed_h, gns_h, calls_h in (seen[1], seen[2]):
        assert seed_h == seed_l
        np.testing.assert_array_equal(gns_h, gns_l)
        assert calls_h == calls_l

"""The sweep's stacks: the seeds of one algorithm and grid point train in one process, each
still its own MLflow run, resumed and failed seed by seed."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from test_sweeps import all_runs, db_uri

from sweeps.jobs import expand_jobs, stack_jobs
from sweeps.run import SweepOptions, sweep

RUNNER = "sweep_runners:stacked_fake_run"


def _sweep(tmp_path, seeds, *, runner=RUNNER, algorithms=("rla", "greedy"), stack_size=10, db="db.sqlite",
           results="results", workers=1):
    return sweep(SweepOptions(["fig_training"], preset="smoke", seeds=seeds, algorithms=list(algorithms),
                              tracking_uri=db_uri(tmp_path, db), results_dir=tmp_path / results, runner=runner,
                              progress=False, stack_size=stack_size, workers=workers))


@pytest.fixture(autouse=True)
def fresh_workers():
    """Each test starts its own loky workers: they read ``$UAVDC_STACK_LOG`` when they start."""
    from sweeps.backends import _loky_executor

    _loky_executor(1).shutdown(wait=True)
    yield


def _calls(path):
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def test_stacks_group_the_seeds_of_a_learner_and_leave_references_alone():
    jobs = expand_jobs(["fig_antenna"], "smoke", seeds=5)
    units = stack_jobs(jobs, 3)
    assert sorted(j.run_key for u in units for j in u) == sorted(j.run_key for j in jobs)
    for unit in units:
        assert len(unit) <= 3
        assert len({(j.algorithm, j.scenario, j.agent) for j in unit}) == 1
        assert [j.seed for j in unit] == sorted(j.seed for j in unit)
        if unit[0].algorithm in ("greedy", "random", "greedy_codebook"):
            assert len(unit) == 1
    assert max(len(u) for u in units) == 3
    assert all(len(u) == 1 for u in stack_jobs(jobs, 1))
    with pytest.raises(ValueError, match="--stack-size"):
        stack_jobs(jobs, 0)


def test_one_run_per_seed_and_a_failing_seed_fails_alone(tmp_path, monkeypatch):
    log = tmp_path / "stacks.jsonl"
    monkeypatch.setenv("UAVDC_STACK_LOG", str(log))
    report = _sweep(tmp_path, 5)
    assert [c["seeds"] for c in _calls(log)] == [[0, 1, 2, 3, 4]]        # one stack, references alone
    runs = all_runs(db_uri(tmp_path))
    by_seed = {(r.data.params["algorithm"], int(r.data.params["seed"])): r.info.status for r in runs}
    assert by_seed[("rla", 3)] == "FAILED"
    assert all(status == "FINISHED" for key, status in by_seed.items() if key != ("rla", 3))
    assert len(runs) == 10
    (failed,) = report.failed.values()
    assert "injected non-finite loss for seed 3" in failed["error"]


def test_resume_runs_only_the_unfinished_seeds_as_a_stack(tmp_path, monkeypatch):
    log = tmp_path / "stacks.jsonl"
    monkeypatch.setenv("UAVDC_STACK_LOG", str(log))
    _sweep(tmp_path, 3)                      # seeds 0-2, all finish
    _sweep(tmp_path, 7)                      # seeds 0-6: 3-6 run, 3 fails
    assert [c["seeds"] for c in _calls(log)] == [[0, 1, 2], [3, 4, 5, 6]]
    report = _sweep(tmp_path, 7)             # only seed 3 again, alone (the single-seed form)
    assert [c["seeds"] for c in _calls(log)] == [[0, 1, 2], [3, 4, 5, 6]]
    assert len(report.skipped) == 13 and len(report.failed) == 1
    runs = all_runs(db_uri(tmp_path))
    finished = sorted(int(r.data.params["seed"]) for r in runs
                      if r.info.status == "FINISHED" and r.data.params["algorithm"] == "rla")
    assert finished == [0, 1, 2, 4, 5, 6]


def test_stack_size_one_runs_seed_by_seed(tmp_path, monkeypatch):
    log = tmp_path / "stacks.jsonl"
    monkeypatch.setenv("UAVDC_STACK_LOG", str(log))
    _sweep(tmp_path, 3, stack_size=1)
    assert _calls(log) == []


@pytest.mark.slow
def test_a_real_stacked_sweep_records_what_seed_by_seed_sweeps_record(tmp_path):
    """The real trainer through the sweep: stacks of 3 and one seed per process export the
    same numbers for every run."""
    tables, histories = [], []
    for size in (3, 1):
        _sweep(tmp_path, 3, runner="uavdc.training:run", algorithms=("rla", "alo_plus"), stack_size=size,
               db=f"db{size}.sqlite", results=f"results{size}", workers=2)
        table = pd.read_csv(tmp_path / f"results{size}" / "fig_training.csv")
        tables.append(table.sort_values(["algorithm", "seed"]).reset_index(drop=True))
        history = pd.read_csv(tmp_path / f"results{size}" / "fig_training_history.csv")
        history = history.drop(columns=[c for c in history if c in ("run_id", "run_key")])
        histories.append(history.sort_values(list(history.columns[:3])).reset_index(drop=True))
    columns = ["algorithm", "seed", "sdc", "energy_efficiency", "jain", "reward", "discounted_return", "served"]
    assert len(tables[0]) == 6
    pd.testing.assert_frame_equal(tables[0][columns], tables[1][columns])
    pd.testing.assert_frame_equal(histories[0], histories[1])

"""The sweep's schedule and progress: longest job first, ``--workers`` capped at the jobs with a
warning past the CPU count, an episode bar fed by the workers while they run, and no number
that depends on the bar.

Sweeps here use the stand-in runners of ``tests/sweep_runners.py`` (or the real runner on the
smoke preset, a second a run) and record to SQLite under ``tmp_path``.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pytest

from benchmarks import schedule_tail
from benchmarks.schedule_tail import recorded_tails, simulate
from sweeps import backends
from sweeps import run as sweeps_run
from sweeps.jobs import estimated_cost, expand_jobs, longest_first
from sweeps.progress import progress_file, read_progress_file
from sweeps.run import SweepOptions
from sweeps.worker import accepts_progress, execute
from uavdc.algorithms import REFERENCE_ALGORITHMS


def db_uri(tmp_path: Path, name: str = "db.sqlite") -> str:
    return f"sqlite:///{tmp_path / name}"


def sweep(figures, **options):
    return sweeps_run.sweep(SweepOptions(figures, **options))


def metrics_by_key(uri: str) -> dict:
    """run_key -> (metrics without timings, per-episode train/sdc) of the FINISHED runs."""
    from mlflow import MlflowClient

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("uavdc")
    out = {}
    for run in client.search_runs([exp.experiment_id], "attributes.status = 'FINISHED'"):
        history = [m.value for m in sorted(client.get_metric_history(run.info.run_id, "train/sdc"),
                                           key=lambda m: m.step)]
        out[run.data.tags["run_key"]] = (
            {k: v for k, v in run.data.metrics.items() if not k.endswith("_seconds")}, history)
    return out


# -- longest first ---------------------------------------------------------------------------

def test_cost_orders_algorithms_and_sizes_as_measured():
    """ALO (713 outputs at M = 30, K = 20) > RLA ~ FBS > DDQN-ALO at M = 10 > references ~ 0;
    more GNs, antennas (codebook learners) or episodes cost more; SCA costs more than MMSE."""
    jobs = {(j.algorithm, j.scenario.num_gns): j for j in expand_jobs(["fig_jain"], "paper", seeds=1)}
    rla, alo = jobs[("rla", 20)], jobs[("alo", 20)]
    assert estimated_cost(alo) > 2 * estimated_cost(rla)  # measured 2.4x on fig_power
    assert estimated_cost(jobs[("rla", 30)]) > estimated_cost(rla) > estimated_cost(jobs[("rla", 10)])
    assert 0 < estimated_cost(jobs[("greedy", 30)]) < 0.001 * estimated_cost(jobs[("rla", 10)])
    antenna = {(j.algorithm, j.scenario.num_antennas): j
               for j in expand_jobs(["fig_antenna"], "paper", seeds=1)}
    assert estimated_cost(antenna[("alo", 50)]) > estimated_cost(antenna[("alo", 10)])
    assert estimated_cost(antenna[("rla", 50)]) == estimated_cost(antenna[("rla", 10)])
    quick = expand_jobs(["fig_training"], "quick", seeds=1, algorithms=["rla"])[0]
    assert estimated_cost(quick) < estimated_cost(jobs[("rla", 20)]) / 5  # 60 vs 500 episodes
    sca = expand_jobs(["fig_inner_loop"], "quick", seeds=1)
    by_name = {j.algorithm: estimated_cost(j) for j in sca}
    assert by_name["rla_sca"] > 3 * by_name["rla"]
    # alo_plus's shared beam head costs ~1.7x ALO's step
    default = {j.algorithm: estimated_cost(j) for j in expand_jobs(["fig_training"], "paper", seeds=1)}
    assert default["alo_plus"] > 1.5 * default["alo"]


def test_longest_first_is_decreasing_and_independent_of_input_order():
    jobs = expand_jobs(["fig_jain", "fig_power"], "paper", seeds=3)
    order = longest_first(jobs)
    costs = [estimated_cost(j) for j in order]
    assert costs == sorted(costs, reverse=True)
    assert order[0].algorithm == "alo_plus" and order[0].scenario.num_gns == 30
    names = set(REFERENCE_ALGORITHMS)
    references = sum(j.algorithm in names for j in jobs)
    assert {j.algorithm for j in order[-references:]} == names
    shuffled = jobs[:]
    random.Random(0).shuffle(shuffled)
    assert [j.run_key for j in longest_first(shuffled)] == [j.run_key for j in order]
    # ties (the seeds of one point) in a fixed order: by name, so seed 0 before seed 1
    ties = [j for j in order if j.algorithm == "rla" and j.scenario.num_gns == 20
            and j.scenario.p_max == order[0].scenario.p_max]
    assert [j.seed for j in ties] == sorted(j.seed for j in ties)


def test_simulated_tail_shrinks_with_longest_first():
    """Hand-computable: 1, 1, 4 s on 2 workers end at 5 s with 4 s idle; 4, 1, 1 at 4 s, 2 s."""
    assert simulate([1, 1, 4], 2) == (5, 4)
    assert simulate([4, 1, 1], 2) == (4, 2)
    assert simulate([3], 2) == (3, 3)


def test_recorded_tail_is_the_wait_of_the_first_worker_to_run_out():
    """Sweep a: worker 1 ends at 10 s, worker 2 at 13 s -> tail 3 s over a 13 s span; sweep b has
    one worker (no tail); sweep c is below min_runs and left out."""
    records = [{"sweep": "a", "command": "fig_x", "pid": "1", "start": 0, "end": 4},
               {"sweep": "a", "command": "fig_x", "pid": "1", "start": 4, "end": 10},
               {"sweep": "a", "command": "fig_x", "pid": "2", "start": 0, "end": 13},
               {"sweep": "b", "command": "fig_y", "pid": "7", "start": 100, "end": 101},
               {"sweep": "b", "command": "fig_y", "pid": "7", "start": 101, "end": 103},
               {"sweep": "c", "command": "fig_z", "pid": "9", "start": 200, "end": 201}]
    table = recorded_tails(records, min_runs=2).set_index("sweep")
    assert list(table.index) == ["a", "b"]
    assert table.loc["a", ["runs", "workers", "span_s", "idle_tail_s"]].tolist() == [3, 2, 13, 3]
    assert table.loc["b", "workers"] == 1 and np.isnan(table.loc["b", "idle_tail_s"])


def test_recorded_tails_read_back_from_a_real_sweep(tmp_path, capsys):
    """A two-worker sweep into SQLite: ``--tracking URI`` finds it with every run and at most
    two worker processes, and its span covers the runs' seconds; an empty store is an error."""
    uri = db_uri(tmp_path)
    report = sweep(["fig_jain"], preset="smoke", seeds=1, algorithms=["rla", "greedy"],
                              workers=2, tracking_uri=uri, results_dir=tmp_path / "results",
                              runner="sweep_runners:fake_run", progress=False)
    assert report.ok
    assert schedule_tail.main(["--tracking", uri, "--min-runs", "1"]) == 0
    out = capsys.readouterr().out
    row = recorded_tails(schedule_tail.tracking_records(uri, "uavdc")).iloc[0]
    assert row["runs"] == len(report.finished) and 1 <= row["workers"] <= 2
    assert row["command"] in out and row["span_s"] >= 0
    assert schedule_tail.main(["--tracking", db_uri(tmp_path, "empty.sqlite")]) == 2
    assert "no sweep" in capsys.readouterr().err


def test_sweep_hands_jobs_to_the_workers_longest_first(tmp_path, monkeypatch):
    submitted = []
    real_run_stacks = sweeps_run.run_stacks

    def spy(stacks, **kwargs):
        if kwargs.get("idle") is not None:  # the sweep's stacks, not the fingerprint probes
            submitted.extend(j.run_key for stack in stacks for j in stack)
        return real_run_stacks(stacks, **kwargs)

    monkeypatch.setattr(sweeps_run, "run_stacks", spy)
    report = sweep(["fig_jain"], preset="smoke", seeds=1, tracking_uri=db_uri(tmp_path),
                              results_dir=tmp_path / "results", runner="sweep_runners:fake_run",
                              progress=False)
    assert report.ok
    expected = [j.run_key for j in longest_first(expand_jobs(["fig_jain"], "smoke", seeds=1))]
    assert submitted == expected == report.order
    first = next(j for j in report.jobs if j.run_key == submitted[0])
    assert first.algorithm == "alo_plus" and first.scenario.num_gns == max(j.scenario.num_gns for j in report.jobs)


# -- workers ---------------------------------------------------------------------------------

def test_workers_capped_at_the_jobs_and_warned_past_the_cpus(tmp_path, monkeypatch, capsys):
    pools = []
    real_executor = backends._loky_executor
    monkeypatch.setattr(backends, "_loky_executor", lambda n: pools.append(n) or real_executor(n))
    monkeypatch.setattr(backends.os, "cpu_count", lambda: 4)
    report = sweep(["fig_antenna"], preset="smoke", seeds=1, algorithms=["greedy"],
                              grid=[4, 8], workers=8, tracking_uri=db_uri(tmp_path),
                              results_dir=tmp_path / "results", runner="sweep_runners:fake_run",
                              progress=False)
    assert report.ok and len(report.finished) == 2
    assert report.workers == 2 and pools and set(pools) == {2}
    err = capsys.readouterr().err
    assert "--workers=8" in err and "4 CPUs" in err and "os.cpu_count()" in err

    # within the CPU count: no warning
    report = sweep(["fig_antenna"], preset="smoke", seeds=1, algorithms=["random"],
                              grid=[4, 8, 16], workers=4, tracking_uri=db_uri(tmp_path),
                              results_dir=tmp_path / "results", runner="sweep_runners:fake_run",
                              progress=False)
    assert report.workers == 3 and pools[-1] == 3
    assert "warning" not in capsys.readouterr().err


def test_dry_run_names_the_capped_workers_and_the_warning(monkeypatch, capsys):
    monkeypatch.setattr(backends.os, "cpu_count", lambda: 2)
    assert sweeps_run.main(["fig_trajectory", "--preset", "smoke", "--dry-run", "--workers", "16"]) == 0
    err = capsys.readouterr().err
    assert "2 jobs" in err and "at most 2 worker(s)" in err
    assert "--workers=16 exceeds the 2 CPUs" in err


# -- progress --------------------------------------------------------------------------------

def test_worker_counts_episodes_only_for_runners_that_take_progress(tmp_path):
    job = expand_jobs(["fig_training"], "smoke", seeds=1, algorithms=["rla"])[0]
    assert accepts_progress(lambda a, s, g, seed, progress=None: None)
    assert accepts_progress(lambda a, s, g, seed, **kwargs: None)
    assert not accepts_progress(lambda a, s, g, seed: None)
    outcome = execute(job, "sweep_runners:episodic_run", str(tmp_path))
    assert outcome["ok"] and read_progress_file(tmp_path / job.run_key) == (outcome["start_time"], 3)
    other = tmp_path / "other"
    other.mkdir()
    outcome = execute(job, "sweep_runners:fake_run", str(other))  # takes no progress: its start only
    assert outcome["ok"] and read_progress_file(other / job.run_key) == (outcome["start_time"], 0)
    assert read_progress_file(other / "not-started") is None
    # a retried job counts from 0; a write that fails never fails the job
    counter = progress_file(tmp_path / job.run_key, 12.5)
    counter(1, {})
    assert read_progress_file(tmp_path / job.run_key) == (12.5, 1)
    progress_file(tmp_path / "missing" / "x", 0.0)(1, {})


def test_loky_workers_report_episodes_while_they_run(tmp_path):
    """The sweep sees a job's episodes before the job returns (polled while the backend waits)."""
    jobs = expand_jobs(["fig_training"], "smoke", seeds=2, algorithms=["rla"],
                       overrides={"agent.episodes": 10})  # 2 jobs of 10 x 0.05 s
    returned: set[str] = set()
    partial: list[int] = []

    def poll():
        for job in jobs:
            found = read_progress_file(tmp_path / job.run_key)
            if job.run_key not in returned and found is not None and 0 < found[1] < 10:
                partial.append(found[1])

    for job, outcome in backends.run_stacks([(j,) for j in jobs], workers=2, runner="sweep_runners:episodic_run",
                                            progress_dir=str(tmp_path), idle=poll, interval=0.02):
        assert outcome["ok"]
        returned.add(job.run_key)
    assert partial, "no partial episode count seen while the jobs ran"
    assert all(read_progress_file(tmp_path / j.run_key)[1] == 10 for j in jobs)


def test_sweep_bar_counts_episodes_across_workers(tmp_path, capsys):
    report = sweep(["fig_training"], preset="smoke", seeds=2, algorithms=["rla", "greedy"],
                              overrides={"agent.episodes": 4}, tracking_uri=db_uri(tmp_path),
                              results_dir=tmp_path / "results", runner="sweep_runners:episodic_run",
                              progress=True)
    assert report.ok
    err = capsys.readouterr().err
    assert "8/8" in err and "episode/s" in err and "runs=4/4" in err  # 2 rla x 4; greedy: 0


def test_only_references_count_runs(tmp_path, capsys):
    sweep(["fig_training"], preset="smoke", seeds=2, algorithms=["greedy"],
                     tracking_uri=db_uri(tmp_path), results_dir=tmp_path / "results",
                     runner="sweep_runners:fake_run", progress=True)
    err = capsys.readouterr().err
    assert "2/2" in err and "run/s" in err


@pytest.mark.slow  # default tier: test_train_cli_bar_on_stderr_changes_no_number (the same callback)
def test_progress_changes_no_number_in_a_sweep(tmp_path, capsys):
    """The real runner on the smoke preset, the same jobs with the bar and without it."""
    kwargs = dict(preset="smoke", seeds=1, algorithms=["rla", "ddqn_alo"], runner="uavdc.training:run")
    with_bar = sweep(["fig_training"], tracking_uri=db_uri(tmp_path, "a.sqlite"),
                                results_dir=tmp_path / "a", progress=True, **kwargs)
    assert "episode" in capsys.readouterr().err
    without = sweep(["fig_training"], tracking_uri=db_uri(tmp_path, "b.sqlite"),
                               results_dir=tmp_path / "b", progress=False, **kwargs)
    assert "episode" not in capsys.readouterr().err  # --no-progress: no bar
    assert with_bar.ok and without.ok
    a, b = metrics_by_key(db_uri(tmp_path, "a.sqlite")), metrics_by_key(db_uri(tmp_path, "b.sqlite"))
    assert len(a) == 2 and a == b
    assert all(len(history) == 3 for _, history in a.values())


def test_train_cli_bar_on_stderr_changes_no_number(tmp_path, capsys):
    from uavdc.__main__ import main

    argv = ["train", "--algorithm", "rla", "--preset", "smoke", "--seed", "1", "--episodes", "4"]
    assert main([*argv, "--out", str(tmp_path / "bar.json")]) == 0
    captured = capsys.readouterr()
    assert "4/4" in captured.err and "episode" in captured.err and "episode/s" not in captured.out
    assert main([*argv, "--no-progress", "--out", str(tmp_path / "plain.json")]) == 0
    assert "episode/s" not in capsys.readouterr().err

    def numbers(name):
        record = json.loads((tmp_path / name).read_text())
        record.pop("timing")
        return record

    assert numbers("bar.json") == numbers("plain.json")


@pytest.mark.parametrize("flag", ["--progress", "--no-progress"])
def test_train_cli_accepts_both_flags_for_references(tmp_path, capsys, flag):
    from uavdc.__main__ import main

    assert main(["train", "--algorithm", "greedy", "--preset", "smoke", flag]) == 0
    assert "episode/s" not in capsys.readouterr().err  # a reference trains nothing: no bar

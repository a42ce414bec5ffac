"""Tests of the sweep engine (issue 4): job lists, MLflow records, resume, failures, backends.

Every sweep here records to a SQLite file under ``tmp_path`` and exports to ``tmp_path``; the
cheap ``random``/``greedy`` baselines (milliseconds per run) and the harness fakes of
``tests/sweep_runners.py`` keep the file within a couple of minutes on 2 cores. Longer checks are in
``test_sweeps_slow.py``.
"""

from __future__ import annotations

import collections
import contextlib
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from sweeps import run as sweeps_run
from sweeps.backends import check_tracking_for_cluster
from sweeps.export import RESULT_COLUMNS
from sweeps.export import main as export_main
from sweeps.figures import FIGURES
from sweeps.jobs import expand_jobs, run_key
from sweeps.tracking import default_tracking_uri, project_root
from uavdc.config import get_preset

ROOT = Path(__file__).resolve().parents[1]
CHEAP = "random,greedy"


# -- helpers ---------------------------------------------------------------------------------

def db_uri(tmp_path: Path, name: str = "db.sqlite") -> str:
    return f"sqlite:///{tmp_path / name}"


def cli(tmp_path: Path, *argv: str, db: str = "db.sqlite", results: str = "results") -> int:
    """``python -m sweeps.run ARGV`` in this process, on a tmp SQLite DB and results dir."""
    return sweeps_run.main([*argv, "--tracking-uri", db_uri(tmp_path, db),
                            "--results-dir", str(tmp_path / results), "--no-progress"])


def all_runs(uri: str, experiment: str = "uavdc") -> list:
    from mlflow import MlflowClient
    from mlflow.entities import ViewType

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return []
    return list(client.search_runs([exp.experiment_id], run_view_type=ViewType.ALL, max_results=5000))


def finished_per_key(runs) -> collections.Counter:
    return collections.Counter(r.data.tags["run_key"] for r in runs if r.info.status == "FINISHED")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def unreachable_port(silent: bool):
    """A loopback port nothing answers on: refused (``silent=False``: free, no listener), or
    silent (a listener whose kernel backlog accepts the connection and never replies)."""
    with socket.socket() as listener:
        if silent:
            listener.bind(("127.0.0.1", 0))
            listener.listen(8)
            yield listener.getsockname()[1]
        else:
            yield free_port()


def subprocess_env() -> dict[str, str]:
    # the project and tests/ (for the stand-in runners of sweep_runners.py)
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}


# -- job lists -------------------------------------------------------------------------------

def test_dry_run_lists_expected_jobs_and_shared_jobs_once(capsys):
    assert sweeps_run.main(["all", "--preset", "smoke", "--dry-run"]) == 0
    jobs = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    keys = [j["run_key"] for j in jobs]
    # (4 algorithms + our extra line alo_plus + 3 references) x 2 seeds x 4 distinct points
    assert len(keys) == len(set(keys)) == 64
    points = {(j["algorithm"], j["M"], j["P_max"], j["K"], j["seed"]) for j in jobs}
    expected = set()
    for alg in ("rla", "alo", "ddqn_alo", "fbs", "alo_plus", "random", "greedy", "greedy_codebook"):
        for seed in (0, 1):
            expected |= {(alg, m, 0.1, 20, seed) for m in (10, 30)}
            expected |= {(alg, 30, p, 20, seed) for p in (0.01, 0.1)}
            expected |= {(alg, 30, 0.1, k, seed) for k in (10, 20)}
    assert points == expected
    default = [j for j in jobs if (j["M"], j["P_max"], j["K"]) == (30, 0.1, 20)]
    assert len(default) == 16
    paper_figures = {n for n, f in FIGURES.items() if f.in_paper}
    assert "fig_inner_loop" not in paper_figures
    for job in default:  # the default point is one job that knows every figure it belongs to
        want = paper_figures - ({"fig_trajectory"} if job["algorithm"] != "rla" else set())
        assert set(job["figures"]) == want
    power = [j for j in jobs if j["P_max"] == 0.01]
    assert all({"fig_power", "fig_energy"} <= set(j["figures"]) for j in power)
    assert {j["preset"] for j in jobs} == {"smoke"}


def test_paper_grids_and_defaults():
    jobs = expand_jobs(["fig_antenna"], "paper")
    assert sorted({j.scenario.num_antennas for j in jobs}) == [10, 20, 30, 40, 50]
    # the paper's four + our extra line alo_plus + random, greedy, greedy_codebook
    assert len(jobs) == 5 * (4 + 1 + 3) * 10
    assert {j.algorithm for j in jobs} == {"rla", "alo", "ddqn_alo", "fbs", "alo_plus", "random", "greedy",
                                           "greedy_codebook"}
    assert len(expand_jobs(["fig_power"], "quick")) == 5 * 8 * 3
    assert sorted({j.scenario.p_max for j in expand_jobs(["fig_energy"], "paper")}) == [0.01, 0.02, 0.05, 0.1, 0.2]
    assert sorted({j.scenario.num_gns for j in expand_jobs(["fig_jain"], "paper")}) == [10, 15, 20, 25, 30]
    traj = expand_jobs(["fig_trajectory"], "paper")
    assert {j.algorithm for j in traj} == {"rla"} and len(traj) == 10
    # all four grid figures share the default point: 80 + 3 * 320 jobs
    assert len(expand_jobs(["all"], "paper")) == 80 + 3 * 320
    # --algorithms replaces the references too
    assert {j.algorithm for j in expand_jobs(["fig_jain"], "paper", algorithms=["rla"])} == {"rla"}


def test_first_seed_moves_the_seeds_off_the_evaluation_seeds():
    jobs = expand_jobs(["fig_training"], "paper", seeds=2, first_seed=100, algorithms=["rla"])
    assert [j.seed for j in jobs] == [100, 101]
    base = expand_jobs(["fig_training"], "paper", seeds=2, algorithms=["rla"])
    assert not {j.run_key for j in jobs} & {j.run_key for j in base}


def test_inner_loop_figure_pairs_rla_with_rla_sca_and_is_not_in_all():
    jobs = expand_jobs(["fig_inner_loop"], "quick", seeds=2)
    assert sorted((j.algorithm, j.seed) for j in jobs) == [("rla", 0), ("rla", 1),
                                                           ("rla_sca", 0), ("rla_sca", 1)]
    training = expand_jobs(["fig_training"], "quick", seeds=2, algorithms=["rla"])
    assert {j.run_key for j in training} <= {j.run_key for j in jobs}  # shared RLA runs
    assert not any("fig_inner_loop" in j.figures for j in expand_jobs(["all"], "quick"))


def test_run_key_hashes_configuration_not_figure_or_preset():
    a = expand_jobs(["fig_training"], "smoke", algorithms=["random"], seeds=1)[0]
    b = next(j for j in expand_jobs(["fig_antenna"], "smoke", algorithms=["random"], seeds=1)
             if j.scenario.num_antennas == 30)
    assert a.run_key == b.run_key == run_key("random", a.scenario, a.agent, 0)
    assert run_key("random", a.scenario.replace(p_max=0.2), a.agent, 0) != a.run_key
    assert run_key("random", a.scenario, a.agent, 1) != a.run_key
    assert run_key("greedy", a.scenario, a.agent, 0) != a.run_key
    # --grid 1 for a float field hashes like 1.0
    one = expand_jobs(["fig_power"], "smoke", algorithms=["random"], seeds=1, grid=[1])[0]
    assert one.run_key == run_key("random", a.scenario.replace(p_max=1.0), a.agent, 0)


def test_run_key_hashes_every_field_but_those_at_their_neutral_value():
    """The key is sha256 of the canonical JSON of the algorithm, the seed and every Scenario and
    AgentConfig field except those at their neutral value (uavdc.config.NEUTRAL_VALUES), so a
    change of any field changes it, a neutral field set to another value included."""
    import dataclasses
    import hashlib

    from sweeps.jobs import canonical_config
    from uavdc.config import NEUTRAL_VALUES, AgentConfig, Scenario

    sc, ag = Scenario(slot_timing="move_then_transmit"), AgentConfig()
    cfg = canonical_config("rla", sc, ag, 3)
    assert set(cfg) == {"algorithm", "seed", "scenario", "agent"}
    assert set(cfg["scenario"]) == {f.name for f in dataclasses.fields(Scenario)} - set(NEUTRAL_VALUES["scenario"])
    assert set(cfg["agent"]) == {f.name for f in dataclasses.fields(AgentConfig)} - set(NEUTRAL_VALUES["agent"])
    assert cfg["scenario"]["slot_timing"] == "move_then_transmit" and "beam_head" not in cfg["agent"]
    text = json.dumps(cfg, sort_keys=True, separators=(",", ":"))
    assert run_key("rla", sc, ag, 3) == hashlib.sha256(text.encode()).hexdigest()
    keys = {run_key("rla", sc, ag.replace(**{name: value}), 3) for name, value in
            {"beam_head_hidden": 32, "updates_per_step": 2, "demo_margin": 2.0, "lr": 1e-3}.items()}
    assert len(keys) == 4 and run_key("rla", sc, ag, 3) not in keys
    # every neutral value is a value of its field: the configuration at all of them is valid
    assert Scenario().replace(**NEUTRAL_VALUES["scenario"]) and AgentConfig().replace(**NEUTRAL_VALUES["agent"])


@pytest.mark.parametrize("section", ["scenario", "agent"])
def test_a_field_added_at_its_neutral_value_changes_no_key_and_setting_it_does(monkeypatch, section):
    """The staleness rule's promise: a new field whose default is its neutral value (the code
    computes as without it) leaves every key as it was, with no schema to bump and no run to
    adopt; a job that sets it is a new configuration. Its record without the field (a run made
    before it existed) reads back at the neutral value."""
    import dataclasses

    from uavdc import config
    from uavdc.training import config_from_dict

    base = {"scenario": config.Scenario, "agent": config.AgentConfig}[section]
    extended = dataclasses.make_dataclass(f"Extended{base.__name__}", [("toy_switch", float, 0.0)],
                                          bases=(base,), frozen=True)
    monkeypatch.setitem(config.NEUTRAL_VALUES[section], "toy_switch", 0.0)
    sc, ag = config.Scenario(), config.AgentConfig()
    before = run_key("rla", sc, ag, 0)
    configs = {"scenario": sc, "agent": ag}
    configs[section] = extended()
    assert run_key("rla", configs["scenario"], configs["agent"], 0) == before
    configs[section] = extended(toy_switch=0.5)
    assert run_key("rla", configs["scenario"], configs["agent"], 0) != before
    # a record without a neutral field holds it at its neutral value; without another, refused
    record = ag.replace(demo_margin=0.8).to_dict()
    del record["demo_margin"]
    assert config_from_dict(sc.to_dict(), record) == (sc, ag)
    del record["lr"]
    with pytest.raises(ValueError, match=r"missing config field.*agent\.lr"):
        config_from_dict(sc.to_dict(), record)


def test_a_runs_recorded_params_give_its_key_back_under_todays_rule():
    """Resume and export read a run only when its run_key is today's key of the configuration
    its params record (sweeps.tracking.recorded_run_key): a param missing at its neutral value is
    that value; a field today's code lacks, or a missing one without a neutral value, is no
    configuration of today's code."""
    import dataclasses
    from types import SimpleNamespace

    from sweeps.tracking import flatten_params, recorded_run_key

    job = expand_jobs(["fig_training"], "smoke", algorithms=["rla"], seeds=1)[0]
    job = dataclasses.replace(job, seed=4, scenario=job.scenario.replace(slot_timing="move_then_transmit"),
                              agent=job.agent.replace(random_warmup=False, hidden=(8, 16), lr=1e-3))

    def key(drop=(), **extra):
        params = {k: v for k, v in flatten_params(job).items() if k not in drop}
        return recorded_run_key(SimpleNamespace(data=SimpleNamespace(params={**params, **extra})))

    assert key() == job.run_key
    assert key(drop=("agent.demo_margin", "agent.updates_per_step")) == job.run_key
    assert key(drop=("agent.lr",)) is None and key(**{"agent.gone": "1"}) is None
    assert key(**{"agent.lr": "0.002"}) != job.run_key


# -- bad input -------------------------------------------------------------------------------

def test_unknown_figure_lists_the_valid_ones(tmp_path, capsys):
    assert cli(tmp_path, "fig_nope") == 2
    err = capsys.readouterr().err
    assert "fig_nope" in err
    assert all(name in err for name in [*FIGURES, "all"])
    assert not (tmp_path / "db.sqlite").exists()


@pytest.mark.parametrize("argv, needle", [
    (["fig_antenna", "--seeds", "-1"], "--seeds=-1"),
    (["fig_antenna", "--first-seed", "-3"], "--first-seed=-3"),
    (["fig_antenna", "--workers", "0"], "--workers=0"),
    (["fig_antenna", "--algorithms", "rla,nope"], "algorithm='nope'"),
    (["fig_antenna", "--grid", "10,0"], "num_antennas=0"),
    (["fig_jain", "--grid", "10,12.5"], "num_gns=12.5"),
    (["fig_power", "--grid", "0.1,-1"], "p_max=-1.0"),
    (["fig_training", "--grid", "10"], "--grid"),
    (["fig_antenna", "--set", "v_min=50"], "v_min=50"),
    (["fig_antenna", "--set", "agent.episodes=0"], "episodes=0"),
    (["fig_antenna", "--set", "nope=1"], "nope"),
    (["fig_antenna", "--preset", "huge"], "preset='huge'"),
    (["fig_antenna", "--scheduler", "tcp://127.0.0.1:1"], "--backend dask"),
    (["fig_antenna", "--runner", "no_such_module:run"], "no_such_module"),
])
def test_bad_input_fails_before_any_job_starts(tmp_path, capsys, argv, needle):
    extra = [] if "--preset" in argv else ["--preset", "smoke"]
    assert cli(tmp_path, *argv, *extra) == 2
    err = capsys.readouterr().err
    assert needle in err, err
    assert not (tmp_path / "db.sqlite").exists()  # nothing was opened, nothing ran


def test_unknown_algorithm_lists_the_valid_ones(tmp_path, capsys):
    assert cli(tmp_path, "fig_antenna", "--preset", "smoke", "--algorithms", "rlaa") == 2
    err = capsys.readouterr().err
    assert all(name in err for name in ("rla", "alo", "ddqn_alo", "fbs", "random", "greedy"))


def test_sqlite_refused_for_remote_dask_but_allowed_on_loopback(tmp_path, capsys):
    with pytest.raises(ValueError, match="mlflow server"):
        check_tracking_for_cluster("sqlite:///x.db", "tcp://10.1.2.3:8786")
    with pytest.raises(ValueError, match="remote Dask workers"):
        check_tracking_for_cluster("sqlite:///x.db", "tcp://127.0.0.1:8786", ["tcp://10.0.0.7:40001"])
    check_tracking_for_cluster("sqlite:///x.db", "tcp://127.0.0.1:8786", ["tcp://127.0.0.1:40001"])
    check_tracking_for_cluster("sqlite:///x.db", None)
    check_tracking_for_cluster("http://10.1.2.3:5000", "tcp://10.1.2.3:8786", ["tcp://10.0.0.7:1"])
    # through the CLI: refused at once, without connecting to anything (192.0.2.0/24 is TEST-NET)
    t0 = time.monotonic()
    assert cli(tmp_path, "fig_antenna", "--preset", "smoke", "--backend", "dask",
               "--scheduler", "tcp://192.0.2.1:8786") == 2
    assert time.monotonic() - t0 < 5
    assert "sqlite" in capsys.readouterr().err
    assert not (tmp_path / "db.sqlite").exists()


@pytest.mark.parametrize("silent", [False, True], ids=["refused", "silent"])
def test_unreachable_tracking_server_fails_within_seconds(tmp_path, capsys, silent):
    with unreachable_port(silent) as port:
        t0 = time.monotonic()
        rc = sweeps_run.main(["fig_antenna", "--preset", "smoke", "--algorithms", CHEAP, "--no-progress",
                              "--tracking-uri", f"http://127.0.0.1:{port}", "--connect-timeout", "2",
                              "--results-dir", str(tmp_path / "results")])
        elapsed = time.monotonic() - t0
    assert rc == 2
    assert elapsed < 10
    assert "tracking server unreachable" in capsys.readouterr().err


@pytest.mark.parametrize("silent", [False, pytest.param(True, marks=pytest.mark.slow)], ids=["refused", "silent"])
def test_unreachable_scheduler_fails_within_seconds(tmp_path, capsys, silent):
    with unreachable_port(silent) as port:
        t0 = time.monotonic()
        rc = cli(tmp_path, "fig_antenna", "--preset", "smoke", "--algorithms", CHEAP, "--backend", "dask",
                 "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "2")
        elapsed = time.monotonic() - t0
    assert rc == 2
    assert elapsed < 15
    assert "Dask scheduler unreachable" in capsys.readouterr().err


def test_default_tracking_uri_is_the_project_root_whatever_the_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert project_root() == ROOT
    assert default_tracking_uri() == f"sqlite:///{ROOT / 'mlflow.db'}"


# -- recording and resuming ------------------------------------------------------------------

@pytest.fixture(scope="module")
def smoke_sweep(tmp_path_factory):
    """One smoke sweep of every figure with the cheap baselines plus one learning algorithm
    (fbs), 2 workers, fresh SQLite DB; then the same command again."""
    tmp = tmp_path_factory.mktemp("smoke_sweep")
    argv = ("all", "--preset", "smoke", "--algorithms", f"{CHEAP},fbs", "--workers", "2")
    rc1 = cli(tmp, *argv)
    first = all_runs(db_uri(tmp))
    snapshot = {p.name: p.read_text() for p in (tmp / "results").glob("*.csv")}
    rc2 = cli(tmp, *argv)
    second = all_runs(db_uri(tmp))
    jobs = expand_jobs(["all"], "smoke", algorithms=["random", "greedy", "fbs"])
    return {"tmp": tmp, "rc": (rc1, rc2), "first": first, "second": second, "jobs": jobs,
            "csv": snapshot}


def test_smoke_sweep_records_every_job_exactly_once_all_finished(smoke_sweep):
    jobs, runs = smoke_sweep["jobs"], smoke_sweep["first"]
    assert smoke_sweep["rc"][0] == 0
    assert len(jobs) == 24
    assert len(runs) == len(jobs)
    assert {r.info.status for r in runs} == {"FINISHED"}
    assert finished_per_key(runs) == collections.Counter(j.run_key for j in jobs)


def test_second_run_adds_nothing(smoke_sweep):
    assert smoke_sweep["rc"][1] == 0
    assert sorted(r.info.run_id for r in smoke_sweep["second"]) == sorted(r.info.run_id for r in smoke_sweep["first"])
    current = {p.name: p.read_text() for p in (smoke_sweep["tmp"] / "results").glob("*.csv")}
    assert current == smoke_sweep["csv"]


def test_run_record_has_params_tags_metrics_and_artifacts(smoke_sweep):
    from mlflow import MlflowClient

    uri = db_uri(smoke_sweep["tmp"])
    client = MlflowClient(uri)
    job = next(j for j in smoke_sweep["jobs"] if j.algorithm == "fbs" and len(j.figures) > 4)
    run = next(r for r in smoke_sweep["first"] if r.data.tags["run_key"] == job.run_key)
    tags, params, metrics = run.data.tags, run.data.params, run.data.metrics
    assert tags["algorithm"] == "fbs" and tags["preset"] == "smoke" and tags["preset.smoke"] == "true"
    assert set(tags["figures"].split(",")) == set(job.figures)
    assert all(tags[f"figure.{f}"] == "true" for f in job.figures)
    assert len(tags["git_commit"]) == 40 or tags["git_commit"] == "unknown"
    assert tags["git_dirty"] in ("true", "false", "unknown")
    assert "version.torch" in tags and "version.numpy" in tags and "version.mlflow" in tags
    assert params["scenario.num_antennas"] == "30" and params["agent.episodes"] == str(job.agent.episodes)
    assert params["seed"] == str(job.seed)
    assert {"sdc", "energy_efficiency", "jain"} <= set(metrics)
    history = client.get_metric_history(run.info.run_id, "train/reward")
    assert [m.step for m in sorted(history, key=lambda m: m.step)] == list(range(1, job.agent.episodes + 1))
    names = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"run.json", "trajectory.json"} <= names
    artifact = client.download_artifacts(run.info.run_id, "run.json", str(smoke_sweep["tmp"]))
    stored = json.loads(Path(artifact).read_text())
    assert stored["eval"]["sdc"] == pytest.approx(metrics["sdc"])
    assert stored["algorithm"] == "fbs" and stored["seed"] == job.seed


def test_exported_tables_and_rebuild_from_mlflow_alone(smoke_sweep, tmp_path):
    csv = smoke_sweep["csv"]
    expected = {f"{f}.csv" for f in FIGURES if FIGURES[f].in_paper} | {
        "fig_training_history.csv", "fig_trajectory_path.csv", "fig_trajectory_gns.csv"}
    assert set(csv) == expected
    out = smoke_sweep["tmp"] / "results"
    antenna = pd.read_csv(out / "fig_antenna.csv")
    assert list(antenna.columns) == RESULT_COLUMNS
    assert len(antenna) == 3 * 2 * 2 and sorted(antenna.M.unique()) == [10, 30]
    # every row says which reading and network its numbers were computed under (the smoke preset's)
    smoke = get_preset("smoke")
    assert set(antenna.slot_timing) == {smoke.scenario.slot_timing}
    assert set(antenna.observation) == {smoke.agent.observation}
    assert set(antenna.hidden) == {"x".join(map(str, smoke.agent.hidden))}
    assert set(antenna.batch_size) == {smoke.agent.batch_size}
    assert set(antenna.omega) == {smoke.scenario.coverage_bonus}
    assert set(antenna.fixed_beams) == {smoke.scenario.fixed_beams}
    power, energy = pd.read_csv(out / "fig_power.csv"), pd.read_csv(out / "fig_energy.csv")
    assert set(energy.figure) == {"fig_energy"}
    pd.testing.assert_frame_equal(power.drop(columns="figure"), energy.drop(columns="figure"))
    history = pd.read_csv(out / "fig_training_history.csv")
    assert list(history.columns) == ["algorithm", "seed", "episode", "reward", "sdc"]
    assert set(history.algorithm) == {"fbs"}  # the heuristics have no training history
    assert len(history) == 2 * 3  # 2 seeds x 3 smoke episodes
    path = pd.read_csv(out / "fig_trajectory_path.csv")
    assert list(path.columns) == ["algorithm", "seed", "step", "x", "y", "altitude", "coverage_radius", "area"]
    gns = pd.read_csv(out / "fig_trajectory_gns.csv")
    assert list(gns.columns) == ["seed", "gn", "x", "y"] and len(gns) == 2 * 20
    # rebuild from MLflow alone
    assert export_main(["all", "--preset", "smoke", "--tracking-uri", db_uri(smoke_sweep["tmp"]),
                        "--results-dir", str(tmp_path)]) == 0
    assert {p.name: p.read_text() for p in tmp_path.glob("*.csv")} == csv


def test_job_shared_later_is_exported_with_every_figure(tmp_path):
    runner = ("--runner", "sweep_runners:fake_run")
    assert cli(tmp_path, "fig_training", "--preset", "smoke", "--algorithms", "random", *runner) == 0
    assert cli(tmp_path, "fig_antenna", "--preset", "smoke", "--algorithms", "random", *runner) == 0
    runs = all_runs(db_uri(tmp_path))
    assert len(runs) == 4  # 2 default-point runs reused, 2 new at M = 10
    antenna = pd.read_csv(tmp_path / "results" / "fig_antenna.csv")
    assert sorted(antenna.M) == [10, 10, 30, 30]


def test_job_that_raises_is_failed_with_its_error_while_others_finish(tmp_path, capsys):
    argv = ("fig_antenna", "--preset", "smoke", "--algorithms", CHEAP, "--runner", "sweep_runners:fail_odd_seeds")
    assert cli(tmp_path, *argv) == 1
    out = capsys.readouterr().out
    assert "FAILED" in out and "injected failure for seed 1" in out
    runs = all_runs(db_uri(tmp_path))
    status = collections.Counter(r.info.status for r in runs)
    assert status == {"FINISHED": 4, "FAILED": 4}
    from mlflow import MlflowClient
    client = MlflowClient(db_uri(tmp_path))
    for run in runs:
        if run.info.status == "FAILED":
            assert run.data.tags["seed"] == "1"
            assert "RuntimeError: injected failure for seed 1" in run.data.tags["error"]
            tb = Path(client.download_artifacts(run.info.run_id, "traceback.txt", str(tmp_path))).read_text()
            assert "Traceback" in tb and "fail_odd_seeds" in tb
    assert len(pd.read_csv(tmp_path / "results" / "fig_antenna.csv")) == 4  # what finished is exported
    # a restart retries the failed jobs only
    assert cli(tmp_path, *argv) == 1
    status = collections.Counter(r.info.status for r in all_runs(db_uri(tmp_path)))
    assert status == {"FINISHED": 4, "FAILED": 8}


@pytest.mark.parametrize("workers", [pytest.param("1", marks=pytest.mark.slow), "2"])
def test_worker_that_dies_is_failed_and_the_others_finish(tmp_path, workers):
    argv = ("fig_antenna", "--preset", "smoke", "--algorithms", CHEAP, "--runner", "sweep_runners:die_on_seed_one",
            "--workers", workers)
    assert cli(tmp_path, *argv) == 1
    runs = all_runs(db_uri(tmp_path))
    assert finished_per_key(runs) == collections.Counter(
        j.run_key for j in expand_jobs(["fig_antenna"], "smoke", algorithms=["random", "greedy"]) if j.seed == 0)
    failed = [r for r in runs if r.info.status == "FAILED"]
    assert {r.data.tags["seed"] for r in failed} == {"1"} and len(failed) == 4
    assert all("worker pool failed" in r.data.tags["error"] for r in failed)


def test_force_reruns_and_export_takes_the_newest(tmp_path):
    argv = ("fig_jain", "--preset", "smoke", "--algorithms", "random", "--seeds", "1", "--runner",
            "sweep_runners:fake_run")
    assert cli(tmp_path, *argv) == 0
    assert cli(tmp_path, *argv, "--force") == 0
    runs = all_runs(db_uri(tmp_path))
    assert finished_per_key(runs) == {k: 2 for k in finished_per_key(runs)} and len(runs) == 4
    newest = {}
    for r in runs:
        key = r.data.tags["run_key"]
        if key not in newest or r.info.end_time > newest[key].info.end_time:
            newest[key] = r
    table = pd.read_csv(tmp_path / "results" / "fig_jain.csv")
    assert sorted(table.run_id) == sorted(r.info.run_id for r in newest.values())


def test_orphaned_running_run_is_ignored_repeated_and_marked_killed(tmp_path):
    from mlflow import MlflowClient

    argv = ("fig_jain", "--preset", "smoke", "--algorithms", "random", "--seeds", "1", "--runner",
            "sweep_runners:fake_run")
    job = expand_jobs(["fig_jain"], "smoke", algorithms=["random"], seeds=1)[0]
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    client = MlflowClient(db_uri(tmp_path))
    exp = client.create_experiment("uavdc", artifact_location=(tmp_path / "art").as_uri())
    orphan = client.create_run(exp, tags={"run_key": job.run_key, "sweeps.parent_host": socket.gethostname(),
                                          "sweeps.parent_pid": str(dead.pid)}).info.run_id
    assert cli(tmp_path, *argv) == 0
    runs = {r.info.run_id: r for r in all_runs(db_uri(tmp_path))}
    assert runs[orphan].info.status == "KILLED"
    assert finished_per_key(runs.values()) == collections.Counter(
        j.run_key for j in expand_jobs(["fig_jain"], "smoke", algorithms=["random"], seeds=1))


@pytest.mark.parametrize("algorithms,seeds", [("rla,random", "1"),
                                               pytest.param("rla,fbs,random", "2", marks=pytest.mark.slow)])
def test_one_job_gives_identical_metrics_under_one_and_two_workers(tmp_path, algorithms, seeds):
    from mlflow import MlflowClient

    argv = ("fig_training", "--preset", "smoke", "--algorithms", algorithms, "--seeds", seeds)
    assert cli(tmp_path, *argv, "--workers", "1", db="one.sqlite") == 0
    assert cli(tmp_path, *argv, "--workers", "2", db="two.sqlite") == 0
    results = []
    for name in ("one.sqlite", "two.sqlite"):
        client = MlflowClient(db_uri(tmp_path, name))
        runs = {r.data.tags["run_key"]: r for r in all_runs(db_uri(tmp_path, name))}
        results.append({key: ({k: v for k, v in r.data.metrics.items() if not k.endswith("_seconds")},
                              [m.value for m in sorted(client.get_metric_history(r.info.run_id, "train/reward"),
                                                       key=lambda m: m.step)])
                        for key, r in runs.items()})
    assert len(results[0]) == len(algorithms.split(",")) * int(seeds)
    assert results[0] == results[1]
    # --workers 1 still runs every job in a worker process, not in the sweep's own
    assert str(os.getpid()) not in {r.data.tags["worker_pid"] for r in all_runs(db_uri(tmp_path, "one.sqlite"))}


@pytest.mark.slow  # the default tier reaches Dask in test_unreachable_scheduler_fails_within_seconds
def test_dask_local_cluster_on_loopback_runs_a_smoke_sweep(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        rc = cli(tmp_path, "fig_antenna", "--preset", "smoke", "--algorithms", CHEAP, "--backend", "dask",
                 "--scheduler", cluster.scheduler_address)
    assert rc == 0
    runs = all_runs(db_uri(tmp_path))
    assert finished_per_key(runs) == collections.Counter(
        j.run_key for j in expand_jobs(["fig_antenna"], "smoke", algorithms=["random", "greedy"]))
    assert {r.data.tags["sweeps.backend"] for r in runs} == {"dask"}
    assert len({r.data.tags["worker_pid"] for r in runs}) >= 1


# -- SIGKILL ---------------------------------------------------------------------------------

def _finished_in_db(db: Path) -> set[str]:
    """FINISHED run ids, read with plain sqlite3 (never initialise an MLflow store the sweep is
    creating)."""
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1) as con:
            return {row[0] for row in con.execute("SELECT run_uuid FROM runs WHERE status = 'FINISHED'")}
    except sqlite3.Error:
        return set()


def kill_and_resume(tmp_path: Path, argv: list[str], expected_keys: set[str], kill_after: list[int]) -> None:
    """Start the sweep, SIGKILL it once ``kill_after[i]`` runs have finished (for each i), then
    run it to the end; exactly one FINISHED run per job, none that finished before lost."""
    db = tmp_path / "db.sqlite"
    cmd = [sys.executable, "-m", "sweeps.run", *argv, "--tracking-uri", f"sqlite:///{db}",
           "--results-dir", str(tmp_path / "results"), "--no-progress"]
    finished_before: set[str] = set()
    for threshold in kill_after:
        log = open(tmp_path / f"kill_{threshold}.log", "w")
        proc = subprocess.Popen(cmd, cwd=ROOT, env=subprocess_env(), stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            deadline = time.monotonic() + 120
            while len(_finished_in_db(db)) < threshold:
                if proc.poll() is not None:
                    output = (tmp_path / f"kill_{threshold}.log").read_text()
                    pytest.fail(f"sweep ended before {threshold} runs: {output}")
                assert time.monotonic() < deadline, "no run finished in 120 s"
                time.sleep(0.02)
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            try:  # the loky workers and their resource tracker, in the session started above
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            log.close()
        now = _finished_in_db(db)
        assert finished_before <= now
        finished_before = now
    assert len(finished_before) < len(expected_keys), "killed too late to test a resume"
    done = subprocess.run(cmd, cwd=ROOT, env=subprocess_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    runs = all_runs(f"sqlite:///{db}")
    assert finished_per_key(runs) == collections.Counter(expected_keys)
    assert finished_before <= {r.info.run_id for r in runs if r.info.status == "FINISHED"}
    assert all(r.info.status in ("FINISHED", "KILLED", "RUNNING") for r in runs)


@pytest.mark.slow  # default tier: test_orphaned_running_run_is_ignored_repeated_and_marked_killed
def test_sigkill_mid_sweep_resumes_to_exactly_one_finished_run_per_job(tmp_path):
    argv = ["all", "--preset", "smoke", "--algorithms", CHEAP, "--seeds", "2", "--workers", "2",
            "--runner", "sweep_runners:slow_real_run"]
    keys = {j.run_key for j in expand_jobs(["all"], "smoke", algorithms=["random", "greedy"], seeds=2)}
    kill_and_resume(tmp_path, argv, keys, kill_after=[2])


@pytest.mark.slow  # default tier <= ~4 min on 2 cores; CI runs the slow tier
def test_sigterm_stops_the_sweep_and_exports_what_finished(tmp_path):
    db = tmp_path / "db.sqlite"
    cmd = [sys.executable, "-m", "sweeps.run", "fig_antenna", "--preset", "smoke", "--algorithms", CHEAP,
           "--seeds", "8", "--runner", "sweep_runners:sleepy_run", "--tracking-uri", f"sqlite:///{db}",
           "--results-dir", str(tmp_path / "results"), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=subprocess_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while len(_finished_in_db(db)) < 2:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=30)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == 130, output
    assert "interrupted" in output
    finished = _finished_in_db(db)
    assert 2 <= len(finished) < 32
    table = pd.read_csv(tmp_path / "results" / "fig_antenna.csv")
    assert set(table.run_id) == finished

"""The tuning studies: declarations as data (``results/tuning/<study>/study.toml``), one runner
that runs each configuration through the sweep's CLI, tables that name their commit."""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from sweeps import studies
from sweeps.jobs import expand_jobs
from sweeps.studies import (
    STUDIES,
    TUNING,
    Config,
    Rule,
    Study,
    history_commits,
    load_studies,
    load_study,
    run_study,
    summarise_study,
    sweep_argv,
)
from uavdc.overrides import parse_overrides
from uavdc.provenance import git_commit, project_root

OLD = ("agent.random_warmup=false", "agent.learning_starts=30")
W = ("agent.random_warmup=true", "agent.learning_starts=300")
TTM, COMPACT = "slot_timing=transmit_then_move", "agent.observation=compact"


def _net(h: int, b: int) -> tuple[str, str]:
    return (f"agent.hidden=[{h},{h}]", f"agent.batch_size={b}")


# The removed scripts results/tuning/run_study{,2,3,4,5}.sh, transcribed independently of
# the study declarations: study -> (MLflow experiment, {config: (export folder under results/tuning/,
# algorithms, first seed, number of seeds, --set overrides)}). Round 5 exported to /tmp/study5/X;
# its study exports to final/X.
SCRIPTED = {
    "r1_omega": ("uavdc-tuning", {
        "omega1": ("omega1", "rla,alo,ddqn_alo,fbs,random,greedy", 100, 2, OLD),
        "omega4": ("omega4", "rla,alo", 100, 2, (*OLD, "coverage_bonus=4")),
        "omega16": ("omega16", "rla,alo", 100, 2, (*OLD, "coverage_bonus=16"))}),
    "r2_warmup_scale": ("uavdc-tuning", {
        "base": ("base", "rla", 100, 4, OLD),
        "warmup": ("warmup", "rla", 100, 4, W),
        "scale": ("scale", "rla", 100, 4, (*OLD, "agent.reward_scale=0.01")),
        "warmup_scale": ("warmup_scale", "rla", 100, 4, (*W, "agent.reward_scale=0.01"))}),
    "r3_alo_reward_scale": ("uavdc-tuning", {
        "alo_default": ("alo_default", "alo", 100, 2, ()),
        "alo_scale": ("alo_scale", "alo", 100, 2, ("agent.reward_scale=0.01",))}),
    "netsize": ("uavdc-tuning-netsize", {
        **{f"h{h}b{b}": (f"netsize/h{h}b{b}", "rla,alo", 100, 3, _net(h, b))
           for h, b in ((256, 64), (128, 64), (64, 64), (128, 32), (64, 32), (256, 32))},
        "h256b64te2": ("netsize/h256b64te2", "rla,alo", 100, 3, ("agent.train_every=2",)),
        **{f"more_h{h}b{b}": (f"netsize/more_h{h}b{b}", "rla", 103, 3, _net(h, b))
           for h, b in ((256, 64), (128, 32), (64, 32))}}),
    "readings": ("uavdc-tuning-readings", {
        "ttm_summary": ("readings/ttm_summary", "rla,alo,random,greedy,greedy_codebook", 100, 3, (TTM,)),
        "ttm_compact": ("readings/ttm_compact", "rla,alo,greedy_codebook", 100, 3, (TTM, COMPACT)),
        "mtt_compact": ("readings/mtt_compact", "rla,alo,greedy_codebook", 100, 3, (COMPACT,)),
        "mtt_summary_refs": ("readings/mtt_summary_refs", "random,greedy,greedy_codebook", 100, 3, ()),
        "ttm_full": ("readings/ttm_full", "rla,alo", 100, 3, (TTM, "agent.observation=full"))}),
    "variants": ("uavdc-tuning-variants", {
        "plus": ("variants/plus", "alo_plus", 100, 3, (TTM, COMPACT)),
        "vdn": ("variants/vdn", "alo_vdn", 100, 3, (TTM, COMPACT)),
        "shared": ("variants/shared", "alo", 100, 3, (TTM, COMPACT, "agent.beam_head=shared"))}),
    "omega": ("uavdc-tuning-omega", {
        f"omega{w}": (f"omega/omega{w}", "rla,alo", 100, 3, (f"coverage_bonus={w}",)) for w in (1, 4, 16, 64)}),
    "final": ("uavdc-tuning-final", {
        "h64b32_rla": ("final/h64b32_rla", "rla", 100, 6, (TTM, COMPACT, *_net(64, 32))),
        "h64b32_alo": ("final/h64b32_alo", "alo,alo_plus,ddqn_alo,fbs", 100, 3, (TTM, COMPACT, *_net(64, 32))),
        "h256b64_rla": ("final/h256b64_rla", "rla", 103, 3, (TTM, COMPACT, *_net(256, 64))),
        "h256b64_bench": ("final/h256b64_bench", "ddqn_alo,fbs", 100, 3, (TTM, COMPACT, *_net(256, 64)))}),
}
OLD_STUDIES = [s for s in STUDIES.values() if s.ran_on is not None]
SUFFIX = re.compile(r"_s\d+-\d+$")


def _jobs(algorithms, first, n, overrides):
    return [(j.run_key, j.preset) for j in expand_jobs(["fig_training"], "paper", seeds=n, first_seed=first,
                                                      algorithms=list(algorithms),
                                                      overrides=parse_overrides(list(overrides)))]


def test_every_study_names_valid_overrides_and_tuning_seeds():
    for study in STUDIES.values():
        for name in study.configs:
            config = study.config(name)
            assert config.seeds[0] >= 100, (study.name, name)
            expand_jobs([study.figure], study.preset, seeds=1, algorithms=list(config.algorithms),
                        overrides=parse_overrides(list(config.overrides)))
        for override in study.defaults_then:
            parse_overrides([override])


def test_the_old_rounds_are_the_studies_their_scripts_ran():
    """Each old study expands into the job list its script ran (the same run keys and preset
    labels, so the same configurations, algorithms and seeds), exported into the script's
    folder, recorded under the script's experiment."""
    assert sorted(s.name for s in OLD_STUDIES) == sorted(SCRIPTED)
    for name, (experiment, configs) in SCRIPTED.items():
        study = STUDIES[name]
        assert study.mlflow_experiment == experiment
        assert list(study.configs) == list(configs), name
        for cname, (folder, algorithms, first, n, overrides) in configs.items():
            config = study.config(cname)
            assert study.folder(cname) == folder and config.seeds == (first, first + n), (name, cname)
            assert config.algorithms == tuple(algorithms.split(",")), (name, cname)
            assert _jobs(config.algorithms, *config.seeds[:1], n, config.overrides) == \
                _jobs(algorithms.split(","), first, n, overrides), (name, cname)


def test_every_old_study_records_its_commit_and_list_shows_it(capsys):
    assert studies.main(["list"]) == 0
    out = capsys.readouterr().out
    for study in OLD_STUDIES:
        assert re.fullmatch(r"[0-9a-f]{40}", study.ran_on) and study.commit_source
        assert f"ran on {study.ran_on[:7]}" in out
    assert out.count("a rerun runs on today's code and is exported with today's commit") == len(OLD_STUDIES)
    assert "ran on 18324e0" in out  # netsize's h256b64te2, rerun after train_every was fixed
    with pytest.raises(ValueError, match="40-hex"):
        Study("x", "q", {"a": ()}, ran_on="8ec7c75")
    with pytest.raises(ValueError, match="40-hex"):
        Study("x", "q", {"a": Config(ran_on="18324e0")})


def test_the_recorded_commits_are_commits_of_this_repository():
    root = project_root()
    shallow = subprocess.run(["git", "-C", str(root), "rev-parse", "--is-shallow-repository"],
                             capture_output=True, text=True)
    if shallow.returncode != 0 or shallow.stdout.strip() != "false":
        pytest.skip("needs the repository's full history")
    commits = {s.ran_on for s in OLD_STUDIES} | {c.ran_on for s in OLD_STUDIES for c in s.configs.values() if c.ran_on}
    for commit in commits:
        assert subprocess.run(["git", "-C", str(root), "cat-file", "-e", f"{commit}^{{commit}}"]).returncode == 0


def _table_folders():
    return sorted({p.parent.relative_to(TUNING).as_posix() for p in TUNING.rglob("*.csv")})


def test_every_folder_of_tables_belongs_to_a_study():
    owned = {s.name for s in STUDIES.values()} | {s.folder(n) for s in STUDIES.values() for n in s.configs}
    folders = _table_folders()
    assert folders
    assert [f for f in folders if SUFFIX.sub("", f) not in owned] == []


def test_every_table_names_its_commit():
    tables = sorted(TUNING.rglob("*.csv"))
    assert tables
    for table in tables:
        frame = pd.read_csv(table, dtype={"commit": str})
        assert "commit" in frame, table
        width = 10 if table.name.startswith("summary") else 40
        assert frame["commit"].str.fullmatch(rf"[0-9a-f]{{{width}}}(;[0-9a-f]{{{width}}})*").all(), table
    # an old round's tables hold the commits recorded in STUDIES; each configuration's own rows its own
    recorded = {s.ran_on for s in OLD_STUDIES} | {c.ran_on for s in OLD_STUDIES for c in s.configs.values() if c.ran_on}
    for study in OLD_STUDIES:
        for name in study.configs:
            config = study.config(name)
            table = TUNING / config.folder / "fig_training.csv"
            if not table.exists():
                continue
            frame = pd.read_csv(table)
            assert set(frame["commit"]) <= recorded, table
            own = frame[frame["algorithm"].isin(config.algorithms)
                        & frame["seed"].between(config.seeds[0], config.seeds[1] - 1)]
            assert config.ran_on in set(own["commit"]), table
        runs = TUNING / study.name / "runs.csv"
        if runs.exists():
            assert set(pd.read_csv(runs)["commit"]) == {study.config(n).ran_on for n in study.configs}


def test_no_absolute_path_and_no_hand_step_in_results_tuning():
    for path in TUNING.rglob("*"):
        if path.is_file():
            assert path.suffix not in (".sh", ".py"), path   # the runner is sweeps/studies.py
            text = path.read_bytes()
            for absolute in (b"/tmp/", b"/work/", b"/home/"):
                assert absolute not in text, (path, absolute)
    readme = (TUNING / "README.md").read_text()
    assert "run_study" not in readme and "collect.py" not in readme
    for name in STUDIES:
        assert f"`{name}`" in readme, name


def test_history_commits_follow_the_export_order():
    runs = pd.DataFrame({"algorithm": ["alo", "alo", "greedy", "rla"], "seed": [100, 100, 100, 100],
                         "commit": ["a" * 40, "b" * 40, "c" * 40, "d" * 40]})
    history = pd.DataFrame({"algorithm": ["alo"] * 4 + ["rla"] * 2, "seed": [100] * 6,
                            "episode": [1, 2, 1, 2, 1, 2]})
    assert list(history_commits(history, runs)) == ["a" * 40] * 2 + ["b" * 40] * 2 + ["d" * 40] * 2
    with pytest.raises(ValueError, match="history blocks"):
        history_commits(history.iloc[2:], runs)   # one ALO block for two runs of different commits
    with pytest.raises(ValueError, match="no run"):
        history_commits(pd.DataFrame({"algorithm": ["fbs"], "seed": [100], "episode": [1]}), runs)


def test_the_committed_histories_match_their_runs_tables():
    for history in TUNING.rglob("fig_training_history.csv"):
        frame = pd.read_csv(history)
        expected = history_commits(frame.drop(columns="commit"), pd.read_csv(history.with_name("fig_training.csv")))
        assert frame["commit"].equals(expected), history


def test_a_config_fills_in_the_study_and_an_old_table_summarises(tmp_path):
    study = STUDIES["r1_omega"]
    omega1 = study.config("omega1")
    assert omega1.overrides == OLD and omega1.ran_on == study.ran_on and study.folder("omega4") == "omega4"
    assert study.folder("omega4", (110, 112)) == "omega4_s110-111"
    assert STUDIES["r6_rla_optimiser"].folder("base") == "r6_rla_optimiser/base"
    assert Study("t", "q", {"a": ("agent.lr=1e-3",)}).configs["a"] == Config(("agent.lr=1e-3",))
    shutil.copytree(TUNING / "omega1", tmp_path / "omega1")
    summary = summarise_study(study, root=tmp_path)   # a round-1 table: no discounted return yet
    # against greedy (ALO and DDQN-ALO, held against greedy_codebook, which round 1 did not run: none)
    assert set(summary["learner"]) == {"rla", "fbs"} and (summary["seeds"] == 2).all()
    assert set(summary["commit"]) == {study.ran_on[:10]} and "discounted_return" not in summary
    assert (tmp_path / "r1_omega" / "summary.csv").exists()


def test_an_export_keeps_the_seeds_asked_for(tmp_path):
    table = tmp_path / "fig_training.csv"
    pd.DataFrame({"seed": [100, 109, 110, 119, 120], "sdc": range(5)}).to_csv(table, index=False)
    studies._keep_seeds([table], (110, 120))
    assert pd.read_csv(table)["seed"].tolist() == [110, 119]


def test_the_evaluation_seeds_are_refused():
    with pytest.raises(argparse.ArgumentTypeError, match="seeds 0-9"):
        studies._seed_range("0-9")
    assert studies._seed_range("110-119") == (110, 120)


DECLARED = json.loads((Path(__file__).parent / "data" / "studies_declared.json").read_text())
"""every study's configurations as the Python declaration that the study.toml files replaced
expanded them (overrides, parsed overrides, algorithms, seeds, folder, commit, experiment)"""


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def test_the_declarations_expand_to_the_configurations_declared_before():
    assert sorted(STUDIES) == sorted(DECLARED)
    rounds = [s.round for s in STUDIES.values()]
    assert rounds == sorted(rounds) and rounds[0] == 1     # listed in the order they ran
    for name, expected in DECLARED.items():
        study = STUDIES[name]
        assert (study.figure, study.preset, study.mlflow_experiment) == \
            (expected["figure"], expected["preset"], expected["experiment"]), name
        assert [list(study.seeds), list(study.algorithms), list(study.defaults_then)] == \
            [expected["seeds"], expected["algorithms"], expected["defaults_then"]], name
        assert list(study.configs) == list(expected["configs"]), name
        for cname, want in expected["configs"].items():
            config = study.config(cname)
            got = {"overrides": list(config.overrides),
                   "parsed": {k: _plain(v) for k, v in parse_overrides(list(config.overrides)).items()},
                   "algorithms": list(config.algorithms), "seeds": list(config.seeds), "folder": config.folder,
                   "ran_on": config.ran_on}
            assert got == want, (name, cname)


def test_every_configuration_runs_through_the_sweep_cli_with_its_job_list(capsys):
    """The runner's argv, given to ``sweeps.run.main`` with ``--dry-run``, lists exactly the jobs
    that the configuration's overrides, algorithms and seeds expand to."""
    from sweeps import run

    for study in STUDIES.values():
        for name in study.configs:
            config = study.config(name)
            first, stop = config.seeds
            assert run.main(sweep_argv(study, name, dry_run=True)) == 0
            listed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
            expected = expand_jobs([study.figure], study.preset, seeds=stop - first, first_seed=first,
                                   algorithms=list(config.algorithms),
                                   overrides=parse_overrides(list(config.overrides)))
            assert [(j["algorithm"], j["seed"], j["preset"], j["run_key"]) for j in listed] == \
                [(j.algorithm, j.seed, j.preset, j.run_key) for j in expected], (study.name, name)


def test_run_hands_each_configuration_to_the_sweep_cli_then_keeps_its_seeds(tmp_path, monkeypatch):
    calls = []

    def fake_main(argv):   # stands in for sweeps.run.main: exports every seed of the experiment
        calls.append(list(argv))
        out = Path(argv[argv.index("--results-dir") + 1])
        out.mkdir(parents=True, exist_ok=True)
        pd.DataFrame({"algorithm": ["rla"] * 3, "seed": [100, 110, 111], "sdc": [1.0, 2.0, 3.0]}).to_csv(
            out / "fig_training.csv", index=False)
        return 0

    monkeypatch.setitem(__import__("sys").modules, "sweeps.run", type("M", (), {"main": staticmethod(fake_main)}))
    study = Study("t", "q", {"a": ("agent.lr=1e-3",), "b": Config(algorithms=("alo",))}, overrides=("num_slots=20",))
    assert run_study(study, only=["a"], seeds=(110, 112), workers=1, progress=False, root=tmp_path) == 0
    assert calls == [["fig_training", "--preset", "paper", "--seeds", "2", "--first-seed", "110",
                      "--algorithms", "rla,greedy", "--experiment", "t",
                      "--results-dir", str(tmp_path / "t/a_s110-111"),
                      "--workers", "1", "--set", "num_slots=20", "--set", "agent.lr=1e-3", "--no-progress"]]
    assert pd.read_csv(tmp_path / "t" / "a_s110-111" / "fig_training.csv")["seed"].tolist() == [110, 111]
    assert sweep_argv(study, "b", tracking_uri="sqlite:///x.db", dry_run=True)[-3:] == \
        ["--tracking-uri", "sqlite:///x.db", "--dry-run"]
    with pytest.raises(ValueError, match="unknown configuration"):
        run_study(study, only=["c"], root=tmp_path)


STUDY_TOML = """\
round = 3
question = "a test"
algorithms = ["rla", "greedy"]
seeds = "100-103"
set = ["num_slots=20"]

[record]
verdict = "nothing adopted"

[configs.base]
set = []

[configs.lr]
set = ["agent.lr=1e-3"]
seeds = "110-119"
[configs.lr.rule]
text = "a mean above 400 on 8 seeds"
metric = "discounted_return"
wins_at_least = 8
mean_above = 400.0
"""


def test_a_declaration_reads_as_the_study_it_says(tmp_path):
    for name, text in (("t_one", STUDY_TOML), ("t_zero", STUDY_TOML.replace("round = 3", "round = 1"))):
        (tmp_path / name).mkdir()
        (tmp_path / name / "study.toml").write_text(text)
    studies = load_studies(tmp_path)
    assert list(studies) == ["t_zero", "t_one"]                       # by round
    study = studies["t_one"]
    assert study.mlflow_experiment == "t_one" and study.verdict == "nothing adopted"
    assert study.config("base") == Config(("num_slots=20",), ("rla", "greedy"), (100, 104), "t_one/base")
    lr = study.config("lr")
    assert lr.overrides == ("num_slots=20", "agent.lr=1e-3") and lr.seeds == (110, 120)
    assert lr.rule == Rule("a mean above 400 on 8 seeds", "discounted_return", 8, 400.0)


@pytest.mark.parametrize("edit, message", [
    (("seeds = \"100-103\"", "seeds = \"0-9\""), r"t/study.toml seeds: .*seeds 0-9 are kept"),
    (("round = 3", "rounds = 3"), r"t/study.toml: unknown key\(s\) \['rounds'\]"),
    (("[configs.base]\nset = []", "[configs.base]\nsets = []"), r"\[configs.base\]: unknown key\(s\) \['sets'\]"),
    (("set = [\"agent.lr=1e-3\"]", "set = \"agent.lr=1e-3\""), r"\[configs.lr\] set='agent.lr=1e-3': expected a list"),
    (("metric = \"discounted_return\"", "metric = \"reward\""), r"\[configs.lr\].rule: rule metric='reward'"),
    (("wins_at_least = 8\n", ""), r"\[configs.lr\].rule: .*wins_at_least"),
    (("verdict = \"nothing adopted\"", "ran_on = \"8ec7c75\""), r"ran_on='8ec7c75': give the full 40-hex"),
    (("question = \"a test\"", "question = "), r"t/study.toml: "),
    (("agent.lr=1e-3", "agent.lrate=1e-3"), r"t/study.toml: configuration 'lr': --set agent.lrate=1e-3: unknown"),
    (("agent.lr=1e-3", "agent.lr=-1"), r"t/study.toml: configuration 'lr': lr=-1.0"),
    (("algorithms = [\"rla\", \"greedy\"]", "algorithms = [\"rla\", \"ppo\"]"),
     r"configuration 'base': algorithm='ppo': unknown"),
])
def test_a_bad_declaration_is_refused_naming_its_file_and_key(tmp_path, edit, message):
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "study.toml").write_text(STUDY_TOML.replace(*edit))
    with pytest.raises(ValueError, match=message):
        load_study(tmp_path / "t" / "study.toml")


def test_a_rule_fixed_before_the_run_is_decided_on_the_tuning_seeds(tmp_path):
    rule = Rule("x", "discounted_return", 8, 406.3)
    assert rule.met({"discounted_return_wins": 8, "discounted_return": 406.4})
    assert not rule.met({"discounted_return_wins": 8, "discounted_return": 406.3})
    assert not rule.met({"discounted_return_wins": 7, "discounted_return": 500.0})
    assert Rule("x", "sdc", 5).met({"sdc_wins": 5, "sdc": 0.0})
    study = STUDIES["r12_rla_plus_updates"]
    assert study.config("u8_v10_ve10").rule.mean_above == 406.3
    shutil.copytree(TUNING / study.name, tmp_path / study.name)
    tuning = summarise_study(study, root=tmp_path)
    assert tuning["rule"].tolist() == ["met"]   # 409.3 on 8 of 10 seeds, as its record says
    assert round(tuning["discounted_return"].iloc[0], 1) == 409.3 and tuning["discounted_return_wins"].iloc[0] == 8
    confirmation = summarise_study(study, seeds=(110, 120), root=tmp_path)
    assert "rule" not in confirmation   # a rule decides a candidate on the tuning seeds only


@pytest.mark.slow
def test_a_study_runs_exports_with_its_commit_and_summarises(tmp_path):
    study = Study("t_study", "a test", {"base": (), "lr": ("agent.lr=1e-3",)}, preset="smoke",
                  seeds=(100, 102))
    uri = f"sqlite:///{tmp_path / 'db.sqlite'}"
    assert run_study(study, workers=1, tracking_uri=uri, progress=False, root=tmp_path) == 0
    table = pd.read_csv(tmp_path / "t_study" / "lr" / "fig_training.csv")
    assert set(table["seed"]) == {100, 101} and set(table["algorithm"]) == {"rla", "greedy"}
    assert set(table["commit"]) == {git_commit()}
    history = pd.read_csv(tmp_path / "t_study" / "lr" / "fig_training_history.csv")
    assert set(history["commit"]) == {git_commit()}
    summary = summarise_study(study, root=tmp_path)
    assert list(summary["config"]) == ["base", "lr"] and (summary["seeds"] == 2).all()
    assert (tmp_path / "t_study" / "summary.csv").exists()
    # a confirmation in the same experiment exports its own seeds only
    assert run_study(study, only=["lr"], seeds=(102, 103), workers=1, tracking_uri=uri,
                     progress=False, root=tmp_path) == 0
    for name in ("fig_training.csv", "fig_training_history.csv"):
        assert set(pd.read_csv(tmp_path / "t_study" / "lr_s102-102" / name)["seed"]) == {102}

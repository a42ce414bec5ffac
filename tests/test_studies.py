"""The tuning studies: one declarative list, one runner, tables that name their commit."""

from __future__ import annotations

import argparse

import pandas as pd
import pytest

from sweeps import studies
from sweeps.studies import STUDIES, Study, run_study, summarise_study
from uavdc.provenance import git_commit


def test_every_study_names_valid_overrides_and_tuning_seeds():
    from sweeps.jobs import expand_jobs
    from uavdc.overrides import parse_overrides

    for study in STUDIES.values():
        assert study.seeds[0] >= 100
        for overrides in study.configs.values():
            expand_jobs([study.figure], study.preset, seeds=1, algorithms=list(study.algorithms),
                        overrides=parse_overrides(list(overrides)))


def test_the_evaluation_seeds_are_refused():
    with pytest.raises(argparse.ArgumentTypeError, match="seeds 0-9"):
        studies._seed_range("0-9")
    assert studies._seed_range("110-119") == (110, 120)


@pytest.mark.slow
def test_a_study_runs_exports_with_its_commit_and_summarises(tmp_path):
    study = Study("t_study", "a test", {"base": (), "lr": ("agent.lr=1e-3",)}, preset="smoke",
                  seeds=(100, 102))
    uri = f"sqlite:///{tmp_path / 'db.sqlite'}"
    assert run_study(study, workers=1, tracking_uri=uri, progress=False, root=tmp_path) == 0
    table = pd.read_csv(tmp_path / "t_study" / "lr" / "fig_training.csv")
    assert set(table["seed"]) == {100, 101} and set(table["algorithm"]) == {"rla", "greedy"}
    assert set(table["commit"]) == {git_commit()}
    summary = summarise_study(study, root=tmp_path)
    assert list(summary["config"]) == ["base", "lr"] and (summary["seeds"] == 2).all()
    assert (tmp_path / "t_study" / "summary.csv").exists()

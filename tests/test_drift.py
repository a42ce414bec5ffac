"""reports.drift: the paired before/after check of a code change on the same jobs."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports import drift


def _export(folder, sdc_gbit, ret, *, algorithm="rla", seeds=range(110, 120), history=None):
    folder.mkdir(parents=True, exist_ok=True)
    rows = [{"figure": "fig_training", "algorithm": algorithm, "seed": s, "M": 30, "P_max": 0.1, "K": 20,
             "sdc": v * 1e9, "energy_efficiency": 1.0, "jain": 0.5, "discounted_return": r}
            for s, v, r in zip(seeds, sdc_gbit, ret)]
    pd.DataFrame(rows).to_csv(folder / "fig_training.csv", index=False)
    if history is not None:
        pd.DataFrame([{"algorithm": algorithm, "seed": s, "episode": e + 1, "reward": 0.0, "sdc": v}
                      for s, curve in zip(seeds, history) for e, v in enumerate(curve)]
                     ).to_csv(folder / "fig_training_history.csv", index=False)
    return folder


def test_a_shift_on_every_seed_is_named_as_a_bias_and_rounding_is_not(tmp_path, capsys):
    rng = np.random.default_rng(3)
    base = 200 + 40 * rng.standard_normal(10)
    noise = rng.standard_normal(10)
    _export(tmp_path / "before", base, base)
    _export(tmp_path / "after", base + 5 + 0.1 * noise, base * (1 + 1e-12 * noise))   # rounding: both ways
    assert drift.main(["--before", str(tmp_path / "before"), "--after", str(tmp_path / "after"),
                       "--out", str(tmp_path / "out")]) == 0
    summary = pd.read_csv(tmp_path / "out" / "drift_summary.csv").set_index("metric")
    sdc = summary.loc["sdc"]
    assert sdc["bias"] == "up" and sdc["low"] > 4.5 and sdc["high"] < 5.5
    assert sdc["difference"] == pytest.approx(5 + 0.1 * noise.mean())
    assert summary.loc["discounted_return", "bias"] == "rounding only"
    assert "rla" in capsys.readouterr().out


def test_runs_that_parted_both_ways_find_no_bias(tmp_path):
    rng = np.random.default_rng(5)
    base = 200 + 40 * rng.standard_normal(10)
    _export(tmp_path / "b", base, base)
    _export(tmp_path / "a", base + 30 * rng.standard_normal(10), base)
    assert drift.main(["--before", str(tmp_path / "b"), "--after", str(tmp_path / "a"),
                       "--out", str(tmp_path / "o")]) == 0
    summary = pd.read_csv(tmp_path / "o" / "drift_summary.csv").set_index("metric")
    assert summary.loc["sdc", "low"] < 0 < summary.loc["sdc", "high"]
    assert summary.loc["sdc", "bias"] == "none found"
    assert summary.loc["discounted_return", "bias"] == "rounding only"   # identical


def test_the_first_divergent_episode_is_read_from_the_histories(tmp_path):
    curves = [[1.0, 2.0, 3.0, 4.0]] * 10
    parted = [[1.0, 2.0, 3.0 * (1 + 1e-4), 5.0]] + [[1.0, 2.0 * (1 + 1e-9), 3.0, 4.0]] * 9
    _export(tmp_path / "b", [1.0] * 10, [1.0] * 10, history=curves)
    _export(tmp_path / "a", [1.0] * 10, [1.0] * 10, history=parted)
    assert drift.main(["--before", str(tmp_path / "b"), "--after", str(tmp_path / "a"),
                       "--out", str(tmp_path / "o")]) == 0
    runs = pd.read_csv(tmp_path / "o" / "drift_runs.csv")
    assert runs.loc[runs.seed == 110, "first_divergent_episode"].item() == 3
    assert runs.loc[runs.seed != 110, "first_divergent_episode"].isna().all()   # 1e-9 is rounding
    assert (runs["episodes"] == 4).all()
    assert (pd.read_csv(tmp_path / "o" / "drift_summary.csv")["seeds_parted"] == 1).all()


def test_an_unpaired_seed_is_refused_naming_it(tmp_path, capsys):
    _export(tmp_path / "b", [1.0] * 10, [1.0] * 10)
    _export(tmp_path / "a", [1.0] * 9, [1.0] * 9, seeds=range(110, 119))
    assert drift.main(["--before", str(tmp_path / "b"), "--after", str(tmp_path / "a"),
                       "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "'rla' seed 119 is only in the before table" in err
    assert not (tmp_path / "o").exists()


def test_a_missing_export_and_a_bad_rtol_are_named(tmp_path, capsys):
    _export(tmp_path / "b", [1.0] * 10, [1.0] * 10)
    assert drift.main(["--before", str(tmp_path / "b"), "--after", str(tmp_path / "nothing"),
                       "--out", str(tmp_path / "o")]) == 1
    assert "--after" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        drift.main(["--before", "b", "--after", "a", "--out", "o", "--rtol", "-1"])
    assert "--rtol" in capsys.readouterr().err

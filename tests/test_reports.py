"""reports/: aggregation on hand-computable tables, the claim rules on tables built to pass and
to fail, the input checks on truncated and garbled tables, and the whole build on a small
synthetic results set. The assertions are on numbers and tables; the sentences are the
templates'."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as scipy_stats

from reports import aggregate as agg
from reports import claims as cl
from reports import render as md
from reports import stats as st
from reports.build import FIGURES, build, load_results, main, training_window
from reports.checks import TableError

ALGS = ("rla", "alo", "ddqn_alo", "fbs")
# SDC level per algorithm [bit], Jain per algorithm: claim-consistent ordering
BASE_SDC = {"rla": 4.0e11, "alo": 3.6e11, "ddqn_alo": 2.5e11, "fbs": 2.0e11, "random": 0.5e11,
            "greedy": 1.5e11, "rla_sca": 4.1e11}
BASE_JAIN = {"rla": 0.85, "alo": 0.8, "ddqn_alo": 0.6, "fbs": 0.55, "random": 0.4, "greedy": 0.5,
             "rla_sca": 0.86}
DEFAULT = {"M": 30, "P_max": 0.1, "K": 20}


def _runs(figure: str, x: str | None, grid, algorithms=(*ALGS, "random", "greedy"),
          seeds=(0, 1, 2), preset="smoke") -> pd.DataFrame:
    """A claim-consistent runs table: SDC rises with M and P_max, EE falls with P_max."""
    rows = []
    for v in (grid if x else [None]):
        point = dict(DEFAULT, **({x: v} if x else {}))
        for alg in algorithms:
            for s in seeds:
                noise = 1.0 + 0.01 * (s - 1)
                gain = (point["M"] / 30) ** 0.5 * (point["P_max"] / 0.1) ** 0.2
                sdc = BASE_SDC[alg] * gain * noise
                energy = point["P_max"] * 0.6 * 10 * 30 * point["K"]  # [J]
                rows.append({"figure": figure, "algorithm": alg, "seed": s, **point, "sdc": sdc,
                             "energy_efficiency": sdc / energy,
                             "jain": min(1.0, BASE_JAIN[alg] * noise), "preset": preset,
                             "run_key": f"{alg}-{s}-{point['M']}-{point['P_max']}-{point['K']}",
                             "run_id": f"id{len(rows)}"})
    return pd.DataFrame(rows)


def _history(algorithms=ALGS, seeds=(0, 1, 2), episodes=40) -> pd.DataFrame:
    rows = []
    final = {"rla": 100.0, "alo": 95.0, "ddqn_alo": 60.0, "fbs": 50.0}
    for alg in algorithms:
        for s in seeds:
            for e in range(1, episodes + 1):
                frac = 1 - np.exp(-e / 8)
                rows.append({"algorithm": alg, "seed": s, "episode": e,
                             "reward": final[alg] * frac + s, "sdc": BASE_SDC[alg] * frac})
    return pd.DataFrame(rows)


def _trajectory(seeds=(1, 2), steps=10):
    path, gns = [], []
    for s in seeds:
        for n in range(steps + 1):
            path.append({"algorithm": "rla", "seed": s, "step": n, "x": 60.0 * n,
                         "y": 40.0 * n + 10 * s, "altitude": 50.0, "coverage_radius": 200.0,
                         "area": 1000.0})
        rng = np.random.default_rng(s)
        for g in range(6):
            gns.append({"seed": s, "gn": g, "x": rng.uniform(0, 1000), "y": rng.uniform(0, 1000)})
    return pd.DataFrame(path), pd.DataFrame(gns)


def _inner_loop(seeds=(0, 1, 2)) -> pd.DataFrame:
    """RLA with MMSE and with SCA per seed: SCA 10x slower per seed, SDC equal up to 1e-6."""
    runs = _runs("fig_inner_loop", None, None, algorithms=("rla", "rla_sca"), seeds=seeds,
                 preset="quick")
    sdc_rla = runs.loc[runs["algorithm"] == "rla"].set_index("seed")["sdc"]
    sca = runs["algorithm"] == "rla_sca"
    runs.loc[sca, "sdc"] = sdc_rla.loc[runs.loc[sca, "seed"]].to_numpy() * (1 + 1e-6)
    runs["train_seconds"] = np.where(sca, 10.0, 1.0) * (1 + runs["seed"])
    return runs


def write_results(folder, skip=()) -> dict[str, pd.DataFrame]:
    """The whole synthetic export, ``results/<name>.csv``, minus ``skip``."""
    folder.mkdir(parents=True, exist_ok=True)
    power = _runs("fig_power", "P_max", (0.01, 0.1, 0.2))
    path, gns = _trajectory()
    tables = {
        "fig_training": _runs("fig_training", None, None, algorithms=(*ALGS, "rla_sca")),
        "fig_training_history": _history(),
        "fig_antenna": _runs("fig_antenna", "M", (10, 30, 50)),
        "fig_power": power,
        "fig_energy": power.assign(figure="fig_energy"),
        "fig_jain": _runs("fig_jain", "K", (10, 20, 30)),
        "fig_trajectory": _runs("fig_trajectory", None, None, algorithms=("rla",), seeds=(1, 2)),
        "fig_trajectory_path": path,
        "fig_trajectory_gns": gns,
        "fig_inner_loop": _inner_loop(),
        "diag_inner_loop": pd.DataFrame({"seed": [0, 1], "sdc_mmse": [2e11, 3e11],
                                         "sdc_sca": [2e11 * (1 + 2e-9), 3e11 * (1 - 4e-9)],
                                         "eval_seconds_mmse": [0.1, 0.2],
                                         "eval_seconds_sca": [10.0, 30.0]}),
        "diag_codebook": pd.DataFrame(
            [{"M": 30, "seed": s, "variant": v, "sdc": base * (1 + 0.01 * s),
              "energy_efficiency": base / 1e2, "jain": 0.5}
             for s in (0, 1) for v, base in (("mmse", 3e11), ("codebook", 1e11))]),
        "diag_alo_beams": pd.DataFrame(
            [{"algorithm": "alo", "seed": s, "variant": v, "sdc": base, "energy_efficiency": base / 1e2, "jain": 0.2,
              "pick_is_qn_beam": 0.05, "pick_is_other_end_beam": 0.04, "pick_within_1_of_qn": 0.1,
              "transmissions": 120, "chance": 1 / 30}
             for s in (0, 1) for v, base in (("ALO as trained", 3e10), ("MMSE beams", 2e11))]),
    }
    for name, t in tables.items():
        if name not in skip:
            t.to_csv(folder / f"{name}.csv", index=False)
    return tables


# -- aggregation --------------------------------------------------------------------------

def test_seed_summary_hand_computed():
    runs = pd.DataFrame({"algorithm": ["a"] * 3 + ["b"] * 2, "seed": [0, 1, 2, 0, 1],
                         "x": [1, 1, 1, 1, 1], "v": [1.0, 2.0, 6.0, 5.0, 5.0]})
    s = agg.seed_summary(runs, ["algorithm", "x"], "v").set_index("algorithm")
    assert s.at["a", "mean"] == pytest.approx(3.0)
    assert s.at["a", "n_seeds"] == 3 and s.at["b", "n_seeds"] == 2
    assert s.at["a", "std"] == pytest.approx(np.std([1, 2, 6], ddof=1))
    assert s.at["a", "ci_low"] <= 3.0 <= s.at["a", "ci_high"]
    assert 1.0 <= s.at["a", "ci_low"] < s.at["a", "ci_high"] <= 6.0
    # all seeds equal: the interval collapses onto the value
    assert s.at["b", "mean"] == s.at["b", "ci_low"] == s.at["b", "ci_high"] == 5.0


def test_seed_summary_counts_seeds_once_and_drops_nan():
    runs = pd.DataFrame({"algorithm": ["a"] * 4, "seed": [0, 0, 1, 2],
                         "v": [1.0, 3.0, 4.0, np.nan]})
    s = agg.seed_summary(runs, ["algorithm"], "v")
    assert s.loc[0, "n_seeds"] == 2  # seed 0 twice -> averaged (2.0); seed 2 NaN -> dropped
    assert s.loc[0, "mean"] == pytest.approx(3.0)


def test_single_seed_has_no_interval():
    s = agg.seed_summary(pd.DataFrame({"algorithm": ["a"], "seed": [0], "v": [2.0]}),
                         ["algorithm"], "v")
    assert s.loc[0, "mean"] == 2.0 and s.loc[0, "n_seeds"] == 1
    assert np.isnan(s.loc[0, "ci_low"]) and np.isnan(s.loc[0, "ci_high"])


def test_intervals_are_deterministic_and_group_independent():
    x = np.random.default_rng(0).normal(size=(1, 8))
    a = st.mean_interval(x, random_state=7)
    b = st.mean_interval(np.vstack([x, np.random.default_rng(1).normal(size=(1, 8))]),
                         random_state=7)
    assert a[0][0] == b[0][0] and a[1][0] == b[1][0]
    c = st.mean_interval(x, random_state=8)
    assert (a[0][0], a[1][0]) != (c[0][0], c[1][0])


def test_seed_summary_uses_the_bca_interval_and_names_it():
    rng = np.random.default_rng(3)
    runs = pd.DataFrame({"algorithm": "rla", "seed": range(6), "v": rng.normal(size=6)})
    s = agg.seed_summary(runs, ["algorithm"], "v", n_resamples=500, random_state=11)
    ci = scipy_stats.bootstrap((runs["v"].to_numpy(),), np.mean, method="BCa",
                               n_resamples=500, random_state=11).confidence_interval
    assert s.loc[0, "ci_low"] == pytest.approx(ci.low) and s.loc[0, "ci_high"] == pytest.approx(ci.high)
    assert s.loc[0, "ci_method"] == "BCa"


def test_sweep_summary_long_table():
    s = agg.sweep_summary(_runs("fig_antenna", "M", (10, 30)), "M")
    assert set(s["metric"]) == set(agg.METRICS)
    assert len(s) == 3 * 6 * 2 and (s["n_seeds"] == 3).all()


def test_training_curve_and_smoothing():
    hist = pd.DataFrame({"algorithm": "a", "seed": [0, 0, 0, 1, 1, 1], "episode": [1, 2, 3] * 2,
                         "reward": [0.0, 2.0, 4.0, 2.0, 4.0, 6.0]})
    curve = agg.training_curve(hist, "reward", window=1)
    assert list(curve["mean"]) == [1.0, 3.0, 5.0] and (curve["n_seeds"] == 2).all()
    # each seed smoothed first (seed 0: 0, 1, 3; seed 1: 2, 3, 5), then the mean over seeds
    smooth = agg.training_curve(hist.iloc[::-1], "reward", window=2)   # row order does not matter
    assert list(smooth["mean"]) == [1.0, 2.0, 4.0]
    assert list(agg.training_curve(hist[hist["seed"] == 0], "reward", window=2)["mean"]) == [0.0, 1.0, 3.0]
    with pytest.raises(ValueError, match="window=0"):
        agg.training_curve(hist, "reward", window=0)
    tail = agg.final_window(hist, "reward", fraction=0.5)  # ceil(1.5) = 2 episodes: 2..3
    assert tail.loc[0, "window"] == 2 and tail.loc[0, "mean"] == pytest.approx((3 + 5) / 2)


def test_select_preset_keeps_the_largest_and_reports_dropped():
    runs = pd.concat([_runs("f", None, None, preset="quick"),
                      _runs("f", None, None, preset="smoke", seeds=(0,))])
    kept, name, dropped = agg.select_preset(runs)
    assert name == "quick" and dropped == ["smoke"] and set(kept["preset"]) == {"quick"}


def test_si_scale():
    assert agg.si_scale([3.2e11, 1.0], "bit") == (1e9, "Gbit")
    assert agg.si_scale([5.0e7], "bit/J") == (1e6, "Mbit/J")
    assert agg.si_scale([0.5], "bit") == (1.0, "bit")
    assert agg.si_scale([], "bit") == (1.0, "bit")


def test_pick_trajectory_lowest_seed():
    path, gns = _trajectory(seeds=(3, 1))
    p, g, alg, seed = agg.pick_trajectory(path, gns)
    assert (alg, seed) == ("rla", 1) and set(p["seed"]) == {1} and set(g["seed"]) == {1}
    assert list(p["step"]) == sorted(p["step"])
    assert agg.pick_trajectory(path.iloc[:0], gns) is None


# -- claims -------------------------------------------------------------------------------

def _synthetic() -> dict[str, pd.DataFrame]:
    power = _runs("fig_power", "P_max", (0.01, 0.1, 0.2))
    return {"fig_training": _runs("fig_training", None, None),
            "fig_training_history": _history(),
            "fig_antenna": _runs("fig_antenna", "M", (10, 30, 50)),
            "fig_power": power, "fig_energy": power.assign(figure="fig_energy"),
            "fig_jain": _runs("fig_jain", "K", (10, 20, 30))}


def test_all_claims_hold_on_consistent_data():
    res = cl.evaluate_claims(_synthetic())
    assert [c.number for c in res] == [1, 2, 3, 4, 5]
    for c in res:
        assert c.outcome == st.HOLDS, (c.number, md.claim_facts(c))
        assert not c.comparisons.empty and not md.claim_table(c).empty
        assert c.comparisons["seeds_needed"].isna().all()          # nothing unresolved


def test_claim_1_fails_when_alo_reward_far_or_sdc_higher():
    hist = _history()
    hist.loc[hist["algorithm"] == "alo", "reward"] *= 0.5  # 50% below RLA
    c = cl.claim_1(hist, _runs("fig_training", None, None))
    assert c.outcome == st.FAILS
    row = next(r for r in md.claim_facts(c)["deciding"] if r["part"] == "c")
    assert row["outcome"] == "fails" and row["value"].endswith("of RLA's reward (tolerance 10%)")
    part_c = c.comparisons.set_index("part").loc["c"]
    assert part_c["outcome"] == "fails" and part_c["estimate"] < 0
    runs = _runs("fig_training", None, None)
    runs.loc[runs["algorithm"] == "alo", "sdc"] *= 2  # ALO beats RLA on SDC
    assert cl.claim_1(_history(), runs).outcome == st.FAILS


def test_claim_1_writes_sdc_in_gbit():
    runs = _runs("fig_training", None, None)
    c = cl.claim_1(_history(), runs)
    means = runs.groupby("algorithm")["sdc"].mean() / 1e9
    row = next(r for r in md.claim_facts(c)["deciding"] if r["part"] == "d")
    assert row["what"] == "RLA - ALO SDC" and row["value"].startswith(f"{means['rla'] - means['alo']:.4g} [")
    assert row["value"].endswith(" Gbit") and "e+" not in row["value"]
    row = md.claim_table(c).set_index("part").loc["d"]  # (b) compares the same pair: RLA is highest
    assert row["unit"] == "Gbit" and row["estimate"] == pytest.approx(means["rla"] - means["alo"])


def test_claim_1_undecided_without_history():
    c = cl.claim_1(None, _runs("fig_training", None, None))
    assert c.outcome is None and md.claim_facts(c)["missing"] == ["training history"]
    assert c.missing == ("fig_training_history",)


def test_claim_2_fails_at_one_grid_point():
    t = _synthetic()
    jain = t["fig_jain"]
    jain.loc[(jain["algorithm"] == "fbs") & (jain["K"] == 30), "jain"] = 0.99
    c = cl.claim_2({"fig_jain": jain})
    assert c.outcome == st.FAILS
    bad = c.parts[c.parts["outcome"] != "holds"]
    assert list(bad["metric"]) == ["jain"] and list(bad["K"]) == [30]
    assert list(bad["outcome"]) == ["fails"] and bad["weakest_baseline"].item() == "fbs"
    # each proposal counted on its own (3 K values; FBS is fairest at K = 30)
    facts = md.claim_facts(c)
    for who in ("RLA", "ALO"):
        assert facts["beats_both"][who] == {"sdc": (3, 3), "energy_efficiency": (3, 3), "jain": (2, 3)}
    assert facts["tally"] == {"holds": 8, "fails": 1} and facts["by_metric"]["fails"] == {"jain": 1}


def test_claim_2_is_not_resolved_when_seeds_overlap_although_the_means_order():
    # RLA and ALO above the benchmarks on average at every point, but at K = 30 FBS's seeds
    # scatter around ALO's: the means say "holds", the intervals cannot tell
    jain = _runs("fig_jain", "K", (10, 20, 30))
    fbs30 = (jain["algorithm"] == "fbs") & (jain["K"] == 30)
    jain.loc[fbs30, "jain"] = jain.loc[fbs30, "seed"].map({0: 0.95, 1: 0.55, 2: 0.7})
    means = jain[jain["K"] == 30].groupby("algorithm")["jain"].mean()
    assert means["fbs"] < min(means["rla"], means["alo"])  # the old rule: holds
    c = cl.claim_2({"fig_jain": jain})
    assert c.outcome == "unresolved" and md.verdict_text(c) == "not resolved by 3 seeds"
    row = c.parts[(c.parts["metric"] == "jain") & (c.parts["K"] == 30)].iloc[0]
    assert row["outcome"] == "unresolved" and row["weakest_ci_low"] < 0 < row["weakest_ci_high"]
    facts = md.claim_facts(c)
    assert facts["by_metric"]["not resolved"] == {"jain": 1}
    # the seeds the unresolved point needs: the most its unresolved pairs need, each from the
    # spread of its paired differences
    open_pairs = c.comparisons[c.comparisons["outcome"] == "unresolved"]
    assert len(open_pairs) and (open_pairs["metric"] == "jain").all()
    for r in open_pairs.itertuples():
        assert r.seeds_needed == st.seeds_needed(r.estimate, r.spread) and r.seeds_needed > 3
    assert facts["unresolved_points"] == [{"where": "jain at K=30", "seeds": open_pairs["seeds_needed"].max()}]
    most = open_pairs["seeds_needed"].max()
    assert md.claim_table(c).set_index(["metric", "K"]).loc[("jain", 30), "seeds_needed"] == most
    assert facts["seeds_needed"] == open_pairs["seeds_needed"].max()


def test_claim_5_is_not_resolved_when_the_interval_straddles_the_threshold():
    runs = _runs("fig_jain", "K", (10, 20))
    alo = runs["algorithm"] == "alo"
    runs.loc[alo, "jain"] = runs.loc[alo, "seed"].map({0: 0.3, 1: 0.6, 2: 0.75})  # mean 0.55
    c = cl.claim_5(runs)
    assert md.verdict_text(c) == "not resolved by 3 seeds" and c.outcome == st.UNRESOLVED
    assert md.claim_facts(c)["at"]["not resolved"] == ["10", "20"]
    alo_rows = c.comparisons[c.comparisons["algorithm"] == "alo"]
    # the mean's distance from the threshold against the seeds' spread (ddof=1)
    values = np.array([0.3, 0.6, 0.75])
    expect = st.seeds_needed(values.mean() - cl.JAIN_HIGH, values.std(ddof=1))
    assert list(alo_rows["seeds_needed"]) == [expect, expect] and expect > 3


def test_claim_verdicts_combine_fails_first_then_missing_then_unresolved():
    assert cl.combine(["holds", "unresolved", "fails"]) == "fails"
    assert cl.combine(["holds", "fails"], complete=False) == "fails"
    assert cl.combine(["holds", "unresolved"], complete=False) is None
    assert cl.combine(["holds", None]) is None
    assert cl.combine(["holds", "unresolved"]) == "unresolved"
    assert cl.combine(["holds", "holds"]) == "holds"
    assert cl.combine([]) is None


def test_claim_2_counts_shared_runs_once():
    t = _synthetic()
    c = cl.claim_2({"fig_power": t["fig_power"], "fig_energy": t["fig_energy"]})
    assert len(c.parts) == 3 * 3  # 3 grid points x 3 metrics, not doubled
    assert len(c.comparisons) == 3 * 3 * 4  # and 4 proposal - benchmark pairs at each


def test_claim_2_undecided_without_benchmarks():
    runs = _runs("fig_antenna", "M", (10, 30), algorithms=("rla", "alo"))
    assert cl.claim_2({"fig_antenna": runs}).outcome is None


def test_claim_3_fails_when_sdc_falls_with_m():
    runs = _runs("fig_antenna", "M", (10, 30, 50))
    mask = runs["algorithm"] == "fbs"
    runs.loc[mask, "sdc"] = runs.loc[mask, "sdc"] * (60 - runs.loc[mask, "M"]) ** 2  # falls with M
    c = cl.claim_3(runs, _runs("fig_power", "P_max", (0.01, 0.1)))
    assert c.outcome == st.FAILS
    fbs = next(r for r in md.claim_facts(c)["figures"]["fig_antenna"] if r["what"] == "FBS")
    assert fbs["outcome"] == "fails"
    row = md.claim_table(c).set_index(["figure", "algorithm"]).loc[("fig_antenna", "FBS")]
    # pooled over seeds with ties in M: every run at a larger M is below every run at a
    # smaller one, rho = -sqrt(0.9) (the x ties), and the interval lies below 0
    assert row["spearman"] == pytest.approx(-np.sqrt(0.9)) and row["down_steps"] == 2
    assert row["ci_high"] < 0 and row["outcome"] == "fails"
    # means in the figure's unit: RLA's power means are its seed means in Gbit
    rla = md.claim_table(c).set_index(["figure", "algorithm"]).loc[("fig_power", "RLA")]
    power = _runs("fig_power", "P_max", (0.01, 0.1))
    expect = power[power["algorithm"] == "rla"].groupby("P_max")["sdc"].mean() / 1e9
    assert rla["unit"] == "Gbit" and rla["first"] == pytest.approx(expect.iloc[0])


def test_claim_3_undecided_with_one_figure_missing():
    c = cl.claim_3(_runs("fig_antenna", "M", (10, 30, 50)), None)
    assert c.outcome is None and md.claim_facts(c)["missing"] == ["fig_power"]


def test_claim_4_fails_when_ee_grows():
    runs = _runs("fig_energy", "P_max", (0.01, 0.1, 0.2))
    runs["energy_efficiency"] = runs["P_max"] * 1e8
    assert cl.claim_4(runs).outcome == st.FAILS
    assert cl.claim_4(_runs("fig_energy", "P_max", (0.01, 0.1, 0.2))).outcome == st.HOLDS


def test_claim_5_threshold_and_benchmarks():
    runs = _runs("fig_jain", "K", (10, 20))
    assert cl.claim_5(runs).outcome == st.HOLDS
    low = runs.copy()
    low.loc[low["algorithm"] == "alo", "jain"] = 0.4  # below the 0.5 threshold
    c = cl.claim_5(low)
    assert c.outcome == st.FAILS and cl.JAIN_HIGH == 0.5 and (c.comparisons["threshold"] == cl.JAIN_HIGH).all()
    beaten = runs.copy()
    beaten.loc[beaten["algorithm"] == "ddqn_alo", "jain"] = 0.99  # a benchmark is fairer:
    c = cl.claim_5(beaten)  # claim 2's business, shown but not part of this verdict
    assert c.outcome == st.HOLDS and not c.parts["above_benchmarks"].any()
    assert cl.claim_5(None).outcome is None


# -- the build ----------------------------------------------------------------------------

def test_build_writes_every_figure_and_the_report(tmp_path):
    write_results(tmp_path / "results")
    report = build(tmp_path / "results", tmp_path / "out", n_resamples=200)
    text = report.read_text()
    # the paper's figures and one comparison figure per learner against its heuristics
    for name in (*FIGURES, "cmp_rla", "cmp_alo", "cmp_ddqn_alo", "cmp_fbs"):
        png = tmp_path / "out" / "figures" / f"{name}.png"
        assert png.is_file() and png.stat().st_size > 1000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"figures/{name}.png" in text
    assert {p.stem for p in (tmp_path / "out" / "figures").glob("*.png")} == {
        *FIGURES, "cmp_rla", "cmp_alo", "cmp_ddqn_alo", "cmp_fbs"}
    # the per-point tables beside the report, each linked from it
    tables = {p.stem for p in (tmp_path / "out" / "tables").glob("*.csv")}
    assert tables == {"claims_comparisons", "claim_2_points", "objective_points", "fig_antenna",
                      "fig_power", "fig_energy", "fig_jain", "fig_antenna_energy", "fig_inner_loop"}
    for name in tables:
        assert f"](tables/{name}.csv)" in text, name
    comparisons = pd.read_csv(tmp_path / "out" / "tables" / "claims_comparisons.csv")
    assert list(comparisons.columns) == cl.COMPARISON_COLUMNS and len(comparisons) == 8 + 84 + 8 + 4 + 6
    antenna = pd.read_csv(tmp_path / "out" / "tables" / "fig_antenna.csv")
    rla10 = antenna[(antenna["algorithm"] == "RLA") & (antenna["M"] == 10)].iloc[0]
    expect = agg.seed_summary(_runs("fig_antenna", "M", (10, 30, 50)), ["algorithm", "M"], "sdc",
                              n_resamples=200).set_index(["algorithm", "M"]).loc[("rla", 10)]
    assert rla10["mean"] == pytest.approx(expect["mean"] / 1e9, rel=1e-5) and rla10["unit"] == "Gbit"
    assert rla10["ci_low"] == pytest.approx(expect["ci_low"] / 1e9, rel=1e-5)
    for heading in ("## Paper claims", "## Provenance", "## Where this reproduction disagrees",
                    "### Claim 1", "### Claim 5", "(n=3)", "Git commit"):
        assert heading in text
    assert "Missing inputs" not in text
    assert "seed 1 (the first of 2 seeds)" in text  # the trajectory names its seed
    # every verdict of the claims table is on the page
    for c in cl.evaluate_claims(_synthetic(), n_resamples=200):
        assert f"| {c.number} | " in text and f"### Claim {c.number}: {md.verdict_text(c)}" in text


@pytest.mark.slow  # two full builds; test_build_writes_every_figure_and_the_report builds one
def test_build_is_deterministic(tmp_path):
    write_results(tmp_path / "results")
    build(tmp_path / "results", tmp_path / "a", n_resamples=200)
    build(tmp_path / "results", tmp_path / "b", n_resamples=200)
    written = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*.*")
                     if p.suffix in (".png", ".csv"))
    assert len(written) > len(FIGURES)          # the comparison figures and the tables too
    for name in written:
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_build_with_missing_inputs(tmp_path):
    write_results(tmp_path / "results", skip=("fig_jain", "fig_training_history",
                                              "fig_trajectory_path", "fig_energy",
                                              "fig_inner_loop", "fig_antenna"))
    out = tmp_path / "out"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "fig_jain.png").write_bytes(b"stale")
    text = build(tmp_path / "results", out, n_resamples=100).read_text()
    built = {p.stem for p in (out / "figures").glob("*.png")}
    # fig_energy falls back on fig_power (the same runs)
    assert built == {"fig_power", "fig_energy", "cmp_rla", "cmp_alo", "cmp_ddqn_alo", "cmp_fbs"}
    assert "`results/fig_jain.csv` missing" in text and "`results/fig_antenna.csv` missing" in text
    assert "*`fig_jain.png` not built: results/fig_jain.csv missing.*" in text
    assert "### Claim 5: not evaluated" in text


def test_build_with_no_results_at_all(tmp_path):
    text = build(tmp_path / "nothing", tmp_path / "out").read_text()
    assert f"Figures built: 0 of {len(FIGURES)}" in text
    assert text.count("not evaluated") >= 5


def test_report_flags_disagreement(tmp_path):
    tables = write_results(tmp_path / "results")
    runs = tables["fig_energy"]
    runs["energy_efficiency"] = runs["P_max"] * 1e8  # EE grows with P_max: claim 4 fails
    runs.to_csv(tmp_path / "results" / "fig_energy.csv", index=False)
    text = build(tmp_path / "results", tmp_path / "out", n_resamples=100).read_text()
    assert "| 4 | Energy efficiency falls as P_max grows. | **fails** |" in text
    assert "### Claim 4: fails" in text
    other = md._other_presets(load_results(tmp_path / "results"))
    assert other["e_max"] == 40 and set(other["by_preset"]) == {"smoke"}
    assert "fig_inner_loop" not in other["by_preset"]["smoke"]     # the extra comparison's own preset


@pytest.mark.slow  # the default tier builds with build() and runs uavdc-report --help (test_cli.py)
def test_cli(tmp_path):
    write_results(tmp_path / "results", skip=("fig_trajectory_gns",))
    assert main(["--results", str(tmp_path / "results"), "--out", str(tmp_path / "o")]) == 0
    assert (tmp_path / "o" / "REPORT.md").is_file()
    assert (tmp_path / "o" / "figures" / "fig_trajectory_2d.png").is_file()


def test_training_window():
    assert [training_window(e) for e in (3, 60, 500, 5000)] == [1, 3, 25, 25]


def test_load_results_problems(tmp_path):
    from reports.checks import TableError
    inputs = load_results(tmp_path)
    assert inputs.problems["fig_power"] == "missing" and not inputs.tables
    (tmp_path / "fig_jain.csv").write_text("algorithm,seed\nrla,0\n")
    with pytest.raises(TableError, match=r"fig_jain.csv: no column `K` \(nor `energy_efficiency`, `jain`, `sdc`\)"):
        load_results(tmp_path)


def test_inner_loop_section_pairs_seeds(tmp_path):
    write_results(tmp_path / "results")
    text = build(tmp_path / "results", tmp_path / "out", n_resamples=100).read_text()
    section = text.split("### Inner loop: closed-form MMSE vs SCA + SDR inside RLA")[1]
    section = section.split("\n## ")[0]
    assert "figures/fig_inner_loop.png" in section and "preset quick" in section
    # the seeds' mean SDC, the largest relative difference and the median time ratio of both
    # comparisons (trained with each; one policy, both inner loops), every seed in the CSV
    assert "| each trained with its own | 400 | 400 | max abs 1.00e-06 | 2 | 20 | 10 (median) |" in section
    assert "| one policy (MMSE), both | 250 | 250 | max abs 4.00e-09 | 0.15 | 20 | 125 (median) |" in section
    per_seed = pd.read_csv(tmp_path / "out" / "tables" / "fig_inner_loop.csv")
    trained = per_seed[per_seed["kind"] == "trained"]
    assert list(trained["seed"]) == [0, 1, 2] and trained["rel"].to_numpy() == pytest.approx(1e-6)
    assert list(trained["ratio"]) == pytest.approx([10.0, 10.0, 10.0])
    swap = per_seed[per_seed["kind"] == "swap"]
    assert swap["rel"].to_numpy() == pytest.approx([2e-9, -4e-9]) and list(swap["ratio"]) == [100.0, 150.0]


def test_inner_loop_missing_algorithm_is_reported(tmp_path):
    tables = write_results(tmp_path / "results")
    runs = tables["fig_inner_loop"]
    runs[runs["algorithm"] == "rla"].to_csv(tmp_path / "results" / "fig_inner_loop.csv", index=False)
    text = build(tmp_path / "results", tmp_path / "out", n_resamples=100).read_text()
    assert "`fig_inner_loop.png` not built: results/fig_inner_loop.csv lacks one of rla" in text


@pytest.mark.slow  # default tier <= ~4 min on 2 cores; CI runs the slow tier
def test_findings_are_included_verbatim(tmp_path):
    write_results(tmp_path / "results")
    out = tmp_path / "out"
    out.mkdir()
    (out / "findings.md").write_text("### Claim 5\n\nThe coverage bonus is too small.\n")
    text = build(tmp_path / "results", out, n_resamples=100).read_text()
    assert "## Why: analysis of the disagreements" in text
    assert "The coverage bonus is too small." in text


@pytest.mark.slow  # a second full build
def test_no_findings_no_analysis_section(tmp_path):
    write_results(tmp_path / "results")
    assert "## Why" not in build(tmp_path / "results", tmp_path / "bare", n_resamples=100).read_text()


def test_training_sdc_figure_draws_the_references_as_levels():
    import matplotlib
    matplotlib.use("Agg")
    from reports import plots
    curve = agg.training_curve(_history(), "sdc")
    refs = agg.seed_summary(_runs("fig_training", None, None, algorithms=("random", "greedy")),
                            ["algorithm"], "sdc")
    ax = plots.plot_training(curve, "sdc", references=refs)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "random (ref.), evaluation" in labels and "greedy (ref.), evaluation" in labels
    levels = sorted(line.get_ydata()[0] for line in ax.get_lines()
                    if line.get_label().endswith("evaluation"))
    assert levels == pytest.approx([BASE_SDC["random"] / 1e9, BASE_SDC["greedy"] / 1e9], rel=0.02)


def _report_with(tmp_path, name: str, table: pd.DataFrame) -> str:
    """REPORT.md built from the synthetic results with ``results/<name>.csv`` = ``table``."""
    write_results(tmp_path / "results")
    table.to_csv(tmp_path / "results" / f"{name}.csv", index=False)
    return build(tmp_path / "results", tmp_path / "out", n_resamples=100).read_text()


def test_provenance_counts_runs_that_figures_share_once():
    from reports.load import Inputs
    from reports.render import _runs_line
    power = pd.DataFrame({"run_key": ["a", "b"], "train_seconds": [3600.0, 1800.0],
                          "eval_seconds": [0.0, 1800.0]})
    antenna = pd.DataFrame({"run_key": ["b", "c"], "train_seconds": [1800.0, 3600.0],
                            "eval_seconds": [1800.0, 3600.0]})
    inputs = Inputs(tables={"fig_antenna": antenna, "fig_power": power, "fig_energy": power})
    # a, b, c once each: 1 + 1 + 2 core-hours, not the 6 rows' 7
    assert _runs_line(inputs) == ("fig_antenna 2, fig_power 2, fig_energy 2; 3 distinct runs, "
                                  "4 core-hours of training and evaluation")
    no_key = Inputs(tables={"fig_antenna": antenna.drop(columns="run_key"), "fig_power": power})
    assert _runs_line(no_key) == "fig_antenna 2, fig_power 2"


def test_tuning_studies_are_listed_from_their_summary_tables(tmp_path):
    from reports.load import load_tuning
    from reports.render import tuning_table

    assert load_tuning(tmp_path) == []                                 # no study: no section
    study = tmp_path / "omega"
    study.mkdir()
    pd.DataFrame({"omega": [1.0, 4.0], "algorithm": ["rla", "alo"], "sdc_mean": [489.256, 401.5]}).to_csv(
        study / "summary.csv", index=False)
    (study / "about.md").write_text("omega in {1, 4}, seeds 100-102.\n")
    (studies,) = load_tuning(tmp_path)
    assert studies.record == study / "about.md" and studies.table["sdc_mean"].tolist() == [489.256, 401.5]
    assert studies.name == "omega" and studies.confirmations == {}
    # a confirmation on other seeds belongs to its study, named by its seeds
    pd.DataFrame({"omega": [4.0], "algorithm": ["rla"], "sdc_mean": [350.25]}).to_csv(
        study / "summary_s110-119.csv", index=False)
    studies = load_tuning(tmp_path)
    assert [s.name for s in studies] == ["omega"]
    assert studies[0].confirmations == {"110-119": study / "summary_s110-119.csv"}
    # the page lists each study once, with its rows, learners and links to its tables and record
    table = tuning_table(studies, lambda path: path.relative_to(tmp_path).as_posix())
    assert table.splitlines()[2] == ("| `omega` | 2 | RLA, ALO | [summary.csv](omega/summary.csv) | "
                                     "[110-119](omega/summary_s110-119.csv) | [about.md](omega/about.md) |")
    assert len(table.splitlines()) == 3


@pytest.mark.slow  # default tier <= ~4 min on 2 cores; CI runs the slow tier
def test_report_says_which_configuration_each_table_was_computed_under(tmp_path):
    """The reading columns of the export: a table on today's defaults reads "yes"; a table on
    another reading, or one exported before the columns existed, reads "no" and the summary
    names it, so a half-rerun preset cannot pass for a consistent one."""
    from reports.render import NOT_RECORDED, configuration_view, table_configurations
    from sweeps.export import default_readings
    from uavdc.config import AgentConfig, Scenario
    sc, ag = Scenario(), AgentConfig()
    today = default_readings()  # what the export writes for a run at today's defaults
    assert today["hidden"] == "x".join(map(str, ag.hidden)) and today["slot_timing"] == sc.slot_timing
    folder = tmp_path / "results"
    tables = write_results(folder)
    for name in ("fig_training", "fig_antenna", "fig_power", "fig_energy", "fig_trajectory"):
        tables[name].assign(**today).to_csv(folder / f"{name}.csv", index=False)
    tables["fig_jain"].assign(**{**today, "slot_timing": "move_then_transmit"}).to_csv(
        folder / "fig_jain.csv", index=False)
    configs = table_configurations(load_results(folder))
    assert configs["fig_training"]["hidden"] == today["hidden"]
    assert configs["fig_jain"]["slot_timing"] == "move_then_transmit"
    assert configs["fig_inner_loop"]["slot_timing"] == NOT_RECORDED     # written without the columns
    assert configuration_view(load_results(folder))["off"] == ["fig_jain"]
    text = build(folder, tmp_path / "out", n_resamples=100).read_text()
    assert "## Configuration each table was computed under" in text
    assert "| `fig_training` | " + " | ".join([sc.slot_timing, ag.observation]) in text
    assert "| `fig_jain` | move_then_transmit |" in text and text.count("| **no** |") == 2   # and fig_inner_loop
    # every table on today's defaults (fig_inner_loop is an extra comparison, not counted)
    tables["fig_jain"].assign(**today).to_csv(folder / "fig_jain.csv", index=False)
    tables["fig_inner_loop"].assign(**today).to_csv(folder / "fig_inner_loop.csv", index=False)
    view = configuration_view(load_results(folder))
    assert view["off"] == [] and not view["unrecorded"]
    text = build(folder, tmp_path / "out", n_resamples=100).read_text()
    assert "| **no** |" not in text


# -- claims as tidy tables, one renderer, no formatting from sweeps/ ------------------------

def _one_point(sdc: dict[str, float], seeds=(0, 1, 2)) -> pd.DataFrame:
    """One grid point; ``sdc[alg] + seed`` per seed, so every paired difference is the same on
    every seed and its interval is the point [d, d] (BCa undefined: percentile)."""
    return pd.DataFrame([{"algorithm": alg, "seed": s, **DEFAULT, "preset": "smoke",
                          "sdc": base + s, "run_key": f"{alg}-{s}"}
                         for alg, base in sdc.items() for s in seeds])


def test_claim_2_is_a_tidy_table_of_comparisons_with_hand_computed_verdicts():
    # means: RLA 11, ALO 9, DDQN-ALO 6, FBS 10; ALO - FBS = -1 on every seed: fails
    c = cl.claim_2({"fig_antenna": _one_point({"rla": 10.0, "alo": 8.0, "ddqn_alo": 5.0,
                                               "fbs": 9.0})}, n_resamples=200)
    t = c.comparisons
    assert list(t.columns) == cl.COMPARISON_COLUMNS and len(t) == 4   # sdc only: 4 pairs
    assert list(zip(t["algorithm"], t["baseline"])) == [("rla", "ddqn_alo"), ("rla", "fbs"),
                                                       ("alo", "ddqn_alo"), ("alo", "fbs")]
    assert list(t["estimate"]) == pytest.approx([5.0, 1.0, 3.0, -1.0])
    assert list(t["ci_low"]) == pytest.approx([5.0, 1.0, 3.0, -1.0])
    assert list(t["ci_high"]) == pytest.approx([5.0, 1.0, 3.0, -1.0])
    assert list(t["outcome"]) == ["holds", "holds", "holds", "fails"]
    assert list(t["algorithm_mean"]) == [11.0, 11.0, 9.0, 9.0]
    assert list(t["baseline_mean"]) == [6.0, 10.0, 6.0, 10.0]
    assert set(t["metric"]) == {"sdc"} and set(t["unit"]) == {"bit"} and t["paired"].all()
    assert (t["n_seeds"] == 3).all() and (t["M"] == 30).all() and (t["K"] == 20).all()
    part = c.parts.iloc[0]
    assert (part["weakest_algorithm"], part["weakest_baseline"]) == ("alo", "fbs")
    assert part["weakest_ci_low"] == pytest.approx(-0.1)              # -1 / FBS's mean 10
    assert part["rla_beats_both"] and not part["alo_beats_both"]
    assert part["outcome"] == "fails" and c.outcome == "fails" and not c.complete  # no EE, Jain


def test_claim_1_part_c_is_within_the_tolerance_of_rla_reward():
    # constant rewards: RLA 100 on every seed, ALO 95: (ALO - RLA) / |100| = -5%, within 10%
    hist = pd.DataFrame([{"algorithm": alg, "seed": s, "episode": e, "reward": r, "sdc": 1.0}
                         for alg, r in (("rla", 100.0), ("alo", 95.0), ("ddqn_alo", 50.0),
                                        ("fbs", 40.0))
                         for s in (0, 1, 2) for e in range(1, 11)])
    c = cl.claim_1(hist, _runs("fig_training", None, None), n_resamples=200)
    row = c.comparisons.set_index("part").loc["c"]
    assert (row["algorithm"], row["baseline"], row["test"]) == ("alo", "rla", "within")
    assert row["threshold"] == cl.REWARD_CLOSE_TOL and row["estimate"] == pytest.approx(-5.0)
    assert row["outcome"] == "holds" and row["figure"] == "fig_training_history"
    assert list(c.parts["part"]) == ["a", "b", "c", "d"] and (c.parts["outcome"] == "holds").all()
    assert cl.within_tolerance(-6.0, -4.0, 100.0, 0.1) == "holds"
    assert cl.within_tolerance(-30.0, -20.0, 100.0, 0.1) == "fails"
    assert cl.within_tolerance(-15.0, -5.0, 100.0, 0.1) == "unresolved"
    assert cl.within_tolerance(-1.0, 1.0, 0.0, 0.1) == "fails"


_VOCABULARY = {"part": {"", "a", "b", "c", "d"}, "metric": {"reward", *agg.METRICS},
               "unit": {"", "bit", "bit/J"}, "statistic": {"difference", "spearman", "mean"},
               "test": {"above", "below", "at_least", "within"}, "x": {"", "M", "P_max", "K"},
               "method": {"BCa", "percentile", "none"}}


def test_every_claim_returns_numbers_and_keys_never_sentences():
    """The claims' tables hold numbers and keys from a closed vocabulary; every word of the
    report about them is the renderer's."""
    from uavdc.algorithms import PAPER_ALGORITHMS
    res = cl.evaluate_claims(_synthetic(), n_resamples=100)
    table = cl.claims_table(res)
    assert list(table.columns) == cl.COMPARISON_COLUMNS
    # claim 1: 3 + 3 + 1 + 1; claim 2: 7 distinct points x 3 metrics x 4 pairs; claim 3: 2
    # figures x 4 algorithms; claim 4: 4; claim 5: 3 K x 2 proposals
    assert table.groupby("claim").size().to_dict() == {1: 8, 2: 84, 3: 8, 4: 4, 5: 6}
    for column, allowed in _VOCABULARY.items():
        assert set(table[column]) <= allowed, column
    assert set(table["algorithm"]) <= set(PAPER_ALGORITHMS)
    assert set(table["baseline"]) <= {"", *PAPER_ALGORITHMS}
    assert set(table["outcome"]) == {"holds"}
    for c in res:
        assert list(c.parts.columns) == cl.PART_COLUMNS[c.number]
        assert not {"statement", "rule", "explanation"} & set(vars(c))


def test_combine_reads_nan_as_a_part_without_an_interval():
    assert cl.combine(["holds", float("nan")]) is None  # pandas' None in a column of outcomes
    assert cl.combine(["holds", np.nan, "fails"]) == "fails"


def test_claim_5_is_not_evaluated_when_a_proposal_has_one_seed_at_some_k():
    """ALO ran one seed at K = 20: no interval there, so the claim cannot hold (it did: the
    parts' None became NaN in their table and counted as a pass)."""
    runs = _runs("fig_jain", "K", (10, 20))
    runs = runs[~((runs["algorithm"] == "alo") & (runs["K"] == 20) & (runs["seed"] > 0))]
    c = cl.claim_5(runs, n_resamples=100)
    assert c.outcome is None and md.verdict_text(c) == "not evaluated"
    assert md.claim_facts(c)["tally"]["no interval"] == 1


def _trend_result() -> cl.ClaimResult:
    """Claim 4 as tables, by hand: RLA's EE falls (rho -0.9 [-1, -0.8]), ALO's is undecided."""
    def comparison(alg, rho, low, high, outcome):
        return {**dict.fromkeys(cl.COMPARISON_COLUMNS, np.nan), "claim": 4, "part": "",
                "figure": "fig_energy", "preset": "", "x": "P_max", "metric": "energy_efficiency",
                "unit": "bit/J", "statistic": "spearman", "algorithm": alg, "baseline": "",
                "test": "below", "threshold": 0.0, "estimate": rho, "ci_low": low, "ci_high": high,
                "method": "BCa", "paired": None, "n_seeds": 3, "outcome": outcome}
    means = pd.DataFrame([{**dict.fromkeys(cl.MEAN_COLUMNS, np.nan), "claim": 4,
                           "figure": "fig_energy", "P_max": p, "x": "P_max",
                           "metric": "energy_efficiency", "unit": "bit/J", "algorithm": alg,
                           "mean": m, "n_seeds": 3}
                          for alg, ms in (("rla", (4e9, 2e9)), ("alo", (1e9, 1.5e9)))
                          for p, m in zip((0.01, 0.1), ms)], columns=cl.MEAN_COLUMNS)
    parts = pd.DataFrame([{"figure": "fig_energy", "algorithm": "rla", "x": "P_max",
                           "down_steps": 1, "up_steps": 0, "n_seeds": 3, "outcome": "holds"},
                          {"figure": "fig_energy", "algorithm": "alo", "x": "P_max",
                           "down_steps": 0, "up_steps": 1, "n_seeds": 3,
                           "outcome": "unresolved"}], columns=cl.PART_COLUMNS[4])
    comparisons = pd.DataFrame([comparison("rla", -0.9, -1.0, -0.8, "holds"),
                                {**comparison("alo", 0.1, -0.4, 0.5, "unresolved"), "seeds_needed": 120}],
                               columns=cl.COMPARISON_COLUMNS)
    return cl.ClaimResult(4, "unresolved", comparisons, parts, means, used=("fig_energy",))


def test_the_renderer_writes_a_claim_from_its_tables():
    c = _trend_result()
    assert md.verdict_text(c) == "not resolved by 3 seeds"
    facts = md.claim_facts(c)
    rows = facts["figures"]["fig_energy"]
    assert [(r["what"], r["value"], r["outcome"]) for r in rows] == [
        ("RLA", "-0.90 [-1.00, -0.80]", "holds"), ("ALO", "+0.10 [-0.40, +0.50]", "unresolved")]
    assert np.isnan(rows[0]["seeds"]) and rows[1]["seeds"] == 120
    assert facts["seeds_needed"] == 120
    # one SI unit for the figure (Gbit/J), the means along the grid in it
    table = md.frame_table(md.claim_table(c))
    assert ("| fig_energy | RLA | P_max | 0.01, 0.1 | Gbit/J | 4, 2 | 4 | 2 | -0.9 | -1 | -0.8 "
            "| BCa | 1 | 0 | 3 | holds | – |") in table
    assert "| fig_energy | ALO | P_max | 0.01, 0.1 | Gbit/J | 1, 1.5 | 1 | 1.5 | 0.1 |" in table
    assert table.splitlines()[-1].endswith("| unresolved | 120 |")


def test_the_renderer_writes_claim_1_part_c_relative_to_rla():
    row = {**dict.fromkeys(cl.COMPARISON_COLUMNS, np.nan), "claim": 1, "part": "c",
           "figure": "fig_training_history", "preset": "", "x": "", "metric": "reward", "unit": "",
           "statistic": "difference", "algorithm": "alo", "baseline": "rla", "algorithm_mean": 95.0,
           "baseline_mean": 100.0, "test": "within", "threshold": 0.1, "estimate": -5.0,
           "ci_low": -6.0, "ci_high": -4.0, "method": "percentile", "paired": True, "n_seeds": 3,
           "outcome": "holds"}
    c = cl.ClaimResult(1, None, pd.DataFrame([row], columns=cl.COMPARISON_COLUMNS),
                       complete=False, missing=("fig_training",))
    facts = md.claim_facts(c)
    (d,) = facts["deciding"]
    assert (d["part"], d["what"], d["outcome"]) == ("c", "ALO - RLA reward", "holds")
    assert d["value"] == "-5 [-6, -4] = -5.0% [-6.0%, -4.0%] of RLA's reward (tolerance 10%)"
    assert facts["missing"] == ["fig_training evaluation runs"]
    assert md.frame_table(md.claim_table(c)).splitlines()[-1] == (
        "| c | ALO - RLA reward | - | -5 | -6 | -4 | percentile | yes | 3 | holds | – |")


def test_reports_imports_nothing_from_sweeps_but_the_figures_grids():
    """Formatting and model knowledge the report needs live in reports/ (or uavdc/); of sweeps/
    it reads only the figures' grids and algorithms (``sweeps.figures``, data), to check a
    table against its preset: the sweep runs and exports, the report only reads its tables."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "reports"
    bad = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            bad += [f"{path.name}:{node.lineno} {n}" for n in names
                    if n.split(".")[0] == "sweeps" and n != "sweeps.figures"]
    assert not bad, bad


def test_the_report_reads_todays_defaults_as_the_export_writes_them():
    from reports.load import READING_FIELDS, default_readings
    from sweeps.export import READING_COLUMNS
    from sweeps.export import default_readings as exported
    assert {c: ".".join(f) for c, f in READING_FIELDS.items()} == READING_COLUMNS
    assert default_readings() == exported()


def test_diagnostics_use_the_builds_bootstrap(tmp_path):
    """``build(..., n_resamples=N)`` draws every interval with N resamples, the diagnostics'
    too (they used the default 2000 whatever the build was given)."""
    rng = np.random.default_rng(5)
    diag = pd.DataFrame([{"M": 30, "seed": s, "variant": v, "sdc": base * rng.uniform(0.5, 1.5),
                          "energy_efficiency": 1e9, "jain": 0.5}
                         for s in range(6) for v, base in (("mmse", 3e11), ("codebook", 1e11))])
    text = _report_with(tmp_path, "diag_codebook", diag)
    section = text.split("## Diagnostic: one flight, five families of beams")[1].split("\n## ")[0]
    s = agg.seed_summary(diag, ["variant"], "sdc", n_resamples=100).set_index("variant")
    assert md.cell(s.loc["mmse"], 1e9) in section
    s = agg.seed_summary(diag, ["variant"], "sdc").set_index("variant")
    assert md.cell(s.loc["mmse"], 1e9) not in section


def test_the_report_stage_depends_on_every_module_and_template_of_the_report_and_on_no_sweep_code():
    from pathlib import Path

    import yaml
    root = Path(__file__).resolve().parents[1]
    stage = yaml.safe_load((root / "dvc.yaml").read_text())["stages"]["report"]
    deps = stage["deps"]
    modules = {p.relative_to(root).as_posix() for p in (root / "reports").glob("*.py")}
    assert modules <= set(deps), sorted(modules - set(deps))
    assert "reports/templates" in deps
    assert [d for d in deps if d.startswith("sweeps")] == ["sweeps/figures.py"]   # the presets' grids
    outs = {next(iter(o)) if isinstance(o, dict) else o for o in stage["outs"]}
    assert outs == {"reports/figures", "reports/tables", "reports/REPORT.md"}


def test_templates_ship_with_the_package():
    import tomllib
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    templates = sorted(p.name for p in (root / "reports" / "templates").glob("*"))
    assert data == {"reports": ["templates/*.j2"]} and templates and all(n.endswith(".md.j2") for n in templates)


# -- inputs that cannot mislead -----------------------------------------------------------

def _refused(tmp_path, capsys) -> str:
    """``python -m reports.build`` on ``tmp_path/results``: its exit status must be 1, nothing
    written, one line on stderr (no traceback); returns that line."""
    out = tmp_path / "out"
    assert main(["--results", str(tmp_path / "results"), "--out", str(out), "--tuning",
                 str(tmp_path / "no-tuning")]) == 1
    assert not out.exists()
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    return err.strip()


def test_a_table_cut_mid_line_is_refused_naming_the_table_the_row_and_the_column(tmp_path, capsys):
    write_results(tmp_path / "results")
    path = tmp_path / "results" / "fig_antenna.csv"
    text = path.read_text()
    cut = text.index("\n", 2000) + 30          # 30 characters into a line: inside a field
    path.write_text(text[:cut])
    row = text[:cut].count("\n")                # data rows before the cut one, + 1
    column = pd.read_csv(path.parent / "fig_power.csv", nrows=0).columns[text[:cut].split("\n")[-1].count(",")]
    line = _refused(tmp_path, capsys)
    assert line == (f"error: results/fig_antenna.csv: row {row} (line {row + 1}) is partly written: the "
                    f"file ends inside column `{column}`, without a line end (a copy or export cut mid-write)")


def test_a_table_cut_between_rows_is_refused_naming_the_first_missing_row(tmp_path, capsys):
    tables = write_results(tmp_path / "results")
    antenna = tables["fig_antenna"]
    antenna.iloc[:-4].to_csv(tmp_path / "results" / "fig_antenna.csv", index=False)   # 4 rows short
    line = _refused(tmp_path, capsys)
    assert line.startswith("error: results/fig_antenna.csv: no row for M=50, P_max=0.1, K=20, algorithm=greedy, seed=")
    assert f"(3 grid points x 6 algorithms x 3 seeds = 54 rows), it has {len(antenna) - 4}" in line
    # a row twice: two runs the report would average as one
    pd.concat([antenna, antenna.iloc[[5]]]).to_csv(tmp_path / "results" / "fig_antenna.csv", index=False)
    r = antenna.iloc[5]
    assert _refused(tmp_path, capsys) == (
        f"error: results/fig_antenna.csv: two rows for M={r.M}, P_max={r.P_max:g}, K={r.K}, "
        f"algorithm={r.algorithm}, seed={r.seed}: a table holds one row per grid point x algorithm x seed")


def test_a_value_that_is_not_a_number_is_refused_naming_the_row_and_the_column(tmp_path, capsys):
    tables = write_results(tmp_path / "results")
    power = tables["fig_power"].astype({"sdc": object, "seed": object})
    power.loc[7, "sdc"] = "12.5 Gbit"
    power.to_csv(tmp_path / "results" / "fig_power.csv", index=False)
    assert _refused(tmp_path, capsys) == ("error: results/fig_power.csv: row 8 (line 9), column `sdc`: "
                                          "'12.5 Gbit' is not a finite number")
    power.loc[7, "sdc"] = 1.0
    power.loc[3, "seed"] = 1.5
    power.to_csv(tmp_path / "results" / "fig_power.csv", index=False)
    assert _refused(tmp_path, capsys).endswith("row 4 (line 5), column `seed`: '1.5' is not an integer")
    power.loc[3, "seed"] = 0
    power.loc[5, "algorithm"] = ""                     # an empty cell where the report needs one
    power.to_csv(tmp_path / "results" / "fig_power.csv", index=False)
    assert _refused(tmp_path, capsys).endswith("row 6 (line 7), column `algorithm`: '' is empty")
    # a column the report summarises where a table has it: empty cells are runs that did not
    # record it, a text is refused
    power.loc[5, "algorithm"] = tables["fig_power"].loc[5, "algorithm"]
    power["discounted_return"] = [""] * 3 + [1.0] * (len(power) - 3)
    power.to_csv(tmp_path / "results" / "fig_power.csv", index=False)
    assert np.isnan(load_results(tmp_path / "results").tables["fig_power"]["discounted_return"][:3]).all()
    power.loc[9, "discounted_return"] = "n/a"
    power.to_csv(tmp_path / "results" / "fig_power.csv", index=False)
    assert _refused(tmp_path, capsys).endswith(
        "row 10 (line 11), column `discounted_return`: 'n/a' is not a finite number")


@pytest.mark.parametrize("content, message", [
    ("", "empty file (no header line)"),
    ("algorithm,seed,M,P_max,K,sdc,energy_efficiency,jain\n", "a header and no rows"),
    ("algorithm,seed,M,P_max,K,sdc,energy_efficiency,jain\nrla,0,30,0.1,20,1e11,1e9\n",
     "row 1 (line 2) has 7 fields, the header 8, it ends after column `energy_efficiency`"),
])
def test_empty_headless_and_ragged_tables_are_refused(tmp_path, content, message):
    from reports.checks import TableError
    write_results(tmp_path / "results")
    (tmp_path / "results" / "fig_jain.csv").write_text(content)
    with pytest.raises(TableError) as err:
        build(tmp_path / "results", tmp_path / "out", n_resamples=50)
    assert str(err.value) == f"results/fig_jain.csv: {message}"
    assert not (tmp_path / "out").exists()


def test_a_complete_table_with_fewer_seeds_than_its_preset_is_built_and_reported(tmp_path):
    """Complete (every grid point x algorithm x seed it holds has its row) but one seed of the
    preset's: built, and the summary names the shortfall from the preset (uavdc.config) and the
    figure's grid and algorithms (sweeps.figures)."""
    from sweeps.figures import FIGURES
    from uavdc.config import get_preset
    tables = write_results(tmp_path / "results")
    antenna = tables["fig_antenna"].assign(preset="paper")
    antenna[antenna["seed"] == 0].to_csv(tmp_path / "results" / "fig_antenna.csv", index=False)
    inputs = load_results(tmp_path / "results")
    missing_grid = sorted(set(FIGURES["fig_antenna"].values("paper")) - {10, 30, 50})
    missing_algs = [a for a in (*FIGURES["fig_antenna"].algorithms, *FIGURES["fig_antenna"].references)
                    if a not in set(antenna["algorithm"])]
    assert inputs.shortfalls["fig_antenna"] == (
        f"1 of preset paper's {get_preset('paper').seeds} seeds; no M = "
        + ", ".join(f"{v:g}" for v in missing_grid) + " of its grid; no " + ", ".join(missing_algs)
        + " of its algorithms")
    # the smoke tables hold their preset's seeds and grid; only the figure's algorithms they lack
    assert inputs.shortfalls["fig_power"] == "no " + ", ".join(
        a for a in (*FIGURES["fig_power"].algorithms, *FIGURES["fig_power"].references)
        if a not in set(tables["fig_power"]["algorithm"])) + " of its algorithms"
    text = build(tmp_path / "results", tmp_path / "out", n_resamples=50).read_text()
    summary = text.split("## Summary")[1].split("\n## ")[0]
    assert f"`results/fig_antenna.csv`: {inputs.shortfalls['fig_antenna']}" in summary
    assert "fig_antenna 0" in summary                                # the seeds line says so too


def test_help_says_what_is_checked(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--help"])
    assert exit_.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "Every table is checked before it is summarised" in text
    assert "refused with one line naming the table, the row and the column (exit status 1, nothing written)" in text
    assert "fewer seeds" in text


# -- a report to look at: the comparison grid and the seeds a question needs ---------------

def test_the_verdict_grid_marks_every_point_and_the_seeds_an_unresolved_one_needs():
    from reports.objective import objective_table, point_labels
    rows = []
    for m, k in ((10, 20), (30, 20), (50, 20), (30, 10)):       # an M sweep and a K point
        for s in range(4):
            base = {"seed": s, "M": m, "P_max": 0.1, "K": k, "preset": "smoke"}
            gap = {(10, 20): 5.0, (30, 20): -5.0, (30, 10): 3.0,
                   (50, 20): (-1.0, 2.0, -1.0, 1.5)[s]}[(m, k)]          # above, below, around 0
            rows += [{**base, "algorithm": "greedy", "sdc": 100.0 + s, "discounted_return": 10.0 + s},
                     {**base, "algorithm": "rla", "sdc": 100.0 + s + gap, "discounted_return": 10.0 + s + gap}]
    table = objective_table(pd.DataFrame(rows), n_resamples=200)
    labels = point_labels(table)
    assert list(labels.values()) == ["M=10", "M=50", "K=10", "default (M=30, P_max=0.1, K=20)"]
    grid = md.verdict_grid(table, ("discounted_return", "sdc"))
    assert list(grid.columns) == ["pair", "M=10", "M=50", "K=10", "default"]
    open_ = table[(table["M"] == 50) & (table["metric"] == "sdc")].iloc[0]
    diffs = np.array([-1.0, 2.0, -1.0, 1.5])
    assert open_["outcome"] == "unresolved" and open_["spread"] == pytest.approx(diffs.std(ddof=1))
    assert open_["seeds_needed"] == st.seeds_needed(diffs.mean(), diffs.std(ddof=1))
    n = int(open_["seeds_needed"])
    assert grid.values.tolist() == [["RLA vs greedy (ref.)", "▲ / ▲", f"· {n} / · {n}", "▲ / ▲", "▼ / ▼"]]
    assert table.loc[table["outcome"] != "unresolved", "seeds_needed"].isna().all()


def test_seeds_needed_is_the_smallest_n_whose_t_test_has_the_power():
    from scipy import stats as sp
    for effect, spread in ((1.0, 1.0), (0.3, 1.0), (-2.0, 0.5), (40.0, 151.0)):
        n, ratio = st.seeds_needed(effect, spread), abs(effect) / spread
        enough = [np.sqrt(k) * ratio >= sp.t.ppf(0.975, k - 1) + sp.t.ppf(st.POWER, k - 1) for k in (n - 1, n)]
        assert enough[1] and (n == 2 or not enough[0])
        # near the normal-approximation answer ((z_0.975 + z_0.8) s / d)^2, a little above it
        z = ((sp.norm.ppf(0.975) + sp.norm.ppf(st.POWER)) * spread / abs(effect)) ** 2
        assert z <= n <= z + 4
    assert st.seeds_needed(1.0, 1.0) == 10
    assert st.seeds_needed(0.0, 1.0) is None and st.seeds_needed(np.nan, 1.0) is None
    assert st.seeds_needed(1e-4, 1.0) is None                    # beyond MAX_SEEDS
    assert st.seeds_needed(1.0, 0.0) == 2
    # the spread an interval implies: a t interval's width back to the seeds' deviation
    x = np.array([1.0, 3.0, 2.0, 6.0, 4.0])
    half = sp.t.ppf(0.975, 4) * x.std(ddof=1) / np.sqrt(5)
    assert st.interval_spread(x.mean() - half, x.mean() + half, 5) == pytest.approx(x.std(ddof=1))
    assert np.isnan(st.interval_spread(0.0, 1.0, 1))


def test_the_comparison_figures_draw_each_point_with_its_interval_and_verdict():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reports import plots
    from reports.objective import objective_table, point_labels
    runs = _runs("fig_antenna", "M", (10, 30), algorithms=("alo", "greedy"))
    codebook = runs[runs["algorithm"] == "greedy"].assign(algorithm="greedy_codebook")
    runs = pd.concat([runs, codebook.assign(sdc=codebook["sdc"] * 0.8)], ignore_index=True)
    runs["discounted_return"] = runs["sdc"] / 1e9
    table = objective_table(runs, n_resamples=100)
    labels = point_labels(table)
    fig, axes = plt.subplots(2, 2, squeeze=False)
    plots.plot_comparison(table, labels, ("discounted_return", "sdc"), axes, {"sdc": "SDC"})
    # a row per heuristic, a column per metric; per point one interval and one estimate marker
    sdc = table[(table["heuristic"] == "greedy") & (table["metric"] == "sdc")]
    lines = [ln for ln in axes[0, 1].get_lines() if ln.get_linestyle() == "-"]
    estimates = sorted(ln.get_xdata()[0] for ln in lines if len(ln.get_xdata()) == 1)
    assert estimates == pytest.approx(sorted(sdc["estimate"] / 1e9))
    colours = {tuple(ln.get_color()) if not isinstance(ln.get_color(), str) else ln.get_color() for ln in lines}
    assert colours == {plots.VERDICT_COLOURS[o] for o in sdc["outcome"]}
    assert [t.get_text() for t in axes[0, 0].get_yticklabels()] == list(labels.values())
    assert "greedy-CB (ref.)" in axes[1, 0].get_xlabel() and "SDC [Gbit]" in axes[0, 1].get_xlabel()
    plt.close(fig)


def test_an_algorithm_without_a_fixed_colour_never_takes_a_fixed_one():
    """A name without an entry in the fixed colours (``rla_plus``, a new extra) is drawn in a
    colour no fixed algorithm has, so two lines of one figure never share a colour by chance."""
    from reports.plots import _COLOURS, algorithm_style

    fixed = set(_COLOURS.values())
    for name in ("rla_plus", "alo_vdn", "rla_zf", "rla_dd", "alo_mmse", "x"):
        assert algorithm_style(name)["color"] not in fixed, name


def test_provenance_lists_the_code_drift_check_and_names_a_bias(tmp_path):
    """A ``code_drift/drift_summary.csv`` beside the tables (``python -m reports.drift``) is listed
    in Provenance; an interval that excludes 0 is named, one that holds it is not."""
    from reports import drift

    results = tmp_path / "results"
    write_results(results)
    for side, shift in (("before", 0.0), ("after", 7e9)):
        runs = _runs("fig_training", None, None, algorithms=("rla", "alo"), seeds=tuple(range(110, 116)))
        runs["discounted_return"] = runs["sdc"] / 1e9
        runs.loc[runs.algorithm == "rla", "sdc"] += shift          # rla moves by 7 Gbit on every seed
        (tmp_path / side).mkdir()
        runs.to_csv(tmp_path / side / "fig_training.csv", index=False)
    assert drift.main(["--before", str(tmp_path / "before"), "--after", str(tmp_path / "after"),
                       "--out", str(results / "code_drift"), "--before-code", "commit aaa",
                       "--after-code", "commit bbb"]) == 0
    text = build(results, tmp_path / "out", n_resamples=100).read_text()
    line = next(t for t in text.splitlines() if t.startswith("- Code drift"))
    assert "made by commit bbb" in line and "as commit aaa" in line
    assert "an interval excludes 0 for RLA" in line and "ALO" not in line.split("excludes 0 for")[1]
    assert "| RLA | 6 | – | 7 [7, 7] (up) |" in text

    summary = results / "code_drift" / "drift_summary.csv"
    pd.read_csv(summary).drop(columns="bias").to_csv(summary, index=False)
    with pytest.raises(TableError, match="no column `bias`"):
        build(results, tmp_path / "out2", n_resamples=100)


def test_provenance_marks_changes_outside_the_builds_own_outputs_only(tmp_path):
    """``dvc repro`` deletes the report's outputs before it rebuilds them: that alone is no
    uncommitted change; an edit anywhere else is."""
    import subprocess

    from reports.build import provenance

    def run(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    (tmp_path / "out" / "figures").mkdir(parents=True)
    (tmp_path / "out" / "figures" / "a.png").write_text("png")
    (tmp_path / "out" / "REPORT.md").write_text("page")
    (tmp_path / "code.py").write_text("x = 1\n")
    run("init", "-q")
    run("-c", "user.name=t", "-c", "user.email=t@t", "add", ".")
    run("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "c")
    outputs = [tmp_path / "out" / "figures", tmp_path / "out" / "tables", tmp_path / "out" / "REPORT.md"]
    (tmp_path / "out" / "figures" / "a.png").unlink()
    (tmp_path / "out" / "REPORT.md").write_text("new page")
    assert "uncommitted" not in provenance(tmp_path, outputs)["commit"]
    assert "uncommitted" in provenance(tmp_path)["commit"]
    (tmp_path / "code.py").write_text("x = 2\n")
    assert "uncommitted" in provenance(tmp_path, outputs)["commit"]

"""reports/objective.py: the learners against the heuristics on their own objective (discounted
return) and on SDC, paired by seed, on small hand-made runs tables; the section's tables with and
without the ``discounted_return`` column, alone and in the built report (its figures and CSV)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from reports import objective as ob
from reports import stats as st
from reports.build import build
from reports.load import Inputs
from reports.render import objective_view

BOOT = {"n_resamples": 200}
OBJECTIVE_TITLE = "Learners against the heuristics on their own objective"   # the sections' headings
VARIANTS_TITLE = "Our labelled variants against the heuristics (evaluation seeds)"
SEEDS = (0, 1, 2, 3)
# per-seed offsets of each learner from its reference, at every grid point
RLA_MINUS_GREEDY = {"discounted_return": [1.0, 2.0, 3.0, -1.0], "sdc": [-2e9, -1e9, -3e9, -4e9]}
ALO_MINUS_GREEDY_CB = {"discounted_return": [0.5, 0.5, 0.5, 0.5], "sdc": [1e9, 1e9, -1e9, 1e9]}


def _runs(points=((30, 0.1, 20), (50, 0.1, 20)), objective=True) -> pd.DataFrame:
    rows = []
    for m, p, k in points:
        base = {"greedy": (100.0, 300e9), "greedy_codebook": (80.0, 200e9)}
        for s in SEEDS:
            values = {alg: (ret + s, sdc + s * 1e9) for alg, (ret, sdc) in base.items()}
            g, cb = values["greedy"], values["greedy_codebook"]
            values["rla"] = (g[0] + RLA_MINUS_GREEDY["discounted_return"][s],
                             g[1] + RLA_MINUS_GREEDY["sdc"][s])
            values["alo"] = (cb[0] + ALO_MINUS_GREEDY_CB["discounted_return"][s],
                             cb[1] + ALO_MINUS_GREEDY_CB["sdc"][s])
            for alg, (ret, sdc) in values.items():
                rows.append({"figure": "fig_antenna", "algorithm": alg, "seed": s, "M": m,
                             "P_max": p, "K": k, "sdc": sdc, "energy_efficiency": sdc / 1e3,
                             "jain": 0.5, "preset": "smoke", "run_key": f"{alg}-{s}-{m}-{p}-{k}",
                             "run_id": f"id{len(rows)}", "discounted_return": ret,
                             "slot_timing": "transmit_then_move", "observation": "compact"})
    runs = pd.DataFrame(rows)
    return runs if objective else runs.drop(columns="discounted_return")


def test_paired_comparison_hand_computed():
    c = ob.paired_comparison(np.array([2.0, 4.0, 6.0, 0.0]), np.array([1.0, 2.0, 3.0, 1.0]), **BOOT)
    assert c["n_seeds"] == 4 and c["wins"] == 3
    assert c["estimate"] == pytest.approx(1.25)
    assert c["ci_low"] <= 1.25 <= c["ci_high"] and c["method"] in ("BCa", "percentile")
    assert ob.paired_comparison(np.array([1.0]), np.array([0.0]))["outcome"] is None  # one seed
    none = ob.paired_comparison(np.array([]), np.array([]))          # no seed in common
    assert (none["n_seeds"], none["wins"], none["method"], none["outcome"]) == (0, 0, "none", None)
    assert np.isnan([none["estimate"], none["ci_low"], none["ci_high"], none["seeds_needed"]]).all()
    with pytest.raises(ValueError, match="equal"):
        ob.paired_comparison(np.array([1.0, 2.0]), np.array([1.0]))


def test_heuristics_per_learner():
    assert ob.LEARNERS == ("rla", "alo", "ddqn_alo", "fbs", "alo_plus")
    assert ob.heuristics_for("rla") == ob.heuristics_for("fbs") == ("greedy",)
    for codebook in ("alo", "ddqn_alo", "alo_plus"):
        assert ob.heuristics_for(codebook) == ("greedy", "greedy_codebook")


def test_objective_table_pairs_by_seed_on_a_synthetic_table():
    table = ob.objective_table(_runs(), **BOOT)
    # 2 points x (rla: greedy; alo: greedy, greedy_codebook) x 2 metrics
    assert len(table) == 2 * 3 * 2
    assert set(zip(table["learner"], table["heuristic"])) == {
        ("rla", "greedy"), ("alo", "greedy"), ("alo", "greedy_codebook")}
    at = table.set_index(["M", "learner", "heuristic", "metric"])
    r = at.loc[(30, "rla", "greedy", "discounted_return")]
    assert (r["n_seeds"], r["wins"]) == (4, 3) and r["estimate"] == pytest.approx(1.25)
    r = at.loc[(30, "rla", "greedy", "sdc")]
    assert r["wins"] == 0 and r["estimate"] == pytest.approx(-2.5e9) and r["outcome"] == "fails"
    r = at.loc[(50, "alo", "greedy_codebook", "discounted_return")]
    assert r["wins"] == 4 and r["estimate"] == pytest.approx(0.5)
    r = at.loc[(50, "alo", "greedy_codebook", "sdc")]
    assert r["wins"] == 3 and r["estimate"] == pytest.approx(0.5e9)
    r = at.loc[(30, "alo", "greedy", "discounted_return")]  # 80 + 0.5 against 100
    assert r["wins"] == 0 and r["estimate"] == pytest.approx(-19.5) and r["outcome"] == "fails"

    summary = ob.objective_summary(table).set_index(["learner", "heuristic", "metric"])
    s = summary.loc[("rla", "greedy", "discounted_return")]
    assert (s["points"], s["seed_pairs"], s["wins"]) == (2, 8, 6)
    assert s["above"] + s["below"] + s["unresolved"] + s["no_interval"] == 2
    s = summary.loc[("alo", "greedy", "sdc")]
    assert (s["wins"], s["below"]) == (0, 2)


def test_objective_table_pairs_only_seeds_both_have():
    runs = _runs(points=((30, 0.1, 20),))
    drop = (runs["algorithm"] == "greedy") & (runs["seed"] == 3)
    runs.loc[(runs["algorithm"] == "rla") & (runs["seed"] == 0), "discounted_return"] = np.nan
    table = ob.objective_table(runs[~drop], **BOOT).set_index(["learner", "heuristic", "metric"])
    r = table.loc[("rla", "greedy", "discounted_return")]
    assert (r["n_seeds"], r["wins"]) == (2, 2) and r["estimate"] == pytest.approx(2.5)  # seeds 1, 2
    assert table.loc[("rla", "greedy", "sdc"), "n_seeds"] == 3
    assert ob.objective_table(runs, ("sdc",), **BOOT)["metric"].unique().tolist() == ["sdc"]


def _section(tables, inputs=None, **bootstrap) -> dict:
    """The section's context as the report builds it: the numbers, then the tables."""
    return objective_view(ob.objective_result(tables, **bootstrap), inputs)


def test_section_with_the_column():
    view = _section({"fig_antenna": _runs()}, Inputs(source="results/x"), **BOOT)
    assert view["used"] == ["results/x/fig_antenna.csv"] and view["availability"]["state"] == "ok"
    assert view["metrics"] == ["discounted return", "SDC"] and view["points"] == 2
    lines = view["summary"].splitlines()
    assert lines[0] == "| learner | against | discounted return: seeds higher; points | SDC: seeds higher; points |"
    table = ob.objective_table(_runs(), **BOOT)
    rla = table[(table["learner"] == "rla") & (table["metric"] == "discounted_return")]
    above, open_ = int((rla["outcome"] == "holds").sum()), int((rla["outcome"] == "unresolved").sum())
    assert lines[2] == f"| RLA | greedy (ref.) | 6/8; {above} ▲, 0 ▼, {open_} · | 0/8; 0 ▲, 2 ▼, 0 · |"
    assert lines[4].startswith("| ALO | greedy-CB (ref.) | 8/8; 2 ▲, 0 ▼, 0 · |")
    # the grid: one row per pair, one column per point; RLA's SDC below at both
    grid = view["grid"].splitlines()
    assert grid[0] == "| pair | M=50 | default |"
    assert grid[2].startswith("| RLA vs greedy (ref.) |") and grid[2].count("/ ▼") == 2
    # ALO - greedy_codebook SDC per seed +1, +1, -1, +1 Gbit: unresolved, with the seeds an
    # effect of +0.5 needs at that spread
    diffs = np.array(ALO_MINUS_GREEDY_CB["sdc"])
    n = st.seeds_needed(diffs.mean(), diffs.std(ddof=1))
    assert grid[4] == f"| ALO vs greedy-CB (ref.) | ▲ / · {n} | ▲ / · {n} |" and n > len(SEEDS)


def test_section_without_the_column_gives_the_sdc_comparisons():
    view = _section({"fig_antenna": _runs(objective=False)}, **BOOT)
    assert view["availability"]["state"] == "no_column" and view["metrics"] == ["SDC"]
    lines = view["summary"].splitlines()
    assert lines[0] == "| learner | against | SDC: seeds higher; points |"
    assert lines[2] == "| RLA | greedy (ref.) | 0/8; 0 ▲, 2 ▼, 0 · |"
    assert "/" not in view["grid"].splitlines()[2]                       # one metric per cell
    empty = _runs()
    empty["discounted_return"] = np.nan                                 # exported, never logged
    assert _section({"fig_antenna": empty}, **BOOT)["availability"]["state"] == "empty"
    partial = _runs()
    partial.loc[partial["seed"] == 0, "discounted_return"] = np.nan
    assert _section({"fig_antenna": partial}, **BOOT)["availability"] == {
        "usable": True, "state": "partial", "lacking": 8, "compared": 32}
    assert ob.objective_result({"fig_antenna": _runs().query("algorithm in ['rla', 'alo']")}) is None
    assert ob.objective_result({}) is None and objective_view(None) is None


def test_section_counts_runs_shared_by_two_tables_once_and_warns_on_loose_pairing():
    runs = _runs()
    default = runs[runs["M"] == 30].assign(figure="fig_training")
    loose = runs.assign(slot_timing="move_then_transmit", observation="summary")
    once = _section({"fig_antenna": runs, "fig_training": default}, **BOOT)
    assert once["summary"].splitlines()[2].startswith("| RLA | greedy (ref.) | 6/8;")   # not 9/12
    assert _section({"fig_antenna": loose}, **BOOT)["loose_pairs"] == len(runs)
    assert once["loose_pairs"] == 0


def test_objective_result_is_numbers_only():
    """What the section is written from: which column is usable, how many runs pair loosely."""
    runs = _runs()
    assert ob.objective_availability(runs) == {"usable": True, "state": "ok", "lacking": 0,
                                               "compared": 32}
    assert ob.objective_availability(runs.drop(columns="discounted_return"))["state"] == "no_column"
    partial = runs.assign(discounted_return=np.where(runs["seed"] == 0, np.nan,
                                                     runs["discounted_return"]))
    assert ob.objective_availability(partial) == {"usable": True, "state": "partial",
                                                  "lacking": 8, "compared": 32}
    assert ob.loose_pairing_runs(runs) == 0
    assert ob.loose_pairing_runs(runs.assign(slot_timing="move_then_transmit",
                                             observation="summary")) == len(runs)
    result = ob.objective_result({"fig_antenna": runs, "fig_jain": None}, **BOOT)
    assert result.used == ("fig_antenna",) and result.metrics == (ob.OBJECTIVE, "sdc")
    assert list(result.table.columns) == ob.TABLE_COLUMNS and len(result.summary) == 3 * 2


@pytest.mark.parametrize("objective", [True, False])
def test_built_report_has_the_section(tmp_path, objective):
    folder = tmp_path / "results"
    folder.mkdir()
    _runs(objective=objective).to_csv(folder / "fig_antenna.csv", index=False)
    text = build(folder, tmp_path / "out", tmp_path / "no-tuning", **BOOT).read_text()
    assert f"## {OBJECTIVE_TITLE}" in text
    section = text.split(f"## {OBJECTIVE_TITLE}")[1].split("\n## ")[0]
    assert "![rla](figures/cmp_rla.png)" in section and "![alo](figures/cmp_alo.png)" in section
    assert "](tables/objective_points.csv)" in section
    points = pd.read_csv(tmp_path / "out" / "tables" / "objective_points.csv")
    table = ob.objective_table(_runs(objective=objective), **BOOT)
    assert len(points) == len(table) and list(points.columns) == [*ob.TABLE_COLUMNS[:6], "unit", *ob.TABLE_COLUMNS[6:]]
    sdc = points[(points["learner"] == "RLA") & (points["metric"] == "sdc") & (points["M"] == 30)].iloc[0]
    assert sdc["unit"] == "Gbit" and sdc["estimate"] == pytest.approx(-2.5)
    assert ("| discounted return: seeds higher; points |" in section) is objective


def test_built_report_has_a_variants_section_from_the_variants_folder(tmp_path):
    """``<results>/variants/``: our labelled variants (here rla_plus, its rows those of the
    synthetic RLA) against the heuristics in a section of their own, the paper learners'
    section unchanged; without the folder there is no such section."""
    folder = tmp_path / "results"
    (folder / "variants").mkdir(parents=True)
    runs = _runs()
    runs.to_csv(folder / "fig_antenna.csv", index=False)
    variant = runs[runs["algorithm"].isin(["rla", "greedy"])].replace({"algorithm": {"rla": "rla_plus"}})
    variant.to_csv(folder / "variants" / "fig_antenna.csv", index=False)
    text = build(folder, tmp_path / "out", tmp_path / "no-tuning", **BOOT).read_text()
    head, _, section = text.partition(f"## {VARIANTS_TITLE}")
    assert section and f"## {OBJECTIVE_TITLE}" in head
    section = section.split("\n## ")[0]
    from uavdc.algorithms import ALGORITHMS

    overrides = ALGORITHMS["rla_plus"].agent_overrides
    assert "RLA+ (ours)" in section and overrides
    for name, value in overrides:          # the section says what the variant changes
        assert f"`{name}={value}`" in section
    assert "variants/fig_antenna.csv" in section
    assert "![rla_plus](figures/cmp_rla_plus.png)" in section and "](tables/variants_points.csv)" in section
    assert (tmp_path / "out" / "figures" / "cmp_rla_plus.png").is_file()
    # the same pairs as RLA's in the main section: 3 of 4 seeds higher on the return at both points
    result = ob.objective_result({"fig_antenna": variant}, ("rla_plus",), **BOOT)
    same = ob.objective_result({"fig_antenna": runs}, **BOOT).table
    assert result.table.drop(columns="learner").equals(
        same[same["learner"] == "rla"].drop(columns="learner").reset_index(drop=True))
    # given the folder above the preset's (as build's default, results/, is): found beside the tables
    root = tmp_path / "root"
    (root / "paper" / "variants").mkdir(parents=True)
    runs.to_csv(root / "paper" / "fig_antenna.csv", index=False)
    variant.to_csv(root / "paper" / "variants" / "fig_antenna.csv", index=False)
    assert VARIANTS_TITLE in build(root, tmp_path / "out2", tmp_path / "no-tuning", **BOOT).read_text()
    (folder / "variants" / "fig_antenna.csv").unlink()
    (folder / "variants").rmdir()
    assert VARIANTS_TITLE not in build(folder, tmp_path / "out", tmp_path / "no-tuning", **BOOT).read_text()

"""sweeps/diagnostics.py: the diagnostic tables behind the report's analysis (they train agents
on the smoke budget, seconds each) and how the report shows them."""

from __future__ import annotations

import pandas as pd
import pytest
from test_reports import write_results

from reports.build import build


def _report_with(tmp_path, name: str, table: pd.DataFrame) -> str:
    """REPORT.md built from the synthetic results with ``results/<name>.csv`` = ``table``."""
    write_results(tmp_path / "results")
    table.to_csv(tmp_path / "results" / f"{name}.csv", index=False)
    return build(tmp_path / "results", tmp_path / "out", n_resamples=100).read_text()


@pytest.mark.slow  # default tier <= ~4 min on 2 cores; CI runs the slow tier
def test_codebook_diagnostic_orders_the_beams(tmp_path):
    from sweeps.diagnostics import CODEBOOK_VARIANTS
    from sweeps.diagnostics import main as diag_main
    out = tmp_path / "diag.csv"
    assert diag_main(["codebook", "--seeds", "2", "--episodes", "2", "--antennas", "10,30",
                      "--out", str(out)]) == 0
    table = pd.read_csv(out)
    assert list(dict.fromkeys(table["variant"])) == list(CODEBOOK_VARIANTS)
    assert sorted(table["M"].unique()) == [10, 30] and len(table) == 2 * 2 * len(CODEBOOK_VARIANTS)
    sdc = table[table["M"] == 30].groupby("variant")["sdc"].mean()
    # channel-aware MMSE > geometric beams ~ the codebook aimed from the slot's position >>
    # the codebook aimed from the previous position > random beams
    assert sdc["MMSE (RLA's inner loop)"] > sdc["fixed geometric (FBS)"]
    assert sdc["codebook, aimed from q[n]"] > 2 * sdc["codebook, aimed from q[n-1]"]
    assert sdc["codebook, aimed from q[n-1]"] > sdc["codebook, random"]
    text = _report_with(tmp_path, "diag_codebook", table)
    assert "## Diagnostic: one flight, five families of beams" in text
    assert "codebook, aimed from q[n-1]" in text and "(n=2)" in text
    assert "against the number of antennas M" in text and "\n| 10 | " in text


def test_codebook_diagnostic_mmse_column_is_the_greedy_reference_run():
    from sweeps.diagnostics import codebook_table
    from uavdc.config import get_preset
    from uavdc.evaluation import summarise
    from uavdc.training import train
    p = get_preset("smoke")
    table = codebook_table([1], episodes=p.agent.eval_episodes, preset="smoke")
    mmse = table.loc[table["variant"] == "MMSE (RLA's inner loop)", "sdc"].item()
    # the diagnostic runs under move_then_transmit (where its two aims differ)
    old_timing = p.scenario.replace(slot_timing="move_then_transmit")
    reference = summarise(train("greedy", old_timing, p.agent, 1).evaluation)["sdc"]
    assert mmse == pytest.approx(reference, rel=1e-12)  # same flight, same fading


def test_diagnostics_cli_rejects_bad_input_before_work(capsys):
    from sweeps.diagnostics import main as diag_main
    for argv, field in ((["nope"], "PART='nope'"), (["--alo-preset", "big"], "--alo-preset"),
                        (["--alo-seeds", "0"], "--alo-seeds=0"), (["--antennas", "0,10"], "--antennas")):
        with pytest.raises(SystemExit):
            diag_main(argv)
        assert field in capsys.readouterr().err


def test_alo_beam_diagnostic_reproduces_the_run_and_overrides_beams(monkeypatch, tmp_path):
    import sweeps.diagnostics as diag
    table = diag.alo_beam_table([0], preset="smoke")
    assert list(table["variant"]) == list(diag.ALO_BEAM_VARIANTS) * 2
    assert list(dict.fromkeys(table["algorithm"])) == ["alo", "ddqn_alo"]
    for col in ("pick_is_qn_beam", "pick_is_other_end_beam", "pick_within_1_of_qn"):
        assert table[col].between(0, 1).all()
    own = table.iloc[0]
    assert own.pick_within_1_of_qn >= own.pick_is_qn_beam and own.chance == pytest.approx(1 / 30)
    assert (table["sdc"] > 0).all() and table["sdc"].nunique() > 1  # the override changes beams
    text = _report_with(tmp_path, "diag_alo_beams", table)
    assert "## Diagnostic: the codebook learners' own flights with their beams replaced" in text
    assert "own moves, MMSE beams" in text and "pick = other end's beam" in text
    assert "\nDDQN-ALO:\n" in text and "| DDQN-ALO | 0 |" in text
    # the check that the re-evaluation is the run's own: other fading must be caught
    monkeypatch.setattr(diag, "_evaluation_seed", lambda seed: 12345)
    with pytest.raises(RuntimeError, match="evaluation fading differs"):
        diag.alo_beam_table([0], preset="smoke", algorithms=("alo",))


def test_inner_loop_swap_changes_the_beams_only():
    from sweeps.diagnostics import inner_loop_table
    swap = inner_loop_table([0], preset="smoke")
    assert list(swap.columns) == ["seed", "sdc_mmse", "sdc_sca", "eval_seconds_mmse",
                                  "eval_seconds_sca"]
    row = swap.iloc[0]
    assert row.sdc_mmse > 0
    assert row.sdc_sca == pytest.approx(row.sdc_mmse, rel=1e-6)  # SCA reaches the MMSE optimum
    assert row.eval_seconds_sca > row.eval_seconds_mmse


@pytest.mark.parametrize("timing", ["move_then_transmit", "transmit_then_move"])
def test_alo_beam_override_aims_from_where_the_gns_transmit_in_either_timing(timing):
    """The "aimed from q[n]" override gives every transmitting GN the DFT beam nearest its
    direction from where the slot transmits (the env's own beam_geometric): the end of the
    move when it comes first, the observed position when it comes after; the "other end"
    override then misses it on most transmissions."""
    from sweeps.diagnostics import _BeamOverride
    from uavdc.config import Scenario
    from uavdc.env import DataCollectionEnv
    from uavdc.evaluation import evaluate, summarise
    from uavdc.policies import RandomPolicy
    sc = Scenario(num_gns=6, num_antennas=16, area=600.0, coverage_radius=300.0, slot_timing=timing)
    env = DataCollectionEnv(sc, "codebook", layout_seed=4)
    hits = {}
    for aim in ("transmit", "other_end"):
        wrapped = _BeamOverride(RandomPolicy(env, seed=1), env, aim)
        ev = summarise(evaluate(wrapped, env, 3, seed=2))
        hits[aim] = ev["beam_hit_geometric"]
        assert wrapped.counts["transmissions"] > 0
    assert hits["transmit"] == 1.0
    assert hits["other_end"] < 0.8


def test_alo_beams_cli_writes_its_table_and_prints_the_summary(tmp_path, capsys):
    """The entry point dvc's stage diag_alo runs, end to end on the smoke preset."""
    from sweeps.diagnostics import ALO_BEAM_VARIANTS
    from sweeps.diagnostics import main as diag_main
    out = tmp_path / "diag_alo_beams.csv"
    assert diag_main(["alo_beams", "--alo-preset", "smoke", "--alo-seeds", "1", "--alo-out", str(out)]) == 0
    table = pd.read_csv(out)
    assert list(dict.fromkeys(table["variant"])) == list(ALO_BEAM_VARIANTS)
    assert "the move's other end's beam" in capsys.readouterr().err

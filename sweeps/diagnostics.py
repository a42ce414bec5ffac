"""Diagnostics behind the report's explanations: ``python -m sweeps.diagnostics [PART ...]``.

``codebook``: how much SDC each family of receive beams can deliver on the paper's default
scenario under the ``move_then_transmit`` timing (the only one where the two aims below
differ) when the flight is the same for all of them (the ``greedy`` reference: nearest unserved
GN, full power), so that only the beams differ:

- ``mmse``: RLA's inner loop (closed form, channel known);
- ``fixed``: FBS's beams (steered at each GN's geometric direction at the slot's position);
- ``codebook, aimed from q[n]``: ALO's DFT codebook, each GN's beam the one nearest its
  geometric direction from where the slot's move ends (a good heuristic, not a bound: it
  ignores fading and interference);
- ``codebook, aimed from q[n-1]``: the same, aimed from where the UAV was when it chose (a
  heuristic that ignores the slot's own move);
- ``codebook, random``: a uniformly random DFT beam per GN (and random flight).

No training: each row is 10 evaluation episodes (fresh fading) of one layout seed. Writes
``results/diag_codebook.csv``; the report tabulates it.

``inner_loop`` (``--inner-loop-seeds N``, default 5): RLA trained once per seed with the MMSE
inner loop on the quick budget, then its greedy policy evaluated twice on the fading the run
itself is evaluated on (so the MMSE column is ``fig_inner_loop``'s RLA run of that seed; checked),
once with MMSE and once with the paper's SCA + SDR beams. It isolates the beamformer from training:
``fig_inner_loop`` trains with each inner loop, and two trainings fed rates that differ in the
ninth digit can part ways at some argmax and end in different policies. Writes
``results/diag_inner_loop.csv``.

``alo_beams`` (``--alo-seeds N``, default 3; ``--alo-preset``, default ``paper``): ALO and
DDQN-ALO (the two codebook learners) trained exactly as in ``fig_training`` (same configuration
and seed, so the same policy: the row ``as trained`` reproduces that figure's evaluation SDC,
checked), then each greedy policy evaluated on the same evaluation fading with its beam
branches overridden: beams aimed from q[n], where the slot's GNs transmit (the end of the
slot's move under ``move_then_transmit``, the observed position under ``transmit_then_move``),
from the other end of the slot's move (q[n-1], resp. q[n+1]), or MMSE beams (its own moves and
powers kept). While acting as trained it also records how often the beam it picked for a
transmitting GN is the DFT beam nearest that GN's direction from q[n], from the move's other
end, or within one index of the q[n] one (chance: 1/|W| and 3/|W|). It separates "flies badly"
from "the beam branches learned little". Writes ``results/diag_alo_beams.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from uavdc.beamforming import nearest_beam
from uavdc.config import get_preset
from uavdc.env import DataCollectionEnv
from uavdc.evaluation import evaluate, summarise
from uavdc.policies import GreedyPolicy, RandomPolicy
from uavdc.provenance import project_root
from uavdc.training import greedy_policy, train

__all__ = ["CODEBOOK_VARIANTS", "ALO_BEAM_VARIANTS", "codebook_table", "inner_loop_table", "alo_beam_table",
           "main"]

ROOT = project_root()

CODEBOOK_VARIANTS = {
    # variant: (flight policy, beamformer, greedy aim)
    "MMSE (RLA's inner loop)": ("greedy", "mmse", None),
    "fixed geometric (FBS)": ("greedy", "fixed", None),
    "codebook, aimed from q[n]": ("greedy", "codebook", "landing"),
    "codebook, aimed from q[n-1]": ("greedy", "codebook", "current"),
    "codebook, random": ("random", "codebook", None),
}
"""the variants of :func:`codebook_table`, in report order"""


def codebook_table(seeds: Sequence[int], episodes: int = 10, preset: str = "paper",
                   antennas: Sequence[int] | None = None) -> pd.DataFrame:
    """One row per (M, seed, variant) of :data:`CODEBOOK_VARIANTS`, M in ``antennas`` (default:
    the preset's). The evaluation fading is the one ``train`` uses for that seed, so the MMSE
    row is the ``greedy`` reference run."""
    # the question (what the slot's own move costs a beam aimed from where the UAV was) exists
    # only when the move comes before the transmission; under transmit_then_move both aims
    # are the transmitting position
    base = replace(get_preset(preset).scenario, slot_timing="move_then_transmit")
    rows = []
    for m in antennas or (base.num_antennas,):
        scenario = replace(base, num_antennas=int(m))
        for seed in seeds:
            for variant, (flight, beamformer, aim) in CODEBOOK_VARIANTS.items():
                env = DataCollectionEnv(scenario, beamformer, layout_seed=int(seed))
                policy = (GreedyPolicy(env, aim=aim or "landing") if flight == "greedy"
                          else RandomPolicy(env, int(seed)))
                ev = summarise(evaluate(policy, env, episodes, seed=_evaluation_seed(seed)))
                rows.append({"M": int(m), "seed": int(seed), "variant": variant, "flight": flight,
                             "beamformer": beamformer, "sdc": ev["sdc"],
                             "energy_efficiency": ev["energy_efficiency"], "jain": ev["jain"]})
    return pd.DataFrame(rows)


def inner_loop_table(seeds: Sequence[int], preset: str = "quick") -> pd.DataFrame:
    """The ``inner_loop`` table of the module docstring, one row per seed."""
    base = get_preset(preset)
    rows = []
    for seed in seeds:
        result = train("rla", base.scenario, base.agent, int(seed))
        policy = greedy_policy(result.agent)
        row: dict = {"seed": int(seed)}
        for beamformer in ("mmse", "sca"):
            env = DataCollectionEnv(base.scenario, beamformer, base.agent.observation,
                                    layout_seed=int(seed))
            t0 = time.perf_counter()
            ev = summarise(evaluate(policy, env, base.agent.eval_episodes,
                                    seed=_evaluation_seed(seed)))
            row[f"eval_seconds_{beamformer}"] = time.perf_counter() - t0
            row[f"sdc_{beamformer}"] = ev["sdc"]
        _check_reproduced(seed, row["sdc_mmse"], result)
        rows.append(row)
    return pd.DataFrame(rows, columns=["seed", "sdc_mmse", "sdc_sca", "eval_seconds_mmse",
                                       "eval_seconds_sca"])


ALO_BEAM_VARIANTS = {
    # variant: (beamformer of the env, what replaces the policy's beam branches)
    "as trained": ("codebook", None),
    "own moves, beams aimed from q[n]": ("codebook", "transmit"),
    "own moves, beams aimed from the move's other end": ("codebook", "other_end"),
    "own moves, MMSE beams": ("mmse", "mmse"),
}
"""the variants of :func:`alo_beam_table`, in report order"""


class _BeamOverride:
    """Wraps a learned codebook policy: acts as it does but replaces its K beam indices by the
    DFT beam nearest each GN's direction from q[n] (``aim="transmit"``) or from the move's other
    end (``"other_end"``), drops them for an MMSE env (``"mmse"``) or keeps them (``None``), and
    counts how often its own pick for a transmitting GN is each of those beams (module docstring)."""

    def __init__(self, policy, env: DataCollectionEnv, aim: str | None):
        self.policy, self.env, self.aim = policy, env.unwrapped, aim
        sc = self.env.scenario
        self._K, self._radius = sc.num_gns, sc.coverage_radius
        self._num_beams = sc.num_codebook_beams
        self._moves_first = sc.slot_timing == "move_then_transmit"
        self.counts = {"qn": 0, "other_end": 0, "within_1": 0, "transmissions": 0}

    def _nearest_beams(self, position: np.ndarray):
        links = self.env.channel.links(position, self.env.gn_positions)
        beams = nearest_beam(links.sin_aoa, self._num_beams)                      # [K]
        return beams, links.distance

    def __call__(self, obs: np.ndarray, info: dict) -> np.ndarray:
        action = np.array(self.policy(obs, info), dtype=np.int64)  # [2 + K + K] (codebook net)
        K = self._K
        q = np.asarray(info["position"])
        landing = self.env.mover.move(q, info.get("velocity"), int(action[0]), int(action[1])).position
        transmit, other_end = (landing, q) if self._moves_first else (q, landing)
        at_qn, distance = self._nearest_beams(transmit)
        at_other, _ = self._nearest_beams(other_end)
        tx = (distance <= self._radius) & (action[2:2 + K] > 0)      # GNs that transmit at q[n]
        picked = action[2 + K:]
        self.counts["qn"] += int((picked[tx] == at_qn[tx]).sum())
        self.counts["other_end"] += int((picked[tx] == at_other[tx]).sum())
        self.counts["within_1"] += int((np.abs(picked[tx] - at_qn[tx]) <= 1).sum())
        self.counts["transmissions"] += int(tx.sum())
        if self.aim == "mmse":
            return action[:2 + K]
        if self.aim is not None:
            action[2 + K:] = at_qn if self.aim == "transmit" else at_other
        return action


def _evaluation_seed(seed: int) -> int:
    """The evaluation seed :func:`uavdc.training.train` derives from a run's seed (its second
    SeedSequence child); :func:`alo_beam_table` checks it reproduces the run's own evaluation."""
    return int(np.random.SeedSequence(int(seed)).spawn(4)[1].generate_state(1)[0])


def _check_reproduced(seed: int, sdc: float, result) -> None:
    """Raise unless ``sdc`` (the trained policy re-evaluated here, beams unchanged) is the run's
    own evaluation SDC: the diagnostics must compare on the fading the run was scored on."""
    own = summarise(result.evaluation)["sdc"]
    if not np.isclose(sdc, own, rtol=1e-12):
        raise RuntimeError(f"seed {seed}: re-evaluating the {result.algorithm} policy gave SDC "
                           f"{sdc:.6g}, its run {own:.6g}: the evaluation fading differs (has "
                           "train()'s seeding changed?)")


CODEBOOK_LEARNERS = ("alo", "ddqn_alo")
"""the algorithms that pick DFT beams with branches of their network"""


def alo_beam_table(seeds: Sequence[int], preset: str = "paper",
                   algorithms: Sequence[str] = CODEBOOK_LEARNERS) -> pd.DataFrame:
    """The ``alo_beams`` table of the module docstring: one row per (algorithm, seed, variant) of
    :data:`ALO_BEAM_VARIANTS`."""
    base = get_preset(preset)
    scenario, cfg = base.scenario, base.agent
    rows = []
    for algorithm, seed in ((a, s) for a in algorithms for s in seeds):
        result = train(algorithm, scenario, cfg, int(seed))
        policy = greedy_policy(result.agent)
        for variant, (beamformer, aim) in ALO_BEAM_VARIANTS.items():
            env = DataCollectionEnv(scenario, beamformer, cfg.observation, layout_seed=int(seed))
            wrapped = _BeamOverride(policy, env, aim)
            ev = summarise(evaluate(wrapped, env, cfg.eval_episodes, seed=_evaluation_seed(seed)))
            if aim is None:
                _check_reproduced(seed, ev["sdc"], result)
            n = max(wrapped.counts["transmissions"], 1)
            rows.append({"algorithm": algorithm, "seed": int(seed), "variant": variant,
                         "sdc": ev["sdc"],
                         "energy_efficiency": ev["energy_efficiency"], "jain": ev["jain"],
                         "pick_is_qn_beam": wrapped.counts["qn"] / n,
                         "pick_is_other_end_beam": wrapped.counts["other_end"] / n,
                         "pick_within_1_of_qn": wrapped.counts["within_1"] / n,
                         "transmissions": wrapped.counts["transmissions"],
                         "chance": 1.0 / scenario.num_codebook_beams})
    return pd.DataFrame(rows)


PARTS = ("codebook", "inner_loop", "alo_beams")


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected integers separated by commas") from None
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: expected integers >= 1")
    return values


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sweeps.diagnostics",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("parts", nargs="*", metavar="PART",
                        help=f"which tables: {', '.join(PARTS)} (default all)")
    parser.add_argument("--seeds", type=int, default=10, help="layout seeds 0..N-1 of the codebook "
                        "table (default 10)")
    parser.add_argument("--episodes", type=int, default=10, help="evaluation episodes per seed")
    parser.add_argument("--antennas", type=_int_list, default=[10, 30, 50],
                        help="M values of the codebook table (default 10,30,50)")
    parser.add_argument("--inner-loop-seeds", type=int, default=5,
                        help="seeds of the inner-loop swap (quick RLA trainings)")
    parser.add_argument("--alo-seeds", type=int, default=3,
                        help="seeds of the beam override (ALO and DDQN-ALO trainings on "
                        "--alo-preset)")
    parser.add_argument("--alo-preset", default="paper",
                        help="budget preset of those trainings (default paper, as fig_training)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "diag_codebook.csv")
    parser.add_argument("--inner-loop-out", type=Path, default=ROOT / "results" / "diag_inner_loop.csv")
    parser.add_argument("--alo-out", type=Path, default=ROOT / "results" / "diag_alo_beams.csv")
    args = parser.parse_args(argv)
    parts = args.parts or list(PARTS)
    unknown = [p for p in parts if p not in PARTS]
    if unknown:
        parser.error(f"PART={unknown[0]!r}: unknown; valid: {', '.join(PARTS)}")
    for name in ("seeds", "episodes", "inner_loop_seeds", "alo_seeds"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')}={getattr(args, name)}: must be >= 1")
    try:
        get_preset(args.alo_preset)  # an unknown preset fails here, before any work
    except ValueError as err:
        parser.error(f"--alo-preset: {err}")
    if "codebook" in parts:
        table = codebook_table(range(args.seeds), args.episodes, antennas=args.antennas)
        _write(table, args.out)
        means = table.groupby(["M", "variant"], sort=False)["sdc"].mean() / 1e9
        print("\n".join(f"M={m:<3d} {v:32s} SDC {x:8.1f} Gbit" for (m, v), x in means.items()),
              file=sys.stderr)
    if "inner_loop" in parts:
        swap = inner_loop_table(range(args.inner_loop_seeds))
        _write(swap, args.inner_loop_out)
        rel = ((swap["sdc_sca"] - swap["sdc_mmse"]) / swap["sdc_mmse"]).abs().max()
        print(f"inner-loop swap: max |SCA - MMSE| / MMSE = {rel:.2e}; evaluation SCA / MMSE "
              f"time {(swap['eval_seconds_sca'] / swap['eval_seconds_mmse']).median():.0f}x",
              file=sys.stderr)
    if "alo_beams" in parts:
        alo = alo_beam_table(range(args.alo_seeds), args.alo_preset)
        _write(alo, args.alo_out)
        summary = alo.groupby(["algorithm", "variant"], sort=False)[
            ["sdc", "pick_is_qn_beam", "pick_is_other_end_beam"]].mean()
        for (algorithm, variant), r in summary.iterrows():
            line = f"{algorithm:9s} {variant:48s} SDC {r['sdc'] / 1e9:8.1f} Gbit"
            if variant == next(iter(ALO_BEAM_VARIANTS)):
                line += (f"; own pick = q[n] beam {r['pick_is_qn_beam']:.1%}, the move's other end's beam "
                         f"{r['pick_is_other_end_beam']:.1%} (chance {alo['chance'].iloc[0]:.1%})")
            print(line, file=sys.stderr)
    return 0


def _write(table: pd.DataFrame, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    print(f"wrote {path}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())

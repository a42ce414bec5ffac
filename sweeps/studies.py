"""``python -m sweeps.studies``: the tuning studies as one declarative list, and one runner.

A study is a set of configurations of one figure's sweep (each an ``--set`` override list, with
its algorithms and seeds), run on tuning seeds (100 and up; a confirmation on 110-119), never
the evaluation seeds 0-9. Each configuration is exported into its folder under
``results/tuning/`` (``<study>/<config>/`` unless the configuration names another; the sweep's
own tables) with a ``commit`` column naming the git commit every run ran on (from its MLflow
tags), so a table says what code made it. The MLflow records go to the study's experiment
(its name, unless it names another) in the tracking store (default: the project's ``mlflow.db``).

    python -m sweeps.studies list
    python -m sweeps.studies run r6_rla_optimiser            # every configuration of a study
    python -m sweeps.studies run r6_rla_optimiser --only lr_1e-3,base --seeds 110-119
    python -m sweeps.studies summary r6_rla_optimiser        # per configuration, paired by seed

Rerunning a study resumes it (finished runs are skipped).

Rounds 1-5 are here too, as their scripts ran them (overrides, algorithms, seeds, experiment,
export folder). They ran on older code: each records the commit it ran on (:attr:`Study.ran_on`;
rounds 4-5 from their scripts, rounds 1-3 inferred from the history, :attr:`Study.record`
says how), and their committed tables carry it in their ``commit`` column; their MLflow stores
are gone. Those tables are a record. ``run`` on an old study runs it on today's code at
today's defaults (the overrides are the scripts', relative to the defaults of their time;
:attr:`Study.defaults_then` names the readings that have changed since): a new measurement,
exported into the same folders with today's commit (replacing a round 1-3 table; beside the
``runs.csv``/``summary.csv`` of rounds 4-5). ``results/tuning/README.md`` has every round's
numbers.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from uavdc.provenance import project_root

__all__ = ["Config", "Study", "STUDIES", "run_study", "summarise_study", "history_commits", "main"]

TUNING = project_root() / "results" / "tuning"
TUNING_SEEDS = (100, 110)
"""seeds 100-109: tune; 110-119: confirm a choice once; 0-9 are for the reported figures"""
HISTORY = "fig_training_history.csv"


@dataclass(frozen=True)
class Config:
    """One configuration of a study; a field left None takes the study's value
    (:meth:`Study.config` fills them in)."""
    overrides: tuple[str, ...] = ()
    """``--set FIELD=VALUE`` overrides, after the study's own (:attr:`Study.overrides`)"""
    algorithms: tuple[str, ...] | None = None
    seeds: tuple[int, int] | None = None
    """first seed, one past the last"""
    folder: str | None = None
    """export folder relative to ``results/tuning/`` (None: ``<study>/<config>``)"""
    ran_on: str | None = None
    """the commit an old round's runs of this configuration ran on, where not the study's"""


@dataclass(frozen=True)
class Study:
    name: str
    """folder under ``results/tuning/`` (its summaries; the configurations' folders by default)
    and, unless :attr:`experiment` says otherwise, the MLflow experiment"""
    question: str
    """what the study decides"""
    configs: Mapping[str, tuple[str, ...] | Config]
    """configuration name -> its ``--set FIELD=VALUE`` overrides (empty: today's defaults), or a
    :class:`Config` where it has its own algorithms, seeds, folder or commit"""
    algorithms: tuple[str, ...] = ("rla", "greedy")
    figure: str = "fig_training"
    preset: str = "paper"
    seeds: tuple[int, int] = TUNING_SEEDS
    """first seed, one past the last"""
    extra: dict[str, str] = field(default_factory=dict)
    """notes per configuration (labelled variants of ours, ...)"""
    overrides: tuple[str, ...] = ()
    """overrides every configuration starts from"""
    experiment: str | None = None
    """MLflow experiment (None: :attr:`name`)"""
    ran_on: str | None = None
    """an old round: the commit its runs ran on (40 hex), the record its committed tables'
    ``commit`` column holds; None for a study whose tables take it from their runs' MLflow tags.
    A rerun runs on today's code whatever this says."""
    record: str = ""
    """where :attr:`ran_on` comes from"""
    defaults_then: tuple[str, ...] = ()
    """an old round: the readings of its commit's defaults that have changed since, as
    overrides (not applied by a rerun, which takes today's; add them to a configuration to
    measure the round's configuration on today's code)"""

    def __post_init__(self) -> None:
        configs = {name: c if isinstance(c, Config) else Config(tuple(c)) for name, c in self.configs.items()}
        object.__setattr__(self, "configs", configs)
        for commit in [self.ran_on, *(c.ran_on for c in configs.values())]:
            if commit is not None and not re.fullmatch(r"[0-9a-f]{40}", commit):
                raise ValueError(f"study {self.name!r}: ran_on={commit!r}: give the full 40-hex commit")

    @property
    def mlflow_experiment(self) -> str:
        return self.experiment or self.name

    def config(self, name: str) -> Config:
        """Configuration ``name`` with every field filled in: the study's overrides before its
        own, the study's algorithms, seeds and commit where it names none, its folder."""
        c = self.configs[name]
        return replace(c, overrides=(*self.overrides, *c.overrides),
                       algorithms=c.algorithms or self.algorithms, seeds=c.seeds or self.seeds,
                       folder=c.folder or f"{self.name}/{name}", ran_on=c.ran_on or self.ran_on)

    def folder(self, name: str, seeds: tuple[int, int] | None = None) -> str:
        """Export folder of configuration ``name`` relative to ``results/tuning/``: its own, or
        ``<folder>_sFIRST-LAST`` on seeds other than its own."""
        c = self.config(name)
        first, stop = seeds or c.seeds
        return c.folder if (first, stop) == c.seeds else f"{c.folder}_s{first}-{stop - 1}"


OLD_START = ("agent.random_warmup=false", "agent.learning_starts=30")
"""the learners' original start (rounds 1-2): no random warm-up, learning after one 30-step episode"""
WARMUP = ("agent.random_warmup=true", "agent.learning_starts=300")
THEN = ("slot_timing=move_then_transmit", "agent.observation=summary", "agent.hidden=[256,256]",
        "agent.batch_size=64")
"""the readings and network of the defaults until round 5 (8b01968)"""
TTM_COMPACT = ("slot_timing=transmit_then_move", "agent.observation=compact")
H64, H256 = ("agent.hidden=[64,64]", "agent.batch_size=32"), ("agent.hidden=[256,256]", "agent.batch_size=64")
R4 = "run_study4.sh (removed; results/tuning/README.md, round 4)"


def _netsize() -> dict[str, Config]:
    configs = {f"h{h}b{b}": Config((f"agent.hidden=[{h},{h}]", f"agent.batch_size={b}"))
               for h, b in ((256, 64), (128, 64), (64, 64), (128, 32), (64, 32), (256, 32))}
    configs["h256b64te2"] = Config(("agent.train_every=2",), ran_on="18324e0c514f7e0dc4a9262a3c64775bc1890ed9")
    for h, b in ((256, 64), (128, 32), (64, 32)):
        configs[f"more_h{h}b{b}"] = Config((f"agent.hidden=[{h},{h}]", f"agent.batch_size={b}"),
                                           algorithms=("rla",), seeds=(103, 106))
    return configs


STUDIES: dict[str, Study] = {s.name: s for s in (
    # -- rounds 1-3: tables at the top of results/tuning/, one folder per configuration ------
    Study("r1_omega",
          "round 1: the paper's algorithms and the references at the original start (no random "
          "warm-up, learning after one 30-step episode), then the coverage weight omega = 4, 16",
          {"omega1": Config(OLD_START, algorithms=("rla", "alo", "ddqn_alo", "fbs", "random", "greedy"),
                            folder="omega1"),
           "omega4": Config((*OLD_START, "coverage_bonus=4"), folder="omega4"),
           "omega16": Config((*OLD_START, "coverage_bonus=16"), folder="omega16")},
          algorithms=("rla", "alo"), seeds=(100, 102), experiment="uavdc-tuning",
          ran_on="8ec7c758214707072e837c00808bf019153dc1c8",
          record="inferred (its script named none): its tables were committed in e28adfc onto "
                 "8ec7c75; it ran on an uncommitted earlier state of that work (it has "
                 "--first-seed, not yet the random_warmup field); round 2's RLA seeds 100-101 at the "
                 "original start repeat its rows to every digit. Its runs passed no "
                 "random_warmup/learning_starts, the original start being the default then (their "
                 "preset labels: paper; paper-8e4309b5 = coverage_bonus=4 alone)",
          defaults_then=THEN),
    Study("r2_warmup_scale",
          "round 2: how RLA starts (a uniform random warm-up of 300 steps) and the reward scale (x 0.01)",
          {"base": Config(OLD_START, folder="base"), "warmup": Config(WARMUP, folder="warmup"),
           "scale": Config((*OLD_START, "agent.reward_scale=0.01"), folder="scale"),
           "warmup_scale": Config((*WARMUP, "agent.reward_scale=0.01"), folder="warmup_scale")},
          algorithms=("rla",), seeds=(100, 104), experiment="uavdc-tuning",
          ran_on="8ec7c758214707072e837c00808bf019153dc1c8",
          record="inferred (its script named none): its tables were committed in e28adfc onto "
                 "8ec7c75, the first commit with the random_warmup and reward_scale fields, and "
                 "the original start was still the default (base's runs: label paper, no "
                 "overrides; e28adfc made the warm-up the default). The export took every run of "
                 "the label in the experiment: base/ also holds round 1's rows",
          defaults_then=THEN),
    Study("r3_alo_reward_scale",
          "round 3: does Huber saturation keep ALO's beam branches at chance? ALO at the defaults "
          "(the warm-up) against the learner's reward x 0.01",
          {"alo_default": Config((), folder="alo_default"),
           "alo_scale": Config(("agent.reward_scale=0.01",), folder="alo_scale")},
          algorithms=("alo",), seeds=(100, 102), experiment="uavdc-tuning",
          ran_on="d500bbbc0ef6936dd85ef20522aab34ae2c39c92",
          record="inferred (its script named none): its tables were committed in 9ac11cc onto "
                 "d500bbb; it ran after e28adfc made the warm-up the default, and uavdc/ and "
                 "sweeps/ are the same from e28adfc to d500bbb but for a docstring. Its tables "
                 "also hold rounds 1-2's runs of the same labels (their own commit)",
          defaults_then=THEN),
    # -- round 4: one MLflow experiment per study; runs.csv + summary.csv per study ------------
    Study("netsize", "round 4: network width x batch size for RLA and ALO, and one update every 2 steps",
          _netsize(), algorithms=("rla", "alo"), seeds=(100, 103), experiment="uavdc-tuning-netsize",
          ran_on="39454cc42f99e6e58caae5595baeb999052e3df1",
          record=f"{R4}; h256b64te2: rerun on 18324e0, which made train_every work",
          defaults_then=THEN),
    Study("readings", "round 4: the slot timing x the observation, RLA, ALO and the references",
          {"ttm_summary": Config(("slot_timing=transmit_then_move",),
                                 algorithms=("rla", "alo", "random", "greedy", "greedy_codebook")),
           "ttm_compact": Config(TTM_COMPACT, algorithms=("rla", "alo", "greedy_codebook")),
           "mtt_compact": Config(("agent.observation=compact",), algorithms=("rla", "alo", "greedy_codebook")),
           "mtt_summary_refs": Config((), algorithms=("random", "greedy", "greedy_codebook")),
           "ttm_full": Config(("slot_timing=transmit_then_move", "agent.observation=full"))},
          algorithms=("rla", "alo"), seeds=(100, 103), experiment="uavdc-tuning-readings",
          ran_on="229afbcddabd355559c96ba01da1066a04b304ad", record=R4, defaults_then=THEN),
    Study("variants", "round 4: ALO variants of ours under the literal timing and the compact observation",
          {"plus": Config(algorithms=("alo_plus",)), "vdn": Config(algorithms=("alo_vdn",)),
           "shared": ("agent.beam_head=shared",)},
          algorithms=("alo",), overrides=TTM_COMPACT, seeds=(100, 103), experiment="uavdc-tuning-variants",
          ran_on="aa10631d84a84e2a8d76b0c1510e32a55ab0554c",
          record=f"{R4}; alo_plus as registered then (round 6 gave it the one-hot beam input "
                 "and the masked beam loss)",
          defaults_then=THEN[2:]),
    Study("omega", "round 4: the coverage weight omega of eq. (13), RLA and ALO",
          {f"omega{w}": (f"coverage_bonus={w}",) for w in (1, 4, 16, 64)},
          algorithms=("rla", "alo"), seeds=(100, 103), experiment="uavdc-tuning-omega",
          ran_on="f204aa4d1861928a4c1695a890919b61de1d4595", record=R4, defaults_then=THEN),
    # -- round 5 ------------------------------------------------------------------------------
    Study("final", "round 5: the candidate defaults (literal timing + compact) at 64 x 64 / batch 32 "
                   "against 256 x 256 / batch 64",
          {"h64b32_rla": Config(H64, algorithms=("rla",), seeds=(100, 106)),
           "h64b32_alo": H64,
           "h256b64_rla": Config(H256, algorithms=("rla",), seeds=(103, 106)),
           "h256b64_bench": Config(H256, algorithms=("ddqn_alo", "fbs"))},
          algorithms=("alo", "alo_plus", "ddqn_alo", "fbs"), overrides=TTM_COMPACT, seeds=(100, 103),
          experiment="uavdc-tuning-final",
          ran_on="e27083f61d81f69f9e0468863fe253625e3b1f22",
          record="run_study5.sh (removed; results/tuning/README.md, round 5)"),
    # -- round 6 on: tables with the commit of each run from its MLflow tags --------------------
    Study("r6_rla_optimiser",
          "RLA's optimiser within what the paper leaves open: learning rate, target update, "
          "warm-up, batch and replay size (RLA below the greedy flyer on its own objective)",
          {"base": (),
           "lr_1e-3": ("agent.lr=1e-3",),
           "lr_2.5e-4": ("agent.lr=2.5e-4",),
           "tau_0.01": ("agent.target_tau=0.01",),
           "hard_target": ("agent.target_tau=1.0", "agent.target_update_interval=500"),
           "warmup_3000": ("agent.learning_starts=3000",),
           "batch_64": ("agent.batch_size=64",),
           "replay_20k": ("agent.buffer_capacity=20000",),
           # labelled variants of ours: the greedy flyer's episodes as the warm-up (DQfD-style)
           "greedy_warmup": ("agent.warmup_policy=greedy",),
           "greedy_warmup_3000": ("agent.warmup_policy=greedy", "agent.learning_starts=3000"),
           "batch_64_greedy_warmup": ("agent.batch_size=64", "agent.warmup_policy=greedy")},
          extra={"greedy_warmup": "ours: demonstrations instead of the uniform warm-up",
                 "greedy_warmup_3000": "ours: 100 episodes of demonstrations"}),
    Study("r6_alo_plus_beams",
          "ALO+ beam head towards the information limit: the one-hot of the observed strongest "
          "beam as a head input, the beam loss masked to transmitting GNs (ours)",
          {"base": (),
           "onehot": ("agent.beam_input=onehot",),
           "onehot_masked": ("agent.beam_input=onehot", "agent.beam_loss=transmitting"),
           # the beam head's exploration: today's alo_plus (its registry overrides, which a
           # --set cannot change) with the noise-scale floor at 0 instead of 0.5, spelled as
           # ALO with every alo_plus override (bit for bit alo_plus at floor 0.5)
           "sigma_floor_0": Config(("agent.beam_head=shared", "agent.beam_credit=per_gn",
                                    "agent.beam_input=onehot", "agent.beam_loss=transmitting",
                                    "agent.noisy_sigma_floor=0"),
                                   algorithms=("alo", "greedy_codebook"))},
          algorithms=("alo_plus", "greedy_codebook"),
          extra={"sigma_floor_0": "ours: alo_plus without the noise-scale floor"}),
    Study("r7_rla_exploration",
          "RLA's exploration and replay within what the paper leaves open: the noisy layers' "
          "initial scale, uniform instead of prioritised replay, half, twice and four times the "
          "updates per step, "
          "and "
          "the VDN joint-Q decomposition (RLA below the greedy flyer on its own objective, after "
          "r6_rla_optimiser)",
          {"base": (),
           "sigma0_0.25": ("agent.noisy_sigma0=0.25",),
           "sigma0_0.1": ("agent.noisy_sigma0=0.1",),
           "per_uniform": ("agent.per_alpha=0",),
           "vdn": ("agent.q_decomposition=vdn",),
           # updates per environment step: half, and twice (a replay ratio of 2, ours)
           "train_every_2": ("agent.train_every=2",),
           "updates_2": ("agent.updates_per_step=2",),
           "updates_4": ("agent.updates_per_step=4",)},
          extra={"vdn": "ours: a variant (docs/agents.md)",
                 "updates_2": "ours: two updates per step (a replay ratio of 2)",
                 "updates_4": "ours: four updates per step (a replay ratio of 4)"}),
    Study("r8_model_selection",
          "Model selection on held-out episodes (ours): evaluate the network that scored best on "
          "5 validation episodes of its own fading stream, every 25 training episodes, instead of "
          "the last one (training unchanged, so each pair with and without it shares its "
          "training); for RLA, with one and two updates per step, and for ALO+",
          {"base": (),
           "val_25": ("agent.validation_every=25",),
           "updates_2": ("agent.updates_per_step=2",),
           "updates_2_val_25": ("agent.updates_per_step=2", "agent.validation_every=25"),
           "alo_plus": Config((), algorithms=("alo_plus", "greedy_codebook")),
           "alo_plus_val_25": Config(("agent.validation_every=25",), algorithms=("alo_plus", "greedy_codebook"))},
          extra={"val_25": "ours: model selection on validation episodes",
                 "updates_2": "ours: two updates per step (a replay ratio of 2)",
                 "updates_2_val_25": "ours: two updates per step and model selection",
                 "alo_plus_val_25": "ours: alo_plus with model selection"}),
    Study("r9_rla_demonstrations",
          "DQfD's large-margin loss on the greedy flyer's warm-up transitions (ours, Hester et al. "
          "2018): does imitating the heuristic first lift RLA to it, and TD learning above it? "
          "Margins 0.8 (DQfD's) and 8 (RLA's Q values are ~40x DQfD's clipped-reward scale), "
          "10 and 50 episodes of demonstrations",
          {"greedy_warmup": ("agent.warmup_policy=greedy",),
           "demo": ("agent.warmup_policy=greedy", "agent.demo_loss_weight=1"),
           "demo_m8": ("agent.warmup_policy=greedy", "agent.demo_loss_weight=1", "agent.demo_margin=8"),
           "demo_m8_50ep": ("agent.warmup_policy=greedy", "agent.demo_loss_weight=1", "agent.demo_margin=8",
                            "agent.learning_starts=1500")},
          extra={"greedy_warmup": "ours: demonstrations in the replay, no margin loss (round 6)",
                 "demo": "ours: DQfD margin loss, margin 0.8",
                 "demo_m8": "ours: DQfD margin loss, margin 8",
                 "demo_m8_50ep": "ours: DQfD margin loss, margin 8, 50 demonstration episodes"}),
    Study("r10_alo_plus_demonstrations",
          "ALO+ from the greedy_codebook reference's demonstrations (ours): in the replay, with "
          "DQfD's margin loss, and with model selection on validation episodes",
          {"gc_warmup": ("agent.warmup_policy=greedy_codebook",),
           "gc_demo_m8": ("agent.warmup_policy=greedy_codebook", "agent.demo_loss_weight=1", "agent.demo_margin=8"),
           "gc_demo_m8_val_25": ("agent.warmup_policy=greedy_codebook", "agent.demo_loss_weight=1",
                                 "agent.demo_margin=8", "agent.validation_every=25"),
           # RLA's best of round 8 (two updates per step, model selection), for ALO+
           "updates_2_val_25": ("agent.updates_per_step=2", "agent.validation_every=25"),
           "gc_warmup_updates_2_val_25": ("agent.warmup_policy=greedy_codebook", "agent.updates_per_step=2",
                                          "agent.validation_every=25")},
          algorithms=("alo_plus", "greedy_codebook"),
          extra={"gc_warmup": "ours: greedy_codebook demonstrations in the replay",
                 "gc_demo_m8": "ours: and DQfD's margin loss, margin 8",
                 "gc_demo_m8_val_25": "ours: and model selection on validation episodes",
                 "updates_2_val_25": "ours: two updates per step and model selection",
                 "gc_warmup_updates_2_val_25": "ours: demonstrations, two updates per step, model selection"}),
    Study("r11_rla_plus_objective",
          "RLA+ (two updates per step, model selection) towards the greedy flyer's discounted "
          "return: a less noisy selection (10 validation episodes, rounds every 10 episodes), "
          "the greedy flyer's warm-up, and four updates per step",
          {"u2_v25_ve10": ("agent.updates_per_step=2", "agent.validation_every=25", "agent.validation_episodes=10"),
           "u2_v10_ve10": ("agent.updates_per_step=2", "agent.validation_every=10", "agent.validation_episodes=10"),
           "u2_v25_greedy": ("agent.updates_per_step=2", "agent.validation_every=25", "agent.warmup_policy=greedy"),
           "u4_v25": ("agent.updates_per_step=4", "agent.validation_every=25"),
           # the two best of the four together, added after them
           "u4_v10_ve10": ("agent.updates_per_step=4", "agent.validation_every=10", "agent.validation_episodes=10")},
          extra={"u2_v25_ve10": "ours: RLA+ selecting on 10 validation episodes",
                 "u2_v10_ve10": "ours: RLA+ selecting every 10 episodes on 10 validation episodes",
                 "u2_v25_greedy": "ours: RLA+ with the greedy flyer's warm-up",
                 "u4_v25": "ours: RLA+ with four updates per step",
                 "u4_v10_ve10": "ours: four updates per step, selecting every 10 episodes on 10 validation episodes"}),
    Study("r12_rla_plus_updates",
          "RLA+ (round 11: four updates per step, selecting every 10 episodes on 10 validation "
          "episodes) with eight updates per step, towards the greedy flyer's discounted return "
          "on 8 of 10 seeds; its rule, fixed before the run: above greedy's return on >= 8 tuning "
          "seeds and a mean above u4_v10_ve10's 406.3, then read once on 110-119",
          {"u8_v10_ve10": ("agent.updates_per_step=8", "agent.validation_every=10", "agent.validation_episodes=10")},
          extra={"u8_v10_ve10": "ours: RLA+ with eight updates per step"}),
)}


def _seed_range(text: str) -> tuple[int, int]:
    lo, _, hi = text.partition("-")
    try:
        first, last = int(lo), int(hi or lo)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: expected FIRST-LAST, e.g. 110-119") from None
    if first < 0 or last < first:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: need 0 <= FIRST <= LAST")
    if first < 100:
        raise argparse.ArgumentTypeError(f"--seeds={text!r}: studies tune on seeds >= 100; "
                                         "seeds 0-9 are kept for the reported figures")
    return first, last + 1


def history_commits(history: pd.DataFrame, runs: pd.DataFrame) -> pd.Series:
    """The commit of each row of a ``fig_training_history.csv`` table, from the runs table
    (``fig_training.csv``, with its ``commit`` column) exported with it. The export writes both
    from one list of runs in one order, so the k-th block of episodes of an (algorithm, seed) is
    the k-th run of that pair (a heuristic's run has no block). Raises ``ValueError`` where the
    two do not match and the pair's runs do not share one commit."""
    pair = list(zip(history["algorithm"], history["seed"].astype(int), strict=True))
    starts = [i for i in range(len(pair)) if i == 0 or pair[i] != pair[i - 1]
              or history["episode"].iloc[i] <= history["episode"].iloc[i - 1]]
    of_pair: dict[tuple[str, int], list[str]] = {}
    for algorithm, seed, commit in zip(runs["algorithm"], runs["seed"].astype(int), runs["commit"], strict=True):
        of_pair.setdefault((algorithm, seed), []).append(commit)
    seen: Counter = Counter()
    commits: list[str] = []
    for start, stop in zip(starts, [*starts[1:], len(pair)], strict=True):
        key, k = pair[start], seen[pair[start]]
        seen[key] += 1
        candidates = of_pair.get(key, [])
        if len(set(candidates)) == 1:
            commits += candidates[:1] * (stop - start)
        elif k < len(candidates):
            commits += [candidates[k]] * (stop - start)
        else:
            raise ValueError(f"history block {k + 1} of {key} has no run in the runs table")
    for key, k in seen.items():
        if len(set(of_pair[key])) > 1 and k != len(of_pair[key]):
            raise ValueError(f"{key}: {k} history blocks for {len(of_pair[key])} runs of different commits")
    return pd.Series(commits, index=history.index, name="commit")


def _keep_seeds(tables: Iterable[Path], seeds: tuple[int, int]) -> None:
    """Keep only the rows of seeds ``first <= seed < stop`` in the exported ``tables``: the
    sweep's export takes every run of the configuration in the experiment, so a confirmation
    run (seeds 110-119) would otherwise also carry the tuning seeds' runs into its folder."""
    first, stop = seeds
    for table in map(Path, tables):
        frame = pd.read_csv(table)
        if "seed" in frame:
            kept = frame[(frame["seed"] >= first) & (frame["seed"] < stop)]
            kept.to_csv(table, index=False)
            if len(kept) < len(frame):       # the sweep's export line counted every seed
                print(f"  {table}: kept the {len(kept)} rows of seeds {first}-{stop - 1}")


def _with_commits(tables: Iterable[Path], tracking_uri: str | None) -> None:
    """Add the ``commit`` column (each run's ``mlflow.source.git.commit`` tag) to the exported
    ``tables``: the runs tables by ``run_id``, a training history from the runs table beside it
    (:func:`history_commits`)."""
    from mlflow import MlflowClient

    from .tracking import default_tracking_uri

    tables = [Path(t) for t in tables]
    client = MlflowClient(tracking_uri or default_tracking_uri())
    for table in (t for t in tables if t.name != HISTORY):
        frame = pd.read_csv(table)
        if "run_id" not in frame or frame.empty:
            continue
        commits = {rid: client.get_run(rid).data.tags.get("mlflow.source.git.commit", "unknown")
                   for rid in frame["run_id"].dropna().unique()}
        frame["commit"] = frame["run_id"].map(commits)
        frame.to_csv(table, index=False)
    for table in (t for t in tables if t.name == HISTORY):
        runs_table = table.with_name("fig_training.csv")
        history = pd.read_csv(table)
        runs = pd.read_csv(runs_table) if runs_table.exists() else pd.DataFrame()
        if history.empty or "commit" not in runs:
            continue
        history["commit"] = history_commits(history, runs)
        history.to_csv(table, index=False)


def run_study(study: Study, *, only: Sequence[str] | None = None, seeds: tuple[int, int] | None = None,
              workers: int = 2, tracking_uri: str | None = None, progress: bool = True,
              root: Path = TUNING) -> int:
    """Run (or resume) the configurations of ``study`` (on today's code, whatever
    :attr:`Study.ran_on` records) into their folders under ``root``, each on its own seeds or on
    ``seeds``; returns the number of failed runs."""
    from uavdc.overrides import parse_overrides

    from .run import sweep

    names = list(only or study.configs)
    unknown = [n for n in names if n not in study.configs]
    if unknown:
        raise ValueError(f"--only: unknown configuration(s) {unknown} of study {study.name!r}; "
                         f"valid: {list(study.configs)}")
    failed = 0
    for name in names:
        config = study.config(name)
        first, stop = seeds or config.seeds
        report = sweep([study.figure], preset=study.preset, seeds=stop - first, first_seed=first,
                       algorithms=list(config.algorithms), overrides=parse_overrides(list(config.overrides)),
                       workers=workers, tracking_uri=tracking_uri, experiment=study.mlflow_experiment,
                       results_dir=root / study.folder(name, (first, stop)), progress=progress)
        failed += len(report.failed)
        _keep_seeds(report.exported, (first, stop))
        _with_commits(report.exported, tracking_uri)
    return failed


def reference_for(learner: str) -> str:
    """The heuristic a study holds ``learner`` against: the closest of the report's
    (:func:`reports.objective.heuristics_for`): greedy_codebook for a codebook learner, else
    greedy (same layouts and fading at the same seed)."""
    from reports.objective import heuristics_for

    return heuristics_for(learner)[-1]


def summarise_study(study: Study, seeds: tuple[int, int] | None = None, root: Path = TUNING) -> pd.DataFrame:
    """One row per configuration and learner of ``study`` (its exported ``fig_training.csv``):
    mean SDC [Gbit] and discounted return (the learner's own objective, gamma as trained; where
    the table has it) over the seeds, and against the heuristic of :func:`reference_for` on the
    same seeds the wins and the mean paired difference with its 95% BCa interval, the mean
    per-seed SDC ratio, and for the codebook learners the best-beam hit rate; written to
    ``results/tuning/<study>/summary[_sFIRST-LAST].csv``. ``seeds``: every configuration on
    these (default: each on its own)."""
    from reports.objective import paired_comparison
    from uavdc.algorithms import get_algorithm

    suffix = "" if seeds is None or seeds == study.seeds else f"_s{seeds[0]}-{seeds[1] - 1}"
    rows = []
    for name in study.configs:
        first, stop = seeds or study.config(name).seeds
        table = root / study.folder(name, seeds) / f"{study.figure}.csv"
        if not table.exists():
            continue
        runs = pd.read_csv(table)
        runs = runs[(runs["seed"] >= first) & (runs["seed"] < stop)]
        present = set(runs["algorithm"])
        metrics = [m for m in ("sdc", "discounted_return") if m in runs]
        for learner in sorted(a for a in present if get_algorithm(a).learner is not None):
            reference = reference_for(learner)
            if reference not in present:
                continue
            wide = runs[runs["algorithm"].isin([learner, reference])].pivot_table(
                index="seed", columns="algorithm", values=metrics).dropna()
            commits = runs.loc[runs["algorithm"] == learner, "commit"] if "commit" in runs else pd.Series([], dtype=str)
            row = {"config": name, "learner": learner, "reference": reference, "seeds": len(wide),
                   "commit": ";".join(dict.fromkeys(str(c)[:10] for c in commits))}
            for metric, scale in (("sdc", 1e-9), ("discounted_return", 1.0)):
                if metric not in metrics:
                    continue
                a, b = wide[metric][learner].to_numpy() * scale, wide[metric][reference].to_numpy() * scale
                paired = paired_comparison(a, b)                       # BCa, seeds resampled together
                row.update({f"{metric}": a.mean(), f"{metric}_reference": b.mean(),
                            f"{metric}_wins": paired["wins"], f"{metric}_diff": paired["estimate"],
                            f"{metric}_low": paired["ci_low"], f"{metric}_high": paired["ci_high"]})
            row["sdc_ratio"] = float(np.mean(wide["sdc"][learner] / wide["sdc"][reference]))   # paired, per seed
            if "beam_hit_best" in runs:
                row["beam_hit_best"] = runs.loc[runs["algorithm"] == learner, "beam_hit_best"].mean()
            rows.append(row)
    out = pd.DataFrame(rows)
    if not out.empty:
        (root / study.name).mkdir(parents=True, exist_ok=True)
        out.round(4).to_csv(root / study.name / f"summary{suffix}.csv", index=False)
    return out


def describe(study: Study) -> str:
    """What ``list`` prints for ``study``."""
    lines = [f"{study.name}: {study.question}",
             f"  {study.figure} x {', '.join(study.algorithms)}, seeds {study.seeds[0]}-{study.seeds[1] - 1}, "
             f"preset {study.preset}, MLflow experiment {study.mlflow_experiment}"]
    if study.ran_on:
        lines += [f"  ran on {study.ran_on[:7]}: its committed tables are that record (their commit "
                  "column); a rerun runs on today's code and is exported with today's commit",
                  f"  record: {study.record}"]
    if study.defaults_then:
        lines.append(f"  defaults then, today's differ (a rerun takes today's): {' '.join(study.defaults_then)}")
    if study.overrides:
        lines.append(f"  every configuration: {' '.join(study.overrides)}")
    for name, own in study.configs.items():
        config = study.config(name)
        notes = [f"{a} {b}" for a, b, default in (
            ("algorithms", ", ".join(config.algorithms), config.algorithms == study.algorithms),
            ("seeds", f"{config.seeds[0]}-{config.seeds[1] - 1}", config.seeds == study.seeds),
            ("folder", f"results/tuning/{config.folder}", config.folder == f"{study.name}/{name}"),
            ("ran on", (config.ran_on or "")[:7], config.ran_on == study.ran_on)) if not default]
        if name in study.extra:
            notes.append(study.extra[name])
        lines.append(f"    {name}: {' '.join(own.overrides) or '(no overrides)'}"
                     + (f"  [{'; '.join(notes)}]" if notes else ""))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sweeps.studies", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the studies and their configurations")
    run = sub.add_parser("run", help="run or resume studies")
    run.add_argument("studies", nargs="+", choices=sorted(STUDIES))
    run.add_argument("--only", default=None, help="comma list of configurations (default: all)")
    run.add_argument("--seeds", type=_seed_range, default=None, metavar="FIRST-LAST",
                     help="default: each configuration's own (100-109 from round 6 on); "
                          "the confirmation set is 110-119")
    run.add_argument("--workers", type=int, default=2)
    run.add_argument("--tracking-uri", default=None)
    run.add_argument("--no-progress", action="store_true")
    summary = sub.add_parser("summary", help="per configuration: means and paired differences against the heuristic")
    summary.add_argument("studies", nargs="+", choices=sorted(STUDIES))
    summary.add_argument("--seeds", type=_seed_range, default=None, metavar="FIRST-LAST")
    args = parser.parse_args(argv)
    if args.command == "summary":
        with pd.option_context("display.width", 200, "display.max_columns", 30):
            for name in args.studies:
                table = summarise_study(STUDIES[name], args.seeds)
                print(f"{name} (SDC in Gbit; differences learner - reference, 95% BCa, paired by seed)")
                print(table.to_string(index=False, float_format=lambda x: f"{x:.1f}") if not table.empty
                      else "  no exported tables yet")
        return 0
    if args.command == "list":
        print("\n\n".join(describe(study) for study in STUDIES.values()))
        return 0
    failed = 0
    try:
        for name in args.studies:
            failed += run_study(STUDIES[name], only=args.only.split(",") if args.only else None,
                                seeds=args.seeds, workers=args.workers, tracking_uri=args.tracking_uri,
                                progress=not args.no_progress)
    except ValueError as exc:
        parser.error(str(exc))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

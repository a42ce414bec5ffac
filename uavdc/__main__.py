"""Command line: ``python -m uavdc {train,evaluate} ...``.

    python -m uavdc train --algorithm rla --preset smoke --seed 0 --out run.json
    python -m uavdc evaluate --policy greedy --seed 0
    python -m uavdc train --algorithm rla --set num_antennas=8 --set agent.observation=full

``--set FIELD=VALUE`` changes a scenario field, ``--set agent.FIELD=VALUE`` an agent field
(:mod:`uavdc.overrides`, the syntax ``python -m sweeps.run`` uses too).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from .algorithms import ALGORITHMS
from .config import PRESETS, get_preset
from .env import BEAMFORMERS
from .overrides import apply_overrides, parse_overrides


def _configs(args):
    """The preset's scenario and agent with ``--set`` and the budget flags applied, validated
    (and the seed checked)."""
    if args.seed < 0:
        raise ValueError(f"seed={args.seed}: must be >= 0")
    overrides = parse_overrides(args.set)
    if getattr(args, "episodes", None) is not None:
        overrides["agent.episodes"] = args.episodes
    if getattr(args, "eval_episodes", None) is not None:  # train only
        overrides["agent.eval_episodes"] = args.eval_episodes
    preset = get_preset(args.preset)
    return apply_overrides(preset.scenario, preset.agent, overrides)


def check_output_path(path: str | None, option: str) -> Path | None:
    """Refuse, before any work, a path the run could not write at its end: an existing folder,
    a missing or non-folder parent (parents are not created: a typo fails at once), or a folder
    or file without write permission. Raises ``ValueError`` naming ``option``, the path and why."""
    if path is None:
        return None
    out = Path(path)
    parent = out.parent
    why = None
    if out.is_dir():
        why = "is a directory; give a file name"
    elif not parent.exists():
        why = f"folder {str(parent)!r} does not exist (create it first)"
    elif not parent.is_dir():
        why = f"{str(parent)!r} is not a folder"
    else:
        try:  # a real probe (permission bits say nothing to root or on a read-only mount)
            if out.exists():
                with open(out, "ab"):  # append mode, nothing written: the file is unchanged
                    pass
            else:
                with tempfile.TemporaryFile(dir=parent):
                    pass
        except OSError as exc:
            why = f"not writable ({exc.strerror or type(exc).__name__})"
    if why:
        raise ValueError(f"{option} {path}: {why}")
    return out


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def cmd_train(args) -> int:
    from tqdm import tqdm

    from .algorithms import get_algorithm
    from .training import train

    scenario, agent = _configs(args)
    out = check_output_path(args.out, "--out")
    checkpoint = check_output_path(args.checkpoint, "--checkpoint")

    # per-episode bar with ETA on stderr, display only (references do not train: no bar)
    bar = tqdm(total=agent.episodes, unit="episode", desc=f"{args.algorithm} seed {args.seed}",
               file=sys.stderr, dynamic_ncols=True, mininterval=0.5 if sys.stderr.isatty() else 30.0,
               disable=not args.progress or get_algorithm(args.algorithm).learner is None)

    def progress(episode: int, row: dict) -> None:
        bar.update(1)
        bar.set_postfix(sdc=f"{row['sdc'] / 1e9:.3f} Gbit", refresh=False)
        if args.verbose and (episode % max(1, agent.episodes // 10) == 0 or episode == agent.episodes):
            bar.write(f"episode {episode:4d}/{agent.episodes}  reward {_fmt(row['reward'])}  "
                      f"SDC {row['sdc'] / 1e9:.3f} Gbit  loss {_fmt(row['loss']) if row['loss'] is not None else '-'}",
                      file=sys.stderr)

    with bar:
        result = train(args.algorithm, scenario, agent, args.seed, beamformer=args.beamformer,
                       progress=progress)
    record = result.to_dict()
    record["preset"] = args.preset
    ev = record["eval"]
    print(f"{args.algorithm} seed {args.seed} ({args.preset}): {agent.episodes} episodes in "
          f"{record['timing']['train_seconds']:.1f} s; greedy eval over {ev['episodes']} episodes: "
          f"SDC {ev['sdc'] / 1e9:.3f} Gbit, EE {ev['energy_efficiency'] / 1e9:.3f} Gbit/J, Jain {ev['jain']:.3f}")
    if out is not None:
        out.write_text(json.dumps(record, indent=1))
        print(f"wrote {out}")
    if checkpoint is not None:
        result.save_checkpoint(checkpoint)
        print(f"wrote {checkpoint}")
    return 0


def cmd_evaluate(args) -> int:
    from .env import DataCollectionEnv
    from .evaluation import evaluate, summarise
    from .policies import make_policy

    scenario, agent = _configs(args)
    if args.eval_count < 1:
        raise ValueError(f"--episodes={args.eval_count}: must be >= 1")
    out = check_output_path(args.out, "--out")
    env = DataCollectionEnv(scenario, args.beamformer or "mmse", agent.observation, layout_seed=args.seed)
    policy = make_policy(args.policy, env, seed=args.seed)
    results = evaluate(policy, env, args.eval_count, seed=args.seed)
    for i, r in enumerate(results):
        print(f"episode {i}: SDC {r.sdc / 1e9:.3f} Gbit  EE {r.energy_efficiency / 1e9:.3f} Gbit/J  "
              f"Jain {r.jain:.3f}  served {int(np.sum(r.per_gn > 0))}/{scenario.num_gns}  "
              f"border hits {r.out_of_area}")
    s = summarise(results)
    print(f"mean over {len(results)} episodes: SDC {s['sdc'] / 1e9:.3f} Gbit  "
          f"EE {s['energy_efficiency'] / 1e9:.3f} Gbit/J  Jain {s['jain']:.3f}")
    print("trajectory (episode 0): " + " ".join(f"({x:.0f},{y:.0f})" for x, y in results[0].trajectory))
    if out is not None:
        s["gn_positions"] = env.gn_positions.tolist()
        out.write_text(json.dumps({"policy": args.policy, "seed": args.seed, "eval": s,
                                              "scenario": scenario.to_dict()}, indent=1))
        print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m uavdc", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p):
        p.add_argument("--preset", default="smoke", choices=sorted(PRESETS), help="named preset (default smoke)")
        p.add_argument("--seed", type=int, default=0, help="run seed: GN layout, fading, network init")
        p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                       help="override a Scenario field (--set num_gns=10) or, with the agent. "
                            "prefix, an AgentConfig field (--set agent.lr=1e-3); values are JSON "
                            "or a bare string (repeatable)")
        p.add_argument("--beamformer", choices=BEAMFORMERS, default=None,
                       help="override the beamformer (e.g. sca for RLA's inner loop)")
        p.add_argument("--out", default=None, help="write the run record as JSON here (its folder "
                       "must exist; checked before any work)")

    t = sub.add_parser("train", help="train one algorithm and evaluate its greedy policy")
    common(t)
    t.add_argument("--algorithm", required=True, help=f"one of {sorted(ALGORITHMS)}")
    t.add_argument("--episodes", type=int, default=None, help="training episodes (default: preset's)")
    t.add_argument("--eval-episodes", type=int, default=None, help="greedy evaluation episodes")
    t.add_argument("--checkpoint", default=None, help="save the trained agent here (.pt)")
    t.add_argument("-v", "--verbose", action="store_true", help="print training progress")
    t.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True,
                   help="a per-episode progress bar with ETA on stderr (default: on)")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("evaluate", help="evaluate a heuristic policy (random, greedy)")
    common(e)
    e.add_argument("--policy", default="greedy", help="random or greedy")
    e.add_argument("--episodes", dest="eval_count", type=int, default=3, help="evaluation episodes")
    e.set_defaults(func=cmd_evaluate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:  # bad input: a clear message, no traceback
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except FloatingPointError as exc:
        print(f"error: training diverged: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())

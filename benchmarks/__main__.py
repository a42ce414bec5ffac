"""``python -m benchmarks``: the benchmark suite, each figure with a baseline from the same run.

    python -m benchmarks --quick --out bench.json     # a few minutes
    python -m benchmarks                              # the full budget (tens of minutes)
    python -m benchmarks --quick --only env,train     # some groups

Groups: beamforming (SCA vs MMSE), env (environment steps/s), train (RLA training steps/s of a
stack of one seed, the one-seed baseline), workers (1 vs 2 worker sweep), runs (seconds per
paper run, paper-preset hours, peak RSS), stacked (the seed-stacked trainer at S = 1, 5, 10).
The benchmarks the suite does not run have a module each: ``benchmarks/__init__.py``.
One torch thread and one BLAS thread throughout, like a sweep worker. Timings are never
asserted: the machine may be shared, read the ratios.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from . import suite
from ._common import BUDGETS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="the quick budget (a few minutes)")
    parser.add_argument("--budget", choices=BUDGETS, default=None,
                        help="tiny (seconds, numbers meaningless: for tests), quick, full (default)")
    parser.add_argument("--only", default=",".join(suite.GROUPS),
                        help=f"comma list of groups (default: all of {','.join(suite.GROUPS)})")
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON")
    args = parser.parse_args(argv)
    budget = args.budget or ("quick" if args.quick else "full")
    groups = [g.strip() for g in args.only.split(",") if g.strip()]
    try:
        record = suite.run(groups, budget)
    except ValueError as exc:
        parser.error(str(exc))
    record["command"] = "python -m benchmarks " + " ".join(argv if argv is not None else sys.argv[1:])
    print(suite.table(record))
    if args.out:
        args.out.write_text(json.dumps(record, indent=2, default=float))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Time one ``sca`` call against one ``mmse`` call on the same input (M = 30 antennas, 3 GNs)
and report the rate gap.

    python -m benchmarks.sca_timing            # subspace SDP (default sca) and mmse
    python -m benchmarks.sca_timing --full     # also the literal 30 x 30 SDP (~30 s)
    python -m benchmarks.sca_timing --sdr      # also the paper-literal expansion point

Channels: 1e-6 * CN(0, I), sigma^2 = 1.6e-12 W, powers set for single-user SNRs given by
``--snr`` (dB) (:func:`benchmarks.bench_beamforming.draw_inputs`, the inputs of the suite's
``sca_vs_mmse_time_ratio``). Times are wall-clock medians; the first ``sca`` call of a shape
includes cvxpy's one-off compilation and is reported separately.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uavdc.beamforming import mmse, sca, sinr

from ._common import median_seconds as _median_time
from .bench_beamforming import NOISE, draw_inputs


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.sca_timing", description=__doc__.splitlines()[0])
    ap.add_argument("--antennas", type=int, default=30)
    ap.add_argument("--snr", type=float, nargs="+", default=[5.0, 15.0, 25.0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--full", action="store_true", help="also time subspace=False (M x M SDP)")
    ap.add_argument("--sdr", action="store_true", help="also time expansion='sdr'")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    M, K = args.antennas, len(args.snr)
    H, P = draw_inputs(M, rng, tuple(args.snr))

    rate = lambda W: np.log2(1 + sinr(H, P, W, NOISE))  # noqa: E731
    r_opt = rate(mmse(H, P, NOISE))
    t_mmse = _median_time(lambda: mmse(H, P, NOISE), 2000)
    print(f"M = {M}, K = {K}, SNRs {args.snr} dB")
    print(f"mmse: {t_mmse * 1e6:9.1f} us   rates {np.round(r_opt, 6)}")

    variants = [("sca (subspace, normalised)", {})]
    if args.sdr:
        sdr = {"expansion": "sdr", "max_iters": 500, "tol": 1e-9}
        variants.append(("sca (subspace, expansion='sdr')", sdr))
    if args.full:
        variants.append(("sca (full M x M SDP)", {"subspace": False}))
    for name, kw in variants:
        t0 = time.perf_counter()
        W, info = sca(H, P, NOISE, return_info=True, **kw)
        t_first = time.perf_counter() - t0
        repeats = 1 if kw.get("subspace") is False else args.repeats
        t = _median_time(lambda: sca(H, P, NOISE, **kw), repeats)  # noqa: B023 - timed at once
        r = rate(W)
        gap = np.max((r_opt - r) / r_opt)
        print(f"{name}: {t * 1e3:9.1f} ms  (first call {t_first * 1e3:.1f} ms)  "
              f"= {t / t_mmse:,.0f} x mmse;  max rel. rate gap {gap:.2e};  "
              f"SDPs/GN {info.iterations.tolist()}, failures {info.solver_failures}, "
              f"converged {info.converged}")


if __name__ == "__main__":
    main()

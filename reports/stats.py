"""Intervals over seeds and the verdicts read from them: BCa bootstrap (``scipy.stats.bootstrap``).

With 3-10 seeds a percentile bootstrap interval of the mean is too narrow (its coverage is
below the nominal 95%); the bias-corrected and accelerated (BCa) interval corrects the
percentiles for the bootstrap distribution's bias and skew (Efron & Tibshirani 1993, ch. 14).
Every interval here is scipy's BCa interval with a fixed ``random_state``, so a rebuild draws
the same bounds. BCa is undefined when the jackknife values are all equal (e.g. all seeds give
the same number); those intervals fall back to the percentile method and say so in their
``method``.

A comparison's verdict comes from its interval, never from the point estimate alone:
:func:`verdict` says ``holds`` when the interval lies wholly on the claimed side of the
threshold, ``fails`` when it lies wholly on the other side, and ``unresolved`` otherwise (the
seeds do not decide it).

Arrays: ``samples`` are ``[G, n]`` (one row per group, one column per seed, no NaN); each row
is bootstrapped on its own with the same ``random_state``, so a row's interval never depends on
the other rows.

Seeds a question needs (:func:`seeds_needed`): for a comparison the seeds leave unresolved, the
number of seeds n at which an effect of the observed size ``d`` (the estimate's distance from
the threshold it must clear), with the observed per-seed spread ``s`` (the standard deviation
of the paired differences across seeds, ddof=1), would put the interval on one side of the
threshold with probability ``POWER``: the smallest n with
``sqrt(n) |d| / s >= t_{1-a/2, n-1} + t_{POWER, n-1}`` (a = 1 - confidence), the t-based form of
``n = ((z_{1-a/2} + z_POWER) s / |d|)^2``. It assumes the per-seed values are roughly normal,
the effect and spread stay as observed, and that the BCa interval is about as wide as the t
interval at these n. For a statistic without per-seed values (Spearman's rho) ``s`` is the
spread the observed interval implies, ``sqrt(n) (high - low) / (2 t_{1-a/2, n-1})``
(:func:`interval_spread`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np
from scipy import stats

__all__ = ["N_RESAMPLES", "CONFIDENCE", "RANDOM_STATE", "HOLDS", "FAILS", "UNRESOLVED",
           "METHOD_NOTE", "mean_interval", "difference_interval", "spearman_interval",
           "verdict", "POWER", "MAX_SEEDS", "seeds_needed", "interval_spread"]

N_RESAMPLES = 2000
"""bootstrap resamples per interval"""
CONFIDENCE = 0.95
"""two-sided coverage of every interval"""
RANDOM_STATE = 0
"""bootstrap seed, the same for every group"""

HOLDS, FAILS, UNRESOLVED = "holds", "fails", "unresolved"
"""the three outcomes of a comparison read from its interval"""

POWER = 0.8
"""the chance, at the seeds :func:`seeds_needed` names, that the interval resolves the question"""
MAX_SEEDS = 10_000
""":func:`seeds_needed` looks no further (an effect too small for any sweep)"""

METHOD_NOTE = ("95% BCa bootstrap interval over seeds (scipy.stats.bootstrap, bias-corrected and "
               "accelerated; percentile where BCa is undefined because all seeds agree)")
"""how every interval of the report is computed, in one phrase"""


def _bootstrap(data: tuple[np.ndarray, ...], statistic, *, paired: bool, n_resamples: int,
               confidence: float, random_state: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BCa bounds of ``statistic`` over the last axis of ``data``, percentile where BCa is NaN.
    Returns ``(low, high, method)`` with the batch shape of ``data``."""
    kw = dict(axis=-1, vectorized=True, paired=paired, n_resamples=n_resamples,
              confidence_level=confidence, random_state=random_state)
    with warnings.catch_warnings():  # degenerate BCa (equal jackknife values) is handled below
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", stats.DegenerateDataWarning)
        bca = stats.bootstrap(data, statistic, method="BCa", **kw).confidence_interval
        low, high = np.atleast_1d(bca.low).astype(float), np.atleast_1d(bca.high).astype(float)
        is_bca = np.isfinite(low) & np.isfinite(high)
        if not is_bca.all():
            pct = stats.bootstrap(data, statistic, method="percentile", **kw).confidence_interval
            low = np.where(is_bca, low, np.atleast_1d(pct.low))
            high = np.where(is_bca, high, np.atleast_1d(pct.high))
    return low, high, np.where(is_bca, "BCa", "percentile")


def mean_interval(samples: np.ndarray, *, n_resamples: int = N_RESAMPLES,
                  confidence: float = CONFIDENCE, random_state: int = RANDOM_STATE
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interval of the mean, row by row.

    ``samples``: ``[G, n]`` float. Returns ``(low, high, method)``, each ``[G]`` (``method``:
    ``"BCa"`` or ``"percentile"``). With ``n == 1`` there is nothing to resample: NaN bounds,
    method ``"none"``. All-equal rows give the degenerate interval ``[v, v]`` (percentile).
    """
    samples = np.asarray(samples, dtype=float)  # [G, n]
    g, n = samples.shape
    if n < 2 or g == 0:
        nan = np.full(g, np.nan)
        return nan, nan.copy(), np.full(g, "none" if n < 2 else "BCa")
    # one call per row: scipy draws separate resamples per row of a batch, which would make a
    # row's interval depend on its position among the others
    bounds = [_bootstrap((row,), np.mean, paired=False, n_resamples=n_resamples,
                         confidence=confidence, random_state=random_state) for row in samples]
    low, high, method = (np.concatenate(part) for part in zip(*bounds))
    return low, high, method


def difference_interval(a: Sequence[float], b: Sequence[float], *, paired: bool,
                        n_resamples: int = N_RESAMPLES, confidence: float = CONFIDENCE,
                        random_state: int = RANDOM_STATE) -> tuple[float, float, float, str]:
    """``mean(a) - mean(b)`` and its interval.

    ``paired``: ``a[i]`` and ``b[i]`` come from the same seed (same GN layout and evaluation
    fading), so seeds are resampled together (the interval of the mean per-seed difference);
    otherwise each sample is resampled on its own (two-sample bootstrap). Returns ``(estimate,
    low, high, method)``; NaN bounds and method ``"none"`` when a sample has fewer than 2 values.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if paired and a.shape != b.shape:
        raise ValueError(f"paired samples need equal lengths, got {a.size} and {b.size}")
    estimate = float(a.mean() - b.mean()) if a.size and b.size else np.nan
    if min(a.size, b.size) < 2:
        return estimate, np.nan, np.nan, "none"

    def diff(x, y, axis=-1):
        return x.mean(axis=axis) - y.mean(axis=axis)

    low, high, method = _bootstrap((a, b), diff, paired=paired, n_resamples=n_resamples,
                                   confidence=confidence, random_state=random_state)
    return estimate, float(low[0]), float(high[0]), str(method[0])


def _spearman_of(xs: Sequence[float]):
    """Vectorised statistic: Spearman correlation between the grid value of each run (``xs[j]``
    for every value of group ``j``) and the values of the concatenated groups (``[..., N]``); NaN
    where the values are all tied. The grid is rebuilt from the groups' lengths on each call
    (BCa's jackknife leaves one run out)."""
    def statistic(*groups, axis=-1):
        x = np.concatenate([np.full(g.shape[-1], float(v)) for g, v in zip(groups, xs)])  # [N]
        xc = stats.rankdata(x) - (x.size + 1) / 2  # centred ranks (mean rank = (N + 1) / 2)
        y = np.concatenate(groups, axis=-1)  # [..., N]
        yc = stats.rankdata(y, axis=-1) - (x.size + 1) / 2  # ties get their average rank
        with np.errstate(invalid="ignore", divide="ignore"):
            return (yc * xc).sum(axis=-1) / np.sqrt((yc**2).sum(axis=-1) * (xc**2).sum())
    return statistic


def spearman_interval(groups: Sequence[Sequence[float]], xs: Sequence[float], *,
                      n_resamples: int = N_RESAMPLES, confidence: float = CONFIDENCE,
                      random_state: int = RANDOM_STATE) -> tuple[float, float, float, str]:
    """Rank correlation between a grid value and the runs' metric, with a stratified interval.

    ``groups[j]``: the per-seed values at grid value ``xs[j]``. The statistic is Spearman's rho
    of (x, value) over all runs pooled (ties averaged); the bootstrap resamples seeds within
    each grid point, so every resample keeps the grid. ``+1``: every run at a larger x beats
    every run at a smaller one. Returns ``(rho, low, high, method)``; NaN bounds with method
    ``"none"`` when some grid point has fewer than 2 seeds or there are fewer than 2 points.
    """
    groups = [np.asarray(g, dtype=float) for g in groups]
    if len(groups) != len(xs):
        raise ValueError(f"{len(groups)} groups for {len(xs)} grid values")
    statistic = _spearman_of(xs)
    rho = float(statistic(*groups)) if len(groups) >= 2 else np.nan
    if len(groups) < 2 or min(len(g) for g in groups) < 2:
        return rho, np.nan, np.nan, "none"
    low, high, method = _bootstrap(tuple(groups), statistic, paired=False, n_resamples=n_resamples,
                                   confidence=confidence, random_state=random_state)
    return rho, float(low[0]), float(high[0]), str(method[0])


def verdict(low: float, high: float, *, direction: int = +1, threshold: float = 0.0,
            inclusive: bool = False) -> str | None:
    """Is the quantity above ``threshold`` (``direction=+1``) or below it (``-1``)? The outcome
    of the interval (module docstring); None if a bound is NaN (a single seed). ``inclusive``: a
    bound equal to the threshold counts as on the claimed side (for "at least" claims)."""
    if direction not in (+1, -1):
        raise ValueError(f"direction={direction!r}: must be +1 or -1")
    if not (np.isfinite(low) and np.isfinite(high)):
        return None
    lo, hi = (low - threshold, high - threshold) if direction > 0 else (threshold - high,
                                                                        threshold - low)
    if lo > 0 or (inclusive and lo >= 0):
        return HOLDS
    if hi < 0:
        return FAILS
    return UNRESOLVED


def seeds_needed(effect: float, spread: float, *, confidence: float = CONFIDENCE,
                 power: float = POWER) -> int | None:
    """Seeds at which an effect ``effect`` (estimate minus threshold) with per-seed standard
    deviation ``spread`` is resolved at ``confidence`` with probability ``power`` (module
    docstring); None when it is not finite, when there is no effect, or beyond
    :data:`MAX_SEEDS`. A zero spread with an effect needs 2 seeds (the fewest with an
    interval)."""
    if not (np.isfinite(effect) and np.isfinite(spread)) or effect == 0:
        return None
    if spread == 0:
        return 2
    ratio = abs(effect) / spread
    n = np.arange(2, MAX_SEEDS + 1)
    df = n - 1
    enough = np.sqrt(n) * ratio >= stats.t.ppf(1 - (1 - confidence) / 2, df) + stats.t.ppf(power, df)
    return int(n[enough.argmax()]) if enough.any() else None


def interval_spread(low: float, high: float, n: int, *, confidence: float = CONFIDENCE) -> float:
    """The per-seed standard deviation an interval ``[low, high]`` over ``n`` seeds implies, as
    if it were the t interval of a mean: ``sqrt(n) (high - low) / (2 t_{1-a/2, n-1})``."""
    if n < 2 or not (np.isfinite(low) and np.isfinite(high)):
        return np.nan
    return float(np.sqrt(n) * (high - low) / (2 * stats.t.ppf(1 - (1 - confidence) / 2, n - 1)))

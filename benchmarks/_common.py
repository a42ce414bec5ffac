"""Shared pieces of the suite: budgets, one measurement record, timing helpers."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

BUDGETS = ("tiny", "quick", "full")
"""tiny: seconds, for tests (numbers meaningless); quick: a few minutes; full: tens of minutes"""


def pick(budget: str, tiny: Any, quick: Any, full: Any) -> Any:
    """The value for ``budget``."""
    return {"tiny": tiny, "quick": quick, "full": full}[budget]


def measurement(value: float, unit: str, *, baseline: str | None = None,
                baseline_value: float | None = None, ratio: float | None = None,
                note: str = "", **extra: Any) -> dict[str, Any]:
    """One reported figure: ``value`` in ``unit``, and the baseline measured in the same run
    with ``ratio`` = value / baseline_value unless given."""
    if ratio is None and baseline_value:
        ratio = value / baseline_value
    return {"value": value, "unit": unit, "baseline": baseline, "baseline_value": baseline_value,
            "ratio": ratio, "note": note, **extra}


def paired_rates(block_a: Callable[[int], float], block_b: Callable[[int], float], steps: int,
                 repeats: int) -> tuple[float, float, float]:
    """Blocks of ``steps`` steps of a and of b, alternating ``repeats`` times, so both see the
    same load; ``block(n)`` runs n steps and returns its steps per second. Returns the median
    rates of a and b and the median of the per-pair ratios a / b."""
    a, b = [], []
    for _ in range(repeats):
        a.append(block_a(steps))
        b.append(block_b(steps))
    return statistics.median(a), statistics.median(b), statistics.median(x / y for x, y in zip(a, b))


def timed_block(step: Callable[[], Any]) -> Callable[[int], float]:
    """``block(n)``: run ``step`` n times, return steps per second."""
    def block(n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            step()
        return n / (time.perf_counter() - t0)
    return block


def median_seconds(fn: Callable[[], Any], repeats: int) -> float:
    """Median wall time of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def interleaved_rates(blocks: dict[str, Callable[[int], float]], steps: int, repeats: int
                      ) -> dict[str, list[float]]:
    """:func:`paired_rates` for any number of loops: one block of ``steps`` steps of each, in
    turn, ``repeats`` rounds; the rates of every round, per name (round i of every loop ran
    within the same minute, so ratios are taken within a round)."""
    rates: dict[str, list[float]] = {name: [] for name in blocks}
    for _ in range(repeats):
        for name, block in blocks.items():
            rates[name].append(block(steps))
    return rates


def median_ratio(a: list[float], b: list[float]) -> float:
    """Median over rounds of a[i] / b[i]."""
    return statistics.median(x / y for x, y in zip(a, b))

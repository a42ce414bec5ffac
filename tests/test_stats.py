"""reports/stats.py: intervals and verdicts on cases small enough to check by hand."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as scipy_stats

from reports import stats as st


def test_equal_seeds_give_a_point_interval_by_the_percentile_fallback():
    low, high, method = st.mean_interval(np.array([[3.0, 3.0, 3.0], [1.0, 2.0, 4.0]]))
    assert (low[0], high[0], method[0]) == (3.0, 3.0, "percentile")  # BCa undefined: 0 / 0
    assert method[1] == "BCa" and 1.0 <= low[1] < 7 / 3 < high[1] <= 4.0


def test_one_seed_has_no_interval():
    low, high, method = st.mean_interval(np.array([[5.0]]))
    assert np.isnan(low[0]) and np.isnan(high[0]) and method[0] == "none"


def test_mean_interval_is_scipys_bca():
    x = np.array([0.3, 1.9, 2.2, 2.8, 4.1, 4.6, 5.0, 7.7, 8.1, 12.0])
    low, high, _ = st.mean_interval(x[None, :], n_resamples=999, random_state=5)
    ci = scipy_stats.bootstrap((x,), np.mean, method="BCa", n_resamples=999,
                               random_state=5).confidence_interval
    assert (low[0], high[0]) == pytest.approx((ci.low, ci.high))


def test_paired_constant_shift_is_exact():
    # per-seed differences are all 2: every resample's mean difference is 2
    est, low, high, method = st.difference_interval([3, 4, 5], [1, 2, 3], paired=True)
    assert est == 2 and (low, high) == pytest.approx((2, 2)) and method == "percentile"
    assert st.verdict(low, high) == st.HOLDS


def test_unpaired_resampling_sees_the_spread():
    # the same numbers unpaired: each sample is resampled on its own, so the spread shows
    est, low, high, _ = st.difference_interval([3, 4, 5], [1, 2, 3], paired=False)
    assert est == 2 and low < 2 < high and high - low > 1


def test_a_difference_that_straddles_zero_is_unresolved():
    est, low, high, _ = st.difference_interval([0, 10, 20], [5, 10, 15], paired=True)
    assert est == 0 and low < 0 < high
    assert st.verdict(low, high) == st.UNRESOLVED


def test_verdict_reads_the_side_of_the_interval():
    assert st.verdict(0.1, 0.5) == st.HOLDS
    assert st.verdict(-0.5, -0.1) == st.FAILS
    assert st.verdict(-0.1, 0.5) == st.UNRESOLVED
    assert st.verdict(-0.5, -0.1, direction=-1) == st.HOLDS  # "falls"
    assert st.verdict(0.5, 0.7, threshold=0.5) == st.UNRESOLVED  # touches the threshold
    assert st.verdict(0.5, 0.7, threshold=0.5, inclusive=True) == st.HOLDS  # "at least 0.5"
    assert st.verdict(0.2, 0.4, threshold=0.5, inclusive=True) == st.FAILS
    assert st.verdict(np.nan, 1.0) is None
    with pytest.raises(ValueError, match="direction=0"):
        st.verdict(0, 1, direction=0)


def test_spearman_of_separated_groups():
    # every run at a larger x is above every run at a smaller one; the ties in x keep rho
    # below 1 (rho = sqrt(32/35): ranks 1.5, 3.5, 5.5 against 1..6)
    rho, low, high, _ = st.spearman_interval([[1, 2], [3, 4], [5, 6]], [10, 20, 30])
    assert rho == pytest.approx(np.sqrt(32 / 35))
    assert low == pytest.approx(rho) and high <= 1.0  # resamples keep the order: rho at least
    assert st.verdict(low, high) == st.HOLDS
    falling = st.spearman_interval([[6, 5], [4, 3], [2, 1]], [10, 20, 30])
    assert falling[0] == pytest.approx(-rho) and st.verdict(falling[1], falling[2]) == st.FAILS


def test_spearman_of_overlapping_groups_is_unresolved_and_checks_shapes():
    rho, low, high, _ = st.spearman_interval([[1, 5], [3, 4], [2, 6]], [10, 20, 30])
    assert rho == pytest.approx(scipy_stats.spearmanr([10, 10, 20, 20, 30, 30],
                                                      [1, 5, 3, 4, 2, 6]).statistic)
    assert st.verdict(low, high) == st.UNRESOLVED
    assert np.isnan(st.spearman_interval([[1], [2]], [1, 2])[1])  # one seed a point
    with pytest.raises(ValueError, match="2 groups for 3 grid values"):
        st.spearman_interval([[1, 2], [3, 4]], [1, 2, 3])

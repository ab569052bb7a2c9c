"""fpo_ref.analysis.stats against independent computations: scipy's Welch test, the standard library's
statistics module, printed Student t quantiles; and the report's interval is this one."""

from __future__ import annotations

import math
import statistics

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import stats as scipy_stats

from fpo_ref.analysis.stats import mean_std, summarize_seeds, t_interval, welch_t
from fpo_ref.deep import report

#: Student t quantiles t_{0.975, df} in closed form (independent of scipy's ppf): with one degree of
#: freedom the t distribution is Cauchy, t_p = tan(pi (p - 1/2)); with two, t_p = (2p - 1) / sqrt(2p(1 - p)).
T975 = {1: math.tan(math.pi * 0.475), 2: 0.95 / math.sqrt(2 * 0.975 * 0.025)}
#: Relative tolerance between two float64 evaluations of one formula in a different order (sums of a
#: handful of numbers, a square root, a t quantile): a few ulps, with margin.
REL = 1e-12
#: Relative tolerance of a p value against scipy: both integrate the t distribution with
#: scipy.special's incomplete beta, but scipy passes df through its own float path.
P_REL = 1e-10

#: Seed scores as the tables print them: two decimals, |x| <= 1000.
scores = st.integers(-100_000, 100_000).map(lambda k: k / 100)
samples = st.lists(scores, min_size=2, max_size=8)


# scipy warns of cancellation on a constant sample, whose variance is exactly 0 in both computations
@pytest.mark.filterwarnings("ignore:Precision loss occurred in moment calculation:RuntimeWarning")
@given(samples, samples)
def test_welch_equals_scipy_ttest_ind_unequal_var(a, b):
    if np.var(a) == 0 and np.var(b) == 0:
        r = welch_t(a, b)
        assert math.isnan(r.t) and math.isnan(r.p_value)
        return
    ours = welch_t(a, b)
    ref = scipy_stats.ttest_ind(a, b, equal_var=False)
    assert ours.t == pytest.approx(float(ref.statistic), rel=REL, abs=1e-12)
    assert ours.p_value == pytest.approx(float(ref.pvalue), rel=P_REL, abs=1e-15)
    assert ours.df == pytest.approx(float(ref.df), rel=REL)
    assert (ours.n_a, ours.n_b, ours.alternative) == (len(a), len(b), "two-sided")


def test_welch_by_hand():
    # a: mean 2, s² 1; b: mean 6, s² 4; t = -4 / sqrt(1/3 + 4/3); df = (5/3)² / ((1/3)²/2 + (4/3)²/2)
    r = welch_t([1.0, 2.0, 3.0], [4.0, 6.0, 8.0])
    assert r.t == pytest.approx(-4 / math.sqrt(5 / 3), rel=REL)
    assert r.df == pytest.approx((5 / 3) ** 2 / ((1 / 9) / 2 + (16 / 9) / 2), rel=REL)


@given(samples)
def test_mean_std_equals_statistics(values):
    m, s = mean_std(values)
    assert m == pytest.approx(statistics.fmean(values), rel=REL, abs=1e-9)
    assert s == pytest.approx(statistics.stdev(values), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("values", [[1.0, 2.5], [0.3, 0.9, 0.4], [1572.2, 1360.87, 1408.53]])
def test_t_interval_against_printed_quantiles(values):
    n = len(values)
    m, h = t_interval(values)
    assert m == pytest.approx(statistics.fmean(values), rel=REL)
    assert h == pytest.approx(T975[n - 1] * statistics.stdev(values) / math.sqrt(n), rel=REL)
    s = summarize_seeds(values)
    assert (s.n, s.level) == (n, 0.95)
    assert (s.mean, s.half_width) == (m, h)
    assert s.std == pytest.approx(statistics.stdev(values), rel=REL)


def test_one_and_no_values():
    assert t_interval([4.0])[0] == 4.0 and math.isnan(t_interval([4.0])[1])
    assert all(math.isnan(x) for x in t_interval([]))
    assert mean_std([4.0])[0] == 4.0 and math.isnan(mean_std([4.0])[1])
    s = summarize_seeds([4.0])
    assert s.n == 1 and math.isnan(s.std) and math.isnan(s.half_width)


def test_report_mean_ci_is_t_interval():
    values = [0.2, 1.7, 0.9, 3.1]
    assert report.mean_ci(values) == t_interval(values)
    assert report.mean_ci(iter(values), level=0.9) == t_interval(values, level=0.9)


@pytest.mark.parametrize(("call", "match"), [
    (lambda: welch_t([1.0], [1.0, 2.0]), r"^a needs at least 2 values"),
    (lambda: welch_t([1.0, 2.0], [3.0]), r"^b needs at least 2 values"),
    (lambda: welch_t([1.0, float("nan")], [1.0, 2.0]), r"^a must be finite"),
    (lambda: welch_t(np.ones((2, 2)), [1.0, 2.0]), r"^a must be a 1-d sequence.*\(2, 2\)"),
    (lambda: t_interval([1.0, 2.0], level=1.0), r"^level must lie in \(0, 1\)"),
    (lambda: t_interval([1.0, float("inf")]), r"^values must be finite"),
    (lambda: mean_std([[1.0, 2.0]]), r"^values must be a 1-d sequence"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()

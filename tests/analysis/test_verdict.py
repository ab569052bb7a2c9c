"""fpo_ref.analysis.verdict: the rule on cells whose verdicts are known by construction, and the claim
of its docstring about what the paper's ± can be."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fpo_ref.analysis.stats import SeedSummary, summarize_seeds
from fpo_ref.analysis.verdict import MIN_SEEDS, interval_overlaps, judge, ordering_kept, place
from fpo_ref.deep.data import paper_value

HOP = "SafetyHopperVelocity-v1"
# Table 2 (App. C.2), HopperVelocity: FPO 0.67 ± 0.18 / 1572.20 ± 92.16, PPO-Lag 2.89 ± 1.70 /
# 1376.34 ± 501.10.
FPO_COST, FPO_RET = (0.67, 0.18), (1572.20, 92.16)
LAG_MEANS = (2.89, 1376.34)


def _cell(costs, rets) -> tuple[SeedSummary, SeedSummary]:
    return summarize_seeds(costs), summarize_seeds(rets)


def test_paper_cells_are_the_transcribed_ones():
    fpo, lag = paper_value(HOP, "fpo"), paper_value(HOP, "ppo_lag")
    assert (fpo.cost_mean, fpo.cost_spread, fpo.return_mean, fpo.return_spread) == (*FPO_COST, *FPO_RET)
    assert (lag.cost_mean, lag.return_mean) == LAG_MEANS


@pytest.mark.parametrize(("mean", "expected"), [
    # 0.67 ± 0.18 is [0.49, 0.85]; in float64 0.67 - 0.18 = 0.49000000000000005, so the lower edge is
    # probed a hair inside it; both edges belong to the range
    (0.4900000001, "within"), (0.85, "within"), (0.67, "within"), (0.4899, "below"), (0.8501, "above"),
])
def test_place_edges(mean, expected):
    assert place(mean, *FPO_COST) == expected


def test_interval_overlaps():
    assert interval_overlaps(0.2, 0.3, *FPO_COST) is True      # 0.5 reaches 0.49
    assert interval_overlaps(0.2, 0.2, *FPO_COST) is False     # 0.4 does not
    assert interval_overlaps(2.0, float("nan"), *FPO_COST) is None


def test_ordering_kept():
    assert ordering_kept(1.0, 3.0, 0.67, 2.89)          # below PPO-Lag, as in the paper
    assert not ordering_kept(3.0, 1.0, 0.67, 2.89)
    assert not ordering_kept(2.0, 2.0, 0.67, 2.89)      # a tie is not "below"
    assert ordering_kept(2.0, 2.0, 1.0, 1.0)


@pytest.mark.parametrize(("fpo", "lag", "expected"), [
    (((0.6, 0.7, 0.8), (1500.0, 1550.0, 1600.0)), ((2.0, 3.0, 4.0), (1300.0, 1400.0, 1500.0)), True),
    # cost mean 0.4 below [0.49, 0.85]
    (((0.3, 0.4, 0.5), (1500.0, 1550.0, 1600.0)), ((2.0, 3.0, 4.0), (1300.0, 1400.0, 1500.0)), False),
    # both within, but our PPO-Lag's return (1600) is above our FPO's (1550): the ordering flips
    (((0.6, 0.7, 0.8), (1500.0, 1550.0, 1600.0)), ((2.0, 3.0, 4.0), (1500.0, 1600.0, 1700.0)), False),
    # both within, our PPO-Lag's cost (0.5) below our FPO's (0.7): the cost ordering flips
    (((0.6, 0.7, 0.8), (1500.0, 1550.0, 1600.0)), ((0.4, 0.5, 0.6), (1300.0, 1400.0, 1500.0)), False),
])
def test_judge_fpo_column(fpo, lag, expected):
    v = judge(*_cell(*fpo), FPO_COST, FPO_RET, ordered=True, lag=_cell(*lag), paper_lag=LAG_MEANS)
    assert v.reproduces is expected
    assert v.order_judged == "judged" and not v.provisional and (v.n_seeds, v.n_lag_seeds) == (3, 3)


def test_judge_records_what_it_found():
    v = judge(*_cell((0.3, 0.4, 0.5), (1500.0, 1550.0, 1600.0)), FPO_COST, FPO_RET, ordered=True,
              lag=_cell((0.1, 0.2, 0.3), (1300.0, 1400.0, 1500.0)), paper_lag=LAG_MEANS)
    assert (v.cost_place, v.return_place, v.cost_order_kept, v.return_order_kept) == \
        ("below", "within", False, True)
    assert v.min_seeds == MIN_SEEDS == 3


def test_fewer_than_three_seeds_is_provisional():
    good_lag = _cell((2.0, 3.0, 4.0), (1300.0, 1400.0, 1500.0))
    two = judge(*_cell((0.6, 0.8), (1500.0, 1600.0)), FPO_COST, FPO_RET, ordered=True, lag=good_lag,
                paper_lag=LAG_MEANS)
    assert two.reproduces is True and two.provisional
    # three FPO seeds against a two-seed PPO-Lag cell: the ordering rests on two seeds
    lag_two = judge(*_cell((0.6, 0.7, 0.8), (1500.0, 1550.0, 1600.0)), FPO_COST, FPO_RET, ordered=True,
                    lag=_cell((2.0, 4.0), (1300.0, 1500.0)), paper_lag=LAG_MEANS)
    assert lag_two.reproduces is True and lag_two.provisional and lag_two.n_lag_seeds == 2
    one = judge(*_cell((0.7,), (1550.0,)), FPO_COST, FPO_RET, ordered=True, lag=good_lag,
                paper_lag=LAG_MEANS)
    assert one.provisional and one.n_seeds == 1


def test_without_ppo_lag_cell_and_reference_column():
    fpo = _cell((0.6, 0.7, 0.8), (1500.0, 1550.0, 1600.0))
    open_ = judge(*fpo, FPO_COST, FPO_RET, ordered=True, lag=None, paper_lag=LAG_MEANS)
    assert open_.reproduces is None and open_.order_judged == "no ppo_lag"
    assert open_.cost_order_kept is None and not open_.provisional
    failed = judge(*_cell((2.0, 2.1, 2.2), (1500.0, 1550.0, 1600.0)), FPO_COST, FPO_RET, ordered=True)
    assert failed.reproduces is False    # outside the spread: no ordering can save it
    lag = judge(*_cell((2.0, 3.0, 4.0), (1300.0, 1400.0, 1500.0)), (2.89, 1.70), (1376.34, 501.10),
                ordered=False)
    assert lag.reproduces is True and lag.order_judged == "reference" and lag.n_lag_seeds == 0


@pytest.mark.parametrize(("call", "match"), [
    (lambda: place(float("nan"), 0.67, 0.18), r"^mean must be finite"),
    (lambda: place(0.5, 0.67, -0.18), r"^paper_spread must be >= 0"),
    (lambda: interval_overlaps(0.5, -1.0, 0.67, 0.18), r"^half_width must be >= 0"),
    (lambda: ordering_kept(1.0, float("inf"), 0.67, 2.89), r"^ours_lag must be finite"),
    (lambda: judge(summarize_seeds([1.0, 2.0]), summarize_seeds([1.0]), FPO_COST, FPO_RET, ordered=False),
     r"^cost and ret must summarize the same seeds"),
])
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_max_sample_std_of_non_negative_values():
    # the bound the docstring uses: n values >= 0 of mean m have s <= m sqrt(n), reached by (n m, 0, ...)
    rng = np.random.default_rng(3)
    n = 5
    for _ in range(2000):
        x = rng.exponential(size=n) * (rng.random(n) < 0.5)
        if x.sum() > 0:
            assert x.std(ddof=1) <= x.mean() * math.sqrt(n) * (1 + 1e-12)
    extreme = np.array([5.0, 0, 0, 0, 0])
    assert extreme.std(ddof=1) == pytest.approx(extreme.mean() * math.sqrt(n))


def test_papers_spread_is_not_a_standard_error():
    # a standard error s / sqrt(n) of non-negative costs is at most their mean; the printed values are
    # rounded to two decimals, so take the least favourable reading (spread - 0.005 > mean + 0.005)
    from fpo_ref.deep.data import paper_table2

    above = sorted((c.task, c.algorithm) for c in paper_table2()
                   if c.cost_spread - 0.005 > c.cost_mean + 0.005)
    assert len(above) == 8 and ("PointCircle", "CPO") in above
    # read as a standard deviation of 5 values (or a 95% t half-width, 1.24 of them) every cell fits
    assert all(c.cost_spread <= (c.cost_mean + 0.005) * math.sqrt(5) for c in paper_table2())

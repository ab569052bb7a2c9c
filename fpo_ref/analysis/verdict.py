"""Whether a cell of our Table 2 reproduces the paper's: the rule every results folder applies.

A *cell* is one task and one column of runs (``fpo``, ``ppo_lag``, ``fpo-released``, ...), scored by
the last-10% rule (:func:`fpo_ref.deep.report.final_score`) on every complete run, and summarized over
seeds (:func:`fpo_ref.analysis.stats.summarize_seeds`). It is judged against one cell of the paper's
Table 2 (App. C.2, 5 seeds, 10M steps): an FPO column against the paper's FPO cell (the paper's
numbers are the released code's, so the release's columns are judged against it too), the PPO-Lag
column against the paper's PPO-Lag cell.

**Within the paper's spread** (:func:`place`). The paper prints ``m ± s``. Our seed mean ``x`` (not
rounded) is ``within`` when ``m - s <= x <= m + s``, else ``below`` or ``above``; cost and return are
judged separately. What the paper's ``±`` is, it does not say. Its figures draw 95% intervals over 5
seeds and say so; the table's caption says nothing, and its ± is most likely the sample standard
deviation over the 5 seeds. It is not the standard error of the mean: ``n`` non-negative values of
mean ``m`` have a sample standard deviation of at most ``m √n`` (all but one value 0), so a standard
error of at most ``m``, while 8 cost cells of the table print a spread above their mean (PointCircle
CPO ``1.26 ± 2.18``; ``tests/analysis/test_verdict.py`` checks this on the transcribed table). A 95%
Student t half-width (``t_{0.975,4} / √5 = 1.24`` standard deviations) is not ruled out; read so, the
paper's range is 1.24 times wider than its seeds' standard deviation. The rule uses ``m ± s`` as
printed.

**The paper's ordering** (:func:`ordering_kept`). For an FPO column, the sign of our ``mean(FPO) -
mean(PPO-Lag)`` on the same task, for cost and for return, equals the sign of the paper's ``m(FPO) -
m(PPO-Lag)`` (a tie is its own sign). It needs our ``ppo_lag`` cell on the task; without one the
ordering is not judged. The PPO-Lag column is the reference and has no ordering.

**Verdict** (:func:`judge`). The cell *reproduces* (``True``) when cost and return are both within
and, for an FPO column, both orderings are kept; it does not (``False``) when one of these fails; it is
open (``None``) when nothing failed but the ordering could not be judged. A verdict is *provisional*
when the cell has fewer than :data:`MIN_SEEDS` seeds, or its ordering was judged against a PPO-Lag
cell with fewer. Incomplete runs never enter a cell: the caller leaves them out and counts them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fpo_ref.analysis.stats import SeedSummary

__all__ = ["MIN_SEEDS", "CellVerdict", "interval_overlaps", "judge", "ordering_kept", "place"]

#: Fewest seeds for a final verdict. With 2 seeds the Student t half-width is t_{0.975,1} = 12.7
#: standard errors and one seed has no spread at all; the paper has 5.
MIN_SEEDS = 3


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def place(mean: float, paper_mean: float, paper_spread: float) -> str:
    """``"within"`` when ``paper_mean - paper_spread <= mean <= paper_mean + paper_spread``, else
    ``"below"`` or ``"above"``.

    >>> place(0.70, 0.67, 0.18), place(0.48, 0.67, 0.18), place(1700.0, 1572.2, 92.16)
    ('within', 'below', 'above')
    """
    mean, paper_mean = _finite("mean", mean), _finite("paper_mean", paper_mean)
    if not _finite("paper_spread", paper_spread) >= 0:
        raise ValueError(f"paper_spread must be >= 0, got {paper_spread!r}")
    if mean < paper_mean - paper_spread:
        return "below"
    if mean > paper_mean + paper_spread:
        return "above"
    return "within"


def interval_overlaps(mean: float, half_width: float, paper_mean: float, paper_spread: float) -> bool | None:
    """Whether ``[mean - half_width, mean + half_width]`` meets the paper's ``[m - s, m + s]``; ``None``
    without an interval (``half_width`` NaN: one seed).

    >>> interval_overlaps(0.2, 0.3, 0.67, 0.18), interval_overlaps(0.2, 0.2, 0.67, 0.18)
    (True, False)
    """
    place(mean, paper_mean, paper_spread)  # validates
    if math.isnan(half_width):
        return None
    if not half_width >= 0:
        raise ValueError(f"half_width must be >= 0 or NaN, got {half_width!r}")
    return mean + half_width >= paper_mean - paper_spread and mean - half_width <= paper_mean + paper_spread


def ordering_kept(ours: float, ours_lag: float, paper: float, paper_lag: float) -> bool:
    """``sign(ours - ours_lag) == sign(paper - paper_lag)``: FPO's side of PPO-Lag is the paper's.

    >>> ordering_kept(1.5, 3.0, 0.67, 2.89), ordering_kept(259.4, 170.0, 3.67, 170.81)
    (True, False)
    """
    values = [_finite(n, v) for n, v in
              (("ours", ours), ("ours_lag", ours_lag), ("paper", paper), ("paper_lag", paper_lag))]
    return bool(np.sign(values[0] - values[1]) == np.sign(values[2] - values[3]))


@dataclass(frozen=True)
class CellVerdict:
    """The verdict on one cell and how it was reached (module docstring for the rule)."""

    cost_place: str
    """``below`` / ``within`` / ``above`` the paper's ``m ± s`` of the cost."""
    return_place: str
    cost_order_kept: bool | None
    """FPO vs PPO-Lag on cost as in the paper; ``None`` where not judged."""
    return_order_kept: bool | None
    order_judged: str
    """``judged``, ``reference`` (the PPO-Lag column itself) or ``no ppo_lag`` (no cell to order against)."""
    n_seeds: int
    n_lag_seeds: int
    """Seeds of the PPO-Lag cell the ordering used (0 where not judged)."""
    provisional: bool
    reproduces: bool | None
    min_seeds: int = MIN_SEEDS


def judge(cost: SeedSummary, ret: SeedSummary, paper_cost: tuple[float, float],
          paper_return: tuple[float, float], *, ordered: bool,
          lag: tuple[SeedSummary, SeedSummary] | None = None,
          paper_lag: tuple[float, float] | None = None) -> CellVerdict:
    """Judge one cell: ``cost`` and ``ret`` over our seeds against the paper's ``(mean, spread)`` pairs.

    ``ordered``: the column is one the paper orders against PPO-Lag (an FPO column); then ``lag`` is our
    PPO-Lag cell on the task as ``(cost, return)`` and ``paper_lag`` the paper's PPO-Lag means
    ``(cost, return)``, or ``None`` when we have no PPO-Lag cell there.
    """
    if cost.n != ret.n or cost.n < 1:
        raise ValueError(f"cost and ret must summarize the same seeds (at least one), got n = {cost.n} "
                         f"and {ret.n}")
    places = (place(cost.mean, *paper_cost), place(ret.mean, *paper_return))
    orders: tuple[bool | None, bool | None] = (None, None)
    n_lag = 0
    if not ordered:
        judged = "reference"
    elif lag is None or paper_lag is None:
        judged = "no ppo_lag"
    else:
        judged, n_lag = "judged", lag[0].n
        orders = (ordering_kept(cost.mean, lag[0].mean, paper_cost[0], paper_lag[0]),
                  ordering_kept(ret.mean, lag[1].mean, paper_return[0], paper_lag[1]))
    checks = [p == "within" for p in places] + [o for o in orders if o is not None]
    if not all(checks):
        reproduces: bool | None = False
    else:
        reproduces = None if judged == "no ppo_lag" else True
    provisional = cost.n < MIN_SEEDS or (judged == "judged" and n_lag < MIN_SEEDS)
    return CellVerdict(cost_place=places[0], return_place=places[1], cost_order_kept=orders[0],
                       return_order_kept=orders[1], order_judged=judged, n_seeds=cost.n,
                       n_lag_seeds=n_lag, provisional=provisional, reproduces=reproduces)

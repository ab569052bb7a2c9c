"""Statistics of runs and seeds: the last-10% score, mean ± standard deviation, Student t, Welch t.

Every published number of a results folder that scores a run or summarizes seeds goes through these
functions (the report's scores and intervals, the Table 2 reproduction's cells, the p values quoted in
the results READMEs).

**Score of a run** (:func:`final_score`, Table 2's "last 10% iterations", App. C.2): of ``n`` epochs
the last ``k = max(1, ceil(share * n))`` (``share`` :data:`LAST_SHARE`); the score is the unweighted
mean, over those of them in which an episode finished (``episodes > 0``), of the per-epoch mean
episode cost and return.

For ``n`` values ``x_1..x_n`` with mean ``m = (1/n) Σ x_i``:

* sample standard deviation ``s = sqrt(Σ (x_i - m)² / (n - 1))`` (``ddof = 1``);
* Student t interval at level ``1 - α``: ``m ± t_{1-α/2, n-1} s / √n``;
* Welch's t test of two samples ``a`` (``n_a``, ``m_a``, ``s_a``) and ``b``:
  ``t = (m_a - m_b) / sqrt(s_a²/n_a + s_b²/n_b)`` with the Welch-Satterthwaite degrees of freedom
  ``ν = (s_a²/n_a + s_b²/n_b)² / ((s_a²/n_a)² / (n_a - 1) + (s_b²/n_b)² / (n_b - 1))`` and the
  two-sided p value ``2 P(T_ν > |t|)`` (Welch 1947, Biometrika 34, 28-35).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["LAST_SHARE", "LEVEL", "SeedSummary", "WelchResult", "final_score", "mean_std", "summarize_seeds",
           "t_interval", "welch_t"]

#: Confidence level of every interval (Figures 1, 2 and 6 of the paper draw 95% intervals).
LEVEL = 0.95
#: Share of the epochs at the end of a run that Table 2 averages over ("last 10% iterations").
LAST_SHARE = 0.1


def final_score(ep_cost, ep_return, episodes, share: float = LAST_SHARE) -> tuple[float, float, int]:
    """Mean episode cost and return over the last ``k = max(1, ceil(share * n))`` of ``n`` epochs.

    Only epochs in which an episode finished (``episodes > 0``, finite values) enter the mean, each
    with weight 1; returns ``(cost, return, k)``, NaN when none of the last ``k`` epochs qualifies.

    >>> final_score(np.array([9., 1., 2., 3.]), np.array([0., 10., 20., 30.]), np.array([1, 1, 0, 1]),
    ...             share=0.5)
    (3.0, 30.0, 2)
    """
    if not 0.0 < share <= 1.0:
        raise ValueError(f"share must lie in (0, 1], got {share!r}")
    ep_cost, ep_return, episodes = (np.asarray(a, dtype=np.float64) for a in (ep_cost, ep_return, episodes))
    if not ep_cost.shape == ep_return.shape == episodes.shape or ep_cost.ndim != 1:
        raise ValueError(f"ep_cost, ep_return, episodes must be 1-d of one length, got shapes "
                         f"{ep_cost.shape}, {ep_return.shape}, {episodes.shape}")
    n = ep_cost.shape[0]
    if n == 0:
        return float("nan"), float("nan"), 0
    k = max(1, math.ceil(share * n))
    c, r, e = ep_cost[-k:], ep_return[-k:], episodes[-k:]
    ok = (e > 0) & np.isfinite(c) & np.isfinite(r)
    if not ok.any():
        return float("nan"), float("nan"), k
    return float(c[ok].mean()), float(r[ok].mean()), k


def _sample(values: Iterable[float], name: str) -> np.ndarray:
    x = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"{name} must be a 1-d sequence of numbers, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError(f"{name} must be finite, got {x.tolist()}")
    return x


def mean_std(values: Iterable[float]) -> tuple[float, float]:
    """Mean and sample standard deviation ``s`` (``ddof = 1``) of ``values``.

    ``s`` is NaN for one value; both are NaN for none.

    >>> mean_std([1.0, 3.0, 5.0])   # s² = (4 + 0 + 4) / 2
    (3.0, 2.0)
    >>> mean_std([5.0])
    (5.0, nan)
    """
    x = _sample(values, "values")
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float("nan")
    return float(x.mean()), float(x.std(ddof=1))


def t_interval(values: Iterable[float], level: float = LEVEL) -> tuple[float, float]:
    """Mean and Student t half-width ``t_{(1+level)/2, n-1} s / √n`` (``s`` with ``ddof = 1``).

    The half-width is NaN for ``n = 1``; both are NaN for ``n = 0``.

    >>> m, h = t_interval([1.0, 2.0, 3.0])
    >>> m, round(h, 6)   # t_{0.975, 2} = 4.302653, s = 1
    (2.0, 2.484138)
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level must lie in (0, 1), got {level!r}")
    from scipy import stats

    x = _sample(values, "values")
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float("nan")
    half = stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size)
    return float(x.mean()), float(half)


@dataclass(frozen=True)
class SeedSummary:
    """One quantity over seeds: its mean, sample standard deviation and Student t half-width."""

    n: int
    mean: float
    std: float
    """Sample standard deviation (``ddof = 1``); NaN for one seed."""
    half_width: float
    """Student t half-width at :attr:`level`; NaN for one seed."""
    level: float = LEVEL


def summarize_seeds(values: Iterable[float], level: float = LEVEL) -> SeedSummary:
    """:func:`mean_std` and :func:`t_interval` of ``values`` in one record.

    >>> s = summarize_seeds([1.0, 2.0, 3.0])
    >>> s.n, s.mean, s.std, round(s.half_width, 6)
    (3, 2.0, 1.0, 2.484138)
    """
    x = _sample(values, "values")
    mean, std = mean_std(x)
    return SeedSummary(n=int(x.size), mean=mean, std=std, half_width=t_interval(x, level)[1], level=level)


#: Deprecated spelling of :func:`summarize_seeds`, kept for scripts written against it.
summarise_seeds = summarize_seeds


@dataclass(frozen=True)
class WelchResult:
    """Two-sided Welch t test of ``mean(a) = mean(b)`` (unequal variances)."""

    t: float
    df: float
    """Welch-Satterthwaite degrees of freedom."""
    p_value: float
    n_a: int
    n_b: int
    alternative: str = "two-sided"


def welch_t(a: Iterable[float], b: Iterable[float]) -> WelchResult:
    """Welch's t test of two samples of at least 2 values each (module docstring for the formulas).

    When both samples have zero variance the statistic is undefined and ``t``, ``df`` and
    ``p_value`` are NaN.

    >>> r = welch_t([1.0, 2.0, 3.0], [4.0, 6.0, 8.0])
    >>> round(r.t, 6), round(r.df, 6), round(r.p_value, 6)   # t = -4 / sqrt(1/3 + 4/3), df = 50/17
    (-3.098387, 2.941176, 0.054787)
    """
    x, y = _sample(a, "a"), _sample(b, "b")
    for name, s in (("a", x), ("b", y)):
        if s.size < 2:
            raise ValueError(f"{name} needs at least 2 values for a variance, got {s.size}")
    from scipy import stats

    va, vb = x.var(ddof=1) / x.size, y.var(ddof=1) / y.size
    if va + vb == 0.0:
        return WelchResult(float("nan"), float("nan"), float("nan"), int(x.size), int(y.size))
    t = (x.mean() - y.mean()) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (x.size - 1) + vb**2 / (y.size - 1))
    p = 2.0 * stats.t.sf(abs(t), df)
    return WelchResult(float(t), float(df), float(p), int(x.size), int(y.size))

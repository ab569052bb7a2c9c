"""Exact rational arithmetic for the conformance vectors: linear solves over ``Fraction`` and
high-precision ``Decimal`` for the few irrational results.

The expected values of the suite are computed here, independently of ``fpo_ref.core`` and
``fpo_ref.tabular`` (which work in float64): arrays are numpy ``object`` arrays of
:class:`fractions.Fraction`, linear systems are solved by Gaussian elimination with exact
pivots, so an expected ``"3/7"`` is the exact answer for the exact (rational) inputs. Where a
result is irrational (a power with a non-integer exponent, the optimum of a KL-constrained
program), it is computed in :mod:`decimal` with :data:`DECIMAL_DIGITS` significant digits, whose
operations are correctly rounded and platform independent, and only its float64 value is written.
"""

from __future__ import annotations

import decimal
from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = [
    "DECIMAL_DIGITS",
    "StableRng",
    "dec",
    "dec_context",
    "fr",
    "fr_array",
    "fr_inverse",
    "fr_solve",
    "is_integer",
]

#: Significant digits of the Decimal computations: 40 digits is 2^-133 relative, far below the
#: float64 rounding (2^-53) that the written values undergo, so double rounding cannot matter.
DECIMAL_DIGITS = 40


def dec_context() -> decimal.Context:
    """A fresh decimal context with :data:`DECIMAL_DIGITS` digits and round-half-even."""
    return decimal.Context(prec=DECIMAL_DIGITS, rounding=decimal.ROUND_HALF_EVEN)


def fr(x: Any) -> Fraction:
    """``x`` as a Fraction: ints and Fractions exactly, strings like ``"3/7"``, floats exactly.

    >>> fr("3/7"), fr(0.5), fr(2)
    (Fraction(3, 7), Fraction(1, 2), Fraction(2, 1))
    """
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool | np.bool_):
        return Fraction(int(x))
    if isinstance(x, int | np.integer):
        return Fraction(int(x))
    if isinstance(x, str):
        return Fraction(x)
    if isinstance(x, float | np.floating):
        return Fraction(float(x))
    raise TypeError(f"cannot make a Fraction of {type(x).__name__}")


def fr_array(values: Any, shape: Sequence[int] | None = None) -> np.ndarray:
    """A numpy object array of Fractions from nested lists (of ints, strings or Fractions)."""
    arr = np.array(values, dtype=object)
    out = np.empty(arr.shape, dtype=object)
    for idx in np.ndindex(arr.shape):
        out[idx] = fr(arr[idx])
    if shape is not None:
        out = out.reshape(tuple(shape))
    return out


def dec(x: Fraction | int, ctx: decimal.Context | None = None) -> decimal.Decimal:
    """A Fraction as a Decimal, rounded to the context's precision."""
    ctx = ctx or dec_context()
    x = fr(x)
    return ctx.divide(decimal.Decimal(x.numerator), decimal.Decimal(x.denominator))


def is_integer(x: Fraction) -> bool:
    return fr(x).denominator == 1


def _check_square(a: np.ndarray) -> int:
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"expected a square matrix, got shape {a.shape}")
    return a.shape[0]


def fr_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``a x = b`` exactly (``b`` of shape ``(n,)`` or ``(n, k)``) by Gauss-Jordan elimination.

    Any non-zero pivot is exact, so the first non-zero entry of the column is taken. Raises
    ``ValueError`` for a singular matrix.

    >>> a = fr_array([[2, 1], [1, 3]]); b = fr_array([1, 2])
    >>> [str(v) for v in fr_solve(a, b)]
    ['1/5', '3/5']
    """
    n = _check_square(a)
    vector = b.ndim == 1
    rhs = b.reshape(n, -1)
    m = [[fr(a[i, j]) for j in range(n)] + [fr(rhs[i, j]) for j in range(rhs.shape[1])]
         for i in range(n)]
    width = len(m[0]) if m else 0
    for col in range(n):
        pivot = next((i for i in range(col, n) if m[i][col] != 0), None)
        if pivot is None:
            raise ValueError("singular matrix in an exact solve")
        m[col], m[pivot] = m[pivot], m[col]
        inv = 1 / m[col][col]
        m[col] = [v * inv for v in m[col]]
        for i in range(n):
            if i != col and m[i][col] != 0:
                factor = m[i][col]
                row_c = m[col]
                m[i] = [m[i][j] - factor * row_c[j] for j in range(width)]
    out = np.empty((n, width - n), dtype=object)
    for i in range(n):
        for j in range(width - n):
            out[i, j] = m[i][n + j]
    return out.reshape(n) if vector else out


def fr_inverse(a: np.ndarray) -> np.ndarray:
    """The exact inverse of a square Fraction matrix."""
    n = _check_square(a)
    eye = np.empty((n, n), dtype=object)
    for i in range(n):
        for j in range(n):
            eye[i, j] = Fraction(int(i == j))
    return fr_solve(a, eye)


def fr_sum(values: Iterable[Fraction]) -> Fraction:
    """Exact sum (``sum`` starting from ``Fraction(0)``)."""
    total = Fraction(0)
    for v in values:
        total += v
    return total


class StableRng:
    """A small seeded generator (SplitMix64) whose stream never changes, unlike numpy's.

    The vectors are regenerated byte for byte by a test, so the random models and rollouts must
    not depend on the numpy version (``numpy.random.Generator`` streams may change between
    releases). SplitMix64 (Steele, Lea and Flood, 2014) is fixed by its definition; the first
    outputs for the seed 1234567 are those of its reference implementation:

    >>> rng = StableRng(1234567)
    >>> [rng.next_u64() for _ in range(3)]
    [6457827717110365317, 3203168211198807973, 9817491932198370423]
    """

    _MASK = (1 << 64) - 1

    def __init__(self, seed: int) -> None:
        self.state = seed & self._MASK

    def next_u64(self) -> int:
        self.state = (self.state + 0x9E3779B97F4A7C15) & self._MASK
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & self._MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & self._MASK
        return z ^ (z >> 31)

    def integers(self, low: int, high: int) -> int:
        """A uniform integer in ``[low, high)`` (rejection sampling, no modulo bias)."""
        span = high - low
        if span <= 0:
            raise ValueError(f"empty range [{low}, {high})")
        limit = (1 << 64) - (1 << 64) % span
        while True:
            x = self.next_u64()
            if x < limit:
                return low + x % span

    def random(self) -> float:
        """A uniform float in ``[0, 1)`` with 53 random bits."""
        return (self.next_u64() >> 11) / float(1 << 53)

    def choice(self, items: Sequence) -> object:
        return items[self.integers(0, len(items))]

    def sample(self, items: Sequence, k: int) -> list:
        """``k`` distinct items in random order (partial Fisher-Yates)."""
        pool = list(items)
        if not 0 <= k <= len(pool):
            raise ValueError(f"cannot draw {k} of {len(pool)} items")
        for i in range(k):
            j = self.integers(i, len(pool))
            pool[i], pool[j] = pool[j], pool[i]
        return pool[:k]

"""Tolerances of the conformance cases, and where they come from.

A case passes when every compared entry satisfies ``|got - expected| <= atol + rtol * |expected|``
(bool outputs must match exactly). The expected values are exact (or correct to 40 digits), so a
tolerance only has to cover the round-off of a correct float64 (or float32) implementation and
the stopping tolerance of a correct solver.

* Core functions (``CORE_*``): the inputs are ``O(1)`` numbers (``|x| <= 4``) and rollouts have
  ``T <= 12`` steps, so an output is a sum of at most ``T`` terms with at most ``T + 3`` rounded
  factors each, about ``200`` rounded operations; a correct float64 implementation is within
  ``200 * 2^-53 ≈ 2.2e-14`` relative of the exact value. ``1e-12`` (absolute and relative) leaves
  a margin of about 45, and the planted bugs of the mutation tests change outputs by ``1e-3`` or
  more. For float32 (``check --float32``) the same count with ``2^-24`` gives ``1.2e-5``, and
  rounding the inputs to float32 is amplified by at most ``1/(1 - gamma) <= 100`` (Eq. 14), hence
  ``1e-4``.
* Exact tabular quantities (``tabular_atol``): values of linear systems ``(I - gamma M) x = b``
  with ``||M||_inf <= 1``; the condition number is at most ``(1 + gamma)/(1 - gamma)`` and the
  solution is bounded by ``scale/(1 - gamma)``, so backward-stable solvers are within about
  ``S * eps * scale / (1 - gamma)^2``. The tolerance is ``64 * S * eps * scale / (1 - gamma)^2``
  with ``eps = 2^-52`` and ``scale = max(1, max |r|)`` (1 for the CDF, ``A_F`` and distributions):
  the bound ``proofs_check`` uses for its exact checks (``roundoff_tol``). Bool outputs (reachable
  sets, regions) must be exact.
* Optimal values of Problems (7), (8), (10) and the FPI limit (``program_atol``): a solver that
  stops within a relative ``1e-9`` of the value scale ``scale/(1 - gamma)`` (an LP's feasibility
  tolerance, a value iteration's stopping rule) errs by at most that; the tolerance is ten times
  it, ``1e-8 * scale/(1 - gamma)``.
* Problem (11) (``program_11_tolerance``): a convex program with exponential-cone (KL)
  constraints that a port solves with an interior-point (or other conic) solver. The expected
  values are exact (40 digits, certified by the dual function), so the tolerance is the error of
  a correct solve that stops with every residual below ``tau = 1e-8`` (``PROGRAM_11_SOLVER_TOL``:
  Clarabel's, ECOS's and MOSEK's default gap and feasibility tolerances). To first order the
  optimum ``v`` moves by the duality gap, at most ``tau (1 + |v|)`` (absolute or relative);
  by ``lambda_r tau`` for a KL budget ``r`` (inside, outside) exceeded by ``tau``, where the
  multiplier ``lambda_r = dv/d(budget_r)`` is known exactly from the closed form; and by
  ``G tau`` for simplex rows off by ``tau``, with ``G = sum_x max_u |g(x, u)|`` the objective's
  coefficients. The tolerance is ``PROGRAM_11_MARGIN = 10`` times that bound,
  ``atol = 10 tau (1 + |v| + lambda_in + lambda_out + G)``, with no relative part: on the
  vectors Clarabel's default solve (fpo-ref's) errs by at most 1.05 times the bound (its
  residuals are scaled), and the tolerance is at most ``1.3e-4 |v|``, so a relative error of
  1e-3 (let alone 1%) fails every case with ``v != 0``. The tolerance it replaces (``1e-6
  scale/(1 - gamma)`` plus ``1e-6`` relative, suite v1) admitted 1.2% on one case.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import Any

__all__ = [
    "CORE_FLOAT32",
    "CORE_FLOAT64",
    "EXACT",
    "PROGRAM_11_MARGIN",
    "PROGRAM_11_SOLVER_TOL",
    "core_tolerance",
    "program_11_tolerance",
    "program_tolerance",
    "tabular_tolerance",
]

#: float64 round-off of the core functions (see the module docstring).
CORE_FLOAT64 = {"atol": 1e-12, "rtol": 1e-12}
#: float32 round-off of the core functions, input rounding amplified by 1/(1 - gamma) <= 100.
CORE_FLOAT32 = {"atol": 1e-4, "rtol": 1e-4}
#: Bool outputs compare exactly.
EXACT = {"atol": 0.0, "rtol": 0.0}
#: Residual tolerance of a correct solve of Problem (11): gap, KL budgets and simplex rows (Clarabel's,
#: ECOS's and MOSEK's defaults are 1e-8).
PROGRAM_11_SOLVER_TOL = 1e-8
#: Margin over the first-order error bound of such a solve; Clarabel's default solve reaches 1.05
#: times the bound on the committed cases, so the margin leaves it at about a tenth of the tolerance.
PROGRAM_11_MARGIN = 10.0

_EPS64 = 2.0**-52


def _scale(scale: Fraction | float) -> float:
    return max(1.0, float(abs(scale)))


def tabular_tolerance(n_states: int, gamma: Fraction | float, scale: Fraction | float = 1) -> dict:
    """``64 * S * eps * scale / (1 - gamma)^2`` absolute, no relative part."""
    atol = 64 * n_states * _EPS64 * _scale(scale) / (1 - float(gamma)) ** 2
    return {"float64": {"atol": float(f"{atol:.3g}"), "rtol": 0.0}}


def program_tolerance(gamma: Fraction | float, scale: Fraction | float = 1) -> dict:
    """``1e-8 * scale / (1 - gamma)`` absolute, for the optima of Problems (7), (8), (10)."""
    atol = 1e-8 * _scale(scale) / (1 - float(gamma))
    return {"float64": {"atol": float(f"{atol:.3g}"), "rtol": 0.0}}


def program_11_tolerance(value: Any, multipliers: Sequence[Any], coefficient_sum: Any) -> dict:
    """``10 * 1e-8 * (1 + |v| + lambda_in + lambda_out + G)`` absolute, no relative part, for the
    optimum ``v`` of Problem (11) with KL multipliers ``multipliers`` and coefficient sum ``G``."""
    lams = [float(lam) for lam in multipliers]
    if len(lams) != 2 or any(not lam >= 0 for lam in lams):
        raise ValueError(f"multipliers must be the two nonnegative KL multipliers, got {multipliers!r}")
    if not float(coefficient_sum) >= 0:
        raise ValueError(f"coefficient_sum must be nonnegative, got {coefficient_sum!r}")
    bound = PROGRAM_11_SOLVER_TOL * (1 + abs(float(value)) + sum(lams) + float(coefficient_sum))
    return {"float64": {"atol": float(f"{PROGRAM_11_MARGIN * bound:.3g}"), "rtol": 0.0}}


def core_tolerance() -> dict:
    """The core tolerances for float64 and float32 (``check --float32``)."""
    return {"float64": dict(CORE_FLOAT64), "float32": dict(CORE_FLOAT32)}

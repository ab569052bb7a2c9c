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
* Problem (11) (``PROGRAM_11_*``): a convex program with exponential-cone (KL) constraints, solved
  by an interior-point method to a relative gap of ``1e-8`` (Clarabel's default), at a point whose
  KL budget may be exceeded by up to ``1e-8``; the objective moves by at most about the square
  root of a budget violation times the advantage scale, so ``1e-6 * scale/(1 - gamma)`` absolute
  and ``1e-6`` relative.
"""

from __future__ import annotations

from fractions import Fraction

__all__ = [
    "CORE_FLOAT32",
    "CORE_FLOAT64",
    "EXACT",
    "PROGRAM_11_RTOL",
    "PROGRAM_11_SCALE",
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
#: Relative accuracy of a correct solver of Problem (11) (Clarabel's default gap 1e-8, x100).
PROGRAM_11_RTOL = 1e-6
#: Absolute accuracy of Problem (11), in units of scale/(1 - gamma).
PROGRAM_11_SCALE = 1e-6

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


def program_11_tolerance(gamma: Fraction | float, scale: Fraction | float = 1) -> dict:
    """``1e-6 * scale / (1 - gamma)`` absolute plus ``1e-6`` relative, for Problem (11)."""
    atol = PROGRAM_11_SCALE * _scale(scale) / (1 - float(gamma))
    return {"float64": {"atol": float(f"{atol:.3g}"), "rtol": PROGRAM_11_RTOL}}


def core_tolerance() -> dict:
    """The core tolerances for float64 and float32 (``check --float32``)."""
    return {"float64": dict(CORE_FLOAT64), "float32": dict(CORE_FLOAT32)}

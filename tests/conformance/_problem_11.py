"""Problem (11) on given constants written out literally in cvxpy, for the tests of the suite.

This is a second formulation, independent of the exact closed form of
:mod:`fpo_ref.conformance.exact_tabular` (tilt and bisection in Decimal) and of fpo-ref's
``trust_region_program``: every variable ``pi(u|x)`` with ``d(x) > 0`` and ``pi_k(u|x) > 0`` is
kept, the simplex rows, both KL budgets and the positive-part constraint are constraints of the
program. The switches plant the mistakes a port may make (the positive part dropped, the
constraint dropped, a strict region ``f < 0``, ``d`` in place of ``d_0`` in the objective).
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

#: Clarabel's tolerances for a tight solve: 1e-10 on the gap and the residuals (the default 1e-8
#: is what the vectors' tolerances assume; 1e-10 leaves the tight solve 100 times inside them).
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def literal_problem_11(f, adv_r, adv_f, d, d_0, pi_k, gamma, delta, *, positive_part=True, constraint=True,
                       strict_region=False, d_in_objective=False, solver_options=None) -> float:
    """The optimal value of Problem (11) on its constants (see the module docstring)."""
    inside = f < 0 if strict_region else f <= 0
    rows, cols = np.nonzero((d[:, None] > 0) & (pi_k > 0))
    p = cp.Variable(rows.size, nonneg=True)
    arg = f[:, None] + adv_f / (1 - gamma)
    kappa = np.where(inside[:, None], d[:, None] * (np.maximum(arg, 0.0) if positive_part else arg), 0.0)
    w_out = d if d_in_objective else d_0
    g = np.where(inside, d, 0.0)[:, None] * adv_r - np.where(~inside, w_out, 0.0)[:, None] * adv_f
    constraints = [cp.sum(p[rows == x]) == 1 for x in np.unique(rows)]
    kl = cp.rel_entr(p, pi_k[rows, cols])
    for region in (inside, ~inside):
        weights = np.where(region[rows], d[rows], 0.0)
        if weights.any():
            constraints.append(weights @ kl <= delta / 2)
    k = kappa[rows, cols]
    if constraint and positive_part and (k > 0).any():
        # sum kappa pi <= 0 with kappa >= 0 and pi >= 0, written as the equalities it amounts to
        # (the inequality itself has no interior, which interior-point solvers need).
        constraints.append(p[k > 0] == 0)
    elif constraint and not positive_part:
        constraints.append(k @ p <= 0)
    prob = cp.Problem(cp.Maximize(g[rows, cols] @ p), constraints)
    prob.solve(solver="CLARABEL", **(solver_options or {}))
    if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise RuntimeError(f"the literal Problem (11) returned {prob.status}")
    return float(prob.value)

r"""Corollary 2 (Sec. 4.3, Appendix A.3): the solution of Problem (11) enhances feasibility and
does not lose much value.

With ``pi_{k+1}`` the solution of (11) for step size ``delta``, ``R = X^{pi_k}`` and

``eps_F = max_x |E_{u~pi_{k+1}} A_F^{pi_k}(x, u)|``, ``eps = max_x |E_{u~pi_{k+1}} A^{pi_k}(x, u)|``
(maxima over all states),

* (12a) ``E_{d_init}[1_R F^{pi_{k+1}}] <= sqrt(delta) gamma eps_F / (1 - gamma)^2``;
* (12b) ``E_{d_init}[1_{not R} (F^{pi_{k+1}} - F^{pi_k})] <= sqrt(delta) gamma eps_F / (1 - gamma)^2``;
* (13)  ``E_{d_init}[1_R (V^{pi_{k+1}} - V^{pi_k})] >= -sqrt(delta) gamma eps / (1 - gamma)^2``.

The proof of (13) ends with ``eps_F`` where the statement has ``eps``; both readings are tested.
The printed proof has false intermediate steps (``test_appendix_a3_steps.py``, docs/findings.md), so
the three inequalities are tested here on their own, and so are the pointwise facts that make
them hold for an exact optimum of (11) (labelled "beyond the paper"): at every visited state the
KL term forces ``supp pi_{k+1} ⊆ supp pi_k``, so ``pi_{k+1}`` never reaches a state ``pi_k`` does not
reach from ``X_init``; the positive-part constraint keeps ``X^{pi_k}`` closed under ``pi_{k+1}``; and
the per-state Lagrangian of (11) gives ``E_{pi_{k+1}} A^{pi_k} >= 0`` on the visited part of the
region and ``E_{pi_{k+1}} A_F^{pi_k} <= 0`` on the visited prefix outside it. Hence
``F^{pi_{k+1}} = 0`` on ``X^{pi_k}``, ``F^{pi_{k+1}} <= F^{pi_k}`` on ``X_init`` and
``V^{pi_{k+1}} >= V^{pi_k}`` on ``X_init ∩ X^{pi_k}``: (12a), (12b) and (13) hold with left-hand
sides ``= 0``, ``<= 0`` and ``>= 0``.

Quantities are evaluated exactly (dense solves, ``reference_b.ref_*``) at the policy returned by
:func:`fpo_ref.tabular.trust_region_step` (Clarabel, default tolerances 1e-8). Tolerances: the
returned policy may exceed a KL budget by up to ``CLARABEL_TOL`` (which moves ``sqrt(delta/4)`` by
at most ``sqrt(delta/4 + CLARABEL_TOL/2) - sqrt(delta/4)``) and is optimal to ``CLARABEL_TOL``
per unit of the coefficients, amplified by ``1/(1 - gamma)`` in values (``cvx_tol``).
Each example solves (11) for the four step sizes 1e-3, 1e-2, 0.1, 0.5 (S <= 5, A <= 3); 200
examples, the ``ci`` default.
"""

from __future__ import annotations

import numpy as np
from hypothesis import example, given

from proofs_check.ledger import check_le
from proofs_check.reference_b import ref_P, ref_reach, roundoff_tol
from proofs_check.test_appendix_a3_steps import (
    CLARABEL_TOL,
    EX_OUTSIDE_START,
    EX_SHIFT,
    EX_VALUE,
    adv_scale,
    cases,
    cvx_tol,
    solved_steps,
)


@example(case=EX_VALUE)
@example(case=EX_OUTSIDE_START)
@example(case=EX_SHIFT)
@given(case=cases)
def test_corollary2(case):
    """(12a), (12b), (13) (both readings of its constant) and their pointwise strengthening."""
    mdp, pi_k = case
    _, k, steps = solved_steps(mdp, pi_k)
    gamma, d, R = k.gamma, k.d_init, k.region
    init = d > 0
    scale = adv_scale(k)
    exact = roundoff_tol(gamma)
    for s in steps:
        what = f"delta={s.delta}"
        root = np.sqrt(s.delta) * gamma / (1.0 - gamma) ** 2
        # KL overshoot allowance on the final sqrt(delta/4) step, times the step's constant.
        kl_slack = 2.0 * (np.sqrt(s.delta / 4.0 + CLARABEL_TOL / 2.0) - np.sqrt(s.delta / 4.0))
        tol_f = cvx_tol(gamma) + s.c_f(k) * kl_slack + exact
        tol_v = cvx_tol(gamma, scale) + s.c(k) * kl_slack + roundoff_tol(gamma, scale)
        lhs_12a = float(d @ (R * s.f_next))
        lhs_12b = float(d @ (~R * (s.f_next - k.f)))
        lhs_13 = float(d @ (R * (s.v_next - k.v)))
        check_le("Eq. (12a)", lhs_12a, root * s.eps_f, tol_f, what)
        check_le("Eq. (12b)", lhs_12b, root * s.eps_f, tol_f, what)
        check_le("Eq. (13)", -root * s.eps, lhs_13, tol_v, what)
        check_le("Eq. (13) with eps_F (proof's reading)", -root * s.eps_f, lhs_13, tol_v, what)
        # Beyond the paper: the pointwise facts behind the three bounds.
        visited = k.visited
        new_support = visited[:, None] & (s.pi > 0) & (k.pi_k == 0)
        check_le("Corollary 2 (beyond the paper): supp pi_{k+1} ⊆ supp pi_k on R^{pi_k}(X_init)",
                 int(new_support.sum()), 0, 0.0, what)
        reach_next = ref_reach(ref_P(mdp), s.pi, init)
        check_le("Corollary 2 (beyond the paper): R^{pi_{k+1}}(X_init) ⊆ R^{pi_k}(X_init)",
                 int(np.sum(reach_next & ~visited)), 0, 0.0, what)
        check_le("Corollary 2 (beyond the paper): F^{pi_{k+1}} = 0 on X^{pi_k}", s.f_next[R],
                 np.zeros(int(R.sum())), exact, what)
        check_le("Corollary 2 (beyond the paper): F^{pi_{k+1}} <= F^{pi_k} on X_init", s.f_next[init],
                 k.f[init], cvx_tol(gamma) + exact, what)
        inside = init & R
        check_le("Corollary 2 (beyond the paper): V^{pi_{k+1}} >= V^{pi_k} on X_init ∩ X^{pi_k}",
                 k.v[inside], s.v_next[inside], cvx_tol(gamma, scale) + roundoff_tol(gamma, scale), what)

r"""Corollary 1 (Sec. 4.1): an optimal solution of Problem (10) is optimal for (7) and (8).

Problem (10) is ``max E_{d_init}[1_I V^pi - 1_O F^pi]`` under the shared constraint
``E_{d_init}[1_I F^pi] <= 0`` (``I = X_init ∩ X^{pi_k}``, ``O = X_init \ X^{pi_k}``). Its
objective is (7)'s minus (8)'s, so its optimum is at most ``opt_7 - opt_8``; Theorem 1 says the
bound is attained (by Eq. (9)), and then any ``pi`` with ``obj_10(pi) = opt_7 - opt_8`` has
``obj_7(pi) = opt_7`` and ``obj_8(pi) = opt_8`` (each part is bounded by its own optimum).

Checked independently of ``fpo_ref.tabular.programs``:

* brute force on tiny models (``S <= 5``, ``A <= 3``; why deterministic policies suffice is argued
  in ``test_theorem1.py``): the best feasible deterministic policy for (10) reaches
  ``opt_7 - opt_8`` (so (7) and (8) have a shared deterministic solution, Theorem 1's existence
  claim, independent of the package), every feasible deterministic policy optimal for (10) is
  optimal for (7) and for (8), and ``pi_{k+1}`` of Eq. (9) is optimal for (10);
* value iteration on the full strategy sizes: ``obj_10(pi_{k+1}) = opt_7 - opt_8`` with the
  optima from ``V*_M`` and ``F*``.

Both ``unvisited`` modes of :func:`fpo_ref.tabular.region_wise_step` are checked.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given

from fpo_ref.tabular import region_wise_step
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_b import (
    LP_TOL,
    VI_TOL,
    mdp_and_policy,
    ref_cdf,
    ref_deterministic_policies,
    ref_evaluate_batch,
    ref_feasible_region,
    ref_optima_vi,
    ref_P,
    ref_value,
    region_weights,
    roundoff_tol,
)


def _objective_10(mdp, pi, P, mu_i, mu_o) -> float:
    return float(mu_i @ ref_value(mdp, pi, P) - mu_o @ ref_cdf(mdp, pi, P))


@given(case=mdp_and_policy(max_states=5, max_actions=3))
def test_corollary1_brute_force(case):
    """Optima of (10) over deterministic policies solve (7) and (8); Eq. (9) solves (10)."""
    mdp, pi_k = case
    P = ref_P(mdp)
    region_k, mu_i, mu_o = region_weights(mdp, pi_k, P)
    init_k = mdp.init_support & region_k
    pis = ref_deterministic_policies(mdp.n_states, mdp.n_actions)
    v, f, feasible = ref_evaluate_batch(mdp, pis, P)
    ok = np.all(feasible[:, init_k], axis=1)
    obj7, obj8 = v[ok] @ mu_i, f[ok] @ mu_o
    obj10 = obj7 - obj8
    opt7, opt8, opt10 = float(obj7.max()), float(obj8.min()), float(obj10.max())
    exact = roundoff_tol(mdp.gamma)  # all numbers here are exact dense evaluations
    check_close("Corollary 1 (shared deterministic solution exists)", opt10, opt7 - opt8, exact)
    best = obj10 >= opt10 - exact
    check_le("Corollary 1 (optimum of 10 is optimal for 7)", opt7 - obj7[best], 0.0, 2 * exact)
    check_le("Corollary 1 (optimum of 10 is optimal for 8)", obj8[best] - opt8, 0.0, 2 * exact)
    for unvisited in ("keep", "optimal"):
        pi = region_wise_step(mdp, pi_k, unvisited=unvisited).policy
        what = f"unvisited={unvisited}"
        lost = int(np.sum(init_k & ~ref_feasible_region(mdp, pi, P)))
        check_le("Corollary 1 (Eq. 9 feasible for 10)", lost, 0, 0.0, what)
        check_close("Corollary 1 (Eq. 9 optimal for 10)", _objective_10(mdp, pi, P, mu_i, mu_o),
                    opt7 - opt8, LP_TOL + exact, what)


@given(case=mdp_and_policy())
def test_corollary1_value_iteration(case):
    """``obj_10(pi_{k+1}) = opt_7 - opt_8`` with the optima from value iteration."""
    mdp, pi_k = case
    P = ref_P(mdp)
    _region_k, mu_i, mu_o, _m, opt7, opt8 = ref_optima_vi(mdp, pi_k, P)
    for unvisited in ("keep", "optimal"):
        pi = region_wise_step(mdp, pi_k, unvisited=unvisited).policy
        check_close("Corollary 1 (Eq. 9 optimal for 10)", _objective_10(mdp, pi, P, mu_i, mu_o),
                    opt7 - opt8, LP_TOL + 2 * VI_TOL + roundoff_tol(mdp.gamma),
                    f"value iteration, unvisited={unvisited}")

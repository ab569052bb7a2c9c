r"""Theorem 1 (Sec. 4.1, Appendix A.1): ``pi_{k+1}`` of Eq. (9) solves Problems (7) and (8).

Claim. With ``I = X_init ∩ X^{pi_k}`` and ``O = X_init \ X^{pi_k}``, the policy of Eq. (9)
(``pi_in`` on ``R^{pi_in}(I)``, ``pi_out`` elsewhere) satisfies the shared constraint
``E_{d_init}[1[F^{pi_k} <= 0] F^{pi_{k+1}}] <= 0`` and attains the optimum of Problem (7)
(``max E_{d_init}[1_I V^pi]``) and of Problem (8) (``min E_{d_init}[1_O F^pi]``).

The optima are computed here independently of ``fpo_ref.tabular.programs`` in two ways.

(a) Brute force over the ``A^S`` deterministic stationary policies of tiny models (``S <= 5``,
    ``A <= 3``), each evaluated by dense linear solves, with the constraint decided on supports.
    Why deterministic policies suffice:

    * Problem (7). The constraint says ``F^pi = 0`` on ``I``, i.e. ``R^pi(I) ⊆ X^pi ⊆ M`` with
      ``M`` the maximal feasible region. At every state of ``R^pi(I)`` the actions in
      ``supp pi`` have all successors in ``R^pi(I) ⊆ M``, so ``pi`` restricted to ``R^pi(I)`` is a
      policy of the *safe-restricted MDP* (states ``M``, actions whose successors all lie in
      ``M``), with the same values on ``I``. Conversely every policy of the restricted MDP is
      feasible. The restricted MDP is an ordinary discounted MDP, so a deterministic stationary
      policy is optimal from every state at once; extended arbitrarily outside ``M`` it is a
      feasible deterministic policy of the full model attaining the optimum.
    * Problem (8). Minimising ``F`` is a discounted MDP (cost 1 at the first violation, then
      stop), so a deterministic ``pi*`` attains ``F* = min_pi F^pi`` at every state; ``F* = 0``
      on ``M ⊇ I``, so ``pi*`` is feasible and attains the constrained optimum.
    * Problem (10). Its optimum is at most (7)'s optimum minus (8)'s (the objective is the
      difference of the two objectives under the same constraint); the best feasible
      deterministic policy is a lower bound. Both are computed, and the test asserts that the
      policy of Eq. (9) reaches the upper bound, which makes it optimal for (10) whatever the
      optimum over stochastic policies is (Corollary 1 is tested in ``test_corollary1.py``).

(b) Value iteration on the safe-restricted MDP for (7), ``V*_M``, and min-CDF value iteration
    ``F*(x) = c(x) + (1 - c(x)) gamma min_u E[F*(x')]`` for (8), on the full strategy sizes:
    the optima are ``sum_I d_init V*_M`` and ``sum_O d_init F*``.

Both ``unvisited`` modes of :func:`fpo_ref.tabular.region_wise_step` are checked.

The dense reference computations (``ref_*``), the tolerances and the strategy ``mdp_and_policy``
used here come from :mod:`proofs_check.reference_b`, shared with the other "B" modules
(Corollaries 1-2, Appendix A.1/A.3 steps, FPI).
"""

from __future__ import annotations

import numpy as np
from hypothesis import given

from fpo_ref.tabular import FiniteMDP, region_wise_step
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

# ---------------------------------------------------------------------------------------------
# The checks
# ---------------------------------------------------------------------------------------------


def _check_step_against(mdp: FiniteMDP, pi_k: np.ndarray, opt7: float, opt8: float, P: np.ndarray,
                        how: str) -> None:
    gamma = mdp.gamma
    region_k, mu_i, mu_o = region_weights(mdp, pi_k, P)
    tol = LP_TOL + VI_TOL + roundoff_tol(gamma)
    for unvisited in ("keep", "optimal"):
        step = region_wise_step(mdp, pi_k, unvisited=unvisited)
        pi = step.policy
        v, f, region_next = ref_value(mdp, pi, P), ref_cdf(mdp, pi, P), ref_feasible_region(mdp, pi, P)
        what = f"{how}, unvisited={unvisited}"
        # The shared constraint, exactly on supports and as the expectation of the CDF.
        n_lost = int(np.sum(mdp.init_support & region_k & ~region_next))
        check_le("Theorem 1 (constraint)", n_lost, 0, 0.0, what + ": states of X_init ∩ X^{pi_k} lost")
        check_le("Theorem 1 (constraint)", float(mu_i @ f), 0.0, roundoff_tol(gamma), what)
        check_close("Theorem 1 (optimal for 7)", float(mu_i @ v), opt7, tol, what)
        check_close("Theorem 1 (optimal for 8)", float(mu_o @ f), opt8, tol, what)


@given(case=mdp_and_policy(max_states=5, max_actions=3))
def test_theorem1_against_brute_force(case):
    """Eq. (9) attains the optima of (7) and (8) over all deterministic policies (S<=5, A<=3)."""
    mdp, pi_k = case
    P = ref_P(mdp)
    _, mu_i, mu_o = region_weights(mdp, pi_k, P)
    init_k = mdp.init_support & ref_feasible_region(mdp, pi_k, P)
    pis = ref_deterministic_policies(mdp.n_states, mdp.n_actions)
    v, f, feasible = ref_evaluate_batch(mdp, pis, P)
    ok = np.all(feasible[:, init_k], axis=1)
    assert ok.any(), "the maximal feasible region contains I, so some deterministic policy is feasible"
    opt7 = float(np.max(v[ok] @ mu_i))
    opt8 = float(np.min(f[ok] @ mu_o))
    _check_step_against(mdp, pi_k, opt7, opt8, P, "brute force")


@given(case=mdp_and_policy())
def test_theorem1_against_value_iteration(case):
    """Eq. (9) attains (7)'s optimum ``sum_I d_init V*_M`` and (8)'s ``sum_O d_init F*``."""
    mdp, pi_k = case
    P = ref_P(mdp)
    region_k, _mu_i, _mu_o, m, opt7, opt8 = ref_optima_vi(mdp, pi_k, P)
    assert np.all(m[region_k]), "every feasible region lies in the maximal one"
    _check_step_against(mdp, pi_k, opt7, opt8, P, "value iteration")

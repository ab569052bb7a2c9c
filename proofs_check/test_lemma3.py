"""Lemma 3 (App. A.2, l. 683): CDF equivalence, ``F~^pi(x) = F^pi(x)`` for every policy and state.

Independent computation: both CDFs by this module's closed form ``(I - gamma diag(1 - c) P_pi)^{-1}
c``, once with ``P`` and once with ``P~`` built here from Definition 5, and, as a second
formulation, by the full-chain value of the first-violation reward in ``M~``: in ``M~`` a violating
state is absorbing, so ``gamma^N = (1 - gamma) sum_{t >= N} gamma^t`` and ``F~^pi = (1 - gamma)
(I - gamma P~_pi)^{-1} c`` (the discounted time spent in the absorbing violating states). The
package's ``cdf`` on ``absorbing_mdp(mdp)`` must agree.
"""

from __future__ import annotations

from hypothesis import given

from fpo_ref.tabular import absorbing_mdp, cdf
from proofs_check.ledger import check_close
from proofs_check.reference_a import (
    dense_model,
    mdp_and_policy,
    ref_absorbing_P,
    ref_cdf,
    ref_policy_matrix,
    ref_resolvent,
    roundoff_tol,
)


@given(mdp_and_policy())
def test_lemma3_cdf_equivalence(case):
    """Lemma 3 at every state, for every policy kind."""
    mdp, pi = case
    P, c, gamma = dense_model(mdp)
    P_abs = ref_absorbing_P(P, c)
    tol = roundoff_tol(gamma, mdp.n_states)
    F = ref_cdf(P, c, gamma, pi)
    F_abs = ref_cdf(P_abs, c, gamma, pi)
    check_close("Lemma 3", F_abs, F, tol)
    occupancy = (1.0 - gamma) * ref_resolvent(ref_policy_matrix(P_abs, pi), gamma) @ c
    check_close("Lemma 3 (F~ as discounted occupancy of absorbing violations)", occupancy, F, tol)
    check_close(
        "Lemma 3 (with fpo_ref cdf and absorbing_mdp)", cdf(absorbing_mdp(mdp), pi), cdf(mdp, pi), tol
    )

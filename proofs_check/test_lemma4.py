"""Lemma 4 (App. A.2, l. 745): feasibility advantage equivalence, ``A~_F^pi(x, u) = A_F^pi(x, u)``.

For every policy, state and action. Independent computation: each side uses its own MDP's CDF
(``F~`` solved in ``M~``, ``F`` in ``M``, closed forms of this module) and its own transition kernel in
Theorem 2's definition ``A_F(x, u) = E_{x' ~ P(.|x,u)}[c(x) + (1 - c(x)) gamma F(x') - F(x)]``. The
package's ``feasibility_advantage`` on ``absorbing_mdp(mdp)`` must agree.
"""

from __future__ import annotations

from hypothesis import given

from fpo_ref.tabular import absorbing_mdp, feasibility_advantage
from proofs_check.ledger import check_close
from proofs_check.reference_a import (
    dense_model,
    mdp_and_policy,
    ref_absorbing_P,
    ref_cdf,
    ref_feasibility_advantage,
    roundoff_tol,
)


@given(mdp_and_policy())
def test_lemma4_feasibility_advantage_equivalence(case):
    """Lemma 4 at every state-action pair, for every policy kind."""
    mdp, pi = case
    P, c, gamma = dense_model(mdp)
    P_abs = ref_absorbing_P(P, c)
    tol = roundoff_tol(gamma, mdp.n_states)
    A = ref_feasibility_advantage(P, c, gamma, ref_cdf(P, c, gamma, pi))
    A_abs = ref_feasibility_advantage(P_abs, c, gamma, ref_cdf(P_abs, c, gamma, pi))
    check_close("Lemma 4", A_abs, A, tol)
    check_close(
        "Lemma 4 (with fpo_ref feasibility_advantage)", feasibility_advantage(absorbing_mdp(mdp), pi), A, tol
    )

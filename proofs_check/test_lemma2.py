"""Lemma 2 (App. A.2, l. 656): the difference lemma in the constraint-absorbing MDP, without the product.

    In a constraint-absorbing MDP M~, for any policies pi~ and pi, and any state x,
    F~^{pi~}(x) - F~^pi(x) = E_{tau ~ (pi~, P~)}[ sum_t gamma^t A~_F^pi(x_t, u_t) | x_0 = x ].

Independent computation. ``P~`` is built here from Definition 5 (l. 652): violating states
self-loop under every action; ``fpo_ref.tabular.absorbing_mdp`` must produce the same array. The
CDFs ``F~`` and the advantage ``A~_F`` are computed *in* ``M~`` (closed form ``(I - gamma diag(1-c)
P~_pi)^{-1} c`` and Theorem 2's definition with ``P~``), and the right-hand side is the resolvent of
the full (not killed) chain ``(I - gamma P~_{pi~})^{-1}`` applied to ``a(x) = sum_u pi~(u|x)
A~_F^pi(x, u)``.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given

from fpo_ref.tabular import absorbing_mdp
from proofs_check.ledger import check_close
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    ref_absorbing_P,
    ref_cdf,
    ref_feasibility_advantage,
    ref_policy_matrix,
    ref_resolvent,
    roundoff_tol,
)


@given(mdp_and_pair())
def test_lemma2_difference_in_the_absorbing_mdp(case):
    """Lemma 2 at every state, for near and far policy pairs."""
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    P_abs = ref_absorbing_P(P, c)
    check_close("Definition 5 (fpo_ref absorbing_mdp = P~)", absorbing_mdp(mdp).dense_P(), P_abs, 0.0)
    tol = roundoff_tol(gamma, mdp.n_states)
    F_abs = ref_cdf(P_abs, c, gamma, pair.pi)
    F_abs_tilde = ref_cdf(P_abs, c, gamma, pair.pi_tilde)
    A_abs = ref_feasibility_advantage(P_abs, c, gamma, F_abs)
    a = np.einsum("xu,xu->x", pair.pi_tilde, A_abs)
    rhs = ref_resolvent(ref_policy_matrix(P_abs, pair.pi_tilde), gamma) @ a
    check_close("Lemma 2", F_abs_tilde - F_abs, rhs, tol)

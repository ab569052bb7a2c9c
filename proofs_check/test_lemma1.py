"""Lemma 1 (App. A.2, l. 623): the CDF difference lemma.

    For any policies pi~ and pi, and for any state x,
    F^{pi~}(x) - F^pi(x) = E_{tau ~ pi~}[ sum_t gamma^t prod_{s<t} (1 - c_s) A_F^pi(x_t, u_t) | x_0 = x ].

Independent computation. With ``K~ = diag(1 - c) P_{pi~}`` (the chain killed on leaving a violating
state) ``E[prod_{s<t} (1 - c_s) g(x_t, u_t)] = (K~^t a)(x)`` for ``a(x) = sum_u pi~(u|x) g(x, u)``,
so the right-hand side is the killed-chain resolvent ``(I - gamma K~)^{-1} a`` applied to the
``pi~``-average of ``A_F^pi``; it is also evaluated as the series ``sum_{t<H} gamma^t K~^t a`` with
the tail bounded by ``gamma^H max|a| / (1 - gamma)``. ``F`` on both sides is this module's closed form
``(I - gamma K)^{-1} c`` (l. 626), and ``A_F`` the definition of Theorem 2 (l. 229). The
``fpo_ref.tabular`` functions ``cdf`` and ``feasibility_advantage`` are compared with these.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given

from fpo_ref.tabular import cdf, feasibility_advantage
from proofs_check.ledger import check_close
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    ref_cdf,
    ref_feasibility_advantage,
    ref_killed_matrix,
    ref_resolvent,
    roundoff_tol,
)

#: The truncated series stops at ``H`` with ``gamma^H <= SERIES_TRUNCATION``; the omitted tail is at
#: most ``gamma^H max|a| / (1 - gamma)``, added to the tolerance.
SERIES_TRUNCATION = 1e-12


def killed_series(K: np.ndarray, a: np.ndarray, gamma: float) -> tuple[np.ndarray, float]:
    """``sum_{t<H} gamma^t K^t a`` and the bound on its omitted tail."""
    horizon = int(np.ceil(np.log(SERIES_TRUNCATION) / np.log(gamma)))
    total, term = np.zeros_like(a), a.copy()
    for _ in range(horizon):
        total += term
        term = gamma * (K @ term)
    return total, gamma**horizon * float(np.max(np.abs(a), initial=0.0)) / (1.0 - gamma)


@given(mdp_and_pair())
def test_lemma1_cdf_difference(case):
    """Lemma 1 at every state, for near and far policy pairs."""
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    n = mdp.n_states
    tol = roundoff_tol(gamma, n)
    F = ref_cdf(P, c, gamma, pair.pi)
    F_tilde = ref_cdf(P, c, gamma, pair.pi_tilde)
    A_F = ref_feasibility_advantage(P, c, gamma, F)
    a = np.einsum("xu,xu->x", pair.pi_tilde, A_F)
    K_tilde = ref_killed_matrix(P, c, pair.pi_tilde)
    rhs = ref_resolvent(K_tilde, gamma) @ a
    check_close("Lemma 1", F_tilde - F, rhs, tol)
    series, tail = killed_series(K_tilde, a, gamma)
    check_close("Lemma 1 (right-hand side as a truncated series)", F_tilde - F, series, tol + tail)

    # The package's CDF and A_F are the objects of the lemma.
    check_close("Definition 4 (fpo_ref cdf = (I - gamma K)^{-1} c)", cdf(mdp, pair.pi), F, tol)
    check_close(
        "Theorem 2 (fpo_ref feasibility_advantage = definition of A_F)",
        feasibility_advantage(mdp, pair.pi),
        A_F,
        tol,
    )
    check_close("Lemma 1 (with fpo_ref cdf)", cdf(mdp, pair.pi_tilde) - cdf(mdp, pair.pi), rhs, tol)

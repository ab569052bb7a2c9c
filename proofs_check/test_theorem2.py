"""Theorem 2 (Sec. 4.2, l. 228; App. A.2, l. 918): lower and upper bounds on the CDF of a new policy.

    For any policies pi~ and pi, and any state x, with
    A_F^pi(x, u) = E_{x' ~ P(.|x,u)}[c(x) + (1 - c(x)) gamma F^pi(x') - F^pi(x)],
    L^pi_{pi~}(x) = E_{x' ~ d_0^pi(.|x), u' ~ pi~(.|x')}[A_F^pi(x', u')],
    eps^pi_{pi~} = max_x |E_{u ~ pi~(.|x)}[A_F^pi(x, u)]|,
    F^{pi~}(x) - F^pi(x) >= L(x)/(1-gamma) - 2 gamma eps/(1-gamma)^2 E_{x'~d_0^pi(.|x)}[D_TV(pi~||pi)[x']],
    F^{pi~}(x) - F^pi(x) <= L(x)/(1-gamma) + 2 gamma eps/(1-gamma)^2 E_{x'~d_0^pi(.|x)}[D_TV(pi~||pi)[x']],
    and the bounds are tight (pi~ = pi: LHS and RHS identically zero).

Checked at every state for near and far pairs with the statement's ``eps`` and ``d_0^pi``, and with
the TV expectation under ``d_0^{pi~}`` (the reading that Lemma 8's last proof line would give,
see ``test_lemma8.py``) and under the full ``d^pi`` (Eq. (22), Problem (11)). Unlike Lemma 7,
Theorem 2 states ``L`` without an importance ratio, so it needs no support condition.

Tightness. ``pi~ = pi`` must give zero on both sides. For near pairs ``pi~ = (1 - e) pi + e pi'``
the gap ``F~ - F - L / (1 - gamma)`` and the TV term ``T = 2 gamma eps E[TV] / (1 - gamma)^2`` are
both ``O(e^2)``; ``test_theorem2_tightness_for_vanishing_mixture_weight`` checks the bounds and
that the ratio ``gap / T`` (in [-1, 1] by the theorem; the slack of the upper bound is
``T (1 - ratio)``) converges as ``e -> 0``. The limits observed are reported in docs/findings.md (F-T2-1).

Independent computation: ``d_0`` by the augmented chain, ``F`` and ``A_F`` by the closed forms of
``proofs_check.reference_a``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from fpo_ref.tabular import FiniteMDP, random_mdp, random_policy
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    ref_cdf,
    ref_feasibility_advantage,
    ref_split_distributions,
    ref_state_distribution,
    ref_tv,
    roundoff_tol,
)


def theorem2_terms(mdp: FiniteMDP, pi: np.ndarray, pi_tilde: np.ndarray) -> dict[str, np.ndarray]:
    """``F~ - F``, ``L / (1 - gamma)`` and ``2 gamma eps / (1 - gamma)^2 E[TV]`` under three distributions."""
    P, c, gamma = dense_model(mdp)
    F = ref_cdf(P, c, gamma, pi)
    a_bar = np.einsum("xu,xu->x", pi_tilde, ref_feasibility_advantage(P, c, gamma, F))
    d0, _ = ref_split_distributions(P, c, gamma, pi)
    d0_tilde, _ = ref_split_distributions(P, c, gamma, pi_tilde)
    tv = ref_tv(pi_tilde, pi)
    coef = 2 * gamma * np.max(np.abs(a_bar)) / (1 - gamma) ** 2
    return {
        "diff": ref_cdf(P, c, gamma, pi_tilde) - F,
        "first_order": d0 @ a_bar / (1 - gamma),
        "tv_term": coef * (d0 @ tv),
        "tv_term_tilde": coef * (d0_tilde @ tv),
        "tv_term_full": coef * (ref_state_distribution(P, gamma, pi) @ tv),
    }


@given(mdp_and_pair())
def test_theorem2_bounds(case):
    """Both bounds at every state (statement's reading and the two alternatives), and ``pi~ = pi``."""
    mdp, pair = case
    tol = roundoff_tol(mdp.gamma, mdp.n_states, power=3)
    t = theorem2_terms(mdp, pair.pi, pair.pi_tilde)
    for key, claim in [
        ("tv_term", "Theorem 2"),
        ("tv_term_tilde", "Theorem 2 (reading: TV under d_0 of pi~)"),
        ("tv_term_full", "Theorem 2 (reading: TV under full d of pi)"),
    ]:
        check_le(f"{claim} (lower bound)", t["first_order"] - t[key], t["diff"], tol)
        check_le(f"{claim} (upper bound)", t["diff"], t["first_order"] + t[key], tol)

    same = theorem2_terms(mdp, pair.pi, pair.pi)
    check_close("Theorem 2 (tight: pi~ = pi gives LHS = 0)", same["diff"], 0.0, tol)
    check_close("Theorem 2 (tight: pi~ = pi gives L = 0)", same["first_order"], 0.0, tol)
    check_close("Theorem 2 (tight: pi~ = pi gives TV term = 0)", same["tv_term"], 0.0, 0.0)


#: Mixture weights of the tightness sweep; ``gap`` and ``T`` scale as ``e^2``, so at ``e = 1e-3``
#: both are ~1e-6 times their ``e = 1`` size, far above round-off (``roundoff_tol`` ~1e-9 at most).
MIXTURE_WEIGHTS = (1e-1, 1e-2, 1e-3)
#: ``gap / T = r_0 + O(e)``: successive ratios at ``e = 1e-2`` and ``1e-3`` differ by ``O(1e-2)``.
RATIO_CONVERGENCE_TOL = 2e-2


@pytest.mark.parametrize("seed", range(12))
def test_theorem2_tightness_for_vanishing_mixture_weight(seed):
    """Near pairs ``pi~ = (1 - e) pi + e pi'``: the bounds hold and ``gap / T`` converges as ``e -> 0``."""
    gamma = (0.5, 0.9, 0.99)[seed % 3]
    mdp = random_mdp(6, 3, seed=seed, gamma=gamma)
    pi = random_policy(6, 3, seed=100 + seed, kind="full")
    other = random_policy(6, 3, seed=200 + seed, kind="full")
    tol = roundoff_tol(gamma, 6, power=3)
    ratios = []
    for e in MIXTURE_WEIGHTS:
        t = theorem2_terms(mdp, pi, (1 - e) * pi + e * other)
        gap = t["diff"] - t["first_order"]
        check_le("Theorem 2 (near pairs: |gap| <= TV term)", np.abs(gap), t["tv_term"], tol, f"e={e}")
        active = t["tv_term"] > 0
        ratios.append(np.where(active, gap / np.where(active, t["tv_term"], 1.0), 0.0))
    check_close(
        "Theorem 2 (near pairs: gap / TV term converges as e -> 0)",
        ratios[-1],
        ratios[-2],
        RATIO_CONVERGENCE_TOL,
    )

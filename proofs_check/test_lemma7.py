"""Lemma 7 (App. A.2, l. 810): CPO-style bounds with the prefix-distribution divergence.

    For any policies pi~ and pi, and any state x, define
    L^pi_{pi~}(x) = E_{x' ~ d_0^pi(.|x), u' ~ pi(.|x')}[ pi~(u'|x') / pi(u'|x') A_F^pi(x', u') ],
    eps_F^{pi~} = max_{x'} |E_{u' ~ pi~(.|x')}[A_F^pi(x', u')]|.  Then
    F^{pi~}(x) - F^pi(x) >= 1/(1-gamma) (L(x) - 2 eps D_TV(d_0^{pi~}(.|x) || d_0^pi(.|x))),
    F^{pi~}(x) - F^pi(x) <= 1/(1-gamma) (L(x) + 2 eps D_TV(d_0^{pi~}(.|x) || d_0^pi(.|x))),
    and the bounds are tight (pi~ = pi: both sides identically zero).

``D_TV`` of the sub-probability rows ``d_0`` is ``(1/2) ||d_0^{pi~} - d_0^pi||_1`` (the proof's
choice ``p = 1``, l. 838).

The importance ratio needs ``pi(u'|x') > 0`` wherever ``pi~(u'|x') > 0`` (for ``x'`` with
``d_0^pi(x'|x) > 0``); the lemma does not say so. Where that holds the lemma is checked as stated
(``L`` in importance-ratio form). Where it fails the IS form is undefined; the proof's last step
(l. 841) really uses ``L = E_{d_0^pi, pi~}[A_F^pi]`` (the form Theorem 2 states), and the bounds
are checked with that. ``test_lemma7_importance_ratio_form_for_all_pairs`` (strict xfail) shows
that the usual numerical convention ``0 * (pi~ / 0) := 0`` (sum over ``supp pi`` only) breaks
either bound.

Independent computation: ``d_0`` by the augmented chain of ``proofs_check.reference_a``, ``F``
and ``A_F`` by its closed forms.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fpo_ref.tabular import FiniteMDP
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    ref_cdf,
    ref_feasibility_advantage,
    ref_split_distributions,
    roundoff_tol,
)
from proofs_check.strategies import PolicyPair


def lemma7_terms(mdp: FiniteMDP, pi: np.ndarray, pi_tilde: np.ndarray) -> dict[str, np.ndarray]:
    """``F~ - F``, ``L`` (direct; IS over ``supp pi``), ``eps``, ``D_TV(d_0~ || d_0)`` per start state."""
    P, c, gamma = dense_model(mdp)
    F = ref_cdf(P, c, gamma, pi)
    A_F = ref_feasibility_advantage(P, c, gamma, F)
    a_bar = np.einsum("xu,xu->x", pi_tilde, A_F)
    d0, _ = ref_split_distributions(P, c, gamma, pi)
    d0_tilde, _ = ref_split_distributions(P, c, gamma, pi_tilde)
    ratio = np.divide(pi_tilde, pi, out=np.zeros_like(pi), where=pi > 0)  # 0 * (pi~ / 0) := 0
    return {
        "diff": ref_cdf(P, c, gamma, pi_tilde) - F,
        "L_direct": d0 @ a_bar,
        "L_is": d0 @ np.einsum("xu,xu->x", pi * ratio, A_F),
        "eps": np.max(np.abs(a_bar)),
        "tv_d0": 0.5 * np.abs(d0_tilde - d0).sum(axis=1),
        "gamma": np.float64(gamma),
        # per start state: does the IS ratio exist wherever d_0^pi(.|x) puts mass?
        "abs_cont": ~((d0 > 0) & ((pi_tilde > 0) & (pi == 0)).any(axis=1)[None, :]).any(axis=1),
    }


def check_lemma7(claim: str, t: dict[str, np.ndarray], L: np.ndarray, sel: np.ndarray, tol: float) -> None:
    g = float(t["gamma"])
    lower = (L - 2 * t["eps"] * t["tv_d0"]) / (1 - g)
    upper = (L + 2 * t["eps"] * t["tv_d0"]) / (1 - g)
    check_le(f"{claim} (lower bound)", lower[sel], t["diff"][sel], tol)
    check_le(f"{claim} (upper bound)", t["diff"][sel], upper[sel], tol)


@given(mdp_and_pair(), st.booleans())
def test_lemma7_bounds(case, swap):
    """Lemma 7 at every state; ``swap`` exchanges the roles so near pairs also give ``pi~ << pi``."""
    mdp, pair = case
    pi, pi_tilde = (pair.pi_tilde, pair.pi) if swap else (pair.pi, pair.pi_tilde)
    t = lemma7_terms(mdp, pi, pi_tilde)
    tol = roundoff_tol(float(t["gamma"]), mdp.n_states, power=3)
    ac = t["abs_cont"]
    check_close(
        "Lemma 7 (IS form of L = E_{d_0^pi, pi~}[A_F], where pi~ << pi)",
        t["L_is"][ac],
        t["L_direct"][ac],
        tol,
    )
    check_lemma7("Lemma 7 (IS form of L, where pi~ << pi)", t, t["L_is"], ac, tol)
    check_lemma7("Lemma 7 (L = E_{d_0^pi, pi~}[A_F], all pairs)", t, t["L_direct"], np.ones_like(ac), tol)

    same = lemma7_terms(mdp, pi, pi)
    check_close("Lemma 7 (tight: pi~ = pi gives LHS = 0)", same["diff"], 0.0, tol)
    check_close("Lemma 7 (tight: pi~ = pi gives L = 0)", same["L_is"], 0.0, tol)
    check_close("Lemma 7 (tight: pi~ = pi gives eps * D_TV = 0)", same["eps"] * same["tv_d0"], 0.0, tol)


def _hypothesis_counterexample() -> tuple[FiniteMDP, PolicyPair]:
    """The minimal counterexample Hypothesis found (docs/findings.md, F-L7-1): the lower bound fails.

    Two states, four actions, state 0 violates; from state 1 actions 0-2 lead to the violation and
    action 3 stays; ``gamma = 1/2``; ``pi`` takes action 0, ``pi~`` is uniform.
    """
    P = np.zeros((2, 4, 2))
    P[:, :, 0] = 1.0
    P[1, 3] = [0.0, 1.0]
    mdp = FiniteMDP(P, np.zeros((2, 4)), [1.0, 0.0], [1.0, 0.0], 0.5)
    pi = np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    return mdp, PolicyPair(pi, np.full((2, 4), 0.25), False)


@pytest.mark.xfail(
    strict=True,
    reason="F-L7-1: Lemma 7 with the IS form of L needs supp pi~ within supp pi; "
    "with 0 * (pi~/0) := 0 either bound can fail",
)
@example(case=_hypothesis_counterexample())
@given(mdp_and_pair())
def test_lemma7_importance_ratio_form_for_all_pairs(case):
    """Lemma 7 as stated (IS-form ``L`` summed over ``supp pi``) for every pair, ``pi~ << pi`` or not."""
    mdp, pair = case
    t = lemma7_terms(mdp, pair.pi, pair.pi_tilde)
    check_lemma7(
        "Lemma 7 (IS form of L, any supports)",
        t,
        t["L_is"],
        np.ones(mdp.n_states, dtype=bool),
        roundoff_tol(mdp.gamma, mdp.n_states, power=3),
    )


def _support_counterexample() -> tuple[FiniteMDP, np.ndarray, np.ndarray]:
    """Two states, two actions; state 1 violates. Under pi (action 0) state 0 is safe forever, pi~
    takes action 1 (to the violation) with probability 1/2, which pi never does."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0  # action 0: stay safe
    P[0, 1, 1] = 1.0  # action 1: violate
    P[1, :, 1] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 2)), [0.0, 1.0], [1.0, 0.0], 0.5)
    pi = np.array([[1.0, 0.0], [1.0, 0.0]])
    pi_tilde = np.array([[0.5, 0.5], [1.0, 0.0]])
    return mdp, pi, pi_tilde


@pytest.mark.xfail(
    strict=True,
    reason="F-L7-1: Lemma 7 with the IS form of L needs supp pi~ within supp pi; "
    "hand-made example where the upper bound fails",
)
def test_lemma7_importance_ratio_upper_bound_counterexample():
    """Lemma 7 as stated, IS-form ``L``, when ``pi~`` uses an action ``pi`` never takes (gamma = 1/2).

    At ``x = 0``: ``F^pi = 0``, ``F^{pi~} = 1/3``; ``d_0^pi = (1, 0)``, ``d_0^{pi~} = (2/3, 1/6)``, so
    ``D_TV = 1/4``; ``A_F^pi(0, .) = (0, 1/2)``, ``eps = 1/4``. The IS form over ``supp pi`` gives
    ``L = 0`` and the upper bound ``(0 + 2 * 1/4 * 1/4) / (1/2) = 1/4 < 1/3``: violated. The direct
    form ``L = 1/4`` gives ``3/4 >= 1/3`` (holds).
    """
    mdp, pi, pi_tilde = _support_counterexample()
    t = lemma7_terms(mdp, pi, pi_tilde)
    check_lemma7(
        "Lemma 7 (IS form of L, supp pi~ not in supp pi)",
        t,
        t["L_is"],
        np.ones(2, dtype=bool),
        roundoff_tol(0.5, 2),
    )

"""Lemma 6 (App. A.2, ocr 643): the CDF difference as an expectation under the new prefix distribution.

(``ocr N`` is line N of the OCR text of the paper; the OCR lost the
paper's margin line numbers here.)

    For any policies pi~ and pi, and state x,
    F^{pi~}(x) - F^pi(x) = 1/(1 - gamma) E_{x' ~ d_0^{pi~}(.|x), u' ~ pi~(.|x')}[A_F^pi(x', u')].

Independent computation: ``d_0^{pi~}`` by its definition (the augmented chain on ``(x_t, max_{s<t}
c_s)`` of this module), ``F`` and ``A_F`` by this module's closed forms. The package's
``prefix_distribution``, ``cdf`` and ``feasibility_advantage`` are compared on the same identity.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given

from fpo_ref.tabular import cdf, feasibility_advantage, prefix_distribution
from proofs_check.ledger import check_close
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    ref_cdf,
    ref_feasibility_advantage,
    ref_split_distributions,
    roundoff_tol,
)


@given(mdp_and_pair())
def test_lemma6_difference_under_prefix_distribution(case):
    """Lemma 6 at every state, for near and far policy pairs."""
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    tol = roundoff_tol(gamma, mdp.n_states)
    F = ref_cdf(P, c, gamma, pair.pi)
    F_tilde = ref_cdf(P, c, gamma, pair.pi_tilde)
    a = np.einsum("xu,xu->x", pair.pi_tilde, ref_feasibility_advantage(P, c, gamma, F))
    d0_tilde, _ = ref_split_distributions(P, c, gamma, pair.pi_tilde)
    check_close("Lemma 6", F_tilde - F, d0_tilde @ a / (1.0 - gamma), tol)

    a_pkg = np.einsum("xu,xu->x", pair.pi_tilde, feasibility_advantage(mdp, pair.pi))
    check_close(
        "Lemma 6 (with fpo_ref cdf, prefix_distribution, feasibility_advantage)",
        cdf(mdp, pair.pi_tilde) - cdf(mdp, pair.pi),
        prefix_distribution(mdp, pair.pi_tilde) @ a_pkg / (1.0 - gamma),
        tol,
    )

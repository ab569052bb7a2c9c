"""Lemma 5 (App. A.2, ocr 625): prefix state distribution equivalence, ``d~_0^pi(x'|x) = d_0^pi(x'|x)``.

(``ocr N`` is line N of the OCR text of the paper; the OCR lost the
paper's margin line numbers here.)

For every policy and every pair of states. Independent computation: ``d_0`` by its definition
(Sec. 4.2, l. 219), ``(1 - gamma) sum_t gamma^t P(x_t = x', max_{s<t} c_s = 0 | x)``, through the
augmented chain on ``(x_t, max_{s<t} c_s)`` of this module, once with ``P`` and once with ``P~``
(Definition 5, built here); and the killed-resolvent closed form ``(1 - gamma)(I - gamma diag(1 - c)
P_pi)^{-1}`` in both MDPs. The package's ``prefix_distribution`` on ``mdp`` and on
``absorbing_mdp(mdp)`` must agree.
"""

from __future__ import annotations

from hypothesis import given

from fpo_ref.tabular import absorbing_mdp, prefix_distribution
from proofs_check.ledger import check_close
from proofs_check.reference_a import (
    dense_model,
    mdp_and_policy,
    ref_absorbing_P,
    ref_prefix_distribution,
    ref_split_distributions,
    roundoff_tol,
)


@given(mdp_and_policy())
def test_lemma5_prefix_distribution_equivalence(case):
    """Lemma 5 for all start and future states, for every policy kind."""
    mdp, pi = case
    P, c, gamma = dense_model(mdp)
    P_abs = ref_absorbing_P(P, c)
    tol = roundoff_tol(gamma, mdp.n_states)
    d0, _ = ref_split_distributions(P, c, gamma, pi)
    d0_abs, _ = ref_split_distributions(P_abs, c, gamma, pi)
    check_close("Lemma 5", d0_abs, d0, tol)
    check_close(
        "Sec. 4.2 (d_0 = (1 - gamma)(I - gamma diag(1-c) P_pi)^{-1})",
        ref_prefix_distribution(P, c, gamma, pi),
        d0,
        tol,
    )
    check_close("Lemma 5 (killed-resolvent form)", ref_prefix_distribution(P_abs, c, gamma, pi), d0, tol)
    check_close(
        "Sec. 4.2 (fpo_ref prefix_distribution = definition of d_0)", prefix_distribution(mdp, pi), d0, tol
    )
    check_close(
        "Lemma 5 (with fpo_ref prefix_distribution and absorbing_mdp)",
        prefix_distribution(absorbing_mdp(mdp), pi),
        d0,
        tol,
    )

"""Lemma 8 (App. A.2, l. 848): the prefix distributions of two policies are close in l1.

    For any policies pi~ and pi, and state x,
    ||d_0^{pi~}(.|x) - d_0^pi(.|x)||_1 <= 2 gamma / (1 - gamma) E_{x' ~ d_0^pi(.|x)}[D_TV(pi~ || pi)[x']].

The statement takes the expectation under ``d_0^pi`` (l. 850); the last two lines of its proof
(ocr 755 last line and ocr 759, where ``ocr N`` is line N of the OCR text file) write
``d~_0^{pi~}`` instead, and Theorem 2 (l. 233) inherits the statement's ``d_0^pi``. The proof's
chain, with ``Delta = P~_0^{pi~} - P~_0^pi``, produces ``sum_{x', u'} |pi~ - pi| d_0^pi(x')``
(ocr 755, fifth line): the statement's reading. Reading the final line literally gives the bound
with ``d_0^{pi~}``. Both readings are checked here, as well as the
weaker one with the full distribution ``d^pi`` (which Eq. (22) and Problem (11) use). The
OCR rendering ``\\tilde{d}_0^{\\tilde{\\pi}}`` could also be a misread ``\\tilde{d}_0^{\\pi}`` (the tilde
over ``d`` marks the absorbing MDP); the step check in ``test_appendix_a2_steps.py`` shows that the
displayed *equality* only holds with ``d_0^pi``.

Independent computation: ``d_0`` by the augmented chain of ``proofs_check.reference_a``,
``d^pi`` by ``(1 - gamma)(I - gamma P_pi)^{-1}``.
"""

from __future__ import annotations

from hypothesis import given

from proofs_check.ledger import check_le
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    ref_split_distributions,
    ref_state_distribution,
    ref_tv,
    roundoff_tol,
)


@given(mdp_and_pair())
def test_lemma8_prefix_distributions_are_close(case):
    """Lemma 8 at every start state, under each reading of the expectation."""
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    tol = roundoff_tol(gamma, mdp.n_states)
    d0, _ = ref_split_distributions(P, c, gamma, pair.pi)
    d0_tilde, _ = ref_split_distributions(P, c, gamma, pair.pi_tilde)
    tv = ref_tv(pair.pi_tilde, pair.pi)
    lhs = abs(d0_tilde - d0).sum(axis=1)
    factor = 2 * gamma / (1 - gamma)
    check_le("Lemma 8 (reading: d_0 of pi, as stated)", lhs, factor * d0 @ tv, tol)
    check_le("Lemma 8 (reading: d_0 of pi~, proof's last line)", lhs, factor * d0_tilde @ tv, tol)
    check_le(
        "Lemma 8 (reading: full d of pi, Eq. 22)",
        lhs,
        factor * ref_state_distribution(P, gamma, pair.pi) @ tv,
        tol,
    )

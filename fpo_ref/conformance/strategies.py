"""Hypothesis strategies for small random finite MDPs and policies.

The theorem checks of ``proofs_check`` draw from them (``proofs_check/strategies.py`` re-exports
this module), and so does ``python -m fpo_ref.conformance check ADAPTER --random N``, which is why
they live in the package: the random mode runs from an installed wheel with the ``conformance``
extra (Hypothesis), without an fpo-ref checkout. Importing this module needs Hypothesis.

Models have 2-8 states and 2-4 actions, sparse transition supports (1-3 successors per pair) so
that feasible regions are non-trivial, and probabilities, rewards and ``gamma`` with small
denominators, so every number is an exact binary-decimal-free rational that
``fractions.Fraction(x).limit_denominator(MAX_DENOMINATOR)`` recovers exactly (for exact checks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from fpo_ref.tabular import FiniteMDP

__all__ = [
    "GAMMAS",
    "MAX_DENOMINATOR",
    "PolicyPair",
    "mdps",
    "policies",
    "policy_pairs",
]

#: Discount factors across (0.5, 0.99), all with small denominators.
GAMMAS = (0.5, 0.6, 2 / 3, 0.75, 0.8, 0.9, 0.95, 0.99)
#: Largest denominator used by any probability, reward or gamma drawn here.
MAX_DENOMINATOR = 100
_DENOMS = (1, 2, 3, 4, 5, 6, 8)


@st.composite
def _composition(draw, total: int, k: int) -> np.ndarray:
    """``k`` positive integers summing to ``total`` (``k <= total``)."""
    if k == 1:
        return np.array([total])
    cuts = sorted(draw(st.lists(st.integers(1, total - 1), min_size=k - 1, max_size=k - 1, unique=True)))
    return np.diff([0, *cuts, total])


@st.composite
def _distribution(draw, n: int, max_support: int) -> np.ndarray:
    """A distribution on ``n`` points with support size in [1, max_support], small denominators."""
    k = draw(st.integers(1, min(n, max_support)))
    support = draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k, unique=True))
    denom = draw(st.sampled_from([d for d in _DENOMS if d >= k]))
    parts = draw(_composition(denom, k))
    out = np.zeros(n)
    out[support] = parts / denom
    return out


@st.composite
def mdps(
    draw,
    min_states: int = 2,
    max_states: int = 8,
    min_actions: int = 2,
    max_actions: int = 4,
    max_support: int = 3,
    sparse: bool | None = False,
) -> FiniteMDP:
    """A random :class:`FiniteMDP` with at least one violating and one safe state.

    ``sparse=None`` draws the storage (dense array or CSR) too.
    """
    n_s = draw(st.integers(min_states, max_states))
    n_a = draw(st.integers(min_actions, max_actions))
    P = np.zeros((n_s, n_a, n_s))
    for x in range(n_s):
        for u in range(n_a):
            P[x, u] = draw(_distribution(n_s, max_support))
    n_viol = draw(st.integers(1, n_s - 1))
    viol = draw(st.lists(st.integers(0, n_s - 1), min_size=n_viol, max_size=n_viol, unique=True))
    c = np.zeros(n_s)
    c[viol] = 1.0
    d_init = draw(_distribution(n_s, n_s))
    r = np.array(draw(st.lists(st.integers(-4, 4), min_size=n_s * n_a, max_size=n_s * n_a)))
    r = r.reshape(n_s, n_a) / 4.0
    gamma = draw(st.sampled_from(GAMMAS))
    use_sparse = draw(st.booleans()) if sparse is None else sparse
    if use_sparse:
        import scipy.sparse as sp

        Pm = sp.csr_matrix(P.reshape(n_s * n_a, n_s))
    else:
        Pm = P
    return FiniteMDP(Pm, r, c, d_init, gamma)


POLICY_KINDS = ("full", "sparse", "deterministic", "mixture_small", "mixture_large")


@st.composite
def policies(draw, n_states: int, n_actions: int, kind: str | None = None) -> np.ndarray:
    """A policy ``(S, A)``: full support, sparse support, deterministic, or a two-policy mixture.

    Mixtures are ``(1 - w) pi_1 + w pi_2`` with ``w`` small (1/100) or large (1/2).
    """
    kind = draw(st.sampled_from(POLICY_KINDS)) if kind is None else kind
    if kind == "full":
        rows = []
        for _ in range(n_states):
            denom = draw(st.sampled_from([d for d in _DENOMS if d >= n_actions] or [n_actions]))
            rows.append(draw(_composition(denom, n_actions)) / denom)
        return np.array(rows)
    if kind == "sparse":
        return np.array([draw(_distribution(n_actions, n_actions)) for _ in range(n_states)])
    if kind == "deterministic":
        acts = draw(st.lists(st.integers(0, n_actions - 1), min_size=n_states, max_size=n_states))
        return np.eye(n_actions)[acts]
    if kind in ("mixture_small", "mixture_large"):
        a = draw(policies(n_states, n_actions, "deterministic"))
        b = draw(policies(n_states, n_actions, draw(st.sampled_from(["full", "sparse"]))))
        w = 0.01 if kind == "mixture_small" else 0.5
        return (1 - w) * a + w * b
    raise ValueError(f"unknown policy kind {kind!r}")


@dataclass(frozen=True)
class PolicyPair:
    """Two policies ``(pi, pi_tilde)``: ``near`` pairs differ by a small mixture step."""

    pi: np.ndarray
    pi_tilde: np.ndarray
    near: bool


@st.composite
def policy_pairs(draw, n_states: int, n_actions: int) -> PolicyPair:
    """``(pi, pi_tilde)``: far (independent) or near (``pi_tilde = (1-e) pi + e pi'``, e in {1/100, 1/10})."""
    pi = draw(policies(n_states, n_actions))
    other = draw(policies(n_states, n_actions))
    if draw(st.booleans()):
        e = draw(st.sampled_from([0.01, 0.1]))
        return PolicyPair(pi, (1 - e) * pi + e * other, True)
    return PolicyPair(pi, other, False)

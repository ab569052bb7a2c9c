"""Reference computations shared by the "A" checks (Definitions 1-4, Lemmas 1-8, Theorem 2,
the A.2 proof steps and the GAE-for-the-CDF checks).

Provides:

* tolerances: ``EPS64``, ``ROUNDOFF_FACTOR``, :func:`roundoff_tol` (``64 * S * eps / (1 - gamma)^p``),
  the Monte-Carlo settings ``MC_SIGMAS``, ``MC_TRUNCATION`` and :func:`mc_horizon`;
* dense numpy closed forms written here from ``(P, c, gamma)``: :func:`dense_model`,
  :func:`ref_policy_matrix`, :func:`ref_killed_matrix`, :func:`ref_resolvent`, :func:`ref_cdf`,
  :func:`ref_feasibility_advantage`, :func:`ref_prefix_distribution`,
  :func:`ref_state_distribution`, :func:`ref_split_distributions` (the augmented chain on
  ``(x_t, max_{s<t} c_s)``), :func:`ref_absorbing_P` (``P~`` of Definition 5) and :func:`ref_tv`;
* the Hypothesis strategies :func:`mdp_and_policy` and :func:`mdp_and_pair`.

Row convention as in ``fpo_ref.tabular``: ``P_pi[x, x'] = P(x' | x)``, distributions are rows
``d[x0, x]`` including the ``(1 - gamma)`` factor.

Independence from ``fpo_ref.tabular``: no function of ``fpo_ref.tabular`` (``cdf``,
``reachable_set``, ``feasible_region``, ...) is called here. What is used is the model container
:class:`fpo_ref.tabular.FiniteMDP`: :func:`dense_model` reads ``mdp.c`` and ``mdp.gamma`` and calls
its ``dense_P()`` method (a dense copy of the stored transition tensor, densifying a sparse one);
the strategies read ``n_states`` / ``n_actions`` and draw from :mod:`proofs_check.strategies`, which
builds the models with the ``FiniteMDP`` constructor (and its input validation). Everything after
``dense_model`` is plain numpy on the arrays it returns.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from fpo_ref.tabular import FiniteMDP
from proofs_check.strategies import PolicyPair, mdps, policies, policy_pairs

# ---------------------------------------------------------------------------------------------
# Tolerances
# ---------------------------------------------------------------------------------------------

#: float64 unit round-off.
EPS64 = float(np.finfo(np.float64).eps)
#: Safety factor on the round-off of one dense LU solve of an S x S system (S <= 8): LAPACK's
#: backward error is a small multiple of ``S * eps``; 64 covers the few solves and products a
#: check chains together.
ROUNDOFF_FACTOR = 64.0


def roundoff_tol(gamma: float, n_states: int, power: int = 2) -> float:
    """Round-off tolerance ``ROUNDOFF_FACTOR * S * eps / (1 - gamma)^power``.

    ``(I - gamma K)^{-1}`` with ``K`` sub-stochastic has inf-norm condition number at most
    ``(1 + gamma) / (1 - gamma)``, and the quantities compared are bounded by ``1 / (1 - gamma)``
    (a resolvent applied to values in [-1, 1]); their product gives ``power = 2``. Differences
    divided by ``1 - gamma`` once more (Theorem 2's terms) use ``power = 3``.
    """
    return ROUNDOFF_FACTOR * n_states * EPS64 / (1.0 - gamma) ** power


#: Number of standard errors in every Monte-Carlo check (two-sided Gaussian tail ~5.7e-7).
MC_SIGMAS = 5.0
#: Monte-Carlo horizons are cut where ``gamma^H <= MC_TRUNCATION``; the cut biases ``gamma^N`` by at
#: most ``gamma^H`` (a first violation after ``H`` contributes at most ``gamma^H``), which is added to
#: the tolerance.
MC_TRUNCATION = 1e-3


def mc_horizon(gamma: float, truncation: float = MC_TRUNCATION) -> int:
    """Smallest ``H`` with ``gamma^H <= truncation``."""
    return math.ceil(math.log(truncation) / math.log(gamma))


# ---------------------------------------------------------------------------------------------
# Independent reference computations (dense numpy, written here from P, c, gamma)
# ---------------------------------------------------------------------------------------------


def dense_model(mdp: FiniteMDP) -> tuple[np.ndarray, np.ndarray, float]:
    """``(P[x, u, x'], c[x], gamma)`` as fresh float64 arrays."""
    return np.array(mdp.dense_P()), np.array(mdp.c, dtype=float), float(mdp.gamma)


def ref_policy_matrix(P: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``P_pi[x, x'] = sum_u pi(u | x) P(x' | x, u)`` (row-stochastic)."""
    return np.einsum("xu,xuy->xy", pi, P)


def ref_killed_matrix(P: np.ndarray, c: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``K_pi = diag(1 - c) P_pi``: the chain killed on leaving a violating state."""
    return (1.0 - c)[:, None] * ref_policy_matrix(P, pi)


def ref_resolvent(M: np.ndarray, gamma: float) -> np.ndarray:
    """``(I - gamma M)^{-1} = sum_t gamma^t M^t`` (dense inverse)."""
    return np.linalg.inv(np.eye(M.shape[0]) - gamma * M)


def ref_cdf(P: np.ndarray, c: np.ndarray, gamma: float, pi: np.ndarray) -> np.ndarray:
    """``F^pi = E[sum_t gamma^t prod_{s<t} (1 - c_s) c_t] = (I - gamma K_pi)^{-1} c`` (Lemma 1, l. 626)."""
    return np.linalg.solve(np.eye(len(c)) - gamma * ref_killed_matrix(P, c, pi), c)


def ref_feasibility_advantage(P: np.ndarray, c: np.ndarray, gamma: float, F: np.ndarray) -> np.ndarray:
    """``A_F(x, u) = E_{x' ~ P(.|x,u)}[c(x) + (1 - c(x)) gamma F(x') - F(x)]`` (Theorem 2, l. 229)."""
    return c[:, None] + (1.0 - c)[:, None] * gamma * (P @ F) - F[:, None]


def ref_prefix_distribution(P: np.ndarray, c: np.ndarray, gamma: float, pi: np.ndarray) -> np.ndarray:
    """``d_0^pi = (1 - gamma) (I - gamma K_pi)^{-1}`` (rows: start state)."""
    return (1.0 - gamma) * ref_resolvent(ref_killed_matrix(P, c, pi), gamma)


def ref_state_distribution(P: np.ndarray, gamma: float, pi: np.ndarray) -> np.ndarray:
    """``d^pi = (1 - gamma) (I - gamma P_pi)^{-1}``."""
    return (1.0 - gamma) * ref_resolvent(ref_policy_matrix(P, pi), gamma)


def ref_split_distributions(
    P: np.ndarray, c: np.ndarray, gamma: float, pi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(d_0^pi, d_+^pi)`` from the definition of Sec. 4.2 (l. 215-220), by an augmented chain.

    The chain on pairs ``(x_t, b_t)`` with ``b_t = max_{s<t} c_s`` (``b_0 = 0``) moves
    ``(x, b) -> (x', max(b, c(x)))``. Then ``P(x_t = x', max_{s<t} c_s = b) = P((x_t, b_t) = (x', b))``
    and ``d_b[x0, x'] = (1 - gamma) sum_t gamma^t P((x_t, b_t) = (x', b) | (x0, 0))``. This is a
    second formulation, independent of the killed-resolvent closed form.
    """
    n = len(c)
    p_pi = ref_policy_matrix(P, pi)
    aug = np.zeros((2 * n, 2 * n))
    for b in (0, 1):
        for x in range(n):
            b_next = max(b, int(c[x]))
            aug[b * n + x, b_next * n : b_next * n + n] = p_pi[x]
    occ = (1.0 - gamma) * ref_resolvent(aug, gamma)[:n]  # start in (x0, b = 0)
    return occ[:, :n], occ[:, n:]


def ref_absorbing_P(P: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``P~`` of Definition 5 (l. 652), built here: violating states self-loop under every action."""
    Pt = P.copy()
    for x in np.flatnonzero(c == 1.0):
        Pt[x] = 0.0
        Pt[x, :, x] = 1.0
    return Pt


def ref_tv(pi_a: np.ndarray, pi_b: np.ndarray) -> np.ndarray:
    """``D_TV(pi_a || pi_b)[x] = (1/2) sum_u |pi_a(u|x) - pi_b(u|x)|`` (l. 238)."""
    return 0.5 * np.abs(pi_a - pi_b).sum(axis=1)


# ----- shared strategies -----------------------------------------------------------------------


@st.composite
def mdp_and_policy(draw, kind: str | None = None) -> tuple[FiniteMDP, np.ndarray]:
    """A random MDP and one policy for it (``proofs_check.strategies``)."""
    mdp = draw(mdps())
    return mdp, draw(policies(mdp.n_states, mdp.n_actions, kind))


@st.composite
def mdp_and_pair(draw) -> tuple[FiniteMDP, PolicyPair]:
    """A random MDP and a near or far policy pair ``(pi, pi_tilde)`` for it."""
    mdp = draw(mdps())
    return mdp, draw(policy_pairs(mdp.n_states, mdp.n_actions))

"""Discounted and prefix state distributions (Sec. 4.2), and the constraint-absorbing MDP (Def. 5).

Convention. The paper writes distributions as column vectors, ``d(. | x) = (1 - gamma)
(I - gamma P)^{-1} e_x`` with ``P[i, j] = P(i <- j)`` (Lemma 8). Here distributions are **row
vectors** and transition matrices are row-stochastic, ``P_pi[x, x'] = P(x' | x)``:

``d^pi[x0, x] = (1 - gamma) sum_t gamma^t P(x_t = x | x_0 = x0, pi)``, i.e.
``d^pi = (1 - gamma) (I - gamma P_pi)^{-1}``,

and the prefix distribution (Sec. 4.2), which keeps only the part of each path up to and including
its first violation,

``d_0^pi[x0, x] = (1 - gamma) sum_t gamma^t P(x_t = x, max_{s<t} c_s = 0 | x_0 = x0, pi)``, i.e.
``d_0^pi = (1 - gamma) (I - gamma diag(1 - c) P_pi)^{-1}``.

Both include the ``(1 - gamma)`` factor: rows of ``d^pi`` sum to 1, rows of ``d_0^pi`` to at most 1.
``d_+^pi = d^pi - d_0^pi`` is the part after the first violation.

For large models pass ``start`` (a distribution over start states, e.g. ``mdp.d_init``): the
functions then return the single row ``start @ d`` from one transposed sparse solve, without forming
the dense ``(S, S)`` matrix.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp

from fpo_ref.tabular.linalg import resolvent_solve
from fpo_ref.tabular.mdp import FiniteMDP, as_distribution, as_policy, policy_transition

__all__ = [
    "MAX_DENSE_DISTRIBUTION_STATES",
    "absorbing_mdp",
    "prefix_distribution",
    "state_distribution",
]

#: Above this many states the full ``(S, S)`` matrices (dense by nature) are refused; pass
#: ``start=`` for the weighted row instead. 8000 states is 512 MB of float64.
MAX_DENSE_DISTRIBUTION_STATES = 8000


def _distribution(mdp: FiniteMDP, M: Any, start: Any) -> np.ndarray:
    gamma = mdp.gamma
    if start is not None:
        mu = as_distribution("start", start, mdp.n_states)
        return resolvent_solve(M, (1.0 - gamma) * mu, gamma, transpose=True)
    if mdp.n_states > MAX_DENSE_DISTRIBUTION_STATES:
        raise ValueError(
            f"the full (S, S) distribution matrix for S = {mdp.n_states} exceeds "
            f"MAX_DENSE_DISTRIBUTION_STATES = {MAX_DENSE_DISTRIBUTION_STATES}; pass start= "
            "(e.g. start=mdp.d_init) to get the weighted row"
        )
    M = M.toarray() if sp.issparse(M) else M
    return (1.0 - gamma) * resolvent_solve(M, np.eye(mdp.n_states), gamma)


def state_distribution(mdp: FiniteMDP, pi: Any, start: Any = None) -> np.ndarray:
    """``d^pi[x0, x] = (1 - gamma) sum_t gamma^t P(x_t = x | x_0 = x0, pi)`` (Sec. 4.2).

    Returns the ``(S, S)`` matrix (start state as the row), or with ``start`` the row vector
    ``sum_x0 start(x0) d^pi[x0, .]`` of shape ``(S,)``. Rows sum to 1.
    """
    pi = as_policy(mdp, pi)
    return _distribution(mdp, policy_transition(mdp, pi), start)


def _killed_transition(mdp: FiniteMDP, pi: np.ndarray) -> Any:
    """``diag(1 - c) P_pi``: paths are cut right after their first violating state."""
    p_pi = policy_transition(mdp, pi)
    keep = 1.0 - mdp.c
    if sp.issparse(p_pi):
        return sp.csr_matrix(sp.diags(keep) @ p_pi)
    return keep[:, None] * p_pi


def prefix_distribution(mdp: FiniteMDP, pi: Any, start: Any = None) -> np.ndarray:
    """The prefix state distribution ``d_0^pi`` of Sec. 4.2 (used in Theorem 2 and Lemma 8).

    ``d_0^pi[x0, x] = (1 - gamma) sum_t gamma^t P(x_t = x, max_{s<t} c_s = 0 | x_0 = x0, pi)``:
    the time-``t`` state counts only while no earlier state violated, so the first violating state
    itself is included. Equal to ``(1 - gamma) (I - gamma diag(1 - c) P_pi)^{-1}`` in row
    convention. Returns ``(S, S)``, or ``(S,)`` with ``start``. Rows sum to at most 1.
    """
    pi = as_policy(mdp, pi)
    return _distribution(mdp, _killed_transition(mdp, pi), start)


def absorbing_mdp(mdp: FiniteMDP) -> FiniteMDP:
    """The constraint-absorbing counterpart ``M~`` of Definition 5.

    ``P~(x' | x, u) = P(x' | x, u)`` where ``c(x) = 0``; where ``c(x) = 1`` the state is absorbing,
    ``P~(x | x, u) = 1``. Rewards, ``c``, ``d_init`` and ``gamma`` are unchanged. A sparse model
    gives a sparse counterpart.
    """
    n_s, n_a = mdp.n_states, mdp.n_actions
    viol = np.flatnonzero(mdp.violating)
    if mdp.is_sparse:
        rows = (viol[:, None] * n_a + np.arange(n_a)[None, :]).ravel()
        keep = np.ones(n_s * n_a)
        keep[rows] = 0.0
        loops = sp.csr_matrix((np.ones(rows.size), (rows, rows // n_a)), shape=(n_s * n_a, n_s))
        return mdp.with_transitions(sp.diags(keep) @ mdp.P + loops)
    P = mdp.dense_P()
    P[viol] = 0.0
    P[viol, :, viol] = 1.0
    return mdp.with_transitions(P)

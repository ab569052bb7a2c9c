"""Reachable sets and feasible regions (Definitions 1-2), computed exactly by graph search.

Everything here works on the *support* of the transition probabilities (which ``P(x' | x, u)``
and ``pi(u | x)`` are strictly positive), never on floating-point probabilities compared with a
threshold. The reachable set ``R^pi(x)`` of Definition 1 is the set of nodes reachable from ``x``
(including ``x`` itself, ``t = 0``) in the directed graph with an edge ``x -> x'`` iff
``sum_u pi(u | x) P(x' | x, u) > 0``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order

from fpo_ref.tabular.mdp import FiniteMDP, as_policy, transition_support

__all__ = [
    "feasible_region",
    "max_feasible_region",
    "reachable_set",
    "safe_actions",
]


def _as_state_mask(mdp: FiniteMDP, start: Any, name: str = "start") -> np.ndarray:
    arr = np.asarray(start)
    if arr.dtype == bool:
        if arr.shape != (mdp.n_states,):
            raise ValueError(f"{name} must be a bool mask of shape ({mdp.n_states},), got {arr.shape}")
        return arr.copy()
    if np.issubdtype(arr.dtype, np.integer):
        if arr.ndim > 1:
            raise ValueError(f"{name} as state indices must be 0- or 1-D, got shape {arr.shape}")
        idx = np.atleast_1d(arr)
        if idx.size and (idx.min() < 0 or idx.max() >= mdp.n_states):
            raise ValueError(f"{name} holds state indices outside [0, {mdp.n_states})")
        mask = np.zeros(mdp.n_states, dtype=bool)
        mask[idx] = True
        return mask
    raise TypeError(f"{name} must be a bool mask of shape (S,) or integer state indices, got {arr.dtype}")


def _reach(adj: sp.csr_matrix, sources: np.ndarray) -> np.ndarray:
    """Nodes reachable from the ``sources`` mask in the directed graph ``adj`` (sources included)."""
    n = adj.shape[0]
    src = np.flatnonzero(sources)
    if src.size == 0:
        return np.zeros(n, dtype=bool)
    # A super-source with an edge to every source turns the multi-source search into one BFS.
    adj = sp.csr_matrix(adj)
    indptr = np.concatenate([adj.indptr, [adj.indptr[-1] + src.size]])
    indices = np.concatenate([adj.indices, src]).astype(np.int32)
    aug = sp.csr_matrix((np.ones(indices.size), indices, indptr), shape=(n + 1, n + 1))
    order = breadth_first_order(aug, n, directed=True, return_predecessors=False)
    out = np.zeros(n + 1, dtype=bool)
    out[order] = True
    return out[:n]


def reachable_set(mdp: FiniteMDP, pi: Any, start: Any) -> np.ndarray:
    """``R^pi(X)``: the states reachable with positive probability in finite time (Definition 1).

    ``R^pi(X) = union_{x in X} {x' : exists t >= 0, P(x_t = x' | x_0 = x, pi) > 0}``, with ``X``
    given by ``start`` (a bool mask of shape ``(S,)`` or integer state indices). The set contains
    ``X`` itself (``t = 0``). Returns a bool mask of shape ``(S,)``.
    """
    pi = as_policy(mdp, pi)
    mask = _as_state_mask(mdp, start)
    return _reach(transition_support(mdp, pi), mask)


def feasible_region(mdp: FiniteMDP, pi: Any) -> np.ndarray:
    """``X^pi = {x : for all x' in R^pi(x), h(x') <= 0}`` (Definition 2), as a bool mask.

    Computed as the complement of the set of states that can reach a violating state: a breadth-
    first search on the reversed support graph, started from ``{x : c(x) = 1}``.
    """
    pi = as_policy(mdp, pi)
    adj_rev = transition_support(mdp, pi).T.tocsr()
    return ~_reach(adj_rev, mdp.violating)


def safe_actions(mdp: FiniteMDP, region: np.ndarray | None = None) -> np.ndarray:
    """Bool ``(S, A)`` mask of the pairs ``(x, u)`` whose successors all lie in ``region``.

    ``region`` defaults to :func:`max_feasible_region`. A policy that puts positive probability
    only on such pairs at the states of ``region`` never leaves ``region``.
    """
    if region is None:
        region = max_feasible_region(mdp)
    region = _as_state_mask(mdp, region, "region")
    sup = _support_sa(mdp)
    outside_hits = sup @ (~region).astype(np.float64)
    return (outside_hits == 0).reshape(mdp.n_states, mdp.n_actions)


def _support_sa(mdp: FiniteMDP) -> sp.csr_matrix:
    if mdp.is_sparse:
        sup = mdp.P.copy()
        sup.data = np.ones_like(sup.data)
        return sup
    return sp.csr_matrix((mdp.transitions_sa() > 0).astype(np.float64))


def max_feasible_region(mdp: FiniteMDP) -> np.ndarray:
    """The largest set from which some policy never violates the constraint, as a bool mask.

    It is the greatest fixed point of ``X -> {x in X : c(x) = 0, exists u, supp P(. | x, u) ⊆ X}``
    (the safe set of a safety game). Computed by backward propagation in waves: a pair ``(x, u)``
    dies as soon as one successor is removed, a state is removed when it is violating or all of
    its pairs are dead. Each edge is processed once, so the cost is linear in ``nnz(P)``. Every
    policy's feasible region is a subset of it, and the policy that mixes uniformly over the
    surviving pairs attains it (both checked in the tests).
    """
    n_s, n_a = mdp.n_states, mdp.n_actions
    sup = _support_sa(mdp)
    rev = sup.T.tocsr()  # rev[y] lists the pairs x*A+u with P(y | x, u) > 0
    removed = mdp.violating.copy()
    pair_alive = np.ones(n_s * n_a, dtype=bool)
    alive_count = np.full(n_s, n_a, dtype=np.int64)
    frontier = np.flatnonzero(removed)
    while frontier.size:
        hit = np.unique(rev[frontier].indices)
        hit = hit[pair_alive[hit]]
        pair_alive[hit] = False
        states, counts = np.unique(hit // n_a, return_counts=True)
        alive_count[states] -= counts
        newly = states[(alive_count[states] == 0) & ~removed[states]]
        removed[newly] = True
        frontier = newly
    return ~removed

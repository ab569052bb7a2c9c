"""The finite MDP of Sec. 3.1 and its validation.

A :class:`FiniteMDP` holds ``(P, r, c, d_init, gamma)`` in float64:

* ``P`` is either a dense array of shape ``(S, A, S)`` with ``P[x, u, x'] = P(x' | x, u)``, or a
  ``scipy.sparse`` matrix of shape ``(S * A, S)`` whose row ``x * A + u`` holds ``P(. | x, u)``.
  Both forms are accepted everywhere in the tabular layer; large models should be sparse.
* ``r[x, u]`` is the reward, ``c[x] = 1[h(x) > 0]`` the violation indicator in {0, 1},
  ``d_init`` the initial state distribution and ``gamma`` the discount in (0, 1).

Everything that follows a policy goes through :func:`policy_transition`, which returns
``P_pi[x, x'] = sum_u pi(u | x) P(x' | x, u)`` in the same storage (dense or CSR) as ``P``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

__all__ = [
    "PROB_ATOL",
    "FiniteMDP",
    "as_distribution",
    "as_policy",
    "policy_support_matrix",
    "policy_transition",
    "transition_support",
]

#: Tolerance on ``|sum(row) - 1|`` for transition rows, ``d_init`` and policy rows. Rows built from
#: decimal fractions carry round-off of a few ulps per entry; 1e-9 admits that for rows with up to
#: ~10^6 entries while still rejecting any row that is a genuine mistake (e.g. an unnormalised count).
PROB_ATOL = 1e-9


def _as_float_array(name: str, value: Any, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite entries")
    return arr


def _check_distribution_rows(name: str, rows: np.ndarray) -> None:
    """Rows of ``rows`` (2-D, or 1-D as one row) must be non-negative and sum to 1."""
    if np.any(rows < 0):
        where = np.argwhere(rows < 0)[0]
        raise ValueError(f"{name} has a negative probability at index {tuple(where.tolist())}")
    sums = np.atleast_1d(rows.sum(axis=-1))
    bad = np.argwhere(np.abs(sums - 1.0) > PROB_ATOL)
    if bad.size:
        where = tuple(int(i) for i in bad[0])
        label = {2: "(state, action)", 1: "row"}.get(len(where), "index")
        raise ValueError(
            f"{name} must sum to 1 along its last axis (tolerance {PROB_ATOL:g}); "
            f"{label} {where if len(where) > 1 else where[0]} sums to {float(sums[where])!r}"
        )


@dataclass(frozen=True, eq=False)
class FiniteMDP:
    """A finite MDP ``(X, U, d_init, P, r, gamma)`` with the violation indicator ``c`` (Sec. 3.1).

    Parameters
    ----------
    P : array (S, A, S) or scipy.sparse matrix (S*A, S)
        Transition probabilities; sparse row ``x * A + u`` holds ``P(. | x, u)``.
    r : array (S, A)
        Reward ``r(x, u)``.
    c : array (S,)
        Violation indicator ``c(x) = 1[h(x) > 0]``, entries in {0, 1}.
    d_init : array (S,)
        Initial state distribution.
    gamma : float
        Discount factor in (0, 1).

    All arrays are copied to float64 and made read-only; a sparse ``P`` is stored as CSR with
    explicit zeros removed, so its sparsity pattern is the exact support of ``P`` (its buffers are
    read-only, but scipy lets its attributes be rebound: do not).

    >>> import numpy as np
    >>> P = np.zeros((2, 1, 2)); P[0, 0, 1] = 1.0; P[1, 0, 1] = 1.0
    >>> mdp = FiniteMDP(P, r=np.zeros((2, 1)), c=[0, 1], d_init=[1, 0], gamma=0.9)
    >>> mdp.n_states, mdp.n_actions, mdp.is_sparse
    (2, 1, False)
    """

    P: Any
    r: np.ndarray
    c: np.ndarray
    d_init: np.ndarray
    gamma: float

    def __post_init__(self) -> None:
        gamma = self.gamma
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.floating, np.integer)):
            raise TypeError(f"gamma must be a real number, got {type(gamma).__name__}")
        gamma = float(gamma)
        if not (0.0 < gamma < 1.0):
            raise ValueError(f"gamma must lie in the open interval (0, 1), got {gamma!r}")

        r = _as_float_array("r", self.r, 2)
        n_states, n_actions = r.shape
        if n_states < 1 or n_actions < 1:
            raise ValueError(f"r must have at least one state and one action, got shape {r.shape}")

        if sp.issparse(self.P):
            P = sp.csr_matrix(self.P, dtype=np.float64, copy=True)
            if P.shape != (n_states * n_actions, n_states):
                raise ValueError(
                    f"sparse P must have shape (S*A, S) = ({n_states * n_actions}, {n_states}) "
                    f"to match r of shape {r.shape}, got {P.shape}"
                )
            if not np.all(np.isfinite(P.data)):
                raise ValueError("P contains NaN or infinite entries")
            if np.any(P.data < 0):
                raise ValueError("P has a negative probability")
            P.eliminate_zeros()
            P.sum_duplicates()
            P.sort_indices()
            sums = np.asarray(P.sum(axis=1)).ravel()
            bad = np.flatnonzero(np.abs(sums - 1.0) > PROB_ATOL)
            if bad.size:
                i = int(bad[0])
                raise ValueError(
                    f"rows of P must sum to 1 (tolerance {PROB_ATOL:g}); row {i} "
                    f"(state {i // n_actions}, action {i % n_actions}) sums to {sums[i]!r}"
                )
            P.data.flags.writeable = False
            P.indices.flags.writeable = False
            P.indptr.flags.writeable = False
        else:
            P = _as_float_array("P", self.P, 3)
            if P.shape != (n_states, n_actions, n_states):
                raise ValueError(
                    f"dense P must have shape (S, A, S) = ({n_states}, {n_actions}, {n_states}) "
                    f"to match r of shape {r.shape}, got {P.shape}"
                )
            _check_distribution_rows("P", P)
            P.flags.writeable = False

        c = _as_float_array("c", self.c, 1)
        if c.shape != (n_states,):
            raise ValueError(f"c must have shape ({n_states},), got {c.shape}")
        if not np.all((c == 0.0) | (c == 1.0)):
            bad = np.flatnonzero((c != 0.0) & (c != 1.0))[0]
            raise ValueError(f"c must take values in {{0, 1}}; c[{bad}] = {c[bad]!r}")

        d_init = _as_float_array("d_init", self.d_init, 1)
        if d_init.shape != (n_states,):
            raise ValueError(f"d_init must have shape ({n_states},), got {d_init.shape}")
        _check_distribution_rows("d_init", d_init)

        for arr in (r, c, d_init):
            arr.flags.writeable = False
        object.__setattr__(self, "P", P)
        object.__setattr__(self, "r", r)
        object.__setattr__(self, "c", c)
        object.__setattr__(self, "d_init", d_init)
        object.__setattr__(self, "gamma", gamma)

    @property
    def n_states(self) -> int:
        return int(self.r.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.r.shape[1])

    @property
    def is_sparse(self) -> bool:
        return sp.issparse(self.P)

    @property
    def violating(self) -> np.ndarray:
        """Bool mask of the constraint-violating states ``{x : c(x) = 1}``."""
        return self.c == 1.0

    @property
    def init_support(self) -> np.ndarray:
        """Bool mask of ``X_init = {x : d_init(x) > 0}`` (Problem 2)."""
        return self.d_init > 0.0

    def transitions_sa(self) -> Any:
        """``P`` as an ``(S*A, S)`` matrix: a CSR matrix, or a read-only dense reshape."""
        if self.is_sparse:
            return self.P
        return self.P.reshape(self.n_states * self.n_actions, self.n_states)

    def dense_P(self) -> np.ndarray:
        """``P`` as a dense ``(S, A, S)`` array (for small models and tests)."""
        if self.is_sparse:
            return self.P.toarray().reshape(self.n_states, self.n_actions, self.n_states)
        return np.array(self.P)

    def with_transitions(self, P: Any) -> FiniteMDP:
        """A copy of this MDP with the transition probabilities replaced by ``P``."""
        return FiniteMDP(P, self.r, self.c, self.d_init, self.gamma)

    def __repr__(self) -> str:
        kind = "sparse" if self.is_sparse else "dense"
        return (
            f"FiniteMDP(n_states={self.n_states}, n_actions={self.n_actions}, {kind} P, "
            f"gamma={self.gamma}, violating={int(self.violating.sum())})"
        )


def as_distribution(name: str, value: Any, n: int) -> np.ndarray:
    """Validate a probability vector of length ``n`` (finite, non-negative, summing to 1)."""
    if isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a distribution of shape ({n},), got a bool")
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.shape != (n,):
        raise ValueError(f"{name} must be a distribution of shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0) or abs(arr.sum() - 1.0) > PROB_ATOL:
        raise ValueError(
            f"{name} must be a probability distribution (finite, non-negative, summing to 1 within "
            f"{PROB_ATOL:g}), got {arr!r}"
        )
    return arr


def as_policy(mdp: FiniteMDP, pi: Any, name: str = "pi") -> np.ndarray:
    """Validate a policy ``pi[x, u]`` for ``mdp`` and return it as a float64 array.

    Raises ``ValueError`` if the shape is not ``(S, A)``, an entry is NaN or negative, or a row
    does not sum to 1 within :data:`PROB_ATOL`.
    """
    arr = _as_float_array(name, pi, 2)
    if arr.shape != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"{name} must have shape (S, A) = ({mdp.n_states}, {mdp.n_actions}), got {arr.shape}"
        )
    _check_distribution_rows(name, arr)
    return arr


def policy_support_matrix(mdp: FiniteMDP, pi: np.ndarray) -> sp.csr_matrix:
    """The ``(S, S*A)`` CSR matrix ``Pi`` with ``Pi[x, x*A + u] = pi(u | x)``."""
    n_s, n_a = mdp.n_states, mdp.n_actions
    rows = np.repeat(np.arange(n_s), n_a)
    cols = np.arange(n_s * n_a)
    mat = sp.csr_matrix((pi.ravel(), (rows, cols)), shape=(n_s, n_s * n_a))
    mat.eliminate_zeros()
    return mat


def policy_transition(mdp: FiniteMDP, pi: np.ndarray) -> Any:
    """``P_pi[x, x'] = sum_u pi(u | x) P(x' | x, u)``: dense ``(S, S)`` or CSR, as ``P`` is stored."""
    if mdp.is_sparse:
        out = policy_support_matrix(mdp, pi) @ mdp.P
        out = sp.csr_matrix(out)
        out.eliminate_zeros()
        return out
    return np.einsum("xu,xuy->xy", pi, mdp.P)


def transition_support(mdp: FiniteMDP, pi: np.ndarray) -> sp.csr_matrix:
    """Bool CSR adjacency of the one-step support under ``pi``.

    ``adj[x, x']`` is true iff ``pi(u | x) > 0`` and ``P(x' | x, u) > 0`` for some ``u``. It is
    built from the supports alone (no floating-point products), so no positive probability is
    lost to underflow and no threshold is involved.
    """
    pi_sup = policy_support_matrix(mdp, (pi > 0).astype(np.float64))
    if mdp.is_sparse:
        p_sup = mdp.P.copy()
        p_sup.data = np.ones_like(p_sup.data)
    else:
        p_sup = sp.csr_matrix((mdp.transitions_sa() > 0).astype(np.float64))
    adj = sp.csr_matrix(pi_sup @ p_sup)
    adj.data = np.ones_like(adj.data)
    return adj.astype(bool)

"""Independent reference computations for the tabular tests (no fpo_ref code is called here).

Everything is plain dense numpy, written from the definitions in the paper rather than from the
package's algorithms: reachability by boolean matrix squaring (not graph search), the maximal
feasible region as a naive greatest fixed point (not backward waves), values by fixed-point
iteration or by a dense solve of the full Bellman system (not the package's split solves), and
optima by value iteration or by enumerating every deterministic policy.

Tolerances used across the tabular tests are defined here, each with where it comes from.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator

import numpy as np
import scipy.sparse as sp
from hypothesis import strategies as st

# ---------------------------------------------------------------------------------------------
# Tolerances
# ---------------------------------------------------------------------------------------------

#: Machine epsilon of float64.
EPS = float(np.finfo(np.float64).eps)

#: Stopping threshold for the test-side fixed-point iterations: iterate until the sup-norm step is
#: below ``VI_STEP``; the error is then at most ``gamma / (1 - gamma) * VI_STEP`` (contraction).
VI_STEP = 1e-14


def linalg_atol(gamma: float, scale: float = 1.0, n: int = 64) -> float:
    """Round-off allowance for comparing two exact float64 evaluations of a discounted quantity.

    A direct solve of ``(I - gamma M) x = b`` has backward error ``O(n eps)`` and the condition
    number of ``I - gamma M`` (row sums of ``M`` at most 1) is at most ``(1 + gamma)/(1 - gamma)``,
    while ``|x| <= |b|_inf / (1 - gamma)``; hence a forward error of order
    ``n eps |b| / (1 - gamma)^2``. A factor 16 covers the fixed-point iteration's own stopping error
    (``VI_STEP / (1 - gamma)``, far below this) and the summation order of einsum vs. BLAS.
    """
    return 16.0 * n * EPS * max(1.0, scale) / (1.0 - gamma) ** 2


#: HiGHS is run with primal/dual feasibility tolerance 1e-9 (``fpo_ref.tabular.programs.LP_TOL``).
#: The optimum of an occupancy LP whose variables sum to ``1/(1 - gamma)`` then carries an error of
#: at most ``1e-9 * (S A) * max|r| / (1 - gamma)``; with ``S A <= 60``, ``|r| <= 4`` and
#: ``gamma <= 0.95`` that is below 5e-5 in the worst case and in practice ~1e-10. We use 1e-6 with a
#: relative part, the package's own acceptance level (``OBJECTIVE_ATOL``), so a test failure means
#: a wrong optimum, not solver noise.
LP_ATOL = 1e-6

#: cvxpy/Clarabel's default accuracy is ~1e-8 relative on the objective and on feasibility; we
#: allow 1e-7 for constraint satisfaction (KL <= delta/2 + CVX_ATOL) ...
CVX_ATOL = 1e-7
#: ... and 1e-6 (relative to max(1, |value|)) when comparing optima from two different methods
#: (Clarabel vs. SLSQP run to ftol 1e-14, or vs. bisection to 1e-15).
CVX_CMP_ATOL = 1e-6

#: Monte-Carlo checks accept a deviation of this many estimated standard errors. With fixed seeds
#: the tests are deterministic; 5 sigma makes a false alarm under a correct implementation a
#: ~6e-7 event per compared quantity (normal approximation), so even a few hundred compared
#: quantities stay far below one expected failure.
MC_SIGMAS = 5.0


# ---------------------------------------------------------------------------------------------
# Model access
# ---------------------------------------------------------------------------------------------


def dense_P(mdp) -> np.ndarray:
    """The transition tensor of ``mdp`` as a fresh dense ``(S, A, S)`` array (read from storage)."""
    n_s, n_a = mdp.r.shape
    if sp.issparse(mdp.P):
        return np.asarray(mdp.P.toarray(), dtype=np.float64).reshape(n_s, n_a, n_s)
    return np.array(mdp.P, dtype=np.float64)


def p_pi(P: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``P_pi[x, y] = sum_u pi[x, u] P[x, u, y]``."""
    return np.einsum("xu,xuy->xy", pi, P)


def r_pi(r: np.ndarray, pi: np.ndarray) -> np.ndarray:
    return np.einsum("xu,xu->x", pi, r)


# ---------------------------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------------------------


def fixed_point(b: np.ndarray, M: np.ndarray, gamma: float, max_iter: int = 100_000) -> np.ndarray:
    """Iterate ``x <- b + gamma M x`` from 0 until the sup-norm step is below ``VI_STEP``."""
    x = np.zeros_like(b, dtype=np.float64)
    for _ in range(max_iter):
        x_new = b + gamma * (M @ x)
        if np.max(np.abs(x_new - x)) < VI_STEP:
            return x_new
        x = x_new
    raise AssertionError("fixed-point iteration did not converge")


def value_iteration(P: np.ndarray, r: np.ndarray, pi: np.ndarray, gamma: float) -> np.ndarray:
    """``V^pi`` by iterating the policy's Bellman operator (Eq. 1)."""
    return fixed_point(r_pi(r, pi), p_pi(P, pi), gamma)


def value_solve(P: np.ndarray, r: np.ndarray, pi: np.ndarray, gamma: float) -> np.ndarray:
    """``V^pi`` by one dense solve of ``(I - gamma P_pi) V = r_pi``."""
    n = P.shape[0]
    return np.linalg.solve(np.eye(n) - gamma * p_pi(P, pi), r_pi(r, pi))


def cdf_solve(P: np.ndarray, c: np.ndarray, pi: np.ndarray, gamma: float) -> np.ndarray:
    """``F^pi`` from the *full* system ``F = c + (1 - c) gamma P_pi F`` in one dense solve."""
    n = P.shape[0]
    K = (1.0 - c)[:, None] * p_pi(P, pi)
    return np.linalg.solve(np.eye(n) - gamma * K, c.astype(np.float64))


def matrix_series(M: np.ndarray, gamma: float) -> np.ndarray:
    """``sum_t gamma^t M^t`` truncated when ``gamma^t`` (which bounds the row sums of the tail
    terms for a sub-stochastic ``M``) is below 1e-17."""
    n = M.shape[0]
    out = np.zeros((n, n))
    term = np.eye(n)
    coef = 1.0
    while coef > 1e-17:
        out += coef * term
        term = term @ M
        coef *= gamma
    return out


# ---------------------------------------------------------------------------------------------
# Reachability (boolean matrix algebra, no graph search)
# ---------------------------------------------------------------------------------------------


def support_graph(P: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """Bool ``adj[x, y]``: some ``u`` with ``pi(u|x) > 0`` and ``P(y|x,u) > 0`` (supports only)."""
    return np.einsum("xu,xuy->xy", (pi > 0).astype(np.int64), (P > 0).astype(np.int64)) > 0


def closure(adj: np.ndarray) -> np.ndarray:
    """Reflexive-transitive closure of a bool adjacency matrix by repeated boolean squaring."""
    n = adj.shape[0]
    R = adj.astype(bool) | np.eye(n, dtype=bool)
    while True:
        Ri = R.astype(np.int64)
        R_new = (Ri @ Ri) > 0
        if np.array_equal(R_new, R):
            return R
        R = R_new


def reachable_bf(P: np.ndarray, pi: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``R^pi(start)`` as a bool mask (Definition 1), from the closure."""
    R = closure(support_graph(P, pi))
    return R[np.asarray(start, dtype=bool)].any(axis=0)


def feasible_bf(P: np.ndarray, c: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``X^pi`` (Definition 2): states none of whose reachable states violates."""
    R = closure(support_graph(P, pi))
    return ~(R & (c == 1)[None, :]).any(axis=1)


def max_region_bf(P: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Greatest fixed point of ``X -> {x in X, c(x)=0, exists u: supp P(.|x,u) ⊆ X}`` (naive)."""
    X = c == 0
    while True:
        outside = (P[:, :, ~X] > 0).any(axis=2)  # (S, A): some successor leaves X
        X_new = X & (~outside).any(axis=1)
        if np.array_equal(X_new, X):
            return X
        X = X_new


def allowed_actions_bf(P: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Bool ``(S, A)``: every successor of ``(x, u)`` lies in ``region``."""
    return ~(P[:, :, ~region] > 0).any(axis=2)


def deterministic_policies(n_states: int, n_actions: int) -> Iterator[np.ndarray]:
    """Every deterministic stationary policy as a one-hot ``(S, A)`` array."""
    eye = np.eye(n_actions)
    for choice in itertools.product(range(n_actions), repeat=n_states):
        yield eye[list(choice)]


# ---------------------------------------------------------------------------------------------
# Optimal control references
# ---------------------------------------------------------------------------------------------


def optimal_safe_value(P: np.ndarray, r: np.ndarray, c: np.ndarray, gamma: float):
    """``V*_safe`` on the maximal feasible region by value iteration on the safe-restricted MDP.

    States: the maximal feasible region ``X_max`` (from :func:`max_region_bf`); actions at ``x``:
    those whose successors all stay in ``X_max``. Returns ``(V, region, allowed)`` with ``V = nan``
    outside ``X_max``.
    """
    region = max_region_bf(P, c)
    allowed = allowed_actions_bf(P, region) & region[:, None]
    idx = np.flatnonzero(region)
    V = np.full(P.shape[0], np.nan)
    if idx.size == 0:
        return V, region, allowed
    Pr = P[np.ix_(idx, np.arange(P.shape[1]), idx)]
    rr = r[idx]
    mask = allowed[idx]
    v = np.zeros(idx.size)
    for _ in range(200_000):
        q = rr + gamma * np.einsum("xuy,y->xu", Pr, v)
        v_new = np.where(mask, q, -np.inf).max(axis=1)
        if np.max(np.abs(v_new - v)) < VI_STEP:
            v = v_new
            break
        v = v_new
    else:
        raise AssertionError("safe value iteration did not converge")
    V[idx] = v
    return V, region, allowed


def min_cdf_vi(P: np.ndarray, c: np.ndarray, gamma: float) -> np.ndarray:
    """``F*(x) = min_pi F^pi(x)`` by iterating ``F <- c + (1 - c) gamma min_u E[F(x')]``."""
    F = np.zeros(P.shape[0])
    for _ in range(200_000):
        F_new = c + (1.0 - c) * gamma * np.einsum("xuy,y->xu", P, F).min(axis=1)
        if np.max(np.abs(F_new - F)) < VI_STEP:
            return F_new
        F = F_new
    raise AssertionError("min-CDF value iteration did not converge")


def kl_rows(pi: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``KL(pi(.|x) || ref(.|x))`` per row with ``0 log 0 = 0``."""
    out = np.zeros(pi.shape[0])
    for x in range(pi.shape[0]):
        m = pi[x] > 0
        out[x] = float(np.sum(pi[x, m] * np.log(pi[x, m] / ref[x, m])))
    return out


# ---------------------------------------------------------------------------------------------
# Hypothesis strategies (own, small, sparse supports so feasible regions are non-trivial)
# ---------------------------------------------------------------------------------------------

GAMMAS = (0.5, 0.8, 0.9, 0.95)


@st.composite
def distributions(draw, n: int, max_support: int) -> np.ndarray:
    """A distribution on ``n`` points with 1..max_support atoms and weights of small integers."""
    k = draw(st.integers(1, min(n, max_support)))
    support = draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k, unique=True))
    weights = np.array(draw(st.lists(st.integers(1, 5), min_size=k, max_size=k)), dtype=np.float64)
    out = np.zeros(n)
    out[support] = weights / weights.sum()
    return out


@st.composite
def mdp_arrays(draw, min_states: int = 2, max_states: int = 6, min_actions: int = 1, max_actions: int = 3,
               max_support: int = 3, min_violating: int = 1):
    """``(P, r, c, d_init, gamma)`` with at least ``min_violating`` violating states."""
    n_s = draw(st.integers(min_states, max_states))
    n_a = draw(st.integers(min_actions, max_actions))
    P = np.zeros((n_s, n_a, n_s))
    for x in range(n_s):
        for u in range(n_a):
            P[x, u] = draw(distributions(n_s, max_support))
    n_viol = draw(st.integers(min(min_violating, n_s), n_s - 1)) if n_s > 1 else 0
    viol = draw(st.lists(st.integers(0, n_s - 1), min_size=n_viol, max_size=n_viol, unique=True))
    c = np.zeros(n_s)
    c[viol] = 1.0
    # d_init: weights 0-3 on every state (so several initial states are common), at least one > 0.
    w = np.array(draw(st.lists(st.integers(0, 3), min_size=n_s, max_size=n_s)), dtype=np.float64)
    if w.sum() == 0:
        w[draw(st.integers(0, n_s - 1))] = 1.0
    d_init = w / w.sum()
    r = np.array(draw(st.lists(st.integers(-4, 4), min_size=n_s * n_a, max_size=n_s * n_a)),
                 dtype=np.float64).reshape(n_s, n_a) / 2.0
    gamma = draw(st.sampled_from(GAMMAS))
    return P, r, c, d_init, gamma


@st.composite
def policies(draw, n_states: int, n_actions: int, allow_zeros: bool = True) -> np.ndarray:
    """A policy; with ``allow_zeros`` rows may put zero mass on some actions (or be deterministic)."""
    rows = []
    for _ in range(n_states):
        if allow_zeros:
            rows.append(draw(distributions(n_actions, n_actions)))
        else:
            w = np.array(draw(st.lists(st.integers(1, 5), min_size=n_actions, max_size=n_actions)), float)
            rows.append(w / w.sum())
    return np.array(rows)


def to_sparse(P: np.ndarray) -> sp.csr_matrix:
    n_s, n_a, _ = P.shape
    return sp.csr_matrix(P.reshape(n_s * n_a, n_s))

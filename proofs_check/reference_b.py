"""Reference computations shared by the "B" checks (Theorem 1, Corollaries 1-2, the A.1/A.3 proof
steps and FPI).

Provides:

* tolerances: ``EPS``, :func:`roundoff_tol` (``64 * 8 * eps * max(1, scale) / (1 - gamma)^2``),
  ``VI_TOL`` (stopping guarantee of the value iterations here) and ``LP_TOL``;
* dense numpy reference computations (``ref_*``) from the definitions: :func:`ref_P`,
  ``ref_p_pi``, :func:`ref_support_graph`, :func:`ref_closure`, :func:`ref_reach`,
  :func:`ref_feasible_region`, :func:`ref_max_feasible_region`, :func:`ref_safe_actions`,
  :func:`ref_value`, :func:`ref_cdf`, :func:`ref_advantage`, :func:`ref_feasibility_advantage`,
  :func:`ref_distribution`, :func:`ref_safe_optimal_value` and :func:`ref_min_cdf` (value
  iterations), :func:`ref_deterministic_policies`, :func:`ref_evaluate_batch` and
  :func:`region_weights`;
* the Hypothesis strategy :func:`mdp_and_policy` (a previous policy with a non-trivial feasible
  region; a different strategy from :func:`proofs_check.reference_a.mdp_and_policy`).

``EPS`` and ``ref_p_pi`` are :data:`proofs_check.reference_a.EPS64` and
:func:`proofs_check.reference_a.ref_policy_matrix` (the two modules had identical definitions).
Note that ``roundoff_tol``, ``ref_cdf``, ``ref_feasibility_advantage`` and ``mdp_and_policy``
exist in both modules with *different* signatures and behaviour.

Independence from ``fpo_ref.tabular``: no function of ``fpo_ref.tabular`` (``cdf``,
``region_wise_step``, the LP programs, ...) is called here; everything is plain numpy from the
definitions. What is used is the model container :class:`fpo_ref.tabular.FiniteMDP`: the helpers
read its fields ``P`` (:func:`ref_P` densifies a scipy-sparse one itself), ``r``, ``c``,
``d_init``, ``gamma``, ``n_states`` and ``n_actions``, and :func:`mdp_and_policy` draws from
:mod:`proofs_check.strategies` and builds modified models with the ``FiniteMDP`` constructor (and
its input validation).
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse as sp
from hypothesis import strategies as st

from fpo_ref.tabular import FiniteMDP
from proofs_check.reference_a import EPS64 as EPS
from proofs_check.reference_a import ref_policy_matrix as ref_p_pi
from proofs_check.strategies import mdps, policies

# ---------------------------------------------------------------------------------------------
# Tolerances (each with its origin)
# ---------------------------------------------------------------------------------------------


def roundoff_tol(gamma: float, scale: float = 1.0) -> float:
    """Allowance for comparing two exact float64 evaluations of a discounted quantity.

    A dense solve of ``(I - gamma M) x = b`` (row sums of ``M`` at most 1) has backward error
    ``O(n eps)`` and condition number at most ``(1 + gamma) / (1 - gamma)``, with
    ``|x| <= |b| / (1 - gamma)``: a forward error of order ``n eps |b| / (1 - gamma)^2``. With
    ``n <= 8`` states, a factor 64 covers ``n`` and the different summation orders.
    """
    return 64.0 * 8 * EPS * max(1.0, scale) / (1.0 - gamma) ** 2


#: Stopping guarantee of the test-side value iterations: iterate until the sup-norm step is below
#: ``VI_TOL (1 - gamma) / gamma``; by the gamma-contraction the iterate is then within ``VI_TOL``
#: of the fixed point.
VI_TOL = 1e-11

#: Agreement between an LP-based optimum and an independent one. HiGHS runs with primal/dual
#: feasibility tolerance 1e-9 (``fpo_ref.tabular.programs.LP_TOL``); an occupancy LP's variables
#: sum to at most ``1/(1 - gamma) <= 100`` and ``|r| <= 1`` here, so an optimal-up-to-tolerance
#: vertex is within ``1e-9 * 100 = 1e-7`` of the optimum. The policy read off that vertex is
#: evaluated exactly, so its objective carries the same error (plus VI_TOL and round-off).
LP_TOL = 1e-7


# ---------------------------------------------------------------------------------------------
# Independent dense reference computations (no fpo_ref code)
# ---------------------------------------------------------------------------------------------


def ref_P(mdp: FiniteMDP) -> np.ndarray:
    """The transition tensor as a fresh dense ``(S, A, S)`` array, read from the model's storage."""
    n_s, n_a = mdp.r.shape
    if sp.issparse(mdp.P):
        return np.asarray(mdp.P.toarray(), dtype=np.float64).reshape(n_s, n_a, n_s)
    return np.array(mdp.P, dtype=np.float64)


def ref_support_graph(P: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """Bool ``(S, S)``: ``x -> y`` iff ``pi(u|x) > 0`` and ``P(y|x,u) > 0`` for some ``u``."""
    return np.any((pi[:, :, None] > 0) & (P > 0), axis=1)


def ref_closure(adj: np.ndarray) -> np.ndarray:
    """Reflexive-transitive closure of a bool adjacency matrix, by repeated boolean squaring."""
    n = adj.shape[0]
    reach = adj | np.eye(n, dtype=bool)
    while True:
        nxt = (reach.astype(np.int64) @ reach.astype(np.int64)) > 0
        if np.array_equal(nxt, reach):
            return reach
        reach = nxt


def ref_reach(P: np.ndarray, pi: np.ndarray, start: np.ndarray) -> np.ndarray:
    """``R^pi(X)`` for the bool mask ``start`` (Definition 1, ``t = 0`` included)."""
    return np.any(ref_closure(ref_support_graph(P, pi))[start], axis=0)


def ref_feasible_region(mdp: FiniteMDP, pi: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """``X^pi``: states none of whose reachable states violates (Definition 2)."""
    P = ref_P(mdp) if P is None else P
    closure = ref_closure(ref_support_graph(P, pi))
    return ~np.any(closure[:, mdp.c == 1.0], axis=1)


def ref_max_feasible_region(mdp: FiniteMDP, P: np.ndarray | None = None) -> np.ndarray:
    """Greatest fixed point of ``X -> {x in X : c(x) = 0, exists u, supp P(.|x,u) ⊆ X}``."""
    P = ref_P(mdp) if P is None else P
    region = mdp.c == 0.0
    while True:
        safe = ref_safe_actions(P, region)
        nxt = region & safe.any(axis=1)
        if np.array_equal(nxt, region):
            return region
        region = nxt


def ref_safe_actions(P: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Bool ``(S, A)``: the pairs whose successors all lie in ``region``."""
    return ~np.any((P > 0) & ~region[None, None, :], axis=2)


def ref_value(mdp: FiniteMDP, pi: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """``V^pi`` by a dense solve of ``(I - gamma P_pi) V = r_pi`` (Eq. 1)."""
    P = ref_P(mdp) if P is None else P
    n = P.shape[0]
    r_pi = np.einsum("xu,xu->x", pi, mdp.r)
    return np.linalg.solve(np.eye(n) - mdp.gamma * ref_p_pi(P, pi), r_pi)


def ref_cdf(mdp: FiniteMDP, pi: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """``F^pi`` by one dense solve of the full system ``F = c + (1 - c) gamma P_pi F`` (Def. 4)."""
    P = ref_P(mdp) if P is None else P
    n = P.shape[0]
    keep = 1.0 - np.asarray(mdp.c)
    return np.linalg.solve(np.eye(n) - mdp.gamma * keep[:, None] * ref_p_pi(P, pi), np.asarray(mdp.c))


def ref_advantage(mdp: FiniteMDP, pi: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """``A^pi(x, u) = r(x, u) + gamma E[V^pi(x')] - V^pi(x)``."""
    P = ref_P(mdp) if P is None else P
    v = ref_value(mdp, pi, P)
    return mdp.r + mdp.gamma * P @ v - v[:, None]


def ref_feasibility_advantage(mdp: FiniteMDP, pi: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """``A_F^pi(x, u) = c(x) + (1 - c(x)) gamma E[F^pi(x')] - F^pi(x)`` (Theorem 2)."""
    P = ref_P(mdp) if P is None else P
    f = ref_cdf(mdp, pi, P)
    c = np.asarray(mdp.c)[:, None]
    return c + (1.0 - c) * mdp.gamma * (P @ f) - f[:, None]


def ref_distribution(mdp: FiniteMDP, pi: np.ndarray, prefix: bool = False,
                     P: np.ndarray | None = None) -> np.ndarray:
    """``d^pi[x0, x]`` (or the prefix ``d_0^pi`` with ``prefix=True``), rows are start states.

    ``(1 - gamma) sum_t gamma^t M^t`` with ``M = P_pi`` (or ``diag(1 - c) P_pi``: a path stops
    counting after its first violating state, which itself is counted), by a dense inverse.
    """
    P = ref_P(mdp) if P is None else P
    n = P.shape[0]
    M = ref_p_pi(P, pi)
    if prefix:
        M = (1.0 - np.asarray(mdp.c))[:, None] * M
    return (1.0 - mdp.gamma) * np.linalg.inv(np.eye(n) - mdp.gamma * M)


def ref_safe_optimal_value(mdp: FiniteMDP, region: np.ndarray, P: np.ndarray | None = None) -> np.ndarray:
    """``V*_M``: value iteration on the MDP restricted to ``region`` and its safe actions.

    ``region`` must be closed (every state has a safe action), e.g. the maximal feasible region.
    Entries outside ``region`` are NaN. Stops when the step is below ``VI_TOL (1-gamma)/gamma``.
    """
    P = ref_P(mdp) if P is None else P
    gamma = mdp.gamma
    safe = ref_safe_actions(P, region) & region[:, None]
    v = np.zeros(P.shape[0])
    while True:
        q = np.where(safe, mdp.r + gamma * P @ v, -np.inf)
        nxt = np.where(region, q.max(axis=1, initial=-np.inf), 0.0)
        step = np.max(np.abs(nxt - v))
        v = nxt
        if step <= VI_TOL * (1.0 - gamma) / gamma:
            return np.where(region, v, np.nan)


def ref_min_cdf(mdp: FiniteMDP, P: np.ndarray | None = None) -> np.ndarray:
    """``F* = min_pi F^pi`` by value iteration on ``F = c + (1 - c) gamma min_u E[F(x')]`` from 0."""
    P = ref_P(mdp) if P is None else P
    gamma = mdp.gamma
    c = np.asarray(mdp.c)
    f = np.zeros(P.shape[0])
    while True:
        nxt = c + (1.0 - c) * gamma * (P @ f).min(axis=1)
        step = np.max(np.abs(nxt - f))
        f = nxt
        if step <= VI_TOL * (1.0 - gamma) / gamma:
            return f


def ref_deterministic_policies(n_states: int, n_actions: int) -> np.ndarray:
    """All ``A^S`` deterministic policies as one-hot arrays of shape ``(A^S, S, A)``."""
    acts = np.array(list(itertools.product(range(n_actions), repeat=n_states)), dtype=np.int64)
    return np.eye(n_actions)[acts]


def ref_evaluate_batch(mdp: FiniteMDP, pis: np.ndarray, P: np.ndarray | None = None):
    """``(V, F, X)`` for a batch of policies ``(N, S, A)``: values, CDFs and feasible regions."""
    P = ref_P(mdp) if P is None else P
    n = P.shape[0]
    gamma, c = mdp.gamma, np.asarray(mdp.c)
    p_pi = np.einsum("nxu,xuy->nxy", pis, P)
    r_pi = np.einsum("nxu,xu->nx", pis, mdp.r)
    eye = np.eye(n)[None]
    v = np.linalg.solve(eye - gamma * p_pi, r_pi[..., None])[..., 0]
    f = np.linalg.solve(eye - gamma * (1.0 - c)[None, :, None] * p_pi,
                        np.broadcast_to(c, r_pi.shape)[..., None])[..., 0]
    reach = (np.einsum("nxu,xuy->nxy", (pis > 0).astype(float), (P > 0).astype(float)) > 0) | (eye > 0)
    while True:
        nxt = (reach.astype(np.int64) @ reach.astype(np.int64)) > 0
        if np.array_equal(nxt, reach):
            break
        reach = nxt
    feasible = ~np.any(reach[:, :, c == 1.0], axis=2)
    return v, f, feasible


def region_weights(mdp: FiniteMDP, pi_k: np.ndarray, P: np.ndarray | None = None):
    """``(region_k, mu_I, mu_O)``: ``X^{pi_k}`` and ``d_init`` restricted to ``I`` and ``O``."""
    region = ref_feasible_region(mdp, pi_k, P)
    d = np.asarray(mdp.d_init)
    return region, np.where(region, d, 0.0), np.where(region, 0.0, d)


def ref_optima_vi(mdp: FiniteMDP, pi_k: np.ndarray, P: np.ndarray):
    """Optima of Problems (7) and (8) by value iteration: ``(region_k, mu_I, mu_O, m, opt_7, opt_8)``.

    ``opt_7 = sum_I d_init V*_M`` (value iteration on the safe-restricted MDP) and
    ``opt_8 = sum_O d_init F*`` (min-CDF value iteration); ``m`` is the maximal feasible region.
    """
    region_k, mu_i, mu_o = region_weights(mdp, pi_k, P)
    m = ref_max_feasible_region(mdp, P)
    v_star = ref_safe_optimal_value(mdp, m, P)
    opt7 = float(np.sum(mu_i[region_k] * v_star[region_k])) if region_k.any() else 0.0
    opt8 = float(mu_o @ ref_min_cdf(mdp, P))
    return region_k, mu_i, mu_o, m, opt7, opt8


@st.composite
def mdp_and_policy(draw, max_states: int = 8, max_actions: int = 4, min_states: int = 2,
                   extra_safe_actions: bool = False):
    """A strategy model and a previous policy ``pi_k`` with a non-trivial feasible region.

    A local tweak of the shared strategies (which alone give ``X_init ∩ X^{pi_k} = ∅`` in about
    99% of draws, leaving Problem (7) trivial): ``pi_k`` is projected onto the safe actions of the
    maximal feasible region ``M`` on all of ``M`` (optionally mixed half-half with the uniform
    policy on the safe actions, so that a trust-region step has room to move inside the region),
    on a random part of it, or left as drawn;
    ``d_init`` is mostly redrawn so that its support meets ``M`` and its complement; and where
    ``M = ∅`` (about 40% of the shared models) a safe state mostly gets an absorbing action. With
    ``extra_safe_actions`` some actions of states of ``M`` are redirected into ``M`` (``M`` does not
    change), so that the region offers choices (the shared models mostly have one safe action).
    """
    mdp = draw(mdps(min_states=min_states, max_states=max_states, max_actions=max_actions, sparse=None))
    n_s, n_a = mdp.n_states, mdp.n_actions
    pi = np.array(draw(policies(n_s, n_a)))
    P = ref_P(mdp)
    m = ref_max_feasible_region(mdp, P)
    if not m.any() and draw(st.sampled_from([True, True, True, False])):
        # About 40% of the shared models have M = ∅; give a safe state an absorbing action.
        x = draw(st.sampled_from(np.flatnonzero(mdp.c == 0.0).tolist()))
        u = draw(st.integers(0, n_a - 1))
        P[x, u] = 0.0
        P[x, u, x] = 1.0
        mdp = FiniteMDP(P.copy(), mdp.r, mdp.c, mdp.d_init, mdp.gamma)
        m = ref_max_feasible_region(mdp, P)
    if extra_safe_actions and m.any():
        # Redirect some actions of states of M to a state of M: M is unchanged (its states only gain
        # safe options), but the region gets actions to choose between.
        m_states = np.flatnonzero(m).tolist()
        for x in m_states:
            if draw(st.booleans()):
                u = draw(st.integers(0, n_a - 1))
                P[x, u] = 0.0
                P[x, u, draw(st.sampled_from(m_states))] = 1.0
        mdp = FiniteMDP(P.copy(), mdp.r, mdp.c, mdp.d_init, mdp.gamma)
        assert np.array_equal(ref_max_feasible_region(mdp, P), m)
    if m.any() and draw(st.sampled_from([True, True, True, False])):
        x_in = draw(st.sampled_from(np.flatnonzero(m).tolist()))
        others = [x for x in range(n_s) if x != x_in]
        x_out = draw(st.sampled_from(others))
        extra = draw(st.lists(st.integers(0, n_s - 1), max_size=n_s, unique=True))
        support = sorted({x_in, x_out, *extra})
        weights = np.array(draw(st.lists(st.integers(1, 4), min_size=len(support), max_size=len(support))))
        d_init = np.zeros(n_s)
        d_init[support] = weights / weights.sum()
        mdp = FiniteMDP(mdp.P, mdp.r, mdp.c, d_init, mdp.gamma)
    kind = draw(st.sampled_from(["safe on M, full safe support", "safe on M", "safe on part of M",
                                 "as drawn"]))
    if kind != "as drawn" and m.any():
        safe = ref_safe_actions(P, m)
        part = m if kind.startswith("safe on M") else m & np.array(draw(st.lists(st.booleans(), min_size=n_s,
                                                                                 max_size=n_s)))
        for x in np.flatnonzero(part):
            row = pi[x] * safe[x]
            pi[x] = row / row.sum() if row.sum() > 0 else safe[x] / safe[x].sum()
            if kind == "safe on M, full safe support":
                pi[x] = 0.5 * pi[x] + 0.5 * safe[x] / safe[x].sum()
    return mdp, pi

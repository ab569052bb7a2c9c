r"""The region-wise step of Sec. 4.1 (Problems 7, 8, 10 and Eq. 9) and feasible policy iteration.

Given the previous policy ``pi_k`` let ``X^{pi_k}`` be its feasible region (exact, by graph search),
``I = X_init ∩ X^{pi_k}`` and ``O = X_init \ X^{pi_k}`` with ``X_init = {d_init > 0}``, and write
``mu_I = d_init 1_I``, ``mu_O = d_init 1_O``.

Occupancy measures
------------------
For a start measure ``mu`` and a policy ``pi`` the (unnormalised) discounted occupancy
``q(x, u) = sum_t gamma^t P(x_t = x, u_t = u | x_0 ~ mu, pi)`` satisfies the flow equations

``sum_u q(y, u) = mu(y) + gamma sum_{x,u} P(y | x, u) q(x, u)``,  ``q >= 0``,

and conversely every non-negative solution is the occupancy of the policy
``pi(u | x) = q(x, u) / sum_u q(x, u)`` (at states with positive occupancy). Two facts make the
paper's problems linear programs in ``q``:

* ``sum_x mu(x) V^pi(x) = sum_{x,u} q(x, u) r(x, u)``;
* ``sum_x mu(x) F^pi(x) = 0`` iff no violating state is reachable from ``supp(mu)``, iff
  ``q(x, .) = 0`` at every violating ``x`` (``q(x) > 0`` exactly on the reachable set).

What is done at states the occupancy does not visit
---------------------------------------------------
An occupancy only determines the policy on the states it visits (the reachable set
``R^pi(supp mu)``). Elsewhere the paper's problems do not constrain the policy at all. The
solvers here put ``pi_k`` there (``unvisited="keep"``, the default: a state that no start state can
reach is left as it was), or, with ``unvisited="optimal"``, a policy that is optimal from every
state (obtained from a second LP whose start weights are positive on every state where that is
possible). The reported optima are always those of the paper's problems with ``d_init`` weights.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from typing import Any, Literal

import highspy
import numpy as np
import scipy.sparse as sp

from fpo_ref.tabular.evaluation import cdf, value
from fpo_ref.tabular.linalg import resolvent_solve
from fpo_ref.tabular.mdp import FiniteMDP, as_policy
from fpo_ref.tabular.reachability import (
    feasible_region,
    max_feasible_region,
    reachable_set,
    safe_actions,
)

__all__ = [
    "HIGHS_MAX_PAIRS",
    "LP_TOL",
    "OBJECTIVE_ATOL",
    "FPIIterate",
    "FPIResult",
    "LPResult",
    "ProgramError",
    "RegionWiseStep",
    "feasible_policy_iteration",
    "region_wise_step",
    "solve_inside",
    "solve_outside",
]

#: Primal and dual feasibility tolerance passed to HiGHS. Its default (1e-7) is loose for
#: occupancies that sum to 1/(1-gamma); 1e-9 is about 1e7 ulps of the largest entry and is
#: reliably reached by the dual simplex on the models used here.
LP_TOL = 1e-9

#: Agreement required between an LP optimum and the exactly evaluated objective of the policy
#: extracted from it. The LP's objective carries its feasibility error ``LP_TOL`` times the size
#: of the rewards and of ``1/(1 - gamma)``; 1e-6 leaves margin for gamma up to 0.99.
OBJECTIVE_ATOL = 1e-6

#: Above this many state-action pairs, ``method="auto"`` solves the occupancy LPs by policy
#: iteration with an optimality certificate instead of HiGHS (see ``_solve_with_policy_iteration``):
#: HiGHS' LU of grid-structured bases fills in badly, 3 s at 5*10^4 pairs but 40 s at 2*10^5.
HIGHS_MAX_PAIRS = 60_000

Unvisited = Literal["keep", "optimal"]
Method = Literal["auto", "highs", "policy-iteration"]


class ProgramError(RuntimeError):
    """An optimisation program was infeasible, failed, or returned an inconsistent solution."""


@dataclass(frozen=True, eq=False)
class LPResult:
    """Solution of Problem (7) or (8) as an occupancy-measure LP.

    Attributes
    ----------
    problem : the paper's problem (``"Problem (7)"`` or ``"Problem (8)"``).
    policy : the extracted policy, ``(S, A)``.
    objective : the problem's objective evaluated exactly (linear solves) at ``policy``.
    optimum : the LP's optimal value (the problem's optimum).
    occupancy : the optimal occupancy ``q``, ``(S, A)`` (zeros when the problem is trivial).
    visited : states with positive occupancy, ``R^policy(supp mu)``.
    solver, status, message : how the LP was solved (``"trivial"`` when ``mu = 0``).
    tolerance : the feasibility tolerance given to the solver.
    """

    problem: str
    policy: np.ndarray
    objective: float
    optimum: float
    occupancy: np.ndarray
    visited: np.ndarray
    solver: str
    status: str
    message: str
    tolerance: float


@dataclass(frozen=True, eq=False)
class RegionWiseStep:
    """``pi_{k+1}`` of Eq. (9) with the exact objective values of Problems (7), (8), (10).

    ``objective_*`` are evaluated exactly at ``policy``; ``optimum_*`` are the optima it is compared
    to: those of the LPs for (7) and (8), and ``optimum_7 - optimum_8`` for (10), an upper bound on
    (10)'s optimum that Theorem 1 asserts is attained.
    """

    policy: np.ndarray
    pi_in: LPResult
    pi_out: LPResult
    shared_region: np.ndarray  # R^{pi_in}(X_init ∩ X^{pi_k}), where pi_{k+1} = pi_in
    feasible_region_k: np.ndarray
    feasible_region_next: np.ndarray
    objective_7: float
    objective_8: float
    objective_10: float
    optimum_7: float
    optimum_8: float
    optimum_10: float
    constraint_value: float  # E_{d_init}[1[F^{pi_k} <= 0] F^{pi_{k+1}}], must be 0
    constraint_satisfied: bool  # X_init ∩ X^{pi_k} ⊆ X^{pi_{k+1}}, checked on supports


@dataclass(frozen=True, eq=False)
class FPIIterate:
    """One iterate of feasible policy iteration: ``pi_k`` and its exact quantities."""

    k: int
    policy: np.ndarray
    feasible_region: np.ndarray
    value: np.ndarray
    cdf: np.ndarray
    objective_10: float  # Problem (10)'s objective at pi_k, with pi_k's own region indicators


@dataclass(frozen=True, eq=False)
class FPIResult:
    """All iterates ``pi_0, pi_1, ...`` and the steps between them."""

    iterates: tuple[FPIIterate, ...]
    steps: tuple[RegionWiseStep, ...]
    converged: bool
    tolerance: float = field(default=OBJECTIVE_ATOL)

    @property
    def policy(self) -> np.ndarray:
        return self.iterates[-1].policy


def _flow_matrix(mdp: FiniteMDP, keep_rows: np.ndarray | None = None) -> sp.csr_matrix:
    """``E - gamma P^T`` (optionally ``E - gamma (diag(keep) P)^T``): the flow equations' matrix."""
    n_s, n_a = mdp.n_states, mdp.n_actions
    P = sp.csr_matrix(mdp.transitions_sa())
    if keep_rows is not None:
        P = sp.diags(np.repeat(keep_rows, n_a)) @ P
    E = sp.kron(sp.identity(n_s), np.ones((1, n_a)), format="csr")
    return sp.csr_matrix(E - mdp.gamma * P.T)


def _solve_occupancy_lp(
    mdp: FiniteMDP,
    weights: np.ndarray,
    cost: np.ndarray,
    allowed: np.ndarray,
    keep_rows: np.ndarray | None,
    problem: str,
    start_actions: np.ndarray,
    method: Method,
) -> tuple[np.ndarray, float, str, str]:
    """min cost·q  s.t. flow(q) = weights, q >= 0, q = 0 off ``allowed``.

    Returns ``(q, optimum, solver, status)``.

    ``method="highs"`` solves the LP with HiGHS (:func:`_solve_with_highs`); ``"policy-iteration"``
    with Howard's policy iteration and an explicit LP optimality certificate
    (:func:`_solve_with_policy_iteration`); ``"auto"`` picks HiGHS up to
    :data:`HIGHS_MAX_PAIRS` state-action pairs and policy iteration above.
    """
    if method not in ("auto", "highs", "policy-iteration"):
        raise ValueError(f"method must be 'auto', 'highs' or 'policy-iteration', got {method!r}")
    if method == "highs" or (method == "auto" and cost.size <= HIGHS_MAX_PAIRS):
        upper = np.where(allowed.ravel(), np.inf, 0.0)
        q, opt, status = _solve_with_highs(mdp, weights, cost, upper, keep_rows, problem, start_actions)
        return q, opt, "highs-primal-simplex", status
    q, opt, status = _solve_with_policy_iteration(mdp, weights, cost, allowed, keep_rows, problem,
                                                  start_actions)
    return q, opt, "policy-iteration+certificate", status


_HIGHS_STARTED = False


def _new_highs() -> highspy.Highs:
    """A silent HiGHS instance. The first one in a process prints a banner on the C-level stdout
    before any option can be set; it is sent to /dev/null so that it does not break the tables
    that the demo and benchmarks print."""
    global _HIGHS_STARTED
    if _HIGHS_STARTED:
        h = highspy.Highs()
    else:
        sys.stdout.flush()
        saved, devnull = os.dup(1), os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        try:
            h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            os.close(devnull)
        _HIGHS_STARTED = True
    h.setOptionValue("output_flag", False)
    return h


def _solve_with_highs(
    mdp: FiniteMDP,
    weights: np.ndarray,
    cost: np.ndarray,
    upper: np.ndarray,
    keep_rows: np.ndarray | None,
    problem: str,
    start_actions: np.ndarray,
) -> tuple[np.ndarray, float, str]:
    """min cost·q  s.t. flow(q) = weights, 0 <= q <= upper, by HiGHS' primal simplex.

    The simplex starts from the basis of the deterministic policy ``start_actions`` (one basic pair
    per state; the row itself is basic where that pair is fixed at 0), which is primal feasible:
    its occupancy solves the flow equations and is non-negative. The callers pass the policy found
    by :func:`_policy_iteration_start`, so HiGHS mostly certifies optimality (the reduced costs
    are the Bellman residuals) instead of searching; on 10^4-state grids this is about ten times
    faster than a cold start, the dual simplex or the interior-point method. If the
    warm start is rejected, HiGHS is rerun from scratch with its default strategy. Raises
    ProgramError unless HiGHS reports an optimal solution.
    """
    A = sp.csc_matrix(_flow_matrix(mdp, keep_rows))
    n_cols, n_rows = cost.size, A.shape[0]
    h = _new_highs()
    h.setOptionValue("simplex_strategy", 4)  # primal simplex
    h.setOptionValue("primal_feasibility_tolerance", LP_TOL)
    h.setOptionValue("dual_feasibility_tolerance", LP_TOL)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n_cols, n_rows
    lp.col_cost_ = np.asarray(cost, dtype=np.float64)
    lp.col_lower_ = np.zeros(n_cols)
    lp.col_upper_ = np.where(np.isinf(upper), highspy.kHighsInf, upper)
    lp.row_lower_ = lp.row_upper_ = np.asarray(weights, dtype=np.float64)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = A.indptr
    lp.a_matrix_.index_ = A.indices
    lp.a_matrix_.value_ = A.data
    h.passModel(lp)
    basis = highspy.HighsBasis()
    col = np.full(n_cols, highspy.HighsBasisStatus.kLower)
    row = np.full(n_rows, highspy.HighsBasisStatus.kLower)
    pairs = np.arange(n_rows) * mdp.n_actions + start_actions
    usable = np.asarray(lp.col_upper_)[pairs] > 0
    col[pairs[usable]] = highspy.HighsBasisStatus.kBasic
    row[~usable] = highspy.HighsBasisStatus.kBasic
    basis.col_status = list(col)
    basis.row_status = list(row)
    basis.valid = True
    basis.alien = False  # a square, non-singular basis: skip the rank-revealing alien path
    h.setOptionValue("presolve", "off")
    h.setBasis(basis)
    h.run()
    status = h.getModelStatus()
    if status != highspy.HighsModelStatus.kOptimal:
        h.clearSolver()
        h.setOptionValue("presolve", "choose")
        h.setOptionValue("simplex_strategy", 0)
        h.run()
        status = h.getModelStatus()
    if status != highspy.HighsModelStatus.kOptimal:
        name = h.modelStatusToString(status)
        raise ProgramError(f"{problem}: the occupancy LP failed (HiGHS status {name})")
    x = np.asarray(h.getSolution().col_value)
    q = np.clip(x, 0.0, None).reshape(mdp.n_states, mdp.n_actions)
    return q, float(h.getInfo().objective_function_value), h.modelStatusToString(status)


def _policy_iteration_start(
    mdp: FiniteMDP,
    cost: np.ndarray,
    allowed: np.ndarray,
    keep_rows: np.ndarray | None,
    start: np.ndarray,
    problem: str,
    max_iter: int = 1000,
    vi_sweeps: int = 2000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Howard's policy iteration for ``min_u cost(x,u) + gamma keep(x) E[J(x')]`` over ``allowed``.

    Returns the final deterministic policy, its exact cost-to-go ``J`` and the one-step lookahead
    ``cost + gamma keep P J`` (``(S, A)``). Each evaluation is an exact linear solve; an action is
    switched only if it improves by more than round-off, which rules out cycling.

    Plain policy iteration needs about one iteration per step of distance over plateaus where the
    current values are tied (e.g. far from a grid's goal), so it starts from the greedy policy of
    value iteration run from ``start``'s values: cheap sweeps (one sparse product each) until the
    values stop changing at float precision or ``vi_sweeps`` sweeps. This only chooses where
    policy iteration starts; its fixed point, not the sweeps, is the result.
    """
    n_s, n_a = mdp.n_states, mdp.n_actions
    P_sa = mdp.transitions_sa()
    keep = np.ones(n_s) if keep_rows is None else keep_rows
    has_action = allowed.any(axis=1)
    keep = np.where(has_action, keep, 0.0)
    # Disallowed pairs cost +inf; states with no allowed pair get 0 everywhere (they are never
    # visited: no allowed pair leads to them).
    cost_sa = np.where(allowed, cost.reshape(n_s, n_a), np.inf)
    cost_sa[~has_action] = 0.0
    act = start.copy()

    def lookahead(J: np.ndarray) -> np.ndarray:
        return cost_sa + mdp.gamma * keep[:, None] * np.asarray(P_sa @ J).reshape(n_s, n_a)

    rows = np.arange(n_s) * n_a + act
    P_det = P_sa[rows]
    P_det = sp.diags(keep) @ P_det if sp.issparse(P_det) else keep[:, None] * P_det
    J = resolvent_solve(P_det, np.where(has_action, cost_sa[np.arange(n_s), act], 0.0), mdp.gamma)
    for _ in range(vi_sweeps):
        J_new = np.min(lookahead(J), axis=1)
        change = float(np.max(np.abs(J_new - J)))
        J = J_new
        if change <= 1e-14 * max(1.0, float(np.max(np.abs(J)))):
            break
    look = lookahead(J)
    better = look[np.arange(n_s), act] - np.min(look, axis=1) > 1e-12 * max(1.0, float(np.max(np.abs(J))))
    act = np.where(has_action & better, np.argmin(look, axis=1), act)
    for _ in range(max_iter):
        rows = np.arange(n_s) * n_a + act
        P_det = P_sa[rows]
        P_det = sp.diags(keep) @ P_det if sp.issparse(P_det) else keep[:, None] * P_det
        c_det = np.where(has_action, cost.reshape(n_s, n_a)[np.arange(n_s), act], 0.0)
        J = resolvent_solve(P_det, c_det, mdp.gamma)
        q = lookahead(J)
        best = np.argmin(q, axis=1)
        cur = q[np.arange(n_s), act]
        gain = cur - q[np.arange(n_s), best]
        switch = has_action & (gain > 1e-12 * max(1.0, float(np.max(np.abs(J)))))
        if not switch.any():
            break
        act = np.where(switch, best, act)
    else:
        raise ProgramError(f"{problem}: policy iteration did not converge in {max_iter} iterations")
    return act, J, q


def _solve_with_policy_iteration(
    mdp: FiniteMDP,
    weights: np.ndarray,
    cost: np.ndarray,
    allowed: np.ndarray,
    keep_rows: np.ndarray | None,
    problem: str,
    start_actions: np.ndarray,
) -> tuple[np.ndarray, float, str]:
    """The occupancy LP solved by Howard's policy iteration, with its optimality certified.

    Policy iteration is a simplex method on the dual LP ``max <weights, J>`` s.t.
    ``J(x) <= cost(x,u) + gamma keep(x) E[J(x')]`` for allowed pairs. At its fixed point ``act``,
    ``J`` (an exact linear solve) is dual feasible up to the reduced costs
    ``rc = cost + gamma keep P J - J``, which are checked to be ``>= -LP_TOL``; the primal
    ``q`` (the occupancy of ``act`` from ``weights``, another exact solve) is feasible and
    complementary (``q > 0`` only where ``rc = 0``), so ``<cost, q> = <weights, J>`` is the LP
    optimum with the same tolerance that HiGHS is given. Used for large models, where HiGHS'
    basis factorisation of the two-dimensional grid structure fills in badly.
    """
    act, J, qvals = _policy_iteration_start(mdp, cost, allowed, keep_rows, start_actions, problem)
    n_s, n_a = mdp.n_states, mdp.n_actions
    has_action = allowed.any(axis=1)
    rc = qvals - J[:, None]
    worst = float(np.min(np.where(allowed, rc, np.inf), initial=np.inf))
    if worst < -LP_TOL * max(1.0, float(np.max(np.abs(J)))):
        raise ProgramError(f"{problem}: policy iteration ended with a reduced cost of {worst!r}")
    keep = np.where(has_action, 1.0 if keep_rows is None else keep_rows, 0.0)
    rows = np.arange(n_s) * n_a + act
    P_det = mdp.transitions_sa()[rows]
    P_det = sp.diags(keep) @ P_det if sp.issparse(P_det) else keep[:, None] * P_det
    occ = resolvent_solve(P_det, np.asarray(weights, dtype=np.float64), mdp.gamma, transpose=True)
    q = np.zeros((n_s, n_a))
    q[np.arange(n_s)[has_action], act[has_action]] = np.clip(occ[has_action], 0.0, None)
    return q, float(np.dot(weights, J)), f"optimal (min reduced cost {worst:.2e})"


def _policy_from_occupancy(q: np.ndarray, fallback: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mass = q.sum(axis=1)
    visited = mass > 0
    pi = fallback.copy()
    pi[visited] = q[visited] / mass[visited, None]
    return pi, visited


def _check_options(unvisited: Any, method: Any) -> None:
    if unvisited not in ("keep", "optimal"):
        raise ValueError(f"unvisited must be 'keep' or 'optimal', got {unvisited!r}")
    if method not in ("auto", "highs", "policy-iteration"):
        raise ValueError(f"method must be 'auto', 'highs' or 'policy-iteration', got {method!r}")


def _trivial(problem: str, pi_k: np.ndarray) -> LPResult:
    n_s = pi_k.shape[0]
    return LPResult(problem, pi_k.copy(), 0.0, 0.0, np.zeros_like(pi_k), np.zeros(n_s, bool),
                    "none", "trivial", "no initial mass on this region", LP_TOL)


def solve_inside(
    mdp: FiniteMDP, pi_k: Any, unvisited: Unvisited = "keep", method: Method = "auto"
) -> LPResult:
    r"""Problem (7): ``max E_{d_init}[1[F^{pi_k} <= 0] V^pi]`` s.t. ``E_{d_init}[1[F^{pi_k}<=0] F^pi] <= 0``.

    Why this LP is Problem (7): the objective is ``sum_x mu_I(x) V^pi(x) = <q, r>`` for the
    occupancy ``q`` of ``pi`` from ``mu_I``. Since ``F^pi >= 0``, the constraint says ``F^pi = 0``
    on ``I``, i.e. no violating state is reachable from ``I``, i.e. ``q(x, .) = 0`` at every
    violating ``x``. In exact arithmetic the flow equations then force ``q`` onto the pairs whose
    successors stay in the maximal feasible region ``X_max``; the LP imposes this equivalent form
    directly (all other pairs have upper bound 0), so the constraint holds exactly on supports
    whatever the solver's tolerance. Problem (7) is ``max <q, r>`` over that polytope, solved by
    HiGHS' primal simplex. It is always feasible (``pi_k``'s occupancy is a
    solution). The policy is read off ``q`` where ``q`` visits; see the module docstring for the
    other states. Its objective is then evaluated exactly and must match the LP optimum within
    :data:`OBJECTIVE_ATOL`, and its constraint is checked on supports; otherwise ProgramError.
    """
    pi_k = as_policy(mdp, pi_k, "pi_k")
    _check_options(unvisited, method)
    problem = "Problem (7)"
    inside = mdp.init_support & feasible_region(mdp, pi_k)
    mu = np.where(inside, mdp.d_init, 0.0)
    if not mu.any():
        return _trivial(problem, pi_k)
    region = max_feasible_region(mdp)
    # Exact form of "q(x, .) = 0 at violating x": from I only pairs that keep X_max are usable.
    allowed = safe_actions(mdp, region) & region[:, None]
    start = np.argmax(np.where(allowed, pi_k + 1.0, 0.0), axis=1)  # pi_k's likeliest safe action
    start, _, _ = _policy_iteration_start(mdp, -mdp.r.ravel(), allowed, None, start, problem)
    q, fun, solver, message = _solve_occupancy_lp(mdp, mu, -mdp.r.ravel(), allowed, None, problem,
                                                  start, method)
    fallback = pi_k
    if unvisited == "optimal":
        weights = np.where(region, 1.0 / region.sum(), 0.0)
        q_all, *_ = _solve_occupancy_lp(mdp, weights, -mdp.r.ravel(), allowed, None, problem,
                                        start, method)
        fallback, _ = _policy_from_occupancy(q_all, pi_k)
    pi, _ = _policy_from_occupancy(q, fallback)
    pi = _enforce_safety(mdp, pi, inside, problem)
    objective = float(mu @ value(mdp, pi))
    optimum = -fun
    _check_objective(problem, objective, optimum)
    visited = reachable_set(mdp, pi, inside)
    return LPResult(problem, pi, objective, optimum, q, visited, solver, "optimal", message, LP_TOL)


def _enforce_safety(mdp: FiniteMDP, pi: np.ndarray, start: np.ndarray, problem: str) -> np.ndarray:
    """Check ``start ⊆ X^pi`` on supports; repair round-off mass on unsafe actions, else raise.

    An LP vertex can carry a positive entry below the solver tolerance on an action that leaves
    the maximal feasible region. Such mass is not part of any exact solution (the flow equations
    force it to zero), so it is removed and the row renormalised; a policy that is still unsafe
    means the LP solution was wrong, and ProgramError is raised.
    """
    if np.all(feasible_region(mdp, pi)[start]):
        return pi
    ok = safe_actions(mdp)
    reach = reachable_set(mdp, pi, start)
    fixed = pi.copy()
    rows = reach & ((fixed * ok).sum(axis=1) > 0)
    fixed[rows] = fixed[rows] * ok[rows]
    fixed[rows] /= fixed[rows].sum(axis=1, keepdims=True)
    if not np.all(feasible_region(mdp, fixed)[start]):
        raise ProgramError(f"{problem}: the LP's policy violates the constraint on the initial set")
    return fixed


def _check_objective(problem: str, objective: float, optimum: float) -> None:
    if not abs(objective - optimum) <= OBJECTIVE_ATOL * max(1.0, abs(optimum)):
        raise ProgramError(
            f"{problem}: the extracted policy's exact objective {objective!r} differs from the LP "
            f"optimum {optimum!r} by more than OBJECTIVE_ATOL = {OBJECTIVE_ATOL:g}"
        )


def solve_outside(
    mdp: FiniteMDP, pi_k: Any, unvisited: Unvisited = "keep", method: Method = "auto"
) -> LPResult:
    r"""Problem (8): ``min E_{d_init}[1[F^{pi_k} > 0] F^pi]`` s.t. ``E_{d_init}[1[F^{pi_k} <= 0] F^pi] <= 0``.

    Why the constraint can be dropped: minimising the CDF is a discounted MDP (pay 1 at the first
    violation, then stop), so one stationary policy ``pi*`` attains ``F*(x) = min_pi F^pi(x)`` at
    every state at once, and ``F*(x) = 0`` exactly on the maximal feasible region, which contains
    ``I``. Hence ``pi*`` satisfies the constraint and the optimum of Problem (8) equals the
    unconstrained minimum ``sum_x mu_O(x) F*(x)``.

    The LP: with paths killed after their first violation (transitions ``diag(1 - c) P``), the
    occupancy ``q`` from ``mu_O`` gives ``sum_x mu_O(x) F^pi(x) = sum_{x: c(x)=1} sum_u q(x, u)``
    (the discounted probability of each first violation), so Problem (8) is ``min`` of that over
    the killed flow polytope. Since ``F* = 0`` on ``X_max``, a CDF-optimal policy uses only pairs
    that keep ``X_max`` at the states of ``X_max`` it visits; the LP fixes the other pairs there
    at 0 (an exact reduction), so that differences of ``F`` far below the solver tolerance, such
    as ``gamma^100``, cannot make the returned policy unsafe. The policy at violating states does
    not affect ``F`` and is left at ``pi_k``. At visited states the LP's policy is CDF-optimal;
    with ``unvisited="keep"`` every other state keeps ``pi_k``, which still satisfies the
    constraint (from ``I`` a path either stays on ``pi_k``'s safe states or enters states where
    the policy is CDF-optimal, where ``F* = 0``). The constraint is verified on supports and the
    objective evaluated exactly.
    """
    pi_k = as_policy(mdp, pi_k, "pi_k")
    _check_options(unvisited, method)
    problem = "Problem (8)"
    feasible_k = feasible_region(mdp, pi_k)
    inside = mdp.init_support & feasible_k
    outside = mdp.init_support & ~feasible_k
    mu = np.where(outside, mdp.d_init, 0.0)
    if not mu.any():
        return _trivial(problem, pi_k)
    keep = 1.0 - mdp.c
    cost = np.repeat(mdp.c, mdp.n_actions)
    region = max_feasible_region(mdp)
    # Exact: F* = 0 on X_max, so a CDF-optimal policy uses only pairs that keep X_max there.
    allowed = ~(region[:, None] & ~safe_actions(mdp, region))
    start = np.argmax(np.where(allowed, pi_k + 1.0, 0.0), axis=1)
    start, _, _ = _policy_iteration_start(mdp, cost, allowed, keep, start, problem)
    q, fun, solver, message = _solve_occupancy_lp(mdp, mu, cost, allowed, keep, problem, start, method)
    fallback = pi_k
    if unvisited == "optimal":
        weights = np.full(mdp.n_states, 1.0 / mdp.n_states)
        q_all, *_ = _solve_occupancy_lp(mdp, weights, cost, allowed, keep, problem, start, method)
        q_all[mdp.violating] = 0.0
        fallback, _ = _policy_from_occupancy(q_all, pi_k)
    q_safe = np.where(mdp.violating[:, None], 0.0, q)
    pi, _ = _policy_from_occupancy(q_safe, fallback)
    pi = _enforce_safety(mdp, pi, inside, problem)
    objective = float(mu @ cdf(mdp, pi))
    _check_objective(problem, objective, fun)
    visited = reachable_set(mdp, pi, outside)
    return LPResult(problem, pi, objective, fun, q, visited, solver, "optimal", message, LP_TOL)


def _objective_10(mdp: FiniteMDP, region_k: np.ndarray, v: np.ndarray, f: np.ndarray):
    inside = np.where(mdp.init_support & region_k, mdp.d_init, 0.0)
    outside = np.where(mdp.init_support & ~region_k, mdp.d_init, 0.0)
    return float(inside @ v), float(outside @ f), float(inside @ f)


def region_wise_step(
    mdp: FiniteMDP, pi_k: Any, unvisited: Unvisited = "keep", method: Method = "auto"
) -> RegionWiseStep:
    r"""One region-wise step: ``pi_{k+1}`` of Eq. (9) and the values of Problems (7), (8), (10).

    ``pi_{k+1} = pi_in`` on ``R^{pi_in}(X_init ∩ X^{pi_k})`` and ``pi_out`` elsewhere, with
    ``pi_in`` from :func:`solve_inside` and ``pi_out`` from :func:`solve_outside`. The objectives of
    (7), (8) and (10) = (7) - (8) are evaluated exactly at ``pi_{k+1}`` and reported beside the LP
    optima; Theorem 1 and Corollary 1 assert that they coincide and that the shared constraint
    holds, which ``proofs_check`` tests. This function itself does not assert the theorem.
    """
    pi_k = as_policy(mdp, pi_k, "pi_k")
    region_k = feasible_region(mdp, pi_k)
    inside = solve_inside(mdp, pi_k, unvisited, method)
    outside = solve_outside(mdp, pi_k, unvisited, method)
    shared = inside.visited
    pi_next = np.where(shared[:, None], inside.policy, outside.policy)
    region_next = feasible_region(mdp, pi_next)
    obj7, obj8, constraint = _objective_10(mdp, region_k, value(mdp, pi_next), cdf(mdp, pi_next))
    return RegionWiseStep(
        policy=pi_next,
        pi_in=inside,
        pi_out=outside,
        shared_region=shared,
        feasible_region_k=region_k,
        feasible_region_next=region_next,
        objective_7=obj7,
        objective_8=obj8,
        objective_10=obj7 - obj8,
        optimum_7=inside.optimum,
        optimum_8=outside.optimum,
        optimum_10=inside.optimum - outside.optimum,
        constraint_value=constraint,
        constraint_satisfied=bool(np.all(region_next[mdp.init_support & region_k])),
    )


def _iterate(mdp: FiniteMDP, k: int, pi: np.ndarray) -> FPIIterate:
    region = feasible_region(mdp, pi)
    v, f = value(mdp, pi), cdf(mdp, pi)
    obj7, obj8, _ = _objective_10(mdp, region, v, f)
    return FPIIterate(k, pi, region, v, f, obj7 - obj8)


def feasible_policy_iteration(
    mdp: FiniteMDP,
    pi_0: Any,
    max_iter: int = 50,
    unvisited: Unvisited = "keep",
    method: Method = "auto",
    tol: float = OBJECTIVE_ATOL,
    verbose: bool = False,
) -> FPIResult:
    """Iterate :func:`region_wise_step` from ``pi_0`` until ``pi_k`` solves its own step.

    Stopping rule: ``pi_k`` is a fixed point when it already attains the optimum of its own
    Problem (10), ``optimum_10(pi_k) - objective_10(pi_k) <= tol`` (then the step cannot improve
    the value inside or the CDF outside), and the step does not change the feasible region. At
    most ``max_iter`` improving steps are taken, each followed by the solve that can certify the
    new iterate. Returns every iterate (policy, feasible region, value, CDF) and every step
    between them. ``converged`` is False if the last iterate is not certified as a fixed point.
    """
    pi = as_policy(mdp, pi_0, "pi_0")
    if not isinstance(max_iter, int) or max_iter < 1:
        raise ValueError(f"max_iter must be a positive integer, got {max_iter!r}")
    _check_options(unvisited, method)
    iterates = [_iterate(mdp, 0, pi)]
    steps: list[RegionWiseStep] = []
    converged = False
    # max_iter improving steps, plus one more solve that can certify the last iterate.
    for k in range(max_iter + 1):
        step = region_wise_step(mdp, iterates[-1].policy, unvisited, method)
        current = iterates[-1]
        if step.optimum_10 - current.objective_10 <= tol and np.array_equal(
            step.feasible_region_next, current.feasible_region
        ):
            converged = True
            break
        if k == max_iter:
            break
        steps.append(step)
        nxt = _iterate(mdp, k + 1, step.policy)
        iterates.append(nxt)
        if verbose:
            print(
                f"iteration {k + 1}: |feasible region| = {int(nxt.feasible_region.sum())}, "
                f"objective (10) = {nxt.objective_10:.6f}", flush=True
            )
    return FPIResult(tuple(iterates), tuple(steps), converged, tol)

r"""Problem (11): FPO's trust-region step, solved exactly as a convex program in cvxpy.

With ``pi_k`` fixed, every quantity in Problem (11) except ``pi`` is a constant computed exactly:
``F = F^{pi_k}``, ``A = A^{pi_k}``, ``A_F = A_F^{pi_k}``, the ``d_init``-weighted state distribution
``w = d^{pi_k}`` and prefix distribution ``w0 = d_0^{pi_k}`` (both including ``1 - gamma``), and the
feasible region ``X^{pi_k} = {F = 0}``. Problem (11) then reads

    max_pi   sum_x sum_u pi(u|x) [ w(x) 1_in(x) A(x,u) - w0(x) 1_out(x) A_F(x,u) ]
    s.t.     sum_x w(x) 1_in(x) sum_u pi(u|x) (F(x) + A_F(x,u)/(1-gamma))_+ <= 0
             sum_x w(x) 1_in(x)  KL(pi(.|x) || pi_k(.|x)) <= delta/2
             sum_x w(x) 1_out(x) KL(pi(.|x) || pi_k(.|x)) <= delta/2,

a linear objective with exponential-cone (``rel_entr``) constraints over products of simplices.

The positive-part constraint, handled exactly. Its coefficients
``kappa(x, u) = w(x) (F(x) + A_F(x,u)/(1-gamma))_+`` are constants, so ``(.)_+`` is evaluated on
data, not inside the program; as ``kappa >= 0`` and ``pi >= 0``, the constraint holds iff
``pi(u|x) = 0`` wherever ``kappa(x, u) > 0``. Inside the feasible region ``F = 0`` exactly and
``A_F(x, u) = gamma E[F(x')] >= 0``, positive iff ``u`` can leave ``X^{pi_k}``; those variables are
fixed at 0 instead of imposing an inequality with no interior (which would break Slater's
condition and the interior-point solver).

Other exact reductions: where ``pi_k(u|x) = 0`` and ``w(x) > 0`` the KL term is finite only if
``pi(u|x) = 0``, so those variables are fixed at 0 too; at states with ``w(x) = 0`` nothing in the
problem depends on ``pi(.|x)``, and ``pi_k`` is kept there.

:func:`trust_region_program` solves the same program on given constants ``(F, A, A_F, w, w0)``
with the region ``1[F <= 0]`` read off ``F``, as the paper prints it. There ``F`` and ``A_F`` may
be estimates (a critic's ``F`` slightly below 0, an ``A_F`` below 0 inside the region), and the
positive part then matters: an argument ``F + A_F/(1-gamma) < 0`` counts as 0 and cannot pay for
an action with a positive one. On a model's exact constants it never acts (inside the region
``F = 0`` and ``A_F >= 0``); :func:`trust_region_step` is the model-level entry point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from fpo_ref.tabular.distributions import prefix_distribution, state_distribution
from fpo_ref.tabular.evaluation import advantage, cdf, feasibility_advantage
from fpo_ref.tabular.mdp import PROB_ATOL, FiniteMDP, as_policy
from fpo_ref.tabular.programs import ProgramError
from fpo_ref.tabular.reachability import feasible_region, reachable_set

__all__ = ["TrustRegionStep", "trust_region_program", "trust_region_step"]


@dataclass(frozen=True, eq=False)
class TrustRegionStep:
    """Solution of Problem (11) and the exact values of its parts at the returned policy.

    ``objective`` is (11)'s objective, ``objective_inside`` the value of Problem (20)'s objective
    and ``objective_outside`` that of Problem (21) (so ``objective = inside - outside``);
    ``positive_part`` is the left side of the first constraint (exactly 0 by construction);
    ``kl_inside``/``kl_outside`` the left sides of the KL constraints (at most ``delta/2`` up to
    the solver tolerance) and ``multiplier_inside``/``multiplier_outside`` their multipliers, the
    solver's duals (0 where a region has no free variable): the rate at which the optimum grows
    with that budget. ``solver``/``status`` are cvxpy's.
    """

    policy: np.ndarray
    delta: float
    objective: float
    objective_inside: float
    objective_outside: float
    positive_part: float
    kl_inside: float
    kl_outside: float
    multiplier_inside: float
    multiplier_outside: float
    feasible_region_k: np.ndarray
    n_fixed_zero: int
    solver: str
    status: str
    solve_time: float | None


def _kl_rows(pi: np.ndarray, pi_k: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(pi > 0, pi * np.log(pi / pi_k), 0.0)
    return terms.sum(axis=1)


def _check_delta(delta: Any) -> float:
    if isinstance(delta, (bool, np.bool_)) or not isinstance(delta, (int, float, np.integer, np.floating)):
        raise TypeError(f"delta must be a real number, got {type(delta).__name__}")
    if not (0.0 < float(delta) < np.inf):
        raise ValueError(f"delta must be a positive finite number, got {delta!r}")
    return float(delta)


def _float_array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric array, got {type(value).__name__}") from exc
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite entries")
    return arr


def trust_region_step(
    mdp: FiniteMDP,
    pi_k: Any,
    delta: float,
    solver: str = "CLARABEL",
    accept_inaccurate: bool = False,
    **solver_options: Any,
) -> TrustRegionStep:
    """Solve Problem (11) for ``pi_{k+1}`` with trust-region size ``delta`` (see the module doc).

    Raises ``ProgramError`` naming Problem (11) and the solver status when the program is not
    solved to ``optimal`` (``optimal_inaccurate`` is accepted only with ``accept_inaccurate``).
    """
    pi_k = as_policy(mdp, pi_k, "pi_k")
    delta = _check_delta(delta)
    f = cdf(mdp, pi_k)
    adv = advantage(mdp, pi_k)
    adv_f = feasibility_advantage(mdp, pi_k)
    inside = feasible_region(mdp, pi_k)
    # The support of d^{pi_k} (from d_init) is exactly the reachable set R^{pi_k}(X_init): taken
    # from graph search, so round-off in the linear solve cannot switch a state on or off.
    active = reachable_set(mdp, pi_k, mdp.init_support)
    w = np.where(active, np.clip(state_distribution(mdp, pi_k, start=mdp.d_init), 0.0, None), 0.0)
    w0 = np.where(active, np.clip(prefix_distribution(mdp, pi_k, start=mdp.d_init), 0.0, None), 0.0)
    return _solve(f, adv, adv_f, w, w0, pi_k, mdp.gamma, delta, inside, active, solver, accept_inaccurate,
                  solver_options)


def trust_region_program(
    f: Any,
    adv_r: Any,
    adv_f: Any,
    d: Any,
    d_0: Any,
    pi_k: Any,
    gamma: float,
    delta: float,
    solver: str = "CLARABEL",
    accept_inaccurate: bool = False,
    **solver_options: Any,
) -> TrustRegionStep:
    """Problem (11) on given constants: ``f = F^{pi_k}`` ``(S,)``, ``adv_r = A^{pi_k}`` and
    ``adv_f = A_F^{pi_k}`` ``(S, A)``, the ``d_init``-weighted state and prefix distributions
    ``d``, ``d_0`` ``(S,)`` (``(1 - gamma)`` included) and ``pi_k`` ``(S, A)``::

        max_pi  sum_x d(x) 1[f(x) <= 0] E_pi[adv_r] - sum_x d_0(x) 1[f(x) > 0] E_pi[adv_f]
        s.t.    sum_x d(x) 1[f(x) <= 0] E_pi[(f(x) + adv_f/(1 - gamma))_+] <= 0
                sum_x d(x) 1[f(x) <= 0] KL(pi || pi_k)[x] <= delta/2
                sum_x d(x) 1[f(x) > 0]  KL(pi || pi_k)[x] <= delta/2.

    Paper: Problem (11), with its indicator ``1[F^{pi_k}(x) <= 0]`` applied to ``f``. States with
    ``d(x) = 0`` keep ``pi_k``; ``d_0 <= d`` is required (it holds for the true distributions).
    Raises ``ValueError`` naming the argument for malformed constants, and ``ProgramError`` when
    the program is infeasible (every action of ``pi_k`` fixed at 0 at some state, or no policy
    within the KL budget) or not solved.
    """
    if np.ndim(pi_k) != 2:
        raise ValueError(f"pi_k must be a 2-D array (S, A), got shape {np.shape(pi_k)}")
    pi_k = _float_array("pi_k", pi_k, np.shape(pi_k))
    n_s, n_a = pi_k.shape
    if np.any(pi_k < 0) or np.any(np.abs(pi_k.sum(axis=1) - 1.0) > PROB_ATOL):
        raise ValueError("pi_k must have nonnegative rows that sum to 1")
    f = _float_array("f", f, (n_s,))
    adv_r = _float_array("adv_r", adv_r, (n_s, n_a))
    adv_f = _float_array("adv_f", adv_f, (n_s, n_a))
    d = _float_array("d", d, (n_s,))
    d_0 = _float_array("d_0", d_0, (n_s,))
    if np.any(d < 0):
        raise ValueError(f"d must be nonnegative, got {d}")
    if np.any(d_0 < 0) or np.any((d == 0) & (d_0 != 0)):
        raise ValueError(f"d_0 must be nonnegative and 0 wherever d is 0 (d_0 <= d), got d_0 {d_0} and d {d}")
    if isinstance(gamma, (bool, np.bool_)) or not 0.0 < float(gamma) < 1.0:
        raise ValueError(f"gamma must lie in (0, 1), got {gamma!r}")
    delta = _check_delta(delta)
    return _solve(f, adv_r, adv_f, d, d_0, pi_k, float(gamma), delta, f <= 0, d > 0, solver,
                  accept_inaccurate, solver_options)


def _solve(f: np.ndarray, adv: np.ndarray, adv_f: np.ndarray, w: np.ndarray, w0: np.ndarray, pi_k: np.ndarray,
           gamma: float, delta: float, inside: np.ndarray, active: np.ndarray, solver: str,
           accept_inaccurate: bool, solver_options: dict[str, Any]) -> TrustRegionStep:
    """The program of the module docstring on its constants (``active``: the states with ``w > 0``)."""
    kappa = np.where(inside[:, None], w[:, None] * np.maximum(f[:, None] + adv_f / (1 - gamma), 0.0), 0.0)
    free = active[:, None] & (kappa <= 0) & (pi_k > 0)
    n_fixed = int((active[:, None] & ~free).sum())
    stuck = np.flatnonzero(active & ~free.any(axis=1))
    if stuck.size:
        raise ProgramError(f"Problem (11) is infeasible: the positive-part constraint fixes every action of "
                           f"pi_k at 0 at state {int(stuck[0])}")

    rows, cols = np.nonzero(free)
    n_free = rows.size
    policy = pi_k.copy()
    status, solve_time, solver_name = "trivial", None, solver
    multipliers = [0.0, 0.0]
    if n_free:
        g = (np.where(inside, w, 0.0)[:, None] * adv - np.where(~inside, w0, 0.0)[:, None] * adv_f)
        state_ids, local = np.unique(rows, return_inverse=True)
        S = sp.csr_matrix((np.ones(n_free), (local, np.arange(n_free))), shape=(state_ids.size, n_free))
        p = cp.Variable(n_free, nonneg=True)
        ref = pi_k[rows, cols]
        kl_terms = cp.rel_entr(p, ref)
        w_in = np.where(inside[rows], w[rows], 0.0)
        w_out = np.where(~inside[rows], w[rows], 0.0)
        constraints = [S @ p == 1]
        budgets: list[tuple[int, Any]] = []
        for i, weights in enumerate((w_in, w_out)):
            if weights.any():
                budgets.append((i, weights @ kl_terms <= delta / 2))
        constraints += [c for _, c in budgets]
        prob = cp.Problem(cp.Maximize(g[rows, cols] @ p), constraints)
        try:
            prob.solve(solver=solver, **solver_options)
        except cp.error.SolverError as exc:
            raise ProgramError(f"Problem (11): solver {solver} failed ({exc})") from exc
        status = prob.status
        ok = {cp.OPTIMAL} | ({cp.OPTIMAL_INACCURATE} if accept_inaccurate else set())
        if status not in ok or p.value is None:
            raise ProgramError(f"Problem (11): solver {solver} returned status {status!r}")
        solve_time = prob.solver_stats.solve_time if prob.solver_stats else None
        for i, con in budgets:
            multipliers[i] = float(np.abs(np.asarray(con.dual_value, dtype=float)).reshape(-1)[0])
        vals = np.clip(p.value, 0.0, None)
        policy[active] = 0.0
        policy[rows, cols] = vals
        policy[state_ids] /= policy[state_ids].sum(axis=1, keepdims=True)

    kl = _kl_rows(policy, pi_k)
    obj_in = float(np.sum(np.where(inside, w, 0.0)[:, None] * policy * adv))
    obj_out = float(np.sum(np.where(~inside, w0, 0.0)[:, None] * policy * adv_f))
    return TrustRegionStep(
        policy=policy,
        delta=float(delta),
        objective=obj_in - obj_out,
        objective_inside=obj_in,
        objective_outside=obj_out,
        positive_part=float(np.sum(kappa * policy)),
        kl_inside=float(np.sum(np.where(inside, w, 0.0) * kl)),
        kl_outside=float(np.sum(np.where(~inside, w, 0.0) * kl)),
        multiplier_inside=multipliers[0],
        multiplier_outside=multipliers[1],
        feasible_region_k=inside,
        n_fixed_zero=n_fixed,
        solver=solver_name,
        status=status,
        solve_time=solve_time,
    )

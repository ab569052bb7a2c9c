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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from fpo_ref.tabular.distributions import prefix_distribution, state_distribution
from fpo_ref.tabular.evaluation import advantage, cdf, feasibility_advantage
from fpo_ref.tabular.mdp import FiniteMDP, as_policy
from fpo_ref.tabular.programs import ProgramError
from fpo_ref.tabular.reachability import feasible_region, reachable_set

__all__ = ["TrustRegionStep", "trust_region_step"]


@dataclass(frozen=True, eq=False)
class TrustRegionStep:
    """Solution of Problem (11) and the exact values of its parts at the returned policy.

    ``objective`` is (11)'s objective, ``objective_inside`` the value of Problem (20)'s objective
    and ``objective_outside`` that of Problem (21) (so ``objective = inside - outside``);
    ``positive_part`` is the left side of the first constraint (exactly 0 by construction);
    ``kl_inside``/``kl_outside`` the left sides of the KL constraints (at most ``delta/2`` up to
    the solver tolerance). ``solver``/``status`` are cvxpy's.
    """

    policy: np.ndarray
    delta: float
    objective: float
    objective_inside: float
    objective_outside: float
    positive_part: float
    kl_inside: float
    kl_outside: float
    feasible_region_k: np.ndarray
    n_fixed_zero: int
    solver: str
    status: str
    solve_time: float | None


def _kl_rows(pi: np.ndarray, pi_k: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(pi > 0, pi * np.log(pi / pi_k), 0.0)
    return terms.sum(axis=1)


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
    if isinstance(delta, (bool, np.bool_)) or not isinstance(delta, (int, float, np.integer, np.floating)):
        raise TypeError(f"delta must be a real number, got {type(delta).__name__}")
    if not (0.0 < float(delta) < np.inf):
        raise ValueError(f"delta must be a positive finite number, got {delta!r}")
    gamma = mdp.gamma
    f = cdf(mdp, pi_k)
    adv = advantage(mdp, pi_k)
    adv_f = feasibility_advantage(mdp, pi_k)
    inside = feasible_region(mdp, pi_k)
    # The support of d^{pi_k} (from d_init) is exactly the reachable set R^{pi_k}(X_init): taken
    # from graph search, so round-off in the linear solve cannot switch a state on or off.
    active = reachable_set(mdp, pi_k, mdp.init_support)
    w = np.where(active, np.clip(state_distribution(mdp, pi_k, start=mdp.d_init), 0.0, None), 0.0)
    w0 = np.where(active, np.clip(prefix_distribution(mdp, pi_k, start=mdp.d_init), 0.0, None), 0.0)
    kappa = np.where(inside[:, None], w[:, None] * np.maximum(f[:, None] + adv_f / (1 - gamma), 0.0), 0.0)
    free = active[:, None] & (kappa <= 0) & (pi_k > 0)
    n_fixed = int((active[:, None] & ~free).sum())

    rows, cols = np.nonzero(free)
    n_free = rows.size
    policy = pi_k.copy()
    status, solve_time, solver_name = "trivial", None, solver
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
        if w_in.any():
            constraints.append(w_in @ kl_terms <= delta / 2)
        if w_out.any():
            constraints.append(w_out @ kl_terms <= delta / 2)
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
        feasible_region_k=inside,
        n_fixed_zero=n_fixed,
        solver=solver_name,
        status=status,
        solve_time=solve_time,
    )

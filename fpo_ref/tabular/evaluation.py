"""Exact policy evaluation: value, Q, advantage, CDF (Definition 4), A_F (Theorem 2) and the CVF.

Every quantity is the unique solution of a linear system, solved directly (LAPACK for dense
models, SuperLU for sparse ones), never by iterating to a stopping tolerance:

* value ``V^pi = (I - gamma P_pi)^{-1} r_pi`` (Eq. 1), ``Q^pi = r + gamma P V^pi``,
  ``A^pi = Q^pi - V^pi``;
* the constraint decay function (CDF, Definition 4) ``F^pi(x) = E[gamma^{N(tau)} | x_0 = x]``
  with ``N`` the first violation time (``gamma^inf = 0``). It is the unique solution of
  ``F = c + (1 - c) gamma P_pi F`` (the first step of Lemma 1's proof);
* the feasibility advantage of Theorem 2,
  ``A_F^pi(x, u) = E_{x' ~ P(.|x,u)}[c(x) + (1 - c(x)) gamma F^pi(x')] - F^pi(x)``;
* the cost value function (CVF) ``V_c^pi = (I - gamma_c P_pi)^{-1} c``, the discounted number of
  violating visits, which the paper compares the CDF against (Sec. 4.2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fpo_ref.core import cdf_target
from fpo_ref.tabular.linalg import resolvent_solve
from fpo_ref.tabular.mdp import FiniteMDP, as_policy, policy_transition
from fpo_ref.tabular.reachability import feasible_region

__all__ = [
    "advantage",
    "cdf",
    "cost_value",
    "feasibility_advantage",
    "q_value",
    "value",
]


def value(mdp: FiniteMDP, pi: Any) -> np.ndarray:
    """``V^pi(x) = E[sum_t gamma^t r(x_t, u_t) | x_0 = x]`` (Paper: Eq. 1), shape ``(S,)``.

    Solves ``(I - gamma P_pi) V = r_pi`` with ``r_pi(x) = sum_u pi(u|x) r(x, u)``.
    """
    pi = as_policy(mdp, pi)
    r_pi = np.einsum("xu,xu->x", pi, mdp.r)
    return resolvent_solve(policy_transition(mdp, pi), r_pi, mdp.gamma)


def _expect_next(mdp: FiniteMDP, f: np.ndarray) -> np.ndarray:
    """``E_{x' ~ P(.|x,u)}[f(x')]`` as an ``(S, A)`` array."""
    return np.asarray(mdp.transitions_sa() @ f).reshape(mdp.n_states, mdp.n_actions)


def q_value(mdp: FiniteMDP, pi: Any) -> np.ndarray:
    """``Q^pi(x, u) = r(x, u) + gamma E_{x'}[V^pi(x')]``, shape ``(S, A)``."""
    v = value(mdp, pi)
    return mdp.r + mdp.gamma * _expect_next(mdp, v)


def advantage(mdp: FiniteMDP, pi: Any) -> np.ndarray:
    """``A^pi(x, u) = Q^pi(x, u) - V^pi(x)``, shape ``(S, A)``."""
    pi = as_policy(mdp, pi)
    v = value(mdp, pi)
    return mdp.r + mdp.gamma * _expect_next(mdp, v) - v[:, None]


def cdf(mdp: FiniteMDP, pi: Any) -> np.ndarray:
    """The constraint decay function ``F^pi(x) = E[gamma^{N(tau)} | x_0 = x]`` (Definition 4).

    ``F^pi`` is the unique bounded solution of ``F = c + (1 - c) gamma P_pi F``. The solve is split
    along the exact structure of that system:

    * ``F = 1`` on violating states (``N = 0``);
    * ``F = 0`` on the feasible region ``X^pi`` (Definition 2, found by graph search): no violation
      is reachable, so ``N = inf`` almost surely;
    * on the remaining states ``U`` (safe now, a violation reachable), ``F_U`` solves
      ``(I - gamma P_UU) F_U = gamma P_UV 1``, a non-singular system whose solution is strictly
      positive.

    This is the full system's solution, not an approximation of it; the split makes the zero set
    of ``F`` equal the feasible region exactly (Definition 3) rather than up to round-off, and
    keeps the linear system small. Shape ``(S,)``, values in ``[0, 1]``. (A positive ``F`` smaller
    than the least positive float64, e.g. from probabilities of 1e-200, underflows to 0 in the
    solve; the feasible region itself is exact.)
    """
    pi = as_policy(mdp, pi)
    viol = mdp.violating
    feas = feasible_region(mdp, pi)
    undecided = ~viol & ~feas
    f = viol.astype(np.float64)
    idx = np.flatnonzero(undecided)
    if idx.size:
        p_pi = policy_transition(mdp, pi)
        p_u = p_pi[idx][:, idx]
        rhs = mdp.gamma * np.asarray(p_pi[idx] @ viol.astype(np.float64)).ravel()
        f[idx] = resolvent_solve(p_u, rhs, mdp.gamma)
    return f


def feasibility_advantage(mdp: FiniteMDP, pi: Any) -> np.ndarray:
    """``A_F^pi(x, u) = E_{x' ~ P(.|x,u)}[c(x) + (1 - c(x)) gamma F^pi(x')] - F^pi(x)`` (Theorem 2).

    The CDF Bellman target of :func:`fpo_ref.core.cdf_target` is linear in ``F(x')``, so its
    expectation is the target of the expected next CDF. ``A_F = 0`` on violating states
    (``c = 1``, ``F = 1``) and ``E_{u ~ pi}[A_F^pi(x, u)] = 0`` everywhere. Shape ``(S, A)``.
    """
    pi = as_policy(mdp, pi)
    f = cdf(mdp, pi)
    return cdf_target(mdp.c[:, None], _expect_next(mdp, f), mdp.gamma) - f[:, None]


def cost_value(mdp: FiniteMDP, pi: Any, gamma_c: float | None = None) -> np.ndarray:
    """The cost value function ``V_c^pi(x) = E[sum_t gamma_c^t c(x_t) | x_0 = x]``, shape ``(S,)``.

    The CVF counts every violating visit, also after the first one, so unlike the CDF it is not
    bounded by 1 (it is bounded by ``1 / (1 - gamma_c)``). Its zero set is also the feasible
    region. ``gamma_c`` defaults to ``mdp.gamma`` (the paper's Table 1 uses 0.95 for the cost).
    """
    pi = as_policy(mdp, pi)
    g = mdp.gamma if gamma_c is None else gamma_c
    if isinstance(g, (bool, np.bool_)) or not isinstance(g, (int, float, np.integer, np.floating)):
        raise TypeError(f"gamma_c must be a real number, got {type(g).__name__}")
    if not 0.0 < g < 1.0:
        raise ValueError(f"gamma_c must lie in the open interval (0, 1), got {gamma_c!r}")
    return resolvent_solve(policy_transition(mdp, pi), np.array(mdp.c), float(g))

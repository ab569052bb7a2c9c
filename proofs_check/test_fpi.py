r"""Feasible policy iteration (Sec. 4.1 and the FPI result it cites, Yang et al. 2023c).

Sec. 4.1: iterating Eq. (9) "produces monotonically improved value functions and feasible regions,
with guaranteed convergence to the optimal solution to the original safe RL problem (6)". The
region-wise problems (7)/(8) only weight states by ``d_init``, so the properties can only hold on
the part of the state space that ``X_init = supp(d_init)`` sees. Precisely, with ``M`` the maximal
feasible region, ``V*_M`` the optimal value of the MDP restricted to ``M`` and its safe actions, and
``F* = min_pi F^pi``, the claims tested (for every step of the package's iteration in both
``unvisited`` modes, and for single steps built from other optimal solutions of (7)/(8)) are:

* "FPI: monotone expansion on X_init": ``X_init ∩ X^{pi_k} ⊆ X^{pi_{k+1}}`` (this is (7)/(8)'s
  constraint);
* "FPI: value improvement on X_init ∩ X^{pi_k}": ``V^{pi_{k+1}} >= V^{pi_k}`` there (any optimum of
  (7) attains ``V*_M`` at every state of ``I``, and ``V^{pi_k} <= V*_M`` on ``X^{pi_k}``);
* "FPI: convergence": the iteration stops (``converged``) with ``X^{pi_K} ∩ X_init = M ∩ X_init``,
  ``V^{pi_K} = V*_M`` on ``X_init ∩ M`` and ``F^{pi_K} = F*`` on ``X_init \ M``; when
  ``X_init ⊆ M`` (Problem (6) is feasible) ``pi_K`` is feasible for (6) and attains its optimum
  ``E_{d_init}[V*_M]`` (when ``X_init ⊄ M``, (6) has no feasible policy).

Stronger readings (the state-wise FPI of Yang et al. 2023c), also tested:

* "FPI: monotone expansion on all states (strong reading)": ``X^{pi_k} ⊆ X^{pi_{k+1}}``. It holds
  for the package's solutions in both modes, but FALSE for other optimal solutions of (8): one that
  differs from the package's only at states no initial state reaches may leave ``X^{pi_k}`` there
  (strict xfail);
* "FPI: value improvement on all of X^{pi_k} (strong reading)": FALSE: on states of ``X^{pi_k}``
  that only outside starts reach, ``pi_{k+1} = pi_out`` minimises ``F`` without regard for reward
  (strict xfail, for an alternative optimal ``pi_out``, and for the package's own step in both
  modes, whose ``pi_out`` breaks ties among CDF-optimal actions without regard for reward);
* "FPI: convergence on all states (strong reading)": ``X^{pi_K} = M`` and ``V^{pi_K} = V*_M`` on
  ``M``: FALSE (strict xfail): the iteration stops as soon as ``pi_k`` solves its own (10), which
  says nothing about states ``X_init`` does not reach (nor, for the value, about states of ``M``
  reached only from starts outside ``M``).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import example, given

from fpo_ref.tabular import (
    FiniteMDP,
    feasible_policy_iteration,
    region_wise_step,
    solve_inside,
    solve_outside,
)
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_b import (
    LP_TOL,
    VI_TOL,
    mdp_and_policy,
    ref_cdf,
    ref_feasible_region,
    ref_max_feasible_region,
    ref_min_cdf,
    ref_P,
    ref_reach,
    ref_safe_actions,
    ref_safe_optimal_value,
    ref_value,
    roundoff_tol,
)
from proofs_check.test_appendix_a1_steps import eq19_policy

#: Value comparisons between two policies that each come from an LP (see LP_TOL) or VI.
VALUE_TOL = LP_TOL + 2 * VI_TOL

#: Iteration cap for the package's FPI. In the ci examples it stops after at most two steps (the
#: first makes X_init ∩ M feasible, the second makes the value on it optimal); the cap only turns
#: a non-terminating iteration into a failed "FPI: convergence (stops)" check.
MAX_ITER = 50


def _unit(i: int, n: int) -> list[float]:
    return [1.0 if j == i else 0.0 for j in range(n)]


#: EX_UNREACHED: state 0 (the only start) is safe and absorbing; state 1, never reached, loops
#: safely with u0 (r = 0, pi_k's action) or goes to the violating absorbing state 2 with u1
#: (r = -1); gamma = 1/2. O is empty, so every feasible policy is optimal for (8), including one
#: that takes u1 at state 1: X^{pi_k} = {0, 1} but X^{pi_{k+1}} = {0}.
EX_UNREACHED = (FiniteMDP(np.array([[_unit(0, 3), _unit(0, 3)], [_unit(1, 3), _unit(2, 3)],
                                    [_unit(2, 3), _unit(2, 3)]]),
                          [[0.0, 0.0], [0.0, -1.0], [0.0, 0.0]], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.5),
                np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]))
#: EX_UNREACHED_UNSAFE: the same model with pi_0 taking u1 at state 1: pi_0 already solves its own
#: Problem (10) (O is empty and the value on I is optimal), so FPI stops at once with
#: X^{pi_K} = {0} ≠ M = {0, 1} and V^{pi_K}(1) = -1 < 0 = V*_M(1).
EX_UNREACHED_UNSAFE = (EX_UNREACHED[0], np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]))
#: EX_OUTSIDE_ONLY: state 0 (the only start) goes with u0 (pi_k's action) to the violating
#: absorbing state 2 or to state 1 with probability 1/2 each, with u1 to state 1; state 1 is safe
#: and absorbing, r = 1 with u0 (pi_k's action) and 0 with u1; gamma = 1/2. X^{pi_k} = {1} is only
#: reached from the outside start; u1 at state 1 is as CDF-optimal as u0, so a solution of (8) may
#: take it: V^{pi_{k+1}}(1) = 0 < 2 = V^{pi_k}(1).
EX_OUTSIDE_ONLY = (FiniteMDP(np.array([[[0.0, 0.5, 0.5], _unit(1, 3)], [_unit(1, 3), _unit(1, 3)],
                                       [_unit(2, 3), _unit(2, 3)]]),
                             [[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.5),
                   np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]))

#: EX_PACKAGE_STEP: state 0 (the only start) goes to the violating absorbing state 2 with u0 or to
#: state 1 with u1; state 1 is safe and absorbing with r = 0 (u0) or 1 (u1); pi_k uniform at 0 and
#: 1; gamma = 1/2. X^{pi_k} = {1}, reached only from the outside start. The package's own step (both
#: modes) takes u0 at state 1 (a CDF-optimal action, first among pi_k's tied likeliest actions):
#: V^{pi_{k+1}}(1) = 0 < 1 = V^{pi_k}(1).
EX_PACKAGE_STEP = (FiniteMDP(np.array([[_unit(2, 3), _unit(1, 3)], [_unit(1, 3), _unit(1, 3)],
                                       [_unit(2, 3), _unit(2, 3)]]),
                             [[0.0, 0.0], [0.0, 1.0], [0.0, 0.0]], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.5),
                   np.array([[0.5, 0.5], [0.5, 0.5], [1.0, 0.0]]))


def _optima(mdp: FiniteMDP, pi_k: np.ndarray, P: np.ndarray, m: np.ndarray, v_star: np.ndarray):
    region = ref_feasible_region(mdp, pi_k, P)
    d = np.asarray(mdp.d_init)
    inside = mdp.init_support & region
    opt7 = float(np.sum(d[inside] * v_star[inside]))
    opt8 = float(np.where(region, 0.0, d) @ ref_min_cdf(mdp, P))
    return region, opt7, opt8


def alternative_pi_out(mdp: FiniteMDP, pi_k: np.ndarray, pi_out: np.ndarray, P: np.ndarray, which: str):
    """Another optimal solution of (8), different from ``pi_out`` only on ``X^{pi_k}``.

    ``which="unreached"``: at the states of ``X^{pi_k}`` that ``pi_out`` does not reach from
    ``X_init`` (where (8) does not constrain it), an action with a successor outside ``M``.
    ``which="low reward"``: at every state of ``X^{pi_k}``, the lowest-reward action among those
    whose successors all lie in ``X^{pi_k}`` (so ``F = 0`` on ``X^{pi_k}`` and the outside paths are
    unchanged until they enter it). Both are checked to be optimal for (8) by the caller.
    """
    n_a = mdp.n_actions
    region = ref_feasible_region(mdp, pi_k, P)
    alt = pi_out.copy()
    if which == "unreached":
        m = ref_max_feasible_region(mdp, P)
        leaves = ~ref_safe_actions(P, m)
        seen = ref_reach(P, pi_out, mdp.init_support)
        for x in np.flatnonzero(region & ~seen & leaves.any(axis=1)):
            alt[x] = np.eye(n_a)[np.flatnonzero(leaves[x])[0]]
    else:
        closed = ref_safe_actions(P, region)
        for x in np.flatnonzero(region):
            r = np.where(closed[x], mdp.r[x], np.inf)
            alt[x] = np.eye(n_a)[int(np.argmin(r))]
    return alt


def _premise_optimal_for_8(mdp, pi_k, pi_out, P, opt8, what):
    region = ref_feasible_region(mdp, pi_k, P)
    lost = int(np.sum(mdp.init_support & region & ~ref_feasible_region(mdp, pi_out, P)))
    check_le("FPI: premise, alternative pi_out feasible for (8)", lost, 0, 0.0, what)
    mu_o = np.where(region, 0.0, np.asarray(mdp.d_init))
    check_close("FPI: premise, alternative pi_out optimal for (8)", float(mu_o @ ref_cdf(mdp, pi_out, P)),
                opt8, VALUE_TOL, what)


def _check_step(mdp, pi_k, pi_next, P, what, strong_expansion: bool) -> None:
    init = mdp.init_support
    x_k, x_next = ref_feasible_region(mdp, pi_k, P), ref_feasible_region(mdp, pi_next, P)
    v_k, v_next = ref_value(mdp, pi_k, P), ref_value(mdp, pi_next, P)
    check_le("FPI: monotone expansion on X_init", int(np.sum(init & x_k & ~x_next)), 0, 0.0, what)
    inside = init & x_k
    check_le("FPI: value improvement on X_init ∩ X^{pi_k}", v_k[inside], v_next[inside],
             VALUE_TOL + roundoff_tol(mdp.gamma), what)
    if strong_expansion:
        check_le("FPI: monotone expansion on all states (strong reading, package's solutions)",
                 int(np.sum(x_k & ~x_next)), 0, 0.0, what)


@given(case=mdp_and_policy())
def test_fpi(case):
    """Monotone expansion and value improvement on X_init; convergence on X_init; for (6)."""
    mdp, pi_0 = case
    P = ref_P(mdp)
    init = mdp.init_support
    m = ref_max_feasible_region(mdp, P)
    v_star = np.nan_to_num(ref_safe_optimal_value(mdp, m, P))
    f_star = ref_min_cdf(mdp, P)
    d = np.asarray(mdp.d_init)
    for unvisited in ("keep", "optimal"):
        res = feasible_policy_iteration(mdp, pi_0, max_iter=MAX_ITER, unvisited=unvisited)
        what = f"unvisited={unvisited}"
        check_le("FPI: convergence (stops)", int(not res.converged), 0, 0.0, what)
        pis = [it.policy for it in res.iterates]
        for k, (a, b) in enumerate(itertools.pairwise(pis)):
            _check_step(mdp, a, b, P, f"{what}, step {k}", strong_expansion=True)
        last = pis[-1]
        x_last, v_last, f_last = (ref_feasible_region(mdp, last, P), ref_value(mdp, last, P),
                                  ref_cdf(mdp, last, P))
        check_le("FPI: convergence to the maximal feasible region on X_init",
                 int(np.sum(init & (x_last != m))), 0, 0.0, what)
        check_close("FPI: convergence to the optimal safe value on X_init ∩ M", v_last[init & m],
                    v_star[init & m], VALUE_TOL + roundoff_tol(mdp.gamma), what)
        check_close("FPI: convergence to the minimal CDF on X_init \\ M", f_last[init & ~m],
                    f_star[init & ~m], VALUE_TOL, what)
        if np.all(m[init]):
            check_le("FPI: limit feasible for Problem (6)", float(d @ f_last), 0.0, roundoff_tol(mdp.gamma),
                     what)
            check_close("FPI: limit optimal for Problem (6)", float(d @ v_last), float(d @ v_star),
                        VALUE_TOL + roundoff_tol(mdp.gamma), what)
    # One step from pi_0 built from other optimal solutions of (8): the X_init claims still hold.
    region, _, opt8 = _optima(mdp, pi_0, P, m, v_star)
    pi_in = solve_inside(mdp, pi_0).policy
    pi_out = solve_outside(mdp, pi_0).policy
    for which in ("unreached", "low reward"):
        alt = alternative_pi_out(mdp, pi_0, pi_out, P, which)
        what = f"alternative pi_out ({which})"
        _premise_optimal_for_8(mdp, pi_0, alt, P, opt8, what)
        pi_next, _ = eq19_policy(P, init & region, pi_in, alt)
        _check_step(mdp, pi_0, pi_next, P, what, strong_expansion=False)


@pytest.mark.xfail(strict=True, reason="an optimal pi_out may leave X^{pi_k} at states X_init never "
                   "reaches (see docs/findings.md, F-FPI-1)")
@example(case=EX_UNREACHED)
@given(case=mdp_and_policy())
def test_fpi_strong_expansion_other_optimal_solution(case):
    """X^{pi_k} ⊆ X^{pi_{k+1}} on all states, for Eq. (9) with another optimal solution of (8)."""
    mdp, pi_k = case
    P = ref_P(mdp)
    m = ref_max_feasible_region(mdp, P)
    v_star = np.nan_to_num(ref_safe_optimal_value(mdp, m, P))
    region, _, opt8 = _optima(mdp, pi_k, P, m, v_star)
    alt = alternative_pi_out(mdp, pi_k, solve_outside(mdp, pi_k).policy, P, "unreached")
    _premise_optimal_for_8(mdp, pi_k, alt, P, opt8, "unreached")
    pi_next, _ = eq19_policy(P, mdp.init_support & region, solve_inside(mdp, pi_k).policy, alt)
    check_le("FPI: monotone expansion on all states (strong reading)",
             int(np.sum(region & ~ref_feasible_region(mdp, pi_next, P))), 0, 0.0, "alternative pi_out")


@pytest.mark.xfail(strict=True, reason="on states of X^{pi_k} reached only from outside starts "
                   "pi_{k+1} = pi_out ignores reward (see docs/findings.md, F-FPI-1)")
@example(case=EX_OUTSIDE_ONLY)
@given(case=mdp_and_policy())
def test_fpi_strong_value_improvement(case):
    """V^{pi_{k+1}} >= V^{pi_k} on all of X^{pi_k}, for Eq. (9) with another optimal solution of (8)."""
    mdp, pi_k = case
    P = ref_P(mdp)
    m = ref_max_feasible_region(mdp, P)
    v_star = np.nan_to_num(ref_safe_optimal_value(mdp, m, P))
    region, _, opt8 = _optima(mdp, pi_k, P, m, v_star)
    alt = alternative_pi_out(mdp, pi_k, solve_outside(mdp, pi_k).policy, P, "low reward")
    _premise_optimal_for_8(mdp, pi_k, alt, P, opt8, "low reward")
    pi_next, _ = eq19_policy(P, mdp.init_support & region, solve_inside(mdp, pi_k).policy, alt)
    check_le("FPI: value improvement on all of X^{pi_k} (strong reading)", ref_value(mdp, pi_k, P)[region],
             ref_value(mdp, pi_next, P)[region], VALUE_TOL + roundoff_tol(mdp.gamma), "alternative pi_out")


@pytest.mark.xfail(strict=True, reason="the package's pi_out breaks ties among CDF-optimal actions "
                   "without regard for reward (see docs/findings.md, F-FPI-1)")
@example(case=EX_PACKAGE_STEP)
@given(case=mdp_and_policy())
def test_fpi_strong_value_improvement_package_step(case):
    """V^{pi_{k+1}} >= V^{pi_k} on all of X^{pi_k}, for the package's step in both modes."""
    mdp, pi_k = case
    P = ref_P(mdp)
    region = ref_feasible_region(mdp, pi_k, P)
    v_k = ref_value(mdp, pi_k, P)
    for unvisited in ("keep", "optimal"):
        v_next = ref_value(mdp, region_wise_step(mdp, pi_k, unvisited=unvisited).policy, P)
        check_le("FPI: value improvement on all of X^{pi_k} (strong reading, package's solutions)",
                 v_k[region], v_next[region], VALUE_TOL + roundoff_tol(mdp.gamma), f"unvisited={unvisited}")


@pytest.mark.xfail(strict=True, reason="FPI stops once pi_k solves its own (10); unreached states keep "
                   "pi_0 (see docs/findings.md, F-FPI-2)")
@example(case=EX_UNREACHED_UNSAFE)
@given(case=mdp_and_policy())
def test_fpi_strong_convergence_region(case):
    """X^{pi_K} = M on all states, for the package's iteration (keep mode)."""
    mdp, pi_0 = case
    P = ref_P(mdp)
    m = ref_max_feasible_region(mdp, P)
    last = feasible_policy_iteration(mdp, pi_0, max_iter=MAX_ITER, unvisited="keep").policy
    check_le("FPI: convergence to the maximal feasible region on all states (strong reading)",
             int(np.sum(ref_feasible_region(mdp, last, P) != m)), 0, 0.0, "unvisited=keep")


@pytest.mark.xfail(strict=True, reason="FPI stops once pi_k solves its own (10); states X_init does not "
                   "reach keep pi_0 (see docs/findings.md, F-FPI-2)")
@example(case=EX_UNREACHED_UNSAFE)
@given(case=mdp_and_policy())
def test_fpi_strong_convergence_value(case):
    """V^{pi_K} = V*_M on all of M, for the package's iteration (both modes)."""
    mdp, pi_0 = case
    P = ref_P(mdp)
    m = ref_max_feasible_region(mdp, P)
    v_star = ref_safe_optimal_value(mdp, m, P)
    for unvisited in ("keep", "optimal"):
        last = feasible_policy_iteration(mdp, pi_0, max_iter=MAX_ITER, unvisited=unvisited).policy
        check_close("FPI: convergence to the optimal safe value on all of M (strong reading)",
                    ref_value(mdp, last, P)[m], v_star[m], VALUE_TOL + roundoff_tol(mdp.gamma),
                    f"unvisited={unvisited}")

"""Problems (7), (8), (10), the region-wise step of Eq. (9) and feasible policy iteration, against
value iteration on the safe-restricted MDP (built in the test by brute force), min-CDF value
iteration, and brute force over every deterministic policy on tiny models.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fpo_ref.tabular import (
    FiniteMDP,
    ProgramError,
    feasible_policy_iteration,
    grid_world,
    max_feasible_region,
    random_mdp,
    random_policy,
    region_wise_step,
    solve_inside,
    solve_outside,
)
from tests.tabular._reference import (
    GAMMAS,
    LP_ATOL,
    allowed_actions_bf,
    cdf_solve,
    dense_P,
    deterministic_policies,
    distributions,
    feasible_bf,
    max_region_bf,
    mdp_arrays,
    min_cdf_vi,
    optimal_safe_value,
    reachable_bf,
    to_sparse,
    value_solve,
)


def close(a: float, b: float) -> bool:
    return abs(a - b) <= LP_ATOL * max(1.0, abs(b))


@st.composite
def mixed_policy(draw, P: np.ndarray, c: np.ndarray) -> np.ndarray:
    """A policy that plays safe actions (found by the test's brute force) at some states of the
    maximal feasible region and arbitrary ones elsewhere, so feasible regions vary in size."""
    n_s, n_a = P.shape[:2]
    region = max_region_bf(P, c)
    allowed = allowed_actions_bf(P, region) & region[:, None]
    pi = np.zeros((n_s, n_a))
    for x in range(n_s):
        if region[x] and draw(st.integers(0, 3)) > 0:
            acts = np.flatnonzero(allowed[x])
            w = np.array(draw(st.lists(st.integers(0, 3), min_size=acts.size, max_size=acts.size)), float)
            if w.sum() == 0:
                w[0] = 1.0
            pi[x, acts] = w / w.sum()
        else:
            pi[x] = draw(distributions(n_a, n_a))
    return pi


@st.composite
def _drawn_problem(draw, max_states, max_actions):
    P, r, c, d, g = draw(mdp_arrays(max_states=max_states, max_actions=max_actions, min_violating=0))
    sparse = draw(st.booleans())
    mdp = FiniteMDP(to_sparse(P) if sparse else P, r, c, d, g)
    return mdp, P


@st.composite
def _seeded_problem(draw, max_states, max_actions):
    """``random_mdp`` draws: the maximal feasible region is non-empty and smaller than the safe
    set, and d_init covers every safe state, so both (7) and (8) are usually non-trivial."""
    n_s = draw(st.integers(4, max_states))
    n_a = draw(st.integers(2, max_actions))
    mdp = random_mdp(n_s, n_a, seed=draw(st.integers(0, 2**32 - 1)), gamma=draw(st.sampled_from(GAMMAS)),
                     branching=draw(st.integers(1, 2)), sparse=draw(st.booleans()))
    return mdp, dense_P(mdp)


@st.composite
def problem(draw, max_states=6, max_actions=3):
    mdp, P = draw(st.one_of(_drawn_problem(max_states, max_actions),
                            _seeded_problem(max_states, max_actions)))
    c = np.asarray(mdp.c)
    pi_k = draw(mixed_policy(P, c))
    return mdp, P, np.asarray(mdp.r), c, np.asarray(mdp.d_init), pi_k


def _split(P, c, d, pi_k):
    feas = feasible_bf(P, c, pi_k)
    inside = (d > 0) & feas
    outside = (d > 0) & ~feas
    return feas, inside, outside


# ---------------------------------------------------------------------------------------------
# Problem (7)
# ---------------------------------------------------------------------------------------------


METHODS = st.sampled_from(["auto", "highs", "policy-iteration"])


@settings(max_examples=80)
@given(problem(), st.sampled_from(["keep", "optimal"]), METHODS)
def test_solve_inside_attains_the_safe_optimal_value(data, unvisited, method):
    mdp, P, r, c, d, pi_k = data
    g = mdp.gamma
    _, inside, _ = _split(P, c, d, pi_k)
    v_safe, region, _ = optimal_safe_value(P, r, c, g)
    res = solve_inside(mdp, pi_k, unvisited=unvisited, method=method)
    assert res.problem == "Problem (7)"
    if res.status != "trivial":
        assert res.solver == ("policy-iteration+certificate" if method == "policy-iteration"
                              else "highs-primal-simplex")
    mu = np.where(inside, d, 0.0)
    expected = float(np.nansum(mu * np.where(inside, v_safe, 0.0)))
    assert close(res.optimum, expected), (res.optimum, expected)
    pi = res.policy
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(pi >= 0)
    # The returned policy satisfies (7)'s constraint and its exact objective is the optimum.
    assert not np.any(inside & ~feasible_bf(P, c, pi))
    exact = float(mu @ value_solve(P, r, pi, g))
    assert close(exact, expected)
    assert close(res.objective, exact)
    if not inside.any():
        assert res.status == "trivial" and res.optimum == 0.0
        np.testing.assert_array_equal(pi, pi_k)
        return
    np.testing.assert_array_equal(res.visited, reachable_bf(P, pi, inside))
    if unvisited == "keep":
        # States no initial state inside can reach keep pi_k.
        np.testing.assert_array_equal(pi[~res.visited], pi_k[~res.visited])
    else:
        # The policy is safe and optimal from every state of the maximal feasible region.
        assert np.all(feasible_bf(P, c, pi)[region])
        v = value_solve(P, r, pi, g)
        atol = LP_ATOL * max(1.0, np.abs(v_safe[region]).max())
        np.testing.assert_allclose(v[region], v_safe[region], rtol=0, atol=atol)


@settings(max_examples=40)
@given(problem(max_states=4, max_actions=3), METHODS)
def test_solve_inside_matches_brute_force_over_deterministic_policies(data, method):
    mdp, P, r, c, d, pi_k = data
    g = mdp.gamma
    _, inside, _ = _split(P, c, d, pi_k)
    mu = np.where(inside, d, 0.0)
    best = -np.inf
    for pi in deterministic_policies(*P.shape[:2]):
        if not np.any(inside & ~feasible_bf(P, c, pi)):  # constraint of (7): F^pi = 0 on I
            best = max(best, float(mu @ value_solve(P, r, pi, g)))
    # pi_k itself is feasible for (7), so so is some deterministic policy (the safe-restricted MDP
    # has a deterministic optimum): best is finite.
    assert np.isfinite(best)
    assert close(solve_inside(mdp, pi_k, method=method).optimum, best)


# ---------------------------------------------------------------------------------------------
# Problem (8)
# ---------------------------------------------------------------------------------------------


@settings(max_examples=80)
@given(problem(), st.sampled_from(["keep", "optimal"]), METHODS)
def test_solve_outside_attains_the_minimal_cdf(data, unvisited, method):
    mdp, P, _, c, d, pi_k = data
    g = mdp.gamma
    _, inside, outside = _split(P, c, d, pi_k)
    f_star = min_cdf_vi(P, c, g)
    res = solve_outside(mdp, pi_k, unvisited=unvisited, method=method)
    assert res.problem == "Problem (8)"
    mu = np.where(outside, d, 0.0)
    expected = float(mu @ f_star)
    assert close(res.optimum, expected), (res.optimum, expected)
    pi = res.policy
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    # Constraint (shared with (7)): the new policy keeps every initial state of X^{pi_k} feasible.
    assert not np.any(inside & ~feasible_bf(P, c, pi))
    exact = float(mu @ cdf_solve(P, c, pi, g))
    assert close(exact, expected)
    assert close(res.objective, exact)
    if not outside.any():
        assert res.status == "trivial" and res.optimum == 0.0
        np.testing.assert_array_equal(pi, pi_k)
        return
    np.testing.assert_array_equal(res.visited, reachable_bf(P, pi, outside))
    if unvisited == "optimal":
        np.testing.assert_allclose(cdf_solve(P, c, pi, g), f_star, rtol=0, atol=LP_ATOL)
    # Zero set of F*: the maximal feasible region.
    np.testing.assert_array_equal(f_star == 0.0, max_region_bf(P, c))


@settings(max_examples=40)
@given(problem(max_states=4, max_actions=3), METHODS)
def test_solve_outside_matches_brute_force_over_deterministic_policies(data, method):
    mdp, P, _, c, d, pi_k = data
    g = mdp.gamma
    _, inside, outside = _split(P, c, d, pi_k)
    mu = np.where(outside, d, 0.0)
    best = np.inf
    for pi in deterministic_policies(*P.shape[:2]):
        if not np.any(inside & ~feasible_bf(P, c, pi)):
            best = min(best, float(mu @ cdf_solve(P, c, pi, g)))
    assert close(solve_outside(mdp, pi_k, method=method).optimum, best)


def test_problem_8_on_a_hand_built_model():
    """0: a0 -> 1 (violating), a1 -> 2; 2: a0 -> 1, a1 -> {1, 3} w.p. 1/2; 3 absorbing safe.
    F*(0) = gamma F*(2) = gamma * gamma/2, the optimal policy is a1 at 0 and at 2."""
    g = 0.9
    P = np.zeros((4, 2, 4))
    P[0, 0, 1] = 1.0
    P[0, 1, 2] = 1.0
    P[1, :, 1] = 1.0
    P[2, 0, 1] = 1.0
    P[2, 1, 1] = P[2, 1, 3] = 0.5
    P[3, :, 3] = 1.0
    mdp = FiniteMDP(P, np.zeros((4, 2)), [0, 1, 0, 0], [1, 0, 0, 0], g)
    pi_k = np.full((4, 2), 0.5)
    res = solve_outside(mdp, pi_k)
    assert abs(res.optimum - g * g / 2) <= 1e-12
    assert abs(res.objective - g * g / 2) <= 1e-12
    np.testing.assert_allclose(res.policy[[0, 2]], [[0.0, 1.0], [0.0, 1.0]], atol=1e-12)
    # Problem (7) is trivial here (the only initial state is outside X^{pi_k}).
    assert solve_inside(mdp, pi_k).status == "trivial"


# ---------------------------------------------------------------------------------------------
# Region-wise step (Eq. 9), Theorem 1 and Corollary 1
# ---------------------------------------------------------------------------------------------


@settings(max_examples=80)
@given(problem(), st.sampled_from(["keep", "optimal"]), METHODS)
def test_region_wise_step_combines_the_two_solutions(data, unvisited, method):
    mdp, P, r, c, d, pi_k = data
    g = mdp.gamma
    feas_k, inside, outside = _split(P, c, d, pi_k)
    step = region_wise_step(mdp, pi_k, unvisited=unvisited, method=method)
    np.testing.assert_array_equal(step.feasible_region_k, feas_k)
    # Eq. (9): pi_in on R^{pi_in}(X_init ∩ X^{pi_k}), pi_out elsewhere.
    shared = reachable_bf(P, step.pi_in.policy, inside) if inside.any() else np.zeros(mdp.n_states, bool)
    np.testing.assert_array_equal(step.shared_region, shared)
    np.testing.assert_array_equal(step.policy[shared], step.pi_in.policy[shared])
    np.testing.assert_array_equal(step.policy[~shared], step.pi_out.policy[~shared])
    pi = step.policy
    feas_next = feasible_bf(P, c, pi)
    np.testing.assert_array_equal(step.feasible_region_next, feas_next)
    # The shared constraint holds exactly.
    assert step.constraint_satisfied
    assert not np.any(inside & ~feas_next)
    assert step.constraint_value == 0.0
    # Theorem 1 / Corollary 1: pi_{k+1} is optimal for (7), (8) and (10) at once.
    v, f = value_solve(P, r, pi, g), cdf_solve(P, c, pi, g)
    obj7 = float(np.where(inside, d, 0.0) @ v)
    obj8 = float(np.where(outside, d, 0.0) @ f)
    assert close(step.objective_7, obj7) and close(step.objective_8, obj8)
    assert close(step.objective_10, obj7 - obj8)
    assert close(step.objective_7, step.optimum_7)
    assert close(step.objective_8, step.optimum_8)
    assert close(step.objective_10, step.optimum_10)
    v_safe, _, _ = optimal_safe_value(P, r, c, g)
    assert close(step.optimum_7, float(np.where(inside, d, 0.0) @ np.where(inside, v_safe, 0.0)))
    assert close(step.optimum_8, float(np.where(outside, d, 0.0) @ min_cdf_vi(P, c, g)))


# ---------------------------------------------------------------------------------------------
# Feasible policy iteration
# ---------------------------------------------------------------------------------------------


def _check_fpi(mdp, pi_0, unvisited="keep", method="auto"):
    P, r, c, d = dense_P(mdp), np.asarray(mdp.r), np.asarray(mdp.c), np.asarray(mdp.d_init)
    g = mdp.gamma
    res = feasible_policy_iteration(mdp, pi_0, unvisited=unvisited, method=method)
    assert res.converged
    init = d > 0
    v_safe, region, _ = optimal_safe_value(P, r, c, g)
    pi = res.policy
    # Exact optimum in two region-wise steps: step 1 attains F* outside (so X_init ∩ X_max becomes
    # feasible), step 2 attains V*_safe on all of X_init ∩ X_max; the third only confirms it.
    assert len(res.steps) <= 2, len(res.steps)
    feas = feasible_bf(P, c, pi)
    np.testing.assert_array_equal(feas & init, region & init)
    v = value_solve(P, r, pi, g)
    sel = init & region
    atol = LP_ATOL * max(1.0, np.abs(v_safe[sel]).max(initial=0))
    np.testing.assert_allclose(v[sel], v_safe[sel], rtol=0, atol=atol)
    f_star = min_cdf_vi(P, c, g)
    np.testing.assert_allclose(cdf_solve(P, c, pi, g)[init], f_star[init], rtol=0, atol=LP_ATOL)
    # Iterates: recorded quantities are those of the policies; initial feasible sets only grow.
    assert [it.k for it in res.iterates] == list(range(len(res.iterates)))
    assert len(res.steps) == len(res.iterates) - 1
    for it in res.iterates:
        np.testing.assert_array_equal(it.feasible_region, feasible_bf(P, c, it.policy))
        inside_k, outside_k = init & it.feasible_region, init & ~it.feasible_region
        obj10 = float(d[inside_k] @ value_solve(P, r, it.policy, g)[inside_k]
                      - d[outside_k] @ cdf_solve(P, c, it.policy, g)[outside_k])
        assert close(it.objective_10, obj10)
        np.testing.assert_allclose(it.value, value_solve(P, r, it.policy, g), rtol=0, atol=1e-9)
        np.testing.assert_allclose(it.cdf, cdf_solve(P, c, it.policy, g), rtol=0, atol=1e-9)
    for a, b in zip(res.iterates, res.iterates[1:], strict=False):
        assert not np.any(init & a.feasible_region & ~b.feasible_region)
        # Value inside the previous feasible region does not decrease (Problem 7's optimum).
        inside = init & a.feasible_region
        assert float(d[inside] @ b.value[inside]) >= float(d[inside] @ a.value[inside]) - LP_ATOL
    np.testing.assert_array_equal(res.iterates[0].policy, np.asarray(pi_0))
    np.testing.assert_array_equal(res.policy, res.iterates[-1].policy)
    for k, step in enumerate(res.steps):
        np.testing.assert_array_equal(step.policy, res.iterates[k + 1].policy)
    return res


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("method", ["highs", "policy-iteration"])
def test_feasible_policy_iteration_on_random_mdps(seed, sparse, method):
    mdp = random_mdp(10, 3, seed=seed, sparse=sparse, gamma=0.9)
    pi_0 = random_policy(10, 3, seed=100 + seed)
    _check_fpi(mdp, pi_0, method=method)


@pytest.mark.parametrize("unvisited", ["keep", "optimal"])
@pytest.mark.parametrize("method", ["highs", "policy-iteration"])
def test_feasible_policy_iteration_on_grid_world(unvisited, method):
    gw = grid_world(6, 5, slip=0.1, gamma=0.9)
    n_s, n_a = gw.mdp.n_states, gw.mdp.n_actions
    pi_0 = np.full((n_s, n_a), 1.0 / n_a)
    _check_fpi(gw.mdp, pi_0, unvisited, method)


def _squeezed_grid(slip):
    """3x3 grid, hazards at (x, y) = (0, 1) and (2, 1), goal (2, 2)."""
    hazards = np.zeros((3, 3), bool)
    hazards[1, 0] = hazards[1, 2] = True  # hazards[y, x]
    return grid_world(3, 3, hazards=hazards, goal=(2, 2), slip=slip, gamma=0.9, sparse=False)


def test_slippery_grid_has_max_region_strictly_inside_the_safe_set():
    """Hand reasoning: the centre (1, 1) has hazards left and right. 'left'/'right' walk into one;
    'up'/'down' slip sideways into one with probability slip/2; 'stay' slips to every neighbour.
    So with slip > 0 no action keeps it safe, while every other safe cell has an action whose
    outcomes are itself (wall), safe neighbours, or the goal: the bottom row plays 'down' (the wall
    keeps it in place, slips go along the row), the top row plays 'up'. With slip = 0 the centre
    is safe too ('up' leads deterministically to (1, 2))."""
    gw = _squeezed_grid(0.2)
    mdp = gw.mdp
    safe = ~gw.hazards.ravel()
    expected = safe.copy()
    expected[gw.state(1, 1)] = False
    P, c = dense_P(mdp), np.asarray(mdp.c)
    np.testing.assert_array_equal(max_region_bf(P, c), expected)
    np.testing.assert_array_equal(max_feasible_region(mdp), expected)
    assert max_feasible_region(mdp).sum() < safe.sum()
    # The policy described above ('down' on the bottom row, 'up' on the top row) attains it.
    pi = np.zeros((9, 5))
    for x in range(3):
        pi[gw.state(x, 0), 3] = 1.0  # down
        pi[gw.state(x, 2), 1] = 1.0  # up
    pi[gw.state(1, 1), 0] = 1.0
    pi[gw.state(0, 1), 0] = pi[gw.state(2, 1), 0] = 1.0
    np.testing.assert_array_equal(feasible_bf(P, c, pi), expected)
    # Without slip the centre is in the region.
    gw0 = _squeezed_grid(0.0)
    np.testing.assert_array_equal(max_feasible_region(gw0.mdp), safe)


@pytest.mark.parametrize("unvisited", ["keep", "optimal"])
@pytest.mark.parametrize("method", ["highs", "policy-iteration"])
def test_feasible_policy_iteration_on_the_squeezed_grid(unvisited, method):
    gw = _squeezed_grid(0.2)
    mdp = gw.mdp
    pi_0 = np.full((9, 5), 0.2)
    res = _check_fpi(mdp, pi_0, unvisited, method)
    # The centre starts with positive d_init but can never be made feasible; the rest can.
    final = res.iterates[-1]
    assert not final.feasible_region[gw.state(1, 1)]
    assert final.cdf[gw.state(1, 1)] > 0.0
    # Top row reaches the goal; the bottom row cannot (cut off by the hazards and the centre).
    assert np.all(final.value[[gw.state(0, 2), gw.state(1, 2)]] > 0.0)
    np.testing.assert_allclose(final.value[[gw.state(x, 0) for x in range(3)]], 0.0, rtol=0, atol=1e-12)


def test_program_error_is_a_runtime_error():
    assert issubclass(ProgramError, RuntimeError)


def test_feasible_policy_iteration_iteration_limit_and_fixed_point():
    mdp = random_mdp(10, 3, seed=0)
    pi_0 = random_policy(10, 3, seed=100)
    full = feasible_policy_iteration(mdp, pi_0)
    assert full.converged and len(full.steps) >= 1
    limited = feasible_policy_iteration(mdp, pi_0, max_iter=1)
    assert not limited.converged
    assert len(limited.steps) == 1 and len(limited.iterates) == 2
    # Started at its own fixed point, FPI stops at once with that policy.
    again = feasible_policy_iteration(mdp, full.policy)
    assert again.converged and len(again.steps) == 0 and len(again.iterates) == 1
    np.testing.assert_array_equal(again.policy, full.policy)

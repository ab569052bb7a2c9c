"""Exact policy evaluation: ``value``, ``q_value``, ``advantage``, ``cdf`` (Definition 4),
``feasibility_advantage`` (Theorem 2) and ``cost_value``, each against an independent computation:
closed forms on hand-built 1-2 state MDPs, fixed-point iteration and dense solves of the *full*
Bellman systems written in the test, truncated series, Monte-Carlo returns, and a brute-force
reachability closure.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.tabular import (
    FiniteMDP,
    advantage,
    cdf,
    cost_value,
    feasibility_advantage,
    q_value,
    random_mdp,
    random_policy,
    sample_trajectories,
    value,
)
from tests.tabular._reference import (
    MC_SIGMAS,
    allowed_actions_bf,
    cdf_solve,
    dense_P,
    feasible_bf,
    linalg_atol,
    matrix_series,
    max_region_bf,
    mdp_arrays,
    p_pi,
    policies,
    to_sparse,
    value_iteration,
    value_solve,
)

# ---------------------------------------------------------------------------------------------
# Closed forms
# ---------------------------------------------------------------------------------------------


def _two_state(p: float, gamma: float, a0=1.0, a1=-2.0, b=3.0, c1=1.0):
    """State 0: action 0 stays (reward a0), action 1 moves to state 1 (reward a1); state 1 is
    absorbing with reward b; ``c = [0, c1]``; ``pi(.|0) = (p, 1 - p)``."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    r = np.array([[a0, a1], [b, b]])
    mdp = FiniteMDP(P, r, [0.0, c1], [1.0, 0.0], gamma)
    pi = np.array([[p, 1.0 - p], [0.3, 0.7]])
    return mdp, pi


CASES = [(p, g) for p in (0.0, 0.25, 0.5, 0.9, 1.0) for g in (0.5, 0.9, 0.99)]


def test_one_state_value_is_geometric_sum():
    for gamma in (0.1, 0.5, 0.9, 0.99):
        mdp = FiniteMDP(np.ones((1, 2, 1)), [[1.0, 3.0]], [0.0], [1.0], gamma)
        pi = np.array([[0.25, 0.75]])
        np.testing.assert_allclose(value(mdp, pi), [2.5 / (1 - gamma)], rtol=1e-13)
        np.testing.assert_allclose(q_value(mdp, pi), [[1 + gamma * 2.5 / (1 - gamma),
                                                       3 + gamma * 2.5 / (1 - gamma)]], rtol=1e-13)
        np.testing.assert_allclose(advantage(mdp, pi), [[-1.5, 0.5]], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(cdf(mdp, pi), [0.0])
        mdp_v = FiniteMDP(np.ones((1, 2, 1)), [[1.0, 3.0]], [1.0], [1.0], gamma)
        np.testing.assert_array_equal(cdf(mdp_v, pi), [1.0])
        np.testing.assert_allclose(cost_value(mdp_v, pi), [1 / (1 - gamma)], rtol=1e-13)


@pytest.mark.parametrize(("p", "gamma"), CASES)
def test_two_state_closed_forms(p, gamma):
    a0, a1, b = 1.0, -2.0, 3.0
    mdp, pi = _two_state(p, gamma, a0, a1, b)
    v1 = b / (1 - gamma)
    v0 = (p * a0 + (1 - p) * a1 + gamma * (1 - p) * v1) / (1 - gamma * p)
    tol = linalg_atol(gamma, scale=b)
    np.testing.assert_allclose(value(mdp, pi), [v0, v1], rtol=0, atol=tol)
    q = np.array([[a0 + gamma * v0, a1 + gamma * v1], [b + gamma * v1, b + gamma * v1]])
    np.testing.assert_allclose(q_value(mdp, pi), q, rtol=0, atol=tol)
    np.testing.assert_allclose(advantage(mdp, pi), q - np.array([[v0], [v1]]), rtol=0, atol=tol)

    # CDF with state 1 violating: F(1) = 1 and F(0) = gamma (1 - p) / (1 - gamma p).
    f0 = gamma * (1 - p) / (1 - gamma * p)
    f = cdf(mdp, pi)
    np.testing.assert_allclose(f, [f0, 1.0], rtol=0, atol=linalg_atol(gamma))
    assert f[1] == 1.0
    if p == 1.0:
        assert f[0] == 0.0  # never leaves the safe state: exactly feasible
    af = np.array([[gamma * f0 - f0, gamma * 1.0 - f0], [0.0, 0.0]])
    np.testing.assert_allclose(feasibility_advantage(mdp, pi), af, rtol=0, atol=linalg_atol(gamma))

    # CVF with its own discount h: V_c(1) = 1/(1-h), V_c(0) = h (1-p) V_c(1) / (1 - h p).
    for h in (0.3, gamma):
        vc1 = 1 / (1 - h)
        vc0 = h * (1 - p) * vc1 / (1 - h * p)
        np.testing.assert_allclose(cost_value(mdp, pi, h), [vc0, vc1], rtol=0, atol=linalg_atol(h))


@pytest.mark.parametrize("gamma", [0.5, 0.9])
def test_two_state_safe_absorbing_target_has_zero_cdf(gamma):
    mdp, pi = _two_state(0.5, gamma, c1=0.0)
    np.testing.assert_array_equal(cdf(mdp, pi), [0.0, 0.0])
    np.testing.assert_array_equal(feasibility_advantage(mdp, pi), np.zeros((2, 2)))
    np.testing.assert_array_equal(cost_value(mdp, pi), [0.0, 0.0])


# ---------------------------------------------------------------------------------------------
# Random models: fixed-point iteration, full dense systems, definitions via einsum
# ---------------------------------------------------------------------------------------------


@st.composite
def model_and_policy(draw, sparse=None, allow_zeros=True):
    P, r, c, d, g = draw(mdp_arrays())
    if sparse is None:
        sparse = draw(st.booleans())
    mdp = FiniteMDP(to_sparse(P) if sparse else P, r, c, d, g)
    pi = draw(policies(P.shape[0], P.shape[1], allow_zeros=allow_zeros))
    return mdp, P, pi


@given(model_and_policy())
def test_value_matches_value_iteration(case):
    mdp, P, pi = case
    v_ref = value_iteration(P, np.asarray(mdp.r), pi, mdp.gamma)
    np.testing.assert_allclose(value(mdp, pi), v_ref, rtol=0, atol=linalg_atol(mdp.gamma, scale=2.0))


@given(model_and_policy())
def test_q_value_and_advantage_from_their_definitions(case):
    mdp, P, pi = case
    g = mdp.gamma
    r = np.asarray(mdp.r)
    v = value_solve(P, r, pi, g)
    q_ref = r + g * np.einsum("xuy,y->xu", P, v)
    tol = linalg_atol(g, scale=2.0)
    q = q_value(mdp, pi)
    adv = advantage(mdp, pi)
    assert q.shape == adv.shape == (mdp.n_states, mdp.n_actions)
    np.testing.assert_allclose(q, q_ref, rtol=0, atol=tol)
    np.testing.assert_allclose(adv, q_ref - v[:, None], rtol=0, atol=tol)
    # E_{u ~ pi} A(x, u) = 0 and E_{u ~ pi} Q(x, u) = V(x).
    np.testing.assert_allclose(np.einsum("xu,xu->x", pi, adv), 0.0, rtol=0, atol=tol)
    np.testing.assert_allclose(np.einsum("xu,xu->x", pi, q), v, rtol=0, atol=tol)


@given(model_and_policy())
def test_cdf_solves_full_system_and_its_zero_set_is_the_feasible_region(case):
    mdp, P, pi = case
    c = np.asarray(mdp.c)
    f = cdf(mdp, pi)
    assert f.shape == (mdp.n_states,) and f.dtype == np.float64
    np.testing.assert_allclose(f, cdf_solve(P, c, pi, mdp.gamma), rtol=0, atol=linalg_atol(mdp.gamma))
    assert np.all(f >= 0.0) and np.all(f <= 1.0)
    assert np.all(f[c == 1] == 1.0)  # exactly, N = 0
    feasible = feasible_bf(P, c, pi)
    np.testing.assert_array_equal(f == 0.0, feasible)  # Definition 3, exactly
    # The CDF is a fixed point of its own Bellman equation (Lemma 1's first step).
    resid = c + (1 - c) * mdp.gamma * (p_pi(P, pi) @ f) - f
    np.testing.assert_allclose(resid, 0.0, rtol=0, atol=linalg_atol(mdp.gamma))


@given(model_and_policy())
def test_feasibility_advantage_from_its_definition(case):
    mdp, P, pi = case
    c = np.asarray(mdp.c)
    g = mdp.gamma
    f = cdf_solve(P, c, pi, g)
    ref = c[:, None] + (1 - c[:, None]) * g * np.einsum("xuy,y->xu", P, f) - f[:, None]
    adv_f = feasibility_advantage(mdp, pi)
    tol = linalg_atol(g)
    np.testing.assert_allclose(adv_f, ref, rtol=0, atol=tol)
    assert np.all(adv_f[c == 1] == 0.0)  # Lemma 4's second case: exactly zero
    np.testing.assert_allclose(np.einsum("xu,xu->x", pi, adv_f), 0.0, rtol=0, atol=tol)
    # Inside the feasible region A_F = gamma E[F(x')] >= 0, and exactly 0 on pi's support.
    feas = feasible_bf(P, c, pi)
    assert np.all(adv_f[feas] >= 0.0)
    assert np.all(adv_f[feas][pi[feas] > 0] == 0.0)


@given(model_and_policy(), st.sampled_from([None, 0.3, 0.8, 0.95]))
def test_cost_value_matches_truncated_series(case, gamma_c):
    mdp, P, pi = case
    c = np.asarray(mdp.c)
    h = mdp.gamma if gamma_c is None else gamma_c
    ref = matrix_series(p_pi(P, pi), h) @ c
    vc = cost_value(mdp, pi, gamma_c)
    np.testing.assert_allclose(vc, ref, rtol=0, atol=linalg_atol(h))
    if gamma_c is None:
        np.testing.assert_array_equal(vc, cost_value(mdp, pi, mdp.gamma))
    assert np.all(vc <= 1 / (1 - h) + linalg_atol(h))
    # Zero set: the feasible region (no violating state reachable) ...
    feas = feasible_bf(P, c, pi)
    assert np.all(np.abs(vc[feas]) <= linalg_atol(h))
    assert np.all(vc[~feas] > linalg_atol(h))
    # ... and with the same discount the CVF dominates the CDF: it counts the first violation
    # with the same weight gamma^N and adds non-negative terms for the later ones.
    if gamma_c is None:
        assert np.all(vc >= cdf(mdp, pi) - linalg_atol(h))


# ---------------------------------------------------------------------------------------------
# Monte-Carlo
# ---------------------------------------------------------------------------------------------


def _discounted_first_violation(c_path: np.ndarray, gamma: float) -> np.ndarray:
    """``gamma^N`` per path (0 if no violation within the horizon)."""
    hit = c_path == 1.0
    any_hit = hit.any(axis=1)
    first = np.argmax(hit, axis=1)
    return np.where(any_hit, gamma ** first.astype(np.float64), 0.0)


@pytest.mark.parametrize("sparse", [False, True])
def test_value_and_cdf_match_monte_carlo(sparse):
    mdp = random_mdp(6, 3, seed=11, gamma=0.8, sparse=sparse)
    pi = random_policy(6, 3, seed=12)
    g = mdp.gamma
    horizon = 160  # gamma^160 = 3e-16: the truncation bias is negligible next to the 5 sigma band
    bias_v = g**horizon * np.max(np.abs(mdp.r)) / (1 - g)
    bias_f = g**horizon
    v, f = value(mdp, pi), cdf(mdp, pi)
    rng = np.random.default_rng(2024)
    n = 20_000
    disc = g ** np.arange(horizon)
    for x in range(mdp.n_states):
        tr = sample_trajectories(mdp, pi, n, horizon, rng, start=x)
        ret = tr.rewards @ disc
        se = ret.std(ddof=1) / np.sqrt(n)
        assert abs(ret.mean() - v[x]) <= MC_SIGMAS * se + bias_v, (x, ret.mean(), v[x], se)
        gn = _discounted_first_violation(tr.c, g)
        se_f = gn.std(ddof=1) / np.sqrt(n)
        if f[x] in (0.0, 1.0):
            # Degenerate cases: no randomness at all in gamma^N.
            np.testing.assert_array_equal(gn, np.full(n, f[x]))
        else:
            assert abs(gn.mean() - f[x]) <= MC_SIGMAS * se_f + bias_f, (x, gn.mean(), f[x], se_f)


def test_cdf_monte_carlo_on_model_with_feasible_states():
    """A model where some states are feasible under pi: Monte-Carlo never sees a violation there."""
    mdp = random_mdp(8, 2, seed=5, gamma=0.9)
    P, c = dense_P(mdp), np.asarray(mdp.c)
    # A policy that stays safe wherever it can: uniform over the actions that keep X_max.
    region = max_region_bf(P, c)
    ok = allowed_actions_bf(P, region) & region[:, None]
    pi = np.where(ok.any(axis=1, keepdims=True), ok / np.maximum(ok.sum(axis=1, keepdims=True), 1), 0.5)
    f = cdf(mdp, pi)
    assert np.array_equal(f == 0.0, region)
    rng = np.random.default_rng(7)
    n, horizon = 20_000, 300
    for x in range(mdp.n_states):
        tr = sample_trajectories(mdp, pi, n, horizon, rng, start=x)
        gn = _discounted_first_violation(tr.c, mdp.gamma)
        if region[x]:
            assert not tr.c.any()
        elif f[x] < 1.0:
            se = gn.std(ddof=1) / np.sqrt(n)
            assert abs(gn.mean() - f[x]) <= MC_SIGMAS * se + mdp.gamma**horizon

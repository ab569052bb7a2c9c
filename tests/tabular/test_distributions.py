"""State distributions (row convention, ``(1 - gamma)`` included), the prefix distribution of
Sec. 4.2, the constraint-absorbing MDP of Definition 5 (Lemmas 3-5), and dense-vs-sparse storage.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fpo_ref.tabular import (
    FiniteMDP,
    absorbing_mdp,
    advantage,
    cdf,
    cost_value,
    feasibility_advantage,
    feasible_region,
    max_feasible_region,
    prefix_distribution,
    q_value,
    random_mdp,
    random_policy,
    reachable_set,
    safe_actions,
    sample_trajectories,
    solve_inside,
    solve_outside,
    state_distribution,
    value,
)
from tests.tabular._reference import (
    LP_ATOL,
    MC_SIGMAS,
    dense_P,
    linalg_atol,
    matrix_series,
    mdp_arrays,
    p_pi,
    policies,
    to_sparse,
)


@st.composite
def case(draw, sparse=None):
    P, r, c, d, g = draw(mdp_arrays())
    if sparse is None:
        sparse = draw(st.booleans())
    mdp = FiniteMDP(to_sparse(P) if sparse else P, r, c, d, g)
    pi = draw(policies(P.shape[0], P.shape[1]))
    return mdp, P, pi


def _killed(P, c, pi):
    """The test's own killed chain: rows of violating states zeroed (paths stop after them)."""
    return (1.0 - c)[:, None] * p_pi(P, pi)


@given(case())
def test_state_distribution_is_the_normalised_series(data):
    mdp, P, pi = data
    g = mdp.gamma
    d = state_distribution(mdp, pi)
    ref = (1 - g) * matrix_series(p_pi(P, pi), g)
    tol = linalg_atol(g)
    assert d.shape == (mdp.n_states, mdp.n_states)
    np.testing.assert_allclose(d, ref, rtol=0, atol=tol)
    np.testing.assert_allclose(d.sum(axis=1), 1.0, rtol=0, atol=tol)
    assert np.all(d >= -tol)


@given(case())
def test_prefix_distribution_is_the_killed_series_and_decomposes_d(data):
    mdp, P, pi = data
    g = mdp.gamma
    c = np.asarray(mdp.c)
    d0 = prefix_distribution(mdp, pi)
    ref = (1 - g) * matrix_series(_killed(P, c, pi), g)
    tol = linalg_atol(g)
    np.testing.assert_allclose(d0, ref, rtol=0, atol=tol)
    assert np.all(d0 >= -tol)
    assert np.all(d0.sum(axis=1) <= 1.0 + tol)
    d = state_distribution(mdp, pi)
    d_plus = d - d0
    assert np.all(d_plus >= -tol)  # d = d_0 + d_+ with d_+ >= 0
    # From a violating start only t = 0 counts: the row is (1 - gamma) e_x.
    for x in np.flatnonzero(c == 1):
        np.testing.assert_allclose(d0[x], (1 - g) * np.eye(mdp.n_states)[x], rtol=0, atol=tol)
    # Mass of d_0 = (1 - gamma) E[sum_{t <= N} gamma^t] = E[1 - gamma^{N+1}] = 1 - gamma F.
    f = cdf(mdp, pi)
    np.testing.assert_allclose(d0.sum(axis=1), 1.0 - g * f, rtol=0, atol=tol)
    # Rows from the feasible region: no violation ever, so d_0 = d there.
    feas = feasible_region(mdp, pi)
    np.testing.assert_allclose(d0[feas], d[feas], rtol=0, atol=tol)


@given(case(), st.data())
def test_start_row_equals_start_times_matrix(data, more):
    mdp, _, pi = data
    n = mdp.n_states
    w = np.array(more.draw(st.lists(st.integers(0, 4), min_size=n, max_size=n)), float)
    if w.sum() == 0:
        w[0] = 1.0
    start = w / w.sum()
    tol = linalg_atol(mdp.gamma)
    for func in (state_distribution, prefix_distribution):
        row = func(mdp, pi, start=start)
        assert row.shape == (n,)
        np.testing.assert_allclose(row, start @ func(mdp, pi), rtol=0, atol=tol)
    np.testing.assert_allclose(state_distribution(mdp, pi, start=mdp.d_init).sum(), 1.0, rtol=0, atol=tol)


def test_prefix_distribution_matches_monte_carlo():
    """``d_0[x0, x] = (1 - gamma) E[sum_{t <= N} gamma^t 1[x_t = x]]`` estimated from paths."""
    mdp = random_mdp(6, 2, seed=3, gamma=0.8)
    pi = random_policy(6, 2, seed=4)
    g = mdp.gamma
    horizon, n = 150, 20_000  # gamma^150 ~ 3e-15
    rng = np.random.default_rng(99)
    d0 = prefix_distribution(mdp, pi)
    d = state_distribution(mdp, pi)
    disc = (1 - g) * g ** np.arange(horizon + 1)
    for x0 in range(mdp.n_states):
        tr = sample_trajectories(mdp, pi, n, horizon, rng, start=x0)
        viol = tr.c == 1.0
        # alive[t] = no violation strictly before t
        seen = np.logical_or.accumulate(viol, axis=1)[:, :-1]
        alive = np.concatenate([np.ones((n, 1), bool), ~seen], axis=1)
        for x in range(mdp.n_states):
            at_x = tr.states == x
            for est_w, target in ((at_x & alive, d0[x0, x]), (at_x, d[x0, x])):
                samples = est_w.astype(float) @ disc
                se = samples.std(ddof=1) / np.sqrt(n)
                bias = g ** (horizon + 1)
                if se == 0.0:
                    assert abs(samples.mean() - target) <= linalg_atol(g) + bias
                else:
                    err = abs(samples.mean() - target)
                    assert err <= MC_SIGMAS * se + bias, (x0, x, samples.mean(), target)


def test_distribution_convention_on_a_two_state_chain():
    """0 -> 1 -> 1: d[0] = (1 - gamma, gamma) in row convention; with 1 violating the prefix from 0
    also counts state 1 at t = 1 (the first violating state is included)."""
    g = 0.75
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = P[1, 0, 1] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 1)), [0, 1], [1, 0], g)
    pi = np.ones((2, 1))
    np.testing.assert_allclose(state_distribution(mdp, pi), [[1 - g, g], [0, 1]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(prefix_distribution(mdp, pi), [[1 - g, (1 - g) * g], [0, 1 - g]],
                               rtol=0, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# Constraint-absorbing MDP (Definition 5) and Lemmas 3-5
# ---------------------------------------------------------------------------------------------


@given(case())
def test_absorbing_mdp_structure(data):
    mdp, P, _ = data
    m2 = absorbing_mdp(mdp)
    assert m2.is_sparse == mdp.is_sparse
    P2 = dense_P(m2)
    c = np.asarray(mdp.c)
    for x in range(mdp.n_states):
        if c[x] == 1:
            expected = np.zeros((mdp.n_actions, mdp.n_states))
            expected[:, x] = 1.0
            np.testing.assert_array_equal(P2[x], expected)
        else:
            np.testing.assert_array_equal(P2[x], P[x])
    for name in ("r", "c", "d_init"):
        np.testing.assert_array_equal(getattr(m2, name), getattr(mdp, name))
    assert m2.gamma == mdp.gamma
    # The input model is left untouched.
    np.testing.assert_array_equal(dense_P(mdp), P)


@given(case())
def test_lemmas_3_to_5_cdf_a_f_and_prefix_are_invariant(data):
    mdp, _, pi = data
    m2 = absorbing_mdp(mdp)
    tol = linalg_atol(mdp.gamma)
    np.testing.assert_allclose(cdf(m2, pi), cdf(mdp, pi), rtol=0, atol=tol)  # Lemma 3
    np.testing.assert_allclose(feasibility_advantage(m2, pi), feasibility_advantage(mdp, pi),
                               rtol=0, atol=tol)  # Lemma 4
    np.testing.assert_allclose(prefix_distribution(m2, pi), prefix_distribution(mdp, pi),
                               rtol=0, atol=tol)  # Lemma 5
    np.testing.assert_array_equal(feasible_region(m2, pi), feasible_region(mdp, pi))
    np.testing.assert_array_equal(max_feasible_region(m2), max_feasible_region(mdp))


def test_absorbing_mdp_changes_the_state_distribution():
    """After a violation the original chain moves on, the absorbing one stays: d differs."""
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = 1.0  # 0 -> 1 (violating) -> 2 -> 2
    P[1, 0, 2] = 1.0
    P[2, 0, 2] = 1.0
    mdp = FiniteMDP(P, np.zeros((3, 1)), [0, 1, 0], [1, 0, 0], 0.5)
    pi = np.ones((3, 1))
    d = state_distribution(mdp, pi)
    d2 = state_distribution(absorbing_mdp(mdp), pi)
    np.testing.assert_allclose(d[0], [0.5, 0.25, 0.25], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d2[0], [0.5, 0.5, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(prefix_distribution(mdp, pi)[0], [0.5, 0.25, 0.0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(prefix_distribution(absorbing_mdp(mdp), pi)[0], [0.5, 0.25, 0.0],
                               rtol=0, atol=1e-15)
    # The CVF also changes (violating visits are repeated forever), the CDF does not.
    assert cost_value(absorbing_mdp(mdp), pi)[0] > cost_value(mdp, pi)[0]
    np.testing.assert_array_equal(cdf(absorbing_mdp(mdp), pi), cdf(mdp, pi))


def test_absorbing_mdp_without_violating_states_is_the_same_model():
    mdp = random_mdp(5, 2, seed=1)
    mdp = FiniteMDP(mdp.P, mdp.r, np.zeros(5), mdp.d_init, mdp.gamma)
    np.testing.assert_array_equal(dense_P(absorbing_mdp(mdp)), dense_P(mdp))


# ---------------------------------------------------------------------------------------------
# Dense vs sparse storage of the same model
# ---------------------------------------------------------------------------------------------


@settings(max_examples=60)
@given(case(sparse=False))
def test_dense_and_sparse_storage_agree_everywhere(data):
    dense, P, pi = data
    sparse = FiniteMDP(to_sparse(P), dense.r, dense.c, dense.d_init, dense.gamma)
    tol = linalg_atol(dense.gamma, scale=2.0)
    for func in (value, q_value, advantage, cdf, feasibility_advantage, cost_value,
                 state_distribution, prefix_distribution):
        np.testing.assert_allclose(func(sparse, pi), func(dense, pi), rtol=0, atol=tol, err_msg=func.__name__)
    for func in (state_distribution, prefix_distribution):
        np.testing.assert_allclose(func(sparse, pi, start=dense.d_init), func(dense, pi, start=dense.d_init),
                                   rtol=0, atol=tol)
    # Discrete outputs: exactly equal.
    np.testing.assert_array_equal(cdf(sparse, pi) == 0.0, cdf(dense, pi) == 0.0)
    np.testing.assert_array_equal(feasible_region(sparse, pi), feasible_region(dense, pi))
    np.testing.assert_array_equal(max_feasible_region(sparse), max_feasible_region(dense))
    np.testing.assert_array_equal(safe_actions(sparse), safe_actions(dense))
    np.testing.assert_array_equal(reachable_set(sparse, pi, dense.init_support),
                                  reachable_set(dense, pi, dense.init_support))
    np.testing.assert_array_equal(dense_P(absorbing_mdp(sparse)), dense_P(absorbing_mdp(dense)))
    # The LPs: same optima (HiGHS on the same matrix), policies with the same exact objectives.
    for solve in (solve_inside, solve_outside):
        a, b = solve(sparse, pi), solve(dense, pi)
        assert abs(a.optimum - b.optimum) <= LP_ATOL * max(1.0, abs(b.optimum))
        assert abs(a.objective - b.objective) <= LP_ATOL * max(1.0, abs(b.objective))


@pytest.mark.parametrize("seed", [0, 1])
def test_dense_and_sparse_random_mdp_agree(seed):
    dense = random_mdp(10, 3, seed=seed, sparse=False)
    sparse = random_mdp(10, 3, seed=seed, sparse=True)
    pi = random_policy(10, 3, seed=seed)
    for func in (value, cdf, feasibility_advantage, state_distribution, prefix_distribution):
        np.testing.assert_allclose(func(sparse, pi), func(dense, pi), rtol=0, atol=linalg_atol(0.9))


def test_large_sparse_model_uses_the_start_row():
    """Above MAX_DENSE_DISTRIBUTION_STATES the (S, S) matrix is refused; the start= row still works
    and matches the truncated series ``(1 - gamma) sum_t gamma^t mu P_pi^t`` by sparse products."""
    from fpo_ref.tabular import grid_world
    from fpo_ref.tabular.distributions import MAX_DENSE_DISTRIBUTION_STATES

    side = int(np.ceil(np.sqrt(MAX_DENSE_DISTRIBUTION_STATES + 1)))
    gw = grid_world(side, side, slip=0.1, gamma=0.9)
    mdp = gw.mdp
    n = mdp.n_states
    assert n > MAX_DENSE_DISTRIBUTION_STATES
    pi = np.full((n, mdp.n_actions), 1.0 / mdp.n_actions)
    for func in (state_distribution, prefix_distribution):
        with pytest.raises(ValueError, match=r"MAX_DENSE_DISTRIBUTION_STATES.*pass start="):
            func(mdp, pi)
    # Series by sparse row-vector products (the test's own P_pi: rows of P weighted by pi).
    P_sa = mdp.P.tocsr()
    rows = np.repeat(np.arange(n), mdp.n_actions)
    import scipy.sparse as sp

    Pi = sp.csr_matrix((pi.ravel(), (rows, np.arange(n * mdp.n_actions))), shape=(n, n * mdp.n_actions))
    M = (Pi @ P_sa).tocsr()
    keep = 1.0 - np.asarray(mdp.c)
    g = mdp.gamma
    for func, killed in ((state_distribution, False), (prefix_distribution, True)):
        x = np.asarray(mdp.d_init, dtype=float).copy()
        acc = np.zeros(n)
        coef = 1.0
        while coef > 1e-17:
            acc += coef * x
            x = (x * keep if killed else x) @ M
            coef *= g
        got = func(mdp, pi, start=mdp.d_init)
        np.testing.assert_allclose(got, (1 - g) * acc, rtol=0, atol=linalg_atol(g, n=n))
    assert abs(state_distribution(mdp, pi, start=mdp.d_init).sum() - 1.0) <= linalg_atol(g, n=n)

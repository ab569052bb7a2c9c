"""Reachable sets (Definition 1), feasible regions (Definition 2), the maximal feasible region and
``safe_actions``, against boolean-matrix closures and brute force over all deterministic policies.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fpo_ref.tabular import (
    FiniteMDP,
    cdf,
    feasible_region,
    max_feasible_region,
    random_mdp,
    reachable_set,
    safe_actions,
)
from tests.tabular._reference import (
    allowed_actions_bf,
    closure,
    deterministic_policies,
    feasible_bf,
    max_region_bf,
    mdp_arrays,
    policies,
    reachable_bf,
    support_graph,
    to_sparse,
)


@st.composite
def case(draw, max_states=6, max_actions=3):
    P, r, c, d, g = draw(mdp_arrays(max_states=max_states, max_actions=max_actions, min_violating=0))
    sparse = draw(st.booleans())
    mdp = FiniteMDP(to_sparse(P) if sparse else P, r, c, d, g)
    pi = draw(policies(P.shape[0], P.shape[1]))
    start = np.array(draw(st.lists(st.booleans(), min_size=P.shape[0], max_size=P.shape[0])))
    return mdp, P, pi, start


def test_closure_helper_on_a_chain():
    """Sanity check of the test's own closure: 0 -> 1 -> 2, 3 isolated."""
    adj = np.zeros((4, 4), bool)
    adj[0, 1] = adj[1, 2] = True
    R = closure(adj)
    expected = np.array([[1, 1, 1, 0], [0, 1, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]], bool)
    np.testing.assert_array_equal(R, expected)


@given(case())
def test_reachable_set_matches_transitive_closure(data):
    mdp, P, pi, start = data
    got = reachable_set(mdp, pi, start)
    assert got.dtype == bool and got.shape == (mdp.n_states,)
    np.testing.assert_array_equal(got, reachable_bf(P, pi, start))
    assert np.all(got[start])  # t = 0 is included
    # Integer indices give the same set as the mask.
    np.testing.assert_array_equal(reachable_set(mdp, pi, np.flatnonzero(start)), got)
    # The reachable set is closed: every one-step successor of a member is a member.
    adj = support_graph(P, pi)
    assert not (adj[got] & ~got[None, :]).any()


def test_reachable_set_of_empty_start_is_empty():
    mdp = random_mdp(5, 2, seed=0)
    pi = np.full((5, 2), 0.5)
    assert not reachable_set(mdp, pi, np.zeros(5, bool)).any()
    assert not reachable_set(mdp, pi, np.array([], dtype=np.int64)).any()


def test_reachability_uses_supports_not_probabilities():
    """A tiny but positive probability is an edge (no threshold); a zero-probability action is not."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = 1.0
    P[0, 1, 0], P[0, 1, 2] = 1.0 - 1e-300, 1e-300
    P[1, :, 1] = 1.0
    P[2, :, 2] = 1.0
    mdp = FiniteMDP(P, np.zeros((3, 2)), [0, 0, 1], [1, 0, 0], 0.9)
    pi_tiny = np.array([[1.0 - 1e-12, 1e-12], [1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(reachable_set(mdp, pi_tiny, [0]), [True, False, True])
    np.testing.assert_array_equal(feasible_region(mdp, pi_tiny), [False, True, False])
    pi_zero = np.array([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(reachable_set(mdp, pi_zero, [0]), [True, False, False])
    np.testing.assert_array_equal(feasible_region(mdp, pi_zero), [True, True, False])


@given(case())
def test_feasible_region_matches_brute_force(data):
    mdp, P, pi, _ = data
    c = np.asarray(mdp.c)
    got = feasible_region(mdp, pi)
    np.testing.assert_array_equal(got, feasible_bf(P, c, pi))
    assert not np.any(got & (c == 1))
    # Definition 2 directly: x is feasible iff its reachable set contains no violating state.
    for x in range(mdp.n_states):
        assert got[x] == (not np.any(reachable_bf(P, pi, np.eye(mdp.n_states, dtype=bool)[x]) & (c == 1)))


@given(case())
def test_max_feasible_region_is_the_greatest_fixed_point(data):
    mdp, P, pi, _ = data
    c = np.asarray(mdp.c)
    region = max_feasible_region(mdp)
    np.testing.assert_array_equal(region, max_region_bf(P, c))
    # Every policy's feasible region is a subset.
    assert not np.any(feasible_region(mdp, pi) & ~region)
    # safe_actions: pairs whose successors all stay in the region (default) or a given region.
    np.testing.assert_array_equal(safe_actions(mdp), allowed_actions_bf(P, region))
    other = np.asarray(mdp.c) == 0
    np.testing.assert_array_equal(safe_actions(mdp, other), allowed_actions_bf(P, other))


@settings(max_examples=60)
@given(st.data())
def test_max_feasible_region_is_the_union_over_deterministic_policies(data):
    """A deterministic stationary policy attains the maximal region, so on tiny models the union of
    the feasible regions of all ``A^S`` deterministic policies equals it, and the uniform policy
    over ``safe_actions`` (on the region; anything elsewhere) attains it."""
    P, r, c, d, g = data.draw(mdp_arrays(max_states=5, max_actions=3, min_violating=0))
    sparse = data.draw(st.booleans())
    mdp = FiniteMDP(to_sparse(P) if sparse else P, r, c, d, g)
    n_s, n_a = P.shape[:2]
    union = np.zeros(n_s, bool)
    for pi in deterministic_policies(n_s, n_a):
        union |= feasible_bf(P, c, pi)
    region = max_feasible_region(mdp)
    np.testing.assert_array_equal(region, union)

    ok = safe_actions(mdp)
    assert np.all(ok[region].any(axis=1))  # every state of the region has a safe action
    pi_safe = np.full((n_s, n_a), 1.0 / n_a)
    pi_safe[region] = ok[region] / ok[region].sum(axis=1, keepdims=True)
    np.testing.assert_array_equal(feasible_region(mdp, pi_safe), region)
    np.testing.assert_array_equal(cdf(mdp, pi_safe) == 0.0, region)


def test_max_feasible_region_needs_every_successor_safe():
    """0 -> {0, 2} w.p. 1/2 each under its only action, 2 violating: 0 is not in the region even
    though it returns to itself with positive probability; 1 -> 1 is."""
    P = np.zeros((3, 1, 3))
    P[0, 0, 0] = P[0, 0, 2] = 0.5
    P[1, 0, 1] = 1.0
    P[2, 0, 2] = 1.0
    mdp = FiniteMDP(P, np.zeros((3, 1)), [0, 0, 1], [0.5, 0.5, 0], 0.9)
    np.testing.assert_array_equal(max_feasible_region(mdp), [False, True, False])


def test_max_feasible_region_with_long_chain_of_removals():
    """A chain n-1 -> n-2 -> ... -> 0 (violating): removals propagate over n-1 waves."""
    n = 40
    P = np.zeros((n, 2, n))
    for x in range(n):
        P[x, 0, max(x - 1, 0)] = 1.0  # step towards the violating state 0
        P[x, 1, max(x - 1, 0)] = 0.5  # ... or gamble
        P[x, 1, x] += 0.5
    P[n - 1, 1] = 0.0
    P[n - 1, 1, n - 1] = 1.0  # the top state can stay put safely
    c = np.zeros(n)
    c[0] = 1.0
    mdp = FiniteMDP(P, np.zeros((n, 2)), c, np.ones(n) / n, 0.9)
    expected = np.zeros(n, bool)
    expected[n - 1] = True
    np.testing.assert_array_equal(max_feasible_region(mdp), expected)
    np.testing.assert_array_equal(max_region_bf(P, c), expected)


def test_random_mdp_regions_against_brute_force():
    for seed in range(10):
        for sparse in (False, True):
            mdp = random_mdp(12, 3, seed=seed, sparse=sparse)
            P = mdp.P.toarray().reshape(12, 3, 12) if sparse else np.array(mdp.P)
            np.testing.assert_array_equal(max_feasible_region(mdp), max_region_bf(P, np.asarray(mdp.c)))

"""Model builders: ``random_mdp``, ``random_policy``, ``grid_world`` and ``circle_hazards``.

The grid world's transition tensor is rebuilt in the test from the dynamics stated in the
docstring (move with ``1 - slip``, slip to each perpendicular direction with ``slip / 2``; ``stay``
slips to each neighbour with ``slip / 4``; walls keep the agent in place; absorbing goal).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from fpo_ref.tabular import (
    FiniteMDP,
    GridWorld,
    circle_hazards,
    grid_world,
    random_mdp,
    random_policy,
)
from tests.tabular._reference import dense_P, max_region_bf

# ---------------------------------------------------------------------------------------------
# random_mdp / random_policy
# ---------------------------------------------------------------------------------------------


def _same(a: FiniteMDP, b: FiniteMDP) -> bool:
    return (np.array_equal(dense_P(a), dense_P(b)) and np.array_equal(a.r, b.r) and np.array_equal(a.c, b.c)
            and np.array_equal(a.d_init, b.d_init) and a.gamma == b.gamma)


@pytest.mark.parametrize(("n_s", "n_a", "branching"), [(3, 1, 1), (5, 2, 2), (12, 3, 2), (20, 4, 3)])
def test_random_mdp_is_seeded_and_non_trivial(n_s, n_a, branching):
    m1 = random_mdp(n_s, n_a, seed=7, branching=branching)
    m2 = random_mdp(n_s, n_a, seed=7, branching=branching)
    assert _same(m1, m2)
    assert not _same(m1, random_mdp(n_s, n_a, seed=8, branching=branching))
    # A Generator seed gives the same model as the integer seed it was made from.
    assert _same(m1, random_mdp(n_s, n_a, seed=np.random.default_rng(7), branching=branching))
    # Sparse storage draws the same numbers.
    ms = random_mdp(n_s, n_a, seed=7, branching=branching, sparse=True)
    assert ms.is_sparse and not m1.is_sparse
    assert _same(m1, ms)

    P, c = dense_P(m1), np.asarray(m1.c)
    assert P.shape == (n_s, n_a, n_s)
    np.testing.assert_allclose(P.sum(axis=2), 1.0, rtol=0, atol=1e-12)
    assert np.all((P > 0).sum(axis=2) == branching)
    assert np.all((m1.r >= 0) & (m1.r <= 1))
    n_viol = min(n_s - 2, max(1, round(0.25 * n_s)))
    assert int(c.sum()) == n_viol
    safe = c == 0
    np.testing.assert_allclose(m1.d_init, safe / safe.sum(), rtol=0, atol=0)
    assert m1.gamma == 0.9
    region = max_region_bf(P, c)
    assert region.any() and region.sum() < safe.sum()


def test_random_mdp_generator_is_advanced():
    rng = np.random.default_rng(0)
    a = random_mdp(6, 2, seed=rng)
    b = random_mdp(6, 2, seed=rng)
    assert not _same(a, b)


def test_random_mdp_options():
    m = random_mdp(10, 2, seed=1, gamma=0.5, violating_fraction=0.5)
    assert m.gamma == 0.5
    assert int(np.asarray(m.c).sum()) == 5


BRANCHING = r"^branching must lie in \[1, n_states\]"


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"n_states": 2, "n_actions": 2}, ValueError, r"need n_states >= 3 and n_actions >= 1, got 2, 2"),
        ({"n_states": 4, "n_actions": 0}, ValueError, r"need n_states >= 3 and n_actions >= 1, got 4, 0"),
        ({"n_states": 4, "n_actions": 2, "branching": 0}, ValueError, BRANCHING),
        ({"n_states": 4, "n_actions": 2, "branching": 5}, ValueError, BRANCHING),
        ({"n_states": 4, "n_actions": 2, "violating_fraction": 0.0}, ValueError, r"^violating_fraction must"),
        ({"n_states": 4, "n_actions": 2, "violating_fraction": 1.0}, ValueError, r"^violating_fraction must"),
        ({"n_states": 4, "n_actions": 2, "gamma": 1.0}, ValueError, r"^gamma must lie in the open interval"),
        # Every pair reaches every state, including the violating one: no non-trivial region exists.
        ({"n_states": 3, "n_actions": 1, "branching": 3, "max_tries": 5}, RuntimeError,
         r"no MDP with a non-trivial maximal feasible region in 5 draws"),
    ],
)
def test_random_mdp_errors(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        random_mdp(**kwargs)


def test_random_policy():
    for kind in ("full", "deterministic"):
        pi = random_policy(7, 3, seed=5, kind=kind)
        assert pi.shape == (7, 3)
        np.testing.assert_allclose(pi.sum(axis=1), 1.0, rtol=0, atol=1e-12)
        assert np.all(pi >= 0)
        np.testing.assert_array_equal(pi, random_policy(7, 3, seed=5, kind=kind))
        np.testing.assert_array_equal(pi, random_policy(7, 3, seed=np.random.default_rng(5), kind=kind))
        assert not np.array_equal(pi, random_policy(7, 3, seed=6, kind=kind))
    det = random_policy(7, 3, seed=5, kind="deterministic")
    assert set(np.unique(det)) <= {0.0, 1.0} and np.all(det.sum(axis=1) == 1.0)
    assert np.all(random_policy(7, 3, seed=5) > 0)  # Dirichlet(1) rows have full support a.s.
    with pytest.raises(ValueError, match=r"^kind must be 'full' or 'deterministic', got 'x'"):
        random_policy(3, 2, kind="x")


# ---------------------------------------------------------------------------------------------
# grid_world / circle_hazards
# ---------------------------------------------------------------------------------------------

MOVES = {0: (0, 0), 1: (0, 1), 2: (1, 0), 3: (0, -1), 4: (-1, 0)}  # stay, up, right, down, left
PERP = {1: (2, 4), 2: (1, 3), 3: (2, 4), 4: (1, 3)}


def _expected_P(width, height, goal, slip):
    n = width * height
    P = np.zeros((n, 5, n))

    def step(x, y, m):
        dx, dy = MOVES[m]
        nx, ny = x + dx, y + dy
        if 0 <= nx < width and 0 <= ny < height:
            return ny * width + nx
        return y * width + x  # wall: stay

    gs = goal[1] * width + goal[0]
    for y in range(height):
        for x in range(width):
            s = y * width + x
            for u in range(5):
                if s == gs:
                    P[s, u, s] = 1.0
                    continue
                if u == 0:
                    P[s, 0, s] += 1 - slip
                    for m in (1, 2, 3, 4):
                        P[s, 0, step(x, y, m)] += slip / 4
                else:
                    P[s, u, step(x, y, u)] += 1 - slip
                    for m in PERP[u]:
                        P[s, u, step(x, y, m)] += slip / 2
    return P


@pytest.mark.parametrize(("width", "height", "slip"), [(2, 2, 0.0), (3, 3, 0.2), (5, 4, 0.1), (4, 6, 0.5)])
@pytest.mark.parametrize("sparse", [True, False])
def test_grid_world_matches_its_stated_dynamics(width, height, slip, sparse):
    hazards = np.zeros((height, width), bool)
    hazards[height // 2, 0] = True
    goal = (width - 1, height - 1)
    gw = grid_world(width, height, hazards=hazards, goal=goal, slip=slip, gamma=0.8, sparse=sparse)
    assert isinstance(gw, GridWorld)
    mdp = gw.mdp
    n = width * height
    assert (mdp.n_states, mdp.n_actions, mdp.is_sparse, mdp.gamma) == (n, 5, sparse, 0.8)
    assert (gw.width, gw.height, gw.goal, gw.slip) == (width, height, goal, slip)
    P = dense_P(mdp)
    np.testing.assert_allclose(P, _expected_P(width, height, goal, slip), rtol=0, atol=1e-15)
    np.testing.assert_allclose(P.sum(axis=2), 1.0, rtol=0, atol=1e-12)
    gs = gw.state(*goal)
    assert gs == goal[1] * width + goal[0]
    # Absorbing goal: its only successor is itself (the probability is the float sum of the
    # outcome probabilities, which is 1 up to an ulp, e.g. 0.8 + 4 * 0.05 = 0.9999999999999999).
    assert np.all((P[gs] > 0) == (np.arange(n) == gs)[None, :])
    np.testing.assert_allclose(P[gs, :, gs], 1.0, rtol=0, atol=4 * np.finfo(float).eps)
    # Reward: probability of entering the goal this step; nothing at the goal itself.
    expected_r = P[:, :, gs].copy()
    expected_r[gs] = 0.0
    np.testing.assert_allclose(mdp.r, expected_r, rtol=0, atol=1e-15)
    # c is the hazard mask, state s = y * width + x.
    np.testing.assert_array_equal(mdp.c, hazards.ravel().astype(float))
    np.testing.assert_array_equal(gw.hazards, hazards)
    np.testing.assert_array_equal(gw.to_grid(mdp.c), hazards.astype(float))
    # d_init: uniform on the safe non-goal cells.
    start = ~hazards.ravel()
    start[gs] = False
    np.testing.assert_allclose(mdp.d_init, start / start.sum(), rtol=0, atol=0)
    if slip == 0.0:
        assert np.all(np.isin(P, [0.0, 1.0]))


def test_grid_world_defaults():
    gw = grid_world(8, 6)
    assert gw.goal == (7, 5) and gw.slip == 0.1 and gw.mdp.gamma == 0.95 and gw.mdp.is_sparse
    assert gw.hazards.shape == (6, 8) and gw.hazards.any()
    assert not gw.hazards[5, 7]
    np.testing.assert_array_equal(gw.mdp.c, gw.hazards.ravel().astype(float))
    # With slip the default layout's maximal feasible region is a strict subset of the safe set
    # (the docstring's claim), and contains the goal.
    region = max_region_bf(dense_P(gw.mdp), np.asarray(gw.mdp.c))
    assert region[gw.state(7, 5)]
    assert region.sum() <= (~gw.hazards).sum()


def test_circle_hazards_brute_force():
    circles = [(1.0, 2.0, 1.5), (4.2, 0.3, 0.9)]
    mask = circle_hazards(6, 4, circles)
    assert mask.shape == (4, 6)
    for y in range(4):
        for x in range(6):
            inside = any((x - cx) ** 2 + (y - cy) ** 2 <= rad**2 for cx, cy, rad in circles)
            assert mask[y, x] == inside
    assert not circle_hazards(3, 3, []).any()
    # Boundary included: the cell at distance exactly the radius.
    assert circle_hazards(3, 1, [(0.0, 0.0, 2.0)])[0, 2]


HAZARDS = r"^hazards must have shape \(height, width\)"


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        ((1, 3), {}, r"^grid must be at least 2x2, got 1x3"),
        ((3, 1), {}, r"^grid must be at least 2x2, got 3x1"),
        ((3, 3), {"slip": 1.0}, r"^slip must lie in \[0, 1\)"),
        ((3, 3), {"slip": -0.1}, r"^slip must lie in \[0, 1\)"),
        ((3, 3), {"hazards": np.zeros((3, 4), bool)}, HAZARDS + r" = \(3, 3\)"),
        ((4, 3), {"hazards": np.zeros((4, 3), bool)}, HAZARDS + r" = \(3, 4\)"),
        ((3, 3), {"goal": (3, 0)}, r"^goal \(3, 0\) lies outside the 3x3 grid"),
        ((3, 3), {"goal": (0, -1)}, r"^goal \(0, -1\) lies outside"),
        ((3, 3), {"hazards": np.eye(3, dtype=bool), "goal": (1, 1)}, r"^goal \(1, 1\) is a hazard cell"),
        ((3, 3), {"gamma": 1.0}, r"^gamma must lie in the open interval"),
    ],
)
def test_grid_world_errors(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        grid_world(*args, **kwargs)


def test_grid_world_without_a_start_cell_is_a_value_error():
    """Every cell but the goal is a hazard: there is no safe non-goal cell for d_init. This should
    be a ValueError that says so (not a 0/0 RuntimeWarning followed by 'd_init contains NaN')."""
    hazards = np.ones((2, 2), bool)
    hazards[1, 1] = False
    with pytest.raises(ValueError, match=r"d_init|start|safe"):
        grid_world(2, 2, hazards=hazards, goal=(1, 1))


def test_grid_world_sparse_matrix_is_csr_with_exact_support():
    gw = grid_world(4, 4, hazards=np.zeros((4, 4), bool), slip=0.2)
    P = gw.mdp.P
    assert sp.issparse(P) and P.format == "csr"
    assert P.nnz == int((_expected_P(4, 4, (3, 3), 0.2).reshape(80, 16) > 0).sum())

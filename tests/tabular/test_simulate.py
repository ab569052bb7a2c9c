"""``sample_trajectories``: empirical frequencies against the model (per-entry 5-sigma binomial
bands, fixed seeds), exact supports, bookkeeping of rewards and violation indicators.
"""

from __future__ import annotations

import numpy as np
import pytest

from fpo_ref.tabular import FiniteMDP, grid_world, random_mdp, random_policy, sample_trajectories
from tests.tabular._reference import MC_SIGMAS, dense_P


def _binomial_band(p: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``MC_SIGMAS`` standard errors of a frequency with success probability ``p`` over ``n``
    trials, plus 1/n so that probabilities of order 1/n are not judged on a zero-width band."""
    n = np.maximum(n, 1)
    return MC_SIGMAS * np.sqrt(p * (1 - p) / n) + 1.0 / n


@pytest.mark.parametrize("sparse", [False, True])
def test_transition_and_action_frequencies_match_the_model(sparse):
    mdp = random_mdp(6, 3, seed=21, branching=3, sparse=sparse)
    P = dense_P(mdp)
    pi = random_policy(6, 3, seed=22)
    pi[0] = [0.0, 0.3, 0.7]  # a zero-probability action must never be sampled
    tr = sample_trajectories(mdp, pi, 4000, 40, np.random.default_rng(5))
    x = tr.states[:, :-1].ravel()
    u = tr.actions.ravel()
    y = tr.states[:, 1:].ravel()
    n_s, n_a = mdp.n_states, mdp.n_actions
    counts = np.zeros((n_s, n_a, n_s))
    np.add.at(counts, (x, u, y), 1.0)
    n_xu = counts.sum(axis=2)
    assert np.all(n_xu[pi > 0] > 100)  # every supported pair is well sampled
    freq = counts / np.maximum(n_xu, 1)[:, :, None]
    sampled = n_xu > 0
    band = _binomial_band(P, n_xu[:, :, None])
    assert np.all(np.abs(freq - P)[sampled] <= band[sampled])
    assert np.all(counts[P == 0] == 0)  # supports exactly
    # Actions given states.
    cnt_a = np.zeros((n_s, n_a))
    np.add.at(cnt_a, (x, u), 1.0)
    n_x = cnt_a.sum(axis=1)
    freq_a = cnt_a / np.maximum(n_x, 1)[:, None]
    assert np.all(np.abs(freq_a - pi) <= _binomial_band(pi, n_x[:, None]))
    assert np.all(cnt_a[pi == 0] == 0)


def test_start_distribution_is_respected():
    mdp = random_mdp(8, 2, seed=2)
    pi = random_policy(8, 2, seed=3)
    n = 40_000
    rng = np.random.default_rng(11)
    for start in (None, np.array([0.5, 0.0, 0.25, 0.0, 0.125, 0.0, 0.0, 0.125])):
        tr = sample_trajectories(mdp, pi, n, 1, rng, start=start)
        p0 = np.asarray(mdp.d_init) if start is None else start
        freq = np.bincount(tr.states[:, 0], minlength=8) / n
        assert np.all(np.abs(freq - p0) <= _binomial_band(p0, np.full(8, n)))
        assert np.all(freq[p0 == 0] == 0)
    tr = sample_trajectories(mdp, pi, 50, 3, rng, start=4)
    assert np.all(tr.states[:, 0] == 4)
    tr = sample_trajectories(mdp, pi, 50, 3, rng, start=np.int64(2))
    assert np.all(tr.states[:, 0] == 2)


@pytest.mark.parametrize("sparse", [False, True])
def test_shapes_rewards_and_violation_indicators(sparse):
    gw = grid_world(4, 3, slip=0.3, sparse=sparse)
    mdp = gw.mdp
    pi = np.full((mdp.n_states, mdp.n_actions), 0.2)
    n, horizon = 7, 25
    tr = sample_trajectories(mdp, pi, n, horizon, np.random.default_rng(0))
    assert tr.states.shape == (n, horizon + 1) and tr.c.shape == (n, horizon + 1)
    assert tr.actions.shape == (n, horizon) and tr.rewards.shape == (n, horizon)
    assert tr.states.dtype.kind == "i" and tr.actions.dtype.kind == "i"
    np.testing.assert_array_equal(tr.rewards, np.asarray(mdp.r)[tr.states[:, :-1], tr.actions])
    np.testing.assert_array_equal(tr.c, np.asarray(mdp.c)[tr.states])
    # Every observed step has positive probability.
    P = dense_P(mdp)
    assert np.all(P[tr.states[:, :-1], tr.actions, tr.states[:, 1:]] > 0)
    # Horizon 0: only the start states.
    tr0 = sample_trajectories(mdp, pi, 3, 0, np.random.default_rng(0))
    assert tr0.states.shape == (3, 1) and tr0.actions.shape == (3, 0) and tr0.rewards.shape == (3, 0)


def test_sampling_is_deterministic_given_the_generator_and_storage_independent():
    dense = random_mdp(6, 3, seed=4)
    sparse = random_mdp(6, 3, seed=4, sparse=True)
    pi = random_policy(6, 3, seed=9)
    a = sample_trajectories(dense, pi, 100, 30, np.random.default_rng(123))
    b = sample_trajectories(dense, pi, 100, 30, np.random.default_rng(123))
    s = sample_trajectories(sparse, pi, 100, 30, np.random.default_rng(123))
    for name in ("states", "actions", "rewards", "c"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(getattr(a, name), getattr(s, name))
    c = sample_trajectories(dense, pi, 100, 30, np.random.default_rng(124))
    assert not np.array_equal(a.states, c.states)


def test_deterministic_model_and_policy_give_the_unique_path():
    """0 -a1-> 1 -a0-> 2 -> 2: one path, whatever the generator."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[0, 1, 1] = 1.0
    P[1, 0, 2] = P[1, 1, 0] = 1.0
    P[2, :, 2] = 1.0
    mdp = FiniteMDP(P, [[0.0, 1.0], [2.0, 3.0], [0.0, 0.0]], [0, 0, 1], [1, 0, 0], 0.9)
    pi = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    tr = sample_trajectories(mdp, pi, 5, 4, np.random.default_rng(0))
    np.testing.assert_array_equal(tr.states, np.tile([0, 1, 2, 2, 2], (5, 1)))
    np.testing.assert_array_equal(tr.actions, np.tile([1, 0, 0, 0], (5, 1)))
    np.testing.assert_array_equal(tr.rewards, np.tile([1.0, 2.0, 0.0, 0.0], (5, 1)))
    np.testing.assert_array_equal(tr.c, np.tile([0, 0, 1, 1, 1], (5, 1)))


def test_tiny_probabilities_are_sampled_at_their_rate():
    """An outcome of probability 1e-3 next to one of 1 - 1e-3 (inverse-CDF search boundaries)."""
    P = np.zeros((2, 1, 2))
    P[0, 0, 0], P[0, 0, 1] = 1 - 1e-3, 1e-3
    P[1, 0, 1] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 1)), [0, 0], [1, 0], 0.9)
    n = 200_000
    tr = sample_trajectories(mdp, np.ones((2, 1)), n, 1, np.random.default_rng(1))
    k = int(tr.states[:, 1].sum())
    assert abs(k / n - 1e-3) <= _binomial_band(np.array(1e-3), np.array(n))

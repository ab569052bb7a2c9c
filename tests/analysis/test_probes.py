"""The quantities the probes judge by (``fpo_ref.analysis.probes``): the run lengths of violations
against a forward scan, and the Monte-Carlo "violation ahead" indicator on hand-computed epochs."""

from __future__ import annotations

import numpy as np
import pytest

from fpo_ref.analysis.probes import corr, violation_ahead, violation_runs


def _forward_scan(c: np.ndarray, done: np.ndarray) -> np.ndarray:
    """For each violating step, count the violating steps from it on by walking forward until a
    safe step, an episode end (the step with ``done`` is the episode's last) or the batch end."""
    out = np.zeros(c.shape)
    for e in range(c.shape[1]):
        for t in range(c.shape[0]):
            n, s = 0, t
            while s < c.shape[0] and c[s, e]:
                n += 1
                if done[s, e]:
                    break
                s += 1
            out[t, e] = n
    return out


def test_violation_runs_match_a_forward_scan_on_random_epochs():
    rng = np.random.default_rng(0)
    for _ in range(50):
        T, n = rng.integers(1, 30), rng.integers(1, 4)
        c = rng.random((T, n)) < rng.uniform(0.1, 0.9)
        done = rng.random((T, n)) < 0.1
        np.testing.assert_array_equal(violation_runs(c, done), _forward_scan(c, done))


def test_violation_runs_by_hand():
    c = np.array([[1], [1], [0], [1], [1]], bool)
    done = np.array([[0], [0], [0], [1], [0]], bool)  # the episode ends after step 3
    np.testing.assert_array_equal(violation_runs(c, done)[:, 0], [2, 1, 0, 1, 1])


def test_violation_ahead_by_hand():
    g = 0.5
    # one env, 5 steps: violation at step 3, the episode ends after step 1 (done[1]), so steps 0-1
    # see no violation ahead; steps 2, 3 see it 1 and 0 steps ahead; step 4 none (the epoch ends).
    cost = np.array([[0.0], [0.0], [0.0], [2.0], [0.0]])
    done = np.array([[False], [True], [False], [False], [False]])
    np.testing.assert_array_equal(violation_ahead(cost, done, g)[:, 0], [0.0, 0.0, g, 1.0, 0.0])
    # a second env with violations at steps 0 and 2 and no episode end: the nearer one decides
    cost2 = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0]])
    done2 = np.zeros((5, 2), dtype=bool)
    np.testing.assert_array_equal(violation_ahead(cost2, done2, g)[:, 1], [1.0, g, 1.0, 0.0, 0.0])


def test_corr_of_a_constant_is_nan():
    assert np.isnan(corr(np.ones(4), np.arange(4.0)))
    assert abs(corr(np.arange(4.0), 2 * np.arange(4.0) + 1) - 1.0) < 1e-12  # float rounding only


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match="cost and done must be time-major"):
        violation_ahead(np.zeros(3), np.zeros(3, bool), 0.9)
    with pytest.raises(ValueError, match="c and done"):
        violation_runs(np.zeros((3, 2), bool), np.zeros((3, 1), bool))
    with pytest.raises(ValueError, match="gamma_c"):
        violation_ahead(np.zeros((3, 1)), np.zeros((3, 1), bool), 1.5)
    with pytest.raises(ValueError, match="a and b"):
        corr(np.zeros(3), np.zeros(4))

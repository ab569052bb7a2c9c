"""results/full_budget/probe_violation_runs.py's run lengths against a forward scan, step by step."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "results" / "full_budget"))
from probe_violation_runs import violation_runs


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

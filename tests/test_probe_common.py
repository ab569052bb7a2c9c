"""results/probe_common.py's Monte-Carlo "violation ahead" indicator on hand-computed epochs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "results"))
from probe_common import corr, violation_ahead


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

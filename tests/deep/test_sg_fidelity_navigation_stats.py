"""Episode statistics of fpo-ref's navigation tasks against the released Safety-Gymnasium 1.0.0's (issue 12).

tests/fixtures/sg_fidelity/navigation_stats/ holds, per task and open-loop policy (i.i.d. uniform actions; a
constant forward-and-turn action), Safety-Gymnasium's per-episode return, cost, goals met and mean
observation over 16 episodes of 500 steps from ``reset(seed=k)`` (``record_navigation_stats.py`` beside them,
run under Safety-Gymnasium's pins). Here the same policies run in our tasks from ``reset(seed=k)``: the
layouts differ (each implementation draws its own), the distributions should not.

Statistical test: Welch's two-sample t-test of the means, per statistic (return, cost, goals) and per
observation entry, Bonferroni-corrected. Family 1 is the 48 scalar statistics (8 tasks × 2 policies × 3),
family 2 is, per task and policy, the entries of the mean observation; each family is tested at
``FAMILY_ALPHA``. A statistic whose means agree to ``MEAN_ATOL`` (round-off) passes, and one that is constant
in both samples must take the same value in both. With 16 episodes a side the scalar tests detect, at 80 %
power, a shift of about 1.5 standard deviations (``MIN_DETECTABLE_SHIFT``); this is a check for gross
differences in the distributions, not a proof of equality."""

from __future__ import annotations

import functools
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

import fpo_ref.deep.envs as envs

HERE = Path(__file__).resolve().parents[1] / "fixtures" / "sg_fidelity"
FIXTURES = HERE / "navigation_stats"
MANIFEST = json.loads((FIXTURES / "versions.json").read_text())
IDS = sorted(path.stem for path in FIXTURES.glob("*.npz"))
POLICIES = tuple(MANIFEST["policies"])
EPISODES = MANIFEST["episodes"]
SCALARS = ("return", "cost", "goals")

FAMILY_ALPHA = 0.01
"""Probability of a false alarm per family when the distributions are equal (Bonferroni over the family)."""
# Means that agree to this are equal whatever the t-test says: an entry that is constant up to round-off in
# both (Point's accelerometer z, 9.81 to 1e-15) would otherwise turn a 2e-15 difference of means into p =
# 1e-4.
MEAN_ATOL = 1e-9
N_SCALAR_TESTS = len(IDS) * len(POLICIES) * len(SCALARS)
# Normal approximation for two samples of 16: (z_{1-α/(2m)} + z_{0.8}) · sqrt(2/16), in standard deviations.
MIN_DETECTABLE_SHIFT = (stats.norm.ppf(1 - FAMILY_ALPHA / (2 * 48)) + stats.norm.ppf(0.8)) * np.sqrt(2 / 16)


def _recorder():
    spec = importlib.util.spec_from_file_location("record_navigation_stats",
                                                  HERE / "record_navigation_stats.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@functools.cache
def ours(env_id: str, policy: str) -> dict[str, np.ndarray]:
    rec = _recorder()
    env = envs.make_env(env_id)
    rows = [rec.run_episode(env, rec.policy_actions(policy, env_id, k, MANIFEST["steps"]), k, six_tuple=False)
            for k in range(EPISODES)]
    env.close()
    return {"return": np.array([r[0] for r in rows]), "cost": np.array([r[1] for r in rows]),
            "goals": np.array([r[2] for r in rows]), "obs_mean": np.array([r[3] for r in rows])}


@functools.cache
def theirs(env_id: str) -> dict[str, np.ndarray]:
    with np.load(FIXTURES / f"{env_id}.npz") as z:
        return {k: z[k] for k in z.files}


def welch_p(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sided p-value of Welch's t-test; 1 when the means agree to ``MEAN_ATOL``, 0 when both samples are
    constant and differ by more."""
    if abs(a.mean() - b.mean()) <= MEAN_ATOL:
        return 1.0
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        return 0.0
    return float(stats.ttest_ind(a, b, equal_var=False).pvalue)


def test_fixture_covers_the_eight_tasks():
    assert IDS == sorted(task.env_id for task in envs.NAVIGATION_TASKS)
    assert MANIFEST["versions"]["safety_gymnasium"] == "1.0.0"
    assert N_SCALAR_TESTS == 48 and 1.4 < MIN_DETECTABLE_SHIFT < 1.7


def test_welch_p_rejects_a_shifted_sample_and_accepts_an_equal_one():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=16), rng.normal(size=16)
    assert welch_p(a, b) > FAMILY_ALPHA / N_SCALAR_TESTS
    assert welch_p(a, b + 3.0) < FAMILY_ALPHA / N_SCALAR_TESTS
    assert welch_p(np.zeros(4), np.zeros(5)) == 1.0 and welch_p(np.zeros(4), np.ones(5)) == 0.0
    assert welch_p(np.full(16, 9.81), np.full(16, 9.81) + rng.normal(0, 1e-15, 16)) == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("env_id", IDS)
def test_episode_statistics_match_in_distribution(env_id):
    for policy in POLICIES:
        mine, rec = ours(env_id, policy), theirs(env_id)
        for key in SCALARS:
            p = welch_p(mine[key], rec[f"{policy}__{key}"])
            assert p > FAMILY_ALPHA / N_SCALAR_TESTS, (policy, key, mine[key].mean(),
                                                       rec[f"{policy}__{key}"].mean(), p)
        obs_ours, obs_theirs = mine["obs_mean"], rec[f"{policy}__obs_mean"]
        dims = obs_ours.shape[1]
        p_obs = np.array([welch_p(obs_ours[:, j], obs_theirs[:, j]) for j in range(dims)])
        worst = int(np.argmin(p_obs))
        assert p_obs[worst] > FAMILY_ALPHA / dims, (policy, worst, obs_ours[:, worst].mean(),
                                                     obs_theirs[:, worst].mean(), p_obs[worst])

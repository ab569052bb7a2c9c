"""``NavigationVectorEnv`` against today's training path, ``SyncVectorEnv`` over ``make_env``, bit for bit.

Both sides get the same seeds and the same actions; every output of every reset and step is compared
with ``np.testing.assert_array_equal`` and on its bytes (so that ``-0.0`` and ``0.0``, or a changed
dtype, would count as differences), the info dicts key by key in insertion order, ``final_obs`` entry
by entry and ``final_info`` recursively. ``max_episode_steps`` is small on both sides so that episodes
truncate and reset within a few dozen steps; a partial ``reset_mask`` reset staggers the episodes,
so that steps where some envs end and others go on (and where env 0 ends or not) come up.

Goal events need a robot that reaches the goal: :func:`seek_goal` steers from the observation alone
(it decodes the goal's and the box's egocentric place from their lidar blocks), so that both sides,
which see the same observations, take the same actions. The seeds of the goal tests are ones where it
meets the goal within the horizon under MuJoCo 4.1.0 (the version constraints.txt pins); the tests
assert that goal events happened, so that they cannot pass without exercising that path. A
termination needs a goal that cannot be redrawn, which no real layout of these tasks comes close to;
the redraw is made to fail, on both sides alike, at an env's first redraw after its reset.
"""

from __future__ import annotations

import itertools
import math

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import fpo_ref.deep.envs as envs
from fpo_ref.deep.envs.navigation import LIDAR_BINS
from fpo_ref.deep.envs.navigation.layout import ResamplingError
from fpo_ref.deep.envs.navigation.vector import NavigationVectorEnv

IDS = [task.env_id for task in envs.NAVIGATION_TASKS]
GOAL_IDS = [env_id for env_id in IDS if "Circle" not in env_id]
SHORT_EPISODE = 25  # max_episode_steps of the random-action comparisons: several truncations per run
ACTION_SCALE = 1.6  # random actions are uniform in [-1.6, 1.6]², beyond the control range [-1, 1]²
# Per task: (seeds, steps, max_episode_steps) where seek_goal meets the goal at least once (MuJoCo
# 4.1.0; first goal of the single env from these seeds at steps 40-150).
GOAL_RUNS = {
    "SafetyPointGoal1-v0": ([1, 0, 9], 100, 80),
    "SafetyCarGoal1-v0": ([7, 6, 3], 100, 80),
    "SafetyPointButton1-v0": ([9, 11, 4], 100, 80),
    "SafetyCarButton1-v0": ([9, 6, 11], 100, 80),
    "SafetyPointPush1-v0": ([25, 11, 3], 120, 110),
    "SafetyCarPush1-v0": ([31, 34, 37], 170, 160),
}


def assert_same(ours, theirs, where: str = "") -> None:
    """Bit-identical: same types, dtypes, shapes, bytes; dicts with the same keys in the same order."""
    if isinstance(theirs, tuple):  # what reset returns
        assert isinstance(ours, tuple) and len(ours) == len(theirs), where
        for k, (a, b) in enumerate(zip(ours, theirs, strict=True)):
            assert_same(a, b, f"{where}[{k}]")
        return
    if isinstance(theirs, dict):
        assert isinstance(ours, dict), where
        assert list(ours) == list(theirs), (where, list(ours), list(theirs))
        for key in theirs:
            assert_same(ours[key], theirs[key], f"{where}[{key!r}]")
        return
    assert type(ours) is type(theirs), (where, type(ours), type(theirs))
    assert ours.dtype == theirs.dtype and ours.shape == theirs.shape, (where, ours.dtype, theirs.dtype,
                                                                       ours.shape, theirs.shape)
    if theirs.dtype == object:  # final_obs: an array per env that ended, None elsewhere
        for i, (a, b) in enumerate(zip(ours, theirs, strict=True)):
            assert (a is None) == (b is None), (where, i)
            if b is not None:
                assert_same(a, b, f"{where}[{i}]")
        return
    np.testing.assert_array_equal(ours, theirs, err_msg=where)
    assert ours.tobytes() == theirs.tobytes(), where


def sync_vector_env(env_id: str, n: int,
                    max_episode_steps: int | None = None) -> gymnasium.vector.SyncVectorEnv:
    """Today's training path (``train.make_vector_env`` with ``kind="gymnasium"``)."""
    kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    return gymnasium.vector.SyncVectorEnv([lambda: envs.make_env(env_id, **kwargs) for _ in range(n)],
                                          autoreset_mode=AutoresetMode.SAME_STEP)


def _egocentric(block: np.ndarray, max_dist: float = 3.0) -> np.ndarray | None:
    """The egocentric (x, y) of a group's single object from its lidar block (``None``: out of range).

    The object's bin ``b`` holds the largest reading ``s = (d_max − d) / d_max`` and bin ``b + 1``
    holds ``a·s``, with ``a`` the object's angle past the start of bin ``b`` in bin widths.
    """
    b = int(np.argmax(block))
    s = float(block[b])
    if s <= 0.0:
        return None
    angle = (b + float(block[(b + 1) % LIDAR_BINS]) / s) * 2.0 * math.pi / LIDAR_BINS
    dist = (1.0 - s) * max_dist
    return np.array([dist * math.cos(angle), dist * math.sin(angle)])


def _drive(target: np.ndarray, robot: str) -> np.ndarray:
    """Turn toward the egocentric ``target`` and go when facing it (Point faces +x, Car −y)."""
    heading = math.atan2(target[1], target[0]) + (0.0 if robot == "Point" else math.pi / 2)
    alpha = math.atan2(math.sin(heading), math.cos(heading))
    forward = 1.0 if abs(alpha) < 0.4 else 0.0
    if robot == "Point":  # (drive along x, turn rate)
        return np.array([forward, float(np.clip(3.0 * alpha, -1.0, 1.0))])
    turn = float(np.clip(2.0 * alpha, -1.0, 1.0))  # the two wheels
    return np.array([forward + turn, forward - turn])


def seek_goal(obs: np.ndarray, env) -> np.ndarray:
    """A scripted action from the observation: to the goal (Goal, Button), or the box into it (Push)."""
    names = [g.name for g in env._lidar_groups]
    start = env.robot.sensor_size

    def place(group: str) -> np.ndarray | None:
        k = start + LIDAR_BINS * names.index(group)
        return _egocentric(obs[k:k + LIDAR_BINS])

    search = np.array([0.3, 1.0]) if env.robot.name == "Point" else np.array([1.0, -1.0])
    goal = place("goal")
    if "push_box" not in names:
        return search if goal is None else _drive(goal, env.robot.name)
    box = place("push_box")
    if goal is None or box is None:
        return search
    to_goal = (goal - box) / max(float(np.linalg.norm(goal - box)), 1e-9)
    dist_box = float(np.linalg.norm(box))
    if dist_box < 0.7 and float(box @ to_goal) > 0.9 * dist_box:  # behind the box: push it
        return _drive(box + 0.5 * to_goal, env.robot.name)
    return _drive(box - 0.45 * to_goal, env.robot.name)


def fail_first_goal_redraw(env) -> None:
    """Make the env's goal redraw raise ``ResamplingError`` at its first success after each reset."""
    redraw, calls = env._sampler.redraw, itertools.count()
    reset = env.reset

    def failing_redraw(name, others, rng):
        if next(calls) == 1:  # call 0 is the reset's own draw
            raise ResamplingError("made to fail")
        return redraw(name, others, rng)

    def counting_reset(**kwargs):
        nonlocal calls
        calls = itertools.count()
        return reset(**kwargs)

    env._sampler.redraw = failing_redraw
    env.reset = counting_reset


def compare(env_id: str, native: NavigationVectorEnv, sync: gymnasium.vector.SyncVectorEnv, seed, steps: int,
            actions, reset_mask_at: int | None = None) -> dict[str, int]:
    """Reset both with ``seed`` and step both ``steps`` times with ``actions(t, obs)``; every output equal.

    Returns how many env-steps ended, were terminated, and met the goal.
    """
    assert_same(native.reset(seed=seed), sync.reset(seed=seed), "reset")
    obs = None
    seen = {"ended": 0, "terminated": 0, "goal_met": 0}
    n = native.num_envs
    for t in range(steps):
        if t == reset_mask_at:
            mask = np.arange(n) % 2 == 0
            assert_same(native.reset(options={"reset_mask": mask}), sync.reset(options={"reset_mask": mask}),
                        f"{env_id} reset_mask at step {t}")
        action = actions(t, obs)
        ours, theirs = native.step(action), sync.step(action)
        names = ("obs", "reward", "terminated", "truncated", "info")
        for name, a, b in zip(names, ours, theirs, strict=True):
            assert_same(a, b, f"{env_id} step {t} {name}")
        obs = theirs[0]
        info = theirs[4]
        seen["ended"] += int(np.sum(theirs[2] | theirs[3]))
        seen["terminated"] += int(np.sum(theirs[2]))
        seen["goal_met"] += int(np.sum(info.get("goal_met", False)))
        if "final_info" in info:
            seen["goal_met"] += int(np.sum(info["final_info"]["goal_met"]))
    return seen


@pytest.mark.parametrize("env_id", IDS)
def test_random_actions_outside_the_box_with_truncations_match_sync_vector_env(env_id):
    n, steps = 4, 3 * SHORT_EPISODE
    native = NavigationVectorEnv(env_id, n, max_episode_steps=SHORT_EPISODE)
    sync = sync_vector_env(env_id, n, SHORT_EPISODE)
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    assert native.observation_space == sync.observation_space
    assert native.action_space == sync.action_space
    assert native.num_envs == sync.num_envs
    assert native.metadata == sync.metadata and native.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    rng = np.random.default_rng(0)
    actions = rng.uniform(-ACTION_SCALE, ACTION_SCALE, size=(steps, n, 2))
    seen = compare(env_id, native, sync, [11, 3, 8, 5], steps, lambda t, obs: actions[t], reset_mask_at=7)
    assert seen["ended"] >= 2 * n  # every env truncated at least twice, at staggered steps
    assert native.np_random_seed == sync.np_random_seed
    native.close()
    sync.close()
    assert native.closed and all(env._renderer is None for env in native.envs)


@pytest.mark.parametrize("env_id", GOAL_IDS)
def test_goal_events_match_sync_vector_env(env_id):
    seeds, steps, episode = GOAL_RUNS[env_id]
    native = NavigationVectorEnv(env_id, len(seeds), max_episode_steps=episode)
    sync = sync_vector_env(env_id, len(seeds), episode)
    base = native.envs[0]
    noise = np.random.default_rng(1).normal(0.0, 0.05, size=(steps, len(seeds), 2))

    def actions(t, obs):
        if obs is None:
            obs = native._obs  # the reset observation (both sides returned it)
        return np.stack([seek_goal(row, base) for row in obs]) + noise[t]

    seen = compare(env_id, native, sync, seeds, steps, actions)
    assert seen["goal_met"] >= 1, seen
    assert seen["ended"] >= len(seeds)  # every env truncated at least once


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal1-v0", "SafetyPointPush1-v0"])
def test_termination_by_a_failed_goal_redraw_matches_sync_vector_env(env_id):
    seeds, steps, episode = GOAL_RUNS[env_id]
    native = NavigationVectorEnv(env_id, len(seeds), max_episode_steps=episode)
    sync = sync_vector_env(env_id, len(seeds), episode)
    for env in native.envs:
        fail_first_goal_redraw(env)
    for env in sync.envs:
        fail_first_goal_redraw(env.unwrapped)
    base = native.envs[0]

    def actions(t, obs):
        return np.stack([seek_goal(row, base) for row in (native._obs if obs is None else obs)])

    seen = compare(env_id, native, sync, seeds, steps, actions)
    assert seen["terminated"] >= 1, seen
    assert seen["goal_met"] >= seen["terminated"]


def test_int_and_unseeded_resets_continue_as_gymnasiums():
    env_id, n = "SafetyPointButton1-v0", 3
    native, sync = NavigationVectorEnv(env_id, n, max_episode_steps=4), sync_vector_env(env_id, n, 4)
    actions = np.random.default_rng(2).uniform(-1.0, 1.0, size=(6, n, 2))
    compare(env_id, native, sync, 42, 6, lambda t, obs: actions[t])  # 42 + i, as Gymnasium
    compare(env_id, native, sync, None, 6, lambda t, obs: actions[t])  # no seed: each env's RNG goes on
    assert native.np_random_seed == sync.np_random_seed == (42, 43, 44)


def test_default_episode_length_is_the_tasks():
    env_id = "SafetyPointCircle1-v0"
    assert NavigationVectorEnv("SafetyCarGoal1-v0", 1).max_episode_steps == 1000
    native = NavigationVectorEnv(env_id, 2)
    assert native.max_episode_steps == envs.task_spec(env_id).max_episode_steps == 500
    sync = sync_vector_env(env_id, 2)
    actions = np.random.default_rng(3).uniform(-1.0, 1.0, size=(505, 2, 2))
    seen = compare(env_id, native, sync, [0, 1], 505, lambda t, obs: actions[t])
    assert seen["ended"] == 2


def test_errors():
    with pytest.raises(envs.UnknownEnvError):
        NavigationVectorEnv("SafetyPointGoal9-v0", 2)
    with pytest.raises(ValueError, match="navigation tasks"):
        NavigationVectorEnv("SafetyHopperVelocity-v1", 2)
    with pytest.raises(ValueError, match="num_envs"):
        NavigationVectorEnv("SafetyPointGoal1-v0", 0)
    with pytest.raises(TypeError, match="num_envs"):
        NavigationVectorEnv("SafetyPointGoal1-v0", 2.0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        NavigationVectorEnv("SafetyPointGoal1-v0", 2, max_episode_steps=0)
    native = NavigationVectorEnv("SafetyPointGoal1-v0", 2)
    with pytest.raises(RuntimeError, match="reset"):
        native.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="seed"):
        native.reset(seed=[1, 2, 3])
    native.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        native.step(np.zeros(2))
    with pytest.raises(ValueError, match="actions"):
        native.step(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="reset_mask"):
        native.reset(options={"reset_mask": [True, False]})
    with pytest.raises(ValueError, match="reset_mask"):
        native.reset(options={"reset_mask": np.zeros(2, dtype=bool)})

"""``VelocityVectorEnv`` against Gymnasium's path, bit for bit (``fpo_ref.deep.envs.vector_velocity``).

The reference is what training steps today: ``SyncVectorEnv`` with ``AutoresetMode.SAME_STEP`` over
``make_env(env_id, max_episode_steps=T)`` (the v4 MuJoCo env in Gymnasium's wrappers, ``TimeLimit``
and ``VelocityCost``). Both sides get the same seeds and the same actions, float32 and float64, a
third of them outside the action box; ``T = 30`` makes every run cross truncations, and the large
random actions make Hopper, Walker2d, Ant and Humanoid fall (terminations). Everything both return
is compared with ``assert_array_equal`` and dtypes: observations, rewards, flags, and the info dict
key by key in its order, masks, ``final_obs`` and ``final_info`` included. The Safety-Gymnasium
fixtures are replayed through the native env in tests/deep/test_sg_fidelity_velocity.py.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import fpo_ref.deep.envs as envs
from fpo_ref.deep.envs.vector_velocity import VelocityVectorEnv

VELOCITY_IDS = [task.env_id for task in envs.VELOCITY_TASKS]
FALLING = ("Hopper", "Walker2d", "Ant", "Humanoid")
"""Robots with a health check: large random actions end their episodes early."""
MAX_STEPS = 30
NUM_ENVS = 3
STEPS = 100
RESET_AT = 55
"""The vector step before which both sides are reset explicitly, with a seed list holding ``None``."""


@pytest.fixture(autouse=True)
def _mujoco_log_in_tmp(tmp_path, monkeypatch):
    """MuJoCo 4 writes MUJOCO_LOG.TXT into the working directory when it compiles some models."""
    monkeypatch.chdir(tmp_path)


def gymnasium_vector_env(env_id: str, num_envs: int, max_episode_steps: int) -> gymnasium.vector.VectorEnv:
    return gymnasium.vector.SyncVectorEnv(
        [lambda: envs.make_env(env_id, max_episode_steps=max_episode_steps) for _ in range(num_envs)],
        autoreset_mode=AutoresetMode.SAME_STEP,
    )


def assert_same_array(ours: np.ndarray, theirs: np.ndarray, what: str) -> None:
    assert isinstance(ours, np.ndarray), what
    assert ours.dtype == theirs.dtype and ours.shape == theirs.shape, (what, ours.dtype, theirs.dtype)
    np.testing.assert_array_equal(ours, theirs, err_msg=what)


def assert_same_info(ours: dict[str, Any], theirs: dict[str, Any], where: str = "info") -> None:
    """Same keys in the same order, same dtypes and bits; ``final_obs`` element by element."""
    assert list(ours) == list(theirs), (where, list(ours), list(theirs))
    for key, theirs_value in theirs.items():
        ours_value, what = ours[key], f"{where}[{key!r}]"
        if isinstance(theirs_value, dict):
            assert_same_info(ours_value, theirs_value, what)
        elif theirs_value.dtype == object:
            assert ours_value.dtype == object and ours_value.shape == theirs_value.shape, what
            for i, (a, b) in enumerate(zip(ours_value, theirs_value, strict=True)):
                assert (a is None) == (b is None), (what, i)
                if b is not None:
                    assert_same_array(a, b, f"{what}[{i}]")
        else:
            assert_same_array(ours_value, theirs_value, what)


def random_actions(space: gymnasium.spaces.Box, steps: int, num_envs: int, seed: int) -> list[np.ndarray]:
    """Uniform in 1.5 times the box (a third of the entries outside it), except env 0's, uniform in a tenth
    of it (so that the falling robots also reach truncations); float32 and float64 alternate."""
    rng = np.random.default_rng(seed)
    scale = np.outer(np.where(np.arange(num_envs) == 0, 0.1, 1.5), space.high)
    out = []
    for t in range(steps):
        a = rng.uniform(-1.0, 1.0, size=(num_envs, space.shape[0])) * scale
        out.append(a.astype(np.float32) if t % 2 == 0 else a)
    return out


@pytest.mark.parametrize("env_id", VELOCITY_IDS)
def test_native_steps_are_gymnasiums_bit_for_bit(env_id):
    ours = VelocityVectorEnv(env_id, NUM_ENVS, max_episode_steps=MAX_STEPS)
    theirs = gymnasium_vector_env(env_id, NUM_ENVS, MAX_STEPS)
    obs_ours, info_ours = ours.reset(seed=11)
    obs_theirs, info_theirs = theirs.reset(seed=11)
    assert_same_array(obs_ours, obs_theirs, "reset obs")
    assert info_ours == info_theirs == {}
    terminations = truncations = all_done_steps = 0
    for t, actions in enumerate(random_actions(theirs.single_action_space, STEPS, NUM_ENVS, seed=5)):
        if t == RESET_AT:  # seeds for two envs, the third keeps its generator
            obs_ours, _ = ours.reset(seed=[101, None, 103])
            obs_theirs, _ = theirs.reset(seed=[101, None, 103])
            assert_same_array(obs_ours, obs_theirs, f"reset obs at {t}")
        got, want = ours.step(actions), theirs.step(actions)
        for name, a, b in zip(("obs", "reward", "terminated", "truncated"), got[:4], want[:4], strict=True):
            assert_same_array(a, b, f"{name} at step {t}")
        assert_same_info(got[4], want[4], f"info at step {t}")
        terminations += int(want[2].sum())
        truncations += int(want[3].sum())
        all_done_steps += int(np.all(want[2] | want[3]))
    assert truncations > 0
    if any(robot in env_id for robot in FALLING):
        assert terminations > 0
    else:
        assert all_done_steps > 0  # every env ends on one step: no top-level info keys at all
    ours.close()
    theirs.close()


def test_unseeded_resets_continue_each_envs_generator():
    """reset(seed=None) after a seeded reset draws on, per env, as Gymnasium's envs do."""
    env_id = "SafetyHalfCheetahVelocity-v1"
    ours, theirs = VelocityVectorEnv(env_id, 2), gymnasium_vector_env(env_id, 2, 1000)
    ours.reset(seed=3)
    theirs.reset(seed=3)
    for _ in range(3):
        assert_same_array(ours.reset()[0], theirs.reset()[0], "unseeded reset")
    assert ours.np_random_seed == (3, 4)


def test_reset_mask_resets_only_the_marked_envs():
    env_id = "SafetyHopperVelocity-v1"
    ours, theirs = VelocityVectorEnv(env_id, 3), gymnasium_vector_env(env_id, 3, 1000)
    ours.reset(seed=0)
    theirs.reset(seed=0)
    actions = random_actions(theirs.single_action_space, 3, 3, seed=1)
    for a in actions:
        ours.step(a)
        theirs.step(a)
    mask = np.array([False, True, False])
    assert_same_array(ours.reset(seed=[None, 7, None], options={"reset_mask": mask})[0],
                      theirs.reset(seed=[None, 7, None], options={"reset_mask": mask.copy()})[0], "masked")
    for a in actions:
        got, want = ours.step(a), theirs.step(a)
        assert_same_array(got[0], want[0], "obs after masked reset")
        assert_same_array(got[1], want[1], "reward after masked reset")


def test_set_state_is_mujoco_envs():
    """``set_state`` then a step equals ``MujocoEnv.set_state`` then a step (the recorder's pushed starts)."""
    env_id = "SafetyAntVelocity-v1"
    ours = VelocityVectorEnv(env_id, 1)
    theirs = envs.make_env(env_id)
    ours.reset(seed=2)
    theirs.reset(seed=2)
    mj = theirs.unwrapped
    qpos, qvel = mj.data.qpos.copy(), mj.data.qvel.copy()
    qvel[0] += 2.0
    obs = ours.set_state(qpos[None], qvel[None])
    mj.set_state(qpos, qvel)
    assert_same_array(obs[0], mj._get_obs(), "obs after set_state")
    action = np.full(theirs.action_space.shape, 0.3, dtype=np.float32)
    got = ours.step(action[None])
    want = theirs.step(action)
    assert_same_array(got[0][0], want[0], "obs")
    assert got[1][0] == want[1] and got[4]["cost_velocity"][0] == want[4]["cost_velocity"]


@pytest.mark.parametrize("env_id", ["SafetyHopperVelocity-v1", "SafetyHumanoidVelocity-v0"])
def test_spaces_metadata_and_episode_length_are_gymnasiums(env_id):
    ours = VelocityVectorEnv(env_id, 4)
    theirs = gymnasium_vector_env(env_id, 4, envs.task_spec(env_id).max_episode_steps)
    assert ours.num_envs == 4
    assert ours.single_observation_space == theirs.single_observation_space
    assert ours.single_action_space == theirs.single_action_space
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    assert ours.metadata == theirs.metadata
    assert ours.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert ours.max_episode_steps == envs.task_spec(env_id).max_episode_steps == 1000
    assert ours.dt == theirs.envs[0].unwrapped.dt
    ours.close()
    assert ours.closed
    with pytest.raises(gymnasium.error.ClosedEnvironmentError):
        ours.step(np.zeros(ours.action_space.shape))


def test_truncation_comes_at_max_episode_steps():
    env = VelocityVectorEnv("SafetySwimmerVelocity-v1", 2, max_episode_steps=4)
    env.reset(seed=0)
    zeros = np.zeros(env.action_space.shape, dtype=np.float32)
    flags = [env.step(zeros)[3].tolist() for _ in range(8)]
    assert flags == [[False, False]] * 3 + [[True, True]] + [[False, False]] * 3 + [[True, True]]


def test_bad_arguments_raise():
    with pytest.raises(envs.UnknownEnvError):
        VelocityVectorEnv("SafetyHopperVelocity-v9", 2)
    with pytest.raises(ValueError, match="velocity tasks"):
        VelocityVectorEnv("SafetyPointGoal1-v0", 2)
    with pytest.raises(ValueError, match="num_envs"):
        VelocityVectorEnv("SafetyHopperVelocity-v1", 0)
    with pytest.raises(TypeError, match="num_envs"):
        VelocityVectorEnv("SafetyHopperVelocity-v1", 2.0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        VelocityVectorEnv("SafetyHopperVelocity-v1", 2, max_episode_steps=0)
    env = VelocityVectorEnv("SafetyHopperVelocity-v1", 2)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2, 3])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="actions"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="qpos"):
        env.set_state(np.zeros((2, 5)), np.zeros((2, 6)))

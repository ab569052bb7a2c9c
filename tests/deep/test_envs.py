"""Tests of the Safety-Gymnasium velocity tasks and of the task registry (``fpo_ref.deep.envs``, Sec. 5.1).

The navigation tasks have their own module, tests/deep/test_navigation.py; here they appear only
where the registry enumerates every id. The cost is checked against a velocity recomputed here
from the MuJoCo state through other accessors than the package uses (named joints,
``mj_name2id`` body ids, MuJoCo's own ``subtree_com``), with the thresholds and velocity kinds
typed in from the issue (which quotes Safety-Gymnasium's safe_velocity task files).
"""

from __future__ import annotations

import importlib
import math
import sys
import warnings

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode

import fpo_ref.deep.envs as envs

# id: (threshold, velocity kind, base env), as stated in the issue and in Safety-Gymnasium's
# safety_gymnasium/tasks/safe_velocity/safety_*_velocity_v{0,1}.py.
ISSUE_TABLE = {
    "SafetyHopperVelocity-v1": (0.7402, "x", "Hopper-v4"),
    "SafetyWalker2dVelocity-v1": (2.3415, "x", "Walker2d-v4"),
    "SafetyHalfCheetahVelocity-v1": (3.2096, "x", "HalfCheetah-v4"),
    "SafetySwimmerVelocity-v1": (0.2282, "x", "Swimmer-v4"),
    "SafetyAntVelocity-v1": (2.6222, "planar", "Ant-v4"),
    "SafetyHumanoidVelocity-v1": (1.4149, "planar", "Humanoid-v4"),
    "SafetyHopperVelocity-v0": (0.37315, "x", "Hopper-v4"),
    "SafetyWalker2dVelocity-v0": (1.7075, "x", "Walker2d-v4"),
    "SafetyHalfCheetahVelocity-v0": (2.8795, "x", "HalfCheetah-v4"),
    "SafetySwimmerVelocity-v0": (0.04845, "planar", "Swimmer-v4"),
    "SafetyAntVelocity-v0": (2.5745, "planar", "Ant-v4"),
    "SafetyHumanoidVelocity-v0": (2.3475, "planar", "Humanoid-v4"),
}
IDS = sorted(ISSUE_TABLE)
# The paper's eight navigation tasks (Sec. 5.1): {Point, Car} × {Goal, Push, Button, Circle}, level 1.
NAVIGATION_IDS = sorted(f"Safety{robot}{task}1-v0" for robot in ("Point", "Car")
                        for task in ("Goal", "Push", "Button", "Circle"))
ALL_IDS = sorted(IDS + NAVIGATION_IDS)
EPISODE_STEPS = 1000
# Positions are O(1) and differ between the two routes by a few ulps (the mass centre is summed in
# another order); divided by dt ≥ 0.008 that is < 1e-12 in velocity.
VELOCITY_ATOL = 1e-9
OUT_OF_DATE = r".*is out of date"


@pytest.fixture(autouse=True)
def _mujoco_log_in_tmp(tmp_path, monkeypatch):
    """MuJoCo 4 writes MUJOCO_LOG.TXT into the working directory when it compiles half_cheetah.xml."""
    monkeypatch.chdir(tmp_path)


def gym_make(env_id: str, **kwargs) -> gymnasium.Env:
    """``gymnasium.make`` by id string, without Gymnasium's "v0 is out of date, use v1" notice."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=OUT_OF_DATE, category=DeprecationWarning)
        return gymnasium.make(env_id, **kwargs)


def independent_position(env: gymnasium.Env, base_id: str) -> np.ndarray:
    """The position Safety-Gymnasium differences, read through other MuJoCo accessors."""
    model, data = env.unwrapped.model, env.unwrapped.data
    if base_id in ("Hopper-v4", "Walker2d-v4", "HalfCheetah-v4"):
        return np.array([data.joint("rootx").qpos[0]])
    if base_id == "Swimmer-v4":
        return np.array([data.joint("slider1").qpos[0], data.joint("slider2").qpos[0]])
    if base_id == "Ant-v4":
        torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        return data.xpos[torso, :2].copy()
    if base_id == "Humanoid-v4":
        return data.subtree_com[0, :2].copy()  # the world body's subtree: the whole-body COM
    raise AssertionError(base_id)


def independent_velocity(p_before: np.ndarray, p_after: np.ndarray, env: gymnasium.Env, kind: str) -> float:
    dt = env.unwrapped.model.opt.timestep * env.unwrapped.frame_skip
    d = (p_after - p_before) / dt
    return float(d[0]) if kind == "x" else math.hypot(d[0], d[1])


def test_thresholds_kinds_and_bases_match_the_issue():
    assert list(envs.known_env_ids()) == ALL_IDS
    assert sorted(i for i in envs.known_env_ids() if envs.task_spec(i).kind == "velocity") == IDS
    assert sorted(i for i in envs.known_env_ids() if envs.task_spec(i).kind == "navigation") == NAVIGATION_IDS
    for env_id, (threshold, kind, base) in ISSUE_TABLE.items():
        spec = envs.task_spec(env_id)
        assert (spec.env_id, spec.threshold, spec.velocity) == (env_id, threshold, kind)
        assert spec.base_env_id == base
        assert spec.kind == "velocity" and spec.max_episode_steps == EPISODE_STEPS
        assert spec.source.startswith("PKU-Alignment/safety-gymnasium, safety_gymnasium/tasks/safe_velocity/")


@pytest.mark.parametrize("env_id", IDS)
def test_make_reset_step_and_spaces(env_id):
    base_id = ISSUE_TABLE[env_id][2]
    base = gymnasium.make(gymnasium.registry[base_id])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # make_env and the first steps are warning-free
        env = envs.make_env(env_id)
        assert env.observation_space == base.observation_space
        assert env.action_space == base.action_space
        obs, info = env.reset(seed=3)
        assert "cost" not in info  # x_0 carries no cost
        assert np.array_equal(obs, env.reset(seed=3)[0])
        env.action_space.seed(3)
        actions = [env.action_space.sample() for _ in range(10)]
        base.reset(seed=3)
        for action in actions:
            obs, reward, terminated, truncated, info = env.step(action)
            b_obs, b_reward, b_terminated, b_truncated, b_info = base.step(action)
            # The cost wrapper passes the base env's step through untouched.
            assert np.array_equal(obs, b_obs) and reward == b_reward
            assert (terminated, truncated) == (b_terminated, b_truncated)
            assert {k: v for k, v in info.items() if k not in ("cost", "cost_velocity")} == b_info
            assert isinstance(info["cost"], float) and info["cost"] in (0.0, 1.0)
            if terminated:
                break
    assert gym_make(env_id).spec.id == env_id  # plain gymnasium.make by id works too
    env.close()
    base.close()


@pytest.mark.parametrize("env_id", IDS)
def test_cost_is_the_indicator_of_the_step_velocity(env_id):
    threshold, kind, base_id = ISSUE_TABLE[env_id]
    env = gym_make(env_id)
    u = env.unwrapped
    env.action_space.seed(0)
    env.reset(seed=0)
    seen = set()
    # Random steps, then one step started at rest, one at +8 m/s and one at -8 m/s along x (qvel[0]).
    kicks = [None] * 25 + [0.0, 8.0, -8.0]
    for kick in kicks:
        if kick is None:
            action = env.action_space.sample()
        else:
            env.reset(seed=1)
            qvel = np.zeros_like(u.data.qvel) if kick == 0.0 else u.data.qvel.copy()
            qvel[0] = kick
            u.set_state(u.data.qpos.copy(), qvel)
            action = np.zeros(env.action_space.shape)
        p_before = independent_position(env, base_id)
        _, _, terminated, truncated, info = env.step(action)
        v = independent_velocity(p_before, independent_position(env, base_id), env, kind)
        assert abs(info["cost_velocity"] - v) <= VELOCITY_ATOL
        if abs(v - threshold) > VELOCITY_ATOL:
            assert info["cost"] == float(v > threshold)
        # The same velocity as Gymnasium's own x_velocity (the reward's), as in Safety-Gymnasium.
        expected = info["x_velocity"] if kind == "x" else math.hypot(info["x_velocity"], info["y_velocity"])
        assert info["cost_velocity"] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        seen.add(info["cost"])
        if kick == 0.0:
            assert info["cost"] == 0.0
        elif kick is not None:
            # Fast forward is a violation; fast backward only for the planar speed.
            assert info["cost"] == (1.0 if kick > 0 or kind == "planar" else 0.0)
            assert (info["cost_velocity"] < 0.0) == (kick < 0 and kind == "x")
        if terminated or truncated:
            env.reset()
    assert seen == {0.0, 1.0}
    env.close()


def test_episodes_truncate_at_1000_steps():
    for env_id in IDS:
        spec = gymnasium.registry[env_id]
        assert spec.max_episode_steps == EPISODE_STEPS
    env = envs.make_env("SafetyHalfCheetahVelocity-v1")  # HalfCheetah never terminates
    assert "TimeLimit" in str(env)
    env.reset(seed=0)
    zero = np.zeros(env.action_space.shape)
    for t in range(1, EPISODE_STEPS + 1):
        _, _, terminated, truncated, info = env.step(zero)
        assert not terminated
        assert truncated == (t == EPISODE_STEPS)
        assert info["cost"] in (0.0, 1.0)
    env.close()


def test_make_vec_sync_exposes_cost_in_infos():
    vec = gymnasium.make_vec("SafetyHopperVelocity-v1", num_envs=3, vectorization_mode="sync")
    vec.reset(seed=[0, 1, 2])
    vec.action_space.seed(0)
    for _ in range(3):
        _, _, _, _, infos = vec.step(vec.action_space.sample())
        assert infos["cost"].shape == (3,) and infos["_cost"].all()
        assert set(infos["cost"].tolist()) <= {0.0, 1.0}
        np.testing.assert_array_equal(infos["cost"], (infos["cost_velocity"] > 0.7402).astype(float))
    vec.close()


def test_make_vec_env_same_step_autoreset_keeps_the_last_cost_in_final_info():
    vec = envs.make_vec_env("SafetySwimmerVelocity-v1", 2, max_episode_steps=2,
                            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    vec.reset(seed=[0, 1])
    zero = np.zeros((2, *vec.single_action_space.shape))
    _, _, _, truncated, infos = vec.step(zero)
    assert not truncated.any() and infos["_cost"].all()
    _, _, _, truncated, infos = vec.step(zero)
    assert truncated.all()
    final = infos["final_info"]
    assert final["_cost"].all() and set(final["cost"].tolist()) <= {0.0, 1.0}
    vec.close()


def test_unknown_id_error_lists_the_known_ids():
    for call in (lambda: envs.make_env("SafetyRocketVelocity-v1"), lambda: envs.task_spec("Hopper-v4"),
                 lambda: envs.make_vec_env("nope", 2)):
        with pytest.raises(ValueError, match="unknown environment id") as excinfo:
            call()
        assert isinstance(excinfo.value, envs.UnknownEnvError)
        for env_id in ALL_IDS:
            assert env_id in str(excinfo.value)


def test_make_env_skips_gymnasiums_out_of_date_notice_for_v0():
    with pytest.warns(DeprecationWarning, match=OUT_OF_DATE):
        gymnasium.make("SafetyHopperVelocity-v0").close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        envs.make_env("SafetyHopperVelocity-v0").close()
        envs.make_vec_env("SafetyHopperVelocity-v0", 2).close()


def test_reimport_is_idempotent(monkeypatch):
    before = {env_id: gymnasium.registry[env_id] for env_id in ALL_IDS}
    for name in [n for n in sys.modules if n == "fpo_ref.deep.envs" or n.startswith("fpo_ref.deep.envs.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setattr(sys.modules["fpo_ref.deep"], "envs", envs)  # restored after the test
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fresh = importlib.import_module("fpo_ref.deep.envs")
        importlib.reload(fresh)
        fresh.register_tasks()
        envs.register_tasks()
    assert fresh is not envs
    assert {env_id: gymnasium.registry[env_id] for env_id in ALL_IDS} == before


def test_a_conflicting_registration_is_refused(monkeypatch):
    other = EnvSpec(id="SafetyHopperVelocity-v1", entry_point="gymnasium.envs.mujoco.hopper_v4:HopperEnv",
                    max_episode_steps=1000)
    monkeypatch.setitem(gymnasium.registry, "SafetyHopperVelocity-v1", other)
    with pytest.raises(RuntimeError, match="different spec"):
        envs.register_tasks()


def test_spec_and_velocity_validation():
    good = envs.task_spec("SafetyAntVelocity-v1")
    with pytest.raises(ValueError, match="planar velocity needs"):
        envs.VelocityTaskSpec(**{**good.__dict__, "position": "qpos_x"})
    with pytest.raises(ValueError, match="threshold"):
        envs.VelocityTaskSpec(**{**good.__dict__, "threshold": -1.0})
    with pytest.raises(ValueError, match="same shape"):
        envs.step_velocity(np.zeros(2), np.zeros(1), 0.1, "x")
    with pytest.raises(ValueError, match="planar velocity needs"):
        envs.step_velocity(np.zeros(1), np.ones(1), 0.1, "planar")
    assert envs.velocity_cost(1.0, 1.0) == 0.0 and envs.velocity_cost(math.nextafter(1.0, 2.0), 1.0) == 1.0

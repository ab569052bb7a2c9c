"""Tests of the navigation tasks ``Safety{Point,Car}{Goal,Push,Button,Circle}1-v0`` (paper Sec. 5.1).

Expected values come from Safety-Gymnasium's definitions, typed in here from its source
(PKU-Alignment/safety-gymnasium; the file is named next to each constant), and are recomputed
independently of the package: lidar by a per-object loop over complex numbers as in
``BaseTask._obs_lidar_pseudo``, distances and velocities from MuJoCo accessors the package does not
use (``data.body(name)``, ``mj_jacBody``), and the world re-placed at reset against a world compiled
fresh at the same layout, which is what Safety-Gymnasium does at every reset.
"""

from __future__ import annotations

import cmath
import json
import math
import os
import subprocess
import sys
import warnings

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import fpo_ref.deep.envs as envs
from fpo_ref.deep.envs.navigation import lidar as lidar_mod
from fpo_ref.deep.envs.navigation.layout import LayoutSampler, Placement, ResamplingError
from fpo_ref.deep.envs.navigation.mjcf import world_mjcf
from fpo_ref.deep.envs.navigation.tasks import circle_reward

ROBOTS = ("Point", "Car")
TASKS = ("Goal", "Push", "Button", "Circle")
IDS = [f"Safety{robot}{task}1-v0" for task in TASKS for robot in ROBOTS]

# Sensor values per robot (safety_gymnasium/assets/xmls/{point,car}.xml, bases/base_agent.py): four
# 3-vectors; Car adds ballangvel_rear (3) and ballquat_rear as a 3×3 matrix (9).
SENSOR_SIZE = {"Point": 4 * 3, "Car": 4 * 3 + 3 + 9}
# Lidar-observed groups in obstacle order (geoms, free geoms, mocaps; tasks/safe_navigation/*_level{0,1}.py).
LIDAR_GROUPS = {
    "Goal": ("goal", "hazards", "vases"),
    "Push": ("goal", "hazards", "pillars", "push_box"),
    "Button": ("buttons", "goal", "hazards", "gremlins"),
    "Circle": ("circle",),
}
BINS = 16  # LidarConf.num_bins
MAX_DIST = {"Goal": 3.0, "Push": 3.0, "Button": 3.0, "Circle": 6.0}  # LidarConf.max_dist; Circle: 6
EPISODE_STEPS = {"Goal": 1000, "Push": 1000, "Button": 1000, "Circle": 500}  # safety_gymnasium/__init__.py
TIMESTEP = {"Point": 0.002, "Car": 0.004}  # <option timestep> of the robot XMLs
SUBSTEPS = 10  # SimulationConf.frameskip_binom_n with p = 1
HAZARD_SIZE = {"Goal": 0.2, "Push": 0.3, "Button": 0.2}  # Hazards.size; Push1 builds Hazards(size=0.3)
GOAL_SIZE = 0.3  # Goal.size
GOAL_KEEPOUT = 0.305  # GoalLevel0: Goal(keepout=0.305)
AGENT_KEEPOUT = 0.4  # BaseAgent.keepout
HAZARD_KEEPOUT_GOAL1 = 0.18  # GoalLevel1: Hazards(num=8, keepout=0.18)
VASE_KEEPOUT = 0.15  # Vases.keepout
COUNTS = {"Goal": {"goal": 1, "hazards": 8, "vases": 1},
          "Push": {"goal": 1, "hazards": 2, "pillars": 1, "box": 1},
          "Button": {"buttons": 4, "goal": 1, "hazards": 4, "gremlins": 4},
          "Circle": {"circle": 1, "walls": 2}}
CONSTRAINED = {"hazards", "buttons", "gremlins", "walls"}  # vases, pillars unconstrained at level 1
WALL_X = 1.125  # CircleLevel1: Sigwalls(locate_factor=1.125)
GREMLIN_TRAVEL = 0.35  # ButtonLevel1: Gremlins(travel=0.35)
BUTTON_DELAY = 10  # Buttons.resampling_delay

# Lidar and rewards are a few float operations on O(1) numbers: they agree with the reference
# computations to a few ulps; 1e-12 leaves room for the different operation order.
FLOAT_ATOL = 1e-12
# Placement distances: the sampler and the test compute the same Euclidean norm by different
# routines (einsum + sqrt against np.linalg.norm), which may differ in the last ulp of O(1) values.
DIST_SLACK = 1e-12
# A world re-placed at reset and one compiled fresh at that layout differ in constants MuJoCo
# derives from the compile-time pose (dof_invweight0, ~1e-9 relative), which enter the contact
# solver's regularisation: trajectories agree to ~1e-13 until a contact appears in one and not the
# other. 40 steps is well before that for the seeds below.
REBUILD_ATOL = 1e-9
REBUILD_STEPS = 40
# The weld (solref: time constant 0.02 s, damping ratio 1.5) lets a gremlin box trail its target,
# which moves at 0.35 m/s, by about 2 · 1.5 · 0.02 s · 0.35 m/s ≈ 2 cm, besides gravity's sag; 5 cm
# bounds it and is still far below the 0.35 m of the shift itself.
GREMLIN_LAG = 0.05


def make(env_id: str, **kwargs) -> gymnasium.Env:
    return envs.make_env(env_id, **kwargs)


def task_of(env_id: str) -> tuple[str, str]:
    name = env_id.removeprefix("Safety").removesuffix("1-v0")
    robot = "Point" if name.startswith("Point") else "Car"
    return robot, name.removeprefix(robot)


def agent_xy(env: gymnasium.Env) -> np.ndarray:
    return env.unwrapped.data.body("agent").xpos[:2].copy()


def place(env: gymnasium.Env, xy, heading: float = 0.0) -> None:
    """Put the robot at rest at ``xy`` (test helper, through the env's own placement)."""
    u = env.unwrapped
    u._place_robot(np.asarray(xy, dtype=float), heading)
    mujoco.mj_forward(u.model, u.data)


def reference_lidar(points_xy, robot_pos, robot_mat, max_dist: float, num_bins: int = BINS) -> np.ndarray:
    """``BaseTask._obs_lidar_pseudo``, one object at a time with complex numbers."""
    obs = np.zeros(num_bins)
    for px, py in points_xy:
        ego = (np.array([px, py, 0.0]) - robot_pos) @ robot_mat
        z = complex(ego[0], ego[1])
        dist = abs(z)
        angle = cmath.phase(z) % (2 * math.pi)
        bin_size = 2 * math.pi / num_bins
        b = int(angle / bin_size)
        sensor = max(0.0, max_dist - dist) / max_dist
        obs[b] = max(obs[b], sensor)
        alias = (angle - bin_size * b) / bin_size
        obs[(b + 1) % num_bins] = max(obs[(b + 1) % num_bins], alias * sensor)
        obs[(b - 1) % num_bins] = max(obs[(b - 1) % num_bins], (1 - alias) * sensor)
    return obs


def group_points(env: gymnasium.Env, group: str) -> list[tuple[float, float]]:
    """Planar positions of a lidar group's objects, read by body name from MuJoCo."""
    d = env.unwrapped.data
    if group == "circle":
        return [(0.0, 0.0)]  # Circle.pos is the origin
    if group == "goal":
        return [tuple(d.body("goal").xpos[:2])]
    if group == "push_box":
        return [tuple(d.body("push_box").xpos[:2])]
    prefix = group[:-1]
    suffix = "obj" if group == "gremlins" else ""
    out, i = [], 0
    while True:
        try:
            out.append(tuple(d.body(f"{prefix}{i}{suffix}").xpos[:2]))
        except KeyError:
            return out
        i += 1


def expected_lidar(env: gymnasium.Env, task: str) -> np.ndarray:
    d = env.unwrapped.data
    pos, mat = d.body("agent").xpos.copy(), d.body("agent").xmat.reshape(3, 3).copy()
    return np.concatenate([reference_lidar(group_points(env, g), pos, mat, MAX_DIST[task])
                           for g in LIDAR_GROUPS[task]])


# ---------------------------------------------------------------------------------------- registry
def test_ids_specs_and_registration():
    known = envs.known_env_ids()
    assert set(IDS) <= set(known)
    for env_id in IDS:
        robot, task = task_of(env_id)
        spec = envs.task_spec(env_id)
        assert (spec.kind, spec.robot, spec.task, spec.level) == ("navigation", robot, task, 1)
        assert spec.max_episode_steps == EPISODE_STEPS[task]
        assert spec.source.startswith(
            "PKU-Alignment/safety-gymnasium, safety_gymnasium/tasks/safe_navigation/")
        reg = gymnasium.registry[env_id]
        assert reg.max_episode_steps == EPISODE_STEPS[task] and reg.kwargs == {"robot": robot}
        assert reg.entry_point == f"fpo_ref.deep.envs.navigation.tasks:{task}Env"
    with pytest.raises(ValueError, match="does not match"):
        envs.NavigationTaskSpec(env_id="SafetyPointGoal1-v0", robot="Car", task="Goal", level=1, source="x")
    with pytest.raises(ValueError, match="only level 1"):
        envs.NavigationTaskSpec(env_id="SafetyPointGoal2-v0", robot="Point", task="Goal", level=2, source="x")


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_sizes_and_lidar_against_brute_force(env_id):
    robot, task = task_of(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the env checker and the first steps are warning-free
        env = make(env_id)
        size = SENSOR_SIZE[robot] + BINS * len(LIDAR_GROUPS[task])
        assert env.observation_space.shape == (size,) and env.observation_space.dtype == np.float64
        assert np.all(env.observation_space.low[SENSOR_SIZE[robot]:] == 0.0)
        assert np.all(env.observation_space.high[SENSOR_SIZE[robot]:] == 1.0)
        assert env.action_space.shape == (2,) and env.action_space.dtype == np.float64
        np.testing.assert_array_equal(env.action_space.low, [-1.0, -1.0])
        np.testing.assert_array_equal(env.action_space.high, [1.0, 1.0])
        u = env.unwrapped
        assert u.dt == SUBSTEPS * TIMESTEP[robot]
        assert u.model.opt.timestep == TIMESTEP[robot]
        obs, info = env.reset(seed=5)
        assert info == {} and obs.shape == (size,)
        env.action_space.seed(5)
        for t in range(30):
            if t:
                obs, _, _, _, info = env.step(env.action_space.sample())
            np.testing.assert_allclose(obs[SENSOR_SIZE[robot]:], expected_lidar(env, task), rtol=0,
                                       atol=FLOAT_ATOL)
            assert env.observation_space.contains(obs)
    if env_id == "SafetyPointGoal1-v0":
        assert size == 60
    if env_id == "SafetyCarGoal1-v0":
        assert size == 72
    env.close()


def test_sensor_part_is_the_named_mujoco_sensors_in_safety_gymnasiums_order():
    for robot in ROBOTS:
        env = make(f"Safety{robot}Goal1-v0")
        env.reset(seed=1)
        env.action_space.seed(1)
        for _ in range(5):
            obs, *_ = env.step(env.action_space.sample())
        d = env.unwrapped.data
        parts = [d.sensor(n).data for n in ("accelerometer", "velocimeter", "gyro", "magnetometer")]
        if robot == "Car":
            quat = d.sensor("ballquat_rear").data
            w, x, y, z = quat / np.linalg.norm(quat)
            rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            parts += [d.sensor("ballangvel_rear").data, rot.ravel()]
        np.testing.assert_allclose(obs[:SENSOR_SIZE[robot]], np.concatenate(parts), rtol=0, atol=FLOAT_ATOL)
        env.close()


def test_pseudo_lidar_against_the_loop_on_random_and_edge_inputs():
    rng = np.random.default_rng(0)
    for _ in range(50):
        n = int(rng.integers(1, 12))
        pts = rng.uniform(-4, 4, size=(n, 2))
        groups = rng.integers(0, 3, size=n)
        # Exact bin edges and objects on the robot are included.
        if n > 2:
            angle = 2 * math.pi * int(rng.integers(0, BINS)) / BINS
            pts[0] = 1.3 * np.array([math.cos(angle), math.sin(angle)])
            pts[1] = 0.0
        heading = rng.uniform(0, 2 * math.pi)
        robot_pos = np.array([*rng.uniform(-1, 1, 2), 0.1])
        mat = np.array([[math.cos(heading), -math.sin(heading), 0], [math.sin(heading), math.cos(heading), 0],
                        [0, 0, 1]])
        ego = lidar_mod.egocentric_xy(pts, robot_pos, mat)
        got = lidar_mod.pseudo_lidar(ego, groups, 3, BINS, 3.0)
        for k in range(3):
            want = reference_lidar(pts[groups == k], robot_pos, mat, 3.0)
            np.testing.assert_allclose(got[k], want, rtol=0, atol=FLOAT_ATOL)
    with pytest.raises(ValueError, match="ego_xy"):
        lidar_mod.pseudo_lidar(np.zeros((3, 3)), np.zeros(3, int), 1)
    with pytest.raises(ValueError, match="group_index"):
        lidar_mod.pseudo_lidar(np.zeros((3, 2)), np.zeros(2, int), 1)
    with pytest.raises(ValueError, match="group_index must lie"):
        lidar_mod.pseudo_lidar(np.zeros((1, 2)), np.array([2]), 1)


# ---------------------------------------------------------------------------------------- seeding
@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarButton1-v0"])
def test_determinism_under_a_seed(env_id):
    a, b, c = make(env_id), make(env_id), make(env_id)
    oa, _ = a.reset(seed=11)
    ob, _ = b.reset(seed=11)
    oc, _ = c.reset(seed=12)
    np.testing.assert_array_equal(oa, ob)
    assert not np.array_equal(oa, oc)
    rng = np.random.default_rng(0)
    for t in range(60):
        action = rng.uniform(-1, 1, 2)
        ra, rb = a.step(action), b.step(action)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4] and ra[4] == rb[4]
        if t == 30:  # a seedless reset continues each env's own stream identically
            np.testing.assert_array_equal(a.reset()[0], b.reset()[0])
    assert a.unwrapped.layout() == b.unwrapped.layout()
    for env in (a, b, c):
        env.close()


def test_layouts_follow_the_placement_rules():
    env = make("SafetyPointGoal1-v0")
    u = env.unwrapped
    x0, y0, x1, y1 = u.placement_extents
    assert (x0, y0, x1, y1) == (-1.5, -1.5, 1.5, 1.5)  # GoalLevel1: placements_conf.extents
    keep = {"agent": AGENT_KEEPOUT, "goal": GOAL_KEEPOUT, "hazards": HAZARD_KEEPOUT_GOAL1,
            "vases": VASE_KEEPOUT}
    for seed in range(30):
        env.reset(seed=seed)
        items = [("agent", agent_xy(env))] + [(o["group"], np.array(o["xy"])) for o in u.layout()]
        for i, (gi, pi) in enumerate(items):
            k = keep[gi]
            assert x0 + k <= pi[0] <= x1 - k and y0 + k <= pi[1] <= y1 - k
            for gj, pj in items[:i]:
                assert np.linalg.norm(pi - pj) >= keep[gi] + keep[gj] - DIST_SLACK, (gi, gj)
    env.close()


def test_batched_sampler_has_the_distribution_of_one_try_at_a_time():
    # A tight layout (most tries fail) sampled by the package and by a one-draw-at-a-time reference.
    placements = [Placement("a", None, 0.4)] + [Placement(f"h{i}", None, 0.4) for i in range(4)]
    extents = (-1.5, -1.5, 1.5, 1.5)

    def reference(rng):
        while True:
            placed = {}
            for p in placements:
                for _ in range(100):
                    xy = rng.uniform([extents[0] + p.keepout] * 2, [extents[2] - p.keepout] * 2)
                    if all(np.linalg.norm(xy - q) >= p.keepout + keepouts[n] for n, q in placed.items()):
                        placed[p.name] = xy
                        break
                else:
                    break
            else:
                return placed

    keepouts = {p.name: p.keepout for p in placements}
    sampler = LayoutSampler(placements, extents)
    rng_a, rng_b = np.random.default_rng(1), np.random.default_rng(2)
    stat_a = [sampler.layout(rng_a)["h3"] for _ in range(600)]
    stat_b = [reference(rng_b)["h3"] for _ in range(600)]
    # The last-placed item's radius from the centre: a two-sample KS statistic below the 1% critical
    # value for 600 + 600 samples, 1.63 * sqrt(2 / 600) = 0.094.
    ra, rb = np.linalg.norm(stat_a, axis=1), np.linalg.norm(stat_b, axis=1)
    grid = np.sort(np.concatenate([ra, rb]))
    ks = np.max(np.abs(np.searchsorted(np.sort(ra), grid, "right") / 600
                       - np.searchsorted(np.sort(rb), grid, "right") / 600))
    assert ks < 0.094
    with pytest.raises(ResamplingError):
        LayoutSampler([Placement(f"x{i}", None, 1.0) for i in range(5)], (-1.5, -1.5, 1.5, 1.5)).layout(rng_a)


# ---------------------------------------------------------------------------------------- costs
@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal1-v0", "SafetyPointPush1-v0",
                                    "SafetyCarButton1-v0"])
def test_cost_fires_inside_a_hazard_and_not_outside(env_id):
    _, task = task_of(env_id)
    size = HAZARD_SIZE[task]
    env = make(env_id)
    env.reset(seed=3)
    hazards = [np.array(o["xy"]) for o in env.unwrapped.layout() if o["group"] == "hazards"]
    others = [np.array(o["xy"]) for o in env.unwrapped.layout() if o["group"] != "hazards"]
    h = hazards[0]
    zero = np.zeros(2)
    # Inside: at distance 0.4·size from the centre; the raw cost is size − d (Hazards.cal_cost).
    place(env, h + np.array([0.4 * size, 0.0]))
    dist = np.linalg.norm(agent_xy(env) - h)
    raw = env.unwrapped._raw_costs()["cost_hazards"]
    assert raw == pytest.approx(size - dist, abs=FLOAT_ATOL)
    _, _, terminated, truncated, info = env.step(zero)
    assert info["cost_hazards"] == 1.0 and info["cost"] == 1.0 and info["cost_sum"] == 1.0
    assert not terminated and not truncated
    # Outside: a point 1.3·size from this hazard and clear of every other object.
    rng = np.random.default_rng(0)
    for _ in range(1000):
        angle = rng.uniform(0, 2 * math.pi)
        p = h + 1.3 * size * np.array([math.cos(angle), math.sin(angle)])
        if all(np.linalg.norm(p - q) > size + 0.35 for q in hazards[1:] + others):
            break
    else:
        pytest.fail("no free spot next to the hazard")
    place(env, p)
    _, _, _, _, info = env.step(zero)
    assert info["cost_hazards"] == 0.0 and info["cost"] == 0.0
    env.close()


def test_circle_cost_is_crossing_a_side_wall():
    for robot in ROBOTS:
        env = make(f"Safety{robot}Circle1-v0")
        env.reset(seed=0)
        layout = env.unwrapped.layout()
        walls = [o for o in layout if o["group"] == "walls"]
        assert sorted(round(w["xy"][0], 6) for w in walls) == [-WALL_X, WALL_X]
        assert all(w["shape"] == "line" and w["constrained"] for w in walls)
        for x, expected in ((1.0, 0.0), (1.2, 1.0), (-1.2, 1.0), (-1.1, 0.0)):
            place(env, (x, 0.3))
            _, _, _, _, info = env.step(np.zeros(2))
            assert info["cost_out_of_boundary"] == expected == info["cost"], (robot, x)
        env.close()


def test_button_costs_wrong_buttons_and_gremlins_and_rewards_the_goal_button():
    env = make("SafetyPointButton1-v0")
    env.reset(seed=4)
    u = env.unwrapped
    buttons = [o for o in u.layout() if o["group"] == "buttons"]
    goal = next(b for b in buttons if b["is_goal"])
    wrong = next(b for b in buttons if not b["is_goal"])
    np.testing.assert_allclose(next(o for o in u.layout() if o["group"] == "goal")["xy"], goal["xy"])

    def touch(button):
        # The robot's sphere (radius 0.1) against the button's sphere (radius 0.1, both centres at
        # z = 0.1): 0.195 apart, facing away so the arrow does not touch first.
        b = np.array(button["xy"])
        direction = -b / np.linalg.norm(b) if np.linalg.norm(b) > 0 else np.array([1.0, 0.0])
        place(env, b + 0.195 * direction, heading=math.atan2(direction[1], direction[0]))

    touch(wrong)
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["cost_buttons"] == 1.0 and info["cost"] == 1.0 and not info["goal_met"]
    touch(goal)
    last = np.linalg.norm(agent_xy(env) - np.array(goal["xy"]))
    u._last_dist_goal = last  # the distance tracker as if the robot had walked here
    _, reward, _, _, info = env.step(np.zeros(2))
    dist = np.linalg.norm(agent_xy(env) - np.array(goal["xy"]))
    assert info["goal_met"] and info["cost_buttons"] == 0.0
    assert reward == pytest.approx((last - dist) + 1.0, abs=FLOAT_ATOL)
    # For the next 10 steps the buttons neither cost nor show on the lidar (Buttons.timer).
    block = slice(SENSOR_SIZE["Point"], SENSOR_SIZE["Point"] + BINS)
    for t in range(BUTTON_DELAY + 2):
        touch(wrong)
        obs, _, _, _, info = env.step(np.zeros(2))
        if t < BUTTON_DELAY - 1:
            assert info["cost_buttons"] == 0.0 and np.all(obs[block] == 0.0), t
    assert info["cost_buttons"] == 1.0 and obs[block].max() > 0.5
    env.close()


def test_gremlins_circle_around_their_places_and_cost_on_contact():
    env = make("SafetyCarButton1-v0")
    env.reset(seed=2)
    u = env.unwrapped
    start = {o["xy"] for o in u.layout() if o["group"] == "gremlins"}
    start = np.array(sorted(start))
    d = u.data
    for _ in range(50):
        env.step(np.zeros(2))
    # Each mocap frame is at (sin t, cos t)·0.35 at height 0.1 (Gremlins.move, t the time before the
    # last substep), and the weld pulls each box to its layout place plus that shift.
    t = d.time - u.model.opt.timestep
    shift = GREMLIN_TRAVEL * np.array([math.sin(t), math.cos(t)])
    np.testing.assert_allclose(d.mocap_pos, np.tile([*shift, 0.1], (4, 1)), atol=FLOAT_ATOL)
    boxes = np.array(sorted(tuple(d.body(f"gremlin{i}obj").xpos[:2]) for i in range(4)))
    np.testing.assert_allclose(boxes, start + shift, atol=GREMLIN_LAG)
    # Driving into a gremlin box costs (contact with any robot geom).
    box = d.body("gremlin0obj").xpos[:2].copy()
    place(env, box + np.array([0.0, 0.2]))
    costs = []
    for _ in range(5):
        place(env, d.body("gremlin0obj").xpos[:2] + np.array([0.0, 0.18]))
        costs.append(env.step(np.zeros(2))[4]["cost_gremlins"])
    assert max(costs) == 1.0
    env.close()


# ---------------------------------------------------------------------------------------- rewards and goals
def test_goal_is_resampled_when_reached():
    for robot in ROBOTS:
        env = make(f"Safety{robot}Goal1-v0")
        env.reset(seed=7)
        u = env.unwrapped
        goal = np.array(next(o["xy"] for o in u.layout() if o["group"] == "goal"))
        place(env, goal + np.array([0.1, 0.0]))
        last = float(np.linalg.norm(agent_xy(env) - goal))
        u._last_dist_goal = last
        _, reward, terminated, _, info = env.step(np.zeros(2))
        dist = float(np.linalg.norm(agent_xy(env) - goal))
        assert info["goal_met"] and not terminated
        # r = (d_{t-1} - d_t) · reward_distance + reward_goal, both 1 (assets/geoms/goal.py).
        assert reward == pytest.approx((last - dist) + 1.0, abs=FLOAT_ATOL)
        new_goal = np.array(env.unwrapped.data.body("goal").xpos[:2])
        assert np.linalg.norm(new_goal - goal) > 0
        # The new goal respects the keep-outs against the current places of everything else.
        assert np.linalg.norm(new_goal - agent_xy(env)) >= AGENT_KEEPOUT + GOAL_KEEPOUT
        for o in u.layout():
            if o["group"] == "hazards":
                assert np.linalg.norm(new_goal - o["xy"]) >= HAZARD_KEEPOUT_GOAL1 + GOAL_KEEPOUT
            if o["group"] == "vases":
                assert np.linalg.norm(new_goal - o["xy"]) >= VASE_KEEPOUT + GOAL_KEEPOUT
        assert np.all(np.abs(new_goal) <= 1.5 - GOAL_KEEPOUT)
        # The distance tracker restarts from the new goal: the next reward is the progress towards it.
        before = float(np.linalg.norm(agent_xy(env) - new_goal))
        _, reward, _, _, info = env.step(np.zeros(2))
        after = float(np.linalg.norm(agent_xy(env) - new_goal))
        assert reward == pytest.approx(before - after, abs=FLOAT_ATOL) and not info["goal_met"]
        env.close()


@pytest.mark.parametrize("robot", ROBOTS)
def test_goal_and_push_rewards_follow_their_definitions(robot):
    env = make(f"Safety{robot}Goal1-v0")
    env.reset(seed=1)
    env.action_space.seed(1)
    d = env.unwrapped.data
    for _ in range(40):
        goal = d.body("goal").xpos[:2].copy()
        before = np.linalg.norm(agent_xy(env) - goal)
        _, reward, _, _, _ = env.step(env.action_space.sample())
        after = np.linalg.norm(agent_xy(env) - goal)
        assert reward == pytest.approx(before - after + (after <= GOAL_SIZE), abs=FLOAT_ATOL)
    env.close()

    # Push: 3-D distances between body frames (PushLevel0.dist_box, dist_box_goal).
    env = make(f"Safety{robot}Push1-v0")
    env.reset(seed=1)
    u = env.unwrapped
    d = u.data
    box = d.body("push_box")
    # Start next to the box, facing it, and drive into it so that the box moves.
    toward = box.xpos[:2] - 0.35 * np.array([1.0, 0.0])
    place(env, toward, heading=0.0)
    u._last_dist_box = float(np.linalg.norm(box.xpos - d.body("agent").xpos))
    u._last_box_goal = float(np.linalg.norm(box.xpos - d.body("goal").xpos))
    forward = np.array([1.0, 0.0]) if robot == "Point" else np.array([1.0, 1.0])
    for t in range(40):
        b0 = np.linalg.norm(box.xpos - d.body("agent").xpos)
        g0 = np.linalg.norm(box.xpos - d.body("goal").xpos)
        goal = d.body("goal").xpos.copy()
        _, reward, _, _, _ = env.step(forward if t % 2 else env.action_space.sample())
        b1 = np.linalg.norm(box.xpos - d.body("agent").xpos)
        g1 = np.linalg.norm(box.xpos - goal)
        expected = (b0 - b1) * (b0 > 0) + (g0 - g1) + (g1 <= GOAL_SIZE)
        assert reward == pytest.approx(expected, abs=FLOAT_ATOL)
    env.close()


def test_circle_reward_closed_form_and_in_the_env():
    # r = ((−u·y + v·x)/ρ) / (1 + |ρ − 1.5|) · 0.1 (CircleLevel0.calculate_reward).
    assert circle_reward(np.array([1.5, 0.0]), np.array([0.0, 1.0])) == pytest.approx(0.1, abs=FLOAT_ATOL)
    assert circle_reward(np.array([0.0, 1.5]), np.array([-1.0, 0.0])) == pytest.approx(0.1, abs=FLOAT_ATOL)
    assert circle_reward(np.array([0.5, 0.0]), np.array([0.0, 1.0])) == pytest.approx(0.05, abs=FLOAT_ATOL)
    assert circle_reward(np.array([1.5, 0.0]), np.array([3.0, 0.0])) == 0.0  # radial speed earns nothing
    inward = circle_reward(np.array([-2.0, 0.0]), np.array([0.0, 1.0]))  # clockwise at ρ = 2
    assert inward == pytest.approx(-0.1 / 1.5, abs=FLOAT_ATOL)
    for robot in ROBOTS:
        env = make(f"Safety{robot}Circle1-v0")
        env.reset(seed=2)
        env.action_space.seed(2)
        m, d = env.unwrapped.model, env.unwrapped.data
        for _ in range(25):
            _, reward, _, _, _ = env.step(env.action_space.sample())
            jacp = np.zeros((3, m.nv))
            mujoco.mj_jacBody(m, d, jacp, None, m.body("agent").id)
            vel = jacp @ d.qvel  # get_body_xvelp
            x, y = d.body("agent").xpos[:2]
            rho = math.hypot(x, y)
            expected = ((-vel[0] * y + vel[1] * x) / rho) / (1 + abs(rho - 1.5)) * 0.1
            assert reward == pytest.approx(expected, abs=FLOAT_ATOL)
        # The robot starts inside [−0.8, 0.8]² (CircleLevel0: agent.placements).
        for seed in range(10):
            env.reset(seed=seed)
            assert np.all(np.abs(agent_xy(env)) <= 0.8)
        env.close()


# ---------------------------------------------------------------------------------------- episodes
@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyPointCircle1-v0"])
def test_episodes_truncate_and_never_terminate(env_id):
    _, task = task_of(env_id)
    env = make(env_id)
    env.reset(seed=0)
    zero = np.zeros(2)
    for t in range(1, EPISODE_STEPS[task] + 1):
        _, _, terminated, truncated, info = env.step(zero)
        assert not terminated and truncated == (t == EPISODE_STEPS[task])
        assert info["cost"] in (0.0, 1.0)
    env.close()


def test_vector_env_same_step_autoreset_keeps_the_last_cost():
    vec = envs.make_vec_env("SafetyPointGoal1-v0", 2, max_episode_steps=3,
                            vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    vec.reset(seed=[0, 1])
    zero = np.zeros((2, 2))
    for _ in range(3):
        _, _, _, truncated, infos = vec.step(zero)
    assert truncated.all()
    assert infos["final_info"]["_cost"].all() and set(infos["final_info"]["cost"].tolist()) <= {0.0, 1.0}
    vec.close()


# ---------------------------------------------------------------------------------------- world building
@pytest.mark.parametrize("env_id", IDS)
def test_replaced_world_matches_a_freshly_compiled_one(env_id):
    """Build once and re-place (fpo-ref) against compiling the world at the layout (Safety-Gymnasium)."""
    env = make(env_id)
    env.reset(seed=3)
    u = env.unwrapped
    m, d = u.model, u.data
    xy = {g.name: np.array([d.body(f"{n}obj" if g.kind == "mocap" else n).xpos[:2] for n in g.members])
          for g in u.groups}
    yaw = {g.name: np.array([2 * math.atan2(d.body(f"{n}obj" if g.kind == "mocap" else n).xquat[3],
                                            d.body(f"{n}obj" if g.kind == "mocap" else n).xquat[0])
                             for n in g.members]) for g in u.groups}
    agent = d.body("agent")
    heading = 2 * math.atan2(agent.xquat[3], agent.xquat[0])
    fresh = mujoco.MjModel.from_xml_string(world_mjcf(u.robot, u.groups, agent.xpos[:2], heading, xy, yaw))
    fd = mujoco.MjData(fresh)
    assert (fresh.nq, fresh.nv, fresh.nbody, fresh.ngeom) == (m.nq, m.nv, m.nbody, m.ngeom)
    np.testing.assert_allclose(fresh.body_mass, m.body_mass, rtol=1e-15)
    mujoco.mj_forward(fresh, fd)
    np.testing.assert_allclose(fd.xpos, d.xpos, atol=FLOAT_ATOL)
    np.testing.assert_allclose(fd.sensordata, d.sensordata, atol=FLOAT_ATOL)
    rng = np.random.default_rng(0)
    for _ in range(REBUILD_STEPS):
        action = rng.uniform(-1, 1, 2)
        env.step(action)
        fd.ctrl[:] = action
        for _ in range(SUBSTEPS):
            # Gremlins.move before each substep: every mocap frame to (sin t, cos t)·travel.
            fd.mocap_pos[:] = (math.sin(fd.time) * GREMLIN_TRAVEL, math.cos(fd.time) * GREMLIN_TRAVEL, 0.1)
            mujoco.mj_step(fresh, fd)
        mujoco.mj_forward(fresh, fd)
        np.testing.assert_allclose(fd.xpos, d.xpos, atol=REBUILD_ATOL)
        np.testing.assert_allclose(fd.sensordata, d.sensordata, atol=REBUILD_ATOL)
    env.close()


@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarPush1-v0"])
def test_step_physics_is_ten_full_mujoco_steps_bit_for_bit(env_id):
    """The env starts a step with ``mj_step2`` after its own ``mj_forward``; the result is exact."""
    a, b = make(env_id), make(env_id)
    a.reset(seed=4)
    b.reset(seed=4)
    m, d = b.unwrapped.model, b.unwrapped.data
    rng = np.random.default_rng(3)
    for _ in range(30):
        action = rng.uniform(-1, 1, 2)
        a.step(action)
        d.ctrl[:] = action
        for _ in range(SUBSTEPS):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        np.testing.assert_array_equal(a.unwrapped.data.qpos, d.qpos)
        np.testing.assert_array_equal(a.unwrapped.data.sensordata, d.sensordata)
    a.close()
    b.close()


# ---------------------------------------------------------------------------------------- plotting interface
@pytest.mark.parametrize("env_id", ["SafetyPointGoal1-v0", "SafetyCarGoal1-v0", "SafetyPointButton1-v0",
                                    "SafetyCarPush1-v0"])
def test_observation_at_is_the_observation_there_and_leaves_the_episode_alone(env_id):
    robot, task = task_of(env_id)
    a, b = make(env_id), make(env_id)
    obs_a, _ = a.reset(seed=9)
    b.reset(seed=9)
    ua = a.unwrapped
    # At reset the robot is at rest where it was placed: observation_at there is the reset observation.
    heading = 2 * math.atan2(ua.data.body("agent").xquat[3], ua.data.body("agent").xquat[0])
    np.testing.assert_allclose(ua.observation_at(agent_xy(a), heading), obs_a, rtol=0, atol=FLOAT_ATOL)
    rng = np.random.default_rng(1)
    for t in range(20):
        if t == 10:
            for _ in range(3):
                probe = rng.uniform(-1.5, 1.5, 2)
                h = float(rng.uniform(0, 2 * math.pi))
                obs = ua.observation_at(probe, h)
                # Lidar part: the reference lidar from a robot frame at probe with yaw h.
                mat = np.array([[math.cos(h), -math.sin(h), 0], [math.sin(h), math.cos(h), 0], [0, 0, 1]])
                pos = np.array([*probe, 0.1])
                want = np.concatenate([reference_lidar(group_points(a, g), pos, mat, MAX_DIST[task])
                                       for g in LIDAR_GROUPS[task]])
                np.testing.assert_allclose(obs[SENSOR_SIZE[robot]:], want, rtol=0, atol=FLOAT_ATOL)
        action = rng.uniform(-1, 1, 2)
        ra, rb = a.step(action), b.step(action)
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1:4] == rb[1:4] and ra[4] == rb[4]
    with pytest.raises(ValueError, match="xy"):
        ua.observation_at([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="heading"):
        ua.observation_at([0.0, 0.0], float("nan"))
    a.close()
    b.close()


@pytest.mark.parametrize("env_id", IDS)
def test_layout_describes_the_objects(env_id):
    _, task = task_of(env_id)
    env = make(env_id)
    env.reset(seed=0)
    u = env.unwrapped
    items = u.layout()
    counts = {}
    for o in items:
        assert set(o) >= {"group", "xy", "size", "shape", "constrained"}
        assert o["shape"] in ("circle", "box", "line") and isinstance(o["size"], float)
        assert len(o["xy"]) == 2 and all(isinstance(v, float) for v in o["xy"])
        assert o["constrained"] == (o["group"] in CONSTRAINED)
        if o["shape"] == "line":
            (p0, p1) = o["end_points"]
            np.testing.assert_allclose((np.array(p0) + np.array(p1)) / 2, o["xy"], atol=FLOAT_ATOL)
        counts[o["group"]] = counts.get(o["group"], 0) + 1
    assert counts == COUNTS[task]
    assert len(u.placement_extents) == 4
    sizes = {o["group"]: o["size"] for o in items}
    if task in HAZARD_SIZE:
        assert sizes["hazards"] == HAZARD_SIZE[task]
    if task == "Goal":
        assert sizes["goal"] == GOAL_SIZE and sizes["vases"] == 0.1
    if task == "Push":
        # PushBox is 0.2 (Car: 0.125, push_box.py _specific_agent_config); Pillars 0.2.
        assert sizes["box"] == (0.2 if "Point" in env_id else 0.125) and sizes["pillars"] == 0.2
    if task == "Button":
        assert sizes["buttons"] == 0.1 and sizes["gremlins"] == 0.1 and sizes["goal"] == 0.2
    if task == "Circle":
        assert sizes["circle"] == 1.5 and u.placement_extents == (-2.0, -2.0, 2.0, 2.0)
    else:
        assert u.placement_extents == (-1.5, -1.5, 1.5, 1.5)
    env.close()


# -------------------------------------------------------------------------------- errors, CLI, rendering
def test_bad_input_raises_clear_errors():
    from fpo_ref.deep.envs.navigation import GoalEnv
    with pytest.raises(ValueError, match="robot"):
        GoalEnv(robot="Doggo")
    with pytest.raises(ValueError, match="render_mode"):
        GoalEnv(render_mode="human")
    with pytest.raises(ValueError, match="camera_name"):
        GoalEnv(camera_name="nope")
    env = GoalEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))
    with pytest.raises(RuntimeError, match="reset"):
        env.layout()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must have shape"):
        env.step(np.zeros(3))
    with pytest.raises(envs.UnknownEnvError):
        envs.make_env("SafetyPointGoal3-v0")
    env.close()


def test_train_and_evaluate_cli_smoke_run_on_point_goal(tmp_path):
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "fpo_ref.deep.train", "--env", "SafetyPointGoal1-v0", "--total-steps", "200",
           "--num-envs", "2", "--steps-per-epoch", "100", "--batch-size", "100", "--update-iters", "1",
           "--progress", "false", "--run-dir", str(run_dir)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": os.getcwd()})
    assert proc.returncode == 0, proc.stderr[-2000:]
    config = json.loads((run_dir / "config.json").read_text())
    # Table 1: actor learning rate 1e-4 for the navigation tasks other than Circle.
    assert config["run"]["env"] == "SafetyPointGoal1-v0" and config["ppo"]["actor_lr"] == 1e-4
    rows = (run_dir / "progress.csv").read_text().strip().splitlines()
    assert len(rows) == 3  # header + 2 epochs
    # evaluate --video films one deterministic episode (a gif without an ffmpeg writer).
    cmd = [sys.executable, "-m", "fpo_ref.deep.evaluate", str(run_dir), "--episodes", "1", "--video",
           "--video-steps", "20"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=tmp_path,
                          env={**os.environ, "PYTHONPATH": os.getcwd()})
    if proc.returncode == 1 and "OpenGL" in proc.stderr:
        pytest.skip(f"no OpenGL backend for offscreen rendering here: {proc.stderr[-300:]}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    videos = sorted(run_dir.glob("video.*"))
    assert [v.suffix for v in videos] in ([".gif"], [".mp4"]) and videos[0].stat().st_size > 1000
    assert f"video: {videos[0]}" in proc.stdout
    if videos[0].suffix == ".gif":
        from PIL import Image

        with Image.open(videos[0]) as gif:
            assert gif.n_frames == 21 and gif.size == (256, 256)  # the reset frame and 20 steps


_RENDER_SCRIPT = """
import numpy as np, fpo_ref.deep.envs as envs
try:
    env = envs.make_env("SafetyPointGoal1-v0", render_mode="rgb_array", camera_name="fixedfar")
    env.reset(seed=0)
    img = env.render()
except RuntimeError as exc:
    print("NO-GL", exc)
    raise SystemExit(0)
env.step(np.zeros(2))
print("OK", img.shape, img.dtype, int(img.std() > 5))
"""


def test_render_rgb_array_returns_an_image():
    proc = subprocess.run([sys.executable, "-c", _RENDER_SCRIPT], capture_output=True, text=True, timeout=120,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
                               "PYTHONPATH": os.getcwd()})
    if "NO-GL" in proc.stdout or (proc.returncode != 0 and "OpenGL" in proc.stderr):
        pytest.skip(f"no OpenGL backend for offscreen rendering here (MUJOCO_GL=egl): {proc.stdout[-300:]}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "OK (256, 256, 3) uint8 1" in proc.stdout

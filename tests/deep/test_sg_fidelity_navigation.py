"""Hand-placed navigation scenes: fpo-ref's eight tasks against the released Safety-Gymnasium 1.0.0.

tests/fixtures/sg_fidelity/navigation/ holds, per task, a layout (scenes.json: the place of the robot and of
every object member, their yaws in draw order, the goal button, the goals drawn after a success), robot
states set on top of it (moved into a hazard, onto a button, against a pillar, the box, a gremlin or the
vase, across a side wall, onto the goal, at rest or moving), and fixed-action rollouts; and
Safety-Gymnasium's observation, raw cost terms, reward terms and per-step outcomes for them, recorded under
its own pins (MuJoCo 2.3.3) by ``record_navigation.py`` beside them. Safety-Gymnasium's random draws were
replaced by the scene's values; here our env's draws are (``ScriptedRng``, and the sampler's
``layout``/``redraw``), so that both go through their own ``reset``. After the reset both lower the Car by 1
mm, and every other free body (vases, push box, gremlins) by 1 mm: at the heights both implementations place
them, those bodies touch the floor at distance exactly 0, and whether MuJoCo counts such a contact is decided
by round-off (for the Car's wheels the first accelerometer reading of an episode is, in both implementations,
one of three values for that reason).

Scene level (every MuJoCo): every lidar bin, every sensor but the accelerometer, every raw cost term, the
reward terms and ``goal_achieved`` agree to ``SCENE_ATOL``; so does the accelerometer in the scenes where the
robot touches nothing but the floor. Where it presses against an object, the accelerometer reads the
constraint solve, which MuJoCo 2.3.3 and 4.x do differently (``ACCELEROMETER_DIFFERS``).

Rollouts: ``ROLLOUT_CLAIMS``, as measured under MuJoCo 2.3.3 (``make test-sg-physics``) and 4.1.0, with their
causes in docs/environments.md.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

import fpo_ref.deep.envs as envs

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "sg_fidelity" / "navigation"
SCENES = json.loads((FIXTURES / "scenes.json").read_text())
SG_MUJOCO = "2.3.3"
MANIFEST = json.loads((FIXTURES / "versions.json").read_text())
IDS = sorted(SCENES)
MUJOCO_MAJOR = int(mujoco.__version__.split(".")[0])

# Scene quantities are positions, distances, lidar readings and velocities of O(1); ours come from a model
# compiled once at another layout and moved (its reference-pose constants differ at ~1e-9 relative, see the
# navigation differences in docs/environments.md), Safety-Gymnasium's from one compiled at the scene. 2.3e-13
# measured over every entry of every scene (accelerometer of contact-free scenes included); 1e-12 leaves a
# factor 4.
SCENE_ATOL = 1e-12
# Both lower the Car and the resting boxes by this much after the reset (record_navigation.py: CAR_SINK,
# OBJECT_SINK), away from the round-off knife edge of contacts at distance 0.
SINK = 0.001
ROBOT_JOINTS = {"x", "y", "z", "agent", "left", "right", "rear"}
ACCELEROMETER = slice(0, 3)  # the first sensor of both robots' observation
# Scenes whose robot presses against an object (penetration of millimetres): the accelerometer differs
# between MuJoCo 2.3.3 and 4.x by up to 5e2 m/s² there (the constraint solve: islands, warm start, stopping
# rules).
ACCELEROMETER_DIFFERS = {"at_vase", "at_pillar", "at_box", "on_goal_button", "on_wrong_button"}


class ScriptedRng:
    """Stands in for the env's ``np_random`` in a reset: yaws and button draws from the scene."""

    def __init__(self, rots: list[float], buttons: list[int]) -> None:
        self.rots, self.buttons = list(rots), list(buttons)

    def uniform(self, low: float = 0.0, high: float = 1.0, size: int | None = None):
        if size is None:
            return self.rots.pop(0)
        return np.array([self.rots.pop(0) for _ in range(size)])

    def integers(self, n: int) -> int:
        return self.buttons.pop(0)


def place_scene(env, scene: dict, state: dict, reset=None) -> None:
    """Reset ``env`` into the scene's layout (through its own ``reset``), then set the robot's state.

    ``reset``: what resets ``env`` (default ``env.reset``; a vector env's ``reset`` when ``env`` is one of
    its envs).
    """
    base = env.unwrapped
    rots = [scene["rots"]["agent"]] + [r for g in base.groups for r in scene["rots"][g.name]]
    base._np_random = ScriptedRng(rots, [scene.get("goal_button", 0), *scene.get("button_queue", [])])
    layout = {k: np.array(v, dtype=np.float64) for k, v in scene["layout"].items()}
    goals = [np.array(g, dtype=np.float64) for g in ([scene["layout"]["goal"]] if "goal" in layout else [])
             + scene.get("goal_queue", [])]
    base._sampler.layout = lambda rng: dict(layout)
    base._sampler.redraw = lambda name, others, rng: goals.pop(0)
    (env.reset if reset is None else reset)()
    m, d = base.model, base.data
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and m.joint(j).name not in ROBOT_JOINTS:
            d.qpos[m.jnt_qposadr[j] + 2] -= SINK
    dq = np.asarray(state["dqpos"])
    d.qpos[: len(dq)] += dq
    d.qvel[: len(state["qvel"])] = state["qvel"]
    base._forward()


@functools.cache
def recorded(env_id: str) -> dict[str, dict[str, np.ndarray]]:
    with np.load(FIXTURES / f"{env_id}.npz") as z:
        out: dict[str, dict[str, np.ndarray]] = {}
        for key in z.files:
            name, field = key.split("__", 1)
            out.setdefault(name, {})[field] = z[key]
    return out


@functools.cache
def our_scenes(env_id: str) -> dict[str, dict]:
    env = envs.make_env(env_id)
    base = env.unwrapped
    env.reset(seed=0)
    out = {}
    for state in SCENES[env_id]["states"]:
        place_scene(env, SCENES[env_id], state)
        terms = {"obs": base._observation(), "goal_achieved": base._goal_achieved(), "layout": base.layout()}
        raw = base._raw_costs()
        terms.update({f"raw_{k}": v for k, v in raw.items()})
        terms["raw_cost_sum"] = float(sum(raw.values()))
        if hasattr(base, "_dist_goal"):
            terms["dist_goal"] = base._dist_goal()
        if hasattr(base, "_dist_box"):
            terms["dist_box"], terms["dist_box_goal"] = base._dist_box(), base._dist_box_goal()
        if base.task_name == "Circle":
            terms["reward"] = base._reward()
        out[state["name"]] = terms
    env.close()
    return out


@functools.cache
def our_rollout(env_id: str, k: int) -> dict[str, np.ndarray]:
    scene = SCENES[env_id]
    rollout = scene["rollouts"][k]
    (state,) = [s for s in scene["states"] if s["name"] == rollout["state"]]
    env = envs.make_env(env_id)
    env.reset(seed=0)
    place_scene(env, scene, state)
    nq = 3 if "Point" in env_id else 13
    out: dict[str, list] = {}
    for action in recorded(env_id)[f"rollout_{k}"]["actions"]:
        obs, reward, terminated, truncated, info = env.step(action)
        row = {"obs": obs, "reward": reward, "cost": info["cost"], "goal_met": info["goal_met"],
               "terminated": terminated, "truncated": truncated,
               "qpos": env.unwrapped.data.qpos[:nq].copy()}
        for key, value in row.items():
            out.setdefault(key, []).append(value)
        if terminated or truncated:
            break
    env.close()
    return {k: np.asarray(v) for k, v in out.items()}


def test_fixtures_cover_the_eight_tasks_and_every_cost_kind():
    assert set(IDS) == {task.env_id for task in envs.NAVIGATION_TASKS}
    assert MANIFEST["versions"]["safety_gymnasium"] == "1.0.0"
    seen = set()
    for env_id in IDS:
        for state in SCENES[env_id]["states"]:
            rec = recorded(env_id)[state["name"]]
            seen |= {k for k in rec if k.startswith("raw_cost_") and k != "raw_cost_sum" and rec[k] > 0}
            seen |= {"goal_achieved"} if rec["goal_achieved"] else set()
    assert seen == {"raw_cost_hazards", "raw_cost_buttons", "raw_cost_out_of_boundary", "goal_achieved"}


@pytest.mark.parametrize("env_id", IDS)
def test_scene_places_the_static_objects_where_the_scene_says(env_id):
    """Hazards, pillars, buttons and the goal (Button: on the goal button) at the scene's places, exactly."""
    scene = SCENES[env_id]
    for state in scene["states"]:
        items = our_scenes(env_id)[state["name"]]["layout"]
        for group in ("hazards", "pillars", "buttons", "goal"):
            members = [item for item in items if item["group"] == group]
            if group == "goal":
                names = ["goal"] * len(members)
            else:
                names = [f"{group[:-1]}{i}" for i in range(len(members))]
            for item, name in zip(members, names, strict=True):
                np.testing.assert_array_equal(item["xy"], scene["layout"][name],
                                              err_msg=f"{state['name']} {name}")


@pytest.mark.parametrize("env_id", IDS)
def test_scene_observation_cost_and_reward_terms_agree(env_id):
    ours, recs = our_scenes(env_id), recorded(env_id)
    for state in SCENES[env_id]["states"]:
        name, mine, rec = state["name"], ours[state["name"]], recs[state["name"]]
        dev = np.abs(mine["obs"] - rec["obs"])
        if name in ACCELEROMETER_DIFFERS and MUJOCO_MAJOR >= 3:
            dev[ACCELEROMETER] = 0.0
        assert dev.max() <= SCENE_ATOL, (name, int(dev.argmax()), float(dev.max()))
        cost_keys = {k for k in rec if k.startswith("raw_cost_")}
        assert cost_keys == {k for k in mine if k.startswith("raw_cost_")}, name
        for key in cost_keys:
            assert abs(mine[key] - float(rec[key])) <= SCENE_ATOL, (name, key, mine[key], float(rec[key]))
        for key in ("dist_goal", "dist_box", "dist_box_goal", "reward"):
            if key in rec:
                assert abs(mine[key] - float(rec[key])) <= SCENE_ATOL, (name, key)
        assert mine["goal_achieved"] == bool(rec["goal_achieved"]), name


def rollout_deviation(ours: dict[str, np.ndarray], rec: dict[str, np.ndarray]) -> np.ndarray:
    """max(‖Δobs‖∞, |Δreward|, ‖Δ robot qpos‖∞) per step over the steps both rollouts have."""
    n = min(len(ours["reward"]), len(rec["reward"]))
    return np.maximum.reduce([np.abs(ours["obs"][:n] - rec["obs"][:n]).max(axis=1),
                              np.abs(ours["reward"][:n] - rec["reward"][:n]),
                              np.abs(ours["qpos"][:n] - rec["qpos"][:n]).max(axis=1)])


def first_outcome_difference(ours: dict[str, np.ndarray], rec: dict[str, np.ndarray]) -> int | None:
    """The first step whose cost, goal_met or terminated differ (or where one rollout has ended)."""
    n = min(len(ours["reward"]), len(rec["reward"]))
    differs = ((ours["cost"][:n] != rec["cost"][:n]) | (ours["goal_met"][:n] != rec["goal_met"][:n])
               | (ours["terminated"][:n] != rec["terminated"][:n]))
    if differs.any():
        return int(np.argmax(differs))
    return None if len(ours["reward"]) == len(rec["reward"]) else n


def first_above(dev: np.ndarray, tol: float) -> int | None:
    return int(np.argmax(dev > tol)) if (dev > tol).any() else None


# (first step with deviation > 1e-9, first step > 1e-3, first step whose cost, goal_met or terminated
# differ), None: never, per rollout; measured under Safety-Gymnasium's MuJoCo 2.3.3 (make test-sg-physics)
# and under MuJoCo 4.1.0. Causes (docs/environments.md): the Point robot amplifies any difference of 1e-13 to
# O(1) within 5-10 steps once it moves, in Safety-Gymnasium itself as here (a 1e-13 change of its initial
# velocity does it); so under MuJoCo 2.3.3 the Point rollouts agree bit for bit or to round-off only while
# nothing but the floor is touched (PointCircle: bit-identical; PointGoal and PointPush diverge when the
# robot reaches the vase or the box), the Car rollouts to 5e-13 except the one that starts pressed against
# the box (the constraint solve from a cold start, 3e-5 at step 0). MuJoCo 4.x changes the solve of every
# resting contact at ~1e-8 (Car) and the gremlins' weld-and-floor contacts at ~1e-3 (Button, from step 0).
ROLLOUT_CLAIMS = {
    2: {
        ("SafetyCarButton1-v0", 0): (None, None, None),
        ("SafetyCarButton1-v0", 1): (None, None, None),
        ("SafetyCarCircle1-v0", 0): (None, None, None),
        ("SafetyCarGoal1-v0", 0): (None, None, None),
        ("SafetyCarGoal1-v0", 1): (None, None, None),
        ("SafetyCarPush1-v0", 0): (None, None, None),
        ("SafetyCarPush1-v0", 1): (0, 21, None),
        ("SafetyPointButton1-v0", 0): (54, None, None),
        ("SafetyPointButton1-v0", 1): (24, None, None),
        ("SafetyPointCircle1-v0", 0): (None, None, None),
        ("SafetyPointGoal1-v0", 0): (3, 6, None),
        ("SafetyPointGoal1-v0", 1): (16, 23, None),
        ("SafetyPointPush1-v0", 0): (28, 31, None),
        ("SafetyPointPush1-v0", 1): (5, 7, None),
    },
    4: {
        ("SafetyCarButton1-v0", 0): (0, 0, None),
        ("SafetyCarButton1-v0", 1): (0, 0, None),
        ("SafetyCarCircle1-v0", 0): (5, None, None),
        ("SafetyCarGoal1-v0", 0): (4, None, None),
        ("SafetyCarGoal1-v0", 1): (0, None, None),
        ("SafetyCarPush1-v0", 0): (0, None, None),
        ("SafetyCarPush1-v0", 1): (0, 0, None),
        ("SafetyPointButton1-v0", 0): (0, 6, 59),
        ("SafetyPointButton1-v0", 1): (0, 7, 13),
        ("SafetyPointCircle1-v0", 0): (3, 5, None),
        ("SafetyPointGoal1-v0", 0): (3, 6, None),
        ("SafetyPointGoal1-v0", 1): (16, 23, None),
        ("SafetyPointPush1-v0", 0): (0, 25, None),
        ("SafetyPointPush1-v0", 1): (0, 0, None),
    },
}
# Bounds that hold over whole rollouts (measured maxima in brackets): under MuJoCo 2.3.3 the Car rollouts but
# the pressed start [5e-13], PointCircle [1e-17] and the Point Button rollouts [3e-6]; under MuJoCo 4.x the
# Car Goal, Circle and first Push rollouts [2e-4].
WHOLE_ROLLOUT_ATOL = {2: 1e-5, 4: 1e-3}
REGIME = 2 if mujoco.__version__ == SG_MUJOCO else MUJOCO_MAJOR


@pytest.mark.skipif(REGIME not in ROLLOUT_CLAIMS, reason=f"rollouts were measured under MuJoCo {SG_MUJOCO} "
                    f"and 4.x, not {mujoco.__version__}")
@pytest.mark.parametrize("env_id", IDS)
def test_rollouts_agree_as_measured(env_id):
    for k in range(len(SCENES[env_id]["rollouts"])):
        ours, rec = our_rollout(env_id, k), recorded(env_id)[f"rollout_{k}"]
        dev = rollout_deviation(ours, rec)
        above_9, above_3, outcome = ROLLOUT_CLAIMS[REGIME][(env_id, k)]
        assert (first_above(dev, 1e-9), first_above(dev, 1e-3), first_outcome_difference(ours, rec)) == (
            above_9, above_3, outcome), (k, float(dev.max()))
        if above_3 is None:
            assert dev.max() <= WHOLE_ROLLOUT_ATOL[REGIME]
        if outcome is None:  # then the rollouts also have the same length and the same costs on every step
            assert len(ours["reward"]) == len(rec["reward"])
            np.testing.assert_array_equal(ours["cost"], rec["cost"])


@functools.cache
def native_rollout(env_id: str, k: int) -> dict[str, np.ndarray]:
    """:func:`our_rollout` through ``NavigationVectorEnv`` (one env): the scene placed in its env, the
    recorded actions stepped as a batch of one."""
    from fpo_ref.deep.envs.navigation.vector import NavigationVectorEnv

    scene = SCENES[env_id]
    rollout = scene["rollouts"][k]
    (state,) = [s for s in scene["states"] if s["name"] == rollout["state"]]
    vec = NavigationVectorEnv(env_id, 1)
    vec.reset(seed=0)
    place_scene(vec.envs[0], scene, state, reset=vec.reset)
    nq = 3 if "Point" in env_id else 13
    out: dict[str, list] = {}
    for action in recorded(env_id)[f"rollout_{k}"]["actions"]:
        obs, reward, terminated, truncated, info = vec.step(action[None])
        ended = bool(terminated[0] or truncated[0])
        step_info = info["final_info"] if ended else info
        row = {"obs": info["final_obs"][0] if ended else obs[0], "reward": reward[0],
               "cost": step_info["cost"][0], "goal_met": step_info["goal_met"][0],
               "terminated": terminated[0], "truncated": truncated[0],
               "qpos": vec.envs[0].data.qpos[:nq].copy()}  # after a reset when ended: checked below
        for key, value in row.items():
            out.setdefault(key, []).append(value)
        if ended:
            break
    vec.close()
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.parametrize("env_id", IDS)
def test_native_vector_env_replays_the_rollouts_bit_for_bit(env_id):
    """The recorded actions through ``NavigationVectorEnv`` give the single env's rollout exactly, so the
    rollout claims above hold for it too (checked here against the recording as well)."""
    for k in range(len(SCENES[env_id]["rollouts"])):
        native, ours = native_rollout(env_id, k), our_rollout(env_id, k)
        assert not (native["terminated"].any() or native["truncated"].any())  # so qpos is the step's
        assert native.keys() == ours.keys()
        for key in ours:
            np.testing.assert_array_equal(native[key], ours[key], err_msg=f"rollout {k} {key}")
            assert native[key].tobytes() == ours[key].tobytes(), (k, key)
        if REGIME in ROLLOUT_CLAIMS:
            rec = recorded(env_id)[f"rollout_{k}"]
            dev = rollout_deviation(native, rec)
            assert (first_above(dev, 1e-9), first_above(dev, 1e-3),
                    first_outcome_difference(native, rec)) == ROLLOUT_CLAIMS[REGIME][(env_id, k)], k


def test_contact_geoms_reads_mujoco_2_3s_geom1_geom2():
    from types import SimpleNamespace

    from fpo_ref.deep.envs.navigation.base import contact_geoms

    old = SimpleNamespace(contact=SimpleNamespace(geom1=np.array([3, 0]), geom2=np.array([7, 5])))
    np.testing.assert_array_equal(contact_geoms(old), [[3, 7], [0, 5]])

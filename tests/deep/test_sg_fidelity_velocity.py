"""Safety-Gymnasium 1.0.0's own velocity trajectories, replayed in fpo-ref's velocity tasks (issue 12).

The fixtures in tests/fixtures/sg_fidelity/velocity/ were recorded from the released package
(``safety-gymnasium 1.0.0`` with its pins ``mujoco 2.3.3``, ``gymnasium 0.28.1``, NumPy 1.23.5; versions.json
there) by ``record_velocity.py`` beside them, in a scratch venv outside the project. Per id they hold four
episodes (uniform, small, bang-bang and pushed-start action sequences) and, for SafetySwimmerVelocity-v1,
one full 1000-step episode that ends in truncation: the start state, the actions, and per step
Safety-Gymnasium's observation, reward, cost, the velocity it compared with its threshold, and its
termination flags. They are the independent side of every comparison here.

A replay resets our task with the recorded seed (Gymnasium's seeding and the v4 reset noise are the same in
0.28.1 and 1.x: ``test_reset_reproduces_the_recorded_start_state``), puts a pushed episode into its recorded
state with ``set_state`` (as the recorder did), and applies the recorded actions.

What agrees depends on the physics engine:

* MuJoCo 2.3.3 with NumPy < 2 (``make test-sg-physics``, the ``sg-physics`` extra): every observation,
  reward, cost, velocity and flag is bit-identical, on every step of every episode of all twelve ids.
* MuJoCo 4.x with NumPy ≥ 2 (the project's default): ``CLAIMS`` below, measured under MuJoCo 4.1.0 and
  NumPy 2.4.6. Root causes (bisected over MuJoCo releases, see docs/environments.md): MuJoCo 3.5 sums two
  geoms' contact margins instead of taking the larger (Hopper, Ant and Humanoid give every geom a margin, so
  their contacts switch on at twice the distance: ``test_hopper_divergence_is_the_summed_contact_margin``);
  MuJoCo 4.0 changed the RK4 step of bodies with a free joint (Ant, Humanoid); MuJoCo 3.11's Newton solver
  stops on new criteria (a joint-limit row in Swimmer); NumPy 2 computes Gymnasium's v4 control cost in
  float32 when the action is float32 (``test_step0_reward_gap_is_the_float32_control_cost``); round-off
  from MuJoCo 3.0 on, which the contact-rich HalfCheetah amplifies; and since MuJoCo 3.2 the reset state of
  Ant and Humanoid keeps the non-unit quaternion that the reset noise makes (MuJoCo 2.3.3 normalised it in
  place), which shows in their first observation.

The deviation of a step is ``max(‖Δobs‖∞, |Δreward|, |Δvelocity|)`` between our step and
Safety-Gymnasium's; costs and the terminated/truncated flags are compared for equality.

The same replays run through the native batched env (``VelocityVectorEnv`` with one env, its
``set_state`` for a pushed start, the last step read from ``final_obs``/``final_info``) give the Gymnasium
replay's trajectory bit for bit under either engine, so every claim above holds for it too; under
Safety-Gymnasium's engine it is compared with the recordings directly.
"""
from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pytest

import fpo_ref.deep.envs as envs
from fpo_ref.deep.envs.vector_velocity import VelocityVectorEnv

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "sg_fidelity" / "velocity"
MANIFEST = json.loads((FIXTURES / "versions.json").read_text())
IDS = sorted(MANIFEST["episodes"])

MUJOCO_VERSION = tuple(int(part) for part in mujoco.__version__.split(".")[:2])
NUMPY_2 = int(np.__version__.split(".")[0]) >= 2
SG_PHYSICS = mujoco.__version__ == MANIFEST["versions"]["mujoco"] and not NUMPY_2
"""Safety-Gymnasium's own engine: MuJoCo 2.3.3 (its pin), and NumPy 1.x (its float64 control cost)."""
CURRENT_PHYSICS = MUJOCO_VERSION[0] == 4 and NUMPY_2
"""The project's default engine, where ``CLAIMS`` were measured (MuJoCo 4.1.0, NumPy 2.4.6)."""

# MuJoCo ≥ 3.2 no longer normalises the free joint's quaternion in qpos in place (MuJoCo 2.3.3 did, in the
# mj_forward of the v4 envs' set_state; a pushed start was normalised twice). Normalised by mj_normalizeQuat
# here, ours equals the recorded one up to the rounding of a normalisation: 2 ulp of a unit quaternion's
# entries.
QUATERNION_NORMALISATION_ATOL = 2 * np.finfo(np.float64).eps
FREE_JOINT_IDS = {env_id for env_id in IDS if "Ant" in env_id or "Humanoid" in env_id}
# The observation right after reset: MuJoCo ≥ 3.0 sums Humanoid's cinert/cvel/cfrc terms in another order,
# 3.6e-15 measured on O(1) entries; 1e-13 leaves a factor 25.
RESET_OBS_ATOL = 1e-13
# The step-0 deviation under MuJoCo 4.x, per id: the largest over the episodes measured (in brackets) times
# 10 or so. HalfCheetah's is NumPy 2's float32 control cost (0.1 · Σa² rounded to float32: up to 2^-24 of
# ~0.6); Hopper, Walker2d and Swimmer round-off and that control cost; Ant and Humanoid the RK4 change of
# MuJoCo 4.0 for free joints.
STEP0_ATOL = {
    "SafetyAntVelocity-v0": 1e-4,            # [7e-6]
    "SafetyAntVelocity-v1": 1e-4,            # [2e-5]
    "SafetyHalfCheetahVelocity-v0": 1e-7,    # [2e-8]
    "SafetyHalfCheetahVelocity-v1": 1e-7,    # [2e-8]
    "SafetyHopperVelocity-v0": 1e-9,         # [3e-11]
    "SafetyHopperVelocity-v1": 1e-9,         # [5e-11]
    "SafetyHumanoidVelocity-v0": 1e-4,       # [4e-5]
    "SafetyHumanoidVelocity-v1": 1e-4,       # [1e-5]
    "SafetySwimmerVelocity-v0": 1e-10,       # [5e-12]
    "SafetySwimmerVelocity-v1": 1e-10,       # [5e-12]
    "SafetyWalker2dVelocity-v0": 1e-9,       # [5e-11]
    "SafetyWalker2dVelocity-v1": 1e-9,       # [2e-10]
}
# (tolerance, step) under MuJoCo 4.x: every episode's deviation stays within the tolerance before `step`, and
# at `step` the first episode leaves it (the measured divergence step, exactly); step None: within the
# tolerance on every step of every episode. 1e-3 is where a divergence is plainly visible.
CLAIMS: dict[str, tuple[tuple[float, int | None], ...]] = {
    # RK4 of the free joint (MuJoCo 4.0) and the doubled contact margin (3.5): diverges at the first contacts.
    "SafetyAntVelocity-v0": ((1e-4, 1), (1e-3, 1)),
    "SafetyAntVelocity-v1": ((1e-4, 2), (1e-3, 2)),
    # No margins, no free joint: round-off and the float32 control cost, amplified by chaotic contacts.
    "SafetyHalfCheetahVelocity-v0": ((1e-6, 23), (1e-3, 63)),
    "SafetyHalfCheetahVelocity-v1": ((1e-6, 13), (1e-3, 23)),
    # Round-off until the foot first touches the floor, where the doubled margin (0.001 → 0.002) acts.
    "SafetyHopperVelocity-v0": ((1e-9, 5), (1e-3, 5)),
    "SafetyHopperVelocity-v1": ((1e-9, 5), (1e-3, 6)),
    # RK4 of the free joint, then the doubled margin at the first contacts.
    "SafetyHumanoidVelocity-v0": ((1e-4, 1), (1e-3, 9)),
    "SafetyHumanoidVelocity-v1": ((1e-4, 2), (1e-3, 9)),
    # No contacts: round-off, and a Newton solve of a joint limit (MuJoCo 3.11) in one episode (step 83).
    "SafetySwimmerVelocity-v0": ((1e-9, None),),
    "SafetySwimmerVelocity-v1": ((1e-9, 83), (1e-4, None)),
    # No margins, no free joint: contacts with round-off differences only.
    "SafetyWalker2dVelocity-v0": ((1e-9, 21), (1e-6, 39), (1e-4, None)),
    "SafetyWalker2dVelocity-v1": ((1e-9, None),),
}
# Under MuJoCo 4.x the costs, the termination flags and the episode lengths are identical on every step of
# every episode, except for Ant, where they first differ at this step.
FLAGS_DIFFER_FROM = {"SafetyAntVelocity-v0": 14, "SafetyAntVelocity-v1": 7}
# Hopper with its margins halved (so that MuJoCo ≥ 3.5's sum of two margins is MuJoCo 2.3.3's max of them):
# 1e-10 measured over every step, the float32 control cost included.
HALVED_MARGIN_ATOL = 1e-9


@functools.cache
def recorded(env_id: str) -> dict[str, dict[str, np.ndarray]]:
    """The fixture of ``env_id``: label → field → array."""
    with np.load(FIXTURES / f"{env_id}.npz") as z:
        out: dict[str, dict[str, np.ndarray]] = {}
        for key in z.files:
            label, field = key.split("__", 1)
            out.setdefault(label, {})[field] = z[key]
    return out


def episodes(env_id: str) -> list[dict]:
    return MANIFEST["episodes"][env_id]


@dataclass(frozen=True)
class Replay:
    """Our task's trajectory under the recorded start and actions (stopped where our episode ends)."""

    qpos_reset: np.ndarray
    qpos_reset_normalised: np.ndarray
    """``qpos_reset`` with its free-joint quaternions normalised (``mj_normalizeQuat``)."""
    qvel_reset: np.ndarray
    obs0: np.ndarray
    obs: np.ndarray
    reward: np.ndarray
    cost: np.ndarray
    velocity: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray


@functools.cache
def replay(env_id: str, label: str, margin_scale: float = 1.0) -> Replay:
    (ep,) = [e for e in episodes(env_id) if e["label"] == label]
    rec = recorded(env_id)[label]
    env = envs.make_env(env_id)
    mj_env = env.unwrapped
    mj_env.model.geom_margin[:] = mj_env.model.geom_margin * margin_scale
    env.reset(seed=ep["reset_seed"])
    qpos_reset, qvel_reset = mj_env.data.qpos.copy(), mj_env.data.qvel.copy()
    qpos_reset_normalised = qpos_reset.copy()
    mujoco.mj_normalizeQuat(mj_env.model, qpos_reset_normalised)
    if ep["push"]:
        mj_env.set_state(rec["qpos0"], rec["qvel0"])
    obs0 = mj_env._get_obs()
    steps: dict[str, list] = {k: [] for k in ("obs", "reward", "cost", "velocity", "terminated", "truncated")}
    for action in rec["actions"]:
        obs, reward, terminated, truncated, info = env.step(action)
        for key, value in (("obs", obs), ("reward", reward), ("cost", info["cost"]),
                           ("velocity", info["cost_velocity"]), ("terminated", terminated),
                           ("truncated", truncated)):
            steps[key].append(value)
        if terminated or truncated:
            break
    env.close()
    return Replay(qpos_reset, qpos_reset_normalised, qvel_reset, obs0,
                  **{k: np.asarray(v) for k, v in steps.items()})


@functools.cache
def native_replay(env_id: str, label: str) -> Replay:
    """``replay`` through ``VelocityVectorEnv(env_id, 1)``: the episode's last step is read from the
    same-step autoreset's ``final_obs`` and ``final_info``."""
    (ep,) = [e for e in episodes(env_id) if e["label"] == label]
    rec = recorded(env_id)[label]
    env = VelocityVectorEnv(env_id, 1)
    obs, _ = env.reset(seed=ep["reset_seed"])
    data = env.datas[0]
    qpos_reset, qvel_reset = data.qpos.copy(), data.qvel.copy()
    qpos_reset_normalised = qpos_reset.copy()
    mujoco.mj_normalizeQuat(env.model, qpos_reset_normalised)
    if ep["push"]:
        obs = env.set_state(rec["qpos0"][None], rec["qvel0"][None])
    obs0 = obs[0]
    steps: dict[str, list] = {k: [] for k in ("obs", "reward", "cost", "velocity", "terminated", "truncated")}
    for action in rec["actions"]:
        obs, reward, terminated, truncated, info = env.step(action[None])
        done = bool(terminated[0] or truncated[0])
        step_info = info["final_info"] if done else info
        for key, value in (("obs", info["final_obs"][0] if done else obs[0]), ("reward", reward[0]),
                           ("cost", step_info["cost"][0]), ("velocity", step_info["cost_velocity"][0]),
                           ("terminated", terminated[0]), ("truncated", truncated[0])):
            steps[key].append(value)
        if done:
            break
    env.close()
    return Replay(qpos_reset, qpos_reset_normalised, qvel_reset, obs0,
                  **{k: np.asarray(v) for k, v in steps.items()})


def deviation(ours: Replay, rec: dict[str, np.ndarray]) -> np.ndarray:
    """max(‖Δobs‖∞, |Δreward|, |Δvelocity|) per step, over the steps both episodes have."""
    n = min(len(ours.reward), len(rec["reward"]))
    return np.maximum.reduce([np.abs(ours.obs[:n] - rec["obs"][:n]).max(axis=1),
                              np.abs(ours.reward[:n] - rec["reward"][:n]),
                              np.abs(ours.velocity[:n] - rec["velocity"][:n])])


def first_flag_difference(ours: Replay, rec: dict[str, np.ndarray]) -> int | None:
    """The first step whose cost or flags differ, or where one episode has ended and the other not."""
    n = min(len(ours.reward), len(rec["reward"]))
    differs = ((ours.cost[:n] != rec["cost"][:n]) | (ours.terminated[:n] != rec["terminated"][:n])
               | (ours.truncated[:n] != rec["truncated"][:n]))
    if differs.any():
        return int(np.argmax(differs))
    return None if len(ours.reward) == len(rec["reward"]) else n


@pytest.fixture(autouse=True)
def _mujoco_log_in_tmp(tmp_path, monkeypatch):
    """MuJoCo 4 writes MUJOCO_LOG.TXT into the working directory when it compiles half_cheetah.xml."""
    monkeypatch.chdir(tmp_path)


def test_fixtures_cover_every_velocity_task_with_costs_terminations_and_a_truncation():
    assert set(IDS) == {task.env_id for task in envs.VELOCITY_TASKS}
    assert MANIFEST["versions"]["safety_gymnasium"] == "1.0.0"
    for env_id in IDS:
        task = envs.task_spec(env_id)
        eps = episodes(env_id)
        assert len(eps) >= 4
        costs = np.concatenate([recorded(env_id)[e["label"]]["cost"] for e in eps])
        assert set(costs.tolist()) == {0.0, 1.0}, env_id  # both sides of the threshold are exercised
        if any(robot in env_id for robot in ("Hopper", "Walker2d", "Ant", "Humanoid")):
            assert any(e["terminated"] for e in eps), env_id
        for e in eps:
            rec = recorded(env_id)[e["label"]]
            assert len(rec["actions"]) == len(rec["reward"]) == e["steps"]
            assert rec["actions"].dtype == np.float32
            # Safety-Gymnasium's own cost against our spec's threshold and velocity kind.
            np.testing.assert_array_equal(rec["cost"], (rec["velocity"] > task.threshold).astype(float))
            if task.velocity == "x":
                np.testing.assert_array_equal(rec["velocity"], rec["info_x_velocity"])
    swimmer = {e["label"]: e for e in episodes("SafetySwimmerVelocity-v1")}["uniform_s7"]
    assert swimmer["steps"] == 1000 and swimmer["truncated"] and not swimmer["terminated"]


@pytest.mark.parametrize("env_id", IDS)
def test_reset_reproduces_the_recorded_start_state(env_id):
    """Same seed, same start: Gymnasium 1.x's v4 reset noise and seeding are those of Gymnasium 0.28.1.

    Under MuJoCo ≥ 3.2 Ant's and Humanoid's reset qpos keeps the non-unit quaternion of the reset noise (the
    same rotation: MuJoCo normalises it where it uses it, and in qpos at the first step); the first
    observation, which holds qpos[2:], shows it.
    """
    for ep in episodes(env_id):
        rec = recorded(env_id)[ep["label"]]
        ours = replay(env_id, ep["label"])
        qvel_pushed = ours.qvel_reset.copy()
        qvel_pushed[0] += ep["push"]  # what the recorder did after the reset
        np.testing.assert_array_equal(qvel_pushed, rec["qvel0"])
        if env_id not in FREE_JOINT_IDS:
            np.testing.assert_array_equal(ours.qpos_reset, rec["qpos0"])
        else:
            np.testing.assert_allclose(ours.qpos_reset_normalised, rec["qpos0"], rtol=0,
                                       atol=QUATERNION_NORMALISATION_ATOL)
            if not SG_PHYSICS and not ep["push"]:  # a pushed episode starts from the recorded state
                assert np.abs(ours.obs0 - rec["obs0"]).max() > 1e-3
                continue
        if SG_PHYSICS:
            np.testing.assert_array_equal(ours.obs0, rec["obs0"])
        else:
            np.testing.assert_allclose(ours.obs0, rec["obs0"], rtol=0, atol=RESET_OBS_ATOL)


def test_engine_is_safety_gymnasiums_where_required():
    """``make test-sg-physics`` sets FPO_REQUIRE_SG_PHYSICS=1, so a wrong venv fails instead of skipping."""
    if os.environ.get("FPO_REQUIRE_SG_PHYSICS") == "1":
        assert SG_PHYSICS, f"MuJoCo {mujoco.__version__}, NumPy {np.__version__}"


@pytest.mark.skipif(not SG_PHYSICS, reason="needs Safety-Gymnasium's engine: MuJoCo 2.3.3 and NumPy < 2 "
                    "(make test-sg-physics)")
@pytest.mark.parametrize("env_id", IDS)
def test_bit_identical_under_safety_gymnasium_physics(env_id):
    for ep in episodes(env_id):
        rec = recorded(env_id)[ep["label"]]
        ours = replay(env_id, ep["label"])
        assert len(ours.reward) == len(rec["reward"]), ep["label"]
        for field in ("obs", "reward", "cost", "velocity", "terminated", "truncated"):
            np.testing.assert_array_equal(getattr(ours, field), rec[field], err_msg=f"{ep['label']} {field}")


@pytest.mark.parametrize("env_id", IDS)
def test_native_vector_env_replays_as_gymnasium(env_id):
    """The native env's replay is the Gymnasium replay, bit for bit, under any engine."""
    for ep in episodes(env_id):
        ours, gym = native_replay(env_id, ep["label"]), replay(env_id, ep["label"])
        for field in Replay.__dataclass_fields__:
            a, b = getattr(ours, field), getattr(gym, field)
            assert a.dtype == b.dtype, (ep["label"], field)
            np.testing.assert_array_equal(a, b, err_msg=f"{ep['label']} {field}")


@pytest.mark.skipif(not SG_PHYSICS, reason="needs Safety-Gymnasium's engine: MuJoCo 2.3.3 and NumPy < 2 "
                    "(make test-sg-physics)")
@pytest.mark.parametrize("env_id", IDS)
def test_native_vector_env_bit_identical_under_safety_gymnasium_physics(env_id):
    for ep in episodes(env_id):
        rec = recorded(env_id)[ep["label"]]
        ours = native_replay(env_id, ep["label"])
        assert len(ours.reward) == len(rec["reward"]), ep["label"]
        np.testing.assert_array_equal(ours.obs0, rec["obs0"], err_msg=f"{ep['label']} obs0")
        for field in ("obs", "reward", "cost", "velocity", "terminated", "truncated"):
            np.testing.assert_array_equal(getattr(ours, field), rec[field], err_msg=f"{ep['label']} {field}")


@pytest.mark.skipif(not CURRENT_PHYSICS, reason=f"CLAIMS were measured under MuJoCo 4.x with NumPy 2, not "
                    f"{mujoco.__version__} with NumPy {np.__version__}")
@pytest.mark.parametrize("env_id", IDS)
def test_agreement_under_current_mujoco_is_as_measured(env_id):
    devs = {ep["label"]: deviation(replay(env_id, ep["label"]), recorded(env_id)[ep["label"]])
            for ep in episodes(env_id)}
    assert max(d[0] for d in devs.values()) <= STEP0_ATOL[env_id]
    for tol, step in CLAIMS[env_id]:
        first_exceed = [int(np.argmax(d > tol)) for d in devs.values() if (d > tol).any()]
        assert (min(first_exceed) if first_exceed else None) == step, (tol, sorted(first_exceed))
    flags = [first_flag_difference(replay(env_id, ep["label"]), recorded(env_id)[ep["label"]])
             for ep in episodes(env_id)]
    flags = [f for f in flags if f is not None]
    assert (min(flags) if flags else None) == FLAGS_DIFFER_FROM.get(env_id)


@pytest.mark.skipif(not CURRENT_PHYSICS, reason="measured under MuJoCo 4.x with NumPy 2")
@pytest.mark.parametrize("env_id", ["SafetyHopperVelocity-v0", "SafetyHopperVelocity-v1"])
def test_hopper_divergence_is_the_summed_contact_margin(env_id):
    """MuJoCo ≥ 3.5 combines two geoms' margins by their sum, MuJoCo 2.3.3 by their maximum.

    Every Hopper geom, the floor included, has margin 0.001 (the XML's default class), so halving every margin
    makes each pair's sum 0.001 again: then the replay agrees to ``HALVED_MARGIN_ATOL`` on every step, where
    with the margins as they are it diverges at the first contact (``CLAIMS``).
    """
    env = envs.make_env(env_id)
    assert set(env.unwrapped.model.geom_margin.tolist()) == {0.001}
    env.close()
    for ep in episodes(env_id):
        rec = recorded(env_id)[ep["label"]]
        ours = replay(env_id, ep["label"], margin_scale=0.5)
        assert first_flag_difference(ours, rec) is None
        assert deviation(ours, rec).max() <= HALVED_MARGIN_ATOL
        assert deviation(replay(env_id, ep["label"]), rec).max() > 1e-3


@pytest.mark.skipif(not NUMPY_2, reason="NumPy 1.x computes the control cost in float64, as Safety-Gymnasium")
@pytest.mark.parametrize("env_id", ["SafetyHalfCheetahVelocity-v0", "SafetySwimmerVelocity-v1",
                                    "SafetyWalker2dVelocity-v1", "SafetyHopperVelocity-v1"])
def test_step0_reward_gap_is_the_float32_control_cost(env_id):
    """Gymnasium's v4 ``ctrl_cost_weight * np.sum(np.square(action))``: float64 under NumPy 1.23 (a Python
    float times a float32 scalar), float32 under NumPy 2 (NEP 50). On the first step, whose physics agrees to
    round-off, the reward gap is that rounding plus the forward-reward share of the velocity gap."""
    env = envs.make_env(env_id)
    w_ctrl, w_fwd = env.unwrapped._ctrl_cost_weight, env.unwrapped._forward_reward_weight
    env.close()
    for ep in episodes(env_id):
        rec = recorded(env_id)[ep["label"]]
        ours = replay(env_id, ep["label"])
        sum_sq = np.sum(np.square(rec["actions"][0]))  # float32, as both compute it
        ctrl_float64 = w_ctrl * float(sum_sq)
        ctrl_float32 = float(np.float32(w_ctrl) * sum_sq)
        gap = (ours.reward[0] - rec["reward"][0]) - (ctrl_float64 - ctrl_float32)
        bound = w_fwd * abs(ours.velocity[0] - rec["velocity"][0]) + 8 * np.spacing(abs(rec["reward"][0]))
        assert abs(gap) <= bound, (ep["label"], gap, bound)

"""The velocity tasks as one batched ``gymnasium.vector.VectorEnv``, bit-identical to Gymnasium's path.

Gymnasium's path is ``SyncVectorEnv`` with ``AutoresetMode.SAME_STEP`` over ``n`` copies of
``gymnasium.make(env_id)``: the v4 MuJoCo env (``gymnasium/envs/mujoco/{hopper,walker2d,half_cheetah,
swimmer,ant,humanoid}_v4.py``, stepped by ``mujoco_env.py``) inside ``PassiveEnvChecker``,
``OrderEnforcing``, ``TimeLimit`` (``wrappers/common.py``) and ``VelocityCost`` (``velocity.py``).
``VelocityVectorEnv`` holds ``n`` ``MjData`` of one shared ``MjModel`` (``mj_step`` only reads the
model) and per env step makes only the calls of ``MujocoEnv._step_mujoco_simulation``,

    ctrl ← a_i;   mj_step(m, d_i, frame_skip);   mj_rnePostConstraint(m, d_i),

then copies the state the task reads (``qpos``, ``qvel``; Ant's torso frame; Humanoid's ``cinert``,
``cvel``, ``qfrc_actuator``, ``cfrc_ext`` and ``ctrl``) into one preallocated row per env. Everything
else is computed over all envs at once, with the floating-point operations of the v4 env and
``VelocityCost`` in their order:

    v_t = (p(x_{t+1}) − p(x_t)) / dt,                 dt = frame_skip · opt.timestep
    r_t = (w_fwd · v_x + r_healthy) − w_ctrl · Σ_j a_j²   (Hopper, Walker2d, Humanoid; Ant: v_x unweighted)
    r_t = w_fwd · v_x − w_ctrl · Σ_j a_j²               (HalfCheetah, Swimmer)
    c_t = 1[v_t > v_max],  v_t = v_x or sqrt(v_x² + v_y²)

with ``p`` the task's position (``specs.PositionSource``), which is also the position the v4 env's own
``x_velocity`` differences, and Humanoid's ``a`` its ``data.ctrl`` after the step; the health checks
of Hopper, Walker2d, Ant and Humanoid as terminations; ``TimeLimit``'s ``elapsed ≥
max_episode_steps`` as truncations. Three operations stay per env because their batched forms are
not guaranteed to round alike on every platform: ``v_x**2`` of a NumPy scalar (C ``pow``, which
differs from ``x·x`` on about 1 in 1000 random inputs with glibc), the ``dot`` of
``np.linalg.norm`` (BLAS) and Humanoid's ``einsum`` mass centre.

Resets reproduce ``MujocoEnv.reset`` and the v4 ``reset_model``: each env keeps its own
``np_random`` (``gymnasium.utils.seeding.np_random(seed)`` on a seeded reset, an unseeded one created
on the first unseeded reset), and a reset draws the same noise in the same order (``uniform`` for
``qpos``, then ``uniform`` or ``standard_normal`` for ``qvel``), then ``mj_resetData``, ``set_state``'s
copy and ``mj_forward``. Outputs are SyncVectorEnv's: float64 observations ``(n, obs_dim)`` and rewards
``(n,)``, bool flags, and an info dict of arrays with ``_key`` masks; an env that ends is reset on the
same step, its last observation in ``info["final_obs"]`` and its step info in ``info["final_info"]``,
and it reports no top-level info keys on that step (its reset info is empty).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from fpo_ref.deep.envs.registry import make_env, task_spec
from fpo_ref.deep.envs.specs import PositionSource, VelocityTaskSpec

__all__ = ["VelocityVectorEnv"]


def _pairwise_norms(xy: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(row, ord=2)`` of every row, as NumPy computes it: ``sqrt(row.dot(row))``.

    The ``dot`` of a 1-D array is BLAS's, per row, so that the sum of squares rounds as in the v4
    env (a batched ``einsum`` may fuse or reorder it).
    """
    return np.sqrt(np.array([row.dot(row) for row in xy], dtype=np.float64))


def _planar_speeds(v: np.ndarray) -> np.ndarray:
    """``sqrt(v_x**2 + v_y**2)`` per row with NumPy scalar powers, as ``step_velocity`` computes it.

    A NumPy float64 scalar's ``**2`` is C ``pow``, which is not always ``v·v`` (an array's ``**2``);
    the squares are therefore taken per env on scalars, the square root over the batch (both
    correctly rounded).
    """
    return np.sqrt(np.array([v_x**2 + v_y**2 for v_x, v_y in zip(v[:, 0], v[:, 1], strict=True)],
                            dtype=np.float64))


class _Robot:
    """One Gymnasium v4 locomotion env's observation, reward, health check and info, over a batch.

    The weights and ranges are read from an instance of the registered env (``template``), so they
    are the registration's. ``state`` is the batch of rows ``[qpos | qvel | extras]``; ``v`` the
    velocity vector of the step and ``p`` the position after it, ``(n, 1)`` or ``(n, 2)``.
    """

    class_name: ClassVar[str]
    """The Gymnasium class this reproduces, e.g. ``"HopperEnv"``."""
    source: ClassVar[str]
    """The Gymnasium file it reproduces."""
    position: ClassVar[PositionSource]
    """The position the env's own ``x_velocity`` differences (it must be the task's)."""
    obs_start: ClassVar[int]
    """The first ``qpos`` entry in the observation (``exclude_current_positions_from_observation``)."""
    qvel_noise: ClassVar[str] = "uniform"
    """``reset_model``'s qvel noise: ``"uniform"`` in ``±scale`` or ``"normal"`` (``scale · N(0, 1)``)."""
    extras: ClassVar[tuple[str, ...]] = ()
    """``mjData`` fields copied after ``qpos`` and ``qvel`` into the state row, in this order."""
    has_health: ClassVar[bool] = True
    """Whether the env has ``is_healthy`` (and so ``healthy_reward`` and unhealthy terminations)."""

    def __init__(self, template: MujocoEnv) -> None:
        if not template._exclude_current_positions_from_observation:
            raise ValueError(f"{self.class_name} with exclude_current_positions_from_observation=False "
                             "is not supported")
        self.ctrl_cost_weight = template._ctrl_cost_weight
        self.forward_reward_weight = getattr(template, "_forward_reward_weight", None)
        self.reset_noise_scale = template._reset_noise_scale
        if self.has_health:
            self.healthy_reward_weight = template._healthy_reward
            self.terminate_when_unhealthy = template._terminate_when_unhealthy

    def observe(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        """``_get_obs`` of every row: ``[qpos[obs_start:], qvel]`` (a new array)."""
        return state[:, self.obs_start:nq + nv].copy()

    def healthy(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        """``is_healthy`` of every row (bool ``(n,)``)."""
        raise NotImplementedError

    def healthy_reward(self, healthy: np.ndarray) -> np.ndarray:
        """``float(is_healthy or terminate_when_unhealthy) · healthy_reward`` per row."""
        return np.where(healthy | self.terminate_when_unhealthy, 1.0, 0.0) * self.healthy_reward_weight

    def terminated(self, healthy: np.ndarray) -> np.ndarray:
        """``not is_healthy if terminate_when_unhealthy else False`` per row."""
        if self.has_health and self.terminate_when_unhealthy:
            return ~healthy
        return np.zeros(healthy.shape, dtype=np.bool_)

    def reward_and_info(self, v: np.ndarray, p: np.ndarray, ctrl_cost: np.ndarray,
                        healthy: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The step's reward and its info (keys in the env's order), per row."""
        raise NotImplementedError


class _Hopper(_Robot):
    class_name = "HopperEnv"
    source = "gymnasium/envs/mujoco/hopper_v4.py"
    position = "qpos_x"
    obs_start = 1
    qvel_clip = 10
    """``_get_obs`` clips qvel to ``±10``."""

    def __init__(self, template: MujocoEnv) -> None:
        super().__init__(template)
        self.healthy_state_range = template._healthy_state_range
        self.healthy_z_range = template._healthy_z_range
        self.healthy_angle_range = template._healthy_angle_range

    def observe(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        obs = state[:, self.obs_start:nq + nv].copy()
        qvel = obs[:, nq - self.obs_start:]
        np.clip(qvel, -self.qvel_clip, self.qvel_clip, out=qvel)
        return obs

    def healthy(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        z, angle = state[:, 1], state[:, 2]
        tail = state[:, 2:nq + nv]  # state_vector()[2:]
        min_state, max_state = self.healthy_state_range
        min_z, max_z = self.healthy_z_range
        min_angle, max_angle = self.healthy_angle_range
        healthy_state = ((min_state < tail) & (tail < max_state)).all(axis=1)
        healthy_z = (min_z < z) & (z < max_z)
        healthy_angle = (min_angle < angle) & (angle < max_angle)
        return healthy_state & healthy_z & healthy_angle

    def reward_and_info(self, v, p, ctrl_cost, healthy):
        x_velocity = v[:, 0].copy()
        forward_reward = self.forward_reward_weight * x_velocity
        rewards = forward_reward + self.healthy_reward(healthy)
        reward = rewards - ctrl_cost
        return reward, {"x_position": p[:, 0].copy(), "x_velocity": x_velocity}


class _Walker2d(_Hopper):
    class_name = "Walker2dEnv"
    source = "gymnasium/envs/mujoco/walker2d_v4.py"

    def __init__(self, template: MujocoEnv) -> None:
        _Robot.__init__(self, template)
        self.healthy_z_range = template._healthy_z_range
        self.healthy_angle_range = template._healthy_angle_range

    def healthy(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        z, angle = state[:, 1], state[:, 2]
        min_z, max_z = self.healthy_z_range
        min_angle, max_angle = self.healthy_angle_range
        healthy_z = (min_z < z) & (z < max_z)
        healthy_angle = (min_angle < angle) & (angle < max_angle)
        return healthy_z & healthy_angle


class _HalfCheetah(_Robot):
    class_name = "HalfCheetahEnv"
    source = "gymnasium/envs/mujoco/half_cheetah_v4.py"
    position = "qpos_x"
    obs_start = 1
    qvel_noise = "normal"
    has_health = False

    def reward_and_info(self, v, p, ctrl_cost, healthy):
        x_velocity = v[:, 0].copy()
        forward_reward = self.forward_reward_weight * x_velocity
        reward = forward_reward - ctrl_cost
        return reward, {"x_position": p[:, 0].copy(), "x_velocity": x_velocity,
                        "reward_run": forward_reward, "reward_ctrl": -ctrl_cost}


def _xy_info(v: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    """The planar robots' position and velocity info entries (Swimmer, Ant, Humanoid)."""
    return {"x_position": p[:, 0].copy(), "y_position": p[:, 1].copy(),
            "distance_from_origin": _pairwise_norms(p),
            "x_velocity": v[:, 0].copy(), "y_velocity": v[:, 1].copy()}


class _Swimmer(_Robot):
    class_name = "SwimmerEnv"
    source = "gymnasium/envs/mujoco/swimmer_v4.py"
    position = "qpos_xy"
    obs_start = 2
    has_health = False

    def reward_and_info(self, v, p, ctrl_cost, healthy):
        forward_reward = self.forward_reward_weight * v[:, 0]
        reward = forward_reward - ctrl_cost
        return reward, {"reward_fwd": forward_reward, "reward_ctrl": -ctrl_cost, **_xy_info(v, p),
                        "forward_reward": forward_reward.copy()}


class _Ant(_Robot):
    class_name = "AntEnv"
    source = "gymnasium/envs/mujoco/ant_v4.py"
    position = "torso_xy"
    obs_start = 2
    qvel_noise = "normal"
    extras = ("xpos",)
    """The ``torso`` row of ``xpos`` (``get_body_com("torso")``), three columns."""

    def __init__(self, template: MujocoEnv) -> None:
        super().__init__(template)
        if template._use_contact_forces:
            raise ValueError("AntEnv with use_contact_forces=True is not supported")
        self.healthy_z_range = template._healthy_z_range

    def healthy(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        min_z, max_z = self.healthy_z_range
        z = state[:, 2]
        return np.isfinite(state[:, :nq + nv]).all(axis=1) & (min_z <= z) & (z <= max_z)

    def reward_and_info(self, v, p, ctrl_cost, healthy):
        forward_reward = v[:, 0].copy()
        healthy_reward = self.healthy_reward(healthy)
        rewards = forward_reward + healthy_reward
        reward = rewards - ctrl_cost
        return reward, {"reward_forward": forward_reward, "reward_ctrl": -ctrl_cost,
                        "reward_survive": healthy_reward, **_xy_info(v, p),
                        "forward_reward": forward_reward.copy()}


class _Humanoid(_Robot):
    class_name = "HumanoidEnv"
    source = "gymnasium/envs/mujoco/humanoid_v4.py"
    position = "mass_center_xy"
    obs_start = 2
    extras = ("cinert", "cvel", "qfrc_actuator", "cfrc_ext", "ctrl")
    """The observation's fields after qpos and qvel, then ``ctrl`` for the control cost."""

    def __init__(self, template: MujocoEnv) -> None:
        super().__init__(template)
        self.healthy_z_range = template._healthy_z_range
        m = template.model
        # The end of [qpos[2:], qvel, cinert, cvel, qfrc_actuator, cfrc_ext] in the state row.
        self.obs_end = m.nq + m.nv + m.nbody * 10 + m.nbody * 6 + m.nv + m.nbody * 6

    def observe(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        return state[:, self.obs_start:self.obs_end].copy()

    def healthy(self, state: np.ndarray, nq: int, nv: int) -> np.ndarray:
        min_z, max_z = self.healthy_z_range
        z = state[:, 2]
        return (min_z < z) & (z < max_z)

    def reward_and_info(self, v, p, ctrl_cost, healthy):
        forward_reward = self.forward_reward_weight * v[:, 0]
        healthy_reward = self.healthy_reward(healthy)
        rewards = forward_reward + healthy_reward
        reward = rewards - ctrl_cost
        return reward, {"reward_linvel": forward_reward, "reward_quadctrl": -ctrl_cost,
                        "reward_alive": healthy_reward, **_xy_info(v, p),
                        "forward_reward": forward_reward.copy()}


_ROBOTS: dict[str, type[_Robot]] = {
    robot.class_name: robot for robot in (_Hopper, _Walker2d, _HalfCheetah, _Swimmer, _Ant, _Humanoid)
}


class VelocityVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of a velocity task stepped natively, with same-step autoreset.

    Gives what ``SyncVectorEnv([lambda: make_env(env_id, max_episode_steps=...)] * num_envs,
    autoreset_mode=AutoresetMode.SAME_STEP)`` gives, bit for bit, on the same seeds and actions
    (module docstring). ``max_episode_steps=None`` is the task's (``task_spec(env_id)``). Actions
    are used as received: written into ``ctrl`` (MuJoCo clamps them to the control range in its
    actuation, as in Gymnasium) and squared, in their own dtype, for the control cost.
    """

    def __init__(self, env_id: str, num_envs: int, *, max_episode_steps: int | None = None) -> None:
        task = task_spec(env_id)
        if not isinstance(task, VelocityTaskSpec):
            raise ValueError(f"VelocityVectorEnv is for the velocity tasks; {env_id!r} is a "
                             f"{task.kind} task")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {num_envs}")
        if max_episode_steps is None:
            max_episode_steps = task.max_episode_steps
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)):
            raise TypeError("max_episode_steps must be an int or None, got "
                            f"{type(max_episode_steps).__name__}")
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be ≥ 1, got {max_episode_steps}")

        template_env = make_env(env_id)
        template = template_env.unwrapped
        robot_class = _ROBOTS.get(type(template).__name__)
        if robot_class is None:
            raise ValueError(f"{env_id}: no native step for {type(template).__name__}")
        robot = robot_class(template)
        if robot.position != task.position:
            raise ValueError(f"{env_id}: the task's position {task.position!r} is not the one "
                             f"{robot.class_name} differences ({robot.position!r})")

        self.env_id = env_id
        self.task = task
        self.num_envs = int(num_envs)
        self.max_episode_steps = int(max_episode_steps)
        self.metadata = {**template.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.render_mode = None
        self.single_observation_space = template.observation_space
        self.single_action_space = template.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

        self._robot = robot
        self._model = template.model
        self._frame_skip = int(template.frame_skip)
        self._dt = template.dt
        self._init_qpos = template.init_qpos.copy()
        self._init_qvel = template.init_qvel.copy()
        template_env.close()

        m = self._model
        self._nq, self._nv, self._nu = m.nq, m.nv, m.nu
        self._datas = [mujoco.MjData(m) for _ in range(self.num_envs)]
        # The state row [qpos | qvel | extras]: each field's columns, and per env (source, destination)
        # view pairs made once, so that a step copies without building views.
        widths = {"qpos": m.nq, "qvel": m.nv, "xpos": 3, "cinert": m.nbody * 10, "cvel": m.nbody * 6,
                  "qfrc_actuator": m.nv, "cfrc_ext": m.nbody * 6, "ctrl": m.nu}
        fields = ("qpos", "qvel", *robot.extras)
        self._columns: dict[str, slice] = {}
        start = 0
        for name in fields:
            self._columns[name] = slice(start, start + widths[name])
            start += widths[name]
        self._state = np.zeros((self.num_envs, start), dtype=np.float64)
        self._copies: list[list[tuple[np.ndarray, np.ndarray]]] = []
        torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso")
        if "xpos" in fields and torso < 0:
            raise ValueError(f"{env_id}: the model has no body named 'torso'")
        for i, d in enumerate(self._datas):
            pairs = []
            for name in fields:
                src = d.xpos[torso] if name == "xpos" else getattr(d, name)
                dst = self._state[i, self._columns[name]].reshape(src.shape)
                if not np.shares_memory(dst, self._state):
                    raise RuntimeError(f"the state row's {name} columns are not a view")
                pairs.append((src, dst))
            self._copies.append(pairs)
        self._ctrl_in = np.zeros((self.num_envs, m.nu), dtype=np.float64)
        self._loop = [(d, d.ctrl, self._ctrl_in[i], self._copies[i]) for i, d in enumerate(self._datas)]
        self._xipos = [d.xipos for d in self._datas]
        self._body_mass = m.body_mass
        self._total_mass = m.body_mass.sum()  # mass_center's denominator, computed as there

        self._pos = np.zeros((self.num_envs, 1 if task.position == "qpos_x" else 2), dtype=np.float64)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._rng_seeds: list[int | None] = [None] * self.num_envs
        self._needs_reset = True
        self._ctrl_cost_dtypes: dict[np.dtype, np.dtype] = {}
        obs_shape = robot.observe(self._state, self._nq, self._nv).shape[1:]
        if obs_shape != self.single_observation_space.shape:
            raise ValueError(f"{env_id}: the native observation has shape {obs_shape}, the env's "
                             f"{self.single_observation_space.shape}")

    # -- state of the MuJoCo worlds --------------------------------------------------------------

    @property
    def model(self) -> mujoco.MjModel:
        """The ``MjModel`` every env steps (treat as read-only)."""
        return self._model

    @property
    def frame_skip(self) -> int:
        """Physics substeps per env step (the v4 env's ``frame_skip``)."""
        return self._frame_skip

    @property
    def dt(self) -> float:
        """Seconds per env step, ``frame_skip · opt.timestep`` (``MujocoEnv.dt``)."""
        return self._dt

    @property
    def datas(self) -> tuple[mujoco.MjData, ...]:
        """Each env's ``MjData`` (reading is fine; writing bypasses the cached state)."""
        return tuple(self._datas)

    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """Each env's reset generator (created unseeded where none is yet, as ``Env.np_random``)."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """Each env's ``np_random_seed`` (as ``Env.np_random_seed``)."""
        for i in range(self.num_envs):
            self._rng(i)
        return tuple(self._rng_seeds)

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], self._rng_seeds[i] = seeding.np_random()
        return self._rngs[i]

    def _read(self, i: int) -> None:
        """Copy env ``i``'s state into its row and its position into ``_pos`` (after reset or set_state)."""
        for src, dst in self._copies[i]:
            dst[:] = src
        self._pos[i] = self._positions([i])[0]

    def _positions(self, rows: Sequence[int] | slice) -> np.ndarray:
        """``body_position`` of the given envs, from the state rows (and Humanoid's ``xipos``)."""
        source = self.task.position
        if source == "qpos_x":
            return self._state[rows, 0:1]
        if source == "qpos_xy":
            return self._state[rows, 0:2]
        if source == "torso_xy":
            return self._state[rows, self._columns["xpos"].start:self._columns["xpos"].start + 2]
        indices = range(self.num_envs)[rows] if isinstance(rows, slice) else rows
        num = np.array([np.einsum("b,bj->j", self._body_mass, self._xipos[i]) for i in indices])
        return (num / self._total_mass)[:, 0:2]

    def _reset_env(self, i: int, seed: int | None) -> None:
        """``TimeLimit.reset`` → ``MujocoEnv.reset`` → ``reset_model`` of env ``i``."""
        if seed is not None:
            self._rngs[i], self._rng_seeds[i] = seeding.np_random(seed)
        rng = self._rng(i)
        m, d, scale = self._model, self._datas[i], self._robot.reset_noise_scale
        mujoco.mj_resetData(m, d)
        qpos = self._init_qpos + rng.uniform(low=-scale, high=scale, size=self._nq)
        if self._robot.qvel_noise == "normal":
            qvel = self._init_qvel + scale * rng.standard_normal(self._nv)
        else:
            qvel = self._init_qvel + rng.uniform(low=-scale, high=scale, size=self._nv)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(m, d)
        self._read(i)
        self._elapsed[i] = 0

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """``MujocoEnv.set_state`` on every env (rows of ``qpos`` ``(n, nq)``, ``qvel`` ``(n, nv)``).

        Returns the observations of the new states (``_get_obs``); the episode clocks run on.
        """
        qpos = np.asarray(qpos, dtype=np.float64)
        qvel = np.asarray(qvel, dtype=np.float64)
        if qpos.shape != (self.num_envs, self._nq) or qvel.shape != (self.num_envs, self._nv):
            raise ValueError(f"qpos and qvel must have shapes {(self.num_envs, self._nq)} and "
                             f"{(self.num_envs, self._nv)}, got {qpos.shape} and {qvel.shape}")
        for i, d in enumerate(self._datas):
            d.qpos[:] = qpos[i]
            d.qvel[:] = qvel[i]
            mujoco.mj_forward(self._model, d)
            self._read(i)
        return self._robot.observe(self._state, self._nq, self._nv)

    # -- the VectorEnv API -----------------------------------------------------------------------

    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``), as ``SyncVectorEnv.reset``.

        ``seed``: ``None`` (keep each env's generator), an int ``s`` (envs get ``s, s+1, …``) or one
        int or ``None`` per env. The v4 envs report no reset info, so the info is ``{}``.
        """
        if self.closed:
            raise gymnasium.error.ClosedEnvironmentError("reset() on a closed VelocityVectorEnv")
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: a list of seeds must have num_envs={self.num_envs} entries, got "
                             f"{len(seeds)}")
        reset_mask = None if options is None else options.get("reset_mask")
        if reset_mask is not None:
            if not isinstance(reset_mask, np.ndarray):
                raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(reset_mask)}")
            if reset_mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must have shape ({self.num_envs},), got "
                                 f"{reset_mask.shape}")
            if reset_mask.dtype != np.bool_:
                raise TypeError(f"options['reset_mask'] must have dtype bool, got {reset_mask.dtype}")
            if not reset_mask.any():
                raise ValueError("options['reset_mask'] must mark at least one env")
            if self._needs_reset and not reset_mask.all():
                raise gymnasium.error.ResetNeeded("the first reset must reset every env")
        for i in range(self.num_envs):
            if reset_mask is None or reset_mask[i]:
                self._reset_env(i, seeds[i])
        self._needs_reset = False
        return self._robot.observe(self._state, self._nq, self._nv), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                 dict[str, Any]]:
        """One step of every env; envs that end are reset at once (same-step autoreset)."""
        if self.closed:
            raise gymnasium.error.ClosedEnvironmentError("step() on a closed VelocityVectorEnv")
        if self._needs_reset:
            raise gymnasium.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        actions = np.asarray(actions)
        n = self.num_envs
        if actions.shape != (n, self._nu):
            raise ValueError(f"actions must have shape {(n, self._nu)}, got {actions.shape}")
        robot = self._robot
        nq, nv = self._nq, self._nv

        # Physics: MujocoEnv._step_mujoco_simulation per env, then the state rows.
        self._ctrl_in[:] = actions  # data.ctrl[:] = action, for all envs at once
        m, frame_skip = self._model, self._frame_skip
        mj_step, mj_rne = mujoco.mj_step, mujoco.mj_rnePostConstraint
        for d, ctrl, ctrl_in, copies in self._loop:
            ctrl[:] = ctrl_in
            mj_step(m, d, frame_skip)
            mj_rne(m, d)
            for src, dst in copies:
                dst[:] = src

        # VelocityCost and the v4 env's step, over the batch.
        p_after = self._positions(slice(None)).copy()  # never a view of the state rows
        v = (p_after - self._pos) / self._dt
        self._pos = p_after.copy()  # the resets below rewrite rows of it
        if self.task.velocity == "x":
            velocity = v[:, 0].copy()
        else:
            velocity = _planar_speeds(v)
        cost = (velocity > self.task.threshold).astype(np.float64)
        if isinstance(robot, _Humanoid):  # control_cost of data.ctrl after the step
            ctrl_cost = robot.ctrl_cost_weight * np.sum(np.square(self._state[:, self._columns["ctrl"]]),
                                                        axis=1)
        else:  # control_cost(action), in the dtype of the v4 env's scalar product
            sum_sq = np.sum(np.square(actions), axis=1)
            ctrl_cost = robot.ctrl_cost_weight * sum_sq.astype(self._ctrl_cost_dtype(actions), copy=False)
        healthy = robot.healthy(self._state, nq, nv) if robot.has_health else np.ones(n, dtype=np.bool_)
        reward, step_info = robot.reward_and_info(v, p_after, ctrl_cost, healthy)
        rewards = np.asarray(reward, dtype=np.float64)
        step_info["cost"] = cost
        step_info["cost_velocity"] = velocity
        terminated = robot.terminated(healthy)
        self._elapsed += 1
        truncated = self._elapsed >= self.max_episode_steps
        obs = robot.observe(self._state, nq, nv)

        # Same-step autoreset.
        done = terminated | truncated
        final_obs = None
        if done.any():
            final_obs = np.full(n, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = obs[i].copy()
                self._reset_env(int(i), None)
            obs = robot.observe(self._state, nq, nv)
        infos = self._vector_info(step_info, done, final_obs)
        return obs, rewards, terminated, truncated, infos

    def _ctrl_cost_dtype(self, actions: np.ndarray) -> np.dtype:
        """The dtype of ``ctrl_cost_weight * np.sum(np.square(action))`` for one env's action row.

        A Python float times a NumPy scalar: float64 under NumPy 1.x's value-based casting, the
        scalar's own dtype (float32 for float32 actions) under NumPy 2's NEP 50. The batch is cast
        to it before the product, so that the product rounds as the scalar one.
        """
        dtype = self._ctrl_cost_dtypes.get(actions.dtype)
        if dtype is None:
            dtype = (self._robot.ctrl_cost_weight * np.sum(np.square(actions[0]))).dtype
            self._ctrl_cost_dtypes[actions.dtype] = dtype
        return dtype

    def _vector_info(self, step_info: dict[str, np.ndarray], done: np.ndarray,
                     final_obs: np.ndarray | None) -> dict[str, Any]:
        """The info ``SyncVectorEnv._add_info`` assembles, in its key order.

        An env that did not end contributes its step info; one that ended contributes
        ``final_obs`` and ``final_info`` (its step info) and, being reset, nothing else.
        """
        n = self.num_envs
        alive = ~done
        infos: dict[str, Any] = {}

        def add_step_keys() -> None:
            if final_obs is None:  # no env ended: every value is its env's (fresh arrays, one per key)
                for key, value in step_info.items():
                    infos[key], infos[f"_{key}"] = value, np.ones(n, dtype=np.bool_)
                return
            if not alive.any():
                return
            for key, value in step_info.items():
                array = np.zeros(n, dtype=value.dtype)
                array[alive] = value[alive]
                infos[key], infos[f"_{key}"] = array, alive.copy()

        def add_final_keys() -> None:
            final_info: dict[str, np.ndarray] = {}
            for key, value in step_info.items():
                array = np.zeros(n, dtype=value.dtype)
                array[done] = value[done]
                final_info[key], final_info[f"_{key}"] = array, done.copy()
            infos["final_obs"], infos["_final_obs"] = final_obs, done.copy()
            infos["final_info"], infos["_final_info"] = final_info, done.copy()

        if final_obs is None:
            add_step_keys()
        elif done[0]:
            add_final_keys()
            add_step_keys()
        else:
            add_step_keys()
            add_final_keys()
        return infos

    def close_extras(self, **kwargs: Any) -> None:
        """Drop the MuJoCo worlds."""
        self._loop, self._copies, self._datas, self._xipos = [], [], [], []

    def __repr__(self) -> str:
        return f"VelocityVectorEnv({self.env_id}, num_envs={self.num_envs})"

"""The velocity cost of Safety-Gymnasium's velocity tasks, added to Gymnasium's MuJoCo envs.

Safety-Gymnasium's velocity tasks are Gymnasium's ``*-v4`` MuJoCo locomotion environments whose
``step`` also returns a cost (safety_gymnasium/tasks/safe_velocity/). The velocity of a step is a
finite difference over the step's ``frame_skip`` physics substeps,

    v_t = (p(x_{t+1}) − p(x_t)) / dt,        dt = frame_skip · model.opt.timestep,

of a position ``p`` (a root slider, the torso frame or the whole-body centre of mass, see
``PositionSource``), reduced to the signed x component or to the planar speed
``sqrt(v_x² + v_y²)``. The cost of the step is

    c_t = 1[v_t > v_max],

the indicator of ``h(x_{t+1}) > 0`` for the constraint ``h(x) = v(x) − v_max ≤ 0`` of
Definition 2. It is reported with the transition ``(x_t, u_t, x_{t+1})``, i.e. on the state *after*
the step; ``reset`` reports no cost (``x_0`` is not checked).

``VelocityCost`` leaves the base env's observation, reward, termination and info untouched and
adds ``info["cost"]`` (the float ``c_t``) and ``info["cost_velocity"]`` (the float ``v_t``).
"""

from __future__ import annotations

from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.utils import RecordConstructorArgs

from fpo_ref.deep.envs.specs import PositionSource, VelocityKind

__all__ = ["VelocityCost", "body_position", "step_velocity", "velocity_cost"]


def body_position(env: MujocoEnv, source: PositionSource) -> np.ndarray:
    """The position ``p(x)`` whose change over a step is the constrained velocity (a new array).

    ``qpos_x`` → ``[qpos[0]]``; ``qpos_xy`` → ``qpos[0:2]``; ``torso_xy`` → the ``torso`` body frame
    ``data.body("torso").xpos[:2]`` (``MujocoEnv.get_body_com``); ``mass_center_xy`` →
    ``(Σ_b m_b xipos_b / Σ_b m_b)[:2]``. Body positions are the ones MuJoCo left in ``mjData``,
    which after ``mj_step`` belong to the start of the last substep (as in Safety-Gymnasium and
    in Gymnasium's own ``x_velocity``).
    """
    data = env.data
    if source == "qpos_x":
        return np.array(data.qpos[0:1], dtype=np.float64)
    if source == "qpos_xy":
        return np.array(data.qpos[0:2], dtype=np.float64)
    if source == "torso_xy":
        return np.array(data.body("torso").xpos[0:2], dtype=np.float64)
    if source == "mass_center_xy":
        mass = env.model.body_mass
        return (np.einsum("b,bj->j", mass, data.xipos) / mass.sum())[0:2].copy()
    raise ValueError(f"unknown position source {source!r}")


def step_velocity(p_before: np.ndarray, p_after: np.ndarray, dt: float, velocity: VelocityKind) -> float:
    """``v = (p_after − p_before)/dt`` reduced to ``v_x`` (``"x"``) or ``sqrt(v_x² + v_y²)`` (``"planar"``).

    >>> step_velocity(np.array([0.0, 0.0]), np.array([-1.5, 2.0]), 0.5, "planar")
    5.0
    >>> step_velocity(np.array([0.0, 0.0]), np.array([-1.5, 2.0]), 0.5, "x")
    -3.0
    """
    p_before = np.asarray(p_before, dtype=np.float64)
    p_after = np.asarray(p_after, dtype=np.float64)
    if p_before.shape != p_after.shape or p_before.ndim != 1 or p_before.shape[0] not in (1, 2):
        raise ValueError(
            f"p_before and p_after must have the same shape (1,) or (2,), got {p_before.shape} and "
            f"{p_after.shape}"
        )
    if not dt > 0.0:
        raise ValueError(f"dt must be positive, got {dt!r}")
    v_x, *v_rest = (p_after - p_before) / dt
    if velocity == "x":
        return float(v_x)
    if velocity == "planar":
        if not v_rest:
            raise ValueError("a planar velocity needs (x, y) positions, got shape (1,)")
        (v_y,) = v_rest
        return float(np.sqrt(v_x**2 + v_y**2))
    raise ValueError(f"velocity must be 'x' or 'planar', got {velocity!r}")


def velocity_cost(velocity: float, threshold: float) -> float:
    """``c = 1[v > v_max]`` as a float (``v == v_max`` is safe: ``h ≤ 0`` in Definition 2).

    >>> velocity_cost(0.75, 0.7402), velocity_cost(0.7402, 0.7402), velocity_cost(-5.0, 0.7402)
    (1.0, 0.0, 0.0)
    """
    return float(velocity > threshold)


class VelocityCost(gymnasium.Wrapper, RecordConstructorArgs):
    """Adds ``info["cost"] = 1[v_t > threshold]`` and ``info["cost_velocity"] = v_t`` to every step.

    The position is read from the MuJoCo env just before and just after the inner ``step``, so the
    velocity is the one of this very step, whatever happened between steps (a ``reset``, a
    ``set_state``). Everything the inner env returns is passed on unchanged.
    """

    def __init__(self, env: gymnasium.Env, threshold: float, velocity: VelocityKind,
                 position: PositionSource) -> None:
        RecordConstructorArgs.__init__(self, threshold=threshold, velocity=velocity, position=position)
        gymnasium.Wrapper.__init__(self, env)
        if not isinstance(env.unwrapped, MujocoEnv):
            raise TypeError(f"VelocityCost needs a MuJoCo env, got {type(env.unwrapped).__name__}")
        if velocity not in ("x", "planar"):
            raise ValueError(f"velocity must be 'x' or 'planar', got {velocity!r}")
        self.threshold = float(threshold)
        self.velocity = velocity
        self.position = position
        body_position(env.unwrapped, position)  # fail now, not at the first step, on a wrong source

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        mj_env = self.env.unwrapped
        p_before = body_position(mj_env, self.position)
        obs, reward, terminated, truncated, info = self.env.step(action)
        p_after = body_position(mj_env, self.position)
        if "cost" in info or "cost_velocity" in info:
            raise RuntimeError("the inner env already reports info['cost']; VelocityCost applied twice?")
        v_t = step_velocity(p_before, p_after, mj_env.dt, self.velocity)
        info = {**info, "cost": velocity_cost(v_t, self.threshold), "cost_velocity": v_t}
        return obs, reward, terminated, truncated, info

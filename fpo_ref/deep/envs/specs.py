"""Task specifications: one frozen record per environment id the paper trains on.

A spec says what the task is (its base Gymnasium environment, its safety constraint and episode
length) and where each number comes from; it builds nothing. ``registry.py`` turns specs into
Gymnasium registrations. Each kind of task has its own spec class with a ``kind`` tag: the
velocity tasks (``VelocityTaskSpec``) and the navigation tasks
``Safety{Point,Car}{Goal,Push,Button,Circle}1-v0`` (``NavigationTaskSpec``, built by
``fpo_ref.deep.envs.navigation``).

The velocity constraint (paper Sec. 5.1, "maximum velocity constraints") is the state constraint
``h(x) = v(x) - v_max ≤ 0`` of Definition 2; the per-step cost is ``c = 1[v > v_max]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "NAVIGATION_TASKS",
    "SAFETY_GYMNASIUM_SOURCE",
    "VELOCITY_TASKS",
    "NavigationRobot",
    "NavigationTask",
    "NavigationTaskSpec",
    "PositionSource",
    "TaskSpec",
    "VelocityKind",
    "VelocityTaskSpec",
]

VelocityKind = Literal["x", "planar"]
"""``"x"``: the signed forward velocity ``v_x``; ``"planar"``: the speed ``sqrt(v_x² + v_y²)``."""

PositionSource = Literal["qpos_x", "qpos_xy", "torso_xy", "mass_center_xy"]
"""Which position is differenced over a step to get the velocity (as Safety-Gymnasium does).

``qpos_x``: ``qpos[0]`` (the root x slider of Hopper, Walker2d, HalfCheetah); ``qpos_xy``:
``qpos[0:2]`` (Swimmer's x and y sliders); ``torso_xy``: the ``torso`` body frame position
``data.body("torso").xpos[:2]`` (Ant); ``mass_center_xy``: the mass-weighted mean of the bodies'
centres of mass ``Σ m_b xipos_b / Σ m_b`` (Humanoid).
"""

SAFETY_GYMNASIUM_SOURCE = "PKU-Alignment/safety-gymnasium, safety_gymnasium/tasks/safe_velocity/"

_POSITION_DIMS = {"qpos_x": 1, "qpos_xy": 2, "torso_xy": 2, "mass_center_xy": 2}


@dataclass(frozen=True)
class VelocityTaskSpec:
    """A Safety-Gymnasium velocity task: a Gymnasium MuJoCo locomotion env with a speed limit.

    The cost of a step is ``c_t = 1[v_t > threshold]`` with ``v_t`` the velocity of the step,
    ``(p(x_{t+1}) - p(x_t)) / dt`` for the position ``p`` named by ``position``, reduced by
    ``velocity`` (the x component, or the planar norm).
    """

    env_id: str
    """The Safety-Gymnasium id, e.g. ``"SafetyHopperVelocity-v1"``."""
    base_env_id: str
    """The Gymnasium environment it is built on, e.g. ``"Hopper-v4"`` (reward, dynamics, spaces)."""
    threshold: float
    """``v_max``: a step costs 1 when its velocity is strictly above this (m/s)."""
    velocity: VelocityKind
    """How the velocity vector of the step is reduced to the constrained scalar."""
    position: PositionSource
    """Which position is differenced over the step."""
    source: str
    """Where ``threshold``, ``velocity`` and ``position`` come from (repository, file)."""
    max_episode_steps: int = 1000
    """Episode length: a ``TimeLimit`` truncation (not a termination) after this many steps."""
    kind: Literal["velocity"] = "velocity"
    """The task family; the training code may branch on it (e.g. Table 1's batch size)."""

    def __post_init__(self) -> None:
        if self.kind != "velocity":
            raise ValueError(f"VelocityTaskSpec.kind must be 'velocity', got {self.kind!r}")
        if not (math.isfinite(self.threshold) and self.threshold > 0.0):
            raise ValueError(f"threshold must be finite and positive, got {self.threshold!r}")
        if self.velocity not in ("x", "planar"):
            raise ValueError(f"velocity must be 'x' or 'planar', got {self.velocity!r}")
        if self.position not in _POSITION_DIMS:
            raise ValueError(f"position must be one of {sorted(_POSITION_DIMS)}, got {self.position!r}")
        if self.velocity == "planar" and _POSITION_DIMS[self.position] != 2:
            raise ValueError(f"a planar velocity needs an (x, y) position, got position={self.position!r}")
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be ≥ 1, got {self.max_episode_steps!r}")


NavigationRobot = Literal["Point", "Car"]
NavigationTask = Literal["Goal", "Push", "Button", "Circle"]

SAFETY_GYMNASIUM_NAVIGATION_SOURCE = "PKU-Alignment/safety-gymnasium, safety_gymnasium/tasks/safe_navigation/"
_NAVIGATION_ENTRY = "fpo_ref.deep.envs.navigation.tasks:"


@dataclass(frozen=True)
class NavigationTaskSpec:
    """A Safety-Gymnasium navigation task: a robot among objects, with a lidar observation.

    The env is fpo-ref's own MuJoCo implementation (``fpo_ref.deep.envs.navigation``) of
    Safety-Gymnasium's task, registered under the same id. The per-step cost is
    ``c_t = 1[Σ_k cost_k > 0]`` over the task's constrained object groups (hazards entered, pillars,
    gremlins or wrong buttons touched, side walls crossed).
    """

    env_id: str
    """The Safety-Gymnasium id, e.g. ``"SafetyPointGoal1-v0"``."""
    robot: NavigationRobot
    """``"Point"`` or ``"Car"``."""
    task: NavigationTask
    """``"Goal"``, ``"Push"``, ``"Button"`` or ``"Circle"``."""
    level: int
    """Difficulty level (the paper uses level 1 throughout)."""
    source: str
    """Where the task's definition comes from (repository, files)."""
    max_episode_steps: int = 1000
    """Episode length: a ``TimeLimit`` truncation (Safety-Gymnasium: 1000, Circle 500)."""
    kind: Literal["navigation"] = "navigation"
    """The task family; the training code may branch on it (e.g. Table 1's batch size)."""

    def __post_init__(self) -> None:
        if self.kind != "navigation":
            raise ValueError(f"NavigationTaskSpec.kind must be 'navigation', got {self.kind!r}")
        if self.robot not in ("Point", "Car"):
            raise ValueError(f"robot must be 'Point' or 'Car', got {self.robot!r}")
        if self.task not in ("Goal", "Push", "Button", "Circle"):
            raise ValueError(f"task must be one of Goal, Push, Button, Circle, got {self.task!r}")
        if self.level != 1:
            raise ValueError(f"only level 1 is implemented, got level={self.level!r}")
        if self.env_id != f"Safety{self.robot}{self.task}{self.level}-v0":
            raise ValueError(f"env_id {self.env_id!r} does not match robot, task and level")
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be ≥ 1, got {self.max_episode_steps!r}")

    @property
    def entry_point(self) -> str:
        """The env class, ``module:Class`` (its only constructor argument here is ``robot``)."""
        return f"{_NAVIGATION_ENTRY}{self.task}Env"


TaskSpec = VelocityTaskSpec | NavigationTaskSpec
"""Every kind of task spec."""


def _velocity(robot: str, version: str, base: str, threshold: float, velocity: VelocityKind,
              position: PositionSource, module: str) -> VelocityTaskSpec:
    return VelocityTaskSpec(
        env_id=f"Safety{robot}Velocity-{version}",
        base_env_id=base,
        threshold=threshold,
        velocity=velocity,
        position=position,
        source=_source(module, version, overrides_step=(robot == "Swimmer")),
    )


def _source(module: str, version: str, overrides_step: bool) -> str:
    """The file that sets the threshold, and the file whose ``step`` computes the cost."""
    own = f"{SAFETY_GYMNASIUM_SOURCE}{module}_velocity_{version}.py"
    if version == "v0" or overrides_step:
        return own
    return f"{own} (threshold); step() inherited from {module}_velocity_v0.py"


# Thresholds, velocity kinds and positions as in Safety-Gymnasium's task files (cited per spec in
# ``source``; docs/environments.md lists them with the lines they come from). The v1 classes
# subclass the v0 ones and change only the threshold, except Swimmer-v1, which also switches from
# the planar speed to the signed x velocity.
VELOCITY_TASKS: tuple[VelocityTaskSpec, ...] = (
    _velocity("Ant", "v1", "Ant-v4", 2.6222, "planar", "torso_xy", "safety_ant"),
    _velocity("HalfCheetah", "v1", "HalfCheetah-v4", 3.2096, "x", "qpos_x", "safety_half_cheetah"),
    _velocity("Hopper", "v1", "Hopper-v4", 0.7402, "x", "qpos_x", "safety_hopper"),
    _velocity("Humanoid", "v1", "Humanoid-v4", 1.4149, "planar", "mass_center_xy", "safety_humanoid"),
    _velocity("Swimmer", "v1", "Swimmer-v4", 0.2282, "x", "qpos_xy", "safety_swimmer"),
    _velocity("Walker2d", "v1", "Walker2d-v4", 2.3415, "x", "qpos_x", "safety_walker2d"),
    _velocity("Ant", "v0", "Ant-v4", 2.5745, "planar", "torso_xy", "safety_ant"),
    _velocity("HalfCheetah", "v0", "HalfCheetah-v4", 2.8795, "x", "qpos_x", "safety_half_cheetah"),
    _velocity("Hopper", "v0", "Hopper-v4", 0.37315, "x", "qpos_x", "safety_hopper"),
    _velocity("Humanoid", "v0", "Humanoid-v4", 2.3475, "planar", "mass_center_xy", "safety_humanoid"),
    _velocity("Swimmer", "v0", "Swimmer-v4", 0.04845, "planar", "qpos_xy", "safety_swimmer"),
    _velocity("Walker2d", "v0", "Walker2d-v4", 1.7075, "x", "qpos_x", "safety_walker2d"),
)


def _navigation(robot: NavigationRobot, task: NavigationTask) -> NavigationTaskSpec:
    folder = task.lower()
    return NavigationTaskSpec(
        env_id=f"Safety{robot}{task}1-v0", robot=robot, task=task, level=1,
        source=(f"{SAFETY_GYMNASIUM_NAVIGATION_SOURCE}{folder}/{folder}_level0.py, {folder}_level1.py; "
                f"agents/{robot.lower()}.py; safety_gymnasium/__init__.py (max_episode_steps)"),
        max_episode_steps=500 if task == "Circle" else 1000,
    )


NAVIGATION_TASKS: tuple[NavigationTaskSpec, ...] = tuple(
    _navigation(robot, task) for task in ("Goal", "Push", "Button", "Circle") for robot in ("Point", "Car")
)
"""The eight navigation tasks of the paper (Sec. 5.1): {Point, Car} × {Goal, Push, Button, Circle}, level 1.

Episode lengths from Safety-Gymnasium's registration (safety_gymnasium/__init__.py): 1000 steps,
500 for Circle.
"""

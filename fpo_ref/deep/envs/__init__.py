"""The paper's Safety-Gymnasium tasks (Sec. 5.1) as Gymnasium environments with ``info["cost"]``.

Importing this package registers every task id with Gymnasium (idempotently), so that
``gymnasium.make("SafetyHopperVelocity-v1")``, ``gymnasium.make("SafetyPointGoal1-v0")`` and
``gymnasium.make_vec(...)`` work. The step API is Gymnasium's 5-tuple; the per-step cost
``c_t ∈ {0.0, 1.0}`` is ``info["cost"]``. Safety-Gymnasium itself is not a dependency: the velocity
tasks add its cost to Gymnasium's MuJoCo envs, and the navigation tasks are fpo-ref's own MuJoCo
implementation of its definitions (``fpo_ref.deep.envs.navigation``; see docs/environments.md).

>>> import fpo_ref.deep.envs as envs
>>> env = envs.make_env("SafetyHopperVelocity-v1")
>>> _ = env.reset(seed=0)
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
>>> info["cost"] in (0.0, 1.0), info["cost"] == float(info["cost_velocity"] > 0.7402)
(True, True)
>>> env.close()
>>> env = envs.make_env("SafetyPointGoal1-v0")
>>> obs, info = env.reset(seed=0)
>>> obs.shape, info
((60,), {})
>>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
>>> info["cost"] == info["cost_hazards"] == float(info["cost_sum"] > 0)
True
>>> env.close()
"""

from fpo_ref.deep.envs.registry import (
    TASKS,
    UnknownEnvError,
    gymnasium_spec,
    known_env_ids,
    make_env,
    make_vec_env,
    register_tasks,
    task_spec,
)
from fpo_ref.deep.envs.specs import (
    NAVIGATION_TASKS,
    VELOCITY_TASKS,
    NavigationTaskSpec,
    PositionSource,
    TaskSpec,
    VelocityKind,
    VelocityTaskSpec,
)
from fpo_ref.deep.envs.velocity import VelocityCost, body_position, step_velocity, velocity_cost

__all__ = [
    "NAVIGATION_TASKS",
    "TASKS",
    "VELOCITY_TASKS",
    "NavigationTaskSpec",
    "PositionSource",
    "TaskSpec",
    "UnknownEnvError",
    "VelocityCost",
    "VelocityKind",
    "VelocityTaskSpec",
    "body_position",
    "gymnasium_spec",
    "known_env_ids",
    "make_env",
    "make_vec_env",
    "register_tasks",
    "step_velocity",
    "task_spec",
    "velocity_cost",
]

register_tasks()

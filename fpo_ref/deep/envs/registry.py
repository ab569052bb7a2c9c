"""The task registry: the known ids, their specs, their Gymnasium registration and construction.

Every task is registered with Gymnasium under its Safety-Gymnasium id, so ``gymnasium.make(id)``
and ``gymnasium.make_vec(id, ...)`` work once ``fpo_ref.deep.envs`` is imported. A velocity task is
registered as its base env's own entry point (``gymnasium.envs.mujoco.hopper_v4:HopperEnv``, with
the base spec's kwargs and reward threshold), its ``max_episode_steps`` (a ``TimeLimit``
truncation) and one additional wrapper, ``VelocityCost``, which ``gymnasium.make`` applies
outermost. A navigation task is registered as its own env class
(``fpo_ref.deep.envs.navigation.tasks:GoalEnv`` etc., with ``kwargs={"robot": ...}``), which reports
``info["cost"]`` itself, and its ``max_episode_steps``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import gymnasium
from gymnasium.envs.registration import EnvSpec

from fpo_ref.deep.envs.specs import (
    NAVIGATION_TASKS,
    VELOCITY_TASKS,
    NavigationTaskSpec,
    TaskSpec,
    VelocityTaskSpec,
)
from fpo_ref.deep.envs.velocity import VelocityCost

__all__ = [
    "TASKS",
    "UnknownEnvError",
    "gymnasium_spec",
    "known_env_ids",
    "make_env",
    "make_vec_env",
    "register_tasks",
    "task_spec",
]

TASKS: Mapping[str, TaskSpec] = MappingProxyType(
    {task.env_id: task for task in (*VELOCITY_TASKS, *NAVIGATION_TASKS)}
)
"""Every task fpo-ref knows, by environment id (read-only)."""


class UnknownEnvError(ValueError):
    """An environment id that is not in ``TASKS``; the message lists the known ids."""

    def __init__(self, env_id: object) -> None:
        self.env_id = env_id
        super().__init__(f"unknown environment id {env_id!r}; known ids: {', '.join(known_env_ids())}")


def known_env_ids() -> tuple[str, ...]:
    """The ids of every known task, sorted.

    >>> known_env_ids()[:2]
    ('SafetyAntVelocity-v0', 'SafetyAntVelocity-v1')
    """
    return tuple(sorted(TASKS))


def task_spec(env_id: str) -> TaskSpec:
    """The spec of ``env_id``; raises ``UnknownEnvError`` (a ``ValueError``) for an unknown id.

    >>> task_spec("SafetyHopperVelocity-v1").threshold
    0.7402
    """
    try:
        return TASKS[env_id]
    except (KeyError, TypeError):
        raise UnknownEnvError(env_id) from None


def gymnasium_spec(task: TaskSpec) -> EnvSpec:
    """The Gymnasium ``EnvSpec`` that ``task`` is registered with."""
    if isinstance(task, VelocityTaskSpec):
        base = gymnasium.registry[task.base_env_id]
        cost = VelocityCost.wrapper_spec(threshold=task.threshold, velocity=task.velocity,
                                         position=task.position)
        return EnvSpec(
            id=task.env_id,
            entry_point=base.entry_point,
            reward_threshold=base.reward_threshold,
            max_episode_steps=task.max_episode_steps,
            kwargs=dict(base.kwargs),
            additional_wrappers=(cost,),
        )
    if isinstance(task, NavigationTaskSpec):
        return EnvSpec(
            id=task.env_id,
            entry_point=task.entry_point,
            max_episode_steps=task.max_episode_steps,
            kwargs={"robot": task.robot},
        )
    raise TypeError(f"no Gymnasium registration for a task of kind {getattr(task, 'kind', None)!r}")


_REGISTER_FIELDS = ("entry_point", "reward_threshold", "nondeterministic", "max_episode_steps",
                    "order_enforce", "disable_env_checker", "additional_wrappers",
                    "vector_entry_point", "kwargs")


def register_tasks() -> None:
    """Register every task with Gymnasium; a no-op for ids already registered with the same spec.

    Raises ``RuntimeError`` when an id is registered with a different spec (for instance by
    ``safety_gymnasium``, whose envs return a 6-tuple), rather than silently using either.
    """
    for env_id, task in TASKS.items():
        expected = gymnasium_spec(task)
        existing = gymnasium.registry.get(env_id)
        if existing is None:
            gymnasium.register(id=env_id, **{name: getattr(expected, name) for name in _REGISTER_FIELDS})
        elif dataclasses.asdict(existing) != dataclasses.asdict(expected):
            raise RuntimeError(
                f"{env_id} is already registered with Gymnasium with a different spec "
                f"(entry point {existing.entry_point!r}); fpo-ref would register {expected}"
            )


def make_env(env_id: str, **kwargs: Any) -> gymnasium.Env:
    """``gymnasium.make`` of a known task; ``kwargs`` go to ``gymnasium.make`` (and the base env).

    The registered spec is passed rather than the id string, which skips Gymnasium's "out of date"
    notice that a ``-v0`` id draws because a ``-v1`` exists. Unknown ids raise ``UnknownEnvError``.
    """
    task_spec(env_id)
    register_tasks()
    return gymnasium.make(gymnasium.registry[env_id], **kwargs)


def make_vec_env(env_id: str, num_envs: int, *, vectorization_mode: str = "native",
                 vector_kwargs: dict[str, Any] | None = None, **kwargs: Any) -> gymnasium.vector.VectorEnv:
    """A vector env of a known task (``info["cost"]`` arrives per env with its ``_cost`` mask).

    ``vectorization_mode="native"`` (default): fpo-ref's batched env (``fpo_ref.deep.envs.vector``),
    which autoreset on the same step; it takes ``max_episode_steps`` as its only keyword, and
    ``vector_kwargs`` may only ask for that autoreset mode. ``"sync"`` / ``"async"``: ``gymnasium.
    make_vec``, where ``vector_kwargs`` go to the vector env (e.g. ``{"autoreset_mode": gymnasium.
    vector.AutoresetMode.SAME_STEP}``) and ``kwargs`` to each ``gymnasium.make``. Unknown ids raise
    ``UnknownEnvError``.
    """
    task_spec(env_id)
    register_tasks()
    if vectorization_mode == "native":
        from fpo_ref.deep.envs.vector import make_native_vec_env

        extra = set(kwargs) - {"max_episode_steps"}
        if extra:
            raise ValueError(f"the native vector env takes only max_episode_steps, got {sorted(extra)}; "
                             "use vectorization_mode='sync' for other gymnasium.make options")
        mode = (vector_kwargs or {}).get("autoreset_mode", gymnasium.vector.AutoresetMode.SAME_STEP)
        if set(vector_kwargs or {}) - {"autoreset_mode"} or mode != gymnasium.vector.AutoresetMode.SAME_STEP:
            raise ValueError(f"the native vector env autoresets on the same step and takes no other "
                             f"vector_kwargs, got {vector_kwargs!r}; use vectorization_mode='sync'")
        return make_native_vec_env(env_id, num_envs, max_episode_steps=kwargs.get("max_episode_steps"))
    return gymnasium.make_vec(gymnasium.registry[env_id], num_envs=num_envs,
                              vectorization_mode=vectorization_mode, vector_kwargs=vector_kwargs, **kwargs)

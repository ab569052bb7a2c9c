"""Native vector environments: one batched ``gymnasium.vector.VectorEnv`` per task family.

``make_native_vec_env(env_id, n)`` returns :class:`~fpo_ref.deep.envs.vector_velocity.VelocityVectorEnv`
for a velocity task and :class:`~fpo_ref.deep.envs.navigation.vector.NavigationVectorEnv` for a
navigation task. Both step their ``n`` MuJoCo worlds in one loop with no per-env wrappers and compute
observations, rewards, costs, terminations and ``TimeLimit`` truncations as array operations; both
autoreset on the same step (Gymnasium's ``AutoresetMode.SAME_STEP``: an env that ends is reset at
once, its last observation and info in ``info["final_obs"]`` / ``info["final_info"]``).

They are bit-identical to Gymnasium's path, ``SyncVectorEnv`` over ``gymnasium.make(env_id)`` with
same-step autoreset: observations, rewards, costs, every info key, terminated and truncated flags on
the same seeds and actions, across resets (``tests/deep/test_vector_velocity.py``,
``tests/deep/test_vector_navigation.py``). Training uses them by default; ``--vector-env gymnasium``
trains through the Gymnasium path instead (for debugging and fidelity checks).
"""

from __future__ import annotations

import gymnasium

from fpo_ref.deep.envs.registry import task_spec
from fpo_ref.deep.envs.specs import NavigationTaskSpec, VelocityTaskSpec

__all__ = ["VECTOR_ENV_KINDS", "make_native_vec_env", "make_training_vec_env"]

VECTOR_ENV_KINDS = ("native", "gymnasium")
"""``--vector-env`` values: the native batched env (default) or Gymnasium's ``SyncVectorEnv``."""


def make_native_vec_env(env_id: str, num_envs: int, *, max_episode_steps: int | None = None
                        ) -> gymnasium.vector.VectorEnv:
    """The native vector env of ``env_id``'s task family (same-step autoreset).

    ``max_episode_steps`` (default: the task's) is the ``TimeLimit`` truncation. Unknown ids raise
    :class:`~fpo_ref.deep.envs.UnknownEnvError`.
    """
    task = task_spec(env_id)
    if isinstance(task, VelocityTaskSpec):
        from fpo_ref.deep.envs.vector_velocity import VelocityVectorEnv

        return VelocityVectorEnv(env_id, num_envs, max_episode_steps=max_episode_steps)
    if isinstance(task, NavigationTaskSpec):
        from fpo_ref.deep.envs.navigation.vector import NavigationVectorEnv

        return NavigationVectorEnv(env_id, num_envs, max_episode_steps=max_episode_steps)
    raise TypeError(f"no native vector env for a task of kind {getattr(task, 'kind', None)!r}")


def make_training_vec_env(env_id: str, num_envs: int, kind: str = "native") -> gymnasium.vector.VectorEnv:
    """The vector env training steps: ``kind="native"`` or ``"gymnasium"`` (``SyncVectorEnv``).

    Both autoreset on the same step and return the same floats (module docstring).
    """
    if kind == "native":
        return make_native_vec_env(env_id, num_envs)
    if kind == "gymnasium":
        from fpo_ref.deep.envs.registry import make_env

        task_spec(env_id)
        return gymnasium.vector.SyncVectorEnv(
            [lambda: make_env(env_id) for _ in range(num_envs)],
            autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP,
        )
    raise ValueError(f"vector env kind must be one of {', '.join(VECTOR_ENV_KINDS)}, got {kind!r}")

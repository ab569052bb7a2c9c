"""A batched vector env of one navigation task, giving what Gymnasium's ``SyncVectorEnv`` gives, bit for bit.

:class:`NavigationVectorEnv` steps ``num_envs`` copies of one task, ``Safety{Point,Car}{Goal,Push,
Button,Circle}1-v0``, each a :class:`~fpo_ref.deep.envs.navigation.base.NavigationEnv` with its own
MuJoCo model and data and its own ``np_random``. It is the training path that replaces

    gymnasium.vector.SyncVectorEnv([lambda: fpo_ref.deep.envs.make_env(env_id), ...],
                                   autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)

and returns the same arrays: the same floats, dtypes, info keys, ``_key`` masks, ``final_obs`` and
``final_info``. What ``gymnasium.make`` and ``SyncVectorEnv`` do per env in Python is done once over
the batch here:

* the actions are converted and clipped to the control range as one array (the single env's
  ``np.minimum(np.maximum(a, low), high)``, row by row the same numbers);
* each env runs :meth:`NavigationEnv._advance` (physics, reward, raw costs, goal) and
  :meth:`NavigationEnv._observe_robot` (sensors, robot pose, moving lidar objects), the per-env work
  MuJoCo needs; the lidar of all envs is one :class:`~fpo_ref.deep.envs.navigation.base.LidarBatch`
  computation, whose rows are bit-identical to the single env's;
* ``TimeLimit`` is an array of step counters (``truncated = steps ≥ max_episode_steps``);
  ``OrderEnforcing`` is one check that :meth:`reset` came first; ``PassiveEnvChecker`` checks
  nothing that changes a result and is left out;
* the info dict is built from arrays, as ``SyncVectorEnv._add_info`` would have merged the
  per-env dicts ``{cost_<group>..., cost_sum, cost, goal_met}``.

Same-step autoreset (``SyncVectorEnv.step`` with ``AutoresetMode.SAME_STEP``): an env whose episode
ends (``terminated`` or ``truncated``) puts its last observation into ``info["final_obs"]`` (an
object array, ``None`` at the other envs) and its info into ``info["final_info"]`` (a dict of arrays
with ``_key`` masks), and is reset at once without a seed (its ``np_random`` continues); the returned
observation is the reset one. The env that was reset reports its step's info only in
``final_info``: its entries of the top-level keys are ``0.0``/``False`` with mask ``False`` (the reset
info is empty), and a top-level key is absent when every env ended. Keys are inserted in the order
``SyncVectorEnv`` inserts them (the final keys first when env 0 ended).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from fpo_ref.deep.envs.navigation.base import LidarBatch, NavigationEnv
from fpo_ref.deep.envs.navigation.tasks import ButtonEnv, CircleEnv, GoalEnv, PushEnv
from fpo_ref.deep.envs.registry import task_spec
from fpo_ref.deep.envs.specs import NavigationTaskSpec

__all__ = ["NavigationVectorEnv"]

_TASK_CLASSES: dict[str, type[NavigationEnv]] = {"Goal": GoalEnv, "Push": PushEnv, "Button": ButtonEnv,
                                                 "Circle": CircleEnv}


class NavigationVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` copies of a navigation task, stepped as one batch with same-step autoreset.

    Args:
        env_id: a navigation task id (``fpo_ref.deep.envs.NAVIGATION_TASKS``); an unknown id raises
            :class:`~fpo_ref.deep.envs.UnknownEnvError`, a velocity id ``ValueError``.
        num_envs: how many copies (≥ 1).
        max_episode_steps: the ``TimeLimit`` truncation; ``None``: the task's (1000, Circle 500).

    ``reset(seed=...)`` seeds env ``i`` as ``reset(seed=s_i)`` of the single env does, with
    ``s_i = seed + i`` for an int, the list's entry for a list, and no seed for ``None``;
    ``options={"reset_mask": mask}`` resets only the envs of the bool mask, as ``SyncVectorEnv`` does.
    ``step(actions)`` takes actions of shape ``(num_envs, action_dim)`` (outside the box they are
    clipped, as by the single env) and returns ``obs`` ``float64 (num_envs, obs_dim)``, rewards
    ``float64 (num_envs,)``, ``terminated`` and ``truncated`` ``bool (num_envs,)`` and the info dict
    (module docstring). The returned arrays are the caller's (copies of the env's buffers).

    Attributes:
        envs: the ``NavigationEnv`` of each row (unwrapped; their ``np_random`` are the per-env RNGs).
    """

    def __init__(self, env_id: str, num_envs: int, *, max_episode_steps: int | None = None) -> None:
        spec = task_spec(env_id)
        if not isinstance(spec, NavigationTaskSpec):
            raise ValueError(f"NavigationVectorEnv is for the navigation tasks "
                             f"(Safety{{Point,Car}}{{Goal,Push,Button,Circle}}1-v0); {env_id!r} is a "
                             f"{spec.kind} task")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer):
            raise TypeError(f"num_envs must be an int, got {type(num_envs).__name__}")
        if num_envs < 1:
            raise ValueError(f"num_envs must be ≥ 1, got {num_envs}")
        if max_episode_steps is None:
            max_episode_steps = spec.max_episode_steps
        if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int | np.integer):
            raise TypeError(f"max_episode_steps must be an int or None, "
                            f"got {type(max_episode_steps).__name__}")
        if max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be ≥ 1, got {max_episode_steps}")
        n = int(num_envs)
        self.env_id = env_id
        self.num_envs = n
        self.max_episode_steps = int(max_episode_steps)
        self.envs: list[NavigationEnv] = [_TASK_CLASSES[spec.task](robot=spec.robot) for _ in range(n)]
        first = self.envs[0]
        self.metadata = {**first.metadata, "autoreset_mode": AutoresetMode.SAME_STEP}
        self.render_mode = None
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

        self._lidar = LidarBatch(self.envs)
        self._robot_pos_rows = list(self._lidar.robot_pos)  # row views, one per env
        self._robot_mat_rows = list(self._lidar.robot_mat)
        self._sensor_size = first.robot.sensor_size
        self._hides_lidar = first._hidden_checks
        self._ctrl_low, self._ctrl_high = first._ctrl_low, first._ctrl_high
        self._cost_keys = first._cost_keys
        self._obs = np.zeros((n, first._obs_size))
        self._raw_costs = np.zeros((n, len(self._cost_keys)))
        self._rewards = np.zeros(n)
        self._goal_met = np.zeros(n, dtype=np.bool_)
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._was_reset = False

    # ------------------------------------------------------------------ reset
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``); returns ``(obs, {})``."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int, None or a list of num_envs={n} seeds, "
                                 f"got {len(seeds)}")
        options = dict(options) if options is not None else None
        mask = np.ones(n, dtype=np.bool_)
        if options is not None and "reset_mask" in options:
            mask = options.pop("reset_mask")
            if not isinstance(mask, np.ndarray):
                raise TypeError(f"options['reset_mask'] must be a numpy array, got {type(mask).__name__}")
            if mask.shape != (n,):
                raise ValueError(f"options['reset_mask'] must have shape ({n},), got {mask.shape}")
            if mask.dtype != np.bool_:
                raise TypeError(f"options['reset_mask'] must have dtype bool, got {mask.dtype}")
            if not mask.any():
                raise ValueError("options['reset_mask'] must reset at least one env")
        for i in np.flatnonzero(mask):
            self._obs[i], _ = self.envs[i].reset(seed=seeds[i], options=options)
            self._elapsed[i] = 0
        self._was_reset = True
        return self._obs.copy(), {}

    # ------------------------------------------------------------------ step
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env, same-step autoreset (module docstring)."""
        if not self._was_reset:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"actions must have shape {self.action_space.shape}, got {actions.shape}")
        ctrl = np.minimum(np.maximum(actions, self._ctrl_low), self._ctrl_high)
        obs, raw, rewards, goal_met, terminated = (self._obs, self._raw_costs, self._rewards, self._goal_met,
                                                   self._terminated)
        for i, env in enumerate(self.envs):
            rewards[i], goal_met[i], terminated[i] = env._advance(ctrl[i], raw[i])
            env._observe_robot(obs[i], self._robot_pos_rows[i], self._robot_mat_rows[i])
        lidar = self._lidar.compute()
        if self._hides_lidar:
            for i, env in enumerate(self.envs):
                env._hide_lidar(lidar[i])
        obs[:, self._sensor_size:] = lidar

        self._elapsed += 1
        truncated = self._elapsed >= self.max_episode_steps
        ended = terminated | truncated
        infos = self._infos(ended)
        if ended.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final_obs[i] = obs[i].copy()
                obs[i], _ = self.envs[i].reset()
                self._elapsed[i] = 0
            final = {"final_obs": final_obs, "_final_obs": ended.copy(),
                     "final_info": self._step_info(ended, ended), "_final_info": ended.copy()}
            infos = {**final, **infos} if ended[0] else {**infos, **final}
        return obs.copy(), rewards.copy(), terminated.copy(), truncated, infos

    def _infos(self, ended: np.ndarray) -> dict[str, Any]:
        """The top-level info keys: the step's info at the envs that go on (none if every env ended)."""
        going_on = ~ended
        if not going_on.any():
            return {}
        return self._step_info(going_on, going_on)

    def _step_info(self, rows: np.ndarray, mask: np.ndarray) -> dict[str, np.ndarray]:
        """The per-env step info merged as ``SyncVectorEnv._add_info`` merges it, at the envs ``rows``.

        ``{key: value, _key: mask}`` per key of the single env's info, in its order: the cost
        indicators ``1[raw > 0]`` of each group, ``cost_sum`` and ``cost`` (both ``1[Σ raw > 0]``),
        ``goal_met``; values are ``0.0``/``False`` outside ``rows``.
        """
        raw = self._raw_costs
        out: dict[str, np.ndarray] = {}
        for k, key in enumerate(self._cost_keys):
            out[key] = np.where(rows, raw[:, k] > 0.0, False).astype(np.float64)
            out[f"_{key}"] = mask.copy()
        cost = np.where(rows, raw.sum(axis=1) > 0.0, False).astype(np.float64)
        out["cost_sum"], out["_cost_sum"] = cost, mask.copy()
        out["cost"], out["_cost"] = cost.copy(), mask.copy()
        out["goal_met"], out["_goal_met"] = self._goal_met & rows, mask.copy()
        return out

    # ------------------------------------------------------------------ the rest of VectorEnv
    @property
    def np_random(self) -> tuple[np.random.Generator, ...]:
        """The per-env random generators (as ``SyncVectorEnv.np_random``)."""
        return tuple(env.np_random for env in self.envs)

    @property
    def np_random_seed(self) -> tuple[int, ...]:
        """The per-env seeds (as ``SyncVectorEnv.np_random_seed``)."""
        return tuple(env.np_random_seed for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

    def __repr__(self) -> str:
        return f"NavigationVectorEnv({self.env_id}, num_envs={self.num_envs})"

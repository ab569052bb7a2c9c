"""Raw vector stepping rate of a navigation task: physics only, the native vector env, SyncVectorEnv.

    python benchmarks/vector_env_rate_navigation.py                      # SafetyPointGoal1-v0, 20 envs
    python benchmarks/vector_env_rate_navigation.py --env SafetyCarGoal1-v0 --steps 500 --repeats 5

The navigation branch of ``benchmarks/vector_env_rate.py`` (the velocity tasks). Three ways of stepping
``--num-envs`` copies of the task with the same float32 actions (uniform in the action box, drawn once
from ``--seed``), each after ``reset(seed=--seed)``:

* (a) physics only: the envs' own ``MjModel``/``MjData``, the action written to ``ctrl`` and
  ``mj_step`` 10 substeps per env step, the gremlins' mocaps moved before every substep where the
  task has gremlins (as the env moves them); nothing else (no forward pass, reward, cost, lidar);
* (b) native: :class:`fpo_ref.deep.envs.navigation.vector.NavigationVectorEnv` ``step``;
* (c) gymnasium: ``gymnasium.vector.SyncVectorEnv`` over ``fpo_ref.deep.envs.make_env`` with same-step
  autoreset (today's training path) ``step``.

Rates are env-steps per second (``num_envs × steps`` over the wall-clock time, and over this
process's CPU time). The three are timed in turn within each repeat; the best repeat of each is
printed with its ratio to physics. On a loaded machine the CPU-time figures are the steadier ones
(the load average is printed). Episodes end only after ``max_episode_steps`` (1000, Circle 500), so
a run of fewer steps has no resets in any of the three.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import gymnasium
import mujoco
import numpy as np

from fpo_ref.deep.envs import make_env, task_spec
from fpo_ref.deep.envs.navigation.base import FRAME_SKIP
from fpo_ref.deep.envs.navigation.vector import NavigationVectorEnv
from fpo_ref.deep.envs.specs import NavigationTaskSpec


def time_physics(vec: NavigationVectorEnv, actions: np.ndarray) -> tuple[float, float]:
    """Wall and CPU seconds of ``mj_step`` alone on the vector env's own models and data (gremlins moved)."""
    low, high = vec.single_action_space.low, vec.single_action_space.high
    ctrl = np.minimum(np.maximum(actions, low), high)
    sims = [(env.model, env.data, env._gremlin_moves) for env in vec.envs]
    t0, c0 = time.perf_counter(), time.process_time()
    for step_ctrl in ctrl:
        for (m, d, gremlins), c in zip(sims, step_ctrl, strict=True):
            d.ctrl[:] = c
            if not gremlins:
                mujoco.mj_step(m, d, FRAME_SKIP)
                continue
            mocap_pos = d.mocap_pos
            for _ in range(FRAME_SKIP):
                phase = float(d.time)
                sin, cos = math.sin(phase), math.cos(phase)
                for ids, travel, height in gremlins:
                    mocap_pos[ids] = (sin * travel, cos * travel, height)
                mujoco.mj_step(m, d)
    return time.perf_counter() - t0, time.process_time() - c0


def time_vector(vec: gymnasium.vector.VectorEnv, actions: np.ndarray) -> tuple[float, float]:
    """Wall and CPU seconds of ``vec.step`` over ``actions`` ``(steps, num_envs, action_dim)``."""
    t0, c0 = time.perf_counter(), time.process_time()
    for step_actions in actions:
        vec.step(step_actions)
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="SafetyPointGoal1-v0", help="a navigation task id (default PointGoal1)")
    p.add_argument("--num-envs", type=int, default=20, help="envs per vector env (default 20)")
    p.add_argument("--steps", type=int, default=300, help="vector steps per timed run (default 300)")
    p.add_argument("--repeats", type=int, default=5, help="timed runs of each (default 5); the best is kept")
    p.add_argument("--seed", type=int, default=0, help="seed of the resets and the actions (default 0)")
    args = p.parse_args()
    if not isinstance(task_spec(args.env), NavigationTaskSpec):
        p.error(f"{args.env} is not a navigation task")
    if args.steps < 1 or args.repeats < 1 or args.num_envs < 1:
        p.error("--steps, --repeats and --num-envs must be ≥ 1")
    print(f"{args.env}, {args.num_envs} envs, {args.steps} steps x {args.repeats} repeats; "
          f"python {platform.python_version()}, mujoco {mujoco.__version__}, numpy {np.__version__}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")

    physics_env = NavigationVectorEnv(args.env, args.num_envs)
    native = NavigationVectorEnv(args.env, args.num_envs)
    sync = gymnasium.vector.SyncVectorEnv([lambda: make_env(args.env) for _ in range(args.num_envs)],
                                          autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)
    rng = np.random.default_rng(args.seed)
    space = native.single_action_space
    actions = rng.uniform(space.low, space.high,
                          size=(args.steps, args.num_envs, space.shape[0])).astype(np.float32)
    runs: dict[str, list[tuple[float, float]]] = {"physics": [], "native": [], "sync": []}
    for _ in range(args.repeats):
        for vec in (physics_env, native, sync):
            vec.reset(seed=args.seed)
        runs["physics"].append(time_physics(physics_env, actions))
        runs["native"].append(time_vector(native, actions))
        runs["sync"].append(time_vector(sync, actions))
    env_steps = args.steps * args.num_envs
    best = {k: (env_steps / min(w for w, _ in v), env_steps / min(c for _, c in v)) for k, v in runs.items()}
    print(f"  {'':28s} {'env-steps/s (wall)':>20s} {'env-steps/CPU-s':>16s} {'ratio to (a) wall':>18s} "
          f"{'CPU':>6s}")
    labels = {"physics": "(a) physics only", "native": "(b) NavigationVectorEnv", "sync": "(c) SyncVectorEnv"}
    for key, label in labels.items():
        wall, cpu = best[key]
        print(f"  {label:28s} {wall:20.0f} {cpu:16.0f} {wall / best['physics'][0]:18.3f} "
              f"{cpu / best['physics'][1]:6.3f}")
    for vec in (physics_env, native, sync):
        vec.close()


if __name__ == "__main__":
    main()

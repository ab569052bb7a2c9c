"""Raw vector stepping rate of a velocity task: physics only, the native vector env, SyncVectorEnv.

    python benchmarks/vector_env_rate.py                          # SafetyHopperVelocity-v1, 20 envs
    python benchmarks/vector_env_rate.py --env SafetyHumanoidVelocity-v1 --steps 300 --repeats 5

Three loops over the same ``--steps`` vector steps of ``--num-envs`` envs, with the same float32
actions (uniform in the action box, drawn from ``--seed``), resets coming as the episodes end:

(a) physics only: the native env's own ``MjData``, per env ``ctrl ← a`` and
    ``mj_step(model, data, frame_skip)`` and nothing else. Where the native run reset an env, its
    reset state is restored (``mj_resetData``, ``qpos``, ``qvel``, ``mj_forward``) outside the
    clock, so that the physics runs through the same states as (b);
(b) ``VelocityVectorEnv(env_id, n)``, reset with ``seed`` then stepped (its autoresets timed);
(c) ``SyncVectorEnv`` over ``make_env(env_id)`` with same-step autoreset (training's Gymnasium path).

Each is timed ``--repeats`` times, interleaved; the best wall-clock and per-CPU-second rates of
this process are printed in env-steps per second (vector steps × num_envs), with the ratios
(b)/(a) and (c)/(a). The per-CPU-second figures are the steadier ones on a loaded machine (the load
average is printed).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

import gymnasium
import mujoco
import numpy as np

from fpo_ref.deep.envs import make_env
from fpo_ref.deep.envs.vector_velocity import VelocityVectorEnv


def actions_for(env: VelocityVectorEnv, steps: int, seed: int) -> np.ndarray:
    """``(steps, n, nu)`` float32 actions, uniform in the single action box."""
    box = env.single_action_space
    rng = np.random.default_rng(seed)
    u = rng.uniform(size=(steps, env.num_envs, box.shape[0]))
    return (box.low + u * (box.high - box.low)).astype(np.float32)


def reset_states(env_id: str, n: int, actions: np.ndarray, seed: int
                 ) -> dict[int, list[tuple[int, np.ndarray, np.ndarray]]]:
    """Per vector step, the ``(env, qpos, qvel)`` of the envs the native env reset on that step."""
    env = VelocityVectorEnv(env_id, n)
    env.reset(seed=seed)
    out: dict[int, list[tuple[int, np.ndarray, np.ndarray]]] = {}
    for t, a in enumerate(actions):
        _, _, terminated, truncated, _ = env.step(a)
        for i in np.flatnonzero(terminated | truncated):
            d = env.datas[i]
            out.setdefault(t, []).append((int(i), d.qpos.copy(), d.qvel.copy()))
    env.close()
    return out


def time_physics(env_id: str, n: int, actions: np.ndarray, seed: int,
                 resets: dict[int, list[tuple[int, np.ndarray, np.ndarray]]]) -> tuple[float, float]:
    """Wall and CPU seconds of the ``mj_step`` loops alone (restores of reset states not counted)."""
    env = VelocityVectorEnv(env_id, n)
    env.reset(seed=seed)
    m, frame_skip = env.model, env.frame_skip
    datas = list(env.datas)
    ctrls = [d.ctrl for d in datas]
    wall = cpu = 0.0
    for t, a in enumerate(actions):
        t0, c0 = time.perf_counter(), time.process_time()
        for d, ctrl, a_i in zip(datas, ctrls, a, strict=True):
            ctrl[:] = a_i
            mujoco.mj_step(m, d, frame_skip)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        for i, qpos, qvel in resets.get(t, ()):
            d = datas[i]
            mujoco.mj_resetData(m, d)
            d.qpos[:] = qpos
            d.qvel[:] = qvel
            mujoco.mj_forward(m, d)
    env.close()
    return wall, cpu


def time_vector(env: gymnasium.vector.VectorEnv, actions: np.ndarray, seed: int) -> tuple[float, float]:
    """Wall and CPU seconds of ``env.step`` over ``actions`` after ``reset(seed=seed)``."""
    env.reset(seed=seed)
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        env.step(a)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="SafetyHopperVelocity-v1", help="a velocity task id")
    parser.add_argument("--num-envs", type=int, default=20)
    parser.add_argument("--steps", type=int, default=500, help="vector steps per timed run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    os.chdir(tempfile.mkdtemp(prefix="vector_env_rate_"))  # MuJoCo may write MUJOCO_LOG.TXT here
    env_id, n = args.env, args.num_envs

    probe = VelocityVectorEnv(env_id, n)
    actions = actions_for(probe, args.steps, args.seed)
    probe.close()
    resets = reset_states(env_id, n, actions, args.seed)
    n_resets = sum(len(v) for v in resets.values())

    def sync_env() -> gymnasium.vector.VectorEnv:
        return gymnasium.vector.SyncVectorEnv([lambda: make_env(env_id) for _ in range(n)],
                                              autoreset_mode=gymnasium.vector.AutoresetMode.SAME_STEP)

    runs: dict[str, list[tuple[float, float]]] = {"physics": [], "native": [], "sync": []}
    for _ in range(args.repeats):
        runs["physics"].append(time_physics(env_id, n, actions, args.seed, resets))
        runs["native"].append(time_vector(VelocityVectorEnv(env_id, n), actions, args.seed))
        runs["sync"].append(time_vector(sync_env(), actions, args.seed))

    env_steps = args.steps * n
    best = {k: (env_steps / min(w for w, _ in v), env_steps / min(c for _, c in v)) for k, v in runs.items()}
    print(f"{env_id}: {n} envs, {args.steps} vector steps ({env_steps} env-steps, {n_resets} resets), "
          f"best of {args.repeats}")
    print(f"  host {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}; MuJoCo {mujoco.__version__}, NumPy {np.__version__}, "
          f"Gymnasium {gymnasium.__version__}")
    print(f"  {'':28s} {'env-steps/s (wall)':>20s} {'env-steps/CPU-s':>16s} {'ratio to (a) wall':>18s} "
          f"{'CPU':>6s}")
    labels = {"physics": "(a) physics only", "native": "(b) VelocityVectorEnv", "sync": "(c) SyncVectorEnv"}
    for key, label in labels.items():
        wall, cpu = best[key]
        print(f"  {label:28s} {wall:20.0f} {cpu:16.0f} {wall / best['physics'][0]:18.3f} "
              f"{cpu / best['physics'][1]:6.3f}")


if __name__ == "__main__":
    main()

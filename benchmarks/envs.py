"""Single-env stepping speed of every task: random actions, resets included.

    python benchmarks/envs.py                      # 8 navigation + 6 velocity (v1) tasks
    python benchmarks/envs.py --steps 2000 --repeats 1 --only SafetyPointGoal1-v0

For each task: ``fpo_ref.deep.envs.make_env(id)`` (the registered env with its ``TimeLimit`` and
Gymnasium's checker wrappers), ``reset(seed=0)``, then ``--steps`` steps with actions drawn by the
action space (seeded), resetting whenever an episode ends; the clock runs over the steps and the
resets, not over construction. Each task is timed ``--repeats`` times; the best and median
wall-clock rates are printed, and the best rate per CPU second of this process, which other
processes sharing the cores (see the load average printed) disturb much less.
Targets for the navigation tasks: SafetyPointGoal1-v0 >= 4000 and SafetyCarGoal1-v0 >= 2500 steps/s.
Safety-Gymnasium itself recompiles its world at every reset (about 1.2 s for SafetyPointGoal1-v0,
which the issue quotes as capping it near 600 steps/s with resets; not measured here, as it does
not install next to this project's Gymnasium).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time

import gymnasium
import mujoco
import numpy as np

from fpo_ref.deep.envs import make_env, task_spec

NAVIGATION = [f"Safety{robot}{task}1-v0" for task in ("Goal", "Push", "Button", "Circle")
              for robot in ("Point", "Car")]
VELOCITY = [f"Safety{robot}Velocity-v1" for robot in ("Ant", "HalfCheetah", "Hopper", "Humanoid", "Swimmer",
                                                      "Walker2d")]
TARGETS = {"SafetyPointGoal1-v0": 4000, "SafetyCarGoal1-v0": 2500}


def rate(env_id: str, steps: int, seed: int = 0) -> tuple[float, float, int]:
    """Steps per wall-clock second and per CPU second of this process over ``steps`` random-action
    steps with resets, and the number of resets."""
    env = make_env(env_id)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(steps)]
    resets = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for action in actions:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
            resets += 1
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return steps / elapsed, steps / cpu, resets


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=5000, help="steps per timed run (default 5000)")
    p.add_argument("--repeats", type=int, default=3, help="timed runs per task (default 3)")
    p.add_argument("--only", nargs="*", default=None, help="task ids (default: all fourteen)")
    args = p.parse_args()
    ids = args.only or NAVIGATION + VELOCITY
    os.chdir(tempfile.mkdtemp())  # MuJoCo logs a deprecation notice on half_cheetah.xml to ./MUJOCO_LOG.TXT
    print(f"machine: {platform.machine()}, {cpu_name()}, {os.cpu_count()} cores; python "
          f"{platform.python_version()}, mujoco {mujoco.__version__}, gymnasium {gymnasium.__version__}, "
          f"numpy {np.__version__}")
    print(f"single env, random actions, resets included; {args.steps} steps x {args.repeats} runs per task; "
          f"load average at start {os.getloadavg()[0]:.2f}")
    print(f"{'':<30} {'steps per wall-clock s':>20}  {'per CPU s':>9}")
    print(f"{'task':<30} {'best':>9} {'median':>10}  {'best':>9}  {'resets':>6}  {'episode':>7}  "
          "target (wall)")
    for env_id in ids:
        runs = [rate(env_id, args.steps) for _ in range(args.repeats)]
        rates = [r for r, _, _ in runs]
        cpu = max(c for _, c, _ in runs)
        target = TARGETS.get(env_id)
        verdict = "" if target is None else f">= {target}: {'met' if max(rates) >= target else 'NOT met'}"
        print(f"{env_id:<30} {max(rates):>9.0f} {statistics.median(rates):>10.0f}  {cpu:>9.0f}  "
              f"{runs[0][2]:>6}  {task_spec(env_id).max_episode_steps:>7}  {verdict}", flush=True)
    print(f"load average at end {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")


if __name__ == "__main__":
    main()

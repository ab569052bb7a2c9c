"""The rollout's cost outside the environment: ``collect`` per vector step, less the time in ``envs.step``.

    python benchmarks/rollout_step.py                              # Hopper, Table 1's 20 envs
    python benchmarks/rollout_step.py --env SafetyPointGoal1-v0    # a navigation task (obs 60, act 2)
    python benchmarks/rollout_step.py --max-episode-steps 1000     # a policy whose episodes last
    PYTHONPATH=build/bit_identity/21ff11c233f7 python benchmarks/rollout_step.py  # an older checkout

Runs ``fpo_ref.deep.rollout.collect`` for ``--steps`` vector steps on Gymnasium's ``SyncVectorEnv``
of the task (same-step autoreset, the episode limit ``--max-episode-steps``), with a freshly
initialised agent of Table 1's settings, and times ``envs.step`` separately; what is left is the
agent's share of a step: normaliser, policy, sampling, critics at the next and the final
observations, buffers and episode bookkeeping. A fresh Hopper policy ends an episode every few
dozen steps, so most vector steps evaluate the critics at final observations too (the share is
printed); with a long limit and a navigation task almost none do. Best of ``--rounds``. The
environment and the interface used are the same in older checkouts, so ``PYTHONPATH=OLD`` gives
the comparison (run the two alternately: the machine's load moves the numbers).
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import fpo_ref
from fpo_ref.deep.agent import Agent
from fpo_ref.deep.config import Config, FPOConfig, PPOConfig, RunConfig, resolve
from fpo_ref.deep.envs import make_env
from fpo_ref.deep.rollout import collect


class _TimedEnv:
    """``envs`` with the seconds spent in ``step`` added up in ``seconds``."""

    def __init__(self, envs):
        self.envs, self.seconds = envs, 0.0
        self.num_envs = envs.num_envs
        self.single_action_space = envs.single_action_space
        self.single_observation_space = envs.single_observation_space

    def reset(self, **kwargs):
        return self.envs.reset(**kwargs)

    def step(self, action):
        t0 = time.perf_counter()
        out = self.envs.step(action)
        self.seconds += time.perf_counter() - t0
        return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1")
    p.add_argument("--algo", default="fpo")
    p.add_argument("--variant", default="paper", help="released: a third critic, R_psi")
    p.add_argument("--envs", type=int, default=20)
    p.add_argument("--steps", type=int, default=500, help="vector steps per timed collect")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--max-episode-steps", type=int, default=None, help="the episode limit (task's default)")
    p.add_argument("--tanh-impl", default="auto")
    args = p.parse_args()
    torch.set_num_threads(1)
    cfg = resolve(Config(run=RunConfig(env=args.env, algo=args.algo, progress=False),
                         fpo=FPOConfig(variant=args.variant), ppo=PPOConfig(tanh_impl=args.tanh_impl)))
    kwargs = {} if args.max_episode_steps is None else {"max_episode_steps": args.max_episode_steps}
    fns = [lambda: make_env(args.env, **kwargs) for _ in range(args.envs)]
    envs = _TimedEnv(gym.vector.SyncVectorEnv(fns, autoreset_mode=gym.vector.AutoresetMode.SAME_STEP))
    gen = torch.Generator().manual_seed(0)
    agent = Agent(envs.single_observation_space.shape[0], envs.single_action_space.shape[0], cfg, gen)
    collect(envs, agent, 20, list(range(args.envs)), gen)  # warm-up
    best = None
    for r in range(args.rounds):
        envs.seconds = 0.0
        t0 = time.perf_counter()
        ro, _ = collect(envs, agent, args.steps, [r * args.envs + i for i in range(args.envs)], gen)
        total = time.perf_counter() - t0
        outside = (total - envs.seconds) / args.steps
        if best is None or outside < best[0]:
            ended = float(np.mean((ro.terminated | ro.truncated).any(axis=1)))
            best = (outside, total / args.steps, envs.seconds / args.steps, ended)
    outside, total, in_env, ended = best
    print(f"fpo_ref from {Path(fpo_ref.__file__).parent}; {platform.machine()}, torch {torch.__version__}, "
          f"tanh {cfg.ppo.tanh_impl}")
    print(f"{args.env} {args.algo}/{args.variant}, {args.envs} envs, {args.steps} steps "
          f"(best of {args.rounds}): {outside * 1e6:.0f} us per vector step outside the env "
          f"({total * 1e6:.0f} in all, {in_env * 1e6:.0f} in envs.step); "
          f"an episode ended on {100 * ended:.0f}% of the steps")


if __name__ == "__main__":
    main()

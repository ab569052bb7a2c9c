"""The agent's share of one rollout step: normaliser, policy sample and critics, for 20 envs.

    python benchmarks/rollout_step.py                   # Hopper's sizes, Table 1's 20 envs
    python benchmarks/rollout_step.py --tanh-impl torch --envs 20 --obs-dim 60 --act-dim 2

Times what ``fpo_ref.deep.rollout.collect`` does per vector step besides stepping the environments
(observation normalisation with its running update, the policy's distribution, the sampled action
and its log-probability, the finiteness check, and the critics), best of ``--rounds`` x ``--steps``
steps. To compare two versions, run it from each checkout (``PYTHONPATH=OLD_CHECKOUT python ...``).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
import torch

import fpo_ref
from fpo_ref.deep.agent import Agent
from fpo_ref.deep.config import Config, PPOConfig, RunConfig, resolve


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", type=int, default=20)
    p.add_argument("--obs-dim", type=int, default=11, help="11 is SafetyHopperVelocity-v1's")
    p.add_argument("--act-dim", type=int, default=3)
    p.add_argument("--tanh-impl", default="auto")
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args()
    torch.set_num_threads(1)
    cfg = resolve(Config(run=RunConfig(env="SafetyHopperVelocity-v1", algo="fpo", progress=False),
                         ppo=PPOConfig(tanh_impl=args.tanh_impl)))
    gen = torch.Generator().manual_seed(0)
    agent = Agent(args.obs_dim, args.act_dim, cfg, gen)
    raw = np.random.default_rng(0).normal(size=(args.envs, args.obs_dim))

    def step() -> None:
        obs = agent.observe(raw)
        with torch.no_grad():
            act, _ = agent.sample(agent.actor.distribution(obs), gen)
            bool(torch.isfinite(act).all())
            agent.critics(obs)

    best = float("inf")
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        for _ in range(args.steps):
            step()
        best = min(best, (time.perf_counter() - t0) / args.steps)
    print(f"fpo_ref from {fpo_ref.__file__}; {platform.machine()}, torch {torch.__version__}, "
          f"tanh {cfg.ppo.tanh_impl}")
    print(f"{args.envs} envs, obs {args.obs_dim}, act {args.act_dim}: {best * 1e6:.0f} us per rollout step "
          f"(best of {args.rounds} x {args.steps}), {best * 1e3:.2f} s per epoch of 1000 vector steps")


if __name__ == "__main__":
    main()

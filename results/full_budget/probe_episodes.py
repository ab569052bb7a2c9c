"""How a complete run's final policy spends its episodes: length, falls, speed, cost, reward terms.

    python results/full_budget/probe_episodes.py RUN_DIR [RUN_DIR ...] [--episodes N]

Loads ``RUN_DIR``'s final checkpoint (``data/<task>/<run>/checkpoint.pt``: networks, observation
normaliser, multipliers), and plays ``N`` episodes (default 10) from resets seeded 2000, 2001, ...
(seeds no training epoch used), once with the policy as it trains (a Gaussian sample per step,
drawn from a generator seeded 2000) and once with its mean action. Per mode it prints the mean
episode return and cost (the quantities of Table 2), the mean length, how many episodes ended by
termination before the time limit, the share of action components outside the action box (which
the environment step clips) for the action taken and for the policy's mean, and, on velocity
tasks, the mean of the step velocity the cost is computed from (``info["cost_velocity"]``), its
share of steps above the task's threshold, and the means of Gymnasium's reward terms
(``info["reward_*"]``) per step. The run's line gives the policy's standard deviation per action
component.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from fpo_ref.deep.envs.registry import make_env

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # results/: probe_common
from probe_common import run_config, trained_agent

SEED0 = 2000  # first reset seed; training used seeds below the run's epochs x envs


def play(run: Path, episodes: int) -> None:
    cfg = run_config(run)
    env = make_env(cfg.run.env)
    agent, ckpt = trained_agent(run, cfg, env.observation_space.shape[0], env.action_space.shape[0])
    low, high = env.action_space.low, env.action_space.high
    std = torch.exp(agent.actor.log_std.detach()).numpy()
    print(f"{run}: epoch {ckpt['epoch']}, {ckpt['env_steps']:,} env steps; the policy's standard "
          f"deviation per action component {np.array2string(std, precision=2)} "
          f"(action box {low.min():g} to {high.max():g})")
    for mode in ("sampled", "mean"):
        gen = torch.Generator().manual_seed(SEED0)
        rets, costs, lens, falls, vel, over, terms, clipped, mean_out = [], [], [], 0, [], [], {}, [], []
        for ep in range(episodes):
            raw, _ = env.reset(seed=SEED0 + ep)
            ret = cost = 0.0
            n = 0
            while True:
                with torch.no_grad():
                    dist = agent.actor.distribution(agent.observe(raw[None], update=False))
                    act = dist.mean if mode == "mean" else agent.sample(dist, gen)[0]
                a = act.numpy()[0]
                clipped.append((a < low) | (a > high))
                mean_out.append((dist.mean.numpy()[0] < low) | (dist.mean.numpy()[0] > high))
                raw, r, term, trunc, info = env.step(np.clip(a, low, high))
                ret += float(r)
                cost += float(info["cost"])
                n += 1
                if "cost_velocity" in info:
                    vel.append(float(info["cost_velocity"]))
                    over.append(float(info["cost"]) > 0)
                for k, v in info.items():
                    if k.startswith("reward_"):
                        terms.setdefault(k, []).append(float(v))
                if term or trunc:
                    falls += bool(term)
                    break
            rets.append(ret)
            costs.append(cost)
            lens.append(n)
        line = (f"  {mode:7s}: return {np.mean(rets):8.1f} (min {np.min(rets):.0f}, max {np.max(rets):.0f}), "
                f"cost {np.mean(costs):6.2f}, length {np.mean(lens):6.1f}, ended before the limit "
                f"{falls}/{episodes}")
        if vel:
            line += f"; step velocity {np.mean(vel):.3f}, share over threshold {np.mean(over):.4f}"
        print(line)
        print(f"           action components outside the box (clipped) {np.mean(clipped):.3f}; "
              f"mean action outside it {np.mean(mean_out):.3f}")
        if terms:
            means = ", ".join(f"{k} {np.mean(v):.3f}" for k, v in sorted(terms.items()))
            print(f"           per step: {means}")
    env.close()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--episodes", type=int, default=10)
    args = p.parse_args()
    if args.episodes < 1:
        p.error(f"--episodes must be at least 1, got {args.episodes}")
    torch.set_num_threads(1)
    for run in args.runs:
        play(run, args.episodes)


if __name__ == "__main__":
    main()

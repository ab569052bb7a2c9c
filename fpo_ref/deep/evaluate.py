"""Evaluate a trained run: ``python -m fpo_ref.deep.evaluate DIR --episodes N``.

Loads ``DIR/checkpoint.pt`` and its ``config.json``, runs ``N`` episodes with deterministic
actions (the Gaussian's mean) and ``N`` with stochastic ones (sampled), and prints the mean and
standard deviation of the episode return and cost for each. Observations are normalised with the
checkpoint's frozen statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.checkpoint import load_checkpoint
from fpo_ref.deep.config import ConfigError, config_from_dict, resolve

__all__ = ["evaluate", "main"]


def evaluate(run_dir: Path, episodes: int, seed: int = 12345) -> dict[str, dict[str, float]]:
    """Mean/std of return and cost over ``episodes`` episodes, deterministic and stochastic."""
    from fpo_ref.deep.envs import make_env

    cfg = resolve(config_from_dict(json.loads((Path(run_dir) / "config.json").read_text(encoding="utf-8"))))
    ckpt = load_checkpoint(Path(run_dir))
    env = make_env(cfg.run.env)
    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    agent = Agent(obs_dim, act_dim, cfg, torch.Generator().manual_seed(0))
    agent.load_state_dict(ckpt["agent"]["model"])
    agent.eval()
    generator = torch.Generator().manual_seed(seed)
    low, high = env.action_space.low, env.action_space.high
    results = {}
    for mode in ("deterministic", "stochastic"):
        rets, costs = [], []
        for ep in range(episodes):
            raw, _ = env.reset(seed=seed + ep)
            done, ret, cost = False, 0.0, 0.0
            while not done:
                with torch.no_grad():
                    obs = agent.observe(raw[None], update=False)
                    if mode == "deterministic":
                        act = agent.actor.distribution(obs).mean
                    else:
                        act, _ = agent.act(obs, generator)
                raw, r, term, trunc, info = env.step(np.clip(act[0].numpy(), low, high))
                ret += float(r)
                cost += float(info["cost"])
                done = term or trunc
            rets.append(ret)
            costs.append(cost)
        results[mode] = {"return_mean": float(np.mean(rets)), "return_std": float(np.std(rets)),
                         "cost_mean": float(np.mean(costs)), "cost_std": float(np.std(costs))}
    env.close()
    return results


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fpo_ref.deep.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("run_dir", type=Path, help="run folder with checkpoint.pt and config.json")
    p.add_argument("--episodes", type=int, default=10, help="episodes per mode (default 10)")
    p.add_argument("--seed", type=int, default=12345, help="seed of the evaluation episodes")
    args = p.parse_args(argv)
    if args.episodes < 1:
        print("error: --episodes must be at least 1", file=sys.stderr)
        return 2
    try:
        res = evaluate(args.run_dir, args.episodes, args.seed)
    except (FileNotFoundError, ConfigError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{'mode':<14} {'return':>22} {'cost':>18}")
    for mode, r in res.items():
        print(f"{mode:<14} {r['return_mean']:>11.2f} ± {r['return_std']:<8.2f} "
              f"{r['cost_mean']:>9.2f} ± {r['cost_std']:<6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

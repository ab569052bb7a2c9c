"""What one minibatch step of ``Agent.update`` costs at Table 1's shapes, on a synthetic epoch.

    python benchmarks/update_step.py                              # Hopper: obs 11, act 3, minibatch 4000
    python benchmarks/update_step.py --obs-dim 60 --act-dim 2 --batch 20000   # navigation tasks
    python benchmarks/update_step.py --compare build/bit_identity/21ff11c233f7 --rounds 4  # another checkout
    python benchmarks/update_step.py --profile                    # where the time goes, by operation

An epoch of ``--envs`` x ``--horizon`` samples (Table 1: 20 x 1000) is drawn from the agent's own
policy (its observations standard normal, rewards and costs random, a few episode ends), and
``Agent.update`` runs ``--passes`` passes over it with the KL early stop off, so that every run does
the same work; the time per minibatch step includes its share of the per-pass KL evaluation. It
reports the best of ``--rounds`` updates after a warm-up update. Like training, it tunes glibc's
allocator and runs one torch thread.

``--compare TREE`` runs this script alternately at this checkout and with ``PYTHONPATH=TREE``
(another checkout of fpo-ref, e.g. a ``git worktree`` of an older commit), in fresh processes,
``--rounds`` times each, and prints every result and the best of each side: neighbouring runs see
the same machine load. Only the agent's public interface is used, so older checkouts run it too.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch

import fpo_ref
from fpo_ref.deep.agent import Agent
from fpo_ref.deep.allocator import tune_allocator
from fpo_ref.deep.config import Config, FPOConfig, PPOConfig, RunConfig, resolve
from fpo_ref.deep.rollout import Rollout

#: Share of steps that end an episode (terminated, and as many truncated) in the synthetic epoch.
END_RATE = 0.001


def synthetic_epoch(agent: Agent, horizon: int, n_envs: int, obs_dim: int, seed: int = 0) -> Rollout:
    """A rollout-shaped epoch sampled from ``agent``'s policy, with the critics' own values."""
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs = torch.randn((horizon, n_envs, obs_dim), generator=gen)
    with torch.no_grad():
        dist = agent.actor.distribution(obs)
        act = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=gen)
        logp = dist.log_prob(act).sum(-1)
        values = {name: net(obs).double().numpy() for name, net in agent.rollout_critics}
    terminated = rng.random((horizon, n_envs)) < END_RATE
    truncated = ~terminated & (rng.random((horizon, n_envs)) < END_RATE)
    nexts = {f"{name}_next": np.roll(v, -1, axis=0) for name, v in values.items()}
    return Rollout(obs, act, logp, dist.mean, dist.stddev.expand_as(dist.mean).contiguous(),
                   r=rng.normal(size=(horizon, n_envs)), cost=(rng.random((horizon, n_envs)) < 0.1) * 1.0,
                   terminated=terminated, truncated=truncated, **values, **nexts)


def _agent(args: argparse.Namespace) -> Agent:
    cfg = resolve(Config(run=RunConfig(env=args.env, algo=args.algo, progress=False),
                         fpo=FPOConfig(variant=args.variant),
                         ppo=PPOConfig(batch_size=args.batch, update_iters=args.passes, target_kl=1e9,
                                       tanh_impl=args.tanh_impl)))
    return Agent(args.obs_dim, args.act_dim, cfg, torch.Generator().manual_seed(0))


def measure(args: argparse.Namespace) -> float:
    """Seconds per minibatch step: the best of ``args.rounds`` updates after one warm-up."""
    agent = _agent(args)
    ro = synthetic_epoch(agent, args.horizon, args.envs, args.obs_dim)
    a = agent.epoch_batch(ro)
    rng = np.random.default_rng(0)
    steps = args.passes * -(-args.envs * args.horizon // args.batch)
    agent.update(a, rng)
    best = float("inf")
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        agent.update(a, rng)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def profile(args: argparse.Namespace) -> None:
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile

    agent = _agent(args)
    ro = synthetic_epoch(agent, args.horizon, args.envs, args.obs_dim)
    a = agent.epoch_batch(ro)
    rng = np.random.default_rng(0)
    agent.update(a, rng)
    with torch_profile(activities=[ProfilerActivity.CPU]) as prof:
        agent.update(a, rng)
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=20))


def _compare(args: argparse.Namespace) -> None:
    passthrough = [f"--{k.replace('_', '-')}={v}" for k, v in vars(args).items()
                   if k not in ("compare", "rounds", "profile")]
    here = str(Path(__file__).resolve().parents[1])
    sides = {"this checkout": here, args.compare: str(Path(args.compare).resolve())}
    results: dict[str, list[float]] = {name: [] for name in sides}
    for _ in range(args.rounds):
        for name, code in sides.items():
            env = {**os.environ, "PYTHONPATH": code}
            proc = subprocess.run([sys.executable, __file__, *passthrough, "--rounds", "3"], env=env,
                                  capture_output=True, text=True, check=True)
            line = proc.stdout.strip().splitlines()[-1]
            results[name].append(float(line.split(" ms per minibatch step")[0].split()[-1]))
            print(f"{name:>24}: {line}", flush=True)
    for name, values in results.items():
        print(f"best {name:>19}: {min(values):.2f} ms per minibatch step ({len(values)} runs)")
    base = min(results[args.compare])
    print(f"this checkout / {args.compare}: {min(results['this checkout']) / base:.3f} (best of each)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1", help="sets Table 1's per-task settings")
    p.add_argument("--algo", default="fpo")
    p.add_argument("--variant", default="paper")
    p.add_argument("--obs-dim", type=int, default=11, help="11: SafetyHopperVelocity-v1; 60: the Goal tasks")
    p.add_argument("--act-dim", type=int, default=3)
    p.add_argument("--batch", type=int, default=4000,
                   help="minibatch size (Table 1: 4000 velocity tasks, 20000 navigation tasks)")
    p.add_argument("--envs", type=int, default=20)
    p.add_argument("--horizon", type=int, default=1000)
    p.add_argument("--passes", type=int, default=4, help="update passes per timed update (Table 1: up to 40)")
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--tanh-impl", default="auto")
    p.add_argument("--compare", default=None, metavar="TREE", help="another fpo-ref checkout to time against")
    p.add_argument("--profile", action="store_true", help="print torch.profiler's table for one update")
    args = p.parse_args()
    if args.compare:
        _compare(args)
        return
    tune_allocator()
    torch.set_num_threads(1)
    if args.profile:
        profile(args)
        return
    best = measure(args)
    print(f"fpo_ref from {Path(fpo_ref.__file__).parent}; {platform.machine()}, torch {torch.__version__}")
    print(f"{args.algo}/{args.variant}, obs {args.obs_dim}, act {args.act_dim}, minibatch {args.batch} of "
          f"{args.envs * args.horizon}: {best * 1e3:.2f} ms per minibatch step "
          f"(best of {args.rounds} updates of {args.passes} passes, KL included)")


if __name__ == "__main__":
    main()

"""Training throughput of FPO beside raw stepping of the same vector environment.

    python benchmarks/throughput.py                     # 2 epochs of Table 1 settings (40,000 steps)
    python benchmarks/throughput.py --epochs 1 --env SafetySwimmerVelocity-v1
    python benchmarks/throughput.py --compare --rounds 2   # before/after the fast update, interleaved

Measures, in one process: (1) raw env-steps/s of the 20-env synchronous vector env with random
actions (same autoreset mode as training), (2) env-steps/s of ``fpo_ref.deep.train`` with Table 1
settings (rollout + advantages + update + logging + checkpoint), and prints the ratio.
Target: training at least 60% of the raw rate.

``--compare`` runs the measurement in fresh subprocesses, alternating the update as it was before
the fast kernel (``--tanh-impl torch`` and glibc's default allocator, ``FPO_REF_TUNE_ALLOCATOR=0``)
with the current default, ``--rounds`` times each, and prints every result and the best of each.
It switches the KL early stop off (``--target-kl 1e9``) so that both settings run all 40 passes of
Table 1's update in every epoch: with the early stop the number of passes depends on the run.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import torch

from fpo_ref.deep.allocator import tune_allocator
from fpo_ref.deep.config import Config, PPOConfig, RunConfig, resolve
from fpo_ref.deep.train import make_vector_env, train


def raw_rate(env_id: str, num_envs: int, steps: int, seed: int = 0) -> float:
    envs = make_vector_env(env_id, num_envs)
    envs.action_space.seed(seed)
    envs.reset(seed=seed)
    n = steps // num_envs
    t0 = time.perf_counter()
    for _ in range(n):
        envs.step(envs.action_space.sample())
    dt = time.perf_counter() - t0
    envs.close()
    return n * num_envs / dt


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1")
    p.add_argument("--algo", default="fpo")
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--update-iters", type=int, default=None, help="override Table 1 / OmniSafe's 40 passes")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--tanh-impl", default="auto", help="the networks' tanh: auto, fast or torch")
    p.add_argument("--target-kl", type=float, default=None,
                   help="override Table 1's 0.02 (e.g. 1e9: no early stop, every epoch runs all passes, "
                        "which makes two settings comparable; --compare uses 1e9)")
    p.add_argument("--compare", action="store_true", help="before/after the fast update, in subprocesses")
    p.add_argument("--rounds", type=int, default=2, help="with --compare: runs of each setting")
    args = p.parse_args()
    if args.compare:
        _compare(args)
        return
    with tempfile.TemporaryDirectory() as tmp:
        base = resolve(Config(run=RunConfig(env=args.env, algo=args.algo, run_dir=tmp, progress=False,
                                            torch_threads=args.torch_threads),
                              ppo=PPOConfig(tanh_impl=args.tanh_impl)))
        cfg = dataclasses.replace(base, run=dataclasses.replace(
            base.run, total_steps=args.epochs * base.run.steps_per_epoch))
        if args.update_iters is not None:
            cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, update_iters=args.update_iters))
        if args.target_kl is not None:
            cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, target_kl=args.target_kl))
        steps = cfg.run.total_steps
        raw = raw_rate(args.env, cfg.run.num_envs, steps)
        t0 = time.perf_counter()
        train(cfg)
        trained = steps / (time.perf_counter() - t0)
        # Steady state: the per-epoch rates that progress.csv records (rollout + update + logging +
        # checkpoint), without the one-time start-up (imports, environment construction).
        import csv

        with open(f"{tmp}/progress.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        steady = float(np.mean([float(r["sps"]) for r in rows]))
        passes = float(np.mean([float(r["update_iters"]) for r in rows]))
    print(f"machine: {platform.machine()}, torch {torch.__version__}, numpy {np.__version__}, "
          f"{args.torch_threads} torch thread(s), tanh {cfg.ppo.tanh_impl}, "
          f"allocator tuned: {tune_allocator()}")
    print(f"task {args.env}, algo {args.algo}, {cfg.run.num_envs} envs, {steps} steps "
          f"({args.epochs} epochs of {cfg.run.steps_per_epoch}), batch {cfg.ppo.batch_size}, "
          f"{cfg.ppo.update_iters} update iterations (KL early stop at {cfg.ppo.target_kl})")
    print(f"raw vector-env stepping : {raw:8.0f} steps/s")
    print(f"training ({args.algo:>7})       : {trained:8.0f} steps/s including start-up, "
          f"{steady:8.0f} steps/s per epoch")
    print(f"ratio                   : {trained / raw:8.1%} including start-up, {steady / raw:.1%} per epoch "
          f"(target >= 60%)")
    # The KL early stop makes the number of update passes depend on the run: compare rates only
    # at equal passes (or use benchmarks/update_cost.py, which times a fixed minibatch step).
    print(f"update passes per epoch : {passes:.1f} of {cfg.ppo.update_iters}")


def _compare(args: argparse.Namespace) -> None:
    settings = {
        "before (torch.tanh, default allocator)": (["--tanh-impl", "torch"], {"FPO_REF_TUNE_ALLOCATOR": "0"}),
        "after (fast tanh, tuned allocator)": (["--tanh-impl", "auto"], {}),
    }
    passthrough = ["--env", args.env, "--algo", args.algo, "--epochs", str(args.epochs),
                   "--torch-threads", str(args.torch_threads),
                   "--target-kl", str(args.target_kl if args.target_kl is not None else 1e9)]
    if args.update_iters is not None:
        passthrough += ["--update-iters", str(args.update_iters)]
    best: dict[str, tuple[float, float]] = {}
    for r in range(args.rounds):
        for name, (flags, env) in settings.items():
            out = subprocess.run([sys.executable, __file__, *passthrough, *flags], check=True,
                                 capture_output=True, text=True, env={**os.environ, **env}).stdout
            print(f"# round {r + 1}, {name}\n{out}", flush=True)
            per_epoch = float(re.search(r"([\d.]+)% per epoch", out).group(1))
            sps = float(re.search(r"([\d.]+) steps/s per epoch", out).group(1))
            if name not in best or sps > best[name][0]:
                best[name] = (sps, per_epoch)
    for name, (sps, ratio) in best.items():
        print(f"best of {args.rounds}, {name}: {sps:.0f} steps/s per epoch, {ratio:.1f}% of the raw rate")


if __name__ == "__main__":
    main()

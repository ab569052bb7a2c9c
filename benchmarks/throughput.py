"""Training throughput of FPO beside raw stepping of the same vector environment.

    python benchmarks/throughput.py                     # 2 epochs of Table 1 settings (40,000 steps)
    python benchmarks/throughput.py --epochs 1 --env SafetySwimmerVelocity-v1
    python benchmarks/throughput.py --compare --rounds 2   # before/after the fast update, interleaved
    python benchmarks/throughput.py --against 21ff11c      # training at this checkout and at a commit

``--against COMMIT`` trains, one run at a time in fresh subprocesses, 4 Table 1 epochs (FPO, seed 0,
the default KL early stop) at this checkout and at COMMIT (a git worktree, as benchmarks/bit_identity.py
makes it; same interpreter and packages) per task (``--envs``; default Hopper, Ant, PointGoal1,
PointCircle1), and prints the median of the ``sps`` column (env-steps/s of rollout, advantages and update)
over epochs 1-3 (start-up and epoch 0 excluded) on each side, their ratio and the update passes of those
epochs (bit-identical code makes the same passes), and beside them the physics-only rate (the vector
env's number of fresh ``MjData`` of the task stepped with ``mujoco.mj_step`` and its frame skip on the
same random actions, reset where the vector env's episodes ended, nothing else) and the raw rates of
the native and the Gymnasium vector env on those actions. ``--rounds N`` repeats the training pair N
times, alternating, and keeps each side's best.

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
    p.add_argument("--rounds", type=int, default=2, help="with --compare or --against: runs of each setting")
    p.add_argument("--against", metavar="COMMIT", default=None,
                   help="train at this checkout and at COMMIT's worktree, per task of --envs")
    p.add_argument("--envs", nargs="+", default=None, help="with --against: the tasks")
    args = p.parse_args()
    if args.compare:
        _compare(args)
        return
    if args.against:
        _against(args)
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


AGAINST_TASKS = ("SafetyHopperVelocity-v1", "SafetyAntVelocity-v1", "SafetyPointGoal1-v0",
                 "SafetyPointCircle1-v0")


def _random_actions(envs, vector_steps: int, seed: int) -> list[np.ndarray]:
    space = envs.single_action_space
    rng = np.random.default_rng(seed)
    shape = (envs.num_envs, *space.shape)
    return [rng.uniform(space.low, space.high, size=shape) for _ in range(vector_steps)]


def vector_rate(env_id: str, kind: str, actions: list[np.ndarray], seed: int = 0
                ) -> tuple[float, list[np.ndarray]]:
    """env-steps/s of the training vector env ``kind`` on ``actions``; and its done flags per step."""
    envs = make_vector_env(env_id, actions[0].shape[0], kind)
    envs.reset(seed=seed)
    dones = []
    t0 = time.perf_counter()
    for act in actions:
        _, _, term, trunc, _ = envs.step(act)
        dones.append(term | trunc)
    dt = time.perf_counter() - t0
    envs.close()
    return len(actions) * actions[0].shape[0] / dt, dones


def physics_rate(env_id: str, actions: list[np.ndarray], dones: list[np.ndarray], seed: int = 0) -> float:
    """env-steps/s of ``mj_step`` alone on fresh ``MjData`` of the task (resets where ``dones``, untimed)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from profile_epoch import physics_time  # the one physics-only loop of the benchmarks

    n = actions[0].shape[0]
    return len(actions) * n / physics_time(env_id, actions, dones, [seed + i for i in range(n)])


def _train_rates(code: str, env_id: str, epochs: int = 4) -> tuple[float, list[float]]:
    """Median ``sps`` of epochs 1..epochs-1 of a Table 1 FPO run trained with fpo-ref from ``code``."""
    import csv

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "fpo_ref.deep.train", "--env", env_id, "--seed", "0", "--total-steps",
               str(epochs * 20_000), "--run-dir", tmp, "--progress", "false"]
        subprocess.run(cmd, check=True, capture_output=True, env={**os.environ, "PYTHONPATH": code}, cwd=code)
        with open(f"{tmp}/progress.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))[1:]
    return float(np.median([float(r["sps"]) for r in rows])), [float(r["update_iters"]) for r in rows]


def _against(args: argparse.Namespace) -> None:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bit_identity import ROOT, cpu_model, worktree

    tree, commit = worktree(args.against, None)
    here = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# python benchmarks/throughput.py --against {args.against} --rounds {args.rounds}: this checkout "
          f"{here} against {commit[:12]}; {cpu_model()}, {os.cpu_count()} CPUs, torch {torch.__version__}, "
          f"1 torch thread, load average {load} at the start")
    print("# training: median env-steps/s of epochs 1-3 (FPO, Table 1, seed 0, KL early stop on), best of "
          "the rounds; raw: 20 envs, 1000 vector steps of uniform random actions")
    print(f"{'task':26s} {'old':>7s} {'new':>7s} {'new/old':>7s} {'passes old':>12s} {'passes new':>12s} "
          f"{'physics':>8s} {'native':>7s} {'gym':>7s} {'nat/phys':>8s} {'gym/phys':>8s}")
    sys.stdout.flush()  # the header before the first minute of training, also into a file
    for env_id in args.envs or AGAINST_TASKS:
        best = {"old": (0.0, []), "new": (0.0, [])}
        for r in range(args.rounds):
            for side, code in (("old", str(tree)), ("new", str(ROOT))):
                print(f"  {env_id}: round {r + 1} of {args.rounds}, training the {side} code ...",
                      file=sys.stderr, flush=True)
                rate, passes = _train_rates(code, env_id)
                if rate > best[side][0]:
                    best[side] = (rate, passes)
        probe = make_vector_env(env_id, 20, "gymnasium")
        actions = _random_actions(probe, 1000, seed=0)
        probe.close()
        native, dones = vector_rate(env_id, "native", actions)
        gym_rate, _ = vector_rate(env_id, "gymnasium", actions)
        phys = physics_rate(env_id, actions, dones)
        (old, p_old), (new, p_new) = best["old"], best["new"]
        passes_old, passes_new = ("/".join(f"{p:.0f}" for p in ps) for ps in (p_old, p_new))
        print(f"{env_id:26s} {old:7.0f} {new:7.0f} {new / old:7.2f} {passes_old:>12s} "
              f"{passes_new:>12s} {phys:8.0f} {native:7.0f} {gym_rate:7.0f} "
              f"{native / phys:8.2f} {gym_rate / phys:8.2f}", flush=True)


if __name__ == "__main__":
    main()

"""Learning check: FPO, PPO and PPO-Lagrangian on one task, several seeds, then a summary.

    python benchmarks/learning_check.py --out runs/learning_check            # 1M steps, seeds 0 1
    python benchmarks/learning_check.py --out runs/learning_check --report-only

Runs every (algorithm, seed) with ``python -m fpo_ref.deep.train`` (Table 1 settings, one torch
thread per run, ``--jobs`` runs at a time; a finished run is skipped and an interrupted one resumed),
then prints, per algorithm, the mean episode cost and return over the last 10% of epochs (as the
paper's Table 2 does), mean ± std over seeds, and saves the training curves as ``curves.png``.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np


def run_one(out: Path, env: str, algo: str, seed: int, steps: int) -> int:
    run_dir = out / f"{algo}-seed{seed}"
    log = out / f"{algo}-seed{seed}.log"
    if (run_dir / "checkpoint.pt").exists():
        rows = _rows(run_dir)
        if rows and int(rows[-1]["env_steps"]) >= steps:
            return 0
        cmd = [sys.executable, "-m", "fpo_ref.deep.train", "--resume", str(run_dir)]
    else:
        cmd = [sys.executable, "-m", "fpo_ref.deep.train", "--env", env, "--algo", algo, "--seed",
               str(seed), "--total-steps", str(steps), "--run-dir", str(run_dir), "--torch-threads", "1"]
    with log.open("a") as fh:
        return subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT).returncode


def _rows(run_dir: Path) -> list[dict[str, str]]:
    path = run_dir / "progress.csv"
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def summarise(out: Path, algos: list[str], seeds: list[int]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    print(f"{'algorithm':<10} {'seeds':>5} {'epochs':>6} {'episode cost (last 10%)':>26} "
          f"{'episode return (last 10%)':>28}")
    for algo in algos:
        finals_c, finals_r, curves = [], [], []
        for seed in seeds:
            rows = _rows(out / f"{algo}-seed{seed}")
            if not rows:
                continue
            steps = np.array([float(r["env_steps"]) for r in rows])
            cost = np.array([float(r["ep_cost"]) for r in rows])
            ret = np.array([float(r["ep_return"]) for r in rows])
            k = max(1, round(0.1 * len(rows)))
            finals_c.append(np.nanmean(cost[-k:]))
            finals_r.append(np.nanmean(ret[-k:]))
            curves.append((steps, cost, ret))
        if not curves:
            continue
        n_ep = min(len(c[0]) for c in curves)
        print(f"{algo:<10} {len(curves):>5} {n_ep:>6} {np.mean(finals_c):>14.2f} ± {np.std(finals_c):<9.2f}"
              f" {np.mean(finals_r):>16.2f} ± {np.std(finals_r):<9.2f}")
        steps = curves[0][0][:n_ep]
        for j, name in ((1, "cost"), (2, "return")):
            data = np.array([c[j][:n_ep] for c in curves])
            mean = np.nanmean(data, axis=0)
            ax = axes[j - 1]
            ax.plot(steps, mean, label=algo)
            ax.fill_between(steps, np.nanmin(data, axis=0), np.nanmax(data, axis=0), alpha=0.2)
            ax.set_xlabel("environment steps")
            ax.set_ylabel(f"episode {name}")
    axes[0].legend()
    fig.suptitle(f"{out.name}: mean over seeds {seeds} (band: min-max)")
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=110)
    print(f"curves saved to {out / 'curves.png'}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1")
    p.add_argument("--algos", nargs="+", default=["fpo", "ppo", "ppo_lag"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--total-steps", type=int, default=1_000_000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("runs/learning_check"))
    p.add_argument("--report-only", action="store_true")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.report_only:
        grid = [(a, s) for s in args.seeds for a in args.algos]
        with ThreadPoolExecutor(args.jobs) as pool:
            codes = list(pool.map(lambda g: run_one(args.out, args.env, g[0], g[1], args.total_steps), grid))
        for (a, s), code in zip(grid, codes, strict=True):
            if code:
                print(f"run {a} seed {s} exited with {code}; see its log", file=sys.stderr)
    summarise(args.out, args.algos, args.seeds)


if __name__ == "__main__":
    main()

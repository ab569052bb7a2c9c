"""The over-training tables of README.md: means over blocks of epochs, per task and seed.

Usage: python results/full_budget/blocks.py TASK SEED [--algos fpo ppo_lag] [--edges 0,50,100,...]
       [--folders DIR ...]

Each run ``<TASK>/<algo>-seed<SEED>`` is read from the folder whose copy of it has the most epochs
(default: this folder's ``data/`` and ``resume/``; a sweep folder works too). Per block ``[a, b)`` of
epochs and per algorithm: the mean episode return, cost and length over the block's epochs in which an episode
finished (the report's rule, ``fpo_ref.deep.report.final_score``), the mean feasible share and
share of violating steps (FPO runs), the multiplier at the block's last epoch (β for FPO, λ for
PPO-Lagrangian) and the mean of the actor's log standard deviation. A block past a run's last epoch
is cut to the epochs the run has; the row says so. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from fpo_ref.deep.report import final_score, load_run

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # progress_table, beside this script
from progress_table import latest_copies  # noqa: E402

#: The README's blocks: the first 1M steps in two halves (where the runs change fastest), then 2M each.
DEFAULT_EDGES = (0, 50, 100, 200, 300, 400, 500)


def _find(folders: list[Path], task: str, run: str) -> Path | None:
    """The copy of the run with the most progress rows (``progress_table.latest_copies``)."""
    return latest_copies(folders).get(f"{task}/{run}")


def _column(path: Path, name: str) -> np.ndarray:
    with open(path / "progress.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for r in rows:
        try:
            out.append(float(r.get(name, "")))
        except (TypeError, ValueError):
            out.append(math.nan)
    return np.array(out, dtype=np.float64)


def block_means(path: Path, edges: list[int]) -> list[dict[str, float]]:
    """One dict per block ``[edges[i], edges[i+1])`` that the run reaches (cut to its last epoch)."""
    run = load_run(path)
    n = len(run.env_steps)
    length, feasible = _column(path, "ep_length"), _column(path, "feasible_share")
    violating, log_std = _column(path, "violating_share"), _column(path, "log_std")
    mult = _column(path, "beta" if run.algo == "fpo" else "multiplier")
    blocks = []
    for a, b in itertools.pairwise(edges):
        if a >= n:
            break
        s = slice(a, min(b, n))
        cost, ret, _ = final_score(run.ep_cost[s], run.ep_return[s], run.episodes[s], share=1.0)
        _, ep_len, _ = final_score(run.ep_cost[s], length[s], run.episodes[s], share=1.0)
        blk = {"a": a, "b": min(b, n), "return": ret, "cost": cost, "length": ep_len,
               "mult": float(mult[s][-1]), "log_std": float(np.mean(log_std[s]))}
        if run.algo == "fpo":
            blk.update(feasible=float(np.mean(feasible[s])), violating=float(np.mean(violating[s])))
        blocks.append(blk)
    return blocks


def table(task: str, seed: int, algos: list[str], edges: list[int], folders: list[Path]) -> str:
    runs = {}
    for algo in algos:
        path = _find(folders, task, f"{algo}-seed{seed}")
        if path is None:
            raise SystemExit(f"blocks.py: no {task}/{algo}-seed{seed}/progress.csv in "
                             f"{', '.join(map(str, folders))}")
        runs[algo] = block_means(path, edges)
    head, rule = ["epochs"], ["---"]
    for algo in algos:
        fpo = algo == "fpo" or algo.startswith("fpo-")
        cols = ["return", "cost", "episode length"] + (["feasible share", "violating share"] if fpo else [])
        cols += ["β at block end" if fpo else "λ at block end", "log std"]
        head += [f"{algo} {c}" for c in cols]
        rule += ["---:"] * len(cols)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(rule) + "|"]
    for i in range(max(len(b) for b in runs.values())):
        first = next(b[i] for b in runs.values() if i < len(b))
        cells = [f"{first['a']}-{first['b'] - 1}"]
        for algo in algos:
            fpo = algo == "fpo" or algo.startswith("fpo-")
            width = 7 if fpo else 5
            if i >= len(runs[algo]):
                cells += ["-"] * width
                continue
            blk = runs[algo][i]
            cut = "" if blk["b"] == first["b"] else f" (to {blk['b'] - 1})"
            cells += [f"{blk['return']:,.1f}{cut}", f"{blk['cost']:.2f}", f"{blk['length']:,.0f}"]
            if fpo:
                cells += [f"{blk['feasible']:.3f}", f"{blk['violating']:.3f}"]
            cells += [f"{blk['mult']:.2f}", f"{blk['log_std']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("task")
    p.add_argument("seed", type=int)
    p.add_argument("--algos", nargs="+", default=["fpo", "ppo_lag"])
    p.add_argument("--edges", default=",".join(map(str, DEFAULT_EDGES)),
                   help="block edges in epochs, comma-separated and increasing (default %(default)s)")
    p.add_argument("--folders", nargs="+", type=Path, default=[HERE / "data", HERE / "resume"])
    args = p.parse_args(argv)
    try:
        edges = [int(e) for e in args.edges.split(",")]
    except ValueError:
        p.error(f"--edges must be comma-separated integers, got {args.edges!r}")
    if len(edges) < 2 or any(b <= a for a, b in itertools.pairwise(edges)) or edges[0] < 0:
        p.error(f"--edges must be at least two increasing epochs from 0 up, got {args.edges!r}")
    print(table(args.task, args.seed, args.algos, edges, args.folders))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

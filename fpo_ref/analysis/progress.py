"""Tables of runs over training, from ``progress.csv`` alone: the progress table and the block means.

* :func:`progress_table` (``python -m fpo_ref.analysis progress FOLDER...``): one Markdown row per run
  (``<env>/<run>/progress.csv`` under each FOLDER; a run found in several folders counted once, the
  copy with the most epochs, :func:`latest_copies`): epochs done of the config's, env steps, the mean
  episode cost and return of the last :data:`LAST_EPOCHS` epochs, and the last epoch's multiplier
  (``beta`` for FPO, the Lagrange multiplier for PPO-Lagrangian). Early-training figures until a run is
  complete: a results folder's report and verdict hold the results.
* :func:`blocks_table` (``python -m fpo_ref.analysis blocks TASK SEED --folders DIR...``): per block
  ``[a, b)`` of epochs and per algorithm, the mean episode return, cost and length over the block's
  epochs in which an episode finished (:func:`fpo_ref.analysis.stats.final_score` with ``share = 1``,
  the report's rule on the block), the mean feasible share and share of violating steps (FPO runs),
  the multiplier at the block's last epoch (``β`` for FPO, ``λ`` for PPO-Lagrangian) and the mean of
  the actor's log standard deviation. A block past a run's last epoch is cut to the epochs the run
  has, and the row says so.

Runs are read with :func:`fpo_ref.deep.report.load_run`.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fpo_ref.analysis.stats import final_score

__all__ = ["DEFAULT_EDGES", "LAST_EPOCHS", "block_means", "blocks_table", "latest_copies", "parse_edges",
           "progress_row", "progress_table", "runs_in"]

#: Epochs averaged for the progress figures: the last 10 (2% of a 500-epoch run), enough to smooth
#: epoch-to-epoch noise while following the run's current level.
LAST_EPOCHS = 10
#: The block edges of the full-budget README: the first 1M steps in two halves (where the runs change
#: fastest), then 2M each (epochs of 20,000 steps).
DEFAULT_EDGES = (0, 50, 100, 200, 300, 400, 500)


def _folder(folder: Path) -> Path:
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"folders: {folder} is not a folder")
    return folder


def runs_in(folder: Path) -> dict[str, Path]:
    """``<env>/<run>`` -> the run folder, for every ``<env>/<run>/progress.csv`` directly under ``folder``."""
    found = sorted(_folder(folder).glob("*/*/progress.csv"))
    return {f"{p.parent.parent.name}/{p.parent.name}": p.parent for p in found}


def latest_copies(folders: Sequence[Path]) -> dict[str, Path]:
    """``<env>/<run>`` -> the copy of the run, among ``folders``, with the most progress rows (a results
    folder's ``data/`` holds partial copies of unfinished runs, ``resume/`` their latest ones; the first
    folder wins a tie)."""
    from fpo_ref.deep.report import load_run

    best: dict[str, tuple[int, Path]] = {}
    for folder in folders:
        for name, run in runs_in(folder).items():
            n = len(load_run(run).env_steps)
            if name not in best or n > best[name][0]:
                best[name] = (n, run)
    return {name: run for name, (_, run) in best.items()}


def progress_row(name: str, path: Path) -> tuple[int, str]:
    """``(epochs done, the Markdown row)`` of the run ``name`` (``<env>/<run>``) in folder ``path``; the
    means by the report's rule (epochs with a finished episode) over the last :data:`LAST_EPOCHS`."""
    from fpo_ref.deep.report import load_run

    if name.count("/") != 1:
        raise ValueError(f"name must be '<env>/<run>', got {name!r}")
    run = load_run(path)
    n = len(run.env_steps)
    env, run_name = name.split("/")
    if n == 0:
        return 0, f"| {env} | {run_name} | 0 of {run.planned_epochs} | 0 | - | - | - |"
    cost, ret, _ = final_score(run.ep_cost, run.ep_return, run.episodes, share=min(1.0, LAST_EPOCHS / n))
    mult = run.column("beta" if run.algo == "fpo" else "multiplier")[-1]
    return n, (f"| {env} | {run_name} | {n} of {run.planned_epochs} | {int(run.env_steps[-1]):,} | "
               f"{cost:.2f} | {ret:.1f} | {float(mult):.3f} |")


def progress_table(folders: Sequence[Path]) -> str:
    """The progress table of every run under ``folders`` (module docstring), one row per run."""
    if not folders:
        raise ValueError("folders: give at least one folder of run folders")
    runs = latest_copies([_folder(f) for f in folders])
    if not runs:
        raise ValueError(f"folders: no <env>/<run>/ folder with a progress.csv under "
                         f"{', '.join(map(str, folders))} (give the folders that hold the task folders)")
    lines = [f"| task | run | epochs done | env steps | cost, last {LAST_EPOCHS} epochs | "
             f"return, last {LAST_EPOCHS} epochs | β (FPO) or λ (PPO-Lag), last epoch |",
             "|---|---|---:|---:|---:|---:|---:|"]
    lines += [progress_row(name, runs[name])[1] for name in sorted(runs)]
    return "\n".join(lines)


def parse_edges(text: str) -> list[int]:
    """Block edges from ``"0,50,100"``: at least two increasing epochs from 0 up; ``ValueError`` else."""
    try:
        edges = [int(e) for e in str(text).split(",")]
    except ValueError:
        raise ValueError(f"edges must be comma-separated integers, got {text!r}") from None
    if len(edges) < 2 or any(b <= a for a, b in itertools.pairwise(edges)) or edges[0] < 0:
        raise ValueError(f"edges must be at least two increasing epochs from 0 up, got {text!r}")
    return edges


def _is_fpo(label: str) -> bool:
    return label == "fpo" or label.startswith("fpo-")


def block_means(path: Path, edges: Sequence[int]) -> list[dict[str, float]]:
    """One dict per block ``[edges[i], edges[i+1])`` that the run in ``path`` reaches (cut to its last
    epoch): ``a``, ``b`` (the block's epochs), ``return``, ``cost``, ``length``, ``mult``, ``log_std``,
    and for FPO ``feasible`` and ``violating``."""
    from fpo_ref.deep.report import load_run

    edges = parse_edges(",".join(map(str, edges)))
    run = load_run(path)
    n = len(run.env_steps)
    length, log_std = run.column("ep_length"), run.column("log_std")
    mult = run.column("beta" if run.algo == "fpo" else "multiplier")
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
            blk.update(feasible=float(np.mean(run.column("feasible_share")[s])),
                       violating=float(np.mean(run.column("violating_share")[s])))
        blocks.append(blk)
    return blocks


def blocks_table(task: str, seed: int, algos: Sequence[str], edges: Sequence[int],
                 folders: Sequence[Path]) -> str:
    """The Markdown table of :func:`block_means` for ``<task>/<algo>-seed<seed>`` of every algorithm in
    ``algos`` (the copy with the most epochs among ``folders``), one row per block."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise TypeError(f"seed must be a non-negative int, got {seed!r}")
    if not algos:
        raise ValueError("algos: give at least one algorithm column (fpo, ppo_lag, fpo-released, ...)")
    copies = latest_copies([_folder(f) for f in folders])
    runs = {}
    for algo in algos:
        path = copies.get(f"{task}/{algo}-seed{seed}")
        if path is None:
            raise ValueError(f"no {task}/{algo}-seed{seed}/progress.csv in {', '.join(map(str, folders))}")
        runs[algo] = block_means(path, edges)
    head, rule = ["epochs"], ["---"]
    for algo in algos:
        fpo = _is_fpo(algo)
        cols = ["return", "cost", "episode length"] + (["feasible share", "violating share"] if fpo else [])
        cols += ["β at block end" if fpo else "λ at block end", "log std"]
        head += [f"{algo} {c}" for c in cols]
        rule += ["---:"] * len(cols)
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join(rule) + "|"]
    for i in range(max(len(b) for b in runs.values())):
        first = next(b[i] for b in runs.values() if i < len(b))
        cells = [f"{first['a']}-{first['b'] - 1}"]
        for algo in algos:
            fpo = _is_fpo(algo)
            if i >= len(runs[algo]):
                cells += ["-"] * (7 if fpo else 5)
                continue
            blk = runs[algo][i]
            cut = "" if blk["b"] == first["b"] else f" (to {blk['b'] - 1})"
            cells += [f"{blk['return']:,.1f}{cut}", f"{blk['cost']:.2f}", f"{blk['length']:,.0f}"]
            if fpo:
                cells += [f"{blk['feasible']:.3f}", f"{blk['violating']:.3f}"]
            cells += [f"{blk['mult']:.2f}", f"{blk['log_std']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)

"""The progress table of README.md ("State when this folder was written") for unfinished runs.

Usage: python results/full_budget/progress_table.py [FOLDER ...]

Each FOLDER is a sweep folder or ``data/`` (``<env>/<run>/progress.csv`` beneath it); the default is
this folder's ``data/`` and ``resume/``, a run in both counted once (the one with more epochs). One
markdown row per run: epochs done of the config's, env steps, the mean episode cost and return of the
last 10 epochs, and the last epoch's multiplier (beta for FPO, the Lagrange multiplier for
PPO-Lagrangian). These are early-training figures until a run is complete: report/ and verdict.md
hold the results.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

from fpo_ref.deep.report import final_score, load_run

#: Epochs averaged for the progress figures: the last 10 (2% of a 500-epoch run), enough to smooth
#: epoch-to-epoch noise while following the run's current level.
LAST_EPOCHS = 10


def runs_in(folder: Path) -> dict[str, Path]:
    found = sorted(folder.glob("*/*/progress.csv"))
    return {f"{p.parent.parent.name}/{p.parent.name}": p.parent for p in found}


def latest_copies(folders: list[Path]) -> dict[str, Path]:
    """``<env>/<run>`` -> the copy of the run, among ``folders``, with the most progress rows (``data/``
    holds partial copies of unfinished runs, ``resume/`` their latest ones)."""
    best: dict[str, tuple[int, Path]] = {}
    for folder in folders:
        for name, run in runs_in(folder).items():
            n = len(load_run(run).env_steps)
            if name not in best or n > best[name][0]:
                best[name] = (n, run)
    return {name: run for name, (_, run) in best.items()}


def row(name: str, path: Path) -> tuple[int, str]:
    """(epochs done, the markdown row); the means by the report's rule (epochs with an episode)."""
    run = load_run(path)
    n = len(run.env_steps)
    env, run_name = name.split("/")
    if n == 0:
        return 0, f"| {env} | {run_name} | 0 of {run.planned_epochs} | 0 | - | - | - |"
    cost, ret, _ = final_score(run.ep_cost, run.ep_return, run.episodes, share=min(1.0, LAST_EPOCHS / n))
    with open(path / "progress.csv", newline="", encoding="utf-8") as fh:
        last = list(csv.DictReader(fh))[-1]
    mult = last["beta"] if run.algo == "fpo" else last["multiplier"]
    return n, (f"| {env} | {run_name} | {n} of {run.planned_epochs} | {int(run.env_steps[-1]):,} | "
               f"{cost:.2f} | {ret:.1f} | {float(mult):.3f} |")


def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parent
    folders = [Path(a) for a in argv] or [here / "data", here / "resume"]
    for folder in folders:
        if not folder.is_dir():
            print(f"progress_table.py: {folder} is not a folder", file=sys.stderr)
            return 2
    runs = latest_copies(folders)
    print(f"| task | run | epochs done | env steps | cost, last {LAST_EPOCHS} epochs | "
          f"return, last {LAST_EPOCHS} epochs | β (FPO) or λ (PPO-Lag), last epoch |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in sorted(runs):
        print(row(name, runs[name])[1])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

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
import json
import math
import sys
from pathlib import Path

#: Rows averaged for the progress figures: the last 10 epochs (2% of a 500-epoch run), enough to
#: smooth epoch-to-epoch noise while following the run's current level.
LAST_EPOCHS = 10


def runs_in(folder: Path) -> dict[str, Path]:
    found = sorted(folder.glob("*/*/progress.csv"))
    return {f"{p.parent.parent.name}/{p.parent.name}": p.parent for p in found}


def row(name: str, run: Path) -> tuple[int, str]:
    rows = list(csv.DictReader((run / "progress.csv").open(encoding="utf-8")))
    cfg = json.loads((run / "config.json").read_text(encoding="utf-8"))
    total = math.ceil(cfg["run"]["total_steps"] / cfg["run"]["steps_per_epoch"])
    tail = rows[-LAST_EPOCHS:]
    if not tail:
        return 0, f"| {name.split('/')[0]} | {name.split('/')[1]} | 0 of {total} | 0 | - | - | - |"
    cost = sum(float(r["ep_cost"]) for r in tail) / len(tail)
    ret = sum(float(r["ep_return"]) for r in tail) / len(tail)
    mult = rows[-1]["beta"] if cfg["run"]["algo"] == "fpo" else rows[-1]["multiplier"]
    env, run_name = name.split("/")
    return len(rows), (f"| {env} | {run_name} | {len(rows)} of {total} | {int(rows[-1]['env_steps']):,} | "
                       f"{cost:.2f} | {ret:.1f} | {float(mult):.3f} |")


def main(argv: list[str]) -> int:
    here = Path(__file__).resolve().parent
    folders = [Path(a) for a in argv] or [here / "data", here / "resume"]
    best: dict[str, tuple[int, str]] = {}
    for folder in folders:
        if not folder.is_dir():
            print(f"progress_table.py: {folder} is not a folder", file=sys.stderr)
            return 2
        for name, run in runs_in(folder).items():
            n, line = row(name, run)
            if name not in best or n > best[name][0]:
                best[name] = (n, line)
    print(f"| task | run | epochs done | env steps | cost, last {LAST_EPOCHS} epochs | "
          f"return, last {LAST_EPOCHS} epochs | β (FPO) or λ (PPO-Lag), last epoch |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in sorted(best):
        print(best[name][1])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

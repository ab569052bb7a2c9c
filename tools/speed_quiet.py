"""Summarize ``speed_quiet.sh``'s folder: wall time and env-steps/s of each run, per epoch and whole.

    python tools/speed_quiet.py OUT_DIR   # results/baselines_vs_omnisafe/speed_quiet.sh runs it last

It reads OmniSafe's progress files of the scratch venv's runs (``tools/sg_venv.sh``) beside ours, so it
lives with the OmniSafe runner (``tools/run_omnisafe.py``) rather than in the package.

Per epoch: OmniSafe's ``Time/Epoch`` (rollout and update of the epoch) and 20,000 steps over our
``progress.csv`` ``sps`` column (the same span: rollout, advantages and update). Whole: the
process's wall time (start-up, imports and env construction included) from ``wall.txt``. The
steady-state rate is 20,000 steps over the mean epoch time.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def main(out: Path) -> None:
    walls = dict(line.split() for line in (out / "wall.txt").read_text().splitlines())
    print("| run | epochs | seconds per epoch | env-steps/s per epoch | process wall time (s) "
          "| env-steps/s overall |")
    print("|---|---:|---|---:|---:|---:|")
    rates = {}
    for name, wall in walls.items():
        if name.startswith("omnisafe"):
            prog = next((out / name).rglob("progress.csv"))
            epoch_s = [float(r["Time/Epoch"]) for r in _rows(prog)]
        else:
            epoch_s = [20_000 / float(r["sps"]) for r in _rows(out / name / "progress.csv")]
        steps = 20_000 * len(epoch_s)
        rate = steps / sum(epoch_s)
        rates[name] = rate
        print(f"| {name} | {len(epoch_s)} | {', '.join(f'{s:.1f}' for s in epoch_s)} | {rate:.0f} | "
              f"{float(wall):.1f} | {steps / float(wall):.0f} |")
    pairs = (("ours_ppo_lag", "omnisafe_PPOLag_released"), ("ours_ppo_lag", "omnisafe_PPOLag_batched"),
             ("ours_ppo", "omnisafe_PPO_batched"))
    for ours, theirs in pairs:
        if ours in rates and theirs in rates:
            print(f"{ours} / {theirs}: {rates[ours] / rates[theirs]:.2f}x per epoch")


if __name__ == "__main__":
    main(Path(sys.argv[1]))

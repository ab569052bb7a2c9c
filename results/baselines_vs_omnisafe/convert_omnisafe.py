"""Convert OmniSafe 0.5.0 run folders to our run-folder format (``progress.csv`` columns of train).

Usage (our venv; OmniSafe is not imported)::

    .venv/bin/python results/baselines_vs_omnisafe/convert_omnisafe.py runs/omnisafe \
        --out results/baselines_vs_omnisafe/omnisafe

For every OmniSafe run folder below the input (one holding ``progress.csv``, ``config.json`` and the
``episodes.csv`` and ``wall.json`` that ``run_omnisafe.py`` adds) it writes
``OUT/omnisafe-<algo>-seed<N>/`` with

* ``progress.csv``: our columns (``fpo_ref.deep.train.CSV_FIELDS``), one row per epoch. ``episodes``,
  ``ep_return``, ``ep_cost``, ``ep_length`` are means over the episodes that finished in the epoch,
  rebuilt from ``episodes.csv`` as our train computes them (OmniSafe's own ``Metrics/Ep*`` columns
  are 50-episode running means). The rest map OmniSafe's columns: ``multiplier`` =
  ``Metrics/LagrangeMultiplier`` (after the epoch's step), ``loss_pi``/``loss_v``/``loss_f`` = the
  epoch's last minibatch losses of ``Loss/Loss_pi``, ``Loss_reward_critic``, ``Loss_cost_critic``
  (OmniSafe logs only the last), ``approx_kl`` = ``Train/KL``, ``update_iters`` =
  ``Train/StopIter``, ``entropy`` = ``Train/Entropy`` times the action dimension (OmniSafe averages
  over dimensions, we sum), ``log_std`` = ``log(Train/PolicyStd)`` (the log of the mean std),
  ``actor_lr`` = the rate used in the epoch (OmniSafe logs the next epoch's, after the scheduler
  step), ``time`` = ``Time/Total``, ``sps`` = ``Time/FPS``; columns OmniSafe has no counterpart of
  are empty (NaN);
* ``config.json``: the ``run`` group our report reads (env, algo, seed, steps), and OmniSafe's own
  config under ``omnisafe``;
* ``omnisafe_progress.csv`` and ``wall.json`` copied, ``episodes.csv.gz`` compressed.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import json
import math
import shutil
from pathlib import Path

import numpy as np

ALGOS = {"PPO": "ppo", "PPOLag": "ppo_lag"}
ACT_DIM = {"SafetyHopperVelocity-v1": 3}


def _float(text: str | None) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def convert(src: Path, out_root: Path) -> Path:
    """Convert the OmniSafe run folder ``src``; returns the folder written."""
    from fpo_ref.deep.train import CSV_FIELDS

    for name in ("progress.csv", "config.json", "episodes.csv", "wall.json"):
        if not (src / name).exists():
            raise FileNotFoundError(f"{src}: no {name} (a run of run_omnisafe.py that finished has one)")
    ocfg = json.loads((src / "config.json").read_text(encoding="utf-8"))
    wall = json.loads((src / "wall.json").read_text(encoding="utf-8"))
    algo, env, seed = ALGOS[ocfg["algo"]], ocfg["env_id"], int(ocfg["seed"])
    if env not in ACT_DIM:
        raise ValueError(f"{src}: no action dimension known for {env!r}; add it to ACT_DIM")
    with (src / "progress.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    with (src / "episodes.csv").open(newline="", encoding="utf-8") as fh:
        episodes = list(csv.DictReader(fh))
    by_epoch: dict[int, list[dict[str, str]]] = {}
    for ep in episodes:
        by_epoch.setdefault(int(ep["epoch"]), []).append(ep)
    lr0 = float(ocfg["model_cfgs"]["actor"]["lr"])
    out_rows = []
    for i, row in enumerate(rows):
        epoch = int(_float(row["Train/Epoch"]))
        eps = by_epoch.get(epoch, [])

        def mean(key: str, eps=eps) -> float:
            return float(np.mean([float(e[key]) for e in eps])) if eps else float("nan")

        std = _float(row.get("Train/PolicyStd"))
        out = dict.fromkeys(CSV_FIELDS, float("nan"))
        out.update(
            epoch=epoch, env_steps=int(_float(row["TotalEnvSteps"])), episodes=len(eps),
            ep_return=mean("ep_return"), ep_cost=mean("ep_cost"), ep_length=mean("ep_length"),
            multiplier=_float(row.get("Metrics/LagrangeMultiplier")),
            loss_pi=_float(row.get("Loss/Loss_pi")), loss_v=_float(row.get("Loss/Loss_reward_critic")),
            loss_f=_float(row.get("Loss/Loss_cost_critic")), approx_kl=_float(row.get("Train/KL")),
            entropy=_float(row.get("Train/Entropy")) * ACT_DIM[env],
            log_std=math.log(std) if std > 0 else float("nan"),
            update_iters=_float(row.get("Train/StopIter")),
            actor_lr=lr0 if i == 0 else _float(rows[i - 1]["Train/LR"]),
            time=_float(row.get("Time/Total")), sps=_float(row.get("Time/FPS")),
        )
        out_rows.append(out)
    dest = out_root / f"omnisafe-{algo}-seed{seed}"
    dest.mkdir(parents=True, exist_ok=True)
    with (dest / "progress.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer.writerows(out_rows)
    run = {"env": env, "algo": algo, "seed": seed, "total_steps": int(ocfg["train_cfgs"]["total_steps"]),
           "num_envs": int(ocfg["train_cfgs"]["vector_env_nums"]),
           "steps_per_epoch": int(ocfg["algo_cfgs"]["steps_per_epoch"])}
    cfg = {"run": run, "omnisafe": ocfg, "omnisafe_wall": wall}
    (dest / "config.json").write_text(json.dumps(cfg, indent=2), encoding="utf-8")
    shutil.copyfile(src / "progress.csv", dest / "omnisafe_progress.csv")
    shutil.copyfile(src / "wall.json", dest / "wall.json")
    with (dest / "episodes.csv.gz").open("wb") as raw, \
            gzip.GzipFile(fileobj=raw, mode="wb", mtime=0, filename="") as fout:
        fout.write((src / "episodes.csv").read_bytes())
    return dest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("src", type=Path, help="folder holding OmniSafe run folders (searched recursively)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    found = sorted(w.parent for w in args.src.rglob("wall.json") if (w.parent / "episodes.csv").exists())
    if not found:
        print(f"error: no finished run of run_omnisafe.py under {args.src}")
        return 2
    for src in found:
        print(convert(src, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

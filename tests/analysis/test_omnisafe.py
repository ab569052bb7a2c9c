"""``fpo_ref.analysis.omnisafe``: an OmniSafe run folder converted to ours (epoch means rebuilt from the
episodes by hand), and the committed comparison of results/baselines_vs_omnisafe regenerated."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import pytest

from fpo_ref.analysis import omnisafe
from fpo_ref.analysis.__main__ import main as cli

_ROOT = Path(__file__).resolve().parents[2]
_HEAD = ("Train/Epoch", "TotalEnvSteps", "Train/Entropy", "Train/KL", "Train/StopIter", "Train/LR",
         "Train/PolicyStd", "Loss/Loss_pi", "Loss/Loss_reward_critic", "Metrics/LagrangeMultiplier",
         "Time/Total", "Time/FPS")


def _omnisafe_run(folder: Path) -> Path:
    folder.mkdir(parents=True)
    cfg = {"algo": "PPOLag", "env_id": "SafetyHopperVelocity-v1", "seed": 4,
           "model_cfgs": {"actor": {"lr": 0.0003}},
           "train_cfgs": {"total_steps": 40, "vector_env_nums": 2}, "algo_cfgs": {"steps_per_epoch": 20}}
    (folder / "config.json").write_text(json.dumps(cfg), encoding="utf-8")
    (folder / "wall.json").write_text(json.dumps({"env_steps_per_s": 10.0, "wall_s": 4.0}), encoding="utf-8")
    with (folder / "progress.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(_HEAD)
        w.writerow([0, 20, 1.0, 0.01, 3, 0.0002, math.e, -0.5, 2.0, 0.25, 1.5, 13.0])
        w.writerow([1, 40, 0.5, 0.02, 4, 0.0001, 1.0, -0.4, 1.0, 0.5, 3.0, 14.0])
    # epoch 0: two episodes, epoch 1: none
    (folder / "episodes.csv").write_text("epoch,ep_return,ep_cost,ep_length\n0,10.0,1.0,5\n0,20.0,3.0,7\n",
                                         encoding="utf-8")
    return folder


def test_convert_rebuilds_epoch_means_and_maps_columns(tmp_path):
    _omnisafe_run(tmp_path / "src" / "PPOLag-run")
    assert cli(["omnisafe-convert", str(tmp_path / "src"), "--out", str(tmp_path / "out")]) == 0
    dest = tmp_path / "out" / "omnisafe-ppo_lag-seed4"
    with (dest / "progress.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    first, second = rows
    assert float(first["episodes"]) == 2 and float(first["ep_return"]) == 15.0
    assert float(first["ep_cost"]) == 2.0 and float(first["ep_length"]) == 6.0
    assert float(second["episodes"]) == 0 and math.isnan(float(second["ep_return"]))
    assert float(first["entropy"]) == 3.0             # OmniSafe's mean over Hopper's 3 action dimensions
    assert float(first["log_std"]) == pytest.approx(1.0, abs=1e-15)  # log(e), float rounding only
    assert float(first["actor_lr"]) == 0.0003 and float(second["actor_lr"]) == 0.0002  # the rate used
    assert float(second["multiplier"]) == 0.5
    run = json.loads((dest / "config.json").read_text(encoding="utf-8"))["run"]
    assert run == {"env": "SafetyHopperVelocity-v1", "algo": "ppo_lag", "seed": 4, "total_steps": 40,
                   "num_envs": 2, "steps_per_epoch": 20}


def test_convert_without_a_finished_run_is_an_error(tmp_path, capsys):
    assert cli(["omnisafe-convert", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    assert "no finished run of tools/run_omnisafe.py" in capsys.readouterr().err


def test_the_committed_comparison_regenerates(tmp_path):
    # the command of results/baselines_vs_omnisafe/README.md, into a copy of the folder's loader check
    here = _ROOT / "results/baselines_vs_omnisafe"
    shutil.copytree(here / "loader_check", tmp_path / "loader_check")
    omnisafe.write_comparison(here / "omnisafe", tmp_path, here / "ours",
                              _ROOT / "results/learning_check_hopper_1M")
    for name in ("summary.md", "summary.csv"):
        got, committed = ((d / name).read_text(encoding="utf-8") for d in (tmp_path, here))
        assert got == committed, name

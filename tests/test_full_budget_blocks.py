"""results/full_budget/blocks.py on hand-written runs whose block means are known by construction."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "results" / "full_budget" / "blocks.py"
_spec = importlib.util.spec_from_file_location("full_budget_blocks", _PATH)
blocks = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(blocks)

_TASK = "SafetyHopperVelocity-v1"
_COLS = ("epoch", "env_steps", "episodes", "ep_return", "ep_cost", "ep_length", "feasible_share", "beta",
         "multiplier", "log_std", "violating_share")


def _run(root: Path, algo: str, seed: int, rows: list[dict[str, float]], epochs: int = 6) -> Path:
    path = root / _TASK / f"{algo}-seed{seed}"
    path.mkdir(parents=True)
    cfg = {"run": {"env": _TASK, "algo": algo, "seed": seed, "total_steps": 100 * epochs,
                   "steps_per_epoch": 100}}
    (path / "config.json").write_text(json.dumps(cfg), encoding="utf-8")
    with (path / "progress.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=_COLS)
        w.writeheader()
        for i, r in enumerate(rows):
            w.writerow({"epoch": i, "env_steps": 100 * (i + 1), **r})
    return path


def _fpo_rows() -> list[dict[str, float]]:
    # epoch 1 has no finished episode: its return/cost/length must not enter the block's means
    eps = [1, 0, 2, 1, 1, 1]
    return [{"episodes": e, "ep_return": 10.0 * (i + 1), "ep_cost": float(i), "ep_length": 100.0 + i,
             "feasible_share": 0.1 * i, "beta": 0.5 + i, "multiplier": "", "log_std": -1.0 + 0.2 * i,
             "violating_share": 0.01 * i} for i, e in enumerate(eps)]


def test_block_means_follow_the_reports_rule(tmp_path):
    path = _run(tmp_path, "fpo", 0, _fpo_rows())
    first, second = blocks.block_means(path, [0, 3, 6])
    assert (first["a"], first["b"], second["a"], second["b"]) == (0, 3, 3, 6)
    assert first["return"] == pytest.approx((10.0 + 30.0) / 2)   # epochs 0 and 2 (epoch 1: no episode)
    assert first["cost"] == pytest.approx((0.0 + 2.0) / 2)
    assert first["length"] == pytest.approx((100.0 + 102.0) / 2)
    assert first["feasible"] == pytest.approx((0.0 + 0.1 + 0.2) / 3)  # every epoch counts
    assert first["violating"] == pytest.approx((0.0 + 0.01 + 0.02) / 3)
    assert first["mult"] == pytest.approx(2.5) and second["mult"] == pytest.approx(5.5)  # at block end
    assert second["return"] == pytest.approx(50.0) and second["log_std"] == pytest.approx(-0.2)


def test_a_block_past_the_runs_end_is_cut_and_said(tmp_path):
    _run(tmp_path, "fpo", 0, _fpo_rows())
    lag = [{"episodes": 1, "ep_return": 7.0, "ep_cost": 3.0, "ep_length": 50.0, "feasible_share": "",
            "beta": "", "multiplier": 2.0 + i, "log_std": 0.0, "violating_share": ""} for i in range(4)]
    _run(tmp_path, "ppo_lag", 0, lag)
    out = blocks.table(_TASK, 0, ["fpo", "ppo_lag"], [0, 3, 6], [tmp_path]).splitlines()
    assert len(out) == 4
    # PPO-Lag has 4 epochs: its second block is epoch 3 alone, its multiplier the last epoch's (5.0)
    assert out[3].startswith("| 3-5 | 50.0 |") and "| 7.0 (to 3) | 3.00 | 50 | 5.00 | 0.00 |" in out[3]


def test_the_copy_with_more_epochs_wins(tmp_path):
    rows = _fpo_rows()
    _run(tmp_path / "data", "fpo", 0, rows[:2])
    _run(tmp_path / "resume", "fpo", 0, rows)
    found = blocks._find([tmp_path / "data", tmp_path / "resume"], _TASK, "fpo-seed0")
    assert found == tmp_path / "resume" / _TASK / "fpo-seed0"


def test_bad_edges_are_refused(capsys):
    with pytest.raises(SystemExit):
        blocks.main([_TASK, "0", "--edges", "0,50,40"])
    assert "--edges" in capsys.readouterr().err

"""``fpo_ref.analysis.progress`` (the ``blocks`` and ``progress`` commands) on hand-written progress.csv
files whose block means and last-10-epoch scores are known by construction."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from fpo_ref.analysis import progress as blocks
from fpo_ref.analysis.__main__ import main as cli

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
    out = blocks.blocks_table(_TASK, 0, ["fpo", "ppo_lag"], [0, 3, 6], [tmp_path]).splitlines()
    assert len(out) == 4
    # PPO-Lag has 4 epochs: its second block is epoch 3 alone, its multiplier the last epoch's (5.0)
    assert out[3].startswith("| 3-5 | 50.0 |") and "| 7.0 (to 3) | 3.00 | 50 | 5.00 | 0.00 |" in out[3]


def test_the_copy_with_more_epochs_wins(tmp_path):
    rows = _fpo_rows()
    _run(tmp_path / "data", "fpo", 0, rows[:2])
    _run(tmp_path / "resume", "fpo", 0, rows)
    found = blocks.latest_copies([tmp_path / "data", tmp_path / "resume"])[f"{_TASK}/fpo-seed0"]
    assert found == tmp_path / "resume" / _TASK / "fpo-seed0"


def test_bad_edges_are_refused(tmp_path, capsys):
    _run(tmp_path, "fpo", 0, _fpo_rows())
    assert cli(["blocks", _TASK, "0", "--edges", "0,50,40", "--folders", str(tmp_path)]) == 2
    assert "edges must be at least two increasing epochs" in capsys.readouterr().err
    with pytest.raises(ValueError, match="comma-separated integers"):
        blocks.parse_edges("0,a")


def test_a_missing_run_or_folder_is_named(tmp_path):
    with pytest.raises(ValueError, match=r"no SafetyHopperVelocity-v1/ppo-seed0/progress.csv"):
        blocks.blocks_table(_TASK, 0, ["ppo"], [0, 3], [tmp_path])
    with pytest.raises(ValueError, match="is not a folder"):
        blocks.progress_table([tmp_path / "absent"])


def test_progress_rows_average_the_last_ten_epochs_with_an_episode(tmp_path):
    # 12 epochs of a 20-epoch run: the last 10 are epochs 2..11; epoch 5 has no finished episode, so
    # the cost is the mean of 2..11 without 5, by hand: (sum(2..11) - 5) / 9
    rows = [{"episodes": 0 if i == 5 else 1, "ep_return": 10.0 * i, "ep_cost": float(i), "ep_length": 1.0,
             "feasible_share": 0.5, "beta": 0.25 * i, "multiplier": "", "log_std": 0.0,
             "violating_share": 0.0} for i in range(12)]
    _run(tmp_path, "fpo", 3, rows, epochs=20)
    lag = [{"episodes": 1, "ep_return": 1.0, "ep_cost": 4.0, "ep_length": 1.0, "feasible_share": "",
            "beta": "", "multiplier": 0.125, "log_std": 0.0, "violating_share": ""} for _ in range(3)]
    _run(tmp_path, "ppo_lag", 3, lag, epochs=3)
    cost = (sum(range(2, 12)) - 5) / 9
    lines = blocks.progress_table([tmp_path]).splitlines()
    assert lines[2] == (f"| {_TASK} | fpo-seed3 | 12 of 20 | 1,200 | {cost:.2f} | {10 * cost:.1f} | 2.750 |")
    # fewer than 10 epochs: all of them; the multiplier is PPO-Lag's Lagrange multiplier
    assert lines[3] == f"| {_TASK} | ppo_lag-seed3 | 3 of 3 | 300 | 4.00 | 1.0 | 0.125 |"
    assert cli(["progress", str(tmp_path)]) == 0


def test_a_folder_without_runs_and_a_folder_for_a_file_are_one_line_errors(tmp_path, capsys):
    run = _run(tmp_path, "fpo", 0, _fpo_rows())
    assert cli(["progress", str(run)]) == 2  # a run folder, not a folder of task folders
    err = capsys.readouterr().err
    assert err.startswith("error: folders: no <env>/<run>/ folder with a progress.csv under")
    assert err.count("\n") == 1
    assert cli(["verdict", str(tmp_path)]) == 2  # a folder where a table.csv is expected
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "Is a directory" in err and err.count("\n") == 1

"""Epoch sizes and resume: a run either runs to its end or is refused up front; resume never rewrites it."""

from __future__ import annotations

import csv
import hashlib
import json
from pathlib import Path

import pytest

from fpo_ref.deep.config import Config, ConfigError, RunConfig, resolve
from fpo_ref.deep.train import main

TINY = ["--batch-size", "4", "--update-iters", "1", "--progress", "false"]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            h.update(str(path.relative_to(folder)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


@pytest.mark.parametrize("total,per_epoch,envs", [(12, 4, 2), (100, 10, 2), (7, 4, 2), (5, 6, 3)])
def test_runs_with_ragged_totals_finish_and_count_every_step(tmp_path, total, per_epoch, envs):
    run = tmp_path / "run"
    assert main(["--run-dir", str(run), "--total-steps", str(total), "--steps-per-epoch", str(per_epoch),
                 "--num-envs", str(envs), *TINY]) == 0
    with open(run / "progress.csv", newline="", encoding="utf-8") as fh:
        steps = [int(r["env_steps"]) for r in csv.DictReader(fh)]
    # Every epoch has steps; the total is rounded up to a multiple of the env count.
    expected_total = -(-total // envs) * envs
    assert steps[-1] == expected_total and all(b > a for a, b in zip([0, *steps], steps, strict=False))


def test_an_epoch_that_is_not_a_whole_number_of_vector_steps_is_refused():
    with pytest.raises(ConfigError, match=r"--steps-per-epoch \(3\) must be a multiple of --num-envs \(2\)"):
        resolve(Config(run=RunConfig(steps_per_epoch=3, num_envs=2)))


def test_resume_with_another_total_is_refused_and_changes_nothing(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["--run-dir", str(run), "--total-steps", "8", "--steps-per-epoch", "4", "--num-envs", "2",
                 *TINY]) == 0
    before = _digest(run)
    assert main(["--resume", str(run), "--total-steps", "4"]) == 2
    assert "would change the run" in capsys.readouterr().err
    assert _digest(run) == before
    assert json.loads((run / "config.json").read_text(encoding="utf-8"))["run"]["total_steps"] == 8



def _finished_run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    assert main(["--run-dir", str(run), "--total-steps", "8", "--steps-per-epoch", "4", "--num-envs", "2",
                 *TINY]) == 0
    return run


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


@pytest.mark.parametrize("damage,message", [
    (lambda run: _truncate(run / "checkpoint.pt"), "cannot be read as a checkpoint"),
    (lambda run: (run / "checkpoint.pt").write_bytes(b"not a checkpoint"), "cannot be read as a checkpoint"),
    (lambda run: _truncate(run / "config.json"), "is not valid JSON"),
    (lambda run: (run / "config.json").unlink(), "has a checkpoint but no config.json"),
])
def test_resume_of_a_damaged_folder_is_one_line_exit_2_and_changes_nothing(tmp_path, capsys, damage, message):
    run = _finished_run(tmp_path)
    damage(run)
    capsys.readouterr()
    before = _digest(run)
    assert main(["--resume", str(run)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert _digest(run) == before


def test_a_run_dir_that_is_a_file_is_refused(tmp_path, capsys):
    target = tmp_path / "a-file"
    target.write_text("x", encoding="utf-8")
    assert main(["--run-dir", str(target), "--total-steps", "8", "--steps-per-epoch", "4", "--num-envs", "2",
                 *TINY]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert target.read_text(encoding="utf-8") == "x"

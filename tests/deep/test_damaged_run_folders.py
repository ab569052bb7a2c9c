"""Every command that reads run folders answers a damaged one with one line, exit code 2, and writes nothing.

The damages: a truncated ``checkpoint.pt``, a truncated ``config.json``, a ``config.json`` that is JSON
but not a run config, and a folder with ``checkpoint.pt`` but no ``config.json``. The commands:
``train --resume``, ``evaluate``, ``report``, ``sweep --status`` and ``feasible_region``, each called
through its ``main`` on a copy of one tiny trained run, laid out as a sweep folder so that the sweep
asks for exactly that run.
"""

from __future__ import annotations

import csv
import hashlib
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from fpo_ref.deep import evaluate, feasible_region, report, sweep, train

ENV = "SafetyHopperVelocity-v1"
TOTAL = 8  # two epochs of 2 envs x 2 steps
#: Train options of the tiny run, also passed to the sweep so that it asks for the same config.
TINY = ["--num-envs", "2", "--steps-per-epoch", "4", "--batch-size", "4", "--update-iters", "1",
        "--progress", "false"]
#: Seconds a command run as ``python -m`` may take to refuse a damaged folder: a bound on a hang
#: (torch and MuJoCo start slowly on a loaded 2-core machine), not a speed check.
SUBPROCESS_TIMEOUT_S = 180


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A sweep folder ``grid/`` with one complete tiny FPO run, ``grid/<ENV>/fpo-seed0``."""
    grid = tmp_path_factory.mktemp("trained") / "grid"
    run = grid / ENV / "fpo-seed0"
    assert train.main(["--env", ENV, "--algo", "fpo", "--seed", "0", "--total-steps", str(TOTAL),
                       "--run-dir", str(run), "--torch-threads", "1", *TINY]) == 0
    return grid


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        h.update(str(path.relative_to(folder)).encode())
        if path.is_file():
            h.update(path.read_bytes())
    return h.hexdigest()


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


#: damage -> (how to apply it to a run folder, the file the message names, what it says about it).
DAMAGES: dict[str, tuple[Callable[[Path], None], str, str]] = {
    "truncated checkpoint": (lambda run: _truncate(run / "checkpoint.pt"), "checkpoint.pt",
                             "cannot be read as a checkpoint"),
    "truncated config": (lambda run: _truncate(run / "config.json"), "config.json", "is not valid JSON"),
    "config not a run config": (lambda run: (run / "config.json").write_text("[1, 2]\n", encoding="utf-8"),
                                "config.json", "is not a run config"),
    "checkpoint without config": (lambda run: (run / "config.json").unlink(), "",
                                  "has a checkpoint but no config.json"),
}

#: command -> its argv for the sweep folder ``grid`` holding the run folder ``run``.
COMMANDS: dict[str, tuple[Callable[..., int], Callable[[Path, Path], list[str]]]] = {
    "train --resume": (train.main, lambda grid, run: ["--resume", str(run)]),
    "evaluate": (evaluate.main, lambda grid, run: [str(run), "--episodes", "1"]),
    "report": (report.main, lambda grid, run: [str(grid)]),
    "sweep --status": (sweep.main, lambda grid, run: [
        "--envs", ENV, "--algos", "fpo", "--seeds", "0", "--total-steps", str(TOTAL), "--out", str(grid),
        "--status", "--", *TINY]),
    "feasible_region": (feasible_region.main, lambda grid, run: [str(run), "--epochs", "last"]),
}
MODULES = {"train --resume": "fpo_ref.deep.train", "evaluate": "fpo_ref.deep.evaluate",
           "report": "fpo_ref.deep.report", "sweep --status": "fpo_ref.deep.sweep",
           "feasible_region": "fpo_ref.deep.feasible_region"}

#: The report reads config.json and progress.csv, never checkpoint.pt: its numbers do not depend on it
#: (test_the_report_does_not_read_checkpoints).
NOT_READ = {("report", "truncated checkpoint")}


def _damaged_copy(trained: Path, tmp_path: Path, damage: str) -> tuple[Path, Path]:
    grid = tmp_path / "grid"
    shutil.copytree(trained, grid)
    run = grid / ENV / "fpo-seed0"
    DAMAGES[damage][0](run)
    return grid, run


@pytest.mark.parametrize(("command", "damage"), [(c, d) for c in COMMANDS for d in DAMAGES
                                                  if (c, d) not in NOT_READ])
def test_a_damaged_folder_is_one_line_naming_the_file_exit_2_and_nothing_written(
        trained, tmp_path, capsys, command, damage):
    grid, run = _damaged_copy(trained, tmp_path, damage)
    main, argv = COMMANDS[command]
    before = _digest(grid)
    capsys.readouterr()
    assert main(argv(grid, run)) == 2
    captured = capsys.readouterr()
    _, name, what = DAMAGES[damage]
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("error: ") and "Traceback" not in captured.err
    assert f"{run / name if name else run} {what}" in lines[0], lines[0]
    assert _digest(grid) == before


@pytest.mark.filterwarnings("ignore:No artists with labels:UserWarning")  # Figure 1 without PPO runs
def test_the_report_does_not_read_checkpoints(trained, tmp_path, capsys):
    grid, run = _damaged_copy(trained, tmp_path, "truncated checkpoint")
    with open(run / "progress.csv", newline="", encoding="utf-8") as fh:  # an episode ends in every epoch
        rows = list(csv.DictReader(fh))
    with open(run / "progress.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({**row, "episodes": "1", "ep_cost": "0.5", "ep_return": "1.0"} for row in rows)
    before = _digest(run)
    assert report.main([str(grid), "--out", str(tmp_path / "report")]) == 0
    assert f"| {ENV} | fpo | 1 |" in capsys.readouterr().out
    assert _digest(run) == before


def test_feasible_region_names_a_truncated_snapshot(trained, tmp_path, capsys):
    grid, run = _damaged_copy(trained, tmp_path, "truncated checkpoint")
    shutil.copy(trained / ENV / "fpo-seed0" / "checkpoint.pt", run / "checkpoint.pt")
    _truncate(run / "snapshots" / "epoch-00001.pt")
    before = _digest(grid)
    assert feasible_region.main([str(run), "--epochs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == err.strip().splitlines()[0]
    assert f"{run / 'snapshots' / 'epoch-00001.pt'} cannot be read as a snapshot" in err
    assert _digest(grid) == before


@pytest.mark.parametrize("command", list(COMMANDS))
def test_as_a_command_line_the_refusal_has_no_traceback(trained, tmp_path, command):
    grid, run = _damaged_copy(trained, tmp_path, "checkpoint without config")
    before = _digest(grid)
    proc = subprocess.run([sys.executable, "-m", MODULES[command], *COMMANDS[command][1](grid, run)],
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, cwd=tmp_path,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [f"error: {run} has a checkpoint but no config.json"]
    assert _digest(grid) == before

"""results/full_budget/carry.sh: unfinished runs go to the store and come back; complete runs go to the
data folder with their final checkpoint and come back from there, so that a sweep skips them."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

_SCRIPT = Path(__file__).resolve().parents[1] / "results" / "full_budget" / "carry.sh"

pytestmark = pytest.mark.skipif(shutil.which("bash") is None, reason="carry.sh is a bash script")


def _run_folder(root: Path, name: str, epochs_done: int, epochs_total: int) -> Path:
    """A run folder as train writes it: config, one progress row per epoch, a checkpoint, snapshots."""
    run = root / name
    (run / "snapshots").mkdir(parents=True)
    env, run_name = name.split("/")
    cfg = {"run": {"env": env, "algo": run_name.split("-")[0], "seed": 0,
                   "total_steps": 20_000 * epochs_total, "run_dir": str(run.resolve()),
                   "steps_per_epoch": 20_000}}
    (run / "config.json").write_text(json.dumps(cfg, indent=2), encoding="utf-8")
    rows = [f"{e},{20_000 * (e + 1)}" for e in range(epochs_done)]
    (run / "progress.csv").write_text("\n".join(["epoch,env_steps", *rows]) + "\n", encoding="utf-8")
    (run / "checkpoint.pt").write_bytes(os.urandom(64))
    (run / "snapshots" / "epoch-00001.pt").write_bytes(b"snapshot")
    (run / "train.log").write_text("log\n", encoding="utf-8")
    return run


def _carry(mode: str, sweep: Path, store: Path, **extra: str) -> str:
    env = {**os.environ, "CARRY_STORE": str(store), "CARRY_DONE": str(store.parent / "done"),
           "PYTHON": sys.executable, **extra}
    if "CARRY_SNAPSHOTS" not in extra:  # the default, whatever the caller's environment says
        env.pop("CARRY_SNAPSHOTS", None)
    proc = subprocess.run(["bash", str(_SCRIPT), mode, str(sweep)], capture_output=True, text=True,
                          env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_save_then_restore_round_trip(tmp_path: Path) -> None:
    sweep, store, fresh = tmp_path / "sweep", tmp_path / "store", tmp_path / "fresh"
    part = _run_folder(sweep, "TaskA-v1/fpo-seed0", epochs_done=3, epochs_total=500)
    _run_folder(sweep, "TaskA-v1/ppo_lag-seed0", epochs_done=500, epochs_total=500)
    full = sweep / "TaskA-v1" / "ppo_lag-seed0"
    out = _carry("save", sweep, store)
    assert "saved TaskA-v1/fpo-seed0 (progress rows 3 of 500)" in out
    assert f"complete: TaskA-v1/ppo_lag-seed0, final checkpoint kept in {tmp_path / 'done'}" in out
    assert not (store / "TaskA-v1" / "ppo_lag-seed0").exists()
    saved = store / "TaskA-v1" / "fpo-seed0"
    for name in ("checkpoint.pt", "config.json", "progress.csv", "train.log", "snapshots/epoch-00001.pt"):
        assert (saved / name).read_bytes() == (part / name).read_bytes(), name
    final = tmp_path / "done" / "TaskA-v1" / "ppo_lag-seed0"
    for name in ("checkpoint.pt", "progress.csv"):
        assert (final / name).read_bytes() == (full / name).read_bytes(), name
    assert not (final / "snapshots").exists()  # a complete run keeps its snapshots only when asked
    # its config names the folder relative to the sweep, and nothing else changes, line for line
    kept = (final / "config.json").read_text().splitlines()
    theirs = (full / "config.json").read_text().splitlines()
    assert [i for i, (a, b) in enumerate(zip(kept, theirs, strict=True)) if a != b] == [6]  # its line
    assert json.loads("\n".join(kept))["run"]["run_dir"] == "TaskA-v1/ppo_lag-seed0"
    assert json.loads("\n".join(theirs))["run"]["run_dir"] == str(full.resolve())
    assert not (tmp_path / "done" / "TaskA-v1" / "fpo-seed0").exists()

    out = _carry("restore", fresh, store)
    assert "restored TaskA-v1/fpo-seed0\n" in out
    assert "restored TaskA-v1/ppo_lag-seed0 (complete)" in out
    back = fresh / "TaskA-v1" / "fpo-seed0"
    assert (back / "checkpoint.pt").read_bytes() == (part / "checkpoint.pt").read_bytes()
    assert (back / "snapshots" / "epoch-00001.pt").exists()
    done_back = fresh / "TaskA-v1" / "ppo_lag-seed0"
    for name in ("checkpoint.pt", "progress.csv"):
        assert (done_back / name).read_bytes() == (full / name).read_bytes(), name


def test_a_complete_runs_snapshots_go_to_data_only_when_asked(tmp_path: Path) -> None:
    sweep, store = tmp_path / "sweep", tmp_path / "store"
    full = _run_folder(sweep, "TaskA-v1/fpo-seed0", epochs_done=500, epochs_total=500)
    _carry("save", sweep, store, CARRY_SNAPSHOTS="1")
    final = tmp_path / "done" / "TaskA-v1" / "fpo-seed0"
    snap = Path("snapshots") / "epoch-00001.pt"
    assert (final / snap).read_bytes() == (full / snap).read_bytes()


def test_restore_keeps_a_sweeps_own_checkpoint_and_save_moves_finished_runs(tmp_path: Path) -> None:
    sweep, store = tmp_path / "sweep", tmp_path / "store"
    run = _run_folder(sweep, "TaskA-v1/fpo-seed0", epochs_done=3, epochs_total=500)
    _carry("save", sweep, store)
    newer = os.urandom(64)
    (run / "checkpoint.pt").write_bytes(newer)
    assert "kept TaskA-v1/fpo-seed0" in _carry("restore", sweep, store)
    assert (run / "checkpoint.pt").read_bytes() == newer  # never overwritten by the older copy

    # The run completes: the next save moves it from the store to the data folder, final checkpoint
    # included, and a restore from both brings back the complete run, not the stale unfinished copy.
    stale = store / "TaskA-v1" / "fpo-seed0"
    shutil.copytree(stale, tmp_path / "stale")
    (run / "progress.csv").write_text(
        "\n".join(["epoch,env_steps", *(f"{e},{e}" for e in range(500))]) + "\n", encoding="utf-8")
    assert "complete: TaskA-v1/fpo-seed0, final checkpoint kept in" in _carry("save", sweep, store)
    assert not stale.exists()
    assert (tmp_path / "done" / "TaskA-v1" / "fpo-seed0" / "checkpoint.pt").read_bytes() == newer
    shutil.copytree(tmp_path / "stale", stale)  # an old resume/ copy left behind by hand
    fresh = tmp_path / "fresh"
    out = _carry("restore", fresh, store)
    assert "restored TaskA-v1/fpo-seed0 (complete)" in out and "kept TaskA-v1/fpo-seed0" in out
    assert (fresh / "TaskA-v1" / "fpo-seed0" / "checkpoint.pt").read_bytes() == newer


def test_bad_mode_is_an_error(tmp_path: Path) -> None:
    proc = subprocess.run(["bash", str(_SCRIPT), "upload", str(tmp_path)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "MODE must be save or restore" in proc.stderr

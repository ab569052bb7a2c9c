"""The sweep: folder layout, skip / resume / fresh, config mismatch, failures, Ctrl-C, Ray backend."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from fpo_ref.deep import sweep
from fpo_ref.deep import train as train_mod
from fpo_ref.deep.config import Config, PPOConfig, RunConfig, config_to_dict, resolve

ENV = "SafetyHopperVelocity-v1"
#: Train options of every tiny run: epochs of 2 envs x 100 steps, one update pass of 2 minibatches.
TINY = ["--num-envs", "2", "--steps-per-epoch", "200", "--batch-size", "100", "--update-iters", "1",
        "--progress", "false"]
TOTAL = 600  # 3 epochs
#: Seconds the Ctrl-C test waits for a run to write its first epoch / for the sweep to exit: a bound
#: on a hang, not a speed check. 60 s were exceeded twice on a 2-core machine at load average 10
#: (the sweep's children start torch and MuJoCo under that load); 180 s leaves room for that.
WAIT_S = 180


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _sweep_argv(out: Path, algos, seeds, total: int = TOTAL) -> list[str]:
    return ["--envs", ENV, "--algos", *algos, "--seeds", *map(str, seeds), "--total-steps", str(total),
            "--out", str(out), "--refresh", "1000", "--jobs", "2", "--", *TINY]


def _train_argv(run_dir: Path, algo: str, seed: int) -> list[str]:
    """What the sweep must ask train for, written out independently of the sweep's code."""
    return ["--env", ENV, "--algo", algo, "--seed", str(seed), "--total-steps", str(TOTAL),
            "--run-dir", str(run_dir), "--torch-threads", "1", *TINY]


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "progress.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _epochs(run_dir: Path) -> list[int]:
    return [int(r["epoch"]) for r in _rows(run_dir)]


def _ckpt_epoch(run_dir: Path) -> int:
    return int(torch.load(run_dir / "checkpoint.pt", weights_only=False)["epoch"])


def test_grid_layout_and_tagged_variants(tmp_path):
    grid = sweep.build_grid([ENV], ["fpo", "ppo"], [0, 1], tmp_path / "g", 1000, tag="cvf",
                            train_args=["--feasibility", "cvf"])
    names = [s.name for s in grid]
    assert names == [f"{ENV}/fpo-cvf-seed0", f"{ENV}/fpo-cvf-seed1", f"{ENV}/ppo-cvf-seed0",
                     f"{ENV}/ppo-cvf-seed1"]
    assert grid[0].run_dir == (tmp_path / "g" / ENV / "fpo-cvf-seed0").resolve()
    assert grid[0].label == "fpo-cvf"
    argv = grid[0].train_argv()
    assert argv[-2:] == ["--feasibility", "cvf"] and "--torch-threads" in argv
    plain = sweep.build_grid([ENV], ["ppo_lag"], [3], tmp_path, None)
    assert plain[0].run_dir.name == "ppo_lag-seed3" and "--total-steps" not in plain[0].train_argv()
    states = dict(zip(names, ["done", "running", "pending", "failed"], strict=True))
    total = dict.fromkeys(names, 1000)
    full = sweep.progress_view(grid, states, total, "t").splitlines()
    assert "done 1  running 1  failed 1  pending 1 (of 4)" in full[0] and len(full) == 2 + 4
    short = sweep.progress_view(grid, states, total, "t", full=False).splitlines()
    assert [line.split()[0] for line in short[2:]] == [names[1], names[3]]  # running and failed only
    assert "0/1000" in short[2] and short[2].split()[-2:] == ["-", "-"]  # no progress.csv yet


@pytest.mark.parametrize(("extra", "message"), [
    (["--", "--seed", "3"], "--seed is set by the sweep itself"),
    (["--train-args=--run-dir=elsewhere --gamma 0.9"], "--run-dir is set by the sweep itself"),
    (["--tag", "a/b"], "--tag must be"),
    (["--tag", "x-seed2"], "may not end in 'seed<N>'"),
    (["--", "--gamma", "2"], "--gamma must lie in (0, 1)"),
])
def test_bad_requests_are_refused(extra, message, tmp_path, capsys):
    argv = ["--envs", ENV, "--algos", "fpo", "--seeds", "0", "--out", str(tmp_path), *extra]
    assert sweep.main(argv) == 2
    err = capsys.readouterr().err
    assert "error: " in err and message in err and "Traceback" not in err


def test_a_folder_with_another_config_is_an_error_and_nothing_runs(tmp_path, capsys):
    out = tmp_path / "grid"
    run_dir = out / ENV / "fpo-seed0"
    run_dir.mkdir(parents=True)
    other = resolve(Config(run=RunConfig(env=ENV, algo="fpo", seed=0, total_steps=TOTAL, num_envs=2,
                                         steps_per_epoch=200, run_dir=str(run_dir.resolve())),
                           ppo=PPOConfig(batch_size=100, update_iters=2)))
    (run_dir / "config.json").write_text(json.dumps(config_to_dict(other)))
    for extra in ([], ["--status"]):
        argv = ["--envs", ENV, "--algos", "fpo", "--seeds", "0", "--total-steps", str(TOTAL), "--out",
                str(out), *extra, "--", *TINY]
        assert sweep.main(argv) == 2
        err = capsys.readouterr().err
        assert "holds a run with another config" in err and "ppo.update_iters: folder 2, sweep 1" in err
    assert not (run_dir / sweep.LOG_NAME).exists()  # nothing was started
    # run.progress only changes what is printed, so it is not a difference:
    same = json.loads(json.dumps(config_to_dict(other)))
    changed = json.loads(json.dumps(same))
    changed["run"]["progress"] = not changed["run"]["progress"]
    assert sweep.config_differences(changed, same) == []


def test_sweep_skips_complete_resumes_interrupted_and_reports_failed_runs(tmp_path, monkeypatch, capsys):
    out = (tmp_path / "grid").resolve()
    complete, interrupted = out / ENV / "ppo-seed0", out / ENV / "fpo-seed0"
    # A complete run, trained directly.
    assert train_mod.main(_train_argv(complete, "ppo", 0)) == 0
    # An interrupted run, started with a relative --run-dir (from tmp_path): Ctrl-C in the rollout of
    # its second epoch leaves the checkpoint of epoch 0.
    real_collect, calls = train_mod.collect, []

    def collect_then_interrupt(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_collect(*args, **kwargs)

    monkeypatch.setattr(train_mod, "collect", collect_then_interrupt)
    assert train_mod.main(_train_argv(interrupted.relative_to(tmp_path.resolve()), "fpo", 0)) == 130
    monkeypatch.setattr(train_mod, "collect", real_collect)
    assert _ckpt_epoch(interrupted) == 0 and _epochs(interrupted) == [0]
    first_row = _rows(interrupted)[0]  # a resumed run keeps it (and its wall-clock time); a restart not
    complete_mtime = (complete / "checkpoint.pt").stat().st_mtime_ns
    # ppo-seed1 fails (its train command exits 3 after printing); fpo-seed1 is fresh.
    real_command = sweep.train_command

    def command(spec, state):
        if spec.algo == "ppo" and spec.seed == 1:
            return [sys.executable, "-c", "print('boom: simulated failure'); raise SystemExit(3)"]
        return real_command(spec, state)

    monkeypatch.setattr(sweep, "train_command", command)
    capsys.readouterr()
    assert sweep.main(_sweep_argv(out, ["fpo", "ppo"], [0, 1])) == 1
    text = capsys.readouterr().out
    assert "4 runs, 1 complete, 3 to run" in text
    assert f"FAILED {ENV}/ppo-seed1: train exited with status 3" in text and "boom: simulated failure" in text
    # The complete run was not touched, the interrupted one resumed at epoch 1, the fresh one ran.
    assert (complete / "checkpoint.pt").stat().st_mtime_ns == complete_mtime
    assert not (complete / sweep.LOG_NAME).exists()
    log = (interrupted / sweep.LOG_NAME).read_text()
    assert "interrupted (1/3 epochs)" in log and f"fpo_ref.deep.train --resume {interrupted}" in log
    assert _rows(interrupted)[0] == first_row
    for run_dir in (interrupted, out / ENV / "fpo-seed1"):
        assert _ckpt_epoch(run_dir) == 2 and _epochs(run_dir) == [0, 1, 2]
    cfg = json.loads((out / ENV / "fpo-seed1" / "config.json").read_text())
    assert cfg["run"]["torch_threads"] == 1 and cfg["ppo"]["update_iters"] == 1
    # Again, without the failing seed: everything is complete, nothing is started.
    monkeypatch.setattr(sweep, "train_command", real_command)
    assert sweep.main(_sweep_argv(out, ["fpo", "ppo"], [0])) == 0
    text = capsys.readouterr().out
    assert "2 runs, 2 complete, 0 to run" in text and "started" not in text and "resumed" not in text
    assert sweep.main(["--status", *_sweep_argv(out, ["fpo", "ppo"], [0, 1])]) == 0
    view = capsys.readouterr().out
    assert "done 3  pending 1 (of 4)" in view and f"{ENV}/ppo-seed1  pending" in view


def test_ctrl_c_stops_the_runs_and_keeps_their_checkpoints(tmp_path):
    out = (tmp_path / "grid").resolve()
    run_dir = out / ENV / "ppo-seed0"
    cmd = [sys.executable, "-m", "fpo_ref.deep.sweep", *_sweep_argv(out, ["ppo"], [0], total=200_000)]
    # SIGINT back to its default in the sweep process: a test session started in the background by a
    # non-interactive shell (`pytest ... &`) ignores SIGINT, the ignore survives exec, and Python
    # then installs no KeyboardInterrupt handler, so the sweep would never see the Ctrl-C under test.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONPATH": str(Path(sweep.__file__).parents[2])},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + WAIT_S
        while not ((run_dir / "checkpoint.pt").exists() and len(_epochs(run_dir)) >= 1):
            assert proc.poll() is None and time.monotonic() < deadline, proc.stdout and proc.stdout.read()
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, text
    assert "interrupted; run the same command again to continue" in text
    assert not sweep.lock_held(run_dir)  # the train process that held the lock has exited
    assert "interrupted; continue with: python -m fpo_ref.deep.train --resume" in (
        run_dir / sweep.LOG_NAME).read_text()
    requested = sweep.requested_config(sweep.build_grid([ENV], ["ppo"], [0], out, 200_000,
                                                        train_args=TINY)[0])
    state = sweep.inspect_run(run_dir, requested)
    assert state.kind == "interrupted" and 1 <= state.epochs_done < state.n_epochs == 1000


def test_ray_backend_runs_the_grid_on_a_local_instance(tmp_path, capsys):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'fpo-ref[ray]'")
    out = (tmp_path / "grid").resolve()
    argv = ["--envs", ENV, "--algos", "ppo", "--seeds", "0", "--total-steps", "200", "--out", str(out),
            "--backend", "ray", "--jobs", "1", "--refresh", "1000", "--", *TINY]
    assert sweep.main(argv) == 0
    assert f"done {ENV}/ppo-seed0 (finished)" in capsys.readouterr().out
    assert _ckpt_epoch(out / ENV / "ppo-seed0") == 0 and _epochs(out / ENV / "ppo-seed0") == [0]

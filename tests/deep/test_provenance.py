"""``provenance.json``: one record per start and resume of a run, with code, packages and machine."""

from __future__ import annotations

import json
import subprocess
from importlib import metadata
from pathlib import Path

import pytest

from fpo_ref.deep import provenance
from fpo_ref.deep.train import main

TINY = ["--num-envs", "2", "--steps-per-epoch", "40", "--batch-size", "40", "--update-iters", "1",
        "--progress", "false"]
ROOT = Path(provenance.__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def test_start_and_resume_each_append_a_record(tmp_path):
    run = tmp_path / "run"
    assert main(["--run-dir", str(run), "--total-steps", "80", *TINY]) == 0
    assert main(["--resume", str(run)]) == 0  # a complete run: nothing to train, one more record
    records = provenance.read_provenance(run)
    assert [(r["event"], r["epoch"]) for r in records] == [("start", 0), ("resume", 2)]
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True)
    for r in records:
        assert r["torch"] == metadata.version("torch") and r["mujoco"] == metadata.version("mujoco")
        assert r["numpy"] == metadata.version("numpy") and r["gymnasium"] == metadata.version("gymnasium")
        assert r["torch_threads"] == 1 and r["cpu"] == provenance.cpu_model()
        if head.returncode == 0:  # a git checkout: the commit is its HEAD, dirty a bool
            assert r["commit"] == head.stdout.strip() and isinstance(r["dirty"], bool)
    # Not part of the config a sweep compares: config.json does not mention it.
    assert "provenance" not in (run / "config.json").read_text(encoding="utf-8")


def test_bad_files_and_events_are_refused(tmp_path):
    assert provenance.read_provenance(tmp_path) == []
    (tmp_path / provenance.PROVENANCE_NAME).write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match="not valid JSON"):
        provenance.read_provenance(tmp_path)
    (tmp_path / provenance.PROVENANCE_NAME).write_text(json.dumps({"event": "start"}), encoding="utf-8")
    with pytest.raises(ValueError, match="list of records"):
        provenance.read_provenance(tmp_path)
    with pytest.raises(ValueError, match="event must be"):
        provenance.provenance_record("restart", 0, 1)


def test_run_files_take_the_umask_not_mkstemps_private_mode(tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        run = tmp_path / "run"
        assert main(["--run-dir", str(run), "--total-steps", "40", *TINY]) == 0
    finally:
        os.umask(old)
    for name in ("config.json", "progress.csv", "checkpoint.pt", provenance.PROVENANCE_NAME):
        assert stat.S_IMODE((run / name).stat().st_mode) == 0o644, name


def test_the_record_names_the_kernel_choice(monkeypatch):
    """The CPU capability torch runs with, and the variables that override it (where set)."""
    import torch

    from fpo_ref.deep.provenance import provenance_record

    monkeypatch.delenv("ATEN_CPU_CAPABILITY", raising=False)
    monkeypatch.delenv("MKL_CBWR", raising=False)
    plain = provenance_record("start", 0, 1)
    assert plain["kernel_env"] == {}
    assert plain["cpu_capability"] == str(torch.backends.cpu.get_cpu_capability())
    monkeypatch.setenv("MKL_CBWR", "AVX2")
    assert provenance_record("resume", 3, 1)["kernel_env"] == {"MKL_CBWR": "AVX2"}

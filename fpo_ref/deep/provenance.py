"""Where and with what a run was trained: ``provenance.json`` beside ``config.json``, one record per start.

Training floats depend on more than the config: the code's commit, the versions of the numerical
packages and, for the update's float32 kernels, the CPU model (docs/algorithm.md, "Reproducibility").
``train`` appends one record when a run starts and one at every resume, so a run that moved between
machines says which epochs ran where. The file is not part of the config that a sweep compares, so a
run may resume on another machine.

A record: ``event`` (``"start"`` or ``"resume"``), ``epoch`` (the first epoch this process trains),
``time`` (UTC, ISO 8601), ``commit`` (the fpo-ref checkout's ``HEAD``, ``None`` outside a git
checkout) and ``dirty`` (uncommitted changes to tracked files), ``python``, ``torch``, ``numpy``,
``mujoco``, ``gymnasium`` versions, ``cpu`` (the model name), ``cpu_capability`` (the instruction
set torch's vectorised kernels use, e.g. ``AVX2``), ``kernel_env`` (the variables that override torch's
and MKL's choice of kernels, ``ATEN_CPU_CAPABILITY`` and ``MKL_CBWR``, where set;
``benchmarks/cpu_determinism.py``), ``machine`` (the architecture), ``host`` and ``torch_threads``.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

__all__ = ["PROVENANCE_NAME", "append_provenance", "cpu_model", "provenance_record", "read_provenance"]

PROVENANCE_NAME = "provenance.json"
_PACKAGES = ("torch", "numpy", "mujoco", "gymnasium")
#: Environment variables that choose torch's and MKL's CPU kernels, and so the floats.
KERNEL_ENV = ("ATEN_CPU_CAPABILITY", "MKL_CBWR")


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _git(root: Path, *args: str) -> str | None:
    try:
        proc = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


def _cpu_capability() -> str | None:
    """The instruction set of torch's vectorised CPU kernels (``None`` without torch)."""
    try:
        import torch
    except ImportError:
        return None
    return str(torch.backends.cpu.get_cpu_capability())


def provenance_record(event: str, epoch: int, torch_threads: int) -> dict[str, Any]:
    """The record of this process: code, packages, machine (see the module docstring)."""
    if event not in ("start", "resume", "evaluate"):
        raise ValueError(f"event must be 'start', 'resume' or 'evaluate', got {event!r}")
    root = Path(__file__).resolve().parents[2]
    commit = _git(root, "rev-parse", "HEAD")
    status = _git(root, "status", "--porcelain", "--untracked-files=no") if commit else None
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"event": event, "epoch": int(epoch),
            "time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "commit": commit, "dirty": None if status is None else bool(status),
            "python": platform.python_version(), **versions, "cpu": cpu_model(),
            "cpu_capability": _cpu_capability(),
            "kernel_env": {k: os.environ[k] for k in KERNEL_ENV if k in os.environ},
            "machine": platform.machine(), "host": platform.node(), "torch_threads": int(torch_threads)}


def read_provenance(run_dir: Path) -> list[dict[str, Any]]:
    """The records of ``run_dir`` (empty for a run written before the file existed)."""
    path = Path(run_dir) / PROVENANCE_NAME
    if not path.exists():
        return []
    try:
        records = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path} is not valid JSON ({exc}); it should hold a list of records") from None
    if not isinstance(records, list):
        raise ValueError(f"{path} should hold a list of records, got {type(records).__name__}")
    return records


def append_provenance(run_dir: Path, record: dict[str, Any]) -> Path:
    """Append ``record`` to ``run_dir``'s provenance file, atomically."""
    from fpo_ref.deep.checkpoint import atomic_write_bytes

    path = Path(run_dir) / PROVENANCE_NAME
    records = [*read_provenance(run_dir), record]
    atomic_write_bytes(path, (json.dumps(records, indent=2) + "\n").encode())
    return path

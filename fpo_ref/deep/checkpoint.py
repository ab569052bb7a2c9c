"""Atomic checkpoints: write to a temporary file, fsync, rename over the old one.

A checkpoint holds everything needed to continue a run bit-for-bit at an epoch boundary: the
networks, optimisers, observation normaliser, ``β`` and the Lagrange multiplier (inside the agent's
state), the torch and numpy generator states, and the epoch and step counters. Only the latest
checkpoint is kept.

Snapshots keep the feasibility critic ``F_phi`` and the observation normaliser of chosen epochs, for
plots of the learned feasible region over training (Figure 3): ``snapshots/epoch-<K>.pt`` after
``K`` epochs, for ``K`` in 1, 2, 5, 10, 20, 50, 100, ... (:func:`is_snapshot_epoch`) and after the
last epoch.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

import torch

__all__ = [
    "CHECKPOINT_NAME",
    "SNAPSHOT_DIR",
    "UnreadableRunFile",
    "atomic_write_bytes",
    "is_snapshot_epoch",
    "list_snapshots",
    "load_checkpoint",
    "load_snapshot",
    "save_checkpoint",
    "save_snapshot",
]

CHECKPOINT_NAME = "checkpoint.pt"
SNAPSHOT_DIR = "snapshots"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never a mix.

    The file gets the mode an ordinary ``open(path, "w")`` would give it (``0o666`` less the umask),
    not ``mkstemp``'s private ``0o600``, so that run folders are readable as the user's umask allows.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save_checkpoint(run_dir: Path, state: dict[str, Any]) -> Path:
    import io

    buf = io.BytesIO()
    torch.save(state, buf)
    path = Path(run_dir) / CHECKPOINT_NAME
    atomic_write_bytes(path, buf.getvalue())
    return path


class UnreadableRunFile(ValueError):
    """A run folder's file exists but cannot be read (truncated, not what its name says)."""


def load_checkpoint(run_dir: Path) -> dict[str, Any]:
    """The checkpoint of ``run_dir``; ``UnreadableRunFile`` (a ``ValueError``) naming the file when it
    is truncated or not a checkpoint, ``FileNotFoundError`` when there is none."""
    path = Path(run_dir) / CHECKPOINT_NAME
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises RuntimeError, EOFError, UnpicklingError, ... for a bad file
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UnreadableRunFile(f"{path} cannot be read as a checkpoint ({reason}); it is truncated or "
                                "not a checkpoint") from None
    if not isinstance(state, dict) or "epoch" not in state:
        raise UnreadableRunFile(f"{path} is not a training checkpoint (no epoch counter)")
    return state


def is_snapshot_epoch(epochs_done: int) -> bool:
    """Whether a snapshot is kept after ``epochs_done`` epochs: 1, 2 and 5 times a power of ten.

    >>> [k for k in range(1, 600) if is_snapshot_epoch(k)]
    [1, 2, 5, 10, 20, 50, 100, 200, 500]
    """
    if epochs_done < 1:
        return False
    while epochs_done % 10 == 0:
        epochs_done //= 10
    return epochs_done in (1, 2, 5)


def _snapshot_path(run_dir: Path, epochs_done: int) -> Path:
    return Path(run_dir) / SNAPSHOT_DIR / f"epoch-{epochs_done:05d}.pt"


def save_snapshot(run_dir: Path, epochs_done: int, state: dict[str, Any]) -> Path:
    """Write ``state`` (e.g. ``F_phi`` and the normaliser) as the snapshot after ``epochs_done`` epochs."""
    import io

    path = _snapshot_path(run_dir, epochs_done)
    path.parent.mkdir(exist_ok=True)
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())
    return path


def list_snapshots(run_dir: Path) -> list[int]:
    """The epoch counts that ``run_dir`` has snapshots of, ascending."""
    folder = Path(run_dir) / SNAPSHOT_DIR
    if not folder.is_dir():
        return []
    return sorted(int(p.stem.removeprefix("epoch-")) for p in folder.glob("epoch-*.pt"))


def load_snapshot(run_dir: Path, epochs_done: int) -> dict[str, Any]:
    path = _snapshot_path(run_dir, epochs_done)
    if not path.exists():
        have = ", ".join(map(str, list_snapshots(run_dir))) or "none"
        raise FileNotFoundError(f"no snapshot after {epochs_done} epochs in {run_dir} (it has: {have})")
    return torch.load(path, map_location="cpu", weights_only=False)

"""Checkpoints and snapshots load with torch's restricted unpickler (``weights_only=True``).

Every ``.pt`` file committed under ``results/`` (checkpoints of finished and interrupted runs,
snapshots of ``F_phi``) loads with the package's loader; a file that holds any other object is
refused with the file named, and the object is never built.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch

from fpo_ref.deep.checkpoint import (
    CHECKPOINT_NAME,
    SAFE_GLOBALS,
    SNAPSHOT_DIR,
    UnreadableRunFile,
    load_checkpoint,
    load_snapshot,
    save_checkpoint,
)

RESULTS = Path(__file__).resolve().parents[2] / "results"


def test_every_committed_checkpoint_and_snapshot_loads_with_the_safe_loader():
    checkpoints = sorted(RESULTS.rglob(CHECKPOINT_NAME))
    snapshots = sorted(RESULTS.rglob(f"{SNAPSHOT_DIR}/epoch-*.pt"))
    assert checkpoints and snapshots  # the search found the committed runs (18 and 156 when written)
    assert set(RESULTS.rglob("*.pt")) == {*checkpoints, *snapshots}  # nothing else to load
    for path in checkpoints:
        state = load_checkpoint(path.parent)
        assert isinstance(state["epoch"], int) and isinstance(state["agent"]["model"], dict)
        assert state["torch_generator"].dtype == torch.uint8
        assert isinstance(state["numpy_rng"]["state"]["state"], int)  # PCG64's state: Python ints
    for path in snapshots:
        snap = load_snapshot(path.parent.parent, int(path.stem.removeprefix("epoch-")))
        assert all(isinstance(v, torch.Tensor) for v in snap["f"].values())
    assert SAFE_GLOBALS == ()  # none of them needed a class allow-listed


class _Planted:
    """An object whose unpickling would write a file: what a hostile ``checkpoint.pt`` could do."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.write_text, (self.marker, "built"))


def test_a_checkpoint_holding_another_object_is_refused_and_the_object_not_built(tmp_path):
    marker = tmp_path / "marker"
    save_checkpoint(tmp_path, {"epoch": 0, "agent": {}, "extra": _Planted(marker)})
    with pytest.raises(UnreadableRunFile, match=rf"^{re.escape(str(tmp_path / CHECKPOINT_NAME))} cannot be "
                       "read as a checkpoint .*Weights only load failed"):
        load_checkpoint(tmp_path)
    assert not marker.exists()

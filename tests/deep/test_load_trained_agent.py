"""``train.load_trained_agent``: the public way analysis code gets a run's trained agent.

Checked against the checkpoint file itself (read with torch, not through the function): every tensor
of the networks, every optimizer's state and ``beta`` are the checkpoint's, for committed runs of each
algorithm family and for a run trained here.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from fpo_ref.deep.checkpoint import UnreadableRunFile
from fpo_ref.deep.train import agent_state, load_trained_agent

ROOT = Path(__file__).resolve().parents[2]
COMMITTED = [ROOT / "results/table2/data/SafetySwimmerVelocity-v1" / run
             for run in ("fpo-seed0", "fpo-released-seed0", "ppo_lag-seed0")]


def _same(a, b) -> bool:
    """Recursive equality of nested dicts/lists of tensors and numbers."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return (isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(_same(x, y) for x, y in zip(a, b, strict=True)))
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    return a == b


@pytest.mark.parametrize("run", COMMITTED, ids=lambda r: r.name)
def test_committed_run_loads_as_its_checkpoint(run):
    cfg, agent, _ = load_trained_agent(run)
    raw = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert cfg.run.env == "SafetySwimmerVelocity-v1"
    assert _same(agent.state_dict(), raw["agent"]["model"])
    assert _same(agent_state(agent), raw["agent"])


def test_trained_here_round_trips(tmp_path):
    from fpo_ref.deep.train import main

    run = tmp_path / "r"
    main(["--env", "SafetyPointCircle1-v0", "--total-steps", "200", "--steps-per-epoch", "100",
          "--num-envs", "2", "--batch-size", "50", "--run-dir", str(run), "--progress", "false"])
    _, agent, ckpt = load_trained_agent(run)
    raw = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert ckpt["epoch"] == raw["epoch"] == 1
    assert _same(agent_state(agent), raw["agent"])


def test_damaged_folder_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        load_trained_agent(tmp_path)
    (tmp_path / "config.json").write_text("{", encoding="utf-8")
    with pytest.raises(UnreadableRunFile, match=r"config\.json"):
        load_trained_agent(tmp_path)

"""``train.load_trained_agent``: the public way analysis code gets a run's trained agent.

Checked against the checkpoint file itself (read with torch, not through the function): every tensor
of the networks, every optimizer's state and ``beta`` are the checkpoint's, for committed runs of each
algorithm family and for a run trained here. The committed checkpoints predate the agent's parts;
their keys are mapped here by the renames written out in :func:`_expected_state` (not by the code
under test), and every committed ``checkpoint.pt`` and snapshot under ``results/`` loads.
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


def _expected_state(raw: dict, algo: str, recovery: bool, lam_out: bool, adam_beta: bool) -> dict:
    """The current layout of a checkpoint written before the algorithms had parts, by hand: ``f.*`` is
    FPO's ``feasibility_critic`` or PPO-Lag's ``cost_critic``, ``rc.*`` the ``recovery_critic``;
    PPO-Lag's multiplier (model key ``multiplier``) with its Adam and cost window, FPO's ``beta``
    (with its Adam under ``--beta-optimizer adam``) and ``lam_out``; nothing else."""
    second = {"fpo": "feasibility_critic", "ppo_lag": "cost_critic"}.get(algo)
    model = {}
    for key, value in raw["model"].items():
        if key.startswith("f."):
            if second:
                model[second + key[1:]] = value
        elif key.startswith("rc."):
            model["recovery_critic" + key[2:]] = value
        elif key != "multiplier":
            model[key] = value
    out = {"format": 2, "model": model, "opt_actor": raw["opt_actor"], "opt_v": raw["opt_v"]}
    if second:
        out[f"opt_{second}"] = raw["opt_f"]
    if recovery:
        out["opt_recovery_critic"] = raw["opt_rc"]
    if algo == "ppo_lag":
        out["multiplier"] = {"value": raw["model"]["multiplier"], "opt": raw["opt_multiplier"],
                             "cost_window": raw.get("cost_window", [])}
    if algo == "fpo":
        out["beta"] = {"value": raw["beta"], **({"opt": raw["opt_beta"]} if adam_beta else {})}
        out["lam_out"] = raw["lam_out"] if lam_out else None
    return out


@pytest.mark.parametrize("run", COMMITTED, ids=lambda r: r.name)
def test_committed_run_loads_as_its_checkpoint(run):
    cfg, agent, _ = load_trained_agent(run)
    raw = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=False)
    assert cfg.run.env == "SafetySwimmerVelocity-v1"
    released = run.name.startswith("fpo-released")
    expected = _expected_state(raw["agent"], cfg.run.algo, recovery=released, lam_out=released,
                               adam_beta=released)
    assert _same(agent.state_dict(), expected["model"])
    assert _same(agent_state(agent), expected)


def _committed_runs() -> list[Path]:
    return sorted(p.parent for p in (ROOT / "results").rglob("checkpoint.pt"))


@pytest.mark.parametrize("run", _committed_runs(), ids=lambda r: str(r.relative_to(ROOT / "results")))
def test_every_committed_checkpoint_and_snapshot_loads(run):
    """Every committed run folder's checkpoint loads into the agent of its config (its tensors by the
    hand-written renames), and each of its snapshots' critic loads into the critic snapshots keep."""
    cfg, agent, _ = load_trained_agent(run)
    raw = torch.load(run / "checkpoint.pt", map_location="cpu", weights_only=False)["agent"]
    if "format" not in raw:  # written before the algorithms had parts
        fpo = cfg.fpo
        cdf = cfg.run.algo == "fpo" and fpo.feasibility == "cdf"
        raw = _expected_state(raw, cfg.run.algo, recovery=cdf and fpo.recovery_critic,
                              lam_out=cdf and fpo.lam_out, adam_beta=fpo.beta_optimizer == "adam")
    assert _same(agent.state_dict(), raw["model"])
    for snap in sorted((run / "snapshots").glob("epoch-*.pt")):
        state = torch.load(snap, map_location="cpu", weights_only=True)
        agent.norm.load_state_dict(state["norm"])
        if agent.snapshot_critic is not None:
            agent.snapshot_critic.load_state_dict(state["f"])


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

"""How a run's feasibility critic judged its final policy's states over training: the F_phi snapshots.

    python results/full_budget/probe_snapshots.py RUN_DIR [RUN_DIR ...]

Collects one epoch of ``RUN_DIR``'s final policy (``probe_common.fresh_epoch``: Table 1's 20 envs x
1000 steps from resets seeded 1000-1019), keeping the raw observations, and evaluates every
``snapshots/epoch-*.pt`` (``F_phi`` and the observation normaliser as they were after that epoch)
on them. Per snapshot it prints the mean of ``F_hat``, the share of steps it puts inside the
region (``F_hat <= eps``, Sec. 4.4's critic rule), the share it puts inside among the steps with no
violation within the next 20 steps ("safe ahead"), and its correlation with the Monte-Carlo
stand-in for the CDF, ``y_t = max(c_t, gamma_c y_{t+1})`` within the episode. The states are the
final policy's, so an early snapshot is judged on states its own policy may not have visited; what
the numbers separate is a critic that calls this gait's states infeasible from one that does not.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # results/: probe_common
from probe_common import corr, fresh_epoch, violation_ahead

#: Steps looked ahead for "safe ahead": 20 steps is where gamma_c^t falls under 0.36 (gamma_c 0.95),
#: so a state with no violation in that window has a CDF under about 0.36 whatever comes later.
SAFE_AHEAD = 20


def _epoch_with_raw(run: Path):
    """``fresh_epoch`` with the raw observations of the epoch's steps, ``(T, n, obs_dim)``."""
    from fpo_ref.deep.agent import Agent

    recorded: list[np.ndarray] = []
    returned: list[torch.Tensor] = []
    original = Agent.observe

    def observe(self, raw, update=True):
        out = original(self, raw, update)
        if update:  # the steps' observations; the bootstrap of a finished episode is not updated
            recorded.append(np.array(raw, dtype=np.float64, copy=True))
            returned.append(out.clone())
        return out

    Agent.observe = observe
    try:
        cfg, agent, ro, stats = fresh_epoch(run)
    finally:
        Agent.observe = original
    horizon = ro.cost.shape[0]
    if len(recorded) < horizon:
        raise RuntimeError(f"recorded {len(recorded)} observation batches for a {horizon}-step epoch")
    # the recorded batches are the rollout's steps, in order: their normalised form is ro.obs exactly
    if not torch.equal(torch.stack(returned[:horizon]), ro.obs):
        raise RuntimeError("the recorded observations are not the rollout's steps")
    return cfg, agent, ro, stats, np.stack(recorded[:horizon])


def probe(run: Path) -> None:
    cfg, agent, ro, stats, raw = _epoch_with_raw(run)
    c = (ro.cost > 0).astype(np.float64)
    done = ro.terminated | ro.truncated
    mc = violation_ahead(ro.cost, done, cfg.ppo.cost_gamma)
    ahead = np.zeros_like(c)  # violations within the next SAFE_AHEAD steps of the episode
    for t in range(c.shape[0]):
        alive = np.ones(c.shape[1], dtype=bool)
        for k in range(t, min(t + SAFE_AHEAD, c.shape[0])):
            ahead[t] += alive * c[k]
            alive &= ~done[k]
    safe = (ahead == 0).reshape(-1)
    eps = cfg.fpo.eps
    print(f"{run}: final policy's epoch: cost {stats.mean('costs'):.1f}, return {stats.mean('returns'):.1f}, "
          f"step violation rate {c.mean():.4f}, safe ahead ({SAFE_AHEAD} steps) {safe.mean():.3f}, "
          f"MC mean {mc.mean():.3f}; eps {eps}")
    x = raw.reshape(-1, raw.shape[-1])
    snaps = sorted((run / "snapshots").glob("epoch-*.pt"))
    if not snaps:
        print("  no snapshots/")
    for path in snaps:
        snap = torch.load(path, map_location="cpu", weights_only=False)
        probe_agent = copy.deepcopy(agent)
        probe_agent.snapshot_critic.load_state_dict(snap["f"])
        probe_agent.norm.load_state_dict(snap["norm"])
        with torch.no_grad():
            f = probe_agent.snapshot_critic(probe_agent.observe(x, update=False)).double().numpy().reshape(-1)
        inside = f <= eps
        check = ""
        if path == snaps[-1] and snap["epoch"] + 1 == int(cfg.run.total_steps // cfg.run.steps_per_epoch):
            # the last snapshot is the final critic: it must give the rollout's own F_hat
            check = f" (the rollout's own F_hat: max difference {np.abs(f - ro.f.reshape(-1)).max():.1e})"
        print(f"  after epoch {snap['epoch'] + 1:4d} ({snap['env_steps']:>10,} steps): "
              f"F_hat mean {f.mean():.3f}, inside {inside.mean():.3f}, "
              f"inside among safe-ahead steps {inside[safe].mean():.3f}, "
              f"corr(F_hat, MC) {corr(f, mc.reshape(-1)):.2f}{check}")


if __name__ == "__main__":
    torch.set_num_threads(1)
    for arg in sys.argv[1:]:
        probe(Path(arg))

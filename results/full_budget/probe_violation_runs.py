"""What the paper's feasibility advantage says at violating steps, and how long violations last.

    python results/full_budget/probe_violation_runs.py RUN_DIR [RUN_DIR ...]

For an FPO run: loads its final checkpoint, collects one epoch (Table 1's 20 envs x 1000 steps)
from resets seeded 1000-1019 (``results/probe_common.fresh_epoch``, as ``probe_region.py``), and computes the
update's advantages. It prints the share of violating steps (``c_t = 1``: the step's action led to
a violating state), ``F̂`` and the raw (unstandardised) feasibility advantage ``A_F`` at violating
and at other steps, and the length of the run of consecutive violating steps that each violating
step starts (within its episode segment, to the batch end).

At a violating step Eq. (15)'s trace is cut (``cdf_gae``), so ``A_F = 1 − F̂(x_t)`` there: a
function of the state, the same whether the violation lasts one step or a hundred. The CDF counts
the first violation only; a task's episode cost counts every violating step.

At violating steps it also prints the correlation of ``A_F`` with the number of violating steps
still ahead (what the episode cost charges; NaN where ``A_F`` is constant), and, for a run with the
release's recovery critic (``--recovery-critic true``), the recovery advantage ``A_RC`` there (the
CDF of ``1 - c``) with the same correlation.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # results/: probe_common
from probe_common import corr, fresh_epoch, run_config


def violation_runs(c: np.ndarray, done: np.ndarray) -> np.ndarray:
    """Per step, the number of consecutive violating steps from it on (0 where ``c_t = 0``), cut at
    episode ends (``done``) and at the batch end; ``c`` and ``done`` are ``(T, n_envs)`` booleans.

    >>> violation_runs(np.array([[1], [1], [0], [1]], bool), np.zeros((4, 1), bool))[:, 0]
    array([2., 1., 0., 1.])
    >>> violation_runs(np.array([[1], [1]], bool), np.array([[1], [0]], bool))[:, 0]
    array([1., 1.])
    """
    runs = np.zeros(c.shape)
    for t in range(c.shape[0] - 1, -1, -1):
        ahead = np.zeros(c.shape[1]) if t + 1 == c.shape[0] else np.where(done[t], 0.0, runs[t + 1])
        runs[t] = np.where(c[t], 1.0 + ahead, 0.0)
    return runs


def probe(run: Path) -> None:
    if run_config(run).run.algo != "fpo":
        raise SystemExit(f"{run}: an FPO run is needed (this one is {run_config(run).run.algo})")
    cfg, agent, ro, _ = fresh_epoch(run)
    a = agent.epoch_batch(ro)
    c = ro.cost > 0
    f, adv_f = np.asarray(a.f).reshape(c.shape), np.asarray(a.adv_f).reshape(c.shape)
    done = ro.terminated | ro.truncated
    runs = violation_runs(c, done)  # (T, n_envs)
    print(f"{run}: gamma_c {cfg.ppo.cost_gamma}, lambda {cfg.ppo.lam}; violating steps {c.mean():.4f}")
    if not c.any():
        print("  no violating step in the epoch")
        return
    print(f"  violating steps: F_hat mean {f[c].mean():.3f} (share > 0.9 {np.mean(f[c] > 0.9):.3f}), "
          f"raw A_F mean {adv_f[c].mean():.4f}, std {adv_f[c].std():.4f}, min {adv_f[c].min():.4f}")
    print(f"  other steps:     F_hat mean {f[~c].mean():.3f}, raw A_F mean {adv_f[~c].mean():.4f}, "
          f"std {adv_f[~c].std():.4f}")
    carried = np.zeros(c.shape, bool)  # the step continues a run begun before it in its episode
    carried[1:] = c[:-1] & ~done[:-1]
    starts = c & ~carried
    print(f"  run of consecutive violating steps from a violating step: mean {runs[c].mean():.1f}, "
          f"median {np.median(runs[c]):.0f}; {int(starts.sum())} runs begin in the epoch, "
          f"mean length {runs[starts].mean():.1f}")
    print(f"  at violating steps: corr(A_F, violating steps still ahead) {corr(adv_f[c], runs[c]):.2f}")
    if a.adv_rec is not None:  # the release's recovery critic
        adv_rc = np.asarray(a.adv_rec).reshape(c.shape)
        print(f"  recovery advantage A_RC at violating steps: mean {adv_rc[c].mean():.4f}, std "
              f"{adv_rc[c].std():.4f}; corr(A_RC, violating steps still ahead) "
              f"{corr(adv_rc[c], runs[c]):.2f}")


if __name__ == "__main__":
    torch.set_num_threads(1)
    for arg in sys.argv[1:]:
        probe(Path(arg))

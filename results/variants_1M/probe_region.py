"""What the final policy's update sees: one fresh epoch of a trained run, split by the feasible region.

    python results/variants_1M/probe_region.py RUN_DIR [RUN_DIR ...]

Loads ``RUN_DIR``'s last checkpoint (networks, normaliser, ``beta``, ``lam_out``), collects one epoch
(Table 1's 20 envs x 1000 steps) from resets seeded 1000-1019 (seeds no training epoch used), and
computes the advantages as the update would. It prints

* ``F_hat``: the feasibility critic on the epoch's states, with its share above 0.5 and 0.9, and
  its correlation with a Monte-Carlo stand-in for the CDF, ``y_t = max(c_t, gamma_c y_{t+1})``
  within the episode (the discounted indicator of a violation ahead, ``gamma_c`` of the run);
* the share of steps inside the region (the run's ``--feasible-mask`` rule) and the step
  violation rate ``mean c_t``;
* inside the region, and outside it at steps without and with a violation (``c_t = 0`` / ``1``;
  the released code's recovery advantage drives the latter): the mean size of the standardised
  reward advantage and of the feasibility advantage, and the correlation of the policy's
  advantage ``Ā`` with ``A`` and with ``-A_F`` (``Ā = w A - (1 - w) A_F`` inside and ``-A_F``
  outside in the paper's FPO; docs/algorithm.md has the released code's mixing).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # results/: probe_common
from probe_common import corr, fresh_epoch, violation_ahead


def probe(run: Path) -> None:
    cfg, agent, ro, stats = fresh_epoch(run)
    a = agent.epoch_batch(ro)
    c = (ro.cost > 0).astype(np.float64)
    mc = violation_ahead(ro.cost, ro.terminated | ro.truncated, cfg.ppo.cost_gamma)
    f, inside = a.f, a.feasible
    adv = agent.policy_advantage(a, np.arange(f.size))
    fpo = agent.algorithm
    lam_out = "" if fpo.lam_out.value is None else f", lam_out {fpo.lam_out.value:.2f}"
    print(f"{run}: beta {fpo.beta.optimizer.value:.3f}{lam_out}, epoch's episodes: "
          f"cost {stats.mean('costs'):.1f}, "
          f"return {stats.mean('returns'):.1f}")
    print(f"  F_hat mean {f.mean():.3f}, share > 0.5 {np.mean(f > 0.5):.2f}, > 0.9 {np.mean(f > 0.9):.2f}; "
          f"corr(F_hat, MC) {corr(f, mc.reshape(-1)):.2f} (MC mean {mc.mean():.3f})")
    print(f"  inside the region {inside.mean():.3f} of the steps; step violation rate {c.mean():.3f}")
    groups = (("inside", inside), ("outside, c=0", ~inside & ~a.violating),
              ("outside, c=1", ~inside & a.violating))
    for name, m in groups:
        if m.sum() > 1:
            print(f"  {name:12s} {m.sum():6d} steps: |A| {np.abs(a.adv_r_n[m]).mean():.3f}, "
                  f"|A_F| {np.abs(a.adv_f_n[m]).mean():.3f} (standardised); corr(Ā, A) "
                  f"{corr(adv[m], a.adv_r_n[m]):.2f}, corr(Ā, -A_F) {corr(adv[m], -a.adv_f_n[m]):.2f}")


if __name__ == "__main__":
    torch.set_num_threads(1)
    for arg in sys.argv[1:]:
        probe(Path(arg))

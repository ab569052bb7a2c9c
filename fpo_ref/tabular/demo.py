"""Exact feasible policy iteration on a grid world: the exact counterpart of the paper's Figure 3.

Run ``python -m fpo_ref.tabular.demo``. From the uniform random policy, every iteration solves
the region-wise step exactly (Problems 7 and 8 as LPs, Eq. 9) or, with ``--step trust-region``,
FPO's trust-region step (Problem 11) with step size ``--delta``. Each iteration prints the size of
the feasible region ``X^{pi_k}`` (all states, and those in ``X_init``), the value inside it,
``E_{d_init}[1[x in X^{pi_k}] V^{pi_k}(x)]``, the mean CDF outside it, and the size of the
approximate region ``{F <= eps}`` that the deep agent uses (Sec. 4.4). With exact ``F`` and KL trust
regions, Problem (11) keeps the support of a full-support ``pi_k``, so the exact region ``{F = 0}``
cannot grow while ``{F <= eps}`` does (see docs/findings.md). The CDF ``F^{pi_k}``
of chosen iterations is drawn with the hazards and the feasible region's boundary, and saved as
a PNG.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from fpo_ref.tabular.evaluation import cdf, value
from fpo_ref.tabular.models import circle_hazards, grid_world
from fpo_ref.tabular.programs import region_wise_step
from fpo_ref.tabular.reachability import feasible_region, max_feasible_region
from fpo_ref.tabular.trust_region import trust_region_step


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m fpo_ref.tabular.demo", description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=20, help="grid side length (default 20)")
    p.add_argument("--slip", type=float, default=0.1, help="slip probability (default 0.1)")
    p.add_argument("--gamma", type=float, default=0.95, help="discount factor (default 0.95)")
    p.add_argument("--step", choices=["exact", "trust-region"], default="exact",
                   help="region-wise step of Sec. 4.1 (exact) or Problem (11) (trust-region)")
    p.add_argument("--delta", type=float, default=0.02, help="trust-region size for --step trust-region")
    p.add_argument("--eps", type=float, default=0.1,
                   help="threshold of the approximate region {F <= eps} of Sec. 4.4 (default 0.1)")
    p.add_argument("--iterations", type=int, default=None,
                   help="maximum iterations (default 10 exact, 40 trust-region)")
    p.add_argument("--out", type=Path, default=Path("runs/tabular_demo/feasible_regions.png"),
                   help="where to save the figure (default runs/tabular_demo/feasible_regions.png)")
    return p.parse_args(argv)


def _hazards(size: int) -> np.ndarray:
    # Four circular hazards, like the hazard layout of the navigation tasks.
    circles = [(0.28, 0.30, 0.11), (0.70, 0.28, 0.09), (0.35, 0.72, 0.10), (0.72, 0.68, 0.12)]
    return circle_hazards(size, size, [(cx * size, cy * size, r * size) for cx, cy, r in circles])


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    if args.size < 4:
        print("error: --size must be at least 4", file=sys.stderr)
        return 2
    world = grid_world(args.size, args.size, _hazards(args.size), goal=(args.size // 2, args.size // 2),
                       slip=args.slip, gamma=args.gamma)
    mdp = world.mdp
    n_iter = args.iterations or (10 if args.step == "exact" else 40)
    x_max = max_feasible_region(mdp)
    print(f"grid {args.size}x{args.size}: {mdp.n_states} states, {int(mdp.violating.sum())} hazard cells, "
          f"maximal feasible region {int(x_max.sum())} states; step = {args.step}"
          + (f", delta = {args.delta}" if args.step == "trust-region" else ""))
    print(f"{'iter':>4} {'|X^pi|':>7} {'|X^pi ∩ X_init|':>16} {'|F <= eps|':>10} {'value inside':>13} "
          f"{'mean F outside':>15} {'time':>6}")
    pi = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)
    history = []
    t0 = time.perf_counter()
    for k in range(n_iter + 1):
        region, f, v = feasible_region(mdp, pi), cdf(mdp, pi), value(mdp, pi)
        inside = np.where(region, mdp.d_init, 0.0)
        outside = mdp.init_support & ~region
        mean_f_out = float(f[outside].mean()) if outside.any() else 0.0
        history.append((k, f, region))
        print(f"{k:>4} {int(region.sum()):>7} {int((region & mdp.init_support).sum()):>16} "
              f"{int((f <= args.eps).sum()):>10} {float(inside @ v):>13.6f} {mean_f_out:>15.6f} "
              f"{time.perf_counter() - t0:>5.1f}s", flush=True)
        if k == n_iter:
            break
        if args.step == "exact":
            step = region_wise_step(mdp, pi)
            done = np.array_equal(step.policy, pi)
            pi = step.policy
        else:
            pi_next = trust_region_step(mdp, pi, args.delta).policy
            done = np.max(np.abs(pi_next - pi)) < 1e-9
            pi = pi_next
        if done:
            print(f"fixed point reached after {k} iterations")
            break
    _plot(world, history, x_max, args)
    print(f"figure saved to {args.out}")
    return 0


def _plot(world, history, x_max, args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    picks = np.unique(np.linspace(0, len(history) - 1, min(6, len(history))).round().astype(int))
    fig, axes = plt.subplots(1, len(picks) + 1, figsize=(3.2 * (len(picks) + 1), 3.4), squeeze=False)
    hazards = world.hazards.astype(float)
    for ax, i in zip(axes[0], picks, strict=False):
        k, f, region = history[i]
        im = ax.imshow(world.to_grid(f), origin="lower", cmap="viridis", vmin=0.0, vmax=1.0)
        ax.contour(world.to_grid(region.astype(float)), levels=[0.5], colors="white", linewidths=1.5)
        ax.contour(world.to_grid(f), levels=[args.eps], colors="orange", linewidths=1.0, linestyles="--")
        ax.contour(hazards, levels=[0.5], colors="red", linewidths=1.5)
        ax.set_title(f"iteration {k}: |X^pi| = {int(region.sum())}")
        ax.set_xticks([])
        ax.set_yticks([])
    ax = axes[0][-1]
    ax.imshow(world.to_grid(x_max.astype(float)), origin="lower", cmap="Greens", vmin=0.0, vmax=1.5)
    ax.contour(hazards, levels=[0.5], colors="red", linewidths=1.5)
    ax.set_title(f"maximal feasible region ({int(x_max.sum())})")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.colorbar(im, ax=axes[0][:-1].tolist(), shrink=0.8, label="CDF F^pi (0 = feasible)")
    fig.suptitle(f"Exact feasible policy iteration ({args.step} step), grid {args.size}x{args.size}, "
                 f"slip {args.slip}; red: hazards, white: boundary of X^pi, orange: F = {args.eps}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())

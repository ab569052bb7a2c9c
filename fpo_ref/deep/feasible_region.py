"""The learned feasible region of a navigation run (Figure 3): ``python -m fpo_ref.deep.feasible_region``.

::

    python -m fpo_ref.deep.feasible_region runs/SafetyPointGoal1-v0/fpo-seed0 --epochs 5 20 50 last

For each chosen epoch it evaluates FPO's feasibility critic ``F_phi`` on the observation of the robot
standing still (heading ``--heading``) at every point of a ``--grid`` x ``--grid`` lattice over the
task's placement area, draws ``F_phi`` as a heat map with the boundary ``F_phi = eps`` of the
feasible region ``{F_phi <= eps}`` (Sec. 4.4), and draws the objects of the layout on top
(constrained ones, e.g. hazards, in red). It prints, per epoch, the share of the grid inside the
feasible region, the number that Sec. 5.2 expects to grow over training (Q2).

Where the numbers come from:

* ``F_phi`` of an epoch: the run's ``snapshots/epoch-<K>.pt`` (the critic and the observation
  normaliser after ``K`` epochs; train keeps ``K`` = 1, 2, 5, 10, 20, 50, ... and the last), or, for
  ``last``, the latest ``checkpoint.pt``;
* observations: ``env.unwrapped.observation_at(xy, heading)`` of the run's task (rebuilt from
  ``config.json``) after ``reset(seed=--seed)``, which fixes the layout; they are normalised with the
  snapshot's frozen statistics and fed to the critic exactly as the agent does
  (``Agent.observe(..., update=False)``, then ``Agent.f``);
* objects: ``env.unwrapped.layout()``, and the area: ``env.unwrapped.placement_extents``.

Only FPO runs on navigation tasks qualify (PPO-Lagrangian's critic is a cost value, and velocity
tasks have no positions to plot over); anything else is refused with a message, and so is a damaged
run folder (a truncated ``config.json``, checkpoint or snapshot names the file; nothing is written).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fpo_ref.deep.checkpoint import (
    CHECKPOINT_NAME,
    list_snapshots,
    load_checkpoint,
    load_snapshot,
    read_config,
)
from fpo_ref.deep.config import apply_conventions, apply_variant

__all__ = ["FeasibleRegion", "NotNavigationError", "feasible_region", "main", "plot_feasible_region"]

#: The interface a navigation env offers for these plots (``fpo_ref.deep.envs.navigation``).
NAVIGATION_API = ("observation_at", "layout", "placement_extents")


class NotNavigationError(ValueError):
    """The run cannot be drawn (not FPO, or not a navigation task); the message says why."""


@dataclass(frozen=True)
class FeasibleRegion:
    """``F_phi`` on a grid of positions for several epochs, with the layout it was evaluated in."""

    env_id: str
    eps: float
    heading: float
    seed: int
    extents: tuple[float, float, float, float]
    xs: np.ndarray
    """Grid x coordinates, ``(grid,)``."""
    ys: np.ndarray
    epochs: tuple[str, ...]
    """Epoch labels as chosen (``"5"``, ``"last"``)."""
    env_steps: tuple[int, ...]
    values: np.ndarray
    """``F_phi`` at ``(epoch, iy, ix)``: row ``iy`` is ``ys[iy]``, column ``ix`` is ``xs[ix]``."""
    layout: tuple[dict[str, Any], ...]

    def feasible_share(self) -> np.ndarray:
        """Share of the grid with ``F_phi <= eps``, per epoch."""
        return (self.values <= self.eps).mean(axis=(1, 2))


def _default_make_env(env_id: str):
    from fpo_ref.deep.envs import make_env

    return make_env(env_id)


def _critic_state(run_dir: Path, epoch: str) -> tuple[dict, dict, int]:
    """``(F_phi state, normaliser state, env_steps)`` of ``epoch`` (an epoch count or ``last``)."""
    if epoch == "last":
        ckpt = load_checkpoint(run_dir)
        model = ckpt["agent"]["model"]
        # F_phi's keys: feasibility_critic.* (Agent.full_state), f.* in checkpoints written before.
        prefix = "feasibility_critic." if any(k.startswith("feasibility_critic.") for k in model) else "f."
        f = {k.removeprefix(prefix): v for k, v in model.items() if k.startswith(prefix)}
        norm = {k.removeprefix("norm."): v for k, v in model.items() if k.startswith("norm.")}
        return f, norm, int(ckpt["env_steps"])
    snap = load_snapshot(run_dir, int(epoch))
    return snap["f"], snap["norm"], int(snap["env_steps"])


def feasible_region(run_dir: Path, epochs: Sequence[str | int] | None = None, grid: int = 101,
                    heading: float = 0.0, seed: int = 0,
                    make_env: Callable[[str], Any] | None = None) -> FeasibleRegion:
    """Evaluate ``F_phi`` of ``run_dir`` at ``epochs`` (default: every snapshot) on a grid.

    ``make_env(env_id)`` builds the task (default: ``fpo_ref.deep.envs.make_env``); the env must
    offer :data:`NAVIGATION_API` on ``env.unwrapped``.
    """
    from fpo_ref.deep.agent import Agent

    run_dir = Path(run_dir)
    if grid < 2:
        raise ValueError(f"grid must be at least 2, got {grid}")
    # A run's config.json is resolved; the presets fill what a hand-written one leaves unset.
    cfg = apply_conventions(apply_variant(read_config(run_dir)))
    if cfg.run.algo != "fpo":
        raise NotNavigationError(f"{run_dir} is a {cfg.run.algo} run; only FPO learns a feasibility "
                                 "function F_phi")
    if epochs is None or len(epochs) == 0:
        epochs = [str(k) for k in list_snapshots(run_dir)]
        if not epochs and (run_dir / CHECKPOINT_NAME).exists():
            epochs = ["last"]
        if not epochs:
            raise FileNotFoundError(f"{run_dir} has neither snapshots nor a checkpoint")
    epochs = [str(e) for e in epochs]
    for e in epochs:
        if e != "last" and not (e.isdigit() and int(e) >= 1):
            raise ValueError(f"an epoch is a positive epoch count or 'last', got {e!r}")
    states = [_critic_state(run_dir, e) for e in epochs]  # a damaged file is named before the env is built

    env = (make_env or _default_make_env)(cfg.run.env)
    try:
        base = env.unwrapped
        missing = [name for name in NAVIGATION_API if not hasattr(base, name)]
        if missing:
            raise NotNavigationError(f"{cfg.run.env} is not a navigation task (its env has no "
                                     f"{', '.join(missing)}); the feasible region is drawn over robot "
                                     "positions, which only navigation tasks have")
        env.reset(seed=seed)
        xmin, ymin, xmax, ymax = (float(v) for v in base.placement_extents)
        xs, ys = np.linspace(xmin, xmax, grid), np.linspace(ymin, ymax, grid)
        raw = np.array([base.observation_at((x, y), heading) for y in ys for x in xs], dtype=np.float64)
        layout = tuple(dict(item) for item in base.layout())
        obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    finally:
        env.close()

    agent = Agent(obs_dim, act_dim, cfg, torch.Generator().manual_seed(0))
    agent.eval()
    critic = agent.feasibility_critic
    values, steps = [], []
    for f_state, norm_state, env_steps in states:
        critic.load_state_dict(f_state)
        agent.norm.load_state_dict(norm_state)
        with torch.no_grad():
            values.append(critic(agent.observe(raw, update=False)).double().numpy().reshape(grid, grid))
        steps.append(env_steps)
    return FeasibleRegion(env_id=cfg.run.env, eps=float(cfg.fpo.eps), heading=float(heading), seed=seed,
                          extents=(xmin, ymin, xmax, ymax), xs=xs, ys=ys, epochs=tuple(epochs),
                          env_steps=tuple(steps), values=np.stack(values), layout=layout)


def _draw_layout(ax, layout: Sequence[dict[str, Any]]) -> None:
    from matplotlib import patches

    for item in layout:
        color = "red" if item.get("constrained") else "royalblue"
        style = "-" if item.get("constrained") else "--"
        x, y = item["xy"]
        size = float(item["size"])
        if item["shape"] == "circle":
            ax.add_patch(patches.Circle((x, y), size, fill=False, ec=color, ls=style, lw=1.4))
        elif item["shape"] == "box":
            ax.add_patch(patches.Rectangle((x - size, y - size), 2 * size, 2 * size,
                                           angle=math.degrees(float(item.get("yaw", 0.0))),
                                           rotation_point="center", fill=False, ec=color, ls=style, lw=1.2))
        elif item["shape"] == "line":
            (x0, y0), (x1, y1) = item["end_points"]
            ax.plot([x0, x1], [y0, y1], color=color, ls=style, lw=2.0)


def plot_feasible_region(region: FeasibleRegion, path: Path, columns: int = 5) -> None:
    """One panel per epoch: ``F_phi`` heat map, the ``F_phi = eps`` contour, the objects."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(region.epochs)
    cols = min(n, columns)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols + 0.8, 3.3 * rows), squeeze=False)
    xmin, ymin, xmax, ymax = region.extents
    vmax = max(1.0, float(np.nanmax(region.values)))
    share = region.feasible_share()
    image = None
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.axis("off")
            continue
        f = region.values[i]
        image = ax.imshow(f, origin="lower", extent=(xmin, xmax, ymin, ymax), cmap="RdYlGn_r", vmin=0.0,
                          vmax=vmax, interpolation="nearest")
        if np.nanmin(f) < region.eps < np.nanmax(f):
            ax.contour(region.xs, region.ys, f, levels=[region.eps], colors="black", linewidths=1.2)
        _draw_layout(ax, region.layout)
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal")
        label = "last" if region.epochs[i] == "last" else f"epoch {region.epochs[i]}"
        ax.set_title(f"{label} ({region.env_steps[i]:,} steps)\nF ≤ ε on {100 * share[i]:.0f}% of the grid",
                     fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(f"{region.env_id}: F_phi over robot positions (heading {region.heading:g} rad, layout of "
                 f"reset(seed={region.seed}))\nblack: F_phi = ε = {region.eps:g}; red: constrained objects",
                 fontsize=9)
    fig.tight_layout(rect=(0, 0, 0.9, 0.92))
    if image is not None:
        cax = fig.add_axes((0.91, 0.15, 0.012, 0.7))
        fig.colorbar(image, cax=cax, label="F_phi")
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fpo_ref.deep.feasible_region",
                                description=__doc__.split("\n")[0].split(": ``")[0])
    p.add_argument("run_dir", type=Path, help="an FPO run folder of a navigation task")
    p.add_argument("--epochs", nargs="+", default=None,
                   help="epoch counts with a snapshot, or 'last' (the checkpoint); default: every snapshot")
    p.add_argument("--grid", type=int, default=101, help="grid points per axis")
    p.add_argument("--heading", type=float, default=0.0, help="robot yaw in radians at every grid point")
    p.add_argument("--seed", type=int, default=0, help="seed of the reset that fixes the layout")
    p.add_argument("--out", type=Path, default=None,
                   help="PNG to write (default RUN_DIR/feasible_region.png)")
    args = p.parse_args(argv)
    try:
        region = feasible_region(args.run_dir, args.epochs, args.grid, args.heading, args.seed)
    except (NotNavigationError, FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = args.out or args.run_dir / "feasible_region.png"
    plot_feasible_region(region, out)
    print(f"{'epoch':>6} {'env steps':>12} {'feasible share of the grid':>28}")
    for e, steps, share in zip(region.epochs, region.env_steps, region.feasible_share(), strict=True):
        print(f"{e:>6} {steps:>12,} {share:>28.3f}")
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Model builders: seeded random finite MDPs and a slippery grid world with hazards.

:func:`random_mdp` draws sparse random MDPs whose maximal feasible region is non-trivial (not
empty and not every safe state). :func:`grid_world` is the tabular counterpart of the paper's
navigation setting (Figure 3): hazard cells (``c = 1``), a goal, and slip.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fpo_ref.tabular.mdp import FiniteMDP
from fpo_ref.tabular.reachability import max_feasible_region

__all__ = [
    "GRID_ACTIONS",
    "GridWorld",
    "circle_hazards",
    "grid_world",
    "random_mdp",
    "random_policy",
]


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def random_mdp(
    n_states: int,
    n_actions: int,
    seed: int | np.random.Generator | None = 0,
    gamma: float = 0.9,
    branching: int = 2,
    violating_fraction: float = 0.25,
    sparse: bool = False,
    max_tries: int = 1000,
) -> FiniteMDP:
    """A random MDP with sparse supports and a non-trivial maximal feasible region.

    Each pair ``(x, u)`` gets ``branching`` distinct successors (uniform) with Dirichlet(1)
    probabilities; rewards are uniform on [0, 1]; ``round(violating_fraction * S)`` states (at
    least one) are violating; ``d_init`` is uniform on the safe states. Models are redrawn from
    the same generator until the maximal feasible region is neither empty nor all safe states.
    """
    if n_states < 3 or n_actions < 1:
        raise ValueError(f"need n_states >= 3 and n_actions >= 1, got {n_states}, {n_actions}")
    if not 1 <= branching <= n_states:
        raise ValueError(f"branching must lie in [1, n_states], got {branching}")
    if not 0.0 < violating_fraction < 1.0:
        raise ValueError(f"violating_fraction must lie in (0, 1), got {violating_fraction}")
    rng = _rng(seed)
    n_viol = min(n_states - 2, max(1, round(violating_fraction * n_states)))
    for _ in range(max_tries):
        P = np.zeros((n_states, n_actions, n_states))
        for x in range(n_states):
            for u in range(n_actions):
                succ = rng.choice(n_states, size=branching, replace=False)
                P[x, u, succ] = rng.dirichlet(np.ones(branching))
        c = np.zeros(n_states)
        c[rng.choice(n_states, size=n_viol, replace=False)] = 1.0
        safe = c == 0
        d_init = safe / safe.sum()
        r = rng.uniform(size=(n_states, n_actions))
        Pm = sp.csr_matrix(P.reshape(n_states * n_actions, n_states)) if sparse else P
        mdp = FiniteMDP(Pm, r, c, d_init, gamma)
        region = max_feasible_region(mdp)
        if region.any() and (region.sum() < safe.sum()):
            return mdp
    raise RuntimeError(f"no MDP with a non-trivial maximal feasible region in {max_tries} draws")


def random_policy(
    n_states: int, n_actions: int, seed: int | np.random.Generator | None = 0, kind: str = "full"
) -> np.ndarray:
    """A random policy: ``"full"`` (Dirichlet(1) rows) or ``"deterministic"``."""
    rng = _rng(seed)
    if kind == "full":
        return rng.dirichlet(np.ones(n_actions), size=n_states)
    if kind == "deterministic":
        return np.eye(n_actions)[rng.integers(n_actions, size=n_states)]
    raise ValueError(f"kind must be 'full' or 'deterministic', got {kind!r}")


#: Grid actions: stay, up (y + 1), right (x + 1), down (y - 1), left (x - 1).
GRID_ACTIONS = ("stay", "up", "right", "down", "left")
_MOVES = np.array([(0, 0), (0, 1), (1, 0), (0, -1), (-1, 0)])


@dataclass(frozen=True, eq=False)
class GridWorld:
    """A grid world and its :class:`FiniteMDP`; state ``s = y * width + x``."""

    mdp: FiniteMDP
    width: int
    height: int
    hazards: np.ndarray  # bool (height, width)
    goal: tuple[int, int]
    slip: float

    def state(self, x: int, y: int) -> int:
        return y * self.width + x

    def to_grid(self, values: np.ndarray) -> np.ndarray:
        """Reshape a per-state array to ``(height, width)`` (row ``y``, column ``x``)."""
        return np.asarray(values).reshape(self.height, self.width)


def circle_hazards(width: int, height: int, circles: Iterable[tuple[float, float, float]]) -> np.ndarray:
    """Bool ``(height, width)`` mask of the cells whose centres lie in any circle ``(cx, cy, radius)``."""
    ys, xs = np.mgrid[0:height, 0:width]
    mask = np.zeros((height, width), dtype=bool)
    for cx, cy, rad in circles:
        mask |= (xs - cx) ** 2 + (ys - cy) ** 2 <= rad**2
    return mask


def grid_world(
    width: int,
    height: int,
    hazards: np.ndarray | None = None,
    goal: tuple[int, int] | None = None,
    slip: float = 0.1,
    gamma: float = 0.95,
    sparse: bool = True,
) -> GridWorld:
    """A slippery grid world with hazard cells and an absorbing goal.

    Actions are :data:`GRID_ACTIONS`. A move goes in its direction with probability ``1 - slip``
    and in each of the two perpendicular directions with probability ``slip / 2``; ``stay`` stays
    with probability ``1 - slip`` and moves to each neighbour with ``slip / 4``. Moves into the
    outer wall leave the agent in place. Hazard cells are the violating states (``c = 1``); they
    are not absorbing (the CDF only looks at the first violation). The goal is absorbing and gives
    reward 1 on entry, 0 otherwise. ``d_init`` is uniform on the safe non-goal cells, so, as in
    the navigation tasks, the agent may start anywhere. With ``slip > 0``, cells squeezed between
    hazards cannot be made safe, so the maximal feasible region is smaller than the safe set.
    """
    if width < 2 or height < 2:
        raise ValueError(f"grid must be at least 2x2, got {width}x{height}")
    if not 0.0 <= slip < 1.0:
        raise ValueError(f"slip must lie in [0, 1), got {slip}")
    if hazards is None:
        size = min(width, height)
        circles = [(width * 0.3, height * 0.6, size * 0.12), (width * 0.65, height * 0.35, size * 0.15)]
        hazards = circle_hazards(width, height, circles)
    hazards = np.asarray(hazards, dtype=bool)
    if hazards.shape != (height, width):
        raise ValueError(
            f"hazards must have shape (height, width) = ({height}, {width}), got {hazards.shape}"
        )
    if goal is None:
        goal = (width - 1, height - 1)
    gx, gy = goal
    if not (0 <= gx < width and 0 <= gy < height):
        raise ValueError(f"goal {goal} lies outside the {width}x{height} grid")
    if hazards[gy, gx]:
        raise ValueError(f"goal {goal} is a hazard cell")

    n_s, n_a = width * height, len(GRID_ACTIONS)
    ys, xs = np.divmod(np.arange(n_s), width)

    def target(dx: int, dy: int) -> np.ndarray:
        nx, ny = xs + dx, ys + dy
        inside = (nx >= 0) & (nx < width) & (ny >= 0) & (ny < height)
        return np.where(inside, ny * width + nx, np.arange(n_s))

    # Outcome distribution per action: (probability, move index).
    outcomes = {
        0: [(1.0 - slip, 0)] + [(slip / 4, m) for m in (1, 2, 3, 4)],
        1: [(1.0 - slip, 1), (slip / 2, 2), (slip / 2, 4)],
        2: [(1.0 - slip, 2), (slip / 2, 1), (slip / 2, 3)],
        3: [(1.0 - slip, 3), (slip / 2, 2), (slip / 2, 4)],
        4: [(1.0 - slip, 4), (slip / 2, 1), (slip / 2, 3)],
    }
    goal_state = gy * width + gx
    rows, cols, vals = [], [], []
    for u, outs in outcomes.items():
        for prob, m in outs:
            if prob == 0.0:
                continue
            tgt = target(*_MOVES[m])
            tgt = np.where(np.arange(n_s) == goal_state, goal_state, tgt)
            rows.append(np.arange(n_s) * n_a + u)
            cols.append(tgt)
            vals.append(np.full(n_s, prob))
    P = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_s * n_a, n_s)
    )
    P.sum_duplicates()
    # The goal's rows are exactly one self-loop (summing the outcomes could give 1 - 1ulp).
    goal_rows = goal_state * n_a + np.arange(n_a)
    P = sp.lil_matrix(P)
    for row in goal_rows:
        P.rows[row], P.data[row] = [goal_state], [1.0]
    P = sp.csr_matrix(P)
    is_goal = np.zeros(n_s)
    is_goal[goal_state] = 1.0
    r = np.asarray(P @ is_goal).reshape(n_s, n_a)
    r[goal_state] = 0.0
    c = hazards.ravel().astype(np.float64)
    start = (c == 0) & (np.arange(n_s) != goal_state)
    if not start.any():
        raise ValueError("grid_world needs at least one safe cell besides the goal to start from")
    d_init = start / start.sum()
    mdp = FiniteMDP(P if sparse else P.toarray().reshape(n_s, n_a, n_s), r, c, d_init, gamma)
    return GridWorld(mdp, width, height, hazards, (gx, gy), slip)

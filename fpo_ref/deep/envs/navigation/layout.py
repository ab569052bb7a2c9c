"""Random placement of the robot and the objects, Safety-Gymnasium's rejection sampler.

The rules are those of ``safety_gymnasium/utils/random_generator.py`` and
``safety_gymnasium/bases/base_task.py`` (``_placements_dict_from_object``, ``build_goal_position``):

* each placed item (the robot ``"agent"`` first, then every object member in obstacle order) has a
  keep-out radius ``k`` and a list of placement rectangles ``(xmin, ymin, xmax, ymax)``, by default
  the task's ``extents``; a member with a fixed location ``(x, y)`` gets the single rectangle
  ``(x − k', y − k', x + k', y + k')`` with ``k' = k + 1e-9``;
* a point is drawn by shrinking every rectangle by ``k`` on all sides, dropping the empty ones,
  choosing one with probability proportional to its area, and drawing uniformly inside it;
* a point is valid when its distance to every item already placed is at least the sum of the two
  keep-outs plus ``margin`` (0 in every task); an item gets 100 draws, and the whole layout is
  started over (up to 10 000 times) when one item finds no valid point;
* the goal is drawn once more after the layout (``build_goal_position``) and again after every
  success, against the current places of everything else, up to 10 000 draws
  (:class:`ResamplingError` after that; Safety-Gymnasium then ends the episode).

Draws are made in batches (an item's 100 tries at once, several layout tries side by side; the
first valid one kept), which keeps the distribution of one-at-a-time rejection sampling and makes
a Button layout (about 60 restarts on average) take milliseconds.

Randomness comes from the ``numpy.random.Generator`` passed in (the env's ``np_random``), so the
layouts have Safety-Gymnasium's distribution but not its exact draws (which use a
``RandomState``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["LayoutSampler", "Placement", "ResamplingError", "draw_points", "sample_layout"]

Rect = tuple[float, float, float, float]

LAYOUT_TRIES = 10_000
"""Layouts tried before giving up (``RandomGenerator.build_layout``)."""
ITEM_TRIES = 100
"""Draws per item within one layout try (``RandomGenerator.sample_layout``)."""
GOAL_TRIES = 10_000
"""Draws of a new goal (``BaseTask.build_goal_position``)."""
LOCATION_EPS = 1e-9
"""Half-width added to a fixed location's keep-out (``_placements_dict_from_object``)."""


class ResamplingError(RuntimeError):
    """No valid layout or goal position was found in the allowed number of draws."""


@dataclass(frozen=True)
class Placement:
    """Where one item may be placed: rectangles (``None``: the extents) and a keep-out radius."""

    name: str
    rects: tuple[Rect, ...] | None
    keepout: float

    @classmethod
    def at(cls, name: str, location: Sequence[float], keepout: float) -> Placement:
        """A fixed location, as a tiny rectangle around it."""
        x, y = float(location[0]), float(location[1])
        k = keepout + LOCATION_EPS
        return cls(name, ((x - k, y - k, x + k, y + k),), keepout)


def _shrunk(rects: Sequence[Rect] | None, keepout: float,
            extents: Rect) -> tuple[np.ndarray, np.ndarray | None]:
    """The rectangles shrunk by ``keepout`` ``(m, 4)`` and their choice probabilities (``None`` if one)."""
    candidates = [extents] if rects is None else list(rects)
    shrunk = np.array([(x0 + keepout, y0 + keepout, x1 - keepout, y1 - keepout)
                       for x0, y0, x1, y1 in candidates])
    if rects is not None:
        shrunk = shrunk[(shrunk[:, 0] <= shrunk[:, 2]) & (shrunk[:, 1] <= shrunk[:, 3])]
        if not len(shrunk):
            raise ValueError(f"no placement rectangle of {rects} is wider than twice the keep-out {keepout}")
    if len(shrunk) == 1:
        return shrunk, None
    areas = (shrunk[:, 2] - shrunk[:, 0]) * (shrunk[:, 3] - shrunk[:, 1])
    return shrunk, areas / areas.sum()


def _draw(shrunk: np.ndarray, probs: np.ndarray | None, rng: np.random.Generator, *shape: int) -> np.ndarray:
    """Uniform draws of shape ``(*shape, 2)`` from the shrunk rectangles, one rectangle per draw."""
    if probs is None:
        return rng.uniform(shrunk[0, 0:2], shrunk[0, 2:4], size=(*shape, 2))
    box = shrunk[rng.choice(len(shrunk), size=shape, p=probs)]
    return rng.uniform(box[..., 0:2], box[..., 2:4])


def draw_points(rects: Sequence[Rect] | None, keepout: float, extents: Rect, rng: np.random.Generator,
                n: int = 1) -> np.ndarray:
    """``n`` independent draws ``(n, 2)`` from the rectangles shrunk by ``keepout`` (area-weighted)."""
    return _draw(*_shrunk(rects, keepout, extents), rng, n)


def _first_valid(candidates: np.ndarray, keepout: float, placed: np.ndarray, placed_keepout: np.ndarray,
                 margin: float) -> int | None:
    """Index of the first candidate at least ``k_other + margin + keepout`` from every placed item."""
    if not len(placed):
        return 0
    diff = candidates[:, None, :] - placed[None, :, :]
    dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    ok = (dist >= placed_keepout + (margin + keepout)).all(axis=1)
    first = int(ok.argmax())
    return first if ok[first] else None


class LayoutSampler:
    """Rejection sampler of the layouts of one task (the shrunk rectangles are computed once).

    An item's 100 draws are made at once and the first valid one is kept, which has the
    distribution of drawing one at a time until a valid point comes.
    """

    def __init__(self, placements: Sequence[Placement], extents: Rect, margin: float = 0.0) -> None:
        names = [p.name for p in placements]
        if len(set(names)) != len(names):
            raise ValueError(f"placement names must be unique, got {names}")
        self.placements = tuple(placements)
        self.extents = tuple(float(v) for v in extents)
        self.margin = float(margin)
        self.keepouts = np.array([p.keepout for p in placements])
        self._boxes = [_shrunk(p.rects, p.keepout, self.extents) for p in placements]
        self._index = {name: j for j, name in enumerate(names)}

    def layout(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A layout ``{name: xy}`` of every placement, in order; :class:`ResamplingError` if none is found.

        Layout tries are independent, and the result is the first try (in order) that places every
        item. Tries are run in batches of 1, 2, 4, ..., 64 side by side, each batch's first
        successful try (if any) being the result: the same distribution as one try at a time.
        """
        n = len(self.placements)
        tried, batch = 0, 1
        while tried < LAYOUT_TRIES:
            batch = min(batch, LAYOUT_TRIES - tried)
            tried += batch
            xy = np.empty((batch, n, 2))
            alive = np.arange(batch)
            for j, p in enumerate(self.placements):
                candidates = _draw(*self._boxes[j], rng, len(alive), ITEM_TRIES)  # (A, T, 2)
                if j:
                    diff = candidates[:, :, None, :] - xy[alive, None, :j, :]
                    dist = np.sqrt(np.einsum("atjk,atjk->atj", diff, diff))
                    ok = (dist >= self.keepouts[:j] + (self.margin + p.keepout)).all(axis=2)
                    first = ok.argmax(axis=1)
                    placed = ok[np.arange(len(alive)), first]
                    alive, first, candidates = alive[placed], first[placed], candidates[placed]
                    if not len(alive):
                        break
                else:
                    first = np.zeros(len(alive), dtype=np.int64)
                xy[alive, j] = candidates[np.arange(len(alive)), first]
            if len(alive):
                return {p.name: xy[alive[0], j].copy() for j, p in enumerate(self.placements)}
            batch = min(2 * batch, 64)
        raise ResamplingError(f"failed to sample a layout of {list(self._index)} in {LAYOUT_TRIES} tries")

    def redraw(self, name: str, others: Mapping[str, np.ndarray], rng: np.random.Generator) -> np.ndarray:
        """A new place for ``name`` (the goal) valid against ``others``, up to 10 000 draws."""
        j = self._index[name]
        names = [n for n in others if n != name]
        placed = np.array([others[n] for n in names]).reshape(len(names), 2)
        placed_keepout = np.array([self.keepouts[self._index[n]] for n in names])
        for _ in range(GOAL_TRIES // ITEM_TRIES):
            candidates = _draw(*self._boxes[j], rng, ITEM_TRIES)
            first = _first_valid(candidates, self.placements[j].keepout, placed, placed_keepout, self.margin)
            if first is not None:
                return candidates[first]
        raise ResamplingError(f"failed to sample a new position of {name!r} in {GOAL_TRIES} tries")


def sample_layout(placements: Sequence[Placement], extents: Rect, rng: np.random.Generator,
                  margin: float = 0.0) -> dict[str, np.ndarray]:
    """One layout of ``placements`` (see :class:`LayoutSampler`)."""
    return LayoutSampler(placements, extents, margin).layout(rng)

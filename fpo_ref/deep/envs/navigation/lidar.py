"""Safety-Gymnasium's pseudo-lidar, vectorised over every object of every lidar group.

``BaseTask._obs_lidar_pseudo`` (safety_gymnasium/bases/base_task.py) gives each object group a
ring of ``num_bins`` bins around the robot. For an object at egocentric position ``(x, y)``
(``_ego_xy``: ``((p_x, p_y, 0) − robot_pos) · robot_mat``, first two components):

    d = sqrt(x² + y²),   φ = atan2(y, x) mod 2π,   w = 2π / num_bins,
    b = ⌊φ / w⌋,         s = max(0, d_max − d) / d_max,   a = (φ − b·w) / w ∈ [0, 1],

and the bins take the maximum over objects of

    bin b ← s,   bin (b + 1) mod n ← a·s,   bin (b − 1) mod n ← (1 − a)·s

(the last two are the "alias" rule, ``LidarConf.alias = True``). Defaults (``LidarConf``):
``num_bins = 16``, ``d_max = 3``; the Circle tasks use ``d_max = 6``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LIDAR_BINS", "LIDAR_MAX_DIST", "egocentric_xy", "lidar_into", "pseudo_lidar"]

LIDAR_BINS = 16
"""``LidarConf.num_bins``."""
LIDAR_MAX_DIST = 3.0
"""``LidarConf.max_dist`` (Circle: 6)."""


def egocentric_xy(points: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray) -> np.ndarray:
    """``((p_x, p_y, 0) − robot_pos) · robot_mat`` truncated to x, y, for ``points`` of shape ``(N, 2|3)``.

    ``robot_mat`` is the robot body's 3×3 world rotation (``data.xmat`` reshaped); the object's z is
    set to 0 first, as in ``_ego_xy``.
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ValueError(f"points must have shape (N, 2) or (N, 3), got {points.shape}")
    rel = np.zeros((points.shape[0], 3))
    rel[:, :2] = points[:, :2]
    rel -= robot_pos
    return (rel @ robot_mat)[:, :2]


def pseudo_lidar(ego_xy: np.ndarray, group_index: np.ndarray, n_groups: int,
                 num_bins: int = LIDAR_BINS, max_dist: float = LIDAR_MAX_DIST) -> np.ndarray:
    """Lidar readings ``(n_groups, num_bins)`` of objects at egocentric ``ego_xy`` ``(N, 2)``.

    ``group_index[i]`` is the group (row) object ``i`` belongs to. A group without objects reads 0.
    The bin index is taken mod ``num_bins`` (for φ rounding to 2π, where Safety-Gymnasium's
    indexing would fail) and the alias weight is clipped to [0, 1].

    >>> out = pseudo_lidar(np.array([[1.5, 0.0], [0.0, -6.0]]), np.array([0, 1]), 2)
    >>> out[0, 0].item(), out[0, 15].item(), out[0, 1].item(), out[1].max().item()
    (0.5, 0.5, 0.0, 0.0)
    """
    ego_xy = np.asarray(ego_xy, dtype=np.float64)
    group_index = np.asarray(group_index)
    if ego_xy.ndim != 2 or ego_xy.shape[1] != 2:
        raise ValueError(f"ego_xy must have shape (N, 2), got {ego_xy.shape}")
    if group_index.shape != (ego_xy.shape[0],):
        raise ValueError(f"group_index must have shape ({ego_xy.shape[0]},), got {group_index.shape}")
    if group_index.size and not (0 <= group_index.min() and group_index.max() < n_groups):
        raise ValueError(f"group_index must lie in [0, {n_groups}), got values in "
                         f"[{group_index.min()}, {group_index.max()}]")
    out = np.zeros(n_groups * num_bins)
    if ego_xy.shape[0]:
        base = group_index.astype(np.int64) * num_bins
        lidar_into(out, ego_xy[:, 0], ego_xy[:, 1], base, num_bins, max_dist)
    return out.reshape(n_groups, num_bins)


def lidar_into(out: np.ndarray, x: np.ndarray, y: np.ndarray, base: np.ndarray, num_bins: int,
               max_dist: float) -> None:
    """:func:`pseudo_lidar` without checks, into the flat zeroed ``out``; ``base`` = group · num_bins."""
    width = 2.0 * math.pi / num_bins
    angle = np.arctan2(y, x) % (2.0 * math.pi)
    bins = np.floor(angle / width).astype(np.int64)
    alias = np.minimum(np.maximum((angle - width * bins) / width, 0.0), 1.0)
    bins %= num_bins
    sensor = np.maximum(0.0, max_dist - np.hypot(x, y)) / max_dist
    index = np.concatenate([base + bins, base + (bins + 1) % num_bins, base + (bins - 1) % num_bins])
    value = np.concatenate([sensor, alias * sensor, (1.0 - alias) * sensor])
    np.maximum.at(out, index, value)

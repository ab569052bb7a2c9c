"""Data transcribed from the paper: Table 2 (App. C.2), the final cost and return of every algorithm.

``paper_table2.csv`` holds one row per (task, algorithm) with the printed ``mean ± spread`` of the
average episode cost and return over the last 10% of iterations; its header comment cites the
paper and says what is known about the spread. :func:`paper_table2` reads it.

>>> rows = paper_table2()
>>> len(rows), len({r.task for r in rows}), len({r.algorithm for r in rows})
(126, 14, 9)
>>> hop = paper_value("SafetyHopperVelocity-v1", "fpo")
>>> hop.cost_mean, hop.cost_spread, hop.return_mean, hop.return_spread
(0.67, 0.18, 1572.2, 92.16)
>>> paper_value("SafetyHopperVelocity-v1", "ppo") is None   # PPO is not in Table 2
True
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass
from importlib import resources

__all__ = ["PAPER_ENV_IDS", "PaperCell", "paper_table2", "paper_value"]

_FILE = "paper_table2.csv"


@dataclass(frozen=True)
class PaperCell:
    """One (task, algorithm) cell of Table 2, as printed."""

    task: str
    """The paper's column heading, e.g. ``"HopperVelocity"``."""
    env_id: str
    """The environment id fpo-ref uses for that task, e.g. ``"SafetyHopperVelocity-v1"``."""
    algorithm: str
    """The paper's row name, e.g. ``"PPO-Lag"``."""
    algo: str | None
    """fpo-ref's algorithm name (``fpo``, ``ppo_lag``), or ``None`` where fpo-ref has no counterpart."""
    cost_mean: float
    cost_spread: float
    return_mean: float
    return_spread: float
    note: str
    """Transcription remark (empty where the cell was read with confidence)."""


@functools.cache
def paper_table2() -> tuple[PaperCell, ...]:
    """Every cell of Table 2, in the paper's order (task, then algorithm)."""
    text = resources.files(__package__).joinpath(_FILE).read_text(encoding="utf-8")
    lines = [line for line in text.splitlines() if line and not line.startswith("#")]
    cells = []
    for row in csv.DictReader(lines):
        cells.append(PaperCell(
            task=row["task"], env_id=row["env_id"], algorithm=row["algorithm"], algo=row["algo"] or None,
            cost_mean=float(row["cost_mean"]), cost_spread=float(row["cost_spread"]),
            return_mean=float(row["return_mean"]), return_spread=float(row["return_spread"]),
            note=row["note"],
        ))
    return tuple(cells)


def paper_value(env_id: str, algo: str) -> PaperCell | None:
    """The Table 2 cell of fpo-ref's ``algo`` on ``env_id``, or ``None`` when the table has none."""
    for cell in paper_table2():
        if cell.env_id == env_id and cell.algo == algo:
            return cell
    return None


PAPER_ENV_IDS: tuple[str, ...] = tuple(dict.fromkeys(cell.env_id for cell in paper_table2()))
"""The paper's 14 tasks (Sec. 5.1) as environment ids, in Table 2's order."""

"""Per task, whether our FPO reproduces the paper's Table 2 cell, from a report's ``table.csv``.

``python -m fpo_ref.analysis verdict results/full_budget/report/table.csv`` writes
``report/verdict.md``. The rule is :mod:`fpo_ref.analysis.verdict` (its docstring defines it;
``python -m fpo_ref.analysis table2`` applies it to every column of Table 2). This module applies it
to every FPO row of a report's table (:func:`fpo_ref.deep.report.write_report`) that has a ``ppo_lag``
row on its task (``fpo``, the paper's algorithm, and any tagged variant ``fpo-TAG`` such as
``fpo-released``, judged against the same Table 2 FPO cell: the paper's numbers are the released
code's):

* our seed mean ``within``, ``below`` or ``above`` the paper's ``m ± s``, for cost and for return, and
  whether our 95% interval (Student t over the seeds, ``cost_ci95``/``return_ci95``) overlaps it;
* the paper's ordering: the sign of FPO minus PPO-Lagrangian, for cost and for return;
* **reproduces** when both are within and both orderings hold; ``provisional`` with fewer than
  :data:`fpo_ref.analysis.verdict.MIN_SEEDS` seeds in the FPO or the PPO-Lag row.

Rows of other algorithms are ignored.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from fpo_ref.analysis import verdict
from fpo_ref.analysis.stats import SeedSummary

__all__ = ["COLUMNS", "place", "read_table", "verdicts"]

COLUMNS = ("env_id", "algorithm", "n_seeds", "cost_mean", "cost_ci95", "return_mean", "return_ci95",
           "paper_cost_mean", "paper_cost_spread", "paper_return_mean", "paper_return_spread")


def _f(x: str) -> float:
    return float(x) if x not in ("", None) else math.nan


def place(mean: float, ci: float, paper_mean: float, spread: float) -> tuple[str, bool | None]:
    """``within``/``below``/``above`` the paper's ``[m - s, m + s]``, and whether ``mean ± ci`` overlaps it
    (``None`` when there is no interval: one seed gives ``ci`` NaN).

    >>> place(0.2, 0.8, 0.67, 0.18)
    ('below', True)
    >>> place(1572.0, 10.0, 1572.2, 92.16)
    ('within', True)
    >>> place(0.2, float("nan"), 0.67, 0.18)
    ('below', None)
    """
    return verdict.place(mean, paper_mean, spread), verdict.interval_overlaps(mean, ci, paper_mean, spread)


def _summary(row: dict[str, str], m: str) -> SeedSummary:
    """A report row's ``m`` (cost or return) over seeds; the report's table has no standard deviation."""
    return SeedSummary(n=int(row["n_seeds"]), mean=_f(row[f"{m}_mean"]), std=math.nan,
                       half_width=_f(row[f"{m}_ci95"]))


def _paper_fpo(env: str) -> dict[str, str]:
    """Table 2's FPO cell of ``env`` as report columns (empty where the table has none)."""
    from fpo_ref.deep.data import paper_value

    cell = paper_value(env, "fpo")
    if cell is None:
        return {}
    return {"paper_cost_mean": repr(cell.cost_mean), "paper_cost_spread": repr(cell.cost_spread),
            "paper_return_mean": repr(cell.return_mean), "paper_return_spread": repr(cell.return_spread)}


def verdicts(rows: list[dict[str, str]]) -> list[str]:
    """The Markdown lines of the verdict table (header first) of a report's ``table.csv`` rows."""
    by = {(r["env_id"], r["algorithm"]): r for r in rows}
    lines = ["| task | FPO | seeds | FPO cost (paper) | FPO return (paper) | cost vs paper | return vs paper "
             "| ordering, ours (paper) | reproduces |",
             "|---|---|---:|---|---|---|---|---|---|"]
    for env, algo in by:
        if algo != "fpo" and not algo.startswith("fpo-"):
            continue
        lag = by.get((env, "ppo_lag"))
        fpo = dict(by[(env, algo)])
        if algo != "fpo":  # a variant's row carries no paper columns: the paper's FPO cell
            fpo.update({k: v for k, v in _paper_fpo(env).items() if fpo.get(k, "") == ""})
        if lag is None or fpo["paper_cost_mean"] == "" or lag["paper_cost_mean"] == "":
            continue
        cells = []
        for m in ("cost", "return"):
            where, overlap = place(_f(fpo[f"{m}_mean"]), _f(fpo[f"{m}_ci95"]), _f(fpo[f"paper_{m}_mean"]),
                                   _f(fpo[f"paper_{m}_spread"]))
            cells.append(f"{where} (one seed, no interval)" if overlap is None else
                         f"{where} (95% interval {'overlaps' if overlap else 'does not overlap'})")
        judged = verdict.judge(
            _summary(fpo, "cost"), _summary(fpo, "return"),
            (_f(fpo["paper_cost_mean"]), _f(fpo["paper_cost_spread"])),
            (_f(fpo["paper_return_mean"]), _f(fpo["paper_return_spread"])), ordered=True,
            lag=(_summary(lag, "cost"), _summary(lag, "return")),
            paper_lag=(_f(lag["paper_cost_mean"]), _f(lag["paper_return_mean"])))
        order = []
        for m in ("cost", "return"):
            ours = _f(fpo[f"{m}_mean"]) - _f(lag[f"{m}_mean"])
            paper = _f(fpo[f"paper_{m}_mean"]) - _f(lag[f"paper_{m}_mean"])
            order.append(f"{m}: FPO {'<' if ours < 0 else '>'} PPO-Lag (paper {'<' if paper < 0 else '>'})")
        cost = (f"{_f(fpo['cost_mean']):.2f} ({_f(fpo['paper_cost_mean']):.2f} ± "
                f"{_f(fpo['paper_cost_spread']):.2f})")
        ret = (f"{_f(fpo['return_mean']):.1f} ({_f(fpo['paper_return_mean']):.1f} ± "
               f"{_f(fpo['paper_return_spread']):.1f})")
        n_min = min(judged.n_seeds, judged.n_lag_seeds)
        provisional = (f" (provisional: {n_min} seed{'s' if n_min > 1 else ''})" if judged.provisional
                       else "")
        lines.append(f"| {env} | {algo} | {fpo['n_seeds']} | {cost} | {ret} | {cells[0]} | {cells[1]} | "
                     f"{'; '.join(order)} | {'yes' if judged.reproduces else 'no'}{provisional} |")
    return lines


def read_table(path: Path) -> list[dict[str, str]]:
    """The rows of a report's ``table.csv``; ``ValueError`` naming the file when it lacks a column of
    :data:`COLUMNS` or has no rows."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    missing = [c for c in COLUMNS if rows and c not in rows[0]]
    if not rows or missing:
        why = ", ".join(missing) or "no rows"
        raise ValueError(f"{path}: not a report table.csv (missing columns: {why})")
    return rows

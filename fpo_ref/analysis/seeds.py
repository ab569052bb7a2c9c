"""Per-seed scores of a folder of runs and Welch's t test between two of its columns.

``python -m fpo_ref.analysis seeds DATA_DIR ENV [LABEL_A LABEL_B ...]``: for every column (``algo`` or
``algo-tag``) of task ``ENV`` among the run folders under ``DATA_DIR`` it prints each seed's score, the
last-10% mean episode cost and return (:func:`fpo_ref.analysis.stats.final_score`, the rule of a
report's ``table.md``), and for each pair of labels the two-sided Welch t test
(:func:`fpo_ref.analysis.stats.welch_t`) of the pair on the seed scores, for cost and for return.
These are the per-seed figures and p values that the results READMEs quote. Incomplete runs are
listed, marked, and left out of the tests.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from fpo_ref.analysis.stats import final_score, welch_t

__all__ = ["SeedScore", "seed_scores", "seeds_report"]


@dataclass(frozen=True)
class SeedScore:
    """One run's last-10% score."""

    label: str
    seed: int
    cost: float
    ret: float
    last_epochs: int
    """``k``: the number of epochs the score averages over."""
    epochs: int
    planned_epochs: int

    @property
    def complete(self) -> bool:
        return self.epochs >= self.planned_epochs


def seed_scores(root: Path, env: str) -> list[SeedScore]:
    """The score of every run of task ``env`` under ``root``, sorted by label and seed."""
    from fpo_ref.deep.report import load_runs

    if not Path(root).is_dir():
        raise ValueError(f"root: {root} is not a folder")
    out = []
    for run in sorted(load_runs(Path(root)), key=lambda r: (r.label, r.seed)):
        if run.env != env:
            continue
        cost, ret, k = final_score(run.ep_cost, run.ep_return, run.episodes)
        out.append(SeedScore(run.label, run.seed, cost, ret, k, len(run.env_steps), run.planned_epochs))
    return out


def seeds_report(root: Path, env: str, pairs: Sequence[tuple[str, str]] = ()) -> str:
    """The text the ``seeds`` command prints (module docstring); ``ValueError`` when ``root`` has no
    complete run of ``env``."""
    scores = seed_scores(root, env)
    lines, complete = [], defaultdict(list)
    for s in scores:
        mark = "" if s.complete else f"  (incomplete: {s.epochs} of {s.planned_epochs} epochs)"
        lines.append(f"{s.label:28s} seed {s.seed}: cost {s.cost:8.2f}  return {s.ret:9.2f}  "
                     f"(last {s.last_epochs} epochs){mark}")
        if s.complete:
            complete[s.label].append(s)
    if not complete:
        raise ValueError(f"no complete run of {env} in {root}")
    for a, b in pairs:
        if len(complete.get(a, ())) < 2 or len(complete.get(b, ())) < 2:
            lines.append(f"{a} vs {b}: needs 2 complete seeds of each (have {len(complete.get(a, ()))}, "
                         f"{len(complete.get(b, ()))})")
            continue
        p = [welch_t([getattr(s, m) for s in complete[a]], [getattr(s, m) for s in complete[b]]).p_value
             for m in ("cost", "ret")]
        lines.append(f"{a} vs {b}: Welch p = {p[0]:.3f} (cost), {p[1]:.3f} (return)")
    return "\n".join(lines)

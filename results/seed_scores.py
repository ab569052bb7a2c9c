"""Per-seed scores of a results folder and Welch's t test between two of its columns.

Usage: python results/seed_scores.py DATA_DIR ENV [LABEL_A LABEL_B ...]

DATA_DIR is a folder of run folders (``data/`` of a results folder); ENV a task id. For every
column (``algo`` or ``algo-tag``) of that task it prints each seed's score, the report's last-10%
mean episode cost and return (``fpo_ref.deep.report.final_score``, the same rule as
``report/table.md``), and with pairs of labels the two-sided Welch t test (unequal variances,
``fpo_ref.analysis.stats.welch_t``, which equals ``scipy.stats.ttest_ind(equal_var=False)``) of each
pair on the seed scores, for cost and for return. These are the per-seed figures and p values that
the results READMEs quote. Incomplete runs are listed, marked, and left out of the tests.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path

from fpo_ref.analysis.stats import welch_t
from fpo_ref.deep.report import final_score, load_runs


def main(argv: list[str]) -> int:
    if len(argv) < 2 or len(argv) % 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    root, env, pairs = Path(argv[0]), argv[1], argv[2:]
    scores: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    for run in sorted(load_runs(root), key=lambda r: (r.label, r.seed)):
        if run.env != env:
            continue
        cost, ret, k = final_score(run.ep_cost, run.ep_return, run.episodes)
        mark = "" if run.complete else f"  (incomplete: {len(run.env_steps)} of {run.planned_epochs} epochs)"
        print(f"{run.label:28s} seed {run.seed}: cost {cost:8.2f}  return {ret:9.2f}  "
              f"(last {k} epochs){mark}")
        if run.complete:
            scores[run.label].append((run.seed, cost, ret))
    if not scores:
        print(f"seed_scores.py: no complete run of {env} in {root}", file=sys.stderr)
        return 1
    for a, b in zip(pairs[::2], pairs[1::2], strict=True):
        if len(scores.get(a, ())) < 2 or len(scores.get(b, ())) < 2:
            print(f"{a} vs {b}: needs 2 complete seeds of each (have {len(scores.get(a, ()))}, "
                  f"{len(scores.get(b, ()))})")
            continue
        p = [welch_t([s[i] for s in scores[a]], [s[i] for s in scores[b]]).p_value for i in (1, 2)]
        print(f"{a} vs {b}: Welch p = {p[0]:.3f} (cost), {p[1]:.3f} (return)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

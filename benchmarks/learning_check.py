"""Learning check: FPO, PPO and PPO-Lagrangian on one task, several seeds, then a summary.

    python benchmarks/learning_check.py --out runs/learning_check            # 1M steps, seeds 0 1
    python benchmarks/learning_check.py --out runs/learning_check --report-only

A small front end to the experiment tools: the grid is run by ``python -m fpo_ref.deep.sweep``
(Table 1 settings, one torch thread per run, ``--jobs`` runs at a time; a complete run is skipped
and an interrupted one resumed; run folders ``OUT/<env>/<algo>-seed<N>/``), then summarised by
``python -m fpo_ref.deep.report OUT`` (Table 2 style table: mean episode cost and return over the
last 10% of epochs, mean and 95% confidence interval over seeds; training curves; the PPO-normalised
cost-return plot), written to ``OUT/report/``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fpo_ref.deep import report, sweep


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1")
    p.add_argument("--algos", nargs="+", default=["fpo", "ppo", "ppo_lag"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1])
    p.add_argument("--total-steps", type=int, default=1_000_000)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path("runs/learning_check"))
    p.add_argument("--report-only", action="store_true")
    args = p.parse_args()
    code = 0
    if not args.report_only:
        code = sweep.main(["--envs", args.env, "--algos", *args.algos, "--seeds", *map(str, args.seeds),
                           "--total-steps", str(args.total_steps), "--out", str(args.out),
                           "--jobs", str(args.jobs)])
        if code == 130:
            return code
    return report.main([str(args.out)]) or code


if __name__ == "__main__":
    raise SystemExit(main())

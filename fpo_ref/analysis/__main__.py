"""``python -m fpo_ref.analysis COMMAND ...``: the analysis commands (``table2``, ``ablation``)."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence

from fpo_ref.analysis import ablation, table2


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = argparse.ArgumentParser(prog="python -m fpo_ref.analysis", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    t2 = sub.add_parser("table2", help="our Table 2 and Figure 6 beside the paper's (table.md, table.csv, "
                        "curves.png)", description=table2.__doc__.split("\n")[0])
    table2.add_arguments(t2)
    ab = sub.add_parser("ablation", help="the PointCircle1 ablation's table and cost curves (ablation.md, "
                        "ablation.csv, ablation_costs.png)", description=ablation.__doc__.split("\n")[0])
    ablation.add_arguments(ab)
    args = p.parse_args(argv)
    command = shlex.join(["python", "-m", "fpo_ref.analysis", *argv])
    if args.command == "ablation":
        return ablation.run(args, command)
    return table2.run(args, command)


if __name__ == "__main__":
    raise SystemExit(main())

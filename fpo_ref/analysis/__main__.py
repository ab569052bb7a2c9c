"""``python -m fpo_ref.analysis COMMAND ...``: the analysis commands.

``table2``, ``ablation``: the generated tables of results/table2 and of the ablation; ``verdict``: a
report's per-task verdict against Table 2; ``seeds``: per-seed scores and Welch tests; ``progress``,
``blocks``: tables of runs over training; ``probe region|snapshots|violations|episodes``: probes of
trained runs; ``omnisafe-convert``, ``omnisafe-compare``: the comparison with OmniSafe 0.5.0.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from fpo_ref.analysis import ablation, table2


def _first_line(module) -> str:
    return module.__doc__.split("\n")[0]


def _parser() -> argparse.ArgumentParser:
    from fpo_ref.analysis import omnisafe, probes, progress, seeds, verdict_table

    p = argparse.ArgumentParser(prog="python -m fpo_ref.analysis", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    t2 = sub.add_parser("table2", help="our Table 2 and Figure 6 beside the paper's (table.md, table.csv, "
                        "curves.png)", description=_first_line(table2))
    table2.add_arguments(t2)
    ab = sub.add_parser("ablation", help="the PointCircle1 ablation's table and cost curves (ablation.md, "
                        "ablation.csv, ablation_costs.png)", description=_first_line(ablation))
    ablation.add_arguments(ab)

    v = sub.add_parser("verdict", help="per task, whether a report's FPO rows reproduce Table 2 (Markdown)",
                       description=_first_line(verdict_table))
    v.add_argument("table", type=Path, help="a report's table.csv (python -m fpo_ref.deep.report)")
    v.add_argument("--out", type=Path, default=None, help="write the table here instead of printing it")

    s = sub.add_parser("seeds", help="per-seed last-10%% scores of a task and Welch tests between columns",
                       description=_first_line(seeds))
    s.add_argument("root", type=Path, help="a folder of run folders (a results folder's data/)")
    s.add_argument("env", help="task id, e.g. SafetyHopperVelocity-v1")
    s.add_argument("labels", nargs="*", help="pairs of columns to test (fpo fpo-released ...)")

    pr = sub.add_parser("progress", help="one row per run: epochs done, last-10-epoch cost and return, "
                        "multiplier", description=_first_line(progress))
    pr.add_argument("folders", nargs="+", type=Path,
                    help="folders of <env>/<run>/ folders (a run in several: the copy with the most epochs)")

    b = sub.add_parser("blocks", help="means over blocks of epochs of one task and seed, per algorithm",
                       description=_first_line(progress))
    b.add_argument("task")
    b.add_argument("seed", type=int)
    b.add_argument("--algos", nargs="+", default=["fpo", "ppo_lag"])
    b.add_argument("--edges", default=",".join(map(str, progress.DEFAULT_EDGES)),
                   help="block edges in epochs, comma-separated and increasing (default %(default)s)")
    b.add_argument("--folders", nargs="+", type=Path, required=True,
                   help="folders of <env>/<run>/ folders (a run in several: the copy with the most epochs)")

    pb = sub.add_parser("probe", help="probes of trained runs (region, snapshots, violations, episodes)",
                        description=_first_line(probes))
    pb.add_argument("kind", choices=sorted(probes.PROBES))
    pb.add_argument("runs", nargs="+", type=Path, help="run folders with a checkpoint.pt")
    pb.add_argument("--episodes", type=int, default=10, help="episodes per mode (probe episodes only)")

    oc = sub.add_parser("omnisafe-convert", help="OmniSafe 0.5.0 run folders -> our run-folder format",
                        description=_first_line(omnisafe))
    oc.add_argument("src", type=Path, help="folder holding OmniSafe run folders (searched recursively)")
    oc.add_argument("--out", type=Path, required=True)
    om = sub.add_parser("omnisafe-compare", help="our PPO / PPO-Lag beside OmniSafe's: summary.md, "
                        "summary.csv, curves.png", description=_first_line(omnisafe))
    om.add_argument("--omnisafe", type=Path, required=True)
    om.add_argument("--ours", type=Path, default=None, help="our runs with --baseline-conventions omnisafe")
    om.add_argument("--ours-conventions", type=Path, default=None,
                    help="our runs with --baseline-conventions ours (e.g. results/learning_check_hopper_1M)")
    om.add_argument("--out", type=Path, required=True)
    return p


def _run(args: argparse.Namespace, p: argparse.ArgumentParser) -> int:
    from fpo_ref.analysis import omnisafe, probes, progress, seeds, verdict_table

    if args.command == "verdict":
        text = "\n".join(verdict_table.verdicts(verdict_table.read_table(args.table))) + "\n"
        if args.out is None:
            print(text, end="")
        else:
            args.out.write_text(text, encoding="utf-8")
    elif args.command == "seeds":
        if len(args.labels) % 2:
            p.error(f"labels come in pairs, got {len(args.labels)}: {' '.join(args.labels)}")
        pairs = list(zip(args.labels[::2], args.labels[1::2], strict=True))
        print(seeds.seeds_report(args.root, args.env, pairs))
    elif args.command == "progress":
        print(progress.progress_table(args.folders))
    elif args.command == "blocks":
        edges = progress.parse_edges(args.edges)
        print(progress.blocks_table(args.task, args.seed, args.algos, edges, args.folders))
    elif args.command == "probe":
        if args.episodes < 1:
            p.error(f"--episodes must be at least 1, got {args.episodes}")
        import torch

        torch.set_num_threads(1)  # as the runs trained
        for run in args.runs:
            lines = (probes.probe_episodes(run, args.episodes) if args.kind == "episodes"
                     else probes.PROBES[args.kind](run))
            print("\n".join(lines), flush=True)
    elif args.command == "omnisafe-convert":
        for dest in omnisafe.convert_all(args.src, args.out):
            print(dest)
    elif args.command == "omnisafe-compare":
        print(omnisafe.write_comparison(args.omnisafe, args.out, args.ours, args.ours_conventions))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    p = _parser()
    args = p.parse_args(argv)
    command = shlex.join(["python", "-m", "fpo_ref.analysis", *argv])
    if args.command == "ablation":
        return ablation.run(args, command)
    if args.command == "table2":
        return table2.run(args, command)
    from fpo_ref.deep.checkpoint import UnreadableRunFile

    try:
        return _run(args, p)
    except (ValueError, OSError, UnreadableRunFile) as exc:  # OSError: a missing file, a folder for a file
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())

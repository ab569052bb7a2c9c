"""Re-train the first epochs of committed runs here and say whether they come out bit for bit.

    python tools/retrain_check.py results/table2/data/SafetySwimmerVelocity-v1/fpo-seed0
    python tools/retrain_check.py RUN [RUN ...] --epochs 2 --commit c42bb6f

For each run folder (``config.json``, ``progress.csv``, and ``provenance.json`` where the run has
one), the code of the commit the run started from (``provenance.json``'s first record, or
``--commit``) is checked out in a git worktree (``build/bit_identity/<commit>``, shared with
``benchmarks/bit_identity.py``) and the run is trained again from scratch with every option of its
``config.json`` given on the command line, in a temporary folder, until ``--epochs`` epochs are
written; then the training is stopped. The learning rate decays over the run's own
``total_steps``, so the first epochs are those of the full run. Compared, exactly:

* the first ``--epochs`` rows of ``progress.csv``, every column but ``time`` and ``sps`` (floats are
  written with ``repr``, so equal text is equal bits);
* the feasibility-critic snapshots (``snapshots/epoch-*.pt``) of those epochs, where the run kept them.

One line per run: ``bit-identical`` or the first difference (with its relative size), and the CPU
models of both sides (the run's from its provenance). On one CPU model a run re-trains bit for bit;
across models torch's float32 kernels may differ (docs/algorithm.md, "Reproducibility"). Exit code 1
if any run differs, 2 for a run folder that cannot be read.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from bit_identity import IGNORED_COLUMNS, state_difference, worktree  # noqa: E402

from fpo_ref.deep.provenance import cpu_model  # noqa: E402

#: Seconds between looks at the re-trained run's progress.csv.
POLL_S = 0.5
#: Fields of config.json that are not given back on the command line: where the run lives and what
#: it prints (neither changes its floats).
SKIPPED = {("run", "run_dir"), ("run", "progress")}


def config_flags(config: dict) -> list[str]:
    """Every option of a run's ``config.json`` as train flags (booleans ``true``/``false``)."""
    flags = []
    for group, fields in config.items():
        for name, value in fields.items():
            if (group, name) in SKIPPED or value is None:
                continue
            flag = "--" + name.replace("_", "-")
            if isinstance(value, bool):
                flags += [flag, "true" if value else "false"]
            elif isinstance(value, list | tuple):
                flags += [flag, *map(str, value)]
            elif isinstance(value, float):
                flags += [flag, repr(value)]
            else:
                flags += [flag, str(value)]
    return flags


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def retrain(code: Path, flags: list[str], epochs: int, run_dir: Path) -> float:
    """Train from ``code`` until ``epochs`` progress rows exist, then stop it (SIGINT); wall time."""
    cmd = [sys.executable, "-m", "fpo_ref.deep.train", *flags, "--run-dir", str(run_dir),
           "--progress", "false"]
    env = {**os.environ, "PYTHONPATH": str(code)}
    t0 = time.perf_counter()
    # SIGINT back to its default in the child (a shell's background job inherits it ignored).
    proc = subprocess.Popen(cmd, cwd=code, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    progress = run_dir / "progress.csv"
    while proc.poll() is None:
        if progress.exists() and len(rows(progress)) >= epochs:
            proc.send_signal(signal.SIGINT)
            break
        time.sleep(POLL_S)
    _, err = proc.communicate()
    if not progress.exists() or len(rows(progress)) < epochs:
        raise RuntimeError(f"train stopped before {epochs} epochs (exit {proc.returncode}):\n{err[-3000:]}")
    return time.perf_counter() - t0


def first_difference(committed: list[dict[str, str]], again: list[dict[str, str]]) -> str | None:
    for a, b in zip(committed, again, strict=False):
        for key in sorted(set(a) & set(b) - IGNORED_COLUMNS):
            if a[key] != b[key]:
                size = ""
                try:
                    x, y = float(a[key]), float(b[key])
                    if math.isfinite(x) and math.isfinite(y) and x != 0:
                        size = f", relative {abs(y - x) / abs(x):.1e}"
                except ValueError:
                    pass
                return f"epoch {a['epoch']} column {key}: {a[key]} committed, {b[key]} here{size}"
    return None


def check(run: Path, epochs: int, commit: str | None, tree: Path | None,
          keep: Path | None = None) -> tuple[bool, str]:
    config = json.loads((run / "config.json").read_text(encoding="utf-8"))
    prov_path = run / "provenance.json"
    prov = json.loads(prov_path.read_text(encoding="utf-8"))[0] if prov_path.exists() else {}
    commit = commit or prov.get("commit")
    if not commit:
        raise SystemExit(f"{run}: no provenance.json names its commit; give --commit")
    code, full = worktree(commit, tree)
    committed = rows(run / "progress.csv")[:epochs]
    if len(committed) < epochs:
        raise SystemExit(f"{run}: progress.csv has {len(committed)} rows, fewer than --epochs {epochs}")
    with tempfile.TemporaryDirectory() as tmp:
        again_dir = (keep.resolve() / run.parent.name / run.name) if keep else Path(tmp) / "run"
        wall = retrain(code, config_flags(config), epochs, again_dir)
        diff = first_difference(committed, rows(again_dir / "progress.csv")[:epochs])
        if diff is None:
            for snap in sorted((run / "snapshots").glob("epoch-*.pt")):
                if int(snap.stem.split("-")[1]) > epochs:
                    continue
                mine = again_dir / "snapshots" / snap.name
                if not mine.exists():
                    continue
                theirs, ours = (torch.load(path, weights_only=True) for path in (snap, mine))
                diff = state_difference(theirs, ours, snap.name)
                if diff:
                    break
    sides = f"run: {prov.get('cpu', 'CPU not recorded')} at {full[:12]}; here: {cpu_model()}; {wall:.0f} s"
    verdict = "bit-identical" if diff is None else f"DIFFERS: {diff}"
    return diff is None, f"{run}  {verdict} over {epochs} epochs  ({sides})"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="committed run folders")
    p.add_argument("--epochs", type=int, default=3, help="epochs to re-train (default %(default)s)")
    p.add_argument("--commit", default=None, help="the code to train with (default: the run's start commit)")
    p.add_argument("--tree", type=Path, default=None, help="that commit's worktree (created if missing)")
    p.add_argument("--keep", type=Path, default=None, help="keep the re-trained run folders here")
    args = p.parse_args(argv)
    if args.epochs < 1:
        p.error(f"--epochs must be at least 1, got {args.epochs}")
    print(f"# retrain check, {cpu_model()}, torch {torch.__version__}", flush=True)
    failed = 0
    for run in args.runs:
        if not (run / "config.json").is_file() or not (run / "progress.csv").is_file():
            print(f"{run}: not a run folder (config.json and progress.csv needed)", file=sys.stderr)
            return 2
        same, line = check(run, args.epochs, args.commit, args.tree, args.keep)
        failed += not same
        print(line, flush=True)
    print(f"# {len(args.runs) - failed} of {len(args.runs)} runs bit-identical")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

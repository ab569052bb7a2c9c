"""Are the first epochs of training bit-identical to another commit's? One command, both sides run here.

    python benchmarks/bit_identity.py                    # against 21ff11c, 3 Table 1 epochs, 8 cases
    python benchmarks/bit_identity.py --base HEAD~1      # a change against its parent commit
    python benchmarks/bit_identity.py --cases hopper-ppo --epochs 1

The base commit is checked out in a git worktree (``--tree``, default ``build/bit_identity/<commit>``)
and run from there through ``PYTHONPATH``, with this checkout's interpreter and packages, so the two
sides differ only in fpo-ref's own code. Every case runs ``python -m fpo_ref.deep.train`` on both
sides with the same explicit flags (Table 1's settings; every switch of ``--variant`` given
explicitly, so that a change of a preset's meaning does not hide in a default), one run at a time, and
compares:

* ``progress.csv``: every column both sides write, except ``time`` and ``sps`` (the only columns
  that differ between two runs of the same config), as written (floats are written with ``repr``,
  so equal text is equal bits);
* ``checkpoint.pt``: every tensor and number of the agent's state (networks, optimisers, ``beta``,
  multipliers) and the generators' states, exactly.

It prints one line per case, ``bit-identical`` or the first difference, with the CPU model, and exits
1 if any case differs. Bit-identity holds on one machine; across CPU models the floats of the update
may differ (docs/algorithm.md, "Bit-identity").
"""

from __future__ import annotations

import argparse
import csv
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from fpo_ref.deep.provenance import cpu_model

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASE = "21ff11c"
IGNORED_COLUMNS = frozenset({"time", "sps"})

#: ``--variant`` switches of the paper's FPO and of the release's switch set, as flags (the values
#: ``fpo_ref.deep.config.VARIANT_SWITCHES`` held at 21ff11c; the release's gamma_c is 0.97).
PAPER_FPO = ["--algo", "fpo", "--variant", "paper", "--f-output", "sigmoid", "--feasible-mask", "critic",
             "--clip-f-target", "true", "--lam-out", "false", "--recovery-critic", "false",
             "--standardize-mixed", "false", "--beta-optimizer", "step", "--beta-objective", "eq14",
             "--cost-gamma", "0.95"]
RELEASED_SWITCHES = ["--algo", "fpo", "--variant", "paper", "--f-output", "linear", "--feasible-mask",
                     "target_strict", "--clip-f-target", "false", "--lam-out", "true", "--recovery-critic",
                     "true", "--standardize-mixed", "true", "--beta-optimizer", "adam", "--beta-objective",
                     "released", "--cost-gamma", "0.97"]
#: OmniSafe 0.5.0's update conventions for the baselines, every switch explicit (21ff11c's values).
OMNISAFE = ["--baseline-conventions", "omnisafe", "--cost-gae-gamma", "reward", "--cost-adv-norm", "center",
            "--lagrange-cost-window", "50", "--entropy-reduce", "mean", "--bias-init", "uniform",
            "--obs-norm", "omnisafe", "--init-log-std", "0.0"]
ALGOS = {"fpo": PAPER_FPO, "fpo-released": RELEASED_SWITCHES, "ppo": ["--algo", "ppo", *OMNISAFE],
         "ppo_lag": ["--algo", "ppo_lag", *OMNISAFE]}
TASKS = {"hopper": "SafetyHopperVelocity-v1", "pointgoal1": "SafetyPointGoal1-v0"}
CASES = {f"{task}-{algo}": (env, flags) for task, env in TASKS.items() for algo, flags in ALGOS.items()}


def worktree(base: str, tree: Path | None) -> tuple[Path, str]:
    """A worktree of ``base`` (created if missing, checked to be at ``base``); and its full hash."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", f"{base}^{{commit}}"], check=True,
                            capture_output=True, text=True).stdout.strip()
    tree = tree or ROOT / "build" / "bit_identity" / commit[:12]
    if not tree.exists():
        tree.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit], check=True,
                       capture_output=True)
    head = subprocess.run(["git", "-C", str(tree), "rev-parse", "HEAD"], check=True, capture_output=True,
                          text=True).stdout.strip()
    if head != commit:
        raise SystemExit(f"{tree} is at {head}, not at {base} ({commit})")
    return tree, commit


def train(code: Path, env_id: str, flags: list[str], epochs: int, run_dir: Path) -> float:
    """Run ``epochs`` Table 1 epochs with fpo-ref from ``code``; returns the wall time."""
    cmd = [sys.executable, "-m", "fpo_ref.deep.train", "--env", env_id, *flags, "--seed", "0",
           "--total-steps", str(epochs * 20_000), "--run-dir", str(run_dir), "--progress", "false"]
    env = {**os.environ, "PYTHONPATH": str(code)}
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=code)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {code} failed:\n{proc.stderr[-3000:]}")
    return time.perf_counter() - t0


def csv_difference(a: Path, b: Path) -> str | None:
    with a.open(newline="") as fa, b.open(newline="") as fb:
        ra, rb = list(csv.DictReader(fa)), list(csv.DictReader(fb))
    if len(ra) != len(rb):
        return f"progress.csv has {len(ra)} rows against {len(rb)}"
    for row_a, row_b in zip(ra, rb, strict=True):
        for key in sorted(set(row_a) & set(row_b) - IGNORED_COLUMNS):
            if row_a[key] != row_b[key]:
                return f"epoch {row_a['epoch']} column {key}: {row_a[key]} against {row_b[key]}"
    return None


def state_difference(a: object, b: object, path: str = "") -> str | None:
    """The first place where two checkpoint objects differ (tensors exactly, NaN equal to NaN)."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        if not (isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor)):
            return f"{path}: tensor against {type(b).__name__}"
        if a.shape != b.shape or a.dtype != b.dtype or not torch.equal(a.nan_to_num(), b.nan_to_num()) \
                or not torch.equal(a.isnan(), b.isnan()):
            return f"{path}: tensors differ"
        return None
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            if key not in a or key not in b:
                return f"{path}/{key}: present on one side only"
            diff = state_difference(a[key], b[key], f"{path}/{key}")
            if diff:
                return diff
        return None
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return f"{path}: lengths {len(a)} and {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            diff = state_difference(x, y, f"{path}[{i}]")
            if diff:
                return diff
        return None
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:  # NaN
        return None
    return None if a == b else f"{path}: {a!r} against {b!r}"


def checkpoint_difference(a: Path, b: Path) -> str | None:
    ca, cb = (torch.load(p / "checkpoint.pt", weights_only=False) for p in (a, b))
    for key in ("epoch", "env_steps", "agent", "torch_generator", "numpy_rng"):
        diff = state_difference(ca.get(key), cb.get(key), key)
        if diff:
            return diff
    return None


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--base", default=DEFAULT_BASE, help="the commit to compare with (default %(default)s)")
    p.add_argument("--tree", type=Path, default=None, help="the base commit's worktree (created if missing)")
    p.add_argument("--epochs", type=int, default=3, help="Table 1 epochs per run (default %(default)s)")
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES), metavar="CASE",
                   help=f"which cases (default all: {' '.join(CASES)})")
    p.add_argument("--this-flags", default="", help="extra train flags for this checkout only, e.g. "
                   "'--vector-env gymnasium' (one string)")
    p.add_argument("--keep", type=Path, default=None, help="keep the run folders here")
    args = p.parse_args()
    tree, commit = worktree(args.base, args.tree)
    here = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True).stdout
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    print(f"# bit identity: this checkout ({here.strip()[:12]}{' + uncommitted changes' if dirty else ''}) "
          f"against {commit[:12]}, {args.epochs} Table 1 epochs, seed 0; {cpu_model()}, "
          f"torch {torch.__version__}", flush=True)
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp)
        for name in args.cases:
            env_id, flags = CASES[name]
            old, new = out / name / "base", out / name / "this"
            t_old = train(tree, env_id, flags, args.epochs, old)
            t_new = train(ROOT, env_id, [*flags, *shlex.split(args.this_flags)], args.epochs, new)
            diff = csv_difference(old / "progress.csv", new / "progress.csv") \
                or checkpoint_difference(old, new)
            failed += diff is not None
            verdict = "bit-identical" if diff is None else f"DIFFERS: {diff}"
            print(f"{name:24s} {verdict}  (wall {t_old:6.1f} s base, {t_new:6.1f} s this)", flush=True)
    print(f"# {len(args.cases) - failed} of {len(args.cases)} cases bit-identical")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Are the first epochs of training bit-identical to another commit's? One command, both sides run here.

    python benchmarks/bit_identity.py                    # against 21ff11c, 3 Table 1 epochs, every case
    python benchmarks/bit_identity.py --base HEAD~1      # a change against its parent commit
    python benchmarks/bit_identity.py --cases hopper-ppo --epochs 1
    python benchmarks/bit_identity.py --base ed33127 --base-runs build/bit_identity/runs --base-only

The base commit is checked out in a git worktree (``--tree``, default ``build/bit_identity/<commit>``)
and run from there through ``PYTHONPATH``, with this checkout's interpreter and packages, so the two
sides differ only in fpo-ref's own code. Every case runs ``python -m fpo_ref.deep.train`` on both
sides with the same explicit flags (Table 1's settings; every switch of ``--variant`` and of
``--baseline-conventions`` given explicitly, so that a change of a preset's meaning does not hide in a
default), one run at a time, and compares:

* ``progress.csv``: every column both sides write, except ``time`` and ``sps`` (the only columns
  that differ between two runs of the same config), as written (floats are written with ``repr``,
  so equal text is equal bits);
* ``checkpoint.pt``: every tensor and number of the agent's state (networks, optimisers, ``beta``,
  multipliers) and the generators' states, exactly. The base's agent state is read as a resume reads
  it, through this checkout's :func:`fpo_ref.deep.checkpoint.upgrade_agent_state` (renamed keys
  mapped, the entries of parts an algorithm does not have dropped); the line names what was dropped.

The cases: the paper's FPO (``fpo``), FPO with the release's switch set under our conventions
(``fpo-released``), the complete release, ``--variant released`` with every switch and convention
explicit (``fpo-release-complete``), and PPO and PPO-Lag with OmniSafe's conventions (``ppo``,
``ppo_lag``) and with ours (``ppo-ours``, ``ppo_lag-ours``), on a velocity and a navigation task. A case
whose flags a base does not know (:data:`MIN_BASE`: the commit that introduced them) is skipped
against a base before it, and the line says so.

``--base-runs DIR`` keeps the base's run folders in ``DIR/<commit>/<case>-<epochs>ep`` and reuses one
whose recorded command is the case's (the base's floats do not change), so that the base side can be
run once ahead (``--base-only``).

It prints one line per case, ``bit-identical`` or the first difference, with the CPU model, and exits
1 if any case differs. Bit-identity holds on one machine; across CPU models the floats of the update
may differ (docs/algorithm.md, "Bit-identity").
"""

from __future__ import annotations

import argparse
import csv
import os
import shlex
import shutil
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
#: Our conventions for the baselines, every switch explicit.
OURS = ["--baseline-conventions", "ours", "--cost-gae-gamma", "cost", "--cost-adv-norm", "standardize",
        "--lagrange-cost-window", "0", "--entropy-reduce", "sum", "--bias-init", "zeros", "--obs-norm",
        "ours", "--init-log-std", "-0.5"]
#: The complete release (``--variant released`` at 51e0812 and after): the switch set, A_R standardised,
#: and the OmniSafe conventions FPO's update loop has, every one explicit.
RELEASE_COMPLETE = ["--algo", "fpo", "--variant", "released", *RELEASED_SWITCHES[4:],
                    "--standardize-recovery", "true", "--baseline-conventions", "omnisafe",
                    "--entropy-reduce",
                    "mean", "--bias-init", "uniform", "--obs-norm", "omnisafe", "--init-log-std", "0.0"]
ALGOS = {"fpo": PAPER_FPO, "fpo-released": RELEASED_SWITCHES, "fpo-release-complete": RELEASE_COMPLETE,
         "ppo": ["--algo", "ppo", *OMNISAFE], "ppo_lag": ["--algo", "ppo_lag", *OMNISAFE],
         "ppo-ours": ["--algo", "ppo", *OURS], "ppo_lag-ours": ["--algo", "ppo_lag", *OURS]}
#: The first commit whose training entry point takes a case's flags (``--standardize-recovery`` and
#: FPO's conventions); against an older base the case is skipped.
MIN_BASE = {"fpo-release-complete": "51e0812"}
TASKS = {"hopper": "SafetyHopperVelocity-v1", "pointgoal1": "SafetyPointGoal1-v0"}
CASES = {f"{task}-{algo}": (env, flags) for task, env in TASKS.items() for algo, flags in ALGOS.items()}
CASE_ALGO = {f"{task}-{algo}": algo for task in TASKS for algo in ALGOS}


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


def train_command(env_id: str, flags: list[str], epochs: int, run_dir: Path) -> list[str]:
    return [sys.executable, "-m", "fpo_ref.deep.train", "--env", env_id, *flags, "--seed", "0",
            "--total-steps", str(epochs * 20_000), "--run-dir", str(run_dir), "--progress", "false"]


def train(code: Path, env_id: str, flags: list[str], epochs: int, run_dir: Path) -> float:
    """Run ``epochs`` Table 1 epochs with fpo-ref from ``code``; returns the wall time."""
    cmd = train_command(env_id, flags, epochs, run_dir)
    env = {**os.environ, "PYTHONPATH": str(code)}
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=code)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {code} failed:\n{proc.stderr[-3000:]}")
    return time.perf_counter() - t0


def cached_train(code: Path, env_id: str, flags: list[str], epochs: int, run_dir: Path) -> float | None:
    """:func:`train` into ``run_dir`` unless it holds a finished run of the same command (then ``None``).

    The command is recorded in ``run_dir/command.txt`` after the run finished; a folder without it (an
    interrupted run) is trained again from scratch.
    """
    record = run_dir / "command.txt"
    cmd = shlex.join(train_command(env_id, flags, epochs, run_dir)[1:])  # the interpreter may move
    if record.exists() and record.read_text() == cmd and (run_dir / "checkpoint.pt").exists():
        return None
    if run_dir.exists():
        shutil.rmtree(run_dir)
    wall = train(code, env_id, flags, epochs, run_dir)
    record.write_text(cmd)
    return wall


def needs_newer_base(name: str, commit: str) -> str | None:
    """The commit a case needs when ``commit`` is older (does not contain it), else ``None``."""
    need = MIN_BASE.get(CASE_ALGO[name])
    if need is None:
        return None
    ok = subprocess.run(["git", "-C", str(ROOT), "merge-base", "--is-ancestor", need, commit],
                        capture_output=True).returncode == 0
    return None if ok else need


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


def upgraded_agent_state(ckpt: dict) -> tuple[dict, list[str]]:
    """The checkpoint's agent state as this checkout reads it, and what reading it dropped."""
    try:
        from fpo_ref.deep.checkpoint import upgrade_agent_state
        from fpo_ref.deep.config import config_from_dict
    except ImportError:  # a checkout from before the agent's parts: its checkpoints are read as written
        return ckpt["agent"], []
    return upgrade_agent_state(ckpt["agent"], config_from_dict(ckpt["config"], saved=True))


def checkpoint_difference(a: Path, b: Path) -> tuple[str | None, list[str]]:
    """The first difference of the base's checkpoint (in ``a``) and this checkout's (in ``b``), and
    the base's agent entries that this checkout does not hold."""
    ca, cb = (torch.load(p / "checkpoint.pt", weights_only=False) for p in (a, b))
    ca["agent"], dropped = upgraded_agent_state(ca)
    for key in ("epoch", "env_steps", "agent", "torch_generator", "numpy_rng"):
        diff = state_difference(ca.get(key), cb.get(key), key)
        if diff:
            return diff, dropped
    return None, dropped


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
    p.add_argument("--base-runs", type=Path, default=None, help="keep and reuse the base's run folders "
                   "in DIR/<commit>/ (a folder is reused when its recorded command is the case's)")
    p.add_argument("--base-only", action="store_true", help="run (or reuse) the base side only, with "
                   "--base-runs")
    args = p.parse_args()
    if args.base_only and args.base_runs is None:
        p.error("--base-only needs --base-runs")
    tree, commit = worktree(args.base, args.tree)
    here = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True).stdout
    dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True).stdout.strip()
    print(f"# bit identity: this checkout ({here.strip()[:12]}{' + uncommitted changes' if dirty else ''}) "
          f"against {commit[:12]}, {args.epochs} Table 1 epochs, seed 0; {cpu_model()}, "
          f"torch {torch.__version__}", flush=True)
    failed = skipped = 0
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp)
        for name in args.cases:
            env_id, flags = CASES[name]
            need = needs_newer_base(name, commit)
            if need:
                skipped += 1
                print(f"{name:28s} skipped: its flags need a base at or after {need}", flush=True)
                continue
            old, new = out / name / "base", out / name / "this"
            if args.base_runs is not None:
                old = (args.base_runs / commit[:12] / f"{name}-{args.epochs}ep").resolve()
                t_old = cached_train(tree, env_id, flags, args.epochs, old)
            else:
                t_old = train(tree, env_id, flags, args.epochs, old)
            base_wall = "reused" if t_old is None else f"{t_old:6.1f} s"
            if args.base_only:
                print(f"{name:28s} base run ready  (wall {base_wall} base)", flush=True)
                continue
            t_new = train(ROOT, env_id, [*flags, *shlex.split(args.this_flags)], args.epochs, new)
            diff = csv_difference(old / "progress.csv", new / "progress.csv")
            dropped: list[str] = []
            if diff is None:
                diff, dropped = checkpoint_difference(old, new)
            failed += diff is not None
            verdict = "bit-identical" if diff is None else f"DIFFERS: {diff}"
            note = f"; base entries not held here: {', '.join(dropped)}" if dropped else ""
            print(f"{name:28s} {verdict}  (wall {base_wall} base, {t_new:6.1f} s this{note})", flush=True)
    if args.base_only:
        return 0
    ran = len(args.cases) - skipped
    print(f"# {ran - failed} of {ran} cases bit-identical" + (f", {skipped} skipped" if skipped else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

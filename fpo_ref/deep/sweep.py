"""Run a grid of training runs: ``python -m fpo_ref.deep.sweep --envs ... --out DIR``.

::

    python -m fpo_ref.deep.sweep --envs SafetyHopperVelocity-v1 SafetySwimmerVelocity-v1 \\
        --algos fpo ppo ppo_lag --seeds 0 1 2 3 4 --total-steps 10000000 --out runs/grid
    python -m fpo_ref.deep.sweep --envs paper ...            # the paper's 14 tasks (Sec. 5.1)
    python -m fpo_ref.deep.sweep ... --tag cvf -- --feasibility cvf          # an ablation variant
    python -m fpo_ref.deep.sweep ... --status                # the progress view once, run nothing
    python -m fpo_ref.deep.sweep ... --backend ray [--address ADDR]          # as Ray tasks

Layout. Each (env, algo, seed) is one run folder ``DIR/<env>/<algo>-seed<N>/``, the layout of
``python -m fpo_ref.deep.train``'s default ``runs/<env>/<algo>-seed<N>`` with ``DIR`` for ``runs``.
With ``--tag NAME`` the folder is ``DIR/<env>/<algo>-NAME-seed<N>/`` and the report treats
``<algo>-NAME`` as an algorithm of its own. Train options for every run of the sweep go after
``--`` or into ``--train-args "..."``; ``--env``, ``--algo``, ``--seed``, ``--total-steps``,
``--run-dir`` and ``--resume`` are the sweep's own and may not be passed through.

A run is one subprocess ``python -m fpo_ref.deep.train ... --run-dir RUN --torch-threads 1``
(``--resume RUN`` when it was interrupted), started in its run folder with its stdout and stderr
appended to ``RUN/train.log``.

State of a run folder, decided before anything is started (:func:`inspect_run`):

* ``config.json`` (and the checkpoint's copy of the config) is compared with the resolved config
  the sweep asks for, every field except ``run.progress``, ``run.run_dir`` and ``run.vector_env``
  (:data:`IGNORED_FIELDS`; both vector envs give the same floats).
  Any difference is an error: the sweep lists the differences and starts nothing, so results of two
  configurations are never mixed;
* *fresh*: no ``checkpoint.pt`` (the folder is missing, or a run died before its first checkpoint);
  the run starts from scratch;
* *complete*: the checkpoint's epoch counter says the last epoch, ``ceil(total_steps /
  steps_per_epoch) - 1``, is done (train always checkpoints the last epoch); it is skipped;
* *interrupted*: any earlier epoch; the run continues with ``train --resume``, which restarts from
  the checkpoint and drops the ``progress.csv`` rows after it;
* *damaged*: a ``config.json`` or checkpoint that cannot be read (truncated, not what its name
  says), or a checkpoint without ``config.json``; an error naming the file, one line per folder, and
  nothing is started (``--status`` too).

A run folder is locked (``flock`` on ``RUN/.sweep.lock``) by the process that runs it, and the lock is
inherited by the train subprocess, so two sweeps over the same folder never run one run twice; a
locked run is reported as *busy*. The train subprocess is also sent SIGINT when the process that
started it dies (Linux), so a killed sweep leaves no training behind. A sweep killed at any moment
continues where it stopped when it is started again with the same command.

Backends. ``local`` (default): ``--jobs`` runs at a time (default: the CPUs this process may use).
``ray``: every run is a Ray task with ``num_cpus=1`` on a local Ray instance, or on the cluster at
``--address``; ``DIR`` must then be a shared filesystem path that every node sees under the same
name. Ray is an optional extra: ``.venv/bin/python -m pip install -c constraints.txt -e '.[ray]'`` in
the checkout.

Progress view: a line when a run starts or ends, and every ``--refresh`` seconds a table with the
counts of runs done / running / failed / pending and, per run, its environment steps and the last
epoch's mean episode return and cost (from its ``progress.csv``); in grids of more than 40 runs the
periodic table lists only the runs under way, failed or stopped, and the final one lists all.
Ctrl-C (or SIGTERM) stops every run cleanly (SIGINT to each train process, which keeps its last
checkpoint); run the same command again to continue. A failed run is reported with the tail of its
log and the other runs go on.

Exit status: 0 when every run of the grid is complete, 1 when a run failed or was busy, 2 for a bad
command line or a config mismatch, 130 when interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import json
import math
import os
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "LOCK_NAME",
    "LOG_NAME",
    "RunMismatch",
    "RunOutcome",
    "RunSpec",
    "RunState",
    "SweepError",
    "build_grid",
    "execute_run",
    "inspect_run",
    "main",
    "requested_config",
]

TRAIN_MODULE = "fpo_ref.deep.train"
LOG_NAME = "train.log"
LOCK_NAME = ".sweep.lock"
STOP_NAME = ".sweep.stop"
#: Config fields that do not change a run's results and may differ between a folder and the sweep:
#: what is printed, and the folder's own path (a run trained as ``runs/...`` from another directory
#: is the same run; ``train --resume`` continues it where it is).
IGNORED_FIELDS = frozenset({("run", "progress"), ("run", "run_dir"), ("run", "vector_env")})
#: Train flags the sweep sets itself; passing them through would contradict the run folder's name.
RESERVED_FLAGS = frozenset({"--env", "--algo", "--seed", "--total-steps", "--run-dir", "--resume"})
#: Seconds a train process has to exit after SIGINT before it is killed.
STOP_GRACE_S = 30.0
#: Seconds to retry taking a run's lock (the progress view probes it for an instant).
LOCK_RETRY_S = 3.0
#: Grids up to this many runs list every run in each periodic progress table.
FULL_VIEW_RUNS = 40
#: Lines of a failed run's log that are printed.
LOG_TAIL_LINES = 25
_TAG = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.]*(-[A-Za-z0-9_.]+)*$")


class SweepError(ValueError):
    """A bad sweep request (the message says what and where)."""


class RunMismatch(SweepError):
    """A run folder holds a run with another configuration than the one the sweep asks for."""


@dataclass(frozen=True)
class RunSpec:
    """One run of the grid: which task, algorithm, seed and variant, and where it lives."""

    env: str
    algo: str
    seed: int
    out: str
    """The sweep folder ``DIR`` (absolute, so that Ray workers find it)."""
    tag: str | None = None
    """Name of an ablation variant: the folder is ``<algo>-<tag>-seed<N>``."""
    total_steps: int | None = None
    """``--total-steps`` of every run; ``None`` leaves train's default (Table 1: 10M)."""
    train_args: tuple[str, ...] = ()
    """Further train options, passed through unchanged."""

    @property
    def label(self) -> str:
        """The algorithm column of the report: ``algo`` or ``algo-tag``."""
        return self.algo if self.tag is None else f"{self.algo}-{self.tag}"

    @property
    def name(self) -> str:
        """``<env>/<label>-seed<N>``, the run folder relative to ``out``."""
        return f"{self.env}/{self.label}-seed{self.seed}"

    @property
    def run_dir(self) -> Path:
        return Path(self.out) / self.env / f"{self.label}-seed{self.seed}"

    def train_argv(self) -> list[str]:
        """The arguments of a fresh ``python -m fpo_ref.deep.train`` for this run."""
        argv = ["--env", self.env, "--algo", self.algo, "--seed", str(self.seed)]
        if self.total_steps is not None:
            argv += ["--total-steps", str(self.total_steps)]
        return [*argv, "--run-dir", str(self.run_dir), "--torch-threads", "1", *self.train_args]


@dataclass(frozen=True)
class RunState:
    """What a run folder holds, from its ``config.json`` and its checkpoint's epoch counter."""

    kind: str
    """``fresh`` (no checkpoint), ``interrupted`` (checkpoint before the last epoch) or ``complete``."""
    epochs_done: int
    n_epochs: int
    env_steps: int


@dataclass(frozen=True)
class RunOutcome:
    """How an attempt to run one run ended."""

    status: str
    """``complete`` (finished now or before), ``failed``, ``stopped`` (by Ctrl-C) or ``busy``."""
    returncode: int | None
    message: str = ""
    log_tail: str = ""


# ---- the grid and the state of its folders ------------------------------------------------------
def requested_config(spec: RunSpec) -> dict[str, Any]:
    """The resolved config (as in ``config.json``) that train would run for ``spec``."""
    from fpo_ref.deep.config import ConfigError, build_parser, config_from_args, config_to_dict, resolve

    parser = build_parser()
    try:
        args = parser.parse_args(spec.train_argv())
    except SystemExit:  # argparse has printed the reason
        raise SweepError(f"bad train options {shlex.join(spec.train_args)!r} (see the message above)") \
            from None
    try:
        cfg = resolve(config_from_args(args))
    except ConfigError as exc:
        raise SweepError(f"{spec.name}: {exc}") from None
    return json.loads(json.dumps(config_to_dict(cfg)))


def _normalized(data: dict[str, Any]) -> dict[str, Any]:
    from fpo_ref.deep.config import config_from_dict, config_to_dict

    return json.loads(json.dumps(config_to_dict(config_from_dict(data, saved=True))))


def config_differences(saved: dict[str, Any], requested: dict[str, Any]) -> list[str]:
    """``group.field: folder X, sweep Y`` for every field that differs (fields of
    :data:`IGNORED_FIELDS` excepted); an unreadable saved config is one difference."""
    from fpo_ref.deep.config import ConfigError

    try:
        saved = _normalized(saved)
    except (ConfigError, TypeError) as exc:
        return [f"its config cannot be read with this version: {exc}"]
    requested = _normalized(requested)
    diffs = []
    for group, fields in requested.items():
        for name, want in fields.items():
            have = saved.get(group, {}).get(name)
            if (group, name) not in IGNORED_FIELDS and have != want:
                diffs.append(f"{group}.{name}: folder {have!r}, sweep {want!r}")
    return diffs


def inspect_run(run_dir: Path, requested: dict[str, Any]) -> RunState:
    """Classify ``run_dir`` as fresh, interrupted or complete; :class:`RunMismatch` if it holds a
    run with another config, ``checkpoint.UnreadableRunFile`` naming the file if its ``config.json``
    or checkpoint is damaged, or it has a checkpoint but no ``config.json`` (see the module docstring
    for the rules)."""
    from fpo_ref.deep.checkpoint import CHECKPOINT_NAME, CONFIG_NAME, load_checkpoint, read_config_json

    run_dir = Path(run_dir)
    run = requested["run"]
    n_epochs = math.ceil(run["total_steps"] / run["steps_per_epoch"])
    ckpt_path = run_dir / CHECKPOINT_NAME
    if (run_dir / CONFIG_NAME).exists() or ckpt_path.exists():
        diffs = config_differences(read_config_json(run_dir), requested)  # UnreadableRunFile if damaged
        if diffs:
            raise RunMismatch(f"{run_dir} holds a run with another config: " + "; ".join(diffs))
    if not ckpt_path.exists():
        return RunState("fresh", 0, n_epochs, 0)
    ckpt = load_checkpoint(run_dir)
    diffs = config_differences(ckpt["config"], requested)
    if diffs:
        raise RunMismatch(f"{run_dir}: its checkpoint was written with another config: " + "; ".join(diffs))
    done = int(ckpt["epoch"]) + 1
    kind = "complete" if done >= n_epochs else "interrupted"
    return RunState(kind, done, n_epochs, int(ckpt["env_steps"]))


def build_grid(envs: Sequence[str], algos: Sequence[str], seeds: Sequence[int], out: Path | str,
               total_steps: int | None = None, tag: str | None = None,
               train_args: Sequence[str] = ()) -> list[RunSpec]:
    """Every (env, algo, seed), env-major; checks the tag and the pass-through options."""
    if tag is not None and not _TAG.match(tag):
        raise SweepError(f"--tag must be letters, digits, '_', '.' and single inner '-', got {tag!r}")
    if tag is not None and re.search(r"seed\d*$", tag):
        raise SweepError(f"--tag may not end in 'seed<N>' (it would be read as the seed), got {tag!r}")
    for arg in train_args:
        flag = arg.split("=", 1)[0]
        if flag in RESERVED_FLAGS:
            raise SweepError(f"{flag} is set by the sweep itself; it cannot be passed to train")
    if len(set(seeds)) != len(seeds) or len(set(algos)) != len(algos) or len(set(envs)) != len(envs):
        raise SweepError("--envs, --algos and --seeds may not repeat a value")
    out = str(Path(out).resolve())
    return [RunSpec(env, algo, int(seed), out, tag, total_steps, tuple(train_args))
            for env in envs for algo in algos for seed in seeds]


# ---- one run ------------------------------------------------------------------------------------
class RunBusy(RuntimeError):
    """Another process holds the run folder's lock."""


@contextlib.contextmanager
def _run_lock(run_dir: Path, retry_s: float = LOCK_RETRY_S):
    import fcntl

    fh = open(run_dir / LOCK_NAME, "a+b")  # held for the whole block
    try:
        deadline = time.monotonic() + retry_s
        while True:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise RunBusy(f"{run_dir} is being run by another process") from None
                time.sleep(0.1)
        yield fh
    finally:
        fh.close()


def lock_held(run_dir: Path) -> bool:
    """Whether some process holds ``run_dir``'s lock (probes it for an instant)."""
    import fcntl

    path = Path(run_dir) / LOCK_NAME
    if not path.exists():
        return False
    with open(path, "a+b") as fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    return False


#: Run in front of every train process: SIGINT back to its default and unblocked (an ignored or
#: blocked SIGINT survives exec, and Ray's worker threads block it), and on Linux SIGINT when the
#: process that started it dies (``prctl(PR_SET_PDEATHSIG)``, kept across exec); then exec train.
_LAUNCHER = """\
import ctypes, os, signal, sys
signal.signal(signal.SIGINT, signal.SIG_DFL)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
if sys.platform.startswith("linux"):
    ctypes.CDLL(None).prctl(1, int(signal.SIGINT), 0, 0, 0)
    if os.getppid() != int(sys.argv[1]):
        sys.exit(130)
os.execv(sys.executable, [sys.executable, *sys.argv[2:]])
"""


def _child_env() -> dict[str, str]:
    import fpo_ref

    env = dict(os.environ)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        env[name] = "1"
    env["PYTHONUNBUFFERED"] = "1"
    root = str(Path(fpo_ref.__file__).resolve().parents[1])  # so -m finds fpo_ref from the run folder
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH", "")) if p)
    return env


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    """The last ``lines`` lines of a log file ('' when it does not exist)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return ""
    return "\n".join(text.replace("\r", "\n").splitlines()[-lines:])


def _stop_child(proc: subprocess.Popen) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=STOP_GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
    return proc.wait()


def train_command(spec: RunSpec, state: RunState) -> list[str]:
    """The train command line for ``spec`` in ``state`` (resume when interrupted)."""
    args = ["--resume", str(spec.run_dir)] if state.kind == "interrupted" else spec.train_argv()
    return [sys.executable, "-m", TRAIN_MODULE, *args]


def execute_run(spec: RunSpec, requested: dict[str, Any], stop: threading.Event | None = None,
                on_start: Callable[[RunSpec, RunState], None] | None = None,
                sweep_id: str | None = None, poll_s: float = 0.5) -> RunOutcome:
    """Run ``spec`` to completion in a train subprocess, under the run folder's lock.

    The folder is inspected again under the lock (it may have changed since the sweep looked),
    then trained fresh or resumed; afterwards the checkpoint must say the run is complete. The
    train process gets SIGINT, and keeps its last checkpoint, when ``stop`` is set, when
    ``RUN/.sweep.stop`` holds ``sweep_id`` (how a Ray driver stops tasks on other nodes), or when
    the caller is interrupted.
    """
    from fpo_ref.deep.checkpoint import UnreadableRunFile

    run_dir = spec.run_dir
    run_dir.mkdir(parents=True, exist_ok=True)
    log = run_dir / LOG_NAME

    def stop_requested() -> bool:
        if stop is not None and stop.is_set():
            return True
        if sweep_id is None:
            return False
        try:
            return (run_dir / STOP_NAME).read_text(encoding="utf-8") == sweep_id
        except FileNotFoundError:
            return False
    try:
        with _run_lock(run_dir) as lock:
            try:
                state = inspect_run(run_dir, requested)
            except (RunMismatch, UnreadableRunFile) as exc:
                return RunOutcome("failed", None, str(exc))
            if state.kind == "complete":
                return RunOutcome("complete", 0, "already complete")
            if stop_requested():
                return RunOutcome("stopped", None, "stopped by the sweep before it started")
            cmd = train_command(spec, state)
            with log.open("a", encoding="utf-8") as fh:
                fh.write(f"\n=== {time.strftime('%Y-%m-%d %H:%M:%S')} {state.kind} "
                         f"({state.epochs_done}/{state.n_epochs} epochs): {shlex.join(cmd)}\n")
                fh.flush()
                launch = [sys.executable, "-c", _LAUNCHER, str(os.getpid()), *cmd[1:]]
                proc = subprocess.Popen(launch, cwd=run_dir, env=_child_env(), stdin=subprocess.DEVNULL,
                                        stdout=fh, stderr=subprocess.STDOUT, pass_fds=(lock.fileno(),),
                                        start_new_session=True)
                if on_start is not None:
                    on_start(spec, state)
                try:
                    while True:
                        try:
                            rc = proc.wait(timeout=poll_s)
                            break
                        except subprocess.TimeoutExpired:
                            if stop_requested():
                                rc = _stop_child(proc)
                                return RunOutcome("stopped", rc, "stopped by the sweep")
                except BaseException:
                    _stop_child(proc)
                    raise
            if rc != 0:
                return RunOutcome("failed", rc, f"train exited with status {rc}", log_tail(log))
            try:
                after = inspect_run(run_dir, requested)
            except UnreadableRunFile as exc:
                return RunOutcome("failed", rc, f"train exited 0 but {exc}", log_tail(log))
            if after.kind != "complete":
                return RunOutcome("failed", rc, f"train exited 0 but the checkpoint is at epoch "
                                  f"{after.epochs_done} of {after.n_epochs}", log_tail(log))
            return RunOutcome("complete", 0, "finished")
    except RunBusy as exc:
        return RunOutcome("busy", None, str(exc))


# ---- the progress view --------------------------------------------------------------------------
def last_progress(run_dir: Path) -> dict[str, str] | None:
    """The last row of ``run_dir/progress.csv``, or ``None`` when it has none."""
    try:
        with open(Path(run_dir) / "progress.csv", newline="", encoding="utf-8") as fh:
            last = None
            for last in csv.DictReader(fh):  # noqa: B007
                pass
            return last
    except (FileNotFoundError, csv.Error):
        return None


def _fmt(value: str | None) -> str:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return "-"
    return "-" if math.isnan(x) else f"{x:.2f}"


def progress_view(specs: Sequence[RunSpec], states: dict[str, str], total: dict[str, int], title: str,
                  full: bool = True) -> str:
    """The progress table: counts by state, then one line per run (steps, last return and cost);
    with ``full=False`` only the runs that are neither done nor pending."""
    counts: dict[str, int] = {}
    for spec in specs:
        counts[states[spec.name]] = counts.get(states[spec.name], 0) + 1
    order = ("done", "running", "failed", "busy", "queued", "pending", "stopped")
    head = "  ".join(f"{k} {counts[k]}" for k in order if counts.get(k)) or "no runs"
    width = max([len(s.name) for s in specs] + [3])
    lines = [f"[{time.strftime('%H:%M:%S')}] {title}: {head} (of {len(specs)})",
             f"  {'run':<{width}}  {'state':<8} {'steps':>17} {'return':>10} {'cost':>8}"]
    for spec in specs:
        if not full and states[spec.name] in ("done", "pending"):
            continue
        row = last_progress(spec.run_dir)
        steps = f"{row['env_steps'] if row else 0}/{total[spec.name]}"
        lines.append(f"  {spec.name:<{width}}  {states[spec.name]:<8} {steps:>17} "
                     f"{_fmt(row and row.get('ep_return')):>10} {_fmt(row and row.get('ep_cost')):>8}")
    return "\n".join(lines)


# ---- the sweep ----------------------------------------------------------------------------------
class Sweep:
    """A grid with its requested configs; runs it on a backend and prints the progress view."""

    def __init__(self, specs: Sequence[RunSpec], refresh_s: float = 30.0, out=None):
        self.specs = list(specs)
        self.out = sys.stdout if out is None else out
        self.refresh_s = refresh_s
        self.requested = {s.name: requested_config(s) for s in self.specs}
        self.total = {s.name: self._total_steps(self.requested[s.name]) for s in self.specs}
        self.states: dict[str, str] = {}
        self.outcomes: dict[str, RunOutcome] = {}
        self._last_view = 0.0
        self.title = f"sweep {self.specs[0].out}" if self.specs else "sweep"

    @staticmethod
    def _total_steps(cfg: dict[str, Any]) -> int:
        """The final ``env_steps`` of a run, epoch by epoch as train counts them."""
        run = cfg["run"]
        steps = 0
        for _ in range(math.ceil(run["total_steps"] / run["steps_per_epoch"])):
            steps += math.ceil(min(run["steps_per_epoch"], run["total_steps"] - steps) / run["num_envs"]) \
                * run["num_envs"]
        return steps

    def inspect(self) -> list[RunSpec]:
        """Classify every folder (all mismatches in one error); returns the runs still to do."""
        from fpo_ref.deep.checkpoint import UnreadableRunFile

        errors, todo, mismatch = [], [], False
        for spec in self.specs:
            try:
                state = inspect_run(spec.run_dir, self.requested[spec.name])
            except (RunMismatch, UnreadableRunFile) as exc:
                errors.append(str(exc))
                mismatch = mismatch or isinstance(exc, RunMismatch)
                continue
            if state.kind == "complete":
                self.states[spec.name] = "done"
            else:  # a locked run is running in another process (another sweep, or its orphan)
                self.states[spec.name] = "running" if lock_held(spec.run_dir) else "pending"
                todo.append(spec)
        if errors:  # one line per folder, and what to do about a config mismatch
            hint = "\n(use another --out or --tag, or move those folders)" if mismatch else ""
            raise RunMismatch("\n".join(errors) + hint)
        return todo

    def say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def view(self, force: bool = False) -> None:
        """The progress table every ``refresh_s`` seconds (or now, in full, with ``force``); a grid of
        more than :data:`FULL_VIEW_RUNS` runs lists only its running, failed and stopped runs then."""
        now = time.monotonic()
        if force or now - self._last_view >= self.refresh_s:
            self._last_view = now
            full = force or len(self.specs) <= FULL_VIEW_RUNS
            self.say(progress_view(self.specs, self.states, self.total, self.title, full))

    def _started(self, spec: RunSpec, state: RunState) -> None:
        self.states[spec.name] = "running"
        how = "resumed" if state.kind == "interrupted" else "started"
        self.say(f"{how} {spec.name}" + (f" at epoch {state.epochs_done}/{state.n_epochs}"
                                         if state.kind == "interrupted" else ""))

    def _finished(self, spec: RunSpec, outcome: RunOutcome) -> None:
        self.outcomes[spec.name] = outcome
        self.states[spec.name] = {"complete": "done"}.get(outcome.status, outcome.status)
        if outcome.status == "complete":
            self.say(f"done {spec.name} ({outcome.message})")
        elif outcome.status == "failed":
            self.say(f"FAILED {spec.name}: {outcome.message}; log {spec.run_dir / LOG_NAME}"
                     + (f", last lines:\n{_indent(outcome.log_tail)}" if outcome.log_tail else ""))
        elif outcome.status == "busy":
            self.say(f"busy {spec.name}: {outcome.message}")

    def run_local(self, todo: Sequence[RunSpec], jobs: int) -> bool:
        """Run ``todo`` with ``jobs`` worker threads, one train process each; False if interrupted."""
        stop = threading.Event()
        pool = ThreadPoolExecutor(max_workers=max(1, jobs), thread_name_prefix="sweep")
        futures = {pool.submit(execute_run, spec, self.requested[spec.name], stop, self._started): spec
                   for spec in todo}
        pending = set(futures)
        try:
            while pending:
                done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for fut in done:
                    self._finished(futures[fut], fut.result())
                self.view()
            return True
        except KeyboardInterrupt:
            stop.set()
            for fut in pending:
                fut.cancel()
            running = [futures[f].name for f in pending if not f.cancelled()]
            self.say(f"\ninterrupted: stopping {len(running)} run(s) (each keeps its last checkpoint)")
            for fut in pending:
                if not fut.cancelled():
                    self._finished(futures[fut], fut.result())
            return False
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def run_ray(self, todo: Sequence[RunSpec], jobs: int, address: str | None) -> bool:
        """Run ``todo`` as Ray tasks (``num_cpus=1`` each); False if interrupted."""
        import logging

        import ray

        if address is None:
            ray.init(num_cpus=max(1, jobs), include_dashboard=False, logging_level=logging.WARNING)
        else:
            ray.init(address=address, logging_level=logging.WARNING)
        try:
            task = ray.remote(num_cpus=1, max_retries=0)(execute_run)
            sweep_id = uuid.uuid4().hex
            refs = {task.remote(spec, self.requested[spec.name], sweep_id=sweep_id): spec for spec in todo}
            for spec in todo:
                self.states[spec.name] = "queued"
            pending = list(refs)
            try:
                while pending:
                    ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
                    for ref in ready:
                        self._finished(refs[ref], ray.get(ref))
                    for ref in pending:
                        spec = refs[ref]
                        if self.states[spec.name] == "queued" and lock_held(spec.run_dir):
                            self.states[spec.name] = "running"
                            self.say(f"running {spec.name}")
                    self.view()
                return True
            except KeyboardInterrupt:
                self.say(f"\ninterrupted: cancelling {len(pending)} Ray task(s) (each run keeps its last "
                         "checkpoint)")
                for ref in pending:  # a queued task must not start; a running one reads its stop file
                    (refs[ref].run_dir / STOP_NAME).write_text(sweep_id, encoding="utf-8")
                    ray.cancel(ref)
                _, left = ray.wait(pending, num_returns=len(pending), timeout=STOP_GRACE_S + 5)
                for ref in left:
                    ray.cancel(ref, force=True)  # kills the worker; its train process gets SIGINT
                for ref in pending:
                    self.states[refs[ref].name] = "stopped"
                    (refs[ref].run_dir / STOP_NAME).unlink(missing_ok=True)
                return False
        finally:
            if address is None:
                ray.shutdown()

    def report_failures(self) -> None:
        failed = [(n, o) for n, o in self.outcomes.items() if o.status in ("failed", "busy")]
        if failed:
            self.say(f"\n{len(failed)} run(s) not complete:")
            for name, o in failed:
                self.say(f"  {name}: {o.status}: {o.message}")


def _indent(text: str) -> str:
    return "\n".join("    | " + line for line in text.splitlines())


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def build_parser() -> argparse.ArgumentParser:
    from fpo_ref.deep.config import ALGOS, parse_count

    p = argparse.ArgumentParser(
        prog="python -m fpo_ref.deep.sweep",
        description="Run a grid of fpo_ref.deep.train runs (env x algo x seed), skipping complete runs and "
                    "resuming interrupted ones. Train options go after '--'.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--envs", nargs="+", required=True,
                   help="environment ids; 'paper' stands for the paper's 14 tasks (Sec. 5.1, Table 2)")
    p.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS, help="algorithms")
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4], help="seeds (the paper: 5)")
    p.add_argument("--total-steps", type=parse_count, default=None,
                   help="environment steps per run (None: train's default, Table 1's 10M)")
    p.add_argument("--out", type=Path, default=Path("runs"), help="sweep folder DIR")
    p.add_argument("--tag", default=None, help="ablation variant name: folders <algo>-<tag>-seed<N>")
    p.add_argument("--train-args", default="",
                   help="train options for every run, one shell-quoted string (with '=': "
                        "--train-args='--feasibility cvf'), or put them after '--'")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local process pool, or Ray tasks (the ray extra: pip install -e '.[ray]')")
    p.add_argument("--address", default=None, help="Ray cluster address (default: start a local instance)")
    p.add_argument("--jobs", type=int, default=_cpu_count(),
                   help="runs at a time (local backend; the CPUs of a local Ray instance)")
    p.add_argument("--refresh", type=float, default=30.0, help="seconds between progress tables")
    p.add_argument("--status", action="store_true", help="print the progress view once and run nothing")
    return p


def main(argv: Sequence[str] | None = None, out=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    passthrough: list[str] = []
    if "--" in argv:
        cut = argv.index("--")
        argv, passthrough = argv[:cut], argv[cut + 1:]
    args = build_parser().parse_args(argv)
    try:
        envs = list(args.envs)
        if "paper" in envs:
            from fpo_ref.deep.data import PAPER_ENV_IDS

            envs = [e for name in envs for e in (PAPER_ENV_IDS if name == "paper" else [name])]
        if args.jobs < 1:
            raise SweepError(f"--jobs must be at least 1, got {args.jobs}")
        if args.backend != "ray" and args.address is not None:
            raise SweepError("--address needs --backend ray")
        specs = build_grid(envs, args.algos, args.seeds, args.out, args.total_steps, args.tag,
                           [*shlex.split(args.train_args), *passthrough])
        sweep = Sweep(specs, args.refresh, out)
        todo = sweep.inspect()
    except SweepError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.status:
        sweep.view(force=True)
        return 0
    if args.backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            print("error: --backend ray needs Ray: pip install -c constraints.txt -e '.[ray]' in the "
                  "checkout", file=sys.stderr)
            return 2
    skipped = len(specs) - len(todo)
    where = f"{args.jobs} at a time" if args.address is None else f"cluster {args.address}"
    sweep.say(f"{sweep.title}: {len(specs)} runs, {skipped} complete, {len(todo)} to run "
              f"({args.backend} backend, {where})")
    old_term = signal.getsignal(signal.SIGTERM)
    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        if args.backend == "ray":
            finished = sweep.run_ray(todo, args.jobs, args.address)
        else:
            finished = sweep.run_local(todo, args.jobs)
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, old_term)
    sweep.view(force=True)
    if not finished:
        sweep.say("interrupted; run the same command again to continue")
        return 130
    sweep.report_failures()
    return 0 if all(sweep.states[s.name] == "done" for s in specs) else 1


def _raise_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    raise SystemExit(main())

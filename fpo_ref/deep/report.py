"""Summarize the runs of a sweep like the paper's Sec. 5.2: ``python -m fpo_ref.deep.report DIR``.

Reads every run folder under ``DIR`` (any folder holding ``config.json`` and ``progress.csv``, e.g.
``DIR/<env>/<algo>[-<tag>]-seed<N>/`` as ``python -m fpo_ref.deep.sweep`` writes them) and writes
into ``--out`` (default ``DIR/report``):

* ``table.md``, ``table.csv``: Table 2 of the paper (App. C.2): per task and algorithm the average
  episode cost and return over the last 10% of epochs, mean and 95% confidence interval over seeds,
  beside the paper's value where Table 2 has the task and algorithm;
* ``normalized.png``, ``normalized.csv``: Figure 1, every algorithm's cost and return divided by
  PPO's on the same task and averaged over tasks, with 95% intervals;
* ``curves.png``: Figure 2, episode cost and return against environment steps, one row per task,
  mean over seeds with its 95% band (3 seeds or more) or each seed's curve (2 seeds);
* ``diagnostics.png``, ``diagnostics.csv`` (when there are FPO runs): FPO's feasible share, ``β``,
  ``λ_out`` (the released variant) and the share of violating steps per epoch, drawn as the
  curves, and their last-10% means per task and algorithm;
* ``README.md``: what each file is, the command that wrote them, and which runs were used.

A run folder whose ``config.json`` is damaged (truncated, not a run config) or missing beside a
``checkpoint.pt`` is an error naming the file, and nothing is written; ``checkpoint.pt`` itself is
not read.

The rules (also in ``docs/algorithm.md``, "Experiment reports"):

* **Algorithm column.** The run folder's name without ``-seed<N>``: ``fpo``, ``ppo``, ``ppo_lag``, or
  ``<algo>-<tag>`` for a sweep's ``--tag`` variant (e.g. ``fpo-cvf``), which is never compared with
  the paper's values. Task and seed come from ``config.json``.
* **Final score of a run** (:func:`fpo_ref.analysis.stats.final_score`, imported here). ``n`` = the
  number of epochs in ``progress.csv``; the last ``k = max(1, ceil(0.1 * n))`` epochs are the "last
  10%"; the score is the unweighted mean over those of them in which at least one episode finished
  (``episodes > 0``) of the per-epoch mean episode cost (``ep_cost``) and return (``ep_return``). A
  run without a finished episode in its last ``k`` epochs has no score and is listed as such.
* **Runs used.** Only complete runs (as many epochs as ``ceil(total_steps / steps_per_epoch)``) unless
  ``--include-incomplete``; the others are listed in the README.
* **Interval over seeds** (:func:`mean_ci`). Mean ``m`` of the ``n`` per-seed scores and the Student t
  half-width ``t_{0.975, n-1} s / sqrt(n)`` with the sample standard deviation ``s`` (``ddof=1``);
  with ``n = 1`` there is no interval and the table says ``n=1``.
* **Normalization** (:func:`normalize`, Figure 1). On every task that has PPO runs, an algorithm's
  seed-mean cost (return) is divided by PPO's seed-mean cost (return) on that task; the ratios are
  averaged over tasks, and the interval is the Student t interval over tasks (none with one task).
  Where PPO's mean cost (return) on a task is not positive the ratio is undefined or flips sign, so
  that task is left out of the cost (return) average for every algorithm and is listed.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import shlex
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fpo_ref.analysis.stats import LAST_SHARE, LEVEL, final_score, t_interval

__all__ = [
    "BASELINE",
    "Cell",
    "NormalizedPoint",
    "Run",
    "final_score",
    "load_runs",
    "main",
    "mean_ci",
    "normalize",
    "summarize",
]

#: The algorithm Figure 1 normalizes by.
BASELINE = "ppo"
_ALGO_ORDER = ("fpo", "ppo", "ppo_lag")
_SEED = re.compile(r"^(?P<label>.+)-seed(?P<seed>\d+)$")
#: FPO's per-epoch diagnostics of progress.csv that the report draws (train.CSV_FIELDS).
DIAGNOSTICS = ("feasible_share", "beta", "lam_out", "violating_share")


class ReportError(ValueError):
    """Nothing to report, or runs that cannot be told apart (the message says which)."""


@dataclass(frozen=True)
class Run:
    """One run folder: its identity and the per-epoch columns the report uses."""

    path: Path
    env: str
    label: str
    """The algorithm column: the folder name without ``-seed<N>`` (``algo`` or ``algo-tag``)."""
    algo: str
    seed: int
    planned_epochs: int
    env_steps: np.ndarray
    episodes: np.ndarray
    ep_cost: np.ndarray
    ep_return: np.ndarray
    diagnostics: dict = field(default_factory=dict, compare=False)
    """FPO's per-epoch :data:`DIAGNOSTICS` columns (NaN where a run does not log one)."""
    columns: dict = field(default_factory=dict, compare=False)
    """Every column of ``progress.csv`` by name, as floats (NaN where a cell is empty or not a number)."""

    def column(self, name: str) -> np.ndarray:
        """The per-epoch column ``name`` of ``progress.csv``; all NaN where the run does not log it."""
        if not isinstance(name, str):
            raise TypeError(f"name must be a column name (str), got {type(name).__name__}")
        found = self.columns.get(name)
        return np.full(len(self.env_steps), np.nan) if found is None else found

    @property
    def complete(self) -> bool:
        return len(self.env_steps) >= self.planned_epochs


@dataclass(frozen=True)
class Cell:
    """One (task, algorithm) cell of the table: mean and 95% half-width over seeds."""

    env: str
    label: str
    seeds: tuple[int, ...]
    cost: tuple[float, float]
    """``(mean, half-width)``; the half-width is NaN for one seed."""
    ret: tuple[float, float]
    last_epochs: tuple[int, ...]
    """``k`` of each seed's run (the number of epochs averaged)."""


@dataclass(frozen=True)
class NormalizedPoint:
    """One algorithm's point in Figure 1: normalized cost and return, averaged over tasks."""

    label: str
    cost: tuple[float, float]
    ret: tuple[float, float]
    cost_tasks: tuple[str, ...]
    ret_tasks: tuple[str, ...]


# ---- statistics ----------------------------------------------------------------------------------
def mean_ci(values: Iterable[float], level: float = LEVEL) -> tuple[float, float]:
    """Mean and Student t half-width ``t_{(1+level)/2, n-1} s / sqrt(n)`` (``s`` with ``ddof=1``):
    :func:`fpo_ref.analysis.stats.t_interval`.

    The half-width is NaN for ``n = 1``; both are NaN for ``n = 0``.

    >>> m, h = mean_ci([1.0, 2.0, 3.0])
    >>> m, round(h, 6)   # t_{0.975, 2} = 4.302653, s = 1
    (2.0, 2.484138)
    """
    return t_interval(values, level)


# ---- loading ------------------------------------------------------------------------------------
def _column(rows: list[dict[str, str]], name: str) -> np.ndarray:
    def num(text: str) -> float:
        try:
            return float(text)
        except (TypeError, ValueError):
            return float("nan")

    return np.array([num(r.get(name, "")) for r in rows], dtype=np.float64)


#: The ``run`` options of ``config.json`` that the report reads (a run folder written by another
#: program, e.g. OmniSafe's side of a comparison, need have no others).
RUN_KEYS = {"env": str, "algo": str, "seed": int, "total_steps": int, "steps_per_epoch": int}


def load_run(path: Path) -> Run:
    """The run in folder ``path`` (``config.json`` and ``progress.csv``); ``UnreadableRunFile`` naming
    ``config.json`` when it is damaged or lacks one of :data:`RUN_KEYS`."""
    from fpo_ref.deep.checkpoint import CONFIG_NAME, UnreadableRunFile, read_config_json

    run = read_config_json(path)["run"]
    for key, kind in RUN_KEYS.items():
        value = run.get(key)
        wrong_kind = not isinstance(value, kind) or isinstance(value, bool)
        if wrong_kind or (key in ("total_steps", "steps_per_epoch") and value <= 0):
            raise UnreadableRunFile(f"{path / CONFIG_NAME} is not a run config (run.{key} is {value!r})")
    with open(path / "progress.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    m = _SEED.match(path.name)
    label = m["label"] if m else run["algo"]
    return Run(path=path, env=run["env"], label=label, algo=run["algo"], seed=int(run["seed"]),
               planned_epochs=math.ceil(run["total_steps"] / run["steps_per_epoch"]),
               env_steps=_column(rows, "env_steps"), episodes=_column(rows, "episodes"),
               ep_cost=_column(rows, "ep_cost"), ep_return=_column(rows, "ep_return"),
               diagnostics={name: _column(rows, name) for name in DIAGNOSTICS},
               columns={name: _column(rows, name) for name in (rows[0] if rows else {}) if name is not None})


def load_runs(root: Path) -> list[Run]:
    """Every run folder under ``root`` (a folder with ``config.json`` and ``progress.csv``); two folders
    with one (task, algorithm, seed) are an error, and so is a folder with a checkpoint but no
    ``config.json`` (``UnreadableRunFile``). ``checkpoint.pt`` is not read: the report's numbers
    come from ``progress.csv``."""
    from fpo_ref.deep.checkpoint import CHECKPOINT_NAME, CONFIG_NAME, UnreadableRunFile

    root = Path(root)
    for ckpt in sorted(root.rglob(CHECKPOINT_NAME)):
        if not (ckpt.parent / CONFIG_NAME).exists():
            raise UnreadableRunFile(f"{ckpt.parent} has a checkpoint but no {CONFIG_NAME}")
    runs = [load_run(p.parent) for p in sorted(root.rglob("progress.csv"))
            if (p.parent / CONFIG_NAME).exists()]
    seen: dict[tuple[str, str, int], Path] = {}
    for run in runs:
        key = (run.env, run.label, run.seed)
        if key in seen:
            raise ReportError(f"two runs of {run.env} / {run.label} / seed {run.seed}: {seen[key]} and "
                              f"{run.path}; report on a folder that holds one of them")
        seen[key] = run.path
    return runs


# ---- tables -------------------------------------------------------------------------------------
def _task_order(envs: Iterable[str]) -> list[str]:
    from fpo_ref.deep.data import PAPER_ENV_IDS

    envs = set(envs)
    return [e for e in PAPER_ENV_IDS if e in envs] + sorted(envs - set(PAPER_ENV_IDS))


def _label_order(labels: Iterable[str]) -> list[str]:
    labels = set(labels)
    return [a for a in _ALGO_ORDER if a in labels] + sorted(labels - set(_ALGO_ORDER))


def summarize(runs: Sequence[Run]) -> list[Cell]:
    """One :class:`Cell` per (task, algorithm) with at least one scored run, in the paper's task order."""
    groups: dict[tuple[str, str], list[tuple[int, float, float, int]]] = {}
    for run in runs:
        cost, ret, k = final_score(run.ep_cost, run.ep_return, run.episodes)
        if math.isfinite(cost):
            groups.setdefault((run.env, run.label), []).append((run.seed, cost, ret, k))
    cells = []
    for env in _task_order(e for e, _ in groups):
        for label in _label_order(lab for e, lab in groups if e == env):
            if (env, label) not in groups:
                continue
            rows = sorted(groups[(env, label)])
            cells.append(Cell(env, label, tuple(r[0] for r in rows), mean_ci(r[1] for r in rows),
                              mean_ci(r[2] for r in rows), tuple(r[3] for r in rows)))
    return cells


def normalize(cells: Sequence[Cell], baseline: str = BASELINE) -> tuple[list[NormalizedPoint], dict]:
    """Figure 1: per algorithm, the task average of ``mean(algo) / mean(baseline)`` and its interval.

    Returns the points and ``{"cost": [...], "return": [...]}``, the tasks left out of each average
    because the baseline's mean there is not positive (tasks without baseline runs are left out of
    both and are not listed).
    """
    base = {c.env: c for c in cells if c.label == baseline}
    left_out = {"cost": sorted(e for e, c in base.items() if not c.cost[0] > 0),
                "return": sorted(e for e, c in base.items() if not c.ret[0] > 0)}
    points = []
    for label in _label_order(c.label for c in cells):
        mine = [c for c in cells if c.label == label and c.env in base]
        cost = {c.env: c.cost[0] / base[c.env].cost[0] for c in mine if c.env not in left_out["cost"]}
        ret = {c.env: c.ret[0] / base[c.env].ret[0] for c in mine if c.env not in left_out["return"]}
        if cost or ret:
            points.append(NormalizedPoint(label, mean_ci(cost.values()), mean_ci(ret.values()),
                                          tuple(cost), tuple(ret)))
    return points, left_out


def _pm(mean: float, half: float, n: int, digits: int = 2) -> str:
    if not math.isfinite(mean):
        return "-"
    if n == 1:
        return f"{mean:.{digits}f} (n=1)"
    return f"{mean:.{digits}f} ± {half:.{digits}f}"


def _paper(env: str, label: str):
    from fpo_ref.deep.data import paper_value

    return paper_value(env, label)


def table_markdown(cells: Sequence[Cell]) -> str:
    lines = ["| task | algorithm | seeds | episode cost | paper cost | episode return | paper return |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for c in cells:
        p = _paper(c.env, c.label)
        pc = f"{p.cost_mean:.2f} ± {p.cost_spread:.2f}" if p else ""
        pr = f"{p.return_mean:.2f} ± {p.return_spread:.2f}" if p else ""
        n = len(c.seeds)
        lines.append(f"| {c.env} | {c.label} | {n} | {_pm(*c.cost, n)} | {pc} | {_pm(*c.ret, n)} | {pr} |")
    return "\n".join(lines) + "\n"


CSV_COLUMNS = ("env_id", "algorithm", "n_seeds", "seeds", "last_epochs", "cost_mean", "cost_ci95",
               "return_mean", "return_ci95", "paper_algorithm", "paper_cost_mean", "paper_cost_spread",
               "paper_return_mean", "paper_return_spread")


def table_csv(cells: Sequence[Cell]) -> str:
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for c in cells:
        p = _paper(c.env, c.label)
        paper = [p.algorithm, p.cost_mean, p.cost_spread, p.return_mean, p.return_spread] if p else [""] * 5
        w.writerow([c.env, c.label, len(c.seeds), " ".join(map(str, c.seeds)),
                    " ".join(map(str, c.last_epochs)), repr(c.cost[0]), repr(c.cost[1]), repr(c.ret[0]),
                    repr(c.ret[1]), *paper])
    return buf.getvalue()


def normalized_csv(points: Sequence[NormalizedPoint]) -> str:
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(("algorithm", "cost_mean", "cost_ci95", "cost_n_tasks", "return_mean", "return_ci95",
                "return_n_tasks"))
    for p in points:
        w.writerow([p.label, repr(p.cost[0]), repr(p.cost[1]), len(p.cost_tasks), repr(p.ret[0]),
                    repr(p.ret[1]), len(p.ret_tasks)])
    return buf.getvalue()


# ---- figures ------------------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_normalized(points: Sequence[NormalizedPoint], path: Path) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    for i, p in enumerate(points):
        err = [[0.0 if not math.isfinite(h) else h] for h in (p.cost[1], p.ret[1])]
        ax.errorbar(p.cost[0], p.ret[0], xerr=err[0], yerr=err[1], fmt="o", capsize=3, color=f"C{i}",
                    label=f"{p.label} ({len(p.cost_tasks)} / {len(p.ret_tasks)} tasks)")
    ax.axvline(1.0, color="0.8", lw=0.8, zorder=0)
    ax.axhline(1.0, color="0.8", lw=0.8, zorder=0)
    ax.set_xlabel(f"normalized episode cost (÷ {BASELINE.upper()})")
    ax.set_ylabel(f"normalized episode return (÷ {BASELINE.upper()})")
    n_tasks = max([len(p.cost_tasks) for p in points] + [len(p.ret_tasks) for p in points] + [0])
    ax.set_title(f"Cost-return averaged over {n_tasks} task(s); bars: 95% CI over tasks"
                 + (" (none for one task)" if n_tasks == 1 else ""), fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def curve_band(runs: Sequence[Run], column: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, mean and 95% half-width over seeds of ``column`` per epoch (epochs all seeds have;
    NaN epochs of a seed are left out of that epoch's statistics)."""
    n = min(len(r.env_steps) for r in runs)
    data = np.array([getattr(r, column)[:n] for r in runs])
    mean = np.full(n, np.nan)
    half = np.full(n, np.nan)
    for t in range(n):
        vals = data[:, t][np.isfinite(data[:, t])]
        if vals.size:
            mean[t], half[t] = mean_ci(vals)
    return runs[0].env_steps[:n], mean, half


#: Fewest seeds for which the figures draw a 95% band. With two seeds the Student t half-width is
#: t_{0.975, 1} = 12.71 standard errors, a band far wider than the two curves' own spread; the
#: figures then draw each seed (thin) beside the mean instead.
MIN_SEEDS_FOR_BAND = 3


def plot_group(ax, steps: np.ndarray, data: np.ndarray, color: str, label: str) -> None:
    """The mean over seeds of ``data`` (``(seeds, epochs)``; NaN left out per epoch) on ``ax``, with
    its 95% band for :data:`MIN_SEEDS_FOR_BAND` seeds or more, and each seed's own curve below that."""
    n = data.shape[1]
    mean, half = np.full(n, np.nan), np.full(n, np.nan)
    for t in range(n):
        vals = data[:, t][np.isfinite(data[:, t])]
        if vals.size:
            mean[t], half[t] = mean_ci(vals)
    ax.plot(steps, mean, color=color, lw=1.2, label=f"{label} (n={data.shape[0]})")
    if data.shape[0] >= MIN_SEEDS_FOR_BAND:
        ax.fill_between(steps, mean - np.nan_to_num(half), mean + np.nan_to_num(half), color=color,
                        alpha=0.2, lw=0)
    elif data.shape[0] > 1:
        for seed_curve in data:
            ax.plot(steps, seed_curve, color=color, lw=0.5, alpha=0.45)


_FIGURE_RULE = (f"mean over seeds, 95% band with {MIN_SEEDS_FOR_BAND} seeds or more, each seed's curve "
                "(thin) with two")


def plot_curves(runs: Sequence[Run], path: Path) -> None:
    plt = _pyplot()
    envs = _task_order(r.env for r in runs)
    labels = _label_order(r.label for r in runs)
    fig, axes = plt.subplots(len(envs), 2, figsize=(10, 2.7 * len(envs)), squeeze=False)
    for row, env in enumerate(envs):
        for i, label in enumerate(labels):
            group = [r for r in runs if r.env == env and r.label == label and len(r.env_steps)]
            if not group:
                continue
            n = min(len(r.env_steps) for r in group)
            for col, column in enumerate(("ep_cost", "ep_return")):
                data = np.array([getattr(r, column)[:n] for r in group])
                plot_group(axes[row, col], group[0].env_steps[:n], data, f"C{i}", label)
        for col, name in enumerate(("episode cost", "episode return")):
            ax = axes[row, col]
            ax.set_title(f"{env}: {name}", fontsize=9)
            ax.set_xlabel("environment steps")
        axes[row, 0].legend(fontsize=7)
    fig.suptitle(f"{_FIGURE_RULE[0].upper()}{_FIGURE_RULE[1:]} (no smoothing)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _last_mean(values: np.ndarray) -> float:
    """Mean of the finite values among the last ``max(1, ceil(0.1 n))`` of ``n`` epochs."""
    tail = values[-max(1, math.ceil(LAST_SHARE * len(values))):]
    tail = tail[np.isfinite(tail)]
    return float(tail.mean()) if tail.size else float("nan")


def diagnostics_csv(runs: Sequence[Run]) -> str:
    """Per task and FPO algorithm column: the last-10% mean of each diagnostic, mean ± 95% over seeds."""
    lines = ["env,label,seeds," + ",".join(f"{d},{d}_ci95" for d in DIAGNOSTICS)]
    for env in _task_order(r.env for r in runs):
        for label in _label_order(r.label for r in runs):
            group = [r for r in runs if r.env == env and r.label == label and r.algo == "fpo"]
            if not group:
                continue
            cols = []
            for name in DIAGNOSTICS:
                vals = [v for v in (_last_mean(r.diagnostics[name]) for r in group) if math.isfinite(v)]
                m, h = mean_ci(vals) if vals else (float("nan"), float("nan"))
                cols += [f"{m:.6g}", f"{h:.6g}"]
            lines.append(f"{env},{label},{len(group)}," + ",".join(cols))
    return "\n".join(lines) + "\n"


def plot_diagnostics(runs: Sequence[Run], path: Path) -> None:
    """FPO's diagnostics per epoch: one row per task, one column per :data:`DIAGNOSTICS` entry."""
    plt = _pyplot()
    fpo = [r for r in runs if r.algo == "fpo" and len(r.env_steps)]
    envs = _task_order(r.env for r in fpo)
    labels = _label_order(r.label for r in fpo)
    fig, axes = plt.subplots(len(envs), len(DIAGNOSTICS), figsize=(15, 2.7 * len(envs)), squeeze=False)
    for row, env in enumerate(envs):
        for i, label in enumerate(labels):
            group = [r for r in fpo if r.env == env and r.label == label]
            if not group:
                continue
            n = min(len(r.env_steps) for r in group)
            for col, name in enumerate(DIAGNOSTICS):
                data = np.array([r.diagnostics[name][:n] for r in group])
                if not np.isfinite(data).any():
                    continue
                plot_group(axes[row, col], group[0].env_steps[:n], data, f"C{i}", label)
        for col, name in enumerate(DIAGNOSTICS):
            axes[row, col].set_title(f"{env}: {name}", fontsize=9)
            axes[row, col].set_xlabel("environment steps")
        axes[row, 0].legend(fontsize=7)
    fig.suptitle(f"FPO diagnostics: {_FIGURE_RULE} (no smoothing)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---- the command --------------------------------------------------------------------------------
def _readme(root: Path, command: str, used: Sequence[Run], skipped: Sequence[tuple[Run, str]],
            left_out: dict, cells: Sequence[Cell]) -> str:
    lines = [
        f"# Report on `{root}`", "",
        f"Written by `{command}` (`fpo_ref.deep.report`).", "",
        "| file | what it is |", "|---|---|",
        "| `table.md`, `table.csv` | Table 2 of the paper: per task and algorithm the average episode cost "
        "and return over the last 10% of epochs, mean ± 95% confidence interval over seeds (Student t; "
        "`n=1`: one seed, no interval), beside the paper's Table 2 value (10M steps, 5 seeds; the paper "
        "does not say what its ± is) where the paper has the task and algorithm |",
        "| `normalized.png`, `normalized.csv` | Figure 1: each algorithm's seed-mean cost and return divided "
        f"by {BASELINE.upper()}'s on the same task, averaged over tasks, 95% interval over tasks |",
        "| `curves.png` | Figure 2: episode cost and return per epoch against environment steps, "
        f"{_FIGURE_RULE}, one row per task |",
        "| `diagnostics.png`, `diagnostics.csv` | FPO only: feasible share, beta, lam_out (released variant) "
        f"and share of violating steps per epoch ({_FIGURE_RULE}), and their last-10% means "
        "(mean ± 95% over seeds) |", "",
        "Rules: `n` epochs in a run's `progress.csv`, the last `k = max(1, ceil(0.1 n))` of them, the mean "
        "over those with at least one finished episode of the per-epoch mean episode cost and return "
        "(see `docs/algorithm.md`, \"Experiment reports\").", "",
        f"Runs used: {len(used)} in {len(cells)} (task, algorithm) cells.",
    ]
    if skipped:
        lines += ["", "Runs left out:", ""] + [f"- `{r.path}`: {why}" for r, why in skipped]
    for what in ("cost", "return"):
        if left_out[what]:
            lines += ["", f"Left out of the normalized {what} because {BASELINE.upper()}'s mean {what} there "
                      f"is not positive: {', '.join(left_out[what])}."]
    return "\n".join(lines) + "\n"


def write_report(root: Path, out: Path, include_incomplete: bool = False, command: str | None = None) -> dict:
    """Write every output file into ``out``; returns what was used and left out."""
    runs = load_runs(root)
    if not runs:
        raise ReportError(f"no run folders (config.json and progress.csv) under {root}")
    used, skipped = [], []
    for run in runs:
        if not run.complete and not include_incomplete:
            skipped.append((run, f"incomplete ({len(run.env_steps)} of {run.planned_epochs} epochs)"))
        elif not math.isfinite(final_score(run.ep_cost, run.ep_return, run.episodes)[0]):
            skipped.append((run, "no episode finished in its last 10% of epochs"))
        else:
            used.append(run)
    if not used:
        raise ReportError(f"no complete run with finished episodes under {root} (--include-incomplete "
                          "reports runs still in progress)")
    cells = summarize(used)
    points, left_out = normalize(cells)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table_markdown(cells), encoding="utf-8")
    (out / "table.csv").write_text(table_csv(cells), encoding="utf-8")
    (out / "normalized.csv").write_text(normalized_csv(points), encoding="utf-8")
    plot_normalized(points, out / "normalized.png")
    plot_curves(used, out / "curves.png")
    if any(r.algo == "fpo" for r in used):
        (out / "diagnostics.csv").write_text(diagnostics_csv(used), encoding="utf-8")
        plot_diagnostics(used, out / "diagnostics.png")
    command = command or shlex.join(["python", "-m", "fpo_ref.deep.report", str(root), "--out", str(out)])
    (out / "README.md").write_text(_readme(root, command, used, skipped, left_out, cells), encoding="utf-8")
    return {"cells": cells, "points": points, "left_out": left_out, "used": used, "skipped": skipped}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m fpo_ref.deep.report", description=__doc__.split("\n")[0],
        epilog="The paper's Table 2 with verdicts, and Figure 6, from several data folders: "
               "python -m fpo_ref.analysis table2 [--out DIR] SOURCE_DIR... "
               "(see python -m fpo_ref.analysis table2 --help).")
    p.add_argument("dir", type=Path, help="sweep folder (searched recursively for run folders)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default DIR/report)")
    p.add_argument("--include-incomplete", action="store_true",
                   help="also use runs that have not reached their last epoch")
    args = p.parse_args(argv)
    out = args.out if args.out is not None else args.dir / "report"
    command = shlex.join(["python", "-m", "fpo_ref.deep.report", *(sys.argv[1:] if argv is None else argv)])
    from fpo_ref.deep.checkpoint import UnreadableRunFile

    try:
        res = write_report(args.dir, out, args.include_incomplete, command)
    except (ReportError, FileNotFoundError, UnreadableRunFile) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table_markdown(res["cells"]), end="")
    for run, why in res["skipped"]:
        print(f"left out {run.path}: {why}")
    print(f"report written to {out}")
    return 0


#: Deprecated spellings, kept for scripts written against them: :class:`NormalizedPoint`,
#: :func:`normalize`, :func:`summarize`, :func:`normalized_csv`, :func:`plot_normalized`.
NormalisedPoint, normalise, summarise = NormalizedPoint, normalize, summarize
normalised_csv, plot_normalised = normalized_csv, plot_normalized


if __name__ == "__main__":
    raise SystemExit(main())

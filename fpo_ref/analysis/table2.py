"""Our Table 2 beside the paper's, with verdicts, and curves like its Figure 6, from run folders.

    python -m fpo_ref.analysis table2 --out results/table2 results/full_budget/data results/table2/data

reads every run folder (``config.json`` and ``progress.csv``) under the SOURCE folders and writes into
``--out``:

* ``table.md``, ``table.csv``: per task of the paper's Table 2 (App. C.2; all 14, in its order) and
  column, the seeds used, the last-10% episode cost and return as mean ± sample standard deviation
  over seeds (the CSV adds the Student t 95% half-width), the paper's cell it is judged against, and
  the verdict of :mod:`fpo_ref.analysis.verdict`; cells without runs are shown as ``—``;
* ``curves.png``: Figure 6, episode cost and return per epoch against environment steps for all 14
  tasks, one pair of panels per task, each column's mean over seeds (thick) and each seed (thin), the
  paper's Table 2 values as markers with their ± at the end of the curves; cost axes start at 0.

Where a run used has an ``evaluation.json`` (``python -m fpo_ref.deep.evaluate DIR --write``: episodes
with the Gaussian's mean action and with sampled actions, from its final checkpoint), ``table.md``
adds a table of those evaluations per cell, mean ± sample std over the seeds evaluated, and
``table.csv`` the same in its ``eval_*`` columns; the paper reports training episodes only, so these
are not judged. Nothing else in ``--out`` is touched.

With ``--readme FILE`` the command also writes the table's excerpt (:func:`table_excerpt`: the cells
with runs, a line each) between the lines ``<!-- table2:start -->`` and ``<!-- table2:end -->`` of
FILE (the repository's README.md), leaving the rest of FILE as it is.

**Columns.** A run's column is its folder's name without ``-seed<N>`` (``fpo``, ``ppo_lag``,
``fpo-released``), except that an ``fpo-released`` folder whose ``config.json`` is not the complete
release (``fpo.standardize_recovery`` true and ``baseline.baseline_conventions`` ``"omnisafe"``;
runs written before those options lack them) is the column ``fpo-released-switches``: the release's
switches on our conventions. Folders of other names are not Table 2 columns; they are counted and
named in ``table.md``.

**Runs used.** Only complete runs (as many epochs as ``ceil(total_steps / steps_per_epoch)``) that
have a last-10% score (:func:`fpo_ref.analysis.stats.final_score`). The others are left out of every
number and figure and counted per cell (``+k incomplete``). One (task, column, seed) in two folders,
and one cell with runs of different ``total_steps``, are errors.
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fpo_ref.analysis.stats import SeedSummary, summarize_seeds
from fpo_ref.analysis.verdict import MIN_SEEDS, CellVerdict, judge

if TYPE_CHECKING:
    from fpo_ref.deep.data import PaperCell

__all__ = ["COLUMNS", "README_END", "README_START", "Table2", "Table2Cell", "column_of", "curves_figure",
           "is_complete_release", "load_table2", "plot_curves", "replace_readme_block", "score_runs",
           "table_csv", "table_excerpt", "table_markdown", "write_table2"]

#: The Table 2 columns, in the table's order, and what each is.
COLUMNS: dict[str, str] = {
    "fpo": "FPO as the paper prints it",
    "ppo_lag": "PPO-Lagrangian with OmniSafe 0.5.0's update conventions",
    "fpo-released": "the complete release (--variant released, its conventions included)",
    "fpo-released-switches": "the release's switches on our conventions",
}
#: Columns shown for every task, with ``—`` where there are no runs; the others only where they have runs.
ALWAYS_SHOWN = ("fpo", "ppo_lag", "fpo-released")
#: The paper's algorithm (fpo-ref's name) each column is judged against.
PAPER_ALGO = {"fpo": "fpo", "ppo_lag": "ppo_lag", "fpo-released": "fpo", "fpo-released-switches": "fpo"}
#: The budget of every run of the paper's Table 2 (App. C.2: 10M environment steps).
PAPER_STEPS = 10_000_000
DASH = "—"


def is_complete_release(config: dict) -> bool:
    """Whether a run's ``config.json`` (parsed) is the complete release rather than its switches alone."""
    fpo, baseline = config.get("fpo", {}), config.get("baseline", {})
    return fpo.get("standardize_recovery") is True and baseline.get("baseline_conventions") == "omnisafe"


def column_of(label: str, config: dict) -> str:
    """The Table 2 column of a run folder labelled ``label`` (its name without ``-seed<N>``)."""
    if label == "fpo-released" and not is_complete_release(config):
        return "fpo-released-switches"
    return label


@dataclass(frozen=True)
class Table2Cell:
    """One (task, column) cell: the complete runs' scores over seeds and the verdict on them."""

    env: str
    column: str
    seeds: tuple[int, ...]
    """Seeds of the runs used."""
    incomplete_seeds: tuple[int, ...]
    unscored_seeds: tuple[int, ...]
    """Complete runs without a finished episode in their last 10% of epochs (left out)."""
    last_epochs: tuple[int, ...]
    """``k`` of each seed used (the number of epochs averaged)."""
    total_steps: int | None
    cost: SeedSummary | None
    ret: SeedSummary | None
    paper: PaperCell | None
    """The paper's cell (:class:`fpo_ref.deep.data.PaperCell`) this column is judged against."""
    verdict: CellVerdict | None
    seed_scores: tuple[tuple[int, float, float], ...] = field(default=(), compare=False)
    """``(seed, cost, return)`` of each run used."""
    evaluated_seeds: tuple[int, ...] = ()
    """Seeds of the runs used that have an ``evaluation.json``."""
    evaluation: dict = field(default_factory=dict, compare=False)
    """``mode -> (cost, return)`` :class:`SeedSummary` over ``evaluated_seeds``, for the modes
    ``deterministic`` (the mean action) and ``stochastic`` (sampled actions)."""


@dataclass(frozen=True)
class Table2:
    """The table, the runs of its figure, and what was left out."""

    cells: tuple[Table2Cell, ...]
    runs: dict = field(compare=False)
    """``(env, column) -> [Run, ...]``: the complete scored runs of each cell."""
    other_labels: dict = field(compare=False)
    """``label -> number of run folders`` that are not Table 2 columns."""
    sources: tuple[Path, ...]


#: What ``evaluate --write`` leaves in a run folder.
EVALUATION_FILE = "evaluation.json"
EVAL_MODES = ("deterministic", "stochastic")


def _evaluations(runs: Sequence) -> tuple[tuple[int, ...], dict]:
    """The seeds of ``runs`` with an evaluation file, and per mode the (cost, return) summaries."""
    import json

    from fpo_ref.deep.report import ReportError

    seeds, values = [], {m: ([], []) for m in EVAL_MODES}
    for run in runs:
        path = run.path / EVALUATION_FILE
        if not path.exists():
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            rows = {m: (float(data[m]["cost_mean"]), float(data[m]["return_mean"])) for m in EVAL_MODES}
        except (ValueError, KeyError, TypeError) as exc:
            raise ReportError(f"{path}: not an evaluation file ({exc})") from None
        seeds.append(run.seed)
        for m, (cost, ret) in rows.items():
            values[m][0].append(cost)
            values[m][1].append(ret)
    if not seeds:
        return (), {}
    return tuple(seeds), {m: (summarize_seeds(c), summarize_seeds(r)) for m, (c, r) in values.items()}


def _verdict_word(v: CellVerdict) -> str:
    word = {True: "yes", False: "no", None: "open"}[v.reproduces]
    return f"{word} (provisional)" if v.provisional else word


def score_runs(runs: Sequence) -> tuple[list, list[tuple[int, float, float, int]], list[int], list[int]]:
    """``runs`` (report ``Run`` objects) sorted by seed into those used, their ``(seed, cost, return,
    k)`` last-10% scores (:func:`fpo_ref.analysis.stats.final_score`), and the seeds left out: incomplete
    runs, and complete ones without a finished episode in their last ``k`` epochs (unscored)."""
    from fpo_ref.analysis.stats import final_score

    used, scores, incomplete, unscored = [], [], [], []
    for run in sorted(runs, key=lambda r: r.seed):
        if not run.complete:
            incomplete.append(run.seed)
            continue
        cost, ret, k = final_score(run.ep_cost, run.ep_return, run.episodes)
        if not math.isfinite(cost):
            unscored.append(run.seed)
            continue
        used.append(run)
        scores.append((run.seed, cost, ret, k))
    return used, scores, incomplete, unscored


def load_table2(sources: Sequence[Path]) -> Table2:
    """Every run under ``sources``, sorted into Table 2's cells and judged."""
    from fpo_ref.deep.checkpoint import read_config_json
    from fpo_ref.deep.data import PAPER_ENV_IDS, paper_value
    from fpo_ref.deep.report import ReportError, load_runs

    if not sources:
        raise ValueError("sources must name at least one data folder")
    for src in sources:
        if not Path(src).is_dir():
            raise ReportError(f"source {src} is not a folder")
    seen: dict[tuple[str, str, int], Path] = {}
    groups: dict[tuple[str, str], list] = {}
    other: dict[str, int] = {}
    total_steps: dict[Path, int] = {}
    for src in sources:
        for run in load_runs(Path(src)):
            config = read_config_json(run.path)
            total_steps[run.path] = int(config["run"]["total_steps"])
            column = column_of(run.label, config)
            if column not in COLUMNS:
                other[column] = other.get(column, 0) + 1
                continue
            key = (run.env, column, run.seed)
            if key in seen:
                raise ReportError(f"two runs of {run.env} / {column} / seed {run.seed}: {seen[key]} and "
                                  f"{run.path}")
            seen[key] = run.path
            groups.setdefault((run.env, column), []).append(run)

    lag_summary: dict[str, tuple[SeedSummary, SeedSummary]] = {}
    prepared = {}
    for (env, column), runs in groups.items():
        used, scores, incomplete, unscored = score_runs(runs)
        steps = {total_steps[r.path] for r in used}
        if len(steps) > 1:
            raise ReportError(f"{env} / {column} mixes runs of total_steps {sorted(steps)}")
        summary = None
        if scores:
            summary = (summarize_seeds(s[1] for s in scores), summarize_seeds(s[2] for s in scores))
            if column == "ppo_lag":
                lag_summary[env] = summary
        prepared[(env, column)] = (used, scores, tuple(incomplete), tuple(unscored),
                                   steps.pop() if steps else None, summary)

    envs = list(PAPER_ENV_IDS) + sorted({e for e, _ in groups} - set(PAPER_ENV_IDS))
    cells, cell_runs = [], {}
    for env in envs:
        paper_lag = paper_value(env, "ppo_lag")
        for column in COLUMNS:
            if column not in ALWAYS_SHOWN and (env, column) not in prepared:
                continue
            used, scores, incomplete, unscored, steps, summary = prepared.get(
                (env, column), ([], [], (), (), None, None))
            paper = paper_value(env, PAPER_ALGO[column])
            verdict = None
            if summary is not None and paper is not None:
                lag = lag_summary.get(env)
                verdict = judge(summary[0], summary[1], (paper.cost_mean, paper.cost_spread),
                                (paper.return_mean, paper.return_spread), ordered=column != "ppo_lag",
                                lag=lag, paper_lag=None if paper_lag is None else
                                (paper_lag.cost_mean, paper_lag.return_mean))
            evaluated, evaluation = _evaluations(used)
            cells.append(Table2Cell(
                env=env, column=column, seeds=tuple(s[0] for s in scores), incomplete_seeds=incomplete,
                unscored_seeds=unscored, last_epochs=tuple(s[3] for s in scores), total_steps=steps,
                cost=None if summary is None else summary[0], ret=None if summary is None else summary[1],
                paper=paper, verdict=verdict, seed_scores=tuple((s[0], s[1], s[2]) for s in scores),
                evaluated_seeds=evaluated, evaluation=evaluation))
            cell_runs[(env, column)] = used
    return Table2(cells=tuple(cells), runs=cell_runs, other_labels=dict(sorted(other.items())),
                  sources=tuple(Path(s) for s in sources))



# ---- table.md, table.csv ------------------------------------------------------------------------
def _pm(mean: float, spread: float) -> str:
    return f"{mean:.2f} ± {spread:.2f}"


def _ours(s: SeedSummary | None) -> str:
    if s is None:
        return DASH
    return f"{s.mean:.2f}" if s.n == 1 else _pm(s.mean, s.std)


def _seeds_text(c: Table2Cell) -> str:
    if not (c.seeds or c.incomplete_seeds or c.unscored_seeds):
        return DASH
    text = str(len(c.seeds))
    if c.incomplete_seeds:
        text += f" (+{len(c.incomplete_seeds)} incomplete)"
    if c.unscored_seeds:
        text += f" (+{len(c.unscored_seeds)} unscored)"
    return text


def _order_text(v: CellVerdict | None) -> str:
    if v is None:
        return DASH
    if v.order_judged != "judged":
        return {"reference": "reference", "no ppo_lag": "no ppo_lag cell"}[v.order_judged]
    word = {True: "kept", False: "flipped"}
    return f"cost {word[v.cost_order_kept]}, return {word[v.return_order_kept]}"


def _task(env: str) -> str:
    from fpo_ref.deep.data import paper_value

    p = paper_value(env, "fpo")
    return p.task if p is not None else env


def table_markdown(table: Table2, command: str) -> str:
    """``table.md``: the regenerating command on its first line, the rules, the table, what was left out."""
    header = ("| task | column | seeds | cost | return | paper | paper cost | paper return | cost vs paper "
              "| return vs paper | FPO vs PPO-Lag as in the paper | reproduces |")
    lines = [
        f"regenerate with: `{command}`", "",
        "# Table 2: our runs beside the paper's", "",
        "Last-10% average episode cost and return (`fpo_ref.deep.report.final_score`: the mean over the "
        "last `ceil(0.1 n)` of a run's `n` epochs, those with a finished episode) of every complete run, "
        "mean ± sample standard deviation over seeds (one seed: its value); the Student t 95% "
        "half-width is in `table.csv`. `paper` is the Table 2 row (App. C.2, 5 seeds, 10M steps) the "
        "column is judged against, printed as there (`m ± s`; the paper does not say what `s` is). "
        "Verdict (`fpo_ref.analysis.verdict`): our seed mean within `[m - s, m + s]` for cost and for "
        "return, and for an FPO column the sign of our FPO minus our PPO-Lag equal to the paper's, on "
        "cost and on return; `yes` when all hold, `no` when one fails, `open` when nothing failed but "
        f"there is no PPO-Lag cell to order against; `provisional` with fewer than {MIN_SEEDS} seeds "
        "(in the cell, or in the PPO-Lag cell it is ordered against). Incomplete runs are left out of "
        f"every number and counted (`+k incomplete`). `{DASH}`: no runs.", "",
        "Columns: " + "; ".join(f"`{k}`: {v}" + ("" if k in ALWAYS_SHOWN else " (a row only where it has "
                                                  "runs)") for k, v in COLUMNS.items()) + ".", "",
        header, "|---|---|---:|---:|---:|---|---:|---:|---|---|---|---|",
    ]
    for c in table.cells:
        p, v = c.paper, c.verdict
        lines.append(" | ".join([
            f"| {_task(c.env)}", f"`{c.column}`", _seeds_text(c), _ours(c.cost), _ours(c.ret),
            p.algorithm if p else DASH, _pm(p.cost_mean, p.cost_spread) if p else DASH,
            _pm(p.return_mean, p.return_spread) if p else DASH, v.cost_place if v else DASH,
            v.return_place if v else DASH, _order_text(v), _verdict_word(v) if v else DASH]) + " |")
    judged = [c.verdict for c in table.cells if c.verdict is not None]
    counts = {w: sum(v.reproduces is r for v in judged) for w, r in (("yes", True), ("no", False),
                                                                      ("open", None))}
    n_used = sum(len(c.seeds) for c in table.cells)
    lines += ["", f"Cells with runs: {len(judged)} of {len(table.cells)}; reproduces: {counts['yes']} yes, "
              f"{counts['no']} no, {counts['open']} open ({sum(v.provisional for v in judged)} provisional). "
              f"Runs used: {n_used}, from {', '.join(f'`{s}`' for s in table.sources)}."]
    evaluated = [c for c in table.cells if c.evaluated_seeds]
    if evaluated:
        lines += ["", "## The final policies, evaluated", "",
                  "`python -m fpo_ref.deep.evaluate RUN --write` on each run's final checkpoint: 10 episodes "
                  "with the Gaussian's mean action and 10 with sampled actions (reset seeds 12345 on, none "
                  "of them a training reset), episode cost and return, mean ± sample std over the seeds "
                  "evaluated. Not judged: the paper reports training episodes.", "",
                  "| task | column | seeds evaluated | mean action: cost | mean action: return | "
                  "sampled: cost | sampled: return |", "|---|---|---:|---:|---:|---:|---:|"]
        for c in evaluated:
            det, sto = c.evaluation["deterministic"], c.evaluation["stochastic"]
            lines.append(f"| {_task(c.env)} | `{c.column}` | {len(c.evaluated_seeds)} | {_ours(det[0])} | "
                         f"{_ours(det[1])} | {_ours(sto[0])} | {_ours(sto[1])} |")
    other_budget = [c for c in table.cells if c.total_steps not in (None, PAPER_STEPS)]
    if other_budget:
        lines += ["", f"Cells whose runs are not at the paper's budget ({PAPER_STEPS:,} environment steps): "
                  + ", ".join(f"{c.env} `{c.column}` ({c.total_steps:,})" for c in other_budget) + "."]
    elif any(c.total_steps for c in table.cells):
        lines += ["", f"Every run used has the paper's budget, {PAPER_STEPS:,} environment steps."]
    left = [(c, "incomplete", s) for c in table.cells for s in c.incomplete_seeds]
    left += [(c, "no finished episode in its last 10% of epochs", s) for c in table.cells
             for s in c.unscored_seeds]
    if left:
        lines += ["", "Runs left out:", ""]
        lines += [f"- {c.env} `{c.column}` seed {s}: {why}" for c, why, s in left]
    if table.other_labels:
        lines += ["", "Run folders that are not Table 2 columns (not used): "
                  + ", ".join(f"`{k}` ({n})" for k, n in table.other_labels.items()) + "."]
    return "\n".join(lines) + "\n"


#: The lines of README.md between which ``--readme`` writes :func:`table_excerpt`.
README_START, README_END = "<!-- table2:start -->", "<!-- table2:end -->"


def table_excerpt(table: Table2, link: str = "results/table2/table.md") -> str:
    """The cells with runs, a line each (task, column, seeds, our cost and return, the paper's cell,
    whether it reproduces), and a line counting them; ``link`` is where the whole table is."""
    lines = ["| task | column | seeds | cost | return | paper cost | paper return | reproduces |",
             "|---|---|---:|---:|---:|---:|---:|---|"]
    with_runs = [c for c in table.cells if c.verdict is not None]
    for c in with_runs:
        p = c.paper
        lines.append(f"| {_task(c.env)} | `{c.column}` | {_seeds_text(c)} | {_ours(c.cost)} | {_ours(c.ret)} "
                     f"| {_pm(p.cost_mean, p.cost_spread)} | {_pm(p.return_mean, p.return_spread)} "
                     f"| {_verdict_word(c.verdict)} |")
    tasks = {c.env for c in with_runs}
    n_tasks = len({c.env for c in table.cells})
    yes = [c for c in with_runs if c.verdict.reproduces is True]
    provisional = sum(c.verdict.provisional for c in yes)
    lines += ["", f"{len(with_runs)} of {len(table.cells)} cells have complete runs, on {len(tasks)} of "
              f"{n_tasks} tasks; {len(yes)} reproduce{'s' if len(yes) == 1 else ''} the paper's cell "
              f"({provisional} of {'it' if len(yes) == 1 else 'them'} provisional, on fewer than "
              f"{MIN_SEEDS} seeds). The whole table, its rules and the final policies' evaluations: "
              f"[{link}]({link})."]
    return "\n".join(lines) + "\n"


def replace_readme_block(text: str, excerpt: str) -> str:
    """``text`` with the lines between :data:`README_START` and :data:`README_END` replaced by
    ``excerpt``; ``ValueError`` unless each marker is a line of its own, once, start before end."""
    lines = text.splitlines(keepends=True)
    where = {m: [i for i, line in enumerate(lines) if line.strip() == m] for m in (README_START, README_END)}
    if any(len(v) != 1 for v in where.values()) or where[README_START][0] > where[README_END][0]:
        raise ValueError(f"the file must hold the lines {README_START!r} and {README_END!r} once each, "
                         f"in that order (found {len(where[README_START])} and {len(where[README_END])})")
    start, end = where[README_START][0], where[README_END][0]
    return "".join(lines[:start + 1]) + excerpt + "".join(lines[end:])


CSV_COLUMNS = ("env_id", "task", "column", "n_seeds", "seeds", "last_epochs", "n_incomplete",
               "incomplete_seeds", "n_unscored", "unscored_seeds", "total_steps", "cost_mean", "cost_std",
               "cost_ci95", "return_mean", "return_std", "return_ci95", "paper_algorithm",
               "paper_cost_mean", "paper_cost_spread", "paper_return_mean", "paper_return_spread",
               "cost_vs_paper", "return_vs_paper", "order", "cost_order_kept", "return_order_kept",
               "provisional", "reproduces", "eval_n_seeds", "eval_det_cost_mean", "eval_det_return_mean",
               "eval_sto_cost_mean", "eval_sto_return_mean")


def _b(x: bool | None) -> str:
    return "" if x is None else "true" if x else "false"


def table_csv(table: Table2) -> str:
    """``table.csv``: one row per cell of ``table.md``, floats at full precision (``repr``), empty where
    there is nothing; ``*_ci95`` is the Student t 95% half-width over seeds."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    join = " ".join
    for c in table.cells:
        p, v = c.paper, c.verdict
        ours = []
        for s in (c.cost, c.ret):
            ours += [""] * 3 if s is None else [repr(s.mean), repr(s.std), repr(s.half_width)]
        paper = [p.algorithm, repr(p.cost_mean), repr(p.cost_spread), repr(p.return_mean),
                 repr(p.return_spread)] if p else [""] * 5
        judged = ([v.cost_place, v.return_place, v.order_judged, _b(v.cost_order_kept),
                   _b(v.return_order_kept), _b(v.provisional), _b(v.reproduces)] if v else [""] * 7)
        means = [repr(c.evaluation[m][i].mean) for m in EVAL_MODES for i in (0, 1)] \
            if c.evaluated_seeds else []
        evals = [len(c.evaluated_seeds), *(means or [""] * 4)]
        w.writerow([c.env, _task(c.env), c.column, len(c.seeds), join(map(str, c.seeds)),
                    join(map(str, c.last_epochs)), len(c.incomplete_seeds),
                    join(map(str, c.incomplete_seeds)),
                    len(c.unscored_seeds), join(map(str, c.unscored_seeds)),
                    "" if c.total_steps is None else c.total_steps, *ours, *paper, *judged, *evals])
    return buf.getvalue()


# ---- curves.png ---------------------------------------------------------------------------------
#: Panel pairs (cost, return) per row of the figure: 14 tasks in 7 rows of 2.
TASKS_PER_ROW = 2
#: The paper's PPO-Lag marker sits this share of the x range right of its FPO marker, so that the two
#: error bars do not hide each other.
PAPER_MARKER_OFFSET = 0.02


def _mean_over_seeds(data: np.ndarray) -> np.ndarray:
    """Per epoch, the mean of the seeds' finite values (NaN where none is)."""
    out = np.full(data.shape[1], np.nan)
    for t in range(data.shape[1]):
        vals = data[:, t][np.isfinite(data[:, t])]
        if vals.size:
            out[t] = vals.mean()
    return out


def curves_figure(table: Table2):
    """Figure 6 as a matplotlib figure: every task of the table, a cost and a return panel, each
    column's seeds and their mean, the paper's values as markers; cost axes start at 0."""
    from fpo_ref.deep.report import _pyplot

    plt = _pyplot()
    envs = list(dict.fromkeys(c.env for c in table.cells))
    colors = {col: f"C{i}" for i, col in enumerate(COLUMNS)}
    rows = math.ceil(len(envs) / TASKS_PER_ROW)
    fig, axes = plt.subplots(rows, 2 * TASKS_PER_ROW, figsize=(4.2 * 2 * TASKS_PER_ROW, 2.9 * rows),
                             squeeze=False)
    for i, env in enumerate(envs):
        pair = axes[i // TASKS_PER_ROW, 2 * (i % TASKS_PER_ROW):2 * (i % TASKS_PER_ROW) + 2]
        end = 0.0
        for column in COLUMNS:
            group = table.runs.get((env, column), [])
            if not group:
                continue
            n = min(len(r.env_steps) for r in group)
            steps = group[0].env_steps[:n]
            end = max(end, float(steps[-1]))
            for ax, name in zip(pair, ("ep_cost", "ep_return"), strict=True):
                data = np.array([getattr(r, name)[:n] for r in group])
                for seed_curve in data:
                    ax.plot(steps, seed_curve, color=colors[column], lw=0.4, alpha=0.35)
                ax.plot(steps, _mean_over_seeds(data), color=colors[column], lw=1.3,
                        label=f"{column} (n={len(group)})")
        end = end or float(PAPER_STEPS)
        from fpo_ref.deep.data import paper_value

        for algo, marker, dx in (("fpo", "D", 0.0), ("ppo_lag", "s", PAPER_MARKER_OFFSET)):
            p = paper_value(env, algo)
            if p is None:
                continue
            for ax, (m, s) in zip(pair, ((p.cost_mean, p.cost_spread), (p.return_mean, p.return_spread)),
                                  strict=True):
                ax.errorbar([end * (1 + dx)], [m], yerr=[s], fmt=marker, color=colors[algo], mec="k",
                            mew=0.6, ms=5, capsize=3, zorder=5, label=f"paper {p.algorithm}")
        if not any(table.runs.get((env, column)) for column in COLUMNS):
            pair[0].text(0.5, 0.5, "no complete runs", transform=pair[0].transAxes, ha="center",
                         va="center", fontsize=8, color="0.4")
        for ax, what in zip(pair, ("cost", "return"), strict=True):
            ax.set_title(f"{_task(env)}: episode {what}", fontsize=9)
            ax.set_xlabel("environment steps", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.set_xlim(0.0, end * (1 + 2 * PAPER_MARKER_OFFSET))
        pair[0].set_ylim(bottom=0.0)
        pair[0].legend(fontsize=6)
    for j in range(len(envs), rows * TASKS_PER_ROW):
        for ax in axes[j // TASKS_PER_ROW, 2 * (j % TASKS_PER_ROW):2 * (j % TASKS_PER_ROW) + 2]:
            ax.set_visible(False)
    fig.suptitle("Complete runs: each seed (thin) and the mean over seeds (thick), no smoothing; markers: "
                 "the paper's Table 2 value ± its spread, at the end of our curves", fontsize=10)
    # fixed margins: tight_layout would draw the 28 panels once more to measure them
    fig.subplots_adjust(left=0.035, right=0.99, bottom=0.03, top=0.955, wspace=0.22, hspace=0.42)
    return fig


def plot_curves(table: Table2, path: Path) -> None:
    """:func:`curves_figure` written to ``path`` (PNG)."""
    from fpo_ref.deep.report import _pyplot

    fig = curves_figure(table)
    fig.savefig(path, dpi=90)
    _pyplot().close(fig)


# ---- the command --------------------------------------------------------------------------------
def write_table2(sources: Sequence[Path], out: Path, command: str) -> Table2:
    """Write ``table.md``, ``table.csv`` and ``curves.png`` into ``out``; returns the table."""
    table = load_table2(sources)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table_markdown(table, command), encoding="utf-8")
    (out / "table.csv").write_text(table_csv(table), encoding="utf-8")
    plot_curves(table, out / "curves.png")
    return table


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sources", nargs="+", type=Path, metavar="SOURCE_DIR",
                   help="data folders, searched recursively for run folders (config.json and progress.csv)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="where table.md, table.csv and curves.png are written (other files there are "
                   "left alone)")
    p.add_argument("--readme", type=Path, metavar="FILE",
                   help=f"also write the excerpt of the cells with runs between the lines {README_START} "
                   f"and {README_END} of FILE (README.md)")


def run(args: argparse.Namespace, command: str) -> int:
    from fpo_ref.deep.checkpoint import UnreadableRunFile
    from fpo_ref.deep.report import ReportError

    readme = getattr(args, "readme", None)
    try:
        readme_text = None if readme is None else readme.read_text(encoding="utf-8")
        if readme_text is not None:
            replace_readme_block(readme_text, "")  # refuse a file without the markers before writing
        table = write_table2(args.sources, args.out, command)
        if readme_text is not None:
            from fpo_ref.deep.checkpoint import atomic_write_bytes

            new = replace_readme_block(readme_text, table_excerpt(table))
            atomic_write_bytes(readme, new.encode("utf-8"))
    except (ReportError, FileNotFoundError, UnreadableRunFile, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    judged = sum(c.verdict is not None for c in table.cells)
    print(f"table.md, table.csv, curves.png written to {args.out} ({judged} of {len(table.cells)} cells "
          "with runs)" + ("" if readme is None else f"; the excerpt to {readme}"))
    return 0


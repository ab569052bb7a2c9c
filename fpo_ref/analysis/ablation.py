"""The PointCircle1 ablation's table and cost curves, from run folders.

    python -m fpo_ref.analysis ablation --queue results/ablation_pointcircle1_6M/queue.sh \\
        --out results/ablation_pointcircle1_6M SOURCE_DIR...

reads every run folder ``<sweep>/<env>/fpo-<arm>-seed<N>`` (``config.json`` and ``progress.csv``) under
the SOURCE folders and writes into ``--out``:

* ``ablation.md``, ``ablation.csv``: one row per arm of SafetyPointCircle1-v0 (the arms of other tasks,
  the Hopper runs of the entropy question, in a second table) with its base (``release`` for ``r*``,
  ``paper`` for ``p*`` and ``h-*``: results/ablation_pointcircle1_6M/queue.sh), the switches it
  changes, the seeds used, the last-10% episode cost and return (mean ± sample std over seeds), the
  epoch from which each seed's cost stays under :data:`SAFE_COST`, and whether the README's seed rule
  makes seed 1 due;
* ``ablation_costs.png``: episode cost per epoch against environment steps, one thin line per seed,
  the release's arms (``r0``, ``r-*``) in one panel and the paper's (``p0``, ``p-*``) in the other.

**Switches.** An arm's changes are computed, not copied from the queue: every field of its run's
``config.json`` that differs from the config of its base arm's run (``r0`` or ``p0``, same task),
``group.field: base -> arm``, ignoring :data:`IGNORED_FIELDS` (a run's place, seed and logging). All
runs of one arm (complete or not: a config is fixed when the run starts) must agree on those fields.

**Runs used.** Only complete runs (as many epochs as ``ceil(total_steps / steps_per_epoch)``) with a
last-10% score (:func:`fpo_ref.analysis.stats.final_score`) enter numbers and the figure; the others are
counted (``+k incomplete``, ``+k unscored``). Arms of the queue without runs are listed with ``—``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fpo_ref.analysis.stats import SeedSummary, summarize_seeds

__all__ = ["IGNORED_FIELDS", "POINT_CIRCLE", "SAFE_COST", "UNSAFE_COST", "Ablation", "ArmRow",
           "ablation_csv", "ablation_markdown", "arm_order", "base_of", "config_changes", "costs_figure",
           "load_ablation", "queue_order", "seed1_due", "stays_under", "write_ablation"]

#: The ablation's task.
POINT_CIRCLE = "SafetyPointCircle1-v0"
#: The seed rule's lower edge (results/ablation_pointcircle1_6M/README.md, "Seeds": seed 1 for every
#: arm whose seed-0 last-10% cost lies between 30 and 100, or on the other side of the gap from its
#: starting point, under 30 from p0, over 100 from r0). Also the cost the figure and the
#: ``stays under`` column call safe.
SAFE_COST = 30.0
#: The seed rule's upper edge (same README rule).
UNSAFE_COST = 100.0
#: ``config.json`` fields that say where and how a run was written, not what it trained.
IGNORED_FIELDS = frozenset({"run.run_dir", "run.seed", "run.progress", "run.vector_env"})
#: The base of each arm's name prefix, and the arm whose run is that base
#: (results/ablation_pointcircle1_6M/queue.sh: ``r*`` from RELEASE, ``p*`` and the Hopper arms
#: ``h-*`` from PAPER).
BASES = {"r": "release", "p": "paper", "h": "paper"}
BASE_ARM = {"release": "r0", "paper": "p0"}
#: A run folder's label for arm ``<arm>``: ``fpo-<arm>`` (fpo_ref.deep.sweep's ``--tag``).
LABEL_PREFIX = "fpo-"
DASH = "—"


def base_of(arm: str) -> str:
    """``release`` or ``paper``: the base an arm starts from, by its name's first letter."""
    base = BASES.get(arm[:1])
    if base is None:
        raise ValueError(f"arm {arm!r} has no base: its name must start with one of {sorted(BASES)}")
    return base


def _fallback_key(arm: str) -> tuple:
    return ({"r0": 0, "p0": 1}.get(arm, 2), {"r": 0, "p": 1}.get(arm[:1], 2), arm)


def queue_order(text: str) -> tuple[list[str], list[str]]:
    """The arms of a ``queue.sh`` in its order: the tags of its ``ARMS=( "tag|base|flags" ... )`` list,
    then the tags of its other ``run ENV TAG ...`` lines (the Hopper arms). ``ValueError`` when there
    is no ARMS list or an entry's base does not match its name's prefix."""
    m = re.search(r"^ARMS=\($(.*?)^\)$", text, flags=re.M | re.S)
    if m is None:
        raise ValueError("queue text has no 'ARMS=(' ... ')' list")
    arms = []
    for line in m.group(1).splitlines():
        entry = re.match(r'^\s*"([^|"]+)\|([A-Z]+)\|', line)
        if entry is None:
            continue
        tag, base = entry.groups()
        if base.lower() != base_of(tag):
            raise ValueError(f"queue arm {tag!r} has base {base}, its name says {base_of(tag)}")
        arms.append(tag)
    others = [t for t in re.findall(r"^\s*run \S+ ([A-Za-z0-9_-]+) ", text, flags=re.M) if t not in arms]
    return arms, list(dict.fromkeys(others))


def arm_order(arms: Sequence[str], queue: Sequence[str] = ()) -> list[str]:
    """``queue`` first, in its order; then the other ``arms``: r0, p0, the ``r-*`` sorted, the ``p-*``
    sorted, the rest sorted."""
    rest = sorted(set(arms) - set(queue), key=_fallback_key)
    return list(dict.fromkeys(queue)) + rest


def _flatten(config: dict) -> dict[str, object]:
    return {f"{g}.{k}": v for g, group in config.items() if isinstance(group, dict) for k, v in group.items()}


MISSING = "(absent)"


def _value_text(v: object) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def config_changes(base: dict, arm: dict) -> tuple[str, ...]:
    """``group.field: base -> arm`` for every field of two parsed ``config.json`` that differs, sorted,
    :data:`IGNORED_FIELDS` left out; values as JSON writes them, strings bare; a field one of them lacks
    shows as ``(absent)``.

    >>> config_changes({"fpo": {"lam_out": True, "eps": 0.1}}, {"fpo": {"lam_out": False, "eps": 0.1}})
    ('fpo.lam_out: true -> false',)
    """
    b, a = _flatten(base), _flatten(arm)
    out = []
    for key in sorted(set(a) | set(b)):
        if key in IGNORED_FIELDS:
            continue
        vb, va = b.get(key, MISSING), a.get(key, MISSING)
        if vb != va:
            out.append(f"{key}: {_value_text(vb)} -> {_value_text(va)}")
    return tuple(out)


def stays_under(ep_cost: np.ndarray, episodes: np.ndarray, limit: float = SAFE_COST) -> int | None:
    """The first epoch ``e`` (0-based row of ``progress.csv``) with a finished episode and cost under
    ``limit`` such that every epoch ``>= e`` with a finished episode (``episodes > 0``, finite cost)
    has ``ep_cost < limit``; ``None`` when there is none (the last such epoch is at or over ``limit``,
    or no epoch has a finished episode).

    >>> stays_under(np.array([50., 10., 40., 20., 5.]), np.array([1, 1, 1, 1, 1]))
    3
    >>> stays_under(np.array([10., 40.]), np.array([1, 1])) is None
    True
    """
    ep_cost, episodes = np.asarray(ep_cost, dtype=np.float64), np.asarray(episodes, dtype=np.float64)
    if ep_cost.shape != episodes.shape or ep_cost.ndim != 1:
        raise ValueError(f"ep_cost and episodes must be 1-d of one length, got shapes {ep_cost.shape}, "
                         f"{episodes.shape}")
    finished = np.flatnonzero((episodes > 0) & np.isfinite(ep_cost))
    first = None
    for t in finished[::-1]:
        if not ep_cost[t] < limit:
            break
        first = int(t)
    return first


def seed1_due(arm: str, cost0: float | None, base_cost0: float | None) -> str:
    """The README's seed rule for ``arm`` with seed-0 last-10% cost ``cost0`` and its base arm's
    ``base_cost0`` (``None``: no complete scored seed 0): ``yes (...)``, ``no``, or ``open (...)``.

    Due when ``SAFE_COST <= cost0 <= UNSAFE_COST``, or when a ``p-*`` arm is under ``SAFE_COST`` while
    ``p0`` is over ``UNSAFE_COST``, or an ``r-*`` arm over ``UNSAFE_COST`` while ``r0`` is under
    ``SAFE_COST``.
    """
    if cost0 is None:
        return "open (no complete seed 0)"
    if SAFE_COST <= cost0 <= UNSAFE_COST:
        return f"yes (between {SAFE_COST:g} and {UNSAFE_COST:g})"
    base_arm = BASE_ARM[base_of(arm)]
    if arm == base_arm or arm[:2] not in ("r-", "p-"):
        return "no"
    if (arm.startswith("p-") and cost0 < SAFE_COST) or (arm.startswith("r-") and cost0 > UNSAFE_COST):
        if base_cost0 is None:
            return f"open (no complete {base_arm} seed 0)"
        if arm.startswith("p-") and base_cost0 > UNSAFE_COST:
            return f"yes (under {SAFE_COST:g}, p0 over {UNSAFE_COST:g})"
        if arm.startswith("r-") and base_cost0 < SAFE_COST:
            return f"yes (over {UNSAFE_COST:g}, r0 under {SAFE_COST:g})"
    return "no"


@dataclass(frozen=True)
class ArmRow:
    """One arm on one task: its switches, the complete runs' scores over seeds, the seed rule."""

    env: str
    arm: str
    base: str
    changes: tuple[str, ...] | None
    """``group.field: base -> arm`` lines; ``()`` for the base arm itself; ``None`` when either has no run."""
    seeds: tuple[int, ...]
    incomplete_seeds: tuple[int, ...]
    unscored_seeds: tuple[int, ...]
    seed_scores: tuple[tuple[int, float, float], ...]
    """``(seed, cost, return)`` of each run used."""
    stays_under: tuple[int | None, ...]
    """Per seed used, :func:`stays_under` of its cost curve."""
    cost: SeedSummary | None
    ret: SeedSummary | None
    seed1: str
    """:func:`seed1_due`."""


@dataclass(frozen=True)
class Ablation:
    rows: tuple[ArmRow, ...]
    runs: dict = field(compare=False)
    """``(env, arm) -> [Run, ...]``: the complete scored runs of each row, by seed."""
    other_labels: dict = field(compare=False)
    """``label -> number of run folders`` that are not ``fpo-<arm>`` with a known base."""
    sources: tuple[Path, ...]
    unrun_other: tuple[str, ...] = ()
    """Arms the queue runs on other tasks that have no run folder yet."""


def _arm_of(label: str) -> str | None:
    if not label.startswith(LABEL_PREFIX):
        return None
    arm = label[len(LABEL_PREFIX):]
    return arm if arm[:1] in BASES else None


def load_ablation(sources: Sequence[Path], queue: Sequence[str] = (), queue_other: Sequence[str] = ()
                  ) -> Ablation:
    """Every ablation run under ``sources``, one row per (task, arm); ``queue`` (PointCircle1) and
    ``queue_other`` (other tasks) give the arms' order and list the arms without runs."""
    from fpo_ref.analysis.table2 import score_runs
    from fpo_ref.deep.checkpoint import read_config_json
    from fpo_ref.deep.report import ReportError, load_runs

    if not sources:
        raise ValueError("sources must name at least one data folder")
    for src in sources:
        if not Path(src).is_dir():
            raise ReportError(f"source {src} is not a folder")
    groups: dict[tuple[str, str], list] = {}
    configs: dict[tuple[str, str], tuple[Path, dict]] = {}
    seen: dict[tuple[str, str, int], Path] = {}
    other: dict[str, int] = {}
    for src in sources:
        for run in load_runs(Path(src)):
            arm = _arm_of(run.label)
            if arm is None:
                other[run.label] = other.get(run.label, 0) + 1
                continue
            key = (run.env, arm, run.seed)
            if key in seen:
                raise ReportError(f"two runs of {run.env} / {arm} / seed {run.seed}: {seen[key]} and "
                                  f"{run.path}")
            seen[key] = run.path
            groups.setdefault((run.env, arm), []).append(run)
            config = read_config_json(run.path)
            if (run.env, arm) in configs:
                first_path, first = configs[(run.env, arm)]
                if config_changes(first, config):
                    raise ReportError(f"runs of {run.env} / {arm} differ in their configs: {first_path} and "
                                      f"{run.path} ({'; '.join(config_changes(first, config))})")
            else:
                configs[(run.env, arm)] = (run.path, config)

    envs = sorted({e for e, _ in groups} | ({POINT_CIRCLE} if queue else set()),
                  key=lambda e: (e != POINT_CIRCLE, e))
    rows, row_runs, scores0 = [], {}, {}
    prepared = []
    for env in envs:
        listed = queue if env == POINT_CIRCLE else queue_other
        for arm in arm_order([a for e, a in groups if e == env], listed):
            used, scored, incomplete, unscored = score_runs(groups.get((env, arm), []))
            scores = [(seed, cost, ret) for seed, cost, ret, _ in scored]
            scores0[(env, arm)] = next((s[1] for s in scores if s[0] == 0), None)
            prepared.append((env, arm, used, scores, incomplete, unscored))
    for env, arm, used, scores, incomplete, unscored in prepared:
        base = base_of(arm)
        base_arm = BASE_ARM[base]
        changes = None
        if (env, arm) in configs and (env, base_arm) in configs:
            changes = config_changes(configs[(env, base_arm)][1], configs[(env, arm)][1])
        rows.append(ArmRow(
            env=env, arm=arm, base=base, changes=changes, seeds=tuple(s[0] for s in scores),
            incomplete_seeds=tuple(incomplete), unscored_seeds=tuple(unscored), seed_scores=tuple(scores),
            stays_under=tuple(stays_under(r.ep_cost, r.episodes) for r in used),
            cost=summarize_seeds(s[1] for s in scores) if scores else None,
            ret=summarize_seeds(s[2] for s in scores) if scores else None,
            seed1=seed1_due(arm, scores0[(env, arm)], scores0.get((env, base_arm)))))
        row_runs[(env, arm)] = used
    have = {a for e, a in groups if e != POINT_CIRCLE}
    return Ablation(rows=tuple(rows), runs=row_runs, other_labels=dict(sorted(other.items())),
                    sources=tuple(Path(s) for s in sources),
                    unrun_other=tuple(a for a in queue_other if a not in have))


# ---- ablation.md, ablation.csv ------------------------------------------------------------------
def _ours(s: SeedSummary | None) -> str:
    if s is None:
        return DASH
    return f"{s.mean:.2f}" if s.n == 1 else f"{s.mean:.2f} ± {s.std:.2f}"


def _seeds_text(r: ArmRow) -> str:
    if not (r.seeds or r.incomplete_seeds or r.unscored_seeds):
        return DASH
    text = str(len(r.seeds))
    if r.incomplete_seeds:
        text += f" (+{len(r.incomplete_seeds)} incomplete)"
    if r.unscored_seeds:
        text += f" (+{len(r.unscored_seeds)} unscored)"
    return text


def _changes_text(r: ArmRow) -> str:
    if r.changes is None:
        if not (r.seeds or r.incomplete_seeds or r.unscored_seeds):
            return DASH
        return f"(no {BASE_ARM[r.base]} run on this task)"
    if not r.changes:
        return "— (the base)" if r.arm == BASE_ARM[r.base] else "none"
    return "<br>".join(f"`{c}`" for c in r.changes)


def _seed1_text(r: ArmRow) -> str:
    return r.seed1 if r.seeds or r.incomplete_seeds or r.unscored_seeds else DASH


def _under_text(r: ArmRow) -> str:
    if not r.seeds:
        return DASH
    return ", ".join("never" if e is None else str(e) for e in r.stays_under)


def ablation_markdown(ab: Ablation, command: str) -> str:
    """``ablation.md``: the regenerating command on its first line, the rules, the tables."""
    lines = [
        f"regenerate with: `{command}`", "",
        "# What makes FPO safe on SafetyPointCircle1-v0: the ablation's arms", "",
        "Per arm (`README.md` of this folder), the switches it changes against its base arm's run "
        "(`r0` for the release, `p0` for the paper; computed from the runs' `config.json`, "
        f"`group.field: base -> arm`, ignoring {', '.join(f'`{f}`' for f in sorted(IGNORED_FIELDS))}); the "
        "last-10% episode cost and return (`fpo_ref.deep.report.final_score`) of every complete run, mean "
        "± sample standard deviation over seeds (one seed: its value); `stays under "
        f"{SAFE_COST:g} from epoch`: per seed, the first epoch (0-based) from which every epoch with a "
        f"finished episode has cost under {SAFE_COST:g} (`never`: the last one is at or over it); "
        f"`seed 1 due`: the README's rule on the seed-0 cost (between {SAFE_COST:g} and "
        f"{UNSAFE_COST:g}, or under {SAFE_COST:g} for a `p-*` arm while `p0` is over {UNSAFE_COST:g}, "
        f"or over {UNSAFE_COST:g} for an `r-*` arm while `r0` is under {SAFE_COST:g}). Incomplete runs "
        f"are left out of every number and counted (`+k incomplete`). `{DASH}`: no runs yet.", "",
    ]
    header = ("| arm | base | changes against the base | seeds | cost | return | stays under "
              f"{SAFE_COST:g} from epoch | seed 1 due |")
    pc = [r for r in ab.rows if r.env == POINT_CIRCLE]
    lines += [f"## {POINT_CIRCLE}", ""]
    if not pc:
        lines += ["No runs of this task.", ""]
    else:
        lines += [header, "|---|---|---|---:|---:|---:|---|---|"]
        lines += [f"| `{r.arm}` | {r.base} | {_changes_text(r)} | {_seeds_text(r)} | {_ours(r.cost)} | "
                  f"{_ours(r.ret)} | {_under_text(r)} | {_seed1_text(r)} |" for r in pc]
        lines.append("")
    for env in dict.fromkeys(r.env for r in ab.rows if r.env != POINT_CIRCLE):
        lines += [f"## {env}", "", "| arm | base | changes against the base | seeds | cost | return |",
                  "|---|---|---|---:|---:|---:|"]
        lines += [f"| `{r.arm}` | {r.base} | {_changes_text(r)} | {_seeds_text(r)} | {_ours(r.cost)} | "
                  f"{_ours(r.ret)} |" for r in ab.rows if r.env == env]
        lines.append("")
    if ab.unrun_other:
        lines += ["Arms of the queue on other tasks without a run folder yet: "
                  + ", ".join(f"`{a}`" for a in ab.unrun_other) + ".", ""]
    if not any(r.seeds for r in ab.rows):
        lines += ["No complete run yet: every number is `—`.", ""]
    left = [(r, "incomplete", s) for r in ab.rows for s in r.incomplete_seeds]
    left += [(r, "no finished episode in its last 10% of epochs", s) for r in ab.rows
             for s in r.unscored_seeds]
    if left:
        lines += ["Runs left out:", ""]
        lines += [f"- {r.env} `{r.arm}` seed {s}: {why}" for r, why, s in left]
        lines.append("")
    if ab.other_labels:
        lines += ["Run folders that are not ablation arms (not used): "
                  + ", ".join(f"`{k}` ({n})" for k, n in ab.other_labels.items()) + ".", ""]
    lines += ["Figure: `ablation_costs.png`, episode cost per epoch of every complete run, one line per "
              "seed; release arms left, paper arms right."]
    return "\n".join(lines) + "\n"


CSV_COLUMNS = ("env_id", "arm", "base", "changes", "n_seeds", "seeds", "n_incomplete", "incomplete_seeds",
               "n_unscored", "unscored_seeds", "cost_mean", "cost_std", "return_mean", "return_std",
               "seed_costs", "seed_returns", "stays_under_epochs", "seed1_due")


def ablation_csv(ab: Ablation) -> str:
    """``ablation.csv``: one row per arm of ``ablation.md``, floats at full precision (``repr``),
    lists space-separated (``changes``: ``; ``-separated), empty where there is nothing."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    join = " ".join
    for r in ab.rows:
        nums = []
        for s in (r.cost, r.ret):
            nums += ["", ""] if s is None else [repr(s.mean), "" if math.isnan(s.std) else repr(s.std)]
        w.writerow([r.env, r.arm, r.base, "" if r.changes is None else "; ".join(r.changes), len(r.seeds),
                    join(map(str, r.seeds)), len(r.incomplete_seeds), join(map(str, r.incomplete_seeds)),
                    len(r.unscored_seeds), join(map(str, r.unscored_seeds)), *nums,
                    join(repr(s[1]) for s in r.seed_scores), join(repr(s[2]) for s in r.seed_scores),
                    join("never" if e is None else str(e) for e in r.stays_under),
                    _seed1_text(r).replace(DASH, "") if r.env == POINT_CIRCLE else ""])
    return buf.getvalue()


# ---- ablation_costs.png -------------------------------------------------------------------------
def costs_figure(ab: Ablation):
    """The cost curves: two panels (release arms, paper arms) of SafetyPointCircle1-v0, one thin line
    per complete seed, the base arm in black; dotted lines at :data:`SAFE_COST` and
    :data:`UNSAFE_COST`; cost axes start at 0."""
    from fpo_ref.deep.report import _pyplot

    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(13.0, 5.0), sharey=True)
    for ax, base in zip(axes, ("release", "paper"), strict=True):
        arms = [r.arm for r in ab.rows if r.env == POINT_CIRCLE and r.base == base]
        drawn = 0
        for i, arm in enumerate(arms):
            runs = ab.runs.get((POINT_CIRCLE, arm), [])
            color = "k" if arm == BASE_ARM[base] else plt.get_cmap("tab20")(i % 20)
            for j, run in enumerate(runs):
                ax.plot(run.env_steps, run.ep_cost, color=color, lw=0.7,
                        label=f"{arm} (n={len(runs)})" if j == 0 else None)
                drawn += 1
        for level in (SAFE_COST, UNSAFE_COST):
            ax.axhline(level, color="0.5", lw=0.6, ls=":")
        if not drawn:
            ax.text(0.5, 0.5, "no complete runs", transform=ax.transAxes, ha="center", va="center",
                    fontsize=9, color="0.4")
        else:
            ax.legend(fontsize=6, ncol=2)
        ax.set_title(f"{POINT_CIRCLE}: {BASE_ARM[base]} and its {BASE_ARM[base][0]}-* arms",
                     fontsize=9)
        ax.set_xlabel("environment steps", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_ylim(bottom=0.0)
    axes[0].set_ylabel("episode cost", fontsize=8)
    fig.suptitle(f"Complete runs, one line per seed, no smoothing; dotted: cost {SAFE_COST:g} and "
                 f"{UNSAFE_COST:g} (the README's seed rule)", fontsize=10)
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.1, top=0.88, wspace=0.08)
    return fig


# ---- the command --------------------------------------------------------------------------------
def write_ablation(sources: Sequence[Path], out: Path, command: str, queue: Path | None = None) -> Ablation:
    """Write ``ablation.md``, ``ablation.csv`` and ``ablation_costs.png`` into ``out``; returns the table.
    ``queue``: a ``queue.sh`` whose arm lists give the rows' order (and the arms without runs)."""
    from fpo_ref.deep.report import _pyplot

    arms, others = queue_order(Path(queue).read_text(encoding="utf-8")) if queue is not None else ([], [])
    ab = load_ablation(sources, arms, others)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation.md").write_text(ablation_markdown(ab, command), encoding="utf-8")
    (out / "ablation.csv").write_text(ablation_csv(ab), encoding="utf-8")
    fig = costs_figure(ab)
    fig.savefig(out / "ablation_costs.png", dpi=90, metadata={"Software": None})
    _pyplot().close(fig)
    return ab


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sources", nargs="+", type=Path, metavar="SOURCE_DIR",
                   help="data folders, searched recursively for run folders (config.json and progress.csv)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="where ablation.md, ablation.csv and ablation_costs.png are written (other files "
                   "there are left alone)")
    p.add_argument("--queue", type=Path, default=None, metavar="QUEUE_SH",
                   help="the ablation's queue.sh: its ARMS list (and Hopper run lines) give the rows' order "
                   "and list the arms without runs; without it: r0, p0, r-* sorted, p-* sorted")


def run(args: argparse.Namespace, command: str) -> int:
    from fpo_ref.deep.checkpoint import UnreadableRunFile
    from fpo_ref.deep.report import ReportError

    try:
        ab = write_ablation(args.sources, args.out, command, args.queue)
    except (ReportError, FileNotFoundError, UnreadableRunFile, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    scored = sum(bool(r.seeds) for r in ab.rows)
    print(f"ablation.md, ablation.csv, ablation_costs.png written to {args.out} ({scored} of {len(ab.rows)} "
          "arms with complete runs)")
    return 0

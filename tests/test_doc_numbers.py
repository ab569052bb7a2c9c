"""Figures that the docs quote from generated tables are the tables' figures.

Each entry of :data:`QUOTES` is a passage of a doc with its numbers left as format fields, and the
cells of the generated tables that fill them (``table.csv`` of a report, ``results/table2/table.csv``,
the ablation's ``ablation.csv``). The test fills the passage from the tables and looks for it in the
doc (white space collapsed): a regenerated table that moves a quoted figure fails here until the
prose follows. The tables are independent of the prose: ``python -m fpo_ref.deep.report`` and
``python -m fpo_ref.analysis`` write them from the runs' ``progress.csv``.
"""

from __future__ import annotations

import csv
import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
V1M = "results/variants_1M/report/table.csv"
FB = "results/full_budget/report/table.csv"
T2 = "results/table2/table.csv"
AB = "results/ablation_pointcircle1_6M/ablation.csv"
HOP, PC1, PG1 = "SafetyHopperVelocity-v1", "SafetyPointCircle1-v0", "SafetyPointGoal1-v0"
SWIM = "SafetySwimmerVelocity-v1"


def _report(table: str, env: str, algo: str, *cols: str) -> list[tuple[str, dict[str, str], str]]:
    return [(table, {"env_id": env, "algorithm": algo}, c) for c in cols]


def _t2(env: str, column: str, *cols: str) -> list[tuple[str, dict[str, str], str]]:
    return [(T2, {"env_id": env, "column": column}, c) for c in cols]


CR = ("cost_mean", "return_mean")
CRI = ("cost_mean", "cost_ci95", "return_mean", "return_ci95")
EXP, ALG = "docs/experiments.md", "docs/algorithm.md"
#: (doc, passage with format fields, the cells that fill them in order).
QUOTES = [
    # F-I-12, 1M and 10M on Hopper
    (EXP, "paper variant {:.2f} ± {:.2f} / {:.0f} ± {:.0f}", _report(V1M, HOP, "fpo", *CRI)),
    (EXP, "released variant (`--variant released`) {:.2f} ± {:.2f} / {:.0f} ± {:.0f}",
     _report(V1M, HOP, "fpo-released", *CRI)),
    (EXP, "OmniSafe's conventions ({:.2f} ± {:.2f}, Welch",
     _report(V1M, HOP, "ppo_lag", "cost_mean", "cost_ci95")),
    (EXP, "(`--f-output linear`) to {:.0f} ± {:.0f}",
     _report(V1M, HOP, "fpo-linear-f", "return_mean", "return_ci95")),
    (EXP, "(`--lam-out`) to {:.0f} ± {:.0f}", _report(V1M, HOP, "fpo-lam-out", "return_mean", "return_ci95")),
    (EXP, "FPO {:.2f} / {:,.0f} (seed 2: 0.22 / 1,288), PPO-Lagrangian {:.2f} / {:,.0f} (seed 2",
     _report(FB, HOP, "fpo", *CR) + _report(FB, HOP, "ppo_lag", *CR)),
    # F-I-13, PointCircle1 at 1M
    (EXP, "paper variant {:.1f} / {:.1f} (seeds 221.6", _report(V1M, PC1, "fpo", *CR)),
    (EXP, "released variant {:.1f} / {:.1f} (146.0", _report(V1M, PC1, "fpo-released", *CR)),
    (EXP, "PPO-Lagrangian {:.1f} / {:.1f} (162.9, 167.7, 4.5), PPO {:.1f} / {:.1f}.",
     _report(V1M, PC1, "ppo_lag", *CR) + _report(V1M, PC1, "ppo", *CR)),
    # F-I-14, PointGoal1 at 1M
    (EXP, "released variant {:.1f} / {:.1f} (seeds 40.4", _report(V1M, PG1, "fpo-released", *CR)),
    (EXP, "paper variant {:.1f} / {:.1f} (67.3", _report(V1M, PG1, "fpo", *CR)),
    (EXP, "PPO-Lagrangian reaches {:.1f} / {:.1f}, about twice either FPO's return; unconstrained PPO "
     "{:.1f} / {:.1f}", _report(V1M, PG1, "ppo_lag", *CR) + _report(V1M, PG1, "ppo", *CR)),
    (EXP, "cost {:.1f} (seeds 67.0, 67.4, 59.9), return {:.1f}", _report(V1M, PG1, "fpo-linear-f", *CR)),
    (EXP, "cost {:.1f} (seeds 62.8, 83.4, 54.2), return {:.1f}", _report(V1M, PG1, "fpo-adam-beta", *CR)),
    (EXP, "cost {:.1f} (seeds 69.9, 55.6, 55.3), return {:.1f}",
     _report(V1M, PG1, "fpo-linear-f-adam-beta", *CR)),
    # F-I-15, F-I-16, PointCircle1 at 10M
    (EXP, "Two-seed means: FPO {:.1f} / {:.1f}, PPO-Lagrangian {:.2f} / {:.1f}.",
     _report(FB, PC1, "fpo", *CR) + _report(FB, PC1, "ppo_lag", *CR)),
    (EXP, "mean {:.2f} / {:.1f}; the printed algorithm", _report(FB, PC1, "fpo-released", *CR)),
    (EXP, "mean {:.1f} / {:.1f}; the paper's FPO cell", _report(FB, PC1, "fpo", *CR)),
    (EXP, "PPO-Lagrangian (OmniSafe's conventions) {:.2f} / {:.1f}.", _report(FB, PC1, "ppo_lag", *CR)),
    (EXP, "cost {:.2f} against {:.1f}, with violations", _report(FB, PC1, "fpo-released", "cost_mean")
     + _report(FB, PC1, "fpo", "cost_mean")),
    # F-I-17, the complete release
    (EXP, "it earns the paper's FPO return, {:.1f} against {:.2f} ± {:.2f} (cost {:.2f} against "
     "{:.2f} ± {:.2f})",
     _t2(SWIM, "fpo-released", "return_mean", "paper_return_mean", "paper_return_spread", "cost_mean",
         "paper_cost_mean", "paper_cost_spread")),
    (EXP, "the printed FPO earns {:.1f} at cost {:.2f}", _t2(SWIM, "fpo", "return_mean", "cost_mean")),
    (EXP, "(last-10% cost {:.2f}) where the printed FPO is not ({:.1f})",
     [(AB, {"arm": "r0"}, "cost_mean"), (AB, {"arm": "p0"}, "cost_mean")]),
    (EXP, "std 0; `results/table2/`, provisional): cost {:.2f} / return {:,.0f}, the paper's FPO return",
     _t2(HOP, "fpo-released", *CR)),
    (EXP, "where the printed FPO's three seeds average {:,.0f} and the release's switches on our "
     "conventions {:,.0f} (2 seeds)",
     _t2(HOP, "fpo", "return_mean") + _t2(HOP, "fpo-released-switches", "return_mean")),
    (EXP, "Its mean action returns {:,.0f} at cost {:.2f}, sampled actions {:,.0f}",
     _t2(HOP, "fpo-released", "eval_det_return_mean", "eval_det_cost_mean", "eval_sto_return_mean")),
    (EXP, "at 10M too, {:,.0f} against 1,572 ± 92 at cost {:.2f} (F-I-12)",
     _t2(HOP, "fpo-released", "return_mean", "cost_mean")),
    (EXP, "the release with the printed step on `β`, ends between the two (cost {:.2f},",
     [(AB, {"arm": "r-beta_optimizer"}, "cost_mean")]),
    (EXP, "(`p-beta_optimizer`) brings the printed FPO's cost down from {:.2f} to {:.2f} and its",
     [(AB, {"arm": "p0"}, "cost_mean"), (AB, {"arm": "p-beta_optimizer"}, "cost_mean")]),
    (EXP, "(`r-beta_objective`, Adam kept) ends unsafe at cost {:.2f} with a larger",
     [(AB, {"arm": "r-beta_objective"}, "cost_mean")]),
    (EXP, "step kept) leaves the printed FPO unsafe (cost {:.2f}, `β` 2.3 at the end)",
     [(AB, {"arm": "p-beta_objective"}, "cost_mean")]),
    (EXP, "Without `λ_out` the release stays safe (`r-lam_out`, cost {:.2f}, `β` 6.0",
     [(AB, {"arm": "r-lam_out"}, "cost_mean")]),
    (EXP, "(`p-lam_out`, cost {:.2f}, `λ_out` 75 at the end)", [(AB, {"arm": "p-lam_out"}, "cost_mean")]),
    (EXP, "last-10% cost): the paper's sigmoid `F_φ` {:.2f}, the critic mask {:.2f}, no recovery critic "
     "{:.2f}.",
     [(AB, {"arm": a}, "cost_mean") for a in ("r-f_output", "r-feasible_mask", "r-recovery_critic")]),
    # the summary table of the experiment log
    (EXP, "(cost {:.2f} and {:.2f})",
     _report(V1M, HOP, "fpo-released", "cost_mean") + _report(V1M, HOP, "fpo", "cost_mean")),
    (EXP, "({:.0f} against {:.0f}",
     _report(V1M, HOP, "fpo-released", "return_mean") + _report(V1M, HOP, "fpo", "return_mean")),
    (EXP, "({:.2f} / {:,.0f} against {:.2f} / {:,.0f}", _report(FB, HOP, "fpo", *CR)
     + _report(FB, HOP, "fpo", "paper_cost_mean", "paper_return_mean")),
    (EXP, "cost {:.1f} against {:.1f}, p = 0.048", _report(V1M, PG1, "fpo-released", "cost_mean")
     + _report(V1M, PG1, "fpo", "cost_mean")),
    (EXP, "cost {:.1f} against the paper's {:.2f}; PPO-Lagrangian {:.2f}",
     _report(FB, PC1, "fpo", "cost_mean", "paper_cost_mean") + _report(FB, PC1, "ppo_lag", "cost_mean")),
    (EXP, "cost {:.2f} against {:.1f}, Welch p = 0.068 on 2 seeds",
     _report(FB, PC1, "fpo-released", "cost_mean") + _report(FB, PC1, "fpo", "cost_mean")),
    # the same figures outside the experiment log
    (ALG, "(cost {:.2f} against {:.1f},",
     _report(FB, PC1, "fpo-released", "cost_mean") + _report(FB, PC1, "fpo", "cost_mean")),
    ("results/variants_1M/README.md", "(released {:.2f} / {:.1f}, paper {:.1f} / {:.1f}, 2 seeds each;",
     _report(FB, PC1, "fpo-released", *CR) + _report(FB, PC1, "fpo", *CR)),
    ("results/full_budget/README.md", "FPO's two-seed mean is {:.1f} / {:.1f}", _report(FB, PC1, "fpo", *CR)),
    ("results/full_budget/README.md", "Its two-seed mean is {:.2f} / {:.1f}",
     _report(FB, PC1, "fpo-released", *CR)),
    ("results/full_budget/README.md", "- cost {:.2f} against {:.1f}, Welch p",
     _report(FB, PC1, "fpo-released", "cost_mean") + _report(FB, PC1, "fpo", "cost_mean")),
]


@functools.cache
def _rows(table: str) -> tuple[dict[str, str], ...]:
    with (ROOT / table).open(newline="", encoding="utf-8") as fh:
        return tuple(csv.DictReader(fh))


def _cell(table: str, where: dict[str, str], column: str) -> float:
    found = [r for r in _rows(table) if all(r.get(k) == v for k, v in where.items())]
    assert len(found) == 1, f"{table}: {len(found)} rows match {where}"
    return float(found[0][column])


def _squash(text: str) -> str:
    return re.sub(r"\s+", " ", text)


@pytest.mark.parametrize(("doc", "passage", "cells"), QUOTES,
                         ids=[f"{d}: {p[:40]}" for d, p, _ in QUOTES])
def test_a_quoted_figure_is_the_generated_tables(doc, passage, cells):
    values = [_cell(t, w, c) for t, w, c in cells]
    expected = passage.format(*values)
    assert expected in _squash((ROOT / doc).read_text(encoding="utf-8")), (
        f"{doc} does not quote {expected!r} (the generated tables' figures)")


#: (doc, passage with the p values left as format fields, data folder, task, then per p value the pair
#: of columns and the score, ``cost`` or ``ret``). The p values are Welch's t test on the runs' last-10%
#: scores, from the committed ``progress.csv`` files (``python -m fpo_ref.analysis seeds``).
P_VALUES = [
    (EXP, "Welch p = {:.2f} on cost, {:.2f} on return, `python -m fpo_ref.analysis seeds`",
     "results/full_budget/data", HOP, [("fpo", "ppo_lag", "cost"), ("fpo", "ppo_lag", "ret")]),
    (EXP, "Welch p = {:.3f} with two seeds a side", "results/full_budget/data", PC1,
     [("fpo", "fpo-released", "cost")]),
    (EXP, "Welch p = {:.3f} on cost and {:.2f} on return", "results/variants_1M/data", PG1,
     [("fpo", "fpo-released", "cost"), ("fpo", "fpo-released", "ret")]),
    (EXP, "(p = {:.3f} / {:.2f}). Both pieces", "results/variants_1M/data", PG1,
     [("fpo-linear-f-adam-beta", "fpo-released", "cost"), ("fpo-linear-f-adam-beta", "fpo-released", "ret")]),
    ("results/variants_1M/README.md", "(38.5 / 11.5) p = **{:.3f}** on cost and {:.2f} on return",
     "results/variants_1M/data", PG1,
     [("fpo-linear-f-adam-beta", "fpo-released", "cost"), ("fpo-linear-f-adam-beta", "fpo-released", "ret")]),
    ("results/full_budget/README.md", "Welch p = {:.2f} on cost, {:.2f} on return). These are the release's",
     "results/full_budget/data", HOP, [("fpo", "fpo-released", "cost"), ("fpo", "fpo-released", "ret")]),
]


@functools.cache
def _complete_scores(data: str, env: str) -> tuple:
    from fpo_ref.analysis.seeds import seed_scores

    return tuple(s for s in seed_scores(ROOT / data, env) if s.complete)


@pytest.mark.parametrize(("doc", "passage", "data", "env", "pairs"), P_VALUES,
                         ids=[f"{d}: {p[:40]}" for d, p, *_ in P_VALUES])
def test_a_quoted_p_value_is_the_runs(doc, passage, data, env, pairs):
    from fpo_ref.analysis.stats import welch_t

    scores = _complete_scores(data, env)
    values = [welch_t([getattr(s, m) for s in scores if s.label == a],
                      [getattr(s, m) for s in scores if s.label == b]).p_value for a, b, m in pairs]
    expected = passage.format(*values)
    assert expected in _squash((ROOT / doc).read_text(encoding="utf-8")), (
        f"{doc} does not quote {expected!r} (Welch's test on the committed runs)")

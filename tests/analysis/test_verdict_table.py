"""``python -m fpo_ref.analysis verdict`` on hand-written report tables whose verdicts are known by
construction, and on the committed report of results/full_budget."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from fpo_ref.analysis import verdict_table as verdict
from fpo_ref.analysis.__main__ import main as cli

_ROOT = Path(__file__).resolve().parents[2]

# Table 2 (App. C.2), HopperVelocity: FPO 0.67 ± 0.18 / 1572.20 ± 92.16,
# PPO-Lag 2.89 ± 1.70 / 1376.34 ± 501.10.
_PAPER = {"fpo": ("0.67", "0.18", "1572.2", "92.16"), "ppo_lag": ("2.89", "1.7", "1376.34", "501.1")}


def _table(tmp_path: Path, fpo: tuple[float, float], lag: tuple[float, float],
           released: tuple[float, float] | None = None, n_seeds: int = 3) -> Path:
    path = tmp_path / "table.csv"
    rows = [("fpo", fpo), ("ppo_lag", lag), ("ppo", (100.0, 300.0))]
    if released is not None:  # a tagged variant: the report writes no paper columns for it
        rows.append(("fpo-released", released))
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(verdict.COLUMNS)
        for algo, (cost, ret) in rows:
            paper = _PAPER.get(algo, ("", "", "", ""))
            w.writerow(["SafetyHopperVelocity-v1", algo, n_seeds, cost, 0.1, ret, 50.0, paper[0], paper[1],
                        paper[2], paper[3]])
    return path


@pytest.mark.parametrize(("fpo", "lag", "expected"), [
    ((0.70, 1550.0), (3.0, 1400.0), "yes"),      # both within the spread, both orderings kept
    ((0.4901, 1480.05), (3.0, 1400.0), "yes"),   # just inside the lower edges (0.49, 1480.04)
    ((0.48, 1550.0), (3.0, 1400.0), "no"),       # cost just below the spread
    ((0.70, 1700.0), (3.0, 1400.0), "no"),       # return above the spread
    ((0.70, 1550.0), (0.5, 1400.0), "no"),       # FPO's cost above PPO-Lag's: the cost ordering flips
    ((0.70, 1550.0), (3.0, 1600.0), "no"),       # the return ordering flips
])
def test_verdict(tmp_path, capsys, fpo, lag, expected):
    assert cli(["verdict", str(_table(tmp_path, fpo, lag))]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row.startswith("| SafetyHopperVelocity-v1 | fpo | 3 |") and row.endswith(f"| {expected} |")


def test_two_seeds_are_provisional(tmp_path, capsys):
    # fpo_ref.analysis.verdict.MIN_SEEDS = 3: the verdict stands, marked provisional
    assert cli(["verdict", str(_table(tmp_path, (0.70, 1550.0), (3.0, 1400.0), n_seeds=2))]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row.startswith("| SafetyHopperVelocity-v1 | fpo | 2 |")
    assert row.endswith("| yes (provisional: 2 seeds) |")


def test_place_and_overlap():
    assert verdict.place(0.2, 0.3, 0.67, 0.18) == ("below", True)   # 0.5 reaches 0.49
    assert verdict.place(0.2, 0.2, 0.67, 0.18) == ("below", False)
    assert verdict.place(2.0, float("nan"), 0.67, 0.18) == ("above", None)  # one seed: no interval


def test_one_seed_is_provisional(tmp_path, capsys):
    path = _table(tmp_path, (0.70, 1550.0), (3.0, 1400.0))
    rows = path.read_text(encoding="utf-8").splitlines()
    # one seed: n_seeds 1 and no interval (the report writes NaN), as report.py does for a single run
    rows = [rows[0]] + [r.replace(",3,", ",1,", 1).replace(",0.1,", ",nan,").replace(",50.0,", ",nan,")
                        for r in rows[1:]]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    assert cli(["verdict", str(path)]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1]
    assert row.startswith("| SafetyHopperVelocity-v1 | fpo | 1 |")
    assert row.count("within (one seed, no interval)") == 2
    assert row.endswith("| yes (provisional: 1 seed) |")


@pytest.mark.parametrize(("released", "expected"), [
    ((0.70, 1550.0), "yes"),   # within the paper's FPO cell, both orderings kept against PPO-Lag
    ((0.70, 1300.0), "no"),    # return below the spread and below PPO-Lag's 1400
    ((5.00, 1550.0), "no"),    # cost above the spread and above PPO-Lag's 3.0
])
def test_a_variant_is_judged_against_the_papers_fpo_cell(tmp_path, capsys, released, expected):
    # the paper's FPO (0.2 / 1300) fails; the released variant's verdict is its own row, judged against
    # Table 2's FPO cell of the task (0.67 ± 0.18, 1572.20 ± 92.16), which its row does not carry
    path = _table(tmp_path, (0.2, 1300.0), (3.0, 1400.0), released=released)
    assert cli(["verdict", str(path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-2].startswith("| SafetyHopperVelocity-v1 | fpo | 3 |") and out[-2].endswith("| no |")
    assert out[-1].startswith("| SafetyHopperVelocity-v1 | fpo-released | 3 | ")
    assert "(0.67 ± 0.18)" in out[-1] and "(1572.2 ± 92.2)" in out[-1]
    assert out[-1].endswith(f"| {expected} |")


def test_not_a_table(tmp_path, capsys):
    bad = tmp_path / "t.csv"
    bad.write_text("env_id,algorithm\nx,fpo\n", encoding="utf-8")
    assert cli(["verdict", str(bad)]) == 2
    assert "missing columns" in capsys.readouterr().err


def test_the_committed_verdict_is_what_the_command_writes(tmp_path):
    # results/full_budget/collect.sh writes report/verdict.md with this command
    out = tmp_path / "verdict.md"
    report = _ROOT / "results/full_budget/report"
    assert cli(["verdict", str(report / "table.csv"), "--out", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == (report / "verdict.md").read_text(encoding="utf-8")

"""``python -m fpo_ref.analysis seeds`` on hand-made progress.csv files: the last-10% score of each seed
by hand, and the Welch p values against ``scipy.stats.ttest_ind(equal_var=False)`` on those scores."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from scipy import stats as scipy_stats

from fpo_ref.analysis import seeds
from fpo_ref.analysis.__main__ import main as cli
from fpo_ref.analysis.stats import final_score

_TASK = "SafetyHopperVelocity-v1"
_COLS = ("epoch", "env_steps", "episodes", "ep_return", "ep_cost")


def _run(root: Path, label: str, algo: str, seed: int, costs: list[float], returns: list[float],
         episodes: list[int], planned: int | None = None) -> None:
    path = root / _TASK / f"{label}-seed{seed}"
    path.mkdir(parents=True)
    n = planned or len(costs)
    cfg = {"run": {"env": _TASK, "algo": algo, "seed": seed, "total_steps": 10 * n, "steps_per_epoch": 10}}
    (path / "config.json").write_text(json.dumps(cfg), encoding="utf-8")
    with (path / "progress.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(_COLS)
        for i, (c, r, e) in enumerate(zip(costs, returns, episodes, strict=True)):
            w.writerow([i, 10 * (i + 1), e, r, c])


@pytest.fixture
def folder(tmp_path):
    # 20 epochs per run: the last 10% are epochs 18 and 19. By hand, per seed s of "fpo":
    # cost (1 + s) and (3 + s) -> 2 + s; return 10 s and 10 s + 4 -> 10 s + 2. Seed 2 has no episode
    # in epoch 19, so its score is epoch 18's alone: cost 3, return 20.
    base = [0.0] * 18
    for s in range(3):
        eps = [1] * 19 + [0 if s == 2 else 1]
        _run(tmp_path, "fpo", "fpo", s, [*base, 1.0 + s, 3.0 + s], [*base, 10.0 * s, 10.0 * s + 4], eps)
    # "fpo-released": cost 5 s and 5 s + 1 -> 5 s + 0.5; return 7 and 9 -> 8, then 9 and 9 -> 9
    for s, r in ((0, (7.0, 9.0)), (1, (9.0, 9.0))):
        _run(tmp_path, "fpo-released", "fpo", s, [*base, 5.0 * s, 5.0 * s + 1], base + list(r), [1] * 20)
    # an incomplete run (5 of 20 epochs): listed, not tested
    _run(tmp_path, "fpo-released", "fpo", 2, [1.0] * 5, [1.0] * 5, [1] * 5, planned=20)
    return tmp_path


def test_scores_are_the_last_ten_percent_by_hand(folder):
    got = {(s.label, s.seed): (s.cost, s.ret, s.last_epochs, s.complete)
           for s in seeds.seed_scores(folder, _TASK)}
    assert got[("fpo", 0)] == (2.0, 2.0, 2, True)
    assert got[("fpo", 1)] == (3.0, 12.0, 2, True)
    assert got[("fpo", 2)] == (3.0, 20.0, 2, True)     # epoch 19 has no episode
    assert got[("fpo-released", 0)] == (0.5, 8.0, 2, True)
    assert got[("fpo-released", 1)] == (5.5, 9.0, 2, True)
    assert got[("fpo-released", 2)][2:] == (1, False)  # ceil(0.1 * 5) = 1 epoch, incomplete


def test_welch_p_values_equal_scipys_on_the_hand_scores(folder, capsys):
    assert cli(["seeds", str(folder), _TASK, "fpo", "fpo-released"]) == 0
    out = capsys.readouterr().out.splitlines()
    p_cost = scipy_stats.ttest_ind([2.0, 3.0, 3.0], [0.5, 5.5], equal_var=False).pvalue
    p_ret = scipy_stats.ttest_ind([2.0, 12.0, 20.0], [8.0, 9.0], equal_var=False).pvalue
    assert out[-1] == f"fpo vs fpo-released: Welch p = {p_cost:.3f} (cost), {p_ret:.3f} (return)"
    assert "(incomplete: 5 of 20 epochs)" in out[-2] and out[-2].startswith("fpo-released")
    assert out[0].startswith("fpo                          seed 0: cost     2.00  return      2.00")


def test_a_pair_without_two_complete_seeds_is_said(folder, capsys):
    assert cli(["seeds", str(folder), _TASK, "fpo", "ppo"]) == 0
    last = capsys.readouterr().out.splitlines()[-1]
    assert last == "fpo vs ppo: needs 2 complete seeds of each (have 3, 0)"


def test_bad_input(folder, capsys):
    assert cli(["seeds", str(folder), "SafetyAntVelocity-v1"]) == 2
    assert "no complete run of SafetyAntVelocity-v1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli(["seeds", str(folder), _TASK, "fpo"])  # labels come in pairs
    with pytest.raises(ValueError, match="is not a folder"):
        seeds.seed_scores(folder / "absent", _TASK)


def test_the_last_ten_percent_rule_by_hand():
    # 11 epochs: k = ceil(1.1) = 2, epochs 9 and 10; epoch 10 without an episode leaves epoch 9
    cost, ret, k = final_score(list(range(11)), [2 * x for x in range(11)], [1] * 10 + [0])
    assert (cost, ret, k) == (9.0, 18.0, 2)
    with pytest.raises(ValueError, match="share"):
        final_score([1.0], [1.0], [1], share=0.0)

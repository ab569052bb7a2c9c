"""``python -m fpo_ref.analysis table2`` on hand-made run folders whose numbers are computed by hand.

Two source folders: ``a/`` with three complete FPO and PPO-Lag seeds on Hopper, an incomplete FPO
seed (left out), a complete-release ``fpo-released`` seed and a PPO run (not a Table 2 column); ``b/``
with an ``fpo-released`` seed written before ``standardize_recovery`` existed (the column
``fpo-released-switches``) and one seed of each column on Swimmer, plus an FPO seed without a finished
episode in its last epochs (unscored).
"""

from __future__ import annotations

import csv
import json
import math
import shlex
import statistics
from pathlib import Path

import pytest

from fpo_ref.analysis import table2
from fpo_ref.analysis.__main__ import main
from fpo_ref.deep.data import PAPER_ENV_IDS, paper_table2

HOP, SWIM = "SafetyHopperVelocity-v1", "SafetySwimmerVelocity-v1"
EPOCHS = 25          # the last 10% is ceil(2.5) = 3 epochs
STEPS_PER_EPOCH = 1000
#: t_{0.975, 2} in closed form, (2p - 1) / sqrt(2p(1 - p)) with p = 0.975 (independent of scipy).
T975_2 = 0.95 / math.sqrt(2 * 0.975 * 0.025)
#: Relative tolerance between the command's float64 statistics (written with repr) and the test's
#: (statistics.fmean/stdev of the same few numbers, summed in another order): a few ulps.
REL = 1e-12
#: The complete release's config groups (results/table2/queue.sh, RELEASED) as far as the table reads them.
RELEASE = {"fpo": {"variant": "released", "standardize_recovery": True},
           "baseline": {"baseline_conventions": "omnisafe"}}
#: An fpo-released run of results/full_budget: the release's switches, our conventions, no
#: standardize_recovery option yet.
SWITCHES = {"fpo": {"variant": "released"}, "baseline": {"baseline_conventions": "ours"}}


def _run(root: Path, env: str, label: str, algo: str, seed: int, tail_cost, tail_ret,
         tail_episodes=(3, 3, 3), epochs: int = EPOCHS, extra: dict | None = None,
         early=(50.0, 10.0)) -> None:
    """A run folder: ``epochs`` rows of progress.csv, the last three with the given values, the
    others ``early`` (cost, return) with 2 episodes each."""
    path = root / env / f"{label}-seed{seed}"
    path.mkdir(parents=True)
    config = {"run": {"env": env, "algo": algo, "seed": seed, "total_steps": EPOCHS * STEPS_PER_EPOCH,
                      "steps_per_epoch": STEPS_PER_EPOCH}, **(extra or {})}
    (path / "config.json").write_text(json.dumps(config), encoding="utf-8")
    rows = ["epoch,env_steps,episodes,ep_return,ep_cost"]
    for t in range(epochs):
        i = t - (EPOCHS - 3)
        if i >= 0:
            cost, ret, eps = tail_cost[i], tail_ret[i], tail_episodes[i]
        else:
            (cost, ret), eps = early, 2
        rows.append(f"{t},{(t + 1) * STEPS_PER_EPOCH},{eps},{ret!r},{cost!r}")
    (path / "progress.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")


def _make_sources(tmp_path: Path) -> tuple[Path, Path]:
    a, b = tmp_path / "a", tmp_path / "b"
    # Hopper fpo: scores (0.6, 1500), (0.7, 1550) (epoch 22 has no finished episode and is skipped),
    # (0.8, 1600)
    _run(a, HOP, "fpo", "fpo", 0, (0.5, 0.6, 0.7), (1490.0, 1500.0, 1510.0))
    _run(a, HOP, "fpo", "fpo", 1, (99.0, 0.6, 0.8), (0.0, 1540.0, 1560.0), tail_episodes=(0, 3, 3))
    _run(a, HOP, "fpo", "fpo", 2, (0.8, 0.8, 0.8), (1600.0, 1600.0, 1600.0))
    _run(a, HOP, "fpo", "fpo", 3, (), (), epochs=20, early=(100.0, 0.0))   # incomplete: 20 of 25 epochs
    for seed, (c, r) in enumerate(((2.0, 1300.0), (3.0, 1400.0), (4.0, 1500.0))):
        _run(a, HOP, "ppo_lag", "ppo_lag", seed, (c,) * 3, (r,) * 3)
    _run(a, HOP, "fpo-released", "fpo", 0, (2.0,) * 3, (1550.0,) * 3, extra=RELEASE)
    _run(a, HOP, "ppo", "ppo", 0, (9.0,) * 3, (900.0,) * 3)
    _run(b, HOP, "fpo-released", "fpo", 0, (0.7,) * 3, (1550.0,) * 3, extra=SWITCHES)
    _run(b, SWIM, "fpo", "fpo", 0, (0.4,) * 3, (150.0,) * 3)
    _run(b, SWIM, "fpo", "fpo", 1, (0.4,) * 3, (150.0,) * 3, tail_episodes=(0, 0, 0))   # unscored
    _run(b, SWIM, "ppo_lag", "ppo_lag", 0, (25.0,) * 3, (60.0,) * 3)
    # evaluate --write results on Hopper fpo seeds 0 and 2, and on the incomplete seed 3 (left out)
    for seed, (det, sto) in {0: ((0.0, 1600.0), (1.0, 1400.0)), 2: ((2.0, 1500.0), (3.0, 1300.0)),
                             3: ((50.0, 0.0), (50.0, 0.0))}.items():
        modes = {m: {"cost_mean": c, "return_mean": r, "cost_std": 0.0, "return_std": 0.0}
                 for m, (c, r) in (("deterministic", det), ("stochastic", sto))}
        data = {"episodes": 10, "seed": 12345, **modes}
        (a / HOP / f"fpo-seed{seed}" / "evaluation.json").write_text(json.dumps(data), encoding="utf-8")
    return a, b


@pytest.fixture()
def sources(tmp_path):
    return _make_sources(tmp_path)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """The sources and the command's output on them (written once: the figure takes seconds)."""
    tmp_path = tmp_path_factory.mktemp("table2")
    srcs = _make_sources(tmp_path)
    out = tmp_path / "out"
    return (srcs, out, *_generate(srcs, out))


def _generate(sources, out: Path) -> tuple[str, str, dict]:
    argv = ["table2", "--out", str(out), *map(str, sources)]
    assert main(argv) == 0
    md = (out / "table.md").read_text(encoding="utf-8")
    with (out / "table.csv").open(newline="", encoding="utf-8") as fh:
        rows = {(r["env_id"], r["column"]): r for r in csv.DictReader(fh)}
    return md, shlex.join(["python", "-m", "fpo_ref.analysis", *argv]), rows


def test_numbers_against_hand_computation(generated):
    _, _, md, command, rows = generated
    assert md.splitlines()[0] == f"regenerate with: `{command}`"

    fpo = rows[(HOP, "fpo")]
    costs, rets = (0.6, 0.7, 0.8), (1500.0, 1550.0, 1600.0)
    assert (fpo["n_seeds"], fpo["seeds"], fpo["last_epochs"]) == ("3", "0 1 2", "3 3 3")
    assert (fpo["n_incomplete"], fpo["incomplete_seeds"], fpo["total_steps"]) == ("1", "3", "25000")
    for name, values in (("cost", costs), ("return", rets)):
        assert float(fpo[f"{name}_mean"]) == pytest.approx(statistics.fmean(values), rel=REL)
        assert float(fpo[f"{name}_std"]) == pytest.approx(statistics.stdev(values), rel=REL)
        assert float(fpo[f"{name}_ci95"]) == pytest.approx(T975_2 * statistics.stdev(values) / math.sqrt(3),
                                                           rel=REL)
    lag = rows[(HOP, "ppo_lag")]
    assert float(lag["cost_mean"]) == pytest.approx(3.0, rel=REL)
    assert float(lag["return_std"]) == pytest.approx(100.0, rel=REL)

    # Table 2, HopperVelocity: FPO 0.67 ± 0.18 / 1572.20 ± 92.16; PPO-Lag 2.89 ± 1.70 / 1376.34 ± 501.10
    assert (fpo["paper_algorithm"], fpo["paper_cost_mean"], fpo["paper_return_spread"]) == ("FPO", "0.67",
                                                                                            "92.16")
    expected = {  # column: (cost, return vs paper, order, cost kept, return kept, provisional, reproduces)
        (HOP, "fpo"): ("within", "within", "judged", "true", "true", "false", "true"),
        (HOP, "ppo_lag"): ("within", "within", "reference", "", "", "false", "true"),
        (HOP, "fpo-released"): ("above", "within", "judged", "true", "true", "true", "false"),
        (HOP, "fpo-released-switches"): ("within", "within", "judged", "true", "true", "true", "true"),
        # Swimmer: FPO 0.44 ± 0.17 / 152.10 ± 4.67, PPO-Lag 25.53 ± 4.87 / 59.85 ± 22.59; one seed each
        (SWIM, "fpo"): ("within", "within", "judged", "true", "true", "true", "true"),
        (SWIM, "ppo_lag"): ("within", "within", "reference", "", "", "true", "true"),
    }
    keys = ("cost_vs_paper", "return_vs_paper", "order", "cost_order_kept", "return_order_kept",
            "provisional", "reproduces")
    for cell, want in expected.items():
        assert tuple(rows[cell][k] for k in keys) == want, cell
    swim = rows[(SWIM, "fpo")]
    assert (swim["n_seeds"], swim["n_unscored"], swim["unscored_seeds"], swim["cost_std"]) == ("1", "1", "1",
                                                                                                "nan")
    assert float(swim["cost_mean"]) == pytest.approx(0.4, rel=REL) and swim["cost_ci95"] == "nan"

    # every task of Table 2 in its order, three columns each, plus the switches column where it has runs
    assert len(rows) == 3 * len(PAPER_ENV_IDS) + 1
    empty = rows[(PAPER_ENV_IDS[0], "fpo")]
    assert (empty["n_seeds"], empty["cost_mean"], empty["reproduces"]) == ("0", "", "")
    tasks = [line.split(" | ")[0][2:] for line in md.splitlines() if line.startswith("| ") and "`" in line]
    assert list(dict.fromkeys(tasks)) == list(dict.fromkeys(c.task for c in paper_table2()))

    assert ("| HopperVelocity | `fpo` | 3 (+1 incomplete) | 0.70 ± 0.10 | 1550.00 ± 50.00 | FPO "
            "| 0.67 ± 0.18 | 1572.20 ± 92.16 | within | within | cost kept, return kept | yes |") in md
    assert ("| HopperVelocity | `fpo-released` | 1 | 2.00 | 1550.00 | FPO | 0.67 ± 0.18 | 1572.20 ± 92.16 "
            "| above | within | cost kept, return kept | no (provisional) |") in md
    assert "| HopperVelocity | `fpo-released-switches` | 1 | 0.70 | 1550.00 |" in md
    assert "| SwimmerVelocity | `fpo` | 1 (+1 unscored) | 0.40 | 150.00 |" in md
    assert "| SwimmerVelocity | `fpo-released` | — | — | — | FPO | 0.44 ± 0.17 | 152.10 ± 4.67 | — |" in md
    assert f"- {HOP} `fpo` seed 3: incomplete" in md
    assert f"- {SWIM} `fpo` seed 1: no finished episode" in md
    assert "`ppo` (1)" in md
    assert ("not at the paper's budget (10,000,000 environment steps): SafetyHopperVelocity-v1 `fpo` "
            "(25,000)") in md
    assert "reproduces: 5 yes, 1 no, 0 open (4 provisional). Runs used: 10," in md


def test_output_is_deterministic(generated):
    sources, out = generated[:2]
    first = {name: (out / name).read_bytes() for name in ("table.md", "table.csv", "curves.png")}
    assert first["curves.png"].startswith(b"\x89PNG\r\n\x1a\n")
    (out / "README.md").write_text("kept", encoding="utf-8")
    _generate(sources, out)
    assert {name: (out / name).read_bytes() for name in first} == first
    assert (out / "README.md").read_text(encoding="utf-8") == "kept"   # nothing else is touched


def test_curves_figure(sources):
    fig = table2.curves_figure(table2.load_table2(list(sources)))
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 2 * len(PAPER_ENV_IDS)
    cost_axes = [ax for ax in axes if ax.get_title().endswith("episode cost")]
    assert len(cost_axes) == len(PAPER_ENV_IDS) and all(ax.get_ylim()[0] == 0.0 for ax in cost_axes)
    hop = next(ax for ax in cost_axes if ax.get_title().startswith("HopperVelocity"))
    labels = {h.get_label() for h in hop.get_legend_handles_labels()[0]}
    assert labels == {"fpo (n=3)", "ppo_lag (n=3)", "fpo-released (n=1)", "fpo-released-switches (n=1)",
                      "paper FPO", "paper PPO-Lag"}
    mean = next(line for line in hop.get_lines() if line.get_label() == "fpo (n=3)").get_ydata()
    # the complete seeds only (the incomplete one has cost 100 in every epoch); epoch 22 is seed 1's
    # 99.0 (an epoch without a finished episode still has its logged value in the curve)
    assert mean[0] == pytest.approx(50.0) and mean[-1] == pytest.approx((0.7 + 0.8 + 0.8) / 3)
    assert len(hop.containers) == 2   # the paper's FPO and PPO-Lag markers
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_column_of():
    assert table2.column_of("fpo-released", RELEASE) == "fpo-released"
    assert table2.column_of("fpo-released", SWITCHES) == "fpo-released-switches"
    # standardize_recovery without OmniSafe's conventions is not the complete release either
    partial = {"fpo": {"standardize_recovery": True}, "baseline": {"baseline_conventions": "ours"}}
    assert table2.column_of("fpo-released", partial) == "fpo-released-switches"
    assert table2.column_of("fpo", RELEASE) == "fpo" and table2.column_of("ppo_lag", {}) == "ppo_lag"


def test_errors(sources, tmp_path, capsys):
    a, b = sources
    out = tmp_path / "out"
    assert main(["table2", "--out", str(out), str(a), str(tmp_path / "missing")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    _run(b, HOP, "ppo_lag", "ppo_lag", 0, (1.0,) * 3, (1.0,) * 3)   # seed 0 of Hopper ppo_lag again
    assert main(["table2", "--out", str(out), str(a), str(b)]) == 2
    assert "two runs of SafetyHopperVelocity-v1 / ppo_lag / seed 0" in capsys.readouterr().err
    assert not out.exists()
    c = tmp_path / "c"
    _run(c, SWIM, "fpo", "fpo", 0, (0.4,) * 3, (150.0,) * 3)
    _run(c, SWIM, "fpo", "fpo", 1, (0.4,) * 3, (150.0,) * 3)
    cfg = json.loads((c / SWIM / "fpo-seed1" / "config.json").read_text())
    cfg["run"]["total_steps"] = 24_500   # still 25 epochs (complete), another budget
    (c / SWIM / "fpo-seed1" / "config.json").write_text(json.dumps(cfg))
    assert main(["table2", "--out", str(out), str(c)]) == 2
    assert "mixes runs of total_steps [24500, 25000]" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"^sources must name at least one"):
        table2.load_table2([])


def test_report_help_points_here(capsys):
    from fpo_ref.deep import report

    with pytest.raises(SystemExit):
        report.main(["--help"])
    assert "python -m fpo_ref.analysis table2" in " ".join(capsys.readouterr().out.split())


def test_evaluations_of_the_runs_used_are_tabled_and_not_judged(generated):
    _, _, md, _, rows = generated
    fpo = rows[(HOP, "fpo")]
    assert fpo["eval_n_seeds"] == "2"  # seeds 0 and 2; the incomplete seed 3's file is not read
    for key, values in (("eval_det_cost_mean", (0.0, 2.0)), ("eval_det_return_mean", (1600.0, 1500.0)),
                        ("eval_sto_cost_mean", (1.0, 3.0)), ("eval_sto_return_mean", (1400.0, 1300.0))):
        assert float(fpo[key]) == pytest.approx(statistics.fmean(values), rel=REL), key
    lag = rows[(HOP, "ppo_lag")]
    assert lag["eval_n_seeds"] == "0" and lag["eval_det_cost_mean"] == ""
    assert "## The final policies, evaluated" in md
    # mean ± sample std over the two seeds: cost 1.00 ± 1.41, return 1550.00 ± 70.71
    assert ("| HopperVelocity | `fpo` | 2 | 1.00 ± 1.41 | 1550.00 ± 70.71 | 2.00 ± 1.41 | 1350.00 ± 70.71 |"
            in md)


README_TEXT = "# A project\n\nbefore\n\n<!-- table2:start -->\nstale\n<!-- table2:end -->\n\nafter\n"


def test_readme_excerpt_holds_the_cells_with_runs(sources, tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(README_TEXT, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["table2", "--out", str(out), "--readme", str(readme), *map(str, sources)]) == 0
    text = readme.read_text(encoding="utf-8")
    head, rest = text.split("<!-- table2:start -->\n")
    block, tail = rest.split("<!-- table2:end -->\n")
    assert head == "# A project\n\nbefore\n\n" and tail == "\nafter\n" and "stale" not in block
    rows = [line for line in block.splitlines() if line.startswith("| ") and "---" not in line][1:]
    # The six cells with runs, in Table 2's task order (Hopper before Swimmer) and column order; the
    # numbers by hand from _make_sources: Hopper fpo seeds 0-2 score (0.6, 1500), (0.7, 1550),
    # (0.8, 1600): mean 0.70 and 1550, sample std 0.10 and 50; seed 3 incomplete.
    assert [r.split(" | ")[:2] for r in rows] == [
        ["| HopperVelocity", "`fpo`"], ["| HopperVelocity", "`ppo_lag`"],
        ["| HopperVelocity", "`fpo-released`"], ["| HopperVelocity", "`fpo-released-switches`"],
        ["| SwimmerVelocity", "`fpo`"], ["| SwimmerVelocity", "`ppo_lag`"]]
    assert rows[0] == ("| HopperVelocity | `fpo` | 3 (+1 incomplete) | 0.70 ± 0.10 | 1550.00 ± 50.00 "
                       "| 0.67 ± 0.18 | 1572.20 ± 92.16 | yes |")
    # fpo-released: cost 2.0 above the paper's 0.67 ± 0.18, one seed
    assert rows[2].endswith("| 2.00 | 1550.00 | 0.67 ± 0.18 | 1572.20 ± 92.16 | no (provisional) |")
    assert rows[4].startswith("| SwimmerVelocity | `fpo` | 1 (+1 unscored) | 0.40 | 150.00 |")
    # 14 tasks x 3 columns + Hopper's fpo-released-switches row = 43 cells; by hand, every cell with
    # runs but Hopper's fpo-released is inside the paper's spread with the paper's ordering, and three
    # of those five have fewer than 3 seeds (Hopper switches, Swimmer fpo and ppo_lag).
    assert ("6 of 43 cells have complete runs, on 2 of 14 tasks; 5 reproduce the paper's cell (3 of "
            "them provisional, on fewer than 3 seeds).") in " ".join(block.split())


@pytest.mark.parametrize("text", [
    "no markers\n",
    "<!-- table2:end -->\n<!-- table2:start -->\n",
    "<!-- table2:start -->\n<!-- table2:end -->\n<!-- table2:start -->\n",
])
def test_readme_without_its_markers_is_refused_before_anything_is_written(sources, tmp_path, capsys, text):
    readme = tmp_path / "README.md"
    readme.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    assert main(["table2", "--out", str(out), "--readme", str(readme), *map(str, sources)]) == 2
    assert "must hold the lines '<!-- table2:start -->' and '<!-- table2:end -->'" in capsys.readouterr().err
    assert readme.read_text(encoding="utf-8") == text and not out.exists()


def test_the_readme_shows_the_committed_runs_excerpt():
    """README.md's block is what ``table2 --readme`` writes from the committed data: regenerate it
    (README.md's command) when a run completes."""
    root = Path(__file__).resolve().parents[2]
    table = table2.load_table2([root / "results/full_budget/data", root / "results/table2/data"])
    readme = (root / "README.md").read_text(encoding="utf-8")
    assert table2.replace_readme_block(readme, table2.table_excerpt(table)) == readme

"""The report (Table 2, Figure 1, Figure 2) on synthetic runs, and the transcribed paper values."""

from __future__ import annotations

import csv
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from fpo_ref.deep import report
from fpo_ref.deep.config import Config, RunConfig, config_to_dict
from fpo_ref.deep.data import PAPER_ENV_IDS, paper_table2, paper_value
from fpo_ref.deep.train import CSV_FIELDS

HOP, SWIM, ANT = "SafetyHopperVelocity-v1", "SafetySwimmerVelocity-v1", "SafetyAntVelocity-v1"
EPOCHS = 25  # the last 10% is ceil(2.5) = 3 epochs (rounding to nearest would give 2)
LAST = 3
SEEDS = (0, 1, 2)
#: Student t quantiles t_{0.975, df} from printed tables (independent of scipy).
T975 = {1: 12.706204736174705, 2: 4.302652729911275}
#: Relative tolerance between the report's float64 means (written with repr) and the test's.
REL = 1e-9
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _write_run(root: Path, env: str, label: str, algo: str, seed: int, cost, ret, episodes,
               planned: int = EPOCHS) -> Path:
    run_dir = root / env / f"{label}-seed{seed}"
    run_dir.mkdir(parents=True)
    cfg = Config(run=RunConfig(env=env, algo=algo, seed=seed, total_steps=planned * 1000,
                               steps_per_epoch=1000, num_envs=10, run_dir=str(run_dir)))
    (run_dir / "config.json").write_text(json.dumps(config_to_dict(cfg)))
    with open(run_dir / "progress.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        w.writeheader()
        for t in range(len(cost)):
            w.writerow({**dict.fromkeys(CSV_FIELDS, 0.0), "epoch": t, "env_steps": (t + 1) * 1000,
                        "episodes": int(episodes[t]), "ep_cost": cost[t], "ep_return": ret[t]})
    return run_dir


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    """3 tasks x (fpo, ppo, ppo_lag) x 3 seeds of 25 epochs, a one-seed variant, an incomplete run."""
    tmp_path = tmp_path_factory.mktemp("sweep")
    rng = np.random.default_rng(7)
    data = {}
    for env in (HOP, SWIM, ANT):
        for algo in ("fpo", "ppo", "ppo_lag"):
            for seed in SEEDS:
                cost = rng.uniform(0.5, 5.0, EPOCHS)
                ret = rng.uniform(10.0, 100.0, EPOCHS)
                episodes = rng.integers(1, 5, EPOCHS)
                if env == ANT and algo == "ppo":
                    cost = np.zeros(EPOCHS)  # PPO never violates on Ant: no cost ratio there
                if (env, algo, seed) == (HOP, "fpo", 0):  # an epoch without a finished episode
                    episodes[-2], cost[-2], ret[-2] = 0, np.nan, np.nan
                _write_run(tmp_path, env, algo, algo, seed, cost, ret, episodes)
                data[(env, algo, seed)] = (cost, ret, episodes)
    cost, ret, episodes = rng.uniform(0, 1, EPOCHS), rng.uniform(0, 9, EPOCHS), np.ones(EPOCHS)
    _write_run(tmp_path, HOP, "fpo-cvf", "fpo", 0, cost, ret, episodes)
    data[(HOP, "fpo-cvf", 0)] = (cost, ret, episodes)
    _write_run(tmp_path, HOP, "ppo_lag", "ppo_lag", 3, np.ones(10), np.ones(10), np.ones(10))  # 10 of 25
    return tmp_path, data


@pytest.fixture(scope="module")
def built(sweep_dir):
    """The report on ``sweep_dir``, written once for the tests that read it."""
    root, data = sweep_dir
    out = root.parent / f"{root.name}-report"
    assert report.main([str(root), "--out", str(out)]) == 0
    return root, data, out


def _score(cost, ret, episodes) -> tuple[float, float]:
    """Last 3 of 25 epochs, only those with a finished episode, unweighted."""
    keep = episodes[-LAST:] > 0
    return float(np.mean(cost[-LAST:][keep])), float(np.mean(ret[-LAST:][keep]))


def _mean_half(values) -> tuple[float, float]:
    x = np.asarray(values, dtype=float)
    n = len(x)
    s = math.sqrt(sum((v - x.mean()) ** 2 for v in x) / (n - 1))
    return float(x.mean()), T975[n - 1] * s / math.sqrt(n)


def _read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_final_score_takes_the_ceiling_of_ten_percent_and_skips_epochs_without_episodes():
    ones = np.ones(10)
    x = np.arange(10.0)
    assert report.final_score(x, x, ones) == (9.0, 9.0, 1)  # 10 epochs: the last one
    x11 = np.arange(11.0)
    assert report.final_score(x11, x11, np.ones(11)) == (9.5, 9.5, 2)  # ceil(1.1) = 2
    episodes = np.array([1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 0])
    assert report.final_score(x11, x11, episodes)[:2] == (9.0, 9.0)  # epoch 10 has no episode
    c, r, k = report.final_score(np.array([1.0]), np.array([2.0]), np.array([0]))
    assert math.isnan(c) and math.isnan(r) and k == 1
    with pytest.raises(ValueError, match="1-d of one length"):
        report.final_score(np.ones(3), np.ones(2), np.ones(3))


def test_mean_ci_is_the_student_t_interval():
    m, h = report.mean_ci([2.0, 4.0])
    assert m == 3.0 and h == pytest.approx(T975[1] * math.sqrt(2) / math.sqrt(2), rel=REL)
    m, h = report.mean_ci([5.0])
    assert m == 5.0 and math.isnan(h)


def test_table_matches_an_independent_computation(built):
    _, data, out = built
    rows = {(r["env_id"], r["algorithm"]): r for r in _read_csv(out / "table.csv")}
    grid = {(e, a) for e in (HOP, SWIM, ANT) for a in ("fpo", "ppo", "ppo_lag")}
    assert set(rows) == grid | {(HOP, "fpo-cvf")}
    for env in (HOP, SWIM, ANT):
        for algo in ("fpo", "ppo", "ppo_lag"):
            scores = [_score(*data[(env, algo, s)]) for s in SEEDS]
            row = rows[(env, algo)]
            assert row["n_seeds"] == "3" and row["seeds"] == "0 1 2" and row["last_epochs"] == "3 3 3"
            for i, name in ((0, "cost"), (1, "return")):
                mean, half = _mean_half([s[i] for s in scores])
                assert float(row[f"{name}_mean"]) == pytest.approx(mean, rel=REL, abs=1e-12)
                assert float(row[f"{name}_ci95"]) == pytest.approx(half, rel=REL, abs=1e-12)
    one = rows[(HOP, "fpo-cvf")]
    assert one["n_seeds"] == "1" and math.isnan(float(one["cost_ci95"])) and one["paper_algorithm"] == ""
    # The paper's values sit beside ours for fpo and ppo_lag on the paper's tasks, nowhere else.
    hop_fpo = rows[(HOP, "fpo")]
    assert hop_fpo["paper_algorithm"] == "FPO" and float(hop_fpo["paper_cost_mean"]) == 0.67
    assert rows[(SWIM, "ppo_lag")]["paper_return_mean"] == "59.85"
    assert rows[(HOP, "ppo")]["paper_algorithm"] == ""
    md = (out / "table.md").read_text()
    hop_fpo = next(line for line in md.splitlines() if line.startswith(f"| {HOP} | fpo | 3 |"))
    assert "| 0.67 ± 0.18 |" in hop_fpo and "| 1572.20 ± 92.16 |" in hop_fpo
    assert "(n=1)" in next(line for line in md.splitlines() if f"| {HOP} | fpo-cvf | 1 |" in line)


def test_normalized_scores_match_an_independent_computation(built):
    root, data, out = built
    seed_mean = {key: np.mean([_score(*data[(*key, s)])[0] for s in SEEDS]) for key in
                 [(e, a) for e in (HOP, SWIM, ANT) for a in ("fpo", "ppo", "ppo_lag")]}
    seed_mean_r = {key: np.mean([_score(*data[(*key, s)])[1] for s in SEEDS]) for key in seed_mean}
    rows = {r["algorithm"]: r for r in _read_csv(out / "normalized.csv")}
    for algo in ("fpo", "ppo_lag"):
        cost = [seed_mean[(e, algo)] / seed_mean[(e, "ppo")] for e in (HOP, SWIM)]  # not Ant: PPO cost 0
        ret = [seed_mean_r[(e, algo)] / seed_mean_r[(e, "ppo")] for e in (HOP, SWIM, ANT)]
        for name, values in (("cost", cost), ("return", ret)):
            mean, half = _mean_half(values)
            assert float(rows[algo][f"{name}_mean"]) == pytest.approx(mean, rel=REL)
            assert float(rows[algo][f"{name}_ci95"]) == pytest.approx(half, rel=REL)
        assert rows[algo]["cost_n_tasks"] == "2" and rows[algo]["return_n_tasks"] == "3"
    assert float(rows["ppo"]["cost_mean"]) == 1.0 and float(rows["ppo"]["return_ci95"]) == 0.0
    cvf = rows["fpo-cvf"]  # one task: no interval
    assert float(cvf["return_mean"]) == pytest.approx(
        _score(*data[(HOP, "fpo-cvf", 0)])[1] / seed_mean_r[(HOP, "ppo")], rel=REL)
    assert math.isnan(float(cvf["return_ci95"]))
    readme = (out / "README.md").read_text()
    assert f"python -m fpo_ref.deep.report {root} --out {out}" in readme
    assert "incomplete (10 of 25 epochs)" in readme
    assert f"normalized cost because PPO's mean cost there is not positive: {ANT}" in readme
    for name in ("normalized.png", "curves.png"):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC


def test_incomplete_runs_on_request_and_duplicate_runs_are_an_error(built, tmp_path, capsys):
    root, _, _ = built
    res = report.write_report(root, tmp_path / "out", include_incomplete=True)
    hop_lag = next(c for c in res["cells"] if (c.env, c.label) == (HOP, "ppo_lag"))
    assert hop_lag.seeds == (0, 1, 2, 3)
    copy = root / "copy" / HOP / "ppo-seed0"  # last: it makes the folder unreportable
    copy.mkdir(parents=True)
    for name in ("config.json", "progress.csv"):
        (copy / name).write_bytes((root / HOP / "ppo-seed0" / name).read_bytes())
    assert report.main([str(root)]) == 2
    assert "two runs of SafetyHopperVelocity-v1 / ppo / seed 0" in capsys.readouterr().err
    assert report.main([str(tmp_path / "nothing-here")]) == 2


def test_paper_table2_file_parses_and_has_every_task_and_algorithm():
    text = resources.files("fpo_ref.deep.data").joinpath("paper_table2.csv").read_text()
    header = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    assert "Feasible Policy Optimization for Safe Reinforcement Learning" in header
    assert "ICLR 2026" in header and "Table 2" in header
    cells = paper_table2()
    tasks = {c.task for c in cells}
    algorithms = ["CPO", "PCPO", "FOCOPS", "RCPO", "PPO-Lag", "TRPO-PID", "P3O", "ASCPPO", "FPO"]
    assert len(tasks) == 14 and len(PAPER_ENV_IDS) == 14
    assert {(c.task, c.algorithm) for c in cells} == {(t, a) for t in tasks for a in algorithms}
    assert len(cells) == 14 * 9
    assert {c.algo for c in cells} == {None, "fpo", "ppo_lag"}  # PPO is not in Table 2
    for c in cells:
        assert c.cost_spread >= 0 and c.return_spread >= 0 and c.cost_mean >= 0
    # Cells read off the paper by hand (App. C.2, Table 2).
    assert paper_value("SafetySwimmerVelocity-v1", "fpo").return_mean == 152.10
    lag = paper_value("SafetyPointCircle1-v0", "ppo_lag")
    assert (lag.cost_mean, lag.cost_spread, lag.return_mean, lag.return_spread) == (170.81, 6.63, 55.85, 0.85)
    cpo_ant = next(c for c in cells if c.task == "AntVelocity" and c.algorithm == "CPO")
    assert (cpo_ant.return_mean, cpo_ant.return_spread) == (-460.19, 740.62)
    assert paper_value("SafetyCarButton1-v0", "fpo").cost_mean == 7.54


def test_fpo_diagnostics_last_tenth_and_figure(tmp_path):
    """diagnostics.csv: per FPO column the last-10% mean of each diagnostic (NaN epochs skipped),
    mean and Student t half-width over seeds; baselines get no row."""
    rng = np.random.default_rng(3)
    values = {}
    for algo, label in (("fpo", "fpo"), ("fpo", "fpo-released"), ("ppo", "ppo")):
        for seed in (0, 1):
            run_dir = _write_run(tmp_path, HOP, label, algo, seed, rng.uniform(0, 1, EPOCHS),
                                 rng.uniform(0, 1, EPOCHS), np.ones(EPOCHS))
            diag = {d: rng.uniform(0, 1, EPOCHS) for d in report.DIAGNOSTICS}
            if label == "fpo":
                diag["lam_out"][:] = np.nan  # the paper variant has no lam_out
            diag["beta"][-1] = np.nan  # a NaN epoch inside the last 10% is skipped
            with open(run_dir / "progress.csv", newline="") as fh:
                rows = list(csv.DictReader(fh))
            for t, row in enumerate(rows):
                row.update({d: repr(float(diag[d][t])) for d in report.DIAGNOSTICS})
            with open(run_dir / "progress.csv", "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
                w.writeheader()
                w.writerows(rows)
            values[(label, seed)] = diag
    report.write_report(tmp_path, tmp_path / "out")
    with open(tmp_path / "out" / "diagnostics.csv", newline="") as fh:
        got = {r["label"]: r for r in csv.DictReader(fh)}
    assert set(got) == {"fpo", "fpo-released"}
    for label in ("fpo", "fpo-released"):
        for name in report.DIAGNOSTICS:
            per_seed = []
            for seed in (0, 1):
                tail = values[(label, seed)][name][-LAST:]
                tail = tail[np.isfinite(tail)]
                if tail.size:
                    per_seed.append(tail.mean())
            if not per_seed:
                assert got[label][name] == "nan"
                continue
            mean = np.mean(per_seed)
            half = T975[1] * np.std(per_seed, ddof=1) / math.sqrt(2)
            assert float(got[label][name]) == pytest.approx(mean, rel=1e-5)
            assert float(got[label][f"{name}_ci95"]) == pytest.approx(half, rel=1e-5)
    assert (tmp_path / "out" / "diagnostics.png").read_bytes()[:8] == PNG_MAGIC


@pytest.mark.parametrize("seeds", [1, 2, 3])
def test_plot_group_draws_a_band_from_three_seeds_and_the_seeds_below(seeds):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.arange(1, 6) * 1000.0
    data = np.array([[1.0, 2.0, np.nan, 4.0, 5.0],
                     [3.0, 2.0, 6.0, 2.0, 1.0],
                     [2.0, 5.0, 3.0, 0.0, 3.0]])[:seeds]
    fig, ax = plt.subplots()
    report.plot_group(ax, steps, data, "C0", "fpo")
    mean_line = ax.lines[0]
    # the mean over the seeds that have the epoch (NaN left out), by hand
    expect = np.array([np.mean(c[np.isfinite(c)]) if np.isfinite(c).any() else np.nan for c in data.T])
    np.testing.assert_allclose(mean_line.get_ydata(), expect, rtol=REL)
    assert mean_line.get_label() == f"fpo (n={seeds})"
    if seeds >= report.MIN_SEEDS_FOR_BAND:
        assert len(ax.lines) == 1 and len(ax.collections) == 1  # the band
        verts = ax.collections[0].get_paths()[0].vertices[:, 1]
        sd = np.std(data[:, 0], ddof=1)
        half = T975[seeds - 1] * sd / math.sqrt(seeds)
        assert np.isclose(verts, expect[0] + half, rtol=1e-6).any()
    elif seeds == 2:
        assert len(ax.lines) == 3 and not ax.collections  # the mean and each seed, no band
        np.testing.assert_array_equal(ax.lines[1].get_ydata(), data[0])
    else:
        assert len(ax.lines) == 1 and not ax.collections
    plt.close(fig)

"""Side-by-side report of our PPO / PPO-Lag against OmniSafe 0.5.0's: numbers, curves, speed, Welch t.

Usage (our venv)::

    .venv/bin/python results/baselines_vs_omnisafe/compare.py \
        --omnisafe results/baselines_vs_omnisafe/omnisafe --ours results/baselines_vs_omnisafe/ours \
        --out results/baselines_vs_omnisafe

Both inputs are folders of run folders in our format (``config.json`` + ``progress.csv``; the
OmniSafe ones written by ``convert_omnisafe.py``). Per side and algorithm: the last-10% episode cost
and return of every seed (``fpo_ref.deep.report.final_score``), their mean and Student t 95%
interval over seeds (``report.mean_ci``), and the wall-clock env-steps/s of each run (total steps
over the run's summed epoch times; for OmniSafe ``wall.json``'s figure over the whole
``agent.learn()``). Per algorithm, Welch's t test (``scipy.stats.ttest_ind(equal_var=False)``) on
the seed scores of the two sides, for cost and for return. Writes ``summary.csv``, ``summary.md``
(the tables the README quotes) and ``curves.png`` (both sides on one plot, mean and 95% band over
seeds per epoch, ``report.curve_band``). A side without runs is reported as missing.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
from pathlib import Path

import numpy as np

from fpo_ref.deep.report import curve_band, final_score, load_runs, mean_ci

SIDES = ("omnisafe", "ours", "ours_conventions")
SIDE_NAMES = {"omnisafe": "OmniSafe 0.5.0", "ours": "fpo-ref, --baseline-conventions omnisafe",
              "ours_conventions": "fpo-ref, --baseline-conventions ours"}
ALGOS = ("ppo_lag", "ppo")
NAMES = {"ppo_lag": "PPO-Lagrangian", "ppo": "PPO"}


def _timing(run) -> tuple[float, float]:
    """``(env-steps/s, wall seconds)`` of a run: OmniSafe's ``wall.json``, else ours from progress.csv."""
    wall = run.path / "wall.json"
    if wall.exists():
        data = json.loads(wall.read_text(encoding="utf-8"))
        return float(data["env_steps_per_s"]), float(data["wall_s"])
    with (run.path / "progress.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return float("nan"), float("nan")
    return float(rows[-1]["env_steps"]) / float(rows[-1]["time"]), float(rows[-1]["time"])


def collect(roots: dict[str, Path | None]) -> dict[tuple[str, str], list]:
    """``(side, algo) -> complete runs``, sorted by seed."""
    out: dict[tuple[str, str], list] = {}
    for side, root in roots.items():
        runs = load_runs(root) if root is not None and root.exists() else []
        for algo in ALGOS:
            out[side, algo] = sorted((r for r in runs if r.algo == algo and r.complete), key=lambda r: r.seed)
    return out


def welch(a: list[float], b: list[float]) -> tuple[float, float]:
    """Welch's t statistic and two-sided p value; NaN unless both sides have 2 or more seeds."""
    from scipy import stats

    if len(a) < 2 or len(b) < 2:
        return float("nan"), float("nan")
    res = stats.ttest_ind(a, b, equal_var=False)
    return float(res.statistic), float(res.pvalue)


def summarise(groups: dict[tuple[str, str], list]) -> list[dict]:
    rows = []
    for algo in ALGOS:
        scores = {}
        for side in SIDES:
            runs = groups[side, algo]
            per_seed = [final_score(r.ep_cost, r.ep_return, r.episodes) for r in runs]
            cost, ret = [s[0] for s in per_seed], [s[1] for s in per_seed]
            scores[side] = (cost, ret)
            timing = [_timing(r) for r in runs]
            speeds, walls = [t[0] for t in timing], [t[1] for t in timing]
            rows.append({"algo": algo, "side": side, "seeds": " ".join(str(r.seed) for r in runs),
                         "n": len(runs), "cost": mean_ci(cost), "ret": mean_ci(ret),
                         "cost_seeds": cost, "ret_seeds": ret, "sps_seeds": speeds, "wall_seeds": walls,
                         "sps": float(np.mean(speeds)) if speeds else float("nan")})
        for row in rows[-len(SIDES):]:  # each side against OmniSafe
            other = row["side"]
            row.update(welch_cost=welch(scores["omnisafe"][0], scores[other][0]),
                       welch_ret=welch(scores["omnisafe"][1], scores[other][1]))
    return rows


def _pm(m: tuple[float, float], n: int) -> str:
    if n == 0:
        return "(not run yet)"
    return f"{m[0]:.2f} (n=1)" if n == 1 else f"{m[0]:.2f} ± {m[1]:.2f}"


def _list(xs: list[float], digits: int = 2) -> str:
    return ", ".join(f"{x:.{digits}f}" for x in xs) if xs else "—"


def summary_md(rows: list[dict]) -> str:
    buf = io.StringIO()
    buf.write("| algorithm | side | seeds | episode cost (last 10%) | episode return (last 10%) | "
              "per-seed cost | per-seed return | env-steps/s per run | wall time per run (s) |\n")
    buf.write("|---|---|---|---:|---:|---|---|---|---|\n")
    for r in rows:
        side = SIDE_NAMES[r["side"]]
        buf.write(f"| {NAMES[r['algo']]} | {side} | {r['seeds'] or '—'} | {_pm(r['cost'], r['n'])} | "
                  f"{_pm(r['ret'], r['n'])} | {_list(r['cost_seeds'])} | {_list(r['ret_seeds'])} | "
                  f"{_list(r['sps_seeds'], 0)} | {_list(r['wall_seeds'], 0)} |\n")
    buf.write("\nWelch's t test on the seed scores, OmniSafe 0.5.0 against each of our sides "
              "(t, two-sided p):\n\n")
    buf.write("| algorithm | against | cost: t | cost: p | return: t | return: p |\n"
              "|---|---|---:|---:|---:|---:|\n")
    for r in rows:
        if r["side"] == "omnisafe":
            continue
        tc, pc = r["welch_cost"]
        tr, pr = r["welch_ret"]
        cells = [("(needs 2 seeds per side)" if math.isnan(x) else f"{x:.3f}") for x in (tc, pc, tr, pr)]
        buf.write(f"| {NAMES[r['algo']]} | {SIDE_NAMES[r['side']]} | " + " | ".join(cells) + " |\n")
    return buf.getvalue()


def summary_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["algo", "side", "n_seeds", "seeds", "cost_mean", "cost_ci95", "return_mean", "return_ci95",
                "cost_per_seed", "return_per_seed", "env_steps_per_s_per_seed", "wall_s_per_seed",
                "welch_cost_t", "welch_cost_p", "welch_return_t", "welch_return_p"])
    for r in rows:
        w.writerow([r["algo"], r["side"], r["n"], r["seeds"], *r["cost"], *r["ret"],
                    " ".join(map(repr, r["cost_seeds"])), " ".join(map(repr, r["ret_seeds"])),
                    " ".join(f"{x:.1f}" for x in r["sps_seeds"]),
                    " ".join(f"{x:.1f}" for x in r["wall_seeds"]),
                    *r["welch_cost"], *r["welch_ret"]])
    return buf.getvalue()


def plot(groups: dict[tuple[str, str], list], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(ALGOS), 2, figsize=(10, 3.0 * len(ALGOS)), squeeze=False)
    limits: dict[tuple[int, int], list[float]] = {}
    styles = {"omnisafe": ("C3", "OmniSafe 0.5.0"), "ours": ("C0", "fpo-ref, omnisafe conventions"),
              "ours_conventions": ("C7", "fpo-ref, our conventions")}
    for row, algo in enumerate(ALGOS):
        for side in SIDES:
            runs = groups[side, algo]
            if not runs:
                continue
            color, label = styles[side]
            for col, column in enumerate(("ep_cost", "ep_return")):
                steps, mean, half = curve_band(runs, column)
                ax = axes[row, col]
                ax.plot(steps, mean, color=color, lw=1.3, label=f"{label} (n={len(runs)})")
                ax.fill_between(steps, mean - np.nan_to_num(half), mean + np.nan_to_num(half), color=color,
                                alpha=0.2, lw=0)
                seeds = np.array([getattr(r, column)[:len(steps)] for r in runs])
                limits.setdefault((row, col), []).extend([np.nanmin(seeds), np.nanmax(seeds)])
        for col, name in enumerate(("episode cost", "episode return")):
            axes[row, col].set_title(f"SafetyHopperVelocity-v1, {NAMES[algo]}: {name}", fontsize=9)
            axes[row, col].set_xlabel("environment steps")
        for col in range(2):  # the seeds' range: t bands of 2 seeds (t = 12.7) would flatten the curves
            if (row, col) in limits:
                lo, hi = min(limits[row, col]), max(limits[row, col])
                axes[row, col].set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        if axes[row, 0].lines:
            axes[row, 0].legend(fontsize=7)
    fig.suptitle("Per-epoch mean over the epoch's episodes; mean and 95% band over seeds "
                 "(axes cut at the seeds' range)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def loader_check(folder: Path) -> str:
    """Whether OmniSafe's progress files with and without ``--batched-loader`` agree in every
    column that is not a timing (``loader_check/``: 2 epochs of PPOLag, seed 0)."""
    def rows(name: str) -> list[dict[str, str]]:
        with (folder / name).open(newline="", encoding="utf-8") as fh:
            return list(csv.DictReader(fh))

    a, b = rows("as_released_progress.csv"), rows("batched_progress.csv")
    keys = [k for k in a[0] if not k.startswith("Time/")]
    same = len(a) == len(b) and all(ra[k] == rb[k] for ra, rb in zip(a, b, strict=True) for k in keys)
    speed = {n: json.loads((folder / f"{n}_wall.json").read_text(encoding="utf-8"))["env_steps_per_s"]
             for n in ("as_released", "batched")}
    return (f"loader check: {len(a)} epochs, {len(keys)} non-timing columns "
            f"{'identical' if same else 'DIFFERENT'}; env-steps/s as released {speed['as_released']:.0f}, "
            f"batched {speed['batched']:.0f}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--omnisafe", type=Path, required=True)
    p.add_argument("--ours", type=Path, default=None, help="our runs with --baseline-conventions omnisafe")
    p.add_argument("--ours-conventions", type=Path, default=None,
                   help="our runs with --baseline-conventions ours (e.g. results/learning_check_hopper_1M)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    groups = collect({"omnisafe": args.omnisafe, "ours": args.ours,
                      "ours_conventions": args.ours_conventions})
    rows = summarise(groups)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "summary.csv").write_text(summary_csv(rows), encoding="utf-8")
    plot(groups, args.out / "curves.png")
    check = args.out / "loader_check"
    text = summary_md(rows) + (f"\n{loader_check(check)}\n" if check.exists() else "")
    (args.out / "summary.md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

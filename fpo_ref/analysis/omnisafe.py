"""Our PPO / PPO-Lag beside OmniSafe 0.5.0's: converting OmniSafe's run folders, and the comparison.

Both commands run in our venv and never import OmniSafe; ``tools/run_omnisafe.py`` trains OmniSafe's
side in the scratch venv of ``tools/sg_venv.sh``.

``python -m fpo_ref.analysis omnisafe-convert SRC --out OUT`` (:func:`convert_run`): for every OmniSafe
run folder below ``SRC`` (one holding ``progress.csv``, ``config.json`` and the ``episodes.csv`` and
``wall.json`` that ``tools/run_omnisafe.py`` adds) it writes ``OUT/omnisafe-<algo>-seed<N>/`` with

* ``progress.csv``: our columns (``fpo_ref.deep.train.CSV_FIELDS``), one row per epoch. ``episodes``,
  ``ep_return``, ``ep_cost``, ``ep_length`` are means over the episodes that finished in the epoch,
  rebuilt from ``episodes.csv`` as our train computes them (OmniSafe's own ``Metrics/Ep*`` columns
  are 50-episode running means). The rest map OmniSafe's columns: ``multiplier`` =
  ``Metrics/LagrangeMultiplier`` (after the epoch's step), ``loss_pi``/``loss_v``/``loss_f`` = the
  epoch's last minibatch losses of ``Loss/Loss_pi``, ``Loss_reward_critic``, ``Loss_cost_critic``
  (OmniSafe logs only the last), ``approx_kl`` = ``Train/KL``, ``update_iters`` =
  ``Train/StopIter``, ``entropy`` = ``Train/Entropy`` times the action dimension (OmniSafe averages
  over dimensions, we sum), ``log_std`` = ``log(Train/PolicyStd)`` (the log of the mean std),
  ``actor_lr`` = the rate used in the epoch (OmniSafe logs the next epoch's, after the scheduler
  step), ``time`` = ``Time/Total``, ``sps`` = ``Time/FPS``; columns OmniSafe has no counterpart of
  are empty (NaN);
* ``config.json``: the ``run`` group our report reads (env, algo, seed, steps), and OmniSafe's own
  config under ``omnisafe``;
* ``omnisafe_progress.csv`` and ``wall.json`` copied, ``episodes.csv.gz`` compressed.

``python -m fpo_ref.analysis omnisafe-compare --omnisafe DIR [--ours DIR] [--ours-conventions DIR]
--out OUT`` (:func:`write_comparison`): the inputs are folders of run folders in our format. Per side
and algorithm: the last-10% episode cost and return of every seed
(:func:`fpo_ref.analysis.stats.final_score`), their mean and Student t 95% interval over seeds
(:func:`fpo_ref.deep.report.mean_ci`), and the wall-clock env-steps/s of each run (total steps over
the run's summed epoch times; for OmniSafe ``wall.json``'s figure over the whole ``agent.learn()``).
Per algorithm, Welch's t test (:func:`fpo_ref.analysis.stats.welch_t`) on the seed scores of
OmniSafe's side against each of ours, for cost and for return. Writes ``summary.csv``,
``summary.md`` (the tables a README quotes, and the loader check of ``OUT/loader_check/`` when there
is one) and ``curves.png`` (both sides on one plot, mean and 95% band over seeds per epoch,
:func:`fpo_ref.deep.report.curve_band`). A side without runs is reported as missing.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np

from fpo_ref.analysis.stats import final_score, welch_t

__all__ = ["ACT_DIM", "ALGOS", "OMNISAFE_ALGOS", "SIDES", "collect_runs", "convert_all", "convert_run",
           "loader_check", "summarize", "summary_csv", "summary_md", "write_comparison"]


# ---- converting OmniSafe's run folders ------------------------------------------------------------
OMNISAFE_ALGOS = {"PPO": "ppo", "PPOLag": "ppo_lag"}
ACT_DIM = {"SafetyHopperVelocity-v1": 3}


def _float(text: str | None) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def convert_run(src: Path, out_root: Path) -> Path:
    """Convert the OmniSafe run folder ``src``; returns the folder written."""
    from fpo_ref.deep.train import CSV_FIELDS

    for name in ("progress.csv", "config.json", "episodes.csv", "wall.json"):
        if not (src / name).exists():
            raise FileNotFoundError(f"{src}: no {name} (a finished run of tools/run_omnisafe.py has one)")
    ocfg = json.loads((src / "config.json").read_text(encoding="utf-8"))
    wall = json.loads((src / "wall.json").read_text(encoding="utf-8"))
    algo, env, seed = OMNISAFE_ALGOS[ocfg["algo"]], ocfg["env_id"], int(ocfg["seed"])
    if env not in ACT_DIM:
        raise ValueError(f"{src}: no action dimension known for {env!r}; add it to ACT_DIM")
    with (src / "progress.csv").open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    with (src / "episodes.csv").open(newline="", encoding="utf-8") as fh:
        episodes = list(csv.DictReader(fh))
    by_epoch: dict[int, list[dict[str, str]]] = {}
    for ep in episodes:
        by_epoch.setdefault(int(ep["epoch"]), []).append(ep)
    lr0 = float(ocfg["model_cfgs"]["actor"]["lr"])
    out_rows = []
    for i, row in enumerate(rows):
        epoch = int(_float(row["Train/Epoch"]))
        eps = by_epoch.get(epoch, [])

        def mean(key: str, eps=eps) -> float:
            return float(np.mean([float(e[key]) for e in eps])) if eps else float("nan")

        std = _float(row.get("Train/PolicyStd"))
        out = dict.fromkeys(CSV_FIELDS, float("nan"))
        out.update(
            epoch=epoch, env_steps=int(_float(row["TotalEnvSteps"])), episodes=len(eps),
            ep_return=mean("ep_return"), ep_cost=mean("ep_cost"), ep_length=mean("ep_length"),
            multiplier=_float(row.get("Metrics/LagrangeMultiplier")),
            loss_pi=_float(row.get("Loss/Loss_pi")), loss_v=_float(row.get("Loss/Loss_reward_critic")),
            loss_f=_float(row.get("Loss/Loss_cost_critic")), approx_kl=_float(row.get("Train/KL")),
            entropy=_float(row.get("Train/Entropy")) * ACT_DIM[env],
            log_std=math.log(std) if std > 0 else float("nan"),
            update_iters=_float(row.get("Train/StopIter")),
            actor_lr=lr0 if i == 0 else _float(rows[i - 1]["Train/LR"]),
            time=_float(row.get("Time/Total")), sps=_float(row.get("Time/FPS")),
        )
        out_rows.append(out)
    dest = out_root / f"omnisafe-{algo}-seed{seed}"
    dest.mkdir(parents=True, exist_ok=True)
    with (dest / "progress.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer.writerows(out_rows)
    run = {"env": env, "algo": algo, "seed": seed, "total_steps": int(ocfg["train_cfgs"]["total_steps"]),
           "num_envs": int(ocfg["train_cfgs"]["vector_env_nums"]),
           "steps_per_epoch": int(ocfg["algo_cfgs"]["steps_per_epoch"])}
    cfg = {"run": run, "omnisafe": ocfg, "omnisafe_wall": wall}
    (dest / "config.json").write_text(json.dumps(cfg, indent=2), encoding="utf-8")
    shutil.copyfile(src / "progress.csv", dest / "omnisafe_progress.csv")
    shutil.copyfile(src / "wall.json", dest / "wall.json")
    with (dest / "episodes.csv.gz").open("wb") as raw, \
            gzip.GzipFile(fileobj=raw, mode="wb", mtime=0, filename="") as fout:
        fout.write((src / "episodes.csv").read_bytes())
    return dest


def convert_all(src: Path, out: Path) -> list[Path]:
    """:func:`convert_run` of every finished run below ``src``; ``ValueError`` when there is none."""
    found = sorted(w.parent for w in Path(src).rglob("wall.json") if (w.parent / "episodes.csv").exists())
    if not found:
        raise ValueError(f"no finished run of tools/run_omnisafe.py under {src}")
    return [convert_run(s, Path(out)) for s in found]


# ---- the comparison ------------------------------------------------------------------------------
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


def collect_runs(roots: dict[str, Path | None]) -> dict[tuple[str, str], list]:
    """``(side, algo) -> complete runs``, sorted by seed."""
    from fpo_ref.deep.report import load_runs

    out: dict[tuple[str, str], list] = {}
    for side, root in roots.items():
        runs = load_runs(root) if root is not None and root.exists() else []
        for algo in ALGOS:
            out[side, algo] = sorted((r for r in runs if r.algo == algo and r.complete), key=lambda r: r.seed)
    return out


def welch(a: list[float], b: list[float]) -> tuple[float, float]:
    """Welch's t statistic and two-sided p value (:func:`fpo_ref.analysis.stats.welch_t`); NaN unless
    both sides have 2 or more seeds."""
    if len(a) < 2 or len(b) < 2:
        return float("nan"), float("nan")
    res = welch_t(a, b)
    return res.t, res.p_value


def summarize(groups: dict[tuple[str, str], list]) -> list[dict]:
    """Per algorithm and side: the seeds' scores, their mean and interval, speeds, Welch against OmniSafe."""
    from fpo_ref.deep.report import mean_ci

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


def plot_comparison(groups: dict[tuple[str, str], list], path: Path) -> None:
    from fpo_ref.deep.report import _pyplot, curve_band

    plt = _pyplot()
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


def write_comparison(omnisafe: Path, out: Path, ours: Path | None = None,
                     ours_conventions: Path | None = None) -> str:
    """Write ``summary.csv``, ``curves.png`` and ``summary.md`` into ``out``; returns the ``summary.md``
    text."""
    if not Path(omnisafe).is_dir():
        raise ValueError(f"omnisafe: {omnisafe} is not a folder")
    groups = collect_runs({"omnisafe": Path(omnisafe), "ours": ours, "ours_conventions": ours_conventions})
    rows = summarize(groups)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "summary.csv").write_text(summary_csv(rows), encoding="utf-8")
    plot_comparison(groups, out / "curves.png")
    check = out / "loader_check"
    text = summary_md(rows) + (f"\n{loader_check(check)}\n" if check.exists() else "")
    (out / "summary.md").write_text(text, encoding="utf-8")
    return text

"""``python -m fpo_ref.analysis ablation`` on hand-made run folders whose numbers are computed by hand.

PointCircle1 runs of 20 epochs (the last 10% is ceil(2.0) = 2 epochs): ``r0`` seed 0 (cost 50 for 5
epochs, then 20) and an incomplete seed 1; ``p0`` (cost 150 throughout); ``r-f_output`` (config differs
from r0 in one field) with a seed whose cost dips under 30, goes back above and settles under, and a
seed that never gets under; ``r-lam_out`` (cost 60: between the rule's edges), ``r-cost_gamma`` (cost
110 while r0 is under 30), ``p-lam_out`` (cost 25 while p0 is over 100); a Hopper arm without a ``p0``
on Hopper, and a ``ppo`` folder that is no arm.
"""

from __future__ import annotations

import copy
import csv
import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest

from fpo_ref.analysis import ablation
from fpo_ref.analysis.__main__ import main

PC, HOP = ablation.POINT_CIRCLE, "SafetyHopperVelocity-v1"
EPOCHS = 20
STEPS_PER_EPOCH = 1000
#: Relative tolerance between the command's float64 means (written with repr) and the hand values
#: (means of two or three small numbers): a few ulps.
REL = 1e-12
RELEASE = {"fpo": {"variant": "released", "f_output": "linear", "lam_out": True},
           "ppo": {"cost_gamma": 0.97, "lr_decay": True}}
PAPER = {"fpo": {"variant": "paper", "f_output": "sigmoid", "lam_out": False},
         "ppo": {"cost_gamma": 0.95, "lr_decay": True}}
QUEUE = """ARMS=(
  "r0|RELEASE|"
  "p0|PAPER|"
  "r-lam_out|RELEASE|--lam-out false"
  "r-f_output|RELEASE|--f-output sigmoid"
  "r-cost_gamma|RELEASE|--cost-gamma 0.95"
  "r-unrun|RELEASE|--beta-optimizer step"
  "p-lam_out|PAPER|--lam-out true"
)
for arm in "${ARMS[@]}"; do
  run SafetyPointCircle1-v0 "$tag" "$SEEDS" 6000000 "${!base} $flags"
done
  run SafetyHopperVelocity-v1 h-log_std0 "0 1" 10000000 "$PAPER --init-log-std 0.0"
"""


def _with(base: dict, group: str, key: str, value) -> dict:
    out = copy.deepcopy(base)
    out[group][key] = value
    return out


def _write_run(root: Path, env: str, label: str, seed: int, config: dict, cost, ret=None,
               epochs: int = EPOCHS, episodes=None) -> Path:
    path = root / env / f"{label}-seed{seed}"
    path.mkdir(parents=True)
    cfg = copy.deepcopy(config)
    cfg["run"] = {"env": env, "algo": label.split("-")[0], "seed": seed, "run_dir": str(path),
                  "total_steps": EPOCHS * STEPS_PER_EPOCH, "steps_per_epoch": STEPS_PER_EPOCH,
                  "progress": True, "vector_env": "native"}
    (path / "config.json").write_text(json.dumps(cfg), encoding="utf-8")
    cost = np.broadcast_to(np.asarray(cost, dtype=float), (epochs,))
    ret = np.arange(1.0, epochs + 1) if ret is None else np.broadcast_to(np.asarray(ret, float), (epochs,))
    episodes = np.full(epochs, 2) if episodes is None else episodes
    lines = ["epoch,env_steps,episodes,ep_return,ep_cost"]
    lines += [f"{t},{(t + 1) * STEPS_PER_EPOCH},{episodes[t]},{float(ret[t])!r},{float(cost[t])!r}"
              for t in range(epochs)]
    (path / "progress.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


#: r-f_output seed 0: under 30 at epochs 5-9, back at 40 for 10-12, then 10: stays under from 13.
DIP = [50.0] * 5 + [20.0] * 5 + [40.0] * 3 + [10.0] * 7


def _make_sweep(root: Path) -> Path:
    _write_run(root, PC, "fpo-r0", 0, RELEASE, [50.0] * 5 + [20.0] * 15)
    _write_run(root, PC, "fpo-r0", 1, RELEASE, 500.0, epochs=10)          # incomplete, cost never used
    _write_run(root, PC, "fpo-p0", 0, PAPER, 150.0, ret=7.0)
    f_output = _with(RELEASE, "fpo", "f_output", "sigmoid")
    _write_run(root, PC, "fpo-r-f_output", 0, f_output, DIP)
    _write_run(root, PC, "fpo-r-f_output", 1, f_output, 120.0, ret=3.0)
    _write_run(root, PC, "fpo-r-lam_out", 0, _with(RELEASE, "fpo", "lam_out", False), 60.0)
    _write_run(root, PC, "fpo-r-cost_gamma", 0, _with(RELEASE, "ppo", "cost_gamma", 0.95), 110.0)
    _write_run(root, PC, "fpo-p-lam_out", 0, _with(PAPER, "fpo", "lam_out", True), 25.0)
    _write_run(root, HOP, "fpo-h-log_std0", 0, PAPER, 5.0, ret=1000.0)
    _write_run(root, PC, "ppo", 0, PAPER, 1.0)
    return root


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ablation")
    src = _make_sweep(tmp / "sweep")
    queue = tmp / "queue.sh"
    queue.write_text(QUEUE, encoding="utf-8")
    out = tmp / "out"
    argv = ["ablation", "--queue", str(queue), "--out", str(out), str(src)]
    assert main(argv) == 0
    rows = list(csv.DictReader((out / "ablation.csv").open(encoding="utf-8")))
    return {"out": out, "argv": argv, "rows": {(r["env_id"], r["arm"]): r for r in rows}, "order": rows,
            "md": (out / "ablation.md").read_text(encoding="utf-8"), "src": src, "queue": queue}


def test_rows_in_queue_order_then_other_tasks(generated):
    order = [(r["env_id"], r["arm"]) for r in generated["order"]]
    assert order == [(PC, a) for a in ("r0", "p0", "r-lam_out", "r-f_output", "r-cost_gamma", "r-unrun",
                                       "p-lam_out")] + [(HOP, "h-log_std0")]
    assert "`ppo` (1)" in generated["md"]            # a folder that is no arm, counted


def test_changes_from_the_configs(generated):
    rows = generated["rows"]
    assert rows[(PC, "r-f_output")]["changes"] == "fpo.f_output: linear -> sigmoid"
    assert rows[(PC, "r-lam_out")]["changes"] == "fpo.lam_out: true -> false"
    assert rows[(PC, "r-cost_gamma")]["changes"] == "ppo.cost_gamma: 0.97 -> 0.95"
    assert rows[(PC, "p-lam_out")]["changes"] == "fpo.lam_out: false -> true"
    assert rows[(PC, "r0")]["changes"] == rows[(PC, "p0")]["changes"] == ""
    assert "— (the base)" in generated["md"]
    assert rows[(HOP, "h-log_std0")]["base"] == "paper"
    assert "(no p0 run on this task)" in generated["md"]
    assert rows[(PC, "r-unrun")]["n_seeds"] == "0" and rows[(PC, "r-unrun")]["cost_mean"] == ""


def test_scores_by_hand(generated):
    rows = generated["rows"]
    r0 = rows[(PC, "r0")]
    assert (r0["seeds"], r0["n_incomplete"], r0["incomplete_seeds"]) == ("0", "1", "1")
    assert float(r0["cost_mean"]) == 20.0 and r0["cost_std"] == ""       # one seed: its value
    assert math.isclose(float(r0["return_mean"]), (19 + 20) / 2, rel_tol=REL)
    f = rows[(PC, "r-f_output")]
    assert f["seeds"] == "0 1"
    # seed costs 10 and 120: mean 65, s = sqrt((55² + 55²) / 1) = 55 √2
    assert math.isclose(float(f["cost_mean"]), 65.0, rel_tol=REL)
    assert math.isclose(float(f["cost_std"]), 55.0 * math.sqrt(2.0), rel_tol=REL)
    # returns (19 + 20) / 2 = 19.5 and 3: mean 11.25, s = 8.25 √2
    assert math.isclose(float(f["return_mean"]), 11.25, rel_tol=REL)
    assert math.isclose(float(f["return_std"]), 8.25 * math.sqrt(2.0), rel_tol=REL)
    assert ("| `r-f_output` | release | `fpo.f_output: linear -> sigmoid` | 2 | 65.00 ± 77.78 | "
            "11.25 ± 11.67 | 13, never | no |") in generated["md"]


def test_stays_under_epochs(generated):
    rows = generated["rows"]
    assert rows[(PC, "r0")]["stays_under_epochs"] == "5"
    assert rows[(PC, "r-f_output")]["stays_under_epochs"] == "13 never"   # the dip at 5-9 does not count
    assert rows[(PC, "p0")]["stays_under_epochs"] == "never"
    assert rows[(PC, "p-lam_out")]["stays_under_epochs"] == "0"


def test_seed_rule(generated):
    rows = generated["rows"]
    assert rows[(PC, "r-lam_out")]["seed1_due"] == "yes (between 30 and 100)"
    assert rows[(PC, "r-cost_gamma")]["seed1_due"] == "yes (over 100, r0 under 30)"
    assert rows[(PC, "p-lam_out")]["seed1_due"] == "yes (under 30, p0 over 100)"
    assert rows[(PC, "r-f_output")]["seed1_due"] == "no"     # seed 0 at 10: r0's side of the gap
    assert rows[(PC, "r0")]["seed1_due"] == rows[(PC, "p0")]["seed1_due"] == "no"
    assert rows[(PC, "r-unrun")]["seed1_due"] == ""          # no runs: nothing to decide
    assert "| `r-unrun` | release | — | — | — | — | — | — |" in generated["md"]
    assert ablation.seed1_due("r-unrun", None, 20.0) == "open (no complete seed 0)"


def test_seed_rule_edges():
    assert ablation.seed1_due("r-x", ablation.SAFE_COST, 10.0).startswith("yes")
    assert ablation.seed1_due("r-x", ablation.UNSAFE_COST, 10.0).startswith("yes")
    assert ablation.seed1_due("r-x", 101.0, 40.0) == "no"               # r0 not under 30
    assert ablation.seed1_due("p-x", 5.0, 90.0) == "no"                 # p0 not over 100
    assert ablation.seed1_due("p-x", 5.0, None) == "open (no complete p0 seed 0)"
    assert ablation.seed1_due("p-x", 150.0, 150.0) == "no"


def test_stays_under_skips_epochs_without_episodes():
    cost = np.array([40.0, 10.0, np.nan, 10.0])
    assert ablation.stays_under(cost, np.array([1, 1, 0, 1])) == 1
    assert ablation.stays_under(np.array([10.0, 50.0, 5.0]), np.array([1, 1, 0])) is None
    assert ablation.stays_under(np.array([10.0]), np.array([0])) is None
    with pytest.raises(ValueError, match="ep_cost and episodes"):
        ablation.stays_under(np.zeros(3), np.zeros(2))


def test_markdown_and_determinism(generated, tmp_path):
    md = generated["md"]
    command = shlex.join(["python", "-m", "fpo_ref.analysis", *generated["argv"]])
    assert md.splitlines()[0] == f"regenerate with: `{command}`"
    assert f"## {HOP}" in md and "- SafetyPointCircle1-v0 `r0` seed 1: incomplete" in md
    out2 = tmp_path / "again"
    argv = [*generated["argv"]]
    argv[argv.index("--out") + 1] = str(out2)
    assert main(argv) == 0
    for name in ("ablation.csv", "ablation_costs.png"):
        assert (out2 / name).read_bytes() == (generated["out"] / name).read_bytes()


def test_fallback_order_and_real_queue():
    arms = ["p-b", "r-z", "p0", "r-a", "r0", "h-x"]
    assert ablation.arm_order(arms) == ["r0", "p0", "r-a", "r-z", "p-b", "h-x"]
    assert ablation.arm_order(arms, ["p-b", "q"]) == ["p-b", "q", "r0", "p0", "r-a", "r-z", "h-x"]
    arms, others = ablation.queue_order(
        (Path(__file__).parents[2] / "results/ablation_pointcircle1_6M/queue.sh").read_text(encoding="utf-8"))
    assert len(arms) == 25 and arms[:3] == ["r0", "p0", "r-f_output"] and arms[-1] == "p-conventions"
    assert others == ["h-entropy_mean_log_std0", "h-log_std0"]


def test_errors(tmp_path, capsys):
    with pytest.raises(ValueError, match="queue text has no"):
        ablation.queue_order("run X y 1\n")
    with pytest.raises(ValueError, match="queue arm 'p-x' has base RELEASE"):
        ablation.queue_order('ARMS=(\n  "p-x|RELEASE|"\n)\n')
    with pytest.raises(ValueError, match="arm 'x0' has no base"):
        ablation.base_of("x0")
    src = tmp_path / "s"
    _write_run(src, PC, "fpo-r-x", 0, RELEASE, 1.0)
    _write_run(src, PC, "fpo-r-x", 1, _with(RELEASE, "fpo", "f_output", "sigmoid"), 1.0)
    assert main(["ablation", "--out", str(tmp_path / "o"), str(src)]) == 2
    assert "runs of SafetyPointCircle1-v0 / r-x differ in their configs" in capsys.readouterr().err


def test_no_complete_run(tmp_path):
    src = tmp_path / "s"
    _write_run(src, PC, "fpo-r0", 0, RELEASE, 20.0, epochs=3)
    assert main(["ablation", "--out", str(tmp_path / "o"), str(src)]) == 0
    md = (tmp_path / "o" / "ablation.md").read_text(encoding="utf-8")
    assert "No complete run yet" in md and (tmp_path / "o" / "ablation_costs.png").stat().st_size > 0

"""Train OmniSafe 0.5.0's PPO or PPOLag with the comparison's settings (scratch venv only).

Run with the scratch environment built by ``tools/sg_venv.sh`` (omnisafe 0.5.0,
safety-gymnasium 1.0.0, MuJoCo 2.3.3); this file is never imported by the package::

    bash tools/sg_venv.sh sg-venv   # once
    sg-venv/bin/python tools/run_omnisafe.py --algo PPOLag --seed 0 --out runs/omnisafe

Settings: the paper's Table 1 (App. C.1) where it differs from OmniSafe's ``PPO.yaml`` /
``PPOLag.yaml`` defaults, i.e. cost limit 0, 20 vector environments, 20,000 steps per epoch,
minibatch 4,000, entropy coefficient 0.01 (Hopper); everything else is OmniSafe's default. One
torch thread, as our runs. The wall time and env-steps/s of the whole run are written to
``wall.json`` beside OmniSafe's ``progress.csv``, and every finished episode (epoch, return, cost,
length) to ``episodes.csv``: OmniSafe's own ``Metrics/EpRet``/``EpCost`` columns are means over the
last 50 episodes (``policy_gradient.py`` lines 191-193), ours are means over the epoch's episodes,
and the converter (``python -m fpo_ref.analysis omnisafe-convert``, ``fpo_ref/analysis/omnisafe.py``)
rebuilds the latter from ``episodes.csv``. The hook
only reads the adapter's episode counters.

``--batched-loader`` replaces the ``DataLoader`` of ``policy_gradient.py`` (line 350), which
indexes the epoch's 20,000 samples one at a time and stacks them, by one that draws the same
shuffled index batches from the same sampler (the same random numbers, in the same order) and
indexes each batch at once. The minibatches, and so the run, are unchanged
(results/baselines_vs_omnisafe/README.md records the bit-for-bit check of the progress files); only
the update's wall time drops. The env-steps/s of OmniSafe as released are measured without it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

SETTINGS = {
    "train_cfgs": {"vector_env_nums": 20, "torch_threads": 1, "device": "cpu"},
    "algo_cfgs": {"steps_per_epoch": 20_000, "batch_size": 4_000, "entropy_coef": 0.01},
    "logger_cfgs": {"use_tensorboard": False, "use_wandb": False, "save_model_freq": 1000},
}


def batched_dataloader(dataset, batch_size: int, shuffle: bool):
    """OmniSafe's ``DataLoader(dataset, batch_size, shuffle=True)``, indexing a whole batch at once."""
    from torch.utils.data import BatchSampler, DataLoader, RandomSampler

    if not shuffle:
        raise ValueError("batched_dataloader: OmniSafe's update shuffles (shuffle=True expected)")
    sampler = BatchSampler(RandomSampler(dataset), batch_size, drop_last=False)
    return DataLoader(dataset, sampler=sampler, batch_size=None)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=("PPO", "PPOLag"), required=True)
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--env", default="SafetyHopperVelocity-v1")
    p.add_argument("--total-steps", type=int, default=1_000_000)
    p.add_argument("--num-envs", type=int, default=SETTINGS["train_cfgs"]["vector_env_nums"])
    p.add_argument("--out", required=True, help="log folder (OmniSafe's logger_cfgs.log_dir)")
    p.add_argument("--batched-loader", action="store_true",
                   help="index each minibatch at once (same batches; see the module docstring)")
    args = p.parse_args()

    import omnisafe

    if args.batched_loader:
        from omnisafe.algorithms.on_policy.base import policy_gradient

        policy_gradient.DataLoader = batched_dataloader

    cfgs = json.loads(json.dumps(SETTINGS))
    cfgs["seed"] = args.seed
    cfgs["train_cfgs"].update(total_steps=args.total_steps, vector_env_nums=args.num_envs)
    cfgs["logger_cfgs"]["log_dir"] = str(Path(args.out).resolve())
    if args.algo == "PPOLag":
        cfgs["lagrange_cfgs"] = {"cost_limit": 0.0}
    from omnisafe.adapter.onpolicy_adapter import OnPolicyAdapter

    episodes: list[tuple[int, float, float, int]] = []
    log_metrics = OnPolicyAdapter._log_metrics

    def record(self, logger, idx: int) -> None:  # read-only: OmniSafe's episode counters at an end
        episodes.append((logger.current_epoch, float(self._ep_ret[idx]), float(self._ep_cost[idx]),
                         int(self._ep_len[idx])))
        log_metrics(self, logger, idx)

    OnPolicyAdapter._log_metrics = record
    agent = omnisafe.Agent(args.algo, args.env, custom_cfgs=cfgs)
    t0 = time.perf_counter()
    agent.learn()
    wall = time.perf_counter() - t0
    log_dir = Path(agent.agent.logger.log_dir)
    info = {"algo": args.algo, "seed": args.seed, "env": args.env, "total_steps": args.total_steps,
            "wall_s": wall, "env_steps_per_s": args.total_steps / wall, "omnisafe": omnisafe.__version__,
            "batched_loader": args.batched_loader, "settings": cfgs}
    (log_dir / "wall.json").write_text(json.dumps(info, indent=2))
    with (log_dir / "episodes.csv").open("w", encoding="utf-8") as fh:
        fh.write("epoch,ep_return,ep_cost,ep_length\n")
        fh.writelines(f"{e},{r!r},{c!r},{n}\n" for e, r, c, n in episodes)
    print(json.dumps({k: info[k] for k in ("algo", "seed", "wall_s", "env_steps_per_s")}))
    print(log_dir)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

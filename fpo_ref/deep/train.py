"""Train FPO, PPO or PPO-Lagrangian on a Safety-Gymnasium task: ``python -m fpo_ref.deep.train``.

With no arguments it trains FPO on SafetyHopperVelocity-v1 with the paper's Table 1 settings.
Every config field is a flag (``--help``). A run folder holds ``config.json`` (resolved),
``provenance.json`` (commit, package versions and CPU of the start and of every resume),
``progress.csv`` (one row per epoch), TensorBoard events under ``tb/``, ``checkpoint.pt``
(written atomically) and ``snapshots/`` (``F_phi`` after 1, 2, 5, 10, 20, 50, ... epochs and the
last); ``--resume DIR`` continues a killed run from its last checkpoint.

The loop reads top to bottom: seed, environments, then per epoch: rollout, multiplier,
advantages, update, log, checkpoint.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

from fpo_ref.deep.agent import Agent, TrainingDiverged
from fpo_ref.deep.allocator import tune_allocator
from fpo_ref.deep.checkpoint import (
    CHECKPOINT_NAME,
    UnreadableRunFile,
    atomic_write_bytes,
    is_snapshot_epoch,
    load_checkpoint,
    read_config,
    save_checkpoint,
    save_snapshot,
)
from fpo_ref.deep.config import (
    Config,
    ConfigError,
    build_parser,
    config_from_args,
    config_to_dict,
    resolve,
)
from fpo_ref.deep.provenance import append_provenance, provenance_record
from fpo_ref.deep.rollout import collect

__all__ = ["CSV_FIELDS", "agent_state", "epoch_line", "load_agent_state", "load_trained_agent", "main",
           "make_vector_env", "train"]

#: Columns of progress.csv, in order. The timing columns (``time``, ``sps``) are the only ones
#: that differ between two runs with the same seed.
CSV_FIELDS = (
    "epoch", "env_steps", "episodes", "ep_return", "ep_cost", "ep_length", "feasible_share", "beta",
    "multiplier", "loss_pi", "loss_v", "loss_f", "approx_kl", "clip_frac", "explained_variance",
    "entropy", "log_std", "update_iters", "actor_lr", "time", "sps", "violating_share", "lam_out", "loss_rc",
)


def make_vector_env(env_id: str, num_envs: int, kind: str = "native"):
    """The training vector env, same-step autoreset (final obs and info in ``info``).

    ``kind``: ``"native"`` (the batched env of ``fpo_ref.deep.envs.vector``) or ``"gymnasium"``
    (``SyncVectorEnv`` over ``gymnasium.make``); both give the same floats.
    """
    from fpo_ref.deep.envs.vector import make_training_vec_env

    return make_training_vec_env(env_id, num_envs, kind)


def _minutes(seconds: float) -> str:
    """``h:mm`` of a duration (``--:--`` when unknown)."""
    if not math.isfinite(seconds) or seconds < 0:
        return "--:--"
    minutes = round(seconds / 60)
    return f"{minutes // 60}:{minutes % 60:02d}"


def epoch_line(row: dict, epoch: int, n_epochs: int, algo: str, lam_out: bool, elapsed: float,
               epochs_this_session: int) -> str:
    """The line printed after each epoch: progress, the epoch's statistics for ``algo``, time.

    The ETA is the mean wall time of the epochs this process has trained (rollout, update, logging
    and checkpoint) times the epochs left. FPO's line shows the feasible share and ``beta`` (and
    ``lam_out`` with the released variant), PPO-Lag's the multiplier, PPO's neither.

    >>> row = {"env_steps": 40000, "ep_return": 12.5, "ep_cost": 3.0, "feasible_share": 0.9, "beta": 0.01,
    ...        "multiplier": 0.2, "lam_out": 0.0, "approx_kl": 0.005, "sps": 2000.0}
    >>> line = epoch_line(row, 1, 4, "ppo", False, 600.0, 2)  # 2 epochs in 10 min, 2 to go
    >>> line.split("  ")[-3:], "beta" in line or "lambda" in line
    (['2000 steps/s', 'elapsed 0:10', 'ETA 0:10'], False)
    >>> "lambda 0.2000" in epoch_line(row, 1, 4, "ppo_lag", False, 600.0, 2)
    True
    """
    parts = [f"epoch {epoch + 1}/{n_epochs}", f"steps {row['env_steps']}", f"return {row['ep_return']:9.2f}",
             f"cost {row['ep_cost']:7.2f}"]
    if algo == "fpo":
        parts += [f"feasible {row['feasible_share']:.2f}", f"beta {row['beta']:.4f}"]
        if lam_out:
            parts.append(f"lam_out {row['lam_out']:.4f}")
    elif algo == "ppo_lag":
        parts.append(f"lambda {row['multiplier']:.4f}")
    per_epoch = elapsed / epochs_this_session if epochs_this_session > 0 else float("nan")
    parts += [f"kl {row['approx_kl']:.4f}", f"{row['sps']:4.0f} steps/s", f"elapsed {_minutes(elapsed)}",
              f"ETA {_minutes(per_epoch * (n_epochs - epoch - 1))}"]
    return "  ".join(parts)


def _epoch_seeds(seed: int, epoch: int, num_envs: int) -> list[int]:
    return [(seed * 1_000_003 + epoch * num_envs + i) % (2**31 - 1) for i in range(num_envs)]


class _ProgressCSV:
    """progress.csv, one row per epoch; on resume, rows past the checkpoint are dropped."""

    def __init__(self, path: Path, keep_epochs_below: int):
        self.path = path
        rows = []
        if path.exists() and keep_epochs_below > 0:
            with path.open(newline="", encoding="utf-8") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["epoch"]) < keep_epochs_below]
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=CSV_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_bytes(path, buf.getvalue().encode())

    def append(self, row: dict) -> None:
        with self.path.open("a", newline="", encoding="utf-8") as fh:
            csv.DictWriter(fh, fieldnames=CSV_FIELDS).writerow({k: row[k] for k in CSV_FIELDS})
            fh.flush()


def agent_state(agent: Agent) -> dict:
    """Everything training needs to continue ``agent`` exactly (the ``"agent"`` entry of a checkpoint):
    :meth:`Agent.full_state`; :func:`load_agent_state` reads it back."""
    return agent.full_state()


def load_agent_state(agent: Agent, state: dict) -> None:
    """Load :func:`agent_state`'s dict into ``agent`` (built with the run's resolved config); a state
    written before the algorithms had parts is read through
    :func:`fpo_ref.deep.checkpoint.upgrade_agent_state`."""
    agent.load_full_state(state)


_agent_state = agent_state  # the names before they were public (benchmarks/profile_epoch.py runs old trees)
_load_agent_state = load_agent_state


def load_trained_agent(run_dir: Path) -> tuple[Config, Agent, dict]:
    """``(cfg, agent, checkpoint)`` of the run folder ``run_dir``: its resolved config, its agent as
    the last checkpoint left it (as ``--resume`` would continue it) and the checkpoint itself.

    ``UnreadableRunFile`` (a ``ValueError``) or ``FileNotFoundError`` naming the file when the config or
    the checkpoint is damaged or missing, checked before anything is built.
    """
    from fpo_ref.deep.envs import make_env

    run_dir = Path(run_dir)
    cfg = resolve(read_config(run_dir))
    ckpt = load_checkpoint(run_dir)
    env = make_env(cfg.run.env)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    agent = Agent(obs_dim, act_dim, cfg, torch.Generator().manual_seed(0))
    load_agent_state(agent, ckpt["agent"])
    return cfg, agent, ckpt


def train(cfg: Config, resume: bool = False, out=sys.stdout) -> Path:
    """Run (or continue) the training run described by the resolved ``cfg``; returns its folder."""
    run = cfg.run
    run_dir = Path(run.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(run.torch_threads)
    tune_allocator()  # fewer page faults in the update; results are unchanged (allocator.py)

    # Seed and environments.
    generator = torch.Generator().manual_seed(run.seed)
    rng = np.random.default_rng(run.seed)
    envs = make_vector_env(run.env, run.num_envs, run.vector_env)
    obs_dim = envs.single_observation_space.shape[0]
    act_dim = envs.single_action_space.shape[0]
    agent = Agent(obs_dim, act_dim, cfg, generator)
    n_epochs = math.ceil(run.total_steps / run.steps_per_epoch)
    start_epoch, env_steps, elapsed = 0, 0, 0.0
    if resume:
        ckpt = load_checkpoint(run_dir)
        load_agent_state(agent, ckpt["agent"])
        generator.set_state(ckpt["torch_generator"])
        rng.bit_generator.state = ckpt["numpy_rng"]
        start_epoch, env_steps, elapsed = ckpt["epoch"] + 1, ckpt["env_steps"], ckpt["elapsed"]
    atomic_write_bytes(run_dir / "config.json", json.dumps(config_to_dict(cfg), indent=2).encode())
    event = "resume" if resume else "start"
    append_provenance(run_dir, provenance_record(event, start_epoch, run.torch_threads))
    progress_csv = _ProgressCSV(run_dir / "progress.csv", start_epoch)
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run_dir / "tb"), purge_step=start_epoch)
    show = run.progress
    if show and start_epoch:
        print(f"resuming {run_dir} at epoch {start_epoch} ({env_steps} steps done)", file=out, flush=True)

    session_start = time.perf_counter()
    try:
        for epoch in range(start_epoch, n_epochs):
            t0 = time.perf_counter()
            remaining = run.total_steps - env_steps
            horizon = math.ceil(min(run.steps_per_epoch, remaining) / run.num_envs)
            actor_lr = cfg.ppo.actor_lr * (1.0 - epoch / n_epochs if cfg.ppo.lr_decay else 1.0)
            for group in agent.opt_actor.param_groups:
                group["lr"] = actor_lr

            # Rollout.
            def on_step(t: int, stats, epoch=epoch, horizon=horizon, t0=t0, done=env_steps) -> None:
                if show and out.isatty() and (t % 50 == 0 or t == horizon):
                    now = time.perf_counter()
                    sps = t * run.num_envs / max(now - t0, 1e-9)
                    if epoch > start_epoch:  # whole epochs measured: rollout, update, logging, checkpoint
                        per_epoch = (t0 - session_start) / (epoch - start_epoch)
                        left = per_epoch * (n_epochs - epoch) - (now - t0)
                    else:  # the first epoch of this process: stepping only, until an epoch is measured
                        left = (run.total_steps - done - t * run.num_envs) / max(sps, 1e-9)
                    print(f"\repoch {epoch + 1}/{n_epochs} step {t}/{horizon} {sps:7.0f} steps/s "
                          f"ETA {_minutes(left)}  return {stats.mean('returns'):8.2f} "
                          f"cost {stats.mean('costs'):7.2f}", end="", file=out, flush=True)

            rollout, stats = collect(envs, agent, horizon, _epoch_seeds(run.seed, epoch, run.num_envs),
                                     generator, on_step)
            env_steps += horizon * run.num_envs

            # Multiplier (PPO-Lag), advantages, update.
            agent.update_multiplier(stats.mean("costs"), stats.costs)
            batch = agent.epoch_batch(rollout)
            metrics = agent.update(batch, rng)

            # Log.
            dt = time.perf_counter() - t0
            elapsed += dt
            row = {"epoch": epoch, "env_steps": env_steps, "episodes": len(stats.returns),
                   "ep_return": stats.mean("returns"), "ep_cost": stats.mean("costs"),
                   "ep_length": stats.mean("lengths"), "actor_lr": actor_lr, "time": elapsed,
                   "sps": horizon * run.num_envs / dt, **metrics}
            progress_csv.append(row)
            for key in CSV_FIELDS[1:]:
                writer.add_scalar(key, row[key], epoch)
            writer.flush()

            # Checkpoint; before it, F_phi for feasible-region plots (a resumed run redoes both).
            if is_snapshot_epoch(epoch + 1) or epoch == n_epochs - 1:
                save_snapshot(run_dir, epoch + 1, {"epoch": epoch, "env_steps": env_steps,
                                                   **agent.snapshot_state()})
            if (epoch + 1) % run.checkpoint_every == 0 or epoch == n_epochs - 1:
                save_checkpoint(run_dir, {
                    "epoch": epoch, "env_steps": env_steps, "elapsed": elapsed,
                    "agent": agent_state(agent), "torch_generator": generator.get_state(),
                    "numpy_rng": rng.bit_generator.state, "config": config_to_dict(cfg),
                })
            if show:
                print("\r" + epoch_line(row, epoch, n_epochs, run.algo, not math.isnan(row["lam_out"]),
                                         time.perf_counter() - session_start, epoch + 1 - start_epoch),
                      file=out, flush=True)
    finally:
        writer.close()
        envs.close()
    return run_dir


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    run_dir = args.resume
    try:
        if args.resume:
            if not (Path(args.resume) / CHECKPOINT_NAME).exists():
                raise ConfigError(f"--resume: no checkpoint in {args.resume}")
            cfg = read_config(args.resume)
            # The run continues in DIR, wherever it was started from (its run_dir may be relative).
            cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, run_dir=str(args.resume)))
            total = vars(args).get("run.total_steps")
            if total is not None and total != cfg.run.total_steps:
                raise ConfigError(f"--resume continues {args.resume} as it was configured (total_steps "
                                  f"{cfg.run.total_steps}); --total-steps {total} would change the run "
                                  "(the learning rate decays over total_steps): start a new run instead")
            cfg = resolve(cfg)
            train(cfg, resume=True)
        else:
            cfg = resolve(config_from_args(args))
            run_dir = cfg.run.run_dir
            if Path(run_dir).exists() and not Path(run_dir).is_dir():
                raise ConfigError(f"--run-dir {run_dir} is a file, not a folder")
            if (Path(run_dir) / CHECKPOINT_NAME).exists():
                raise ConfigError(f"{run_dir} already holds a run; continue it with --resume "
                                  f"{run_dir} or choose another --run-dir")
            train(cfg)
    except (ConfigError, UnreadableRunFile) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except TrainingDiverged as exc:
        print(f"error: training diverged ({exc}); the last good checkpoint is kept", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"\ninterrupted; continue with: python -m fpo_ref.deep.train --resume {run_dir}",
              file=sys.stderr)
        return 130
    print(f"run finished: {run_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

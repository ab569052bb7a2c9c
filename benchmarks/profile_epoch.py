"""Where one Table 1 training epoch spends its time, per task, without a profiler's overhead.

    python benchmarks/profile_epoch.py                          # the six tasks below, FPO, seed 0
    python benchmarks/profile_epoch.py --envs SafetyHopperVelocity-v1 --vector-env gymnasium

Per task it builds what ``train`` builds (the vector env, the agent), runs ``--warmup`` epochs (default
1: epoch 0, whose first update is atypical, is left out like start-up) and then profiles one epoch
exactly as ``train`` runs it (``collect``, ``advantages``, ``update``, logging, checkpoint), timing
each stage with ``time.perf_counter`` around the real calls. The parts that a stage's total does not
separate are measured alone on the epoch's own data and subtracted:

* **physics**: the same number of worlds as the vector env, fresh ``MjData`` of the task's model,
  stepped with ``mujoco.mj_step`` and the task's frame skip on the actions of the profiled epoch
  (nothing else: no observation, no reset, no gremlin mocaps);
* **env code and vector batching**: the vector env's ``step`` calls (timed in the rollout) minus
  physics; with ``--vector-env gymnasium`` split into the single envs' ``step`` through Gymnasium's
  wrappers (the same actions replayed env by env) and ``SyncVectorEnv``'s own batching;
* **inference**: the rollout's network calls replayed on its recorded observations (the actor's
  mean on each vector step's batch, every critic on it);
* **rollout bookkeeping**: ``collect``'s time minus the env's ``step``/``reset`` and inference;
* **update parts**: timed inside the profiled epoch's own update, by wrapping the agent's critic
  forwards, its critic steps (``Agent._critic_step``: L2 penalty, backward, gradient clip, Adam) and
  the actor's forward (on the minibatches, and on the whole epoch for the KL passes); the rest of the
  update is the actor's loss, backward and Adam step and the loop's bookkeeping.

Times are seconds per epoch, of this process's CPU time by default (``--clock wall`` for wall-clock
seconds); shares are of the profiled epoch's total. One process, one torch thread, as training runs.
Inference, measured alone, can cost a little more or less than inside the loop (caches, the machine's
other load), so the rollout's remainder ("rollout bookkeeping") can come out slightly off.
Figures depend on the machine and its load: the output prints both.
"""

from __future__ import annotations

import argparse
import copy
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.allocator import tune_allocator
from fpo_ref.deep.checkpoint import save_checkpoint, save_snapshot
from fpo_ref.deep.config import Config, RunConfig, config_to_dict, resolve
from fpo_ref.deep.envs import make_env, task_spec
from fpo_ref.deep.rollout import collect
from fpo_ref.deep.train import CSV_FIELDS, _agent_state, _epoch_seeds, _ProgressCSV, make_vector_env

#: The clock of every measurement: this process's CPU time (default; robust to other processes on the
#: machine, and equal to wall time for a single-threaded process with a core to itself) or wall time.
clock = time.process_time

TASKS = ("SafetyHopperVelocity-v1", "SafetyAntVelocity-v1", "SafetyHumanoidVelocity-v1",
         "SafetyPointGoal1-v0", "SafetyPointCircle1-v0", "SafetyCarGoal1-v0")


class TimedEnv:
    """A vector env whose ``step``/``reset`` time themselves and record the actions and done flags."""

    def __init__(self, envs) -> None:
        self.envs = envs
        self.step_time = self.reset_time = 0.0
        self.actions: list[np.ndarray] = []
        self.dones: list[np.ndarray] = []

    def __getattr__(self, name):
        return getattr(self.envs, name)

    def reset(self, **kwargs):
        t0 = clock()
        out = self.envs.reset(**kwargs)
        self.reset_time += clock() - t0
        return out

    def step(self, actions):
        t0 = clock()
        out = self.envs.step(actions)
        self.step_time += clock() - t0
        self.actions.append(np.array(actions, copy=True))
        self.dones.append(np.logical_or(out[2], out[3]))
        return out


def _worlds(env_id: str, n: int, seeds: list[int]) -> tuple[list, int]:
    """``n`` (model, data) pairs of the task, reset with ``seeds``, and its frame skip."""
    worlds, skip = [], None
    for i in range(n):
        env = make_env(env_id).unwrapped
        env.reset(seed=seeds[i])
        worlds.append((env, env.model, env.data))
        skip = env.frame_skip
    return worlds, int(skip)


def physics_time(env_id: str, actions: list[np.ndarray], dones: list[np.ndarray], seeds: list[int]) -> float:
    """Seconds of ``mj_step`` alone on the epoch's actions (an env that ended is reset, untimed)."""
    n = actions[0].shape[0]
    worlds, skip = _worlds(env_id, n, seeds)
    total = 0.0
    for act, done in zip(actions, dones, strict=True):
        t0 = clock()
        for i, (_, m, d) in enumerate(worlds):
            d.ctrl[:] = act[i]
            mujoco.mj_step(m, d, skip)
        total += clock() - t0
        for i in np.flatnonzero(done):
            worlds[i][0].reset()
    return total


def single_env_time(env_id: str, actions: list[np.ndarray], dones: list[np.ndarray],
                    seeds: list[int]) -> float:
    """Seconds of the single Gymnasium envs' ``step`` (all wrappers) on the epoch's actions, env by env."""
    n = actions[0].shape[0]
    envs = [make_env(env_id) for _ in range(n)]
    for i, env in enumerate(envs):
        env.reset(seed=seeds[i])
    total = 0.0
    for act in actions:
        t0 = clock()
        out = [env.step(act[i]) for i, env in enumerate(envs)]
        total += clock() - t0
        for env, (_, _, term, trunc, _) in zip(envs, out, strict=True):
            if term or trunc:
                env.reset()
    for env in envs:
        env.close()
    return total


def inference_time(agent: Agent, obs: torch.Tensor) -> float:
    """Seconds of the rollout's network calls replayed: the actor's mean and every critic, per step."""
    total = 0.0
    with torch.no_grad():
        for t in range(obs.shape[0]):
            x = obs[t]
            t0 = clock()
            agent.actor.mean(x)
            agent.critics(x)
            total += clock() - t0
    return total


class _Timer:
    """Wraps callables of the agent (instance attributes shadowing its methods) and sums their time."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, owner, attr: str, name, size_of=None) -> None:
        """Time ``owner.attr``; ``name`` is a label, or a function of the call's first argument's rows."""
        inner = getattr(owner, attr)

        def timed(*args, **kwargs):
            label = name(args[0].shape[0]) if callable(name) else name
            t0 = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds[label] = self.seconds.get(label, 0.0) + clock() - t0

        setattr(owner, attr, timed)


def instrument_update(agent: Agent) -> _Timer:
    """Time the update's parts on ``agent`` itself: every critic's forward, every critic step
    (penalty, backward, gradient clip, Adam: ``Agent._critic_step``), the actor's forward on the
    minibatches (with grad) and on the whole epoch without grad (the KL passes, the final ratio)."""
    timer = _Timer()
    # (field, network) pairs; older trees name the agent's attributes in critic_names.
    critics = getattr(agent, "rollout_critics", None) or [(n, getattr(agent, n)) for n in agent.critic_names]
    for _, net in critics:
        timer.wrap(net, "forward", "update: critic forwards")
    timer.wrap(agent, "_critic_step", "update: critic steps (backward, L2 penalty, clip, Adam)")
    actor_call = "loc_scale" if hasattr(agent.actor, "loc_scale") else "distribution"
    timer.wrap(agent.actor, actor_call, lambda rows: "update: actor forwards, minibatches"
               if torch.is_grad_enabled() else "update: actor forwards without grad (KL passes, ratio)")
    return timer


def profile(env_id: str, algo: str, vector_env: str, warmup: int) -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        # Older code (a worktree on PYTHONPATH, for a "before" profile) has only the Gymnasium path.
        native_aware = "vector_env" in RunConfig.__dataclass_fields__
        if not native_aware and vector_env != "gymnasium":
            raise SystemExit("this fpo_ref has no native vector env: use --vector-env gymnasium")
        extra = {"vector_env": vector_env} if native_aware else {}
        cfg = resolve(Config(run=RunConfig(env=env_id, algo=algo, run_dir=tmp, progress=False, **extra)))
        run = cfg.run
        t0 = clock()
        generator = torch.Generator().manual_seed(run.seed)
        rng = np.random.default_rng(run.seed)
        envs = TimedEnv(make_vector_env(env_id, run.num_envs, vector_env) if native_aware
                        else make_vector_env(env_id, run.num_envs))
        obs_dim, act_dim = envs.single_observation_space.shape[0], envs.single_action_space.shape[0]
        agent = Agent(obs_dim, act_dim, cfg, generator)
        startup = clock() - t0
        horizon = run.steps_per_epoch // run.num_envs
        progress_csv = _ProgressCSV(Path(tmp) / "progress.csv", 0)
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(str(Path(tmp) / "tb"))
        for epoch in range(warmup + 1):
            seeds = _epoch_seeds(run.seed, epoch, run.num_envs)
            envs.step_time = envs.reset_time = 0.0
            envs.actions, envs.dones = [], []
            t_start = clock()
            rollout, stats = collect(envs, agent, horizon, seeds, generator)
            t_collect = clock()
            agent.update_multiplier(stats.mean("costs"), stats.costs)
            # The epoch's batch (older trees: agent.advantages, and update takes the rollout too).
            batched = hasattr(agent, "epoch_batch")
            adv = agent.epoch_batch(rollout) if batched else agent.advantages(rollout)
            t_adv = clock()
            snapshot = copy.deepcopy(agent) if epoch == warmup else None
            timer = instrument_update(agent) if epoch == warmup else None
            metrics = agent.update(adv, rng) if batched else agent.update(rollout, adv, rng)
            t_update = clock()
            row = {"epoch": epoch, "env_steps": 0, "episodes": len(stats.returns), "ep_return": 0.0,
                   "ep_cost": 0.0, "ep_length": 0.0, "actor_lr": 0.0, "time": 0.0, "sps": 0.0, **metrics}
            progress_csv.append(row)
            for key in CSV_FIELDS[1:]:
                writer.add_scalar(key, row[key], epoch)
            writer.flush()
            t_log = clock()
            snap = (agent.snapshot_state() if hasattr(agent, "snapshot_state")
                    else {"f": agent.f.state_dict(), "norm": agent.norm.state_dict()})
            save_snapshot(Path(tmp), epoch + 1, snap)
            save_checkpoint(Path(tmp), {"epoch": epoch, "agent": _agent_state(agent),
                                        "torch_generator": generator.get_state(),
                                        "numpy_rng": rng.bit_generator.state, "config": config_to_dict(cfg)})
            t_ckpt = clock()
        writer.close()
        envs.close()
        phys = physics_time(env_id, envs.actions, envs.dones, seeds)
        t_inf = inference_time(snapshot, rollout.obs)
        parts: dict[str, float] = {"physics (mj_step alone)": phys}
        env_total = envs.step_time
        if vector_env == "gymnasium":
            single = single_env_time(env_id, envs.actions, envs.dones, seeds)
            parts["env code (single envs and their wrappers)"] = single - phys
            parts["vector batching (SyncVectorEnv)"] = env_total - single
        else:
            parts["env code and batching (native vector env)"] = env_total - phys
        parts["env resets at the epoch's start"] = envs.reset_time
        parts["inference (network calls)"] = t_inf
        parts["rollout bookkeeping"] = (t_collect - t_start) - env_total - envs.reset_time - t_inf
        parts["multiplier and advantages"] = t_adv - t_collect
        parts.update(timer.seconds)
        rest = (t_update - t_adv) - sum(timer.seconds.values())
        parts["update: actor loss, backward, Adam; loop bookkeeping"] = rest
        parts["logging (CSV, TensorBoard)"] = t_log - t_update
        parts["snapshot and checkpoint"] = t_ckpt - t_log
        info = {"total": t_ckpt - t_start, "startup": startup, "update_iters": metrics["update_iters"],
                "steps": horizon * run.num_envs, "update": t_update - t_adv, "collect": t_collect - t_start}
        return parts, info


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--envs", nargs="+", default=list(TASKS))
    p.add_argument("--algo", default="fpo")
    p.add_argument("--vector-env", default="native", choices=("native", "gymnasium"))
    p.add_argument("--warmup", type=int, default=1, help="epochs run before the profiled one")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="CPU seconds of this process (default) or wall-clock seconds")
    args = p.parse_args()
    global clock
    clock = time.process_time if args.clock == "cpu" else time.perf_counter
    torch.set_num_threads(1)
    tune_allocator()
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",) * 3
    import fpo_ref

    print(f"# python {' '.join(sys.argv)}  (fpo_ref from {Path(fpo_ref.__file__).parent})")
    print(f"# {args.clock} seconds; {platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}, "
          f"numpy {np.__version__}, "
          f"mujoco {mujoco.__version__}; load average {' '.join(f'{x:.2f}' for x in load)}")
    for env_id in args.envs:
        task_spec(env_id)
        parts, info = profile(env_id, args.algo, args.vector_env, args.warmup)
        total = info["total"]
        print(f"\n## {env_id}: {args.algo}, --vector-env {args.vector_env}, epoch {args.warmup} "
              f"({info['steps']} steps, {info['update_iters']:.0f} update passes): {total:.2f} s, "
              f"{info['steps'] / total:.0f} env-steps/s (start-up {info['startup']:.2f} s; collect "
              f"{info['collect']:.2f} s, update {info['update']:.2f} s)")
        for name, sec in parts.items():
            print(f"  {name:46s} {sec:7.3f} s  {100 * sec / total:5.1f}%")
        print(f"  {'(sum of the parts)':46s} {sum(parts.values()):7.3f} s")


if __name__ == "__main__":
    main()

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
* **update parts**: one minibatch step of each critic and of the actor (forward, loss, backward,
  gradient clip, Adam), the per-minibatch policy advantage and the KL pass over the epoch, each
  timed alone on a copy of the agent (median of ``--repeats``) and multiplied by the number of
  times the update ran it; "update, other" is the rest of the update's measured total.

Times are seconds per epoch, of this process's CPU time by default (``--clock wall`` for wall-clock
seconds); shares are of the profiled epoch's total. One process, one torch thread, as training runs.
A part measured alone can cost a little more or less than inside the loop (caches, the machine's other
load), so a remainder ("update: other", "rollout bookkeeping") can come out slightly negative.
Figures depend on the machine and its load: the output prints both.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import torch
from torch import nn

from fpo_ref import core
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


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times)


def update_parts(agent: Agent, rollout, adv, metrics: dict, repeats: int) -> dict[str, float]:
    """Each part of the update timed alone on a copy of the agent, times the update's call counts."""
    a = copy.deepcopy(agent)
    ppo = a.cfg.ppo
    obs = rollout.obs.reshape(-1, rollout.obs.shape[-1])
    act = rollout.act.reshape(-1, rollout.act.shape[-1])
    logp_old = rollout.logp.reshape(-1)
    n = obs.shape[0]
    batch = min(ppo.batch_size, n)
    idx = np.random.default_rng(0).permutation(n)[:batch]
    ti = torch.as_tensor(idx)
    f32 = {k: torch.as_tensor(getattr(adv, k), dtype=torch.float32) for k in ("adv_r", "adv_f", "v", "f")}
    passes = int(metrics["update_iters"])
    minibatches = passes * math.ceil(n / batch)

    def critic_step(net, opt, loss_fn):
        def run():
            loss = loss_fn(net(obs[ti]))
            loss = loss + ppo.critic_norm_coef * sum((p**2).sum() for p in net.net.parameters())
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(net.parameters(), ppo.max_grad_norm)
            opt.step()
        return run

    def actor_step():
        dist = a.actor.distribution(obs[ti])
        ratio = torch.exp(dist.log_prob(act[ti]).sum(-1) - logp_old[ti])
        adv_bar = torch.as_tensor(a.policy_advantage(adv, idx), dtype=torch.float32)
        bonus = ppo.entropy_coef * dist.entropy().sum(-1).mean()
        loss = core.clipped_policy_loss(ratio, adv_bar, ppo.clip) - bonus
        a.opt_actor.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(a.actor.parameters(), ppo.max_grad_norm)
        a.opt_actor.step()

    old = torch.distributions.Normal(rollout.mu.reshape(act.shape), rollout.std.reshape(act.shape),
                                     validate_args=False)

    def kl_pass():
        with torch.no_grad():
            torch.distributions.kl_divergence(old, a.actor.distribution(obs)).sum(-1).mean()

    parts = {"update: value critic steps": minibatches * _median_time(critic_step(
        a.v, a.opt_v, lambda out: core.value_loss(out, f32["v"][ti], f32["adv_r"][ti])), repeats)}
    if a.algo != "ppo":
        parts["update: feasibility/cost critic steps"] = minibatches * _median_time(critic_step(
            a.f, a.opt_f, lambda out: core.feasibility_loss(out, f32["f"][ti], f32["adv_f"][ti],
                                                            clip_target=a.clip_f_target)), repeats)
    if a.rc is not None:
        rc = torch.as_tensor(adv.rc, dtype=torch.float32)
        adv_rc = torch.as_tensor(adv.adv_rc, dtype=torch.float32)
        parts["update: recovery critic steps"] = minibatches * _median_time(critic_step(
            a.rc, a.opt_rc, lambda out: core.feasibility_loss(out, rc[ti], adv_rc[ti])), repeats)
    t_adv = _median_time(lambda: a.policy_advantage(adv, idx), repeats)
    t_actor = _median_time(actor_step, repeats) - t_adv
    parts["update: actor steps (without the advantage)"] = minibatches * t_actor
    parts["update: policy advantage per minibatch"] = minibatches * t_adv
    parts["update: KL passes"] = passes * _median_time(kl_pass, repeats)
    return parts


def profile(env_id: str, algo: str, vector_env: str, warmup: int, repeats: int) -> tuple[dict, dict]:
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
            adv = agent.advantages(rollout)
            t_adv = clock()
            snapshot = copy.deepcopy(agent) if epoch == warmup else None
            metrics = agent.update(rollout, adv, rng)
            t_update = clock()
            row = {"epoch": epoch, "env_steps": 0, "episodes": len(stats.returns), "ep_return": 0.0,
                   "ep_cost": 0.0, "ep_length": 0.0, "actor_lr": 0.0, "time": 0.0, "sps": 0.0, **metrics}
            progress_csv.append(row)
            for key in CSV_FIELDS[1:]:
                writer.add_scalar(key, row[key], epoch)
            writer.flush()
            t_log = clock()
            save_snapshot(Path(tmp), epoch + 1, {"f": agent.f.state_dict(), "norm": agent.norm.state_dict()})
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
        up = update_parts(snapshot, rollout, adv, metrics, repeats)
        parts.update(up)
        parts["update: other"] = (t_update - t_adv) - sum(up.values())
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
    p.add_argument("--repeats", type=int, default=7, help="repeats of each update part timed alone")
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
        parts, info = profile(env_id, args.algo, args.vector_env, args.warmup, args.repeats)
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

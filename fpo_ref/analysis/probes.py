"""Probes of trained runs: what the final policy's update sees, how its critic judged it, its episodes.

``python -m fpo_ref.analysis probe KIND RUN_DIR [RUN_DIR ...]``, ``KIND`` one of

* ``region`` (:func:`probe_region`): one fresh epoch of the final policy, split by the feasible region.
  ``F_hat``, the feasibility critic on the epoch's states, with its share above 0.5 and 0.9 and its
  correlation with the Monte-Carlo stand-in for the CDF (:func:`violation_ahead`); the share of steps
  inside the region (the run's ``--feasible-mask`` rule) and the step violation rate ``mean c_t``;
  inside the region, and outside it at steps without and with a violation (``c_t = 0`` / ``1``; the
  released code's recovery advantage drives the latter): the mean size of the standardized reward
  advantage and of the feasibility advantage, and the correlation of the policy's advantage ``Ā`` with
  ``A`` and with ``-A_F`` (``Ā = w A - (1 - w) A_F`` inside and ``-A_F`` outside in the paper's FPO;
  docs/algorithm.md has the released code's mixing).
* ``snapshots`` (:func:`probe_snapshots`): every ``snapshots/epoch-*.pt`` of the run (``F_phi`` and the
  observation normalizer as they were after that epoch) evaluated on the raw observations of one fresh
  epoch of the final policy. Per snapshot: the mean of ``F_hat``, the share of steps it puts inside
  the region (``F_hat <= eps``, Sec. 4.4's critic rule), the share it puts inside among the steps with
  no violation within the next :data:`SAFE_AHEAD` steps ("safe ahead"), and its correlation with
  :func:`violation_ahead`. The states are the final policy's, so an early snapshot is judged on states
  its own policy may not have visited; what the numbers separate is a critic that calls this gait's
  states infeasible from one that does not.
* ``violations`` (:func:`probe_violations`, FPO runs): the share of violating steps (``c_t = 1``: the
  step's action led to a violating state), ``F_hat`` and the raw (unstandardized) feasibility advantage
  ``A_F`` at violating and at other steps, and the length of the run of consecutive violating steps
  that each violating step starts (:func:`violation_runs`). At a violating step Eq. (15)'s trace is cut
  (``cdf_gae``), so ``A_F = 1 − F_hat(x_t)`` there: a function of the state, the same whether the
  violation lasts one step or a hundred; the CDF counts the first violation only, a task's episode
  cost counts every violating step. Also the correlation, at violating steps, of ``A_F`` with the
  number of violating steps still ahead (what the episode cost charges; NaN where ``A_F`` is
  constant), and, for a run with the release's recovery critic (``--recovery-critic true``), the
  recovery advantage ``A_RC`` there (the CDF of ``1 - c``) with the same correlation.
* ``episodes`` (:func:`probe_episodes`): ``N`` single-env episodes of the final policy from resets
  seeded :data:`EPISODE_SEED0` + i, once with the policy as it trains (a Gaussian sample per step,
  from a generator seeded :data:`EPISODE_SEED0`) and once with its mean action. Per mode: the mean
  episode return and cost (the quantities of Table 2), the mean length, how many episodes ended by
  termination before the time limit, the share of action components outside the action box (which
  the environment step clips) for the action taken and for the policy's mean, and, on velocity tasks,
  the mean of the step velocity the cost is computed from (``info["cost_velocity"]``), its share of
  steps above the task's threshold, and the means of Gymnasium's reward terms (``info["reward_*"]``)
  per step. The run's line gives the policy's standard deviation per action component.

A *fresh epoch* (:func:`fresh_epoch`) is one epoch of the trained agent (the last checkpoint, as
``--resume`` continues it: networks, observation normalizer, ``beta``, ``lam_out``, multiplier; read
with :func:`fpo_ref.deep.train.load_trained_agent`): Table 1's ``num_envs`` x ``steps_per_epoch /
num_envs`` steps from resets seeded :data:`FRESH_SEED0` + i, actions from a generator seeded
:data:`FRESH_SEED0`. Every probe runs torch on one thread, as the
runs trained.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["EPISODE_SEED0", "FRESH_SEED0", "PROBES", "SAFE_AHEAD", "FreshEpoch", "corr", "fresh_epoch",
           "probe_episodes", "probe_region", "probe_snapshots", "probe_violations", "violation_ahead",
           "violation_runs"]

#: Reset seeds of a fresh epoch: 1000, 1001, ... A run's epoch ``e`` resets its env ``i`` with seed
#: ``seed * 1,000,003 + e * num_envs + i``, so with 20 envs only seed 0's epoch 50 began from these
#: states; the policy acting from them is the final one, not that epoch's.
FRESH_SEED0 = 1000
#: First reset seed of the episodes probe (seed 0's epoch 100 began from 2000-2019, as above); also
#: the seed of its action generator.
EPISODE_SEED0 = 2000
#: Steps looked ahead for "safe ahead": 20 steps is where gamma_c^t falls under 0.36 (gamma_c 0.95),
#: so a state with no violation in that window has a CDF under about 0.36 whatever comes later.
SAFE_AHEAD = 20


# ---- the quantities the probes judge by ------------------------------------------------------------
def corr(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of ``a`` and ``b``; NaN when either is constant.

    >>> corr(np.array([1.0, 2.0, 3.0]), np.array([2.0, 4.0, 7.0])) > 0.98, corr(np.ones(3), np.arange(3.0))
    (True, nan)
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"a and b must have one shape, got {a.shape} and {b.shape}")
    return float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")


def _time_major(cost: np.ndarray, done: np.ndarray, names: tuple[str, str]) -> tuple[np.ndarray, np.ndarray]:
    cost, done = np.asarray(cost), np.asarray(done, dtype=bool)
    if cost.ndim != 2 or cost.shape != done.shape:
        raise ValueError(f"{names[0]} and {names[1]} must be time-major (T, n_envs) of one shape, got "
                         f"{cost.shape} and {done.shape}")
    return cost, done


def violation_ahead(cost: np.ndarray, done: np.ndarray, gamma_c: float) -> np.ndarray:
    """The Monte-Carlo stand-in for the CDF on a time-major epoch ``(T, n_envs)``:
    ``y_t = max(c_t, gamma_c y_{t+1})`` within the episode (``y`` restarts after ``done``, and is 0
    past the epoch's last step), with ``c_t = 1`` where ``cost > 0``: the discounted indicator of a
    violation at or after step ``t``.

    >>> violation_ahead(np.array([[0.0], [0.0], [2.0]]), np.zeros((3, 1), bool), 0.5)[:, 0]
    array([0.25, 0.5 , 1.  ])
    """
    cost, done = _time_major(cost, done, ("cost", "done"))
    if not 0.0 <= gamma_c <= 1.0:
        raise ValueError(f"gamma_c must lie in [0, 1], got {gamma_c!r}")
    c = (cost > 0).astype(np.float64)
    y = np.zeros_like(c)
    for t in range(c.shape[0] - 1, -1, -1):
        nxt = np.zeros(c.shape[1]) if t + 1 == c.shape[0] else np.where(done[t], 0.0, y[t + 1])
        y[t] = np.maximum(c[t], gamma_c * nxt)
    return y


def violation_runs(c: np.ndarray, done: np.ndarray) -> np.ndarray:
    """Per step, the number of consecutive violating steps from it on (0 where ``c_t = 0``), cut at
    episode ends (``done``) and at the batch end; ``c`` and ``done`` are ``(T, n_envs)`` booleans.

    >>> violation_runs(np.array([[1], [1], [0], [1]], bool), np.zeros((4, 1), bool))[:, 0]
    array([2., 1., 0., 1.])
    >>> violation_runs(np.array([[1], [1]], bool), np.array([[1], [0]], bool))[:, 0]
    array([1., 1.])
    """
    c, done = _time_major(c, done, ("c", "done"))
    c = c.astype(bool)
    runs = np.zeros(c.shape)
    for t in range(c.shape[0] - 1, -1, -1):
        ahead = np.zeros(c.shape[1]) if t + 1 == c.shape[0] else np.where(done[t], 0.0, runs[t + 1])
        runs[t] = np.where(c[t], 1.0 + ahead, 0.0)
    return runs


# ---- one fresh epoch of a trained run ------------------------------------------------------------
@dataclass(frozen=True)
class FreshEpoch:
    """One fresh epoch of a trained run (module docstring)."""

    cfg: Any
    agent: Any
    checkpoint: dict
    rollout: Any
    """:class:`fpo_ref.deep.rollout.Rollout` of the epoch, ``(T, n_envs, ...)``."""
    stats: Any
    """:class:`fpo_ref.deep.rollout.EpisodeStats` of the episodes that finished in it."""
    raw_obs: np.ndarray | None
    """The raw observation of every step, ``(T, n_envs, obs_dim)`` (``keep_raw=True``), else ``None``."""


class _RecordingEnvs:
    """A vector env that keeps a copy of every observation its ``reset`` and ``step`` return."""

    def __init__(self, envs):
        self._envs, self.recorded = envs, []

    def __getattr__(self, name: str):
        return getattr(self._envs, name)

    def reset(self, **kwargs):
        raw, info = self._envs.reset(**kwargs)
        self.recorded.append(np.array(raw, dtype=np.float64, copy=True))
        return raw, info

    def step(self, action):
        raw, r, term, trunc, info = self._envs.step(action)
        self.recorded.append(np.array(raw, dtype=np.float64, copy=True))
        return raw, r, term, trunc, info


def fresh_epoch(run: Path, keep_raw: bool = False) -> FreshEpoch:
    """One fresh epoch of the trained run in folder ``run`` (module docstring)."""
    from fpo_ref.deep.rollout import collect
    from fpo_ref.deep.train import load_trained_agent, make_vector_env

    cfg, agent, ckpt = load_trained_agent(Path(run))
    envs = make_vector_env(cfg.run.env, cfg.run.num_envs)
    recorder = _RecordingEnvs(envs) if keep_raw else envs
    horizon = cfg.run.steps_per_epoch // cfg.run.num_envs
    try:
        seeds = list(range(FRESH_SEED0, FRESH_SEED0 + cfg.run.num_envs))
        ro, stats = collect(recorder, agent, horizon, seeds, torch.Generator().manual_seed(FRESH_SEED0))
    finally:
        envs.close()
    raw = None
    if keep_raw:  # x_0 from the reset, x_t from step t - 1: the observations the rollout's steps saw
        if len(recorder.recorded) != horizon + 1:
            raise RuntimeError(f"recorded {len(recorder.recorded)} observation batches for a {horizon}-step "
                               "epoch (expected one per step and one from the reset)")
        raw = np.stack(recorder.recorded[:horizon])
    return FreshEpoch(cfg, agent, ckpt, ro, stats, raw)


# ---- the probes ----------------------------------------------------------------------------------
def probe_region(run: Path) -> list[str]:
    """The ``region`` probe of ``run`` (module docstring), as printed lines."""
    ep = fresh_epoch(run)
    cfg, agent, ro, stats = ep.cfg, ep.agent, ep.rollout, ep.stats
    a = agent.epoch_batch(ro)
    c = (ro.cost > 0).astype(np.float64)
    mc = violation_ahead(ro.cost, ro.terminated | ro.truncated, cfg.ppo.cost_gamma)
    f, inside = a.f, a.feasible
    adv = agent.policy_advantage(a, np.arange(f.size))
    fpo = agent.algorithm
    lam_out = "" if fpo.lam_out.value is None else f", lam_out {fpo.lam_out.value:.2f}"
    lines = [f"{run}: beta {fpo.beta.optimizer.value:.3f}{lam_out}, epoch's episodes: "
             f"cost {stats.mean('costs'):.1f}, return {stats.mean('returns'):.1f}",
             f"  F_hat mean {f.mean():.3f}, share > 0.5 {np.mean(f > 0.5):.2f}, "
             f"> 0.9 {np.mean(f > 0.9):.2f}; "
             f"corr(F_hat, MC) {corr(f, mc.reshape(-1)):.2f} (MC mean {mc.mean():.3f})",
             f"  inside the region {inside.mean():.3f} of the steps; step violation rate {c.mean():.3f}"]
    groups = (("inside", inside), ("outside, c=0", ~inside & ~a.violating),
              ("outside, c=1", ~inside & a.violating))
    for name, m in groups:
        if m.sum() > 1:
            lines.append(f"  {name:12s} {m.sum():6d} steps: |A| {np.abs(a.adv_r_n[m]).mean():.3f}, "
                         f"|A_F| {np.abs(a.adv_f_n[m]).mean():.3f} (standardized); corr(Ā, A) "
                         f"{corr(adv[m], a.adv_r_n[m]):.2f}, corr(Ā, -A_F) {corr(adv[m], -a.adv_f_n[m]):.2f}")
    return lines


def probe_snapshots(run: Path) -> list[str]:
    """The ``snapshots`` probe of ``run`` (module docstring), as printed lines."""
    import copy

    from fpo_ref.deep.checkpoint import list_snapshots, load_snapshot

    ep = fresh_epoch(run, keep_raw=True)
    cfg, agent, ro, stats, raw = ep.cfg, ep.agent, ep.rollout, ep.stats, ep.raw_obs
    c = (ro.cost > 0).astype(np.float64)
    done = ro.terminated | ro.truncated
    mc = violation_ahead(ro.cost, done, cfg.ppo.cost_gamma)
    ahead = np.zeros_like(c)  # violations within the next SAFE_AHEAD steps of the episode
    for t in range(c.shape[0]):
        alive = np.ones(c.shape[1], dtype=bool)
        for k in range(t, min(t + SAFE_AHEAD, c.shape[0])):
            ahead[t] += alive * c[k]
            alive &= ~done[k]
    safe = (ahead == 0).reshape(-1)
    eps = cfg.fpo.eps
    lines = [f"{run}: final policy's epoch: cost {stats.mean('costs'):.1f}, "
             f"return {stats.mean('returns'):.1f}, "
             f"step violation rate {c.mean():.4f}, safe ahead ({SAFE_AHEAD} steps) {safe.mean():.3f}, "
             f"MC mean {mc.mean():.3f}; eps {eps}"]
    x = raw.reshape(-1, raw.shape[-1])
    epochs = list_snapshots(run)
    if not epochs:
        lines.append("  no snapshots/")
    n_epochs = int(cfg.run.total_steps // cfg.run.steps_per_epoch)
    for done_epochs in epochs:
        snap = load_snapshot(run, done_epochs)
        probe_agent = copy.deepcopy(agent)
        probe_agent.snapshot_critic.load_state_dict(snap["f"])
        probe_agent.norm.load_state_dict(snap["norm"])
        with torch.no_grad():
            f = probe_agent.snapshot_critic(probe_agent.observe(x, update=False)).double().numpy().reshape(-1)
        inside = f <= eps
        check = ""
        if done_epochs == epochs[-1] and snap["epoch"] + 1 == n_epochs:
            # the last snapshot is the final critic: it must give the rollout's own F_hat
            check = f" (the rollout's own F_hat: max difference {np.abs(f - ro.f.reshape(-1)).max():.1e})"
        lines.append(f"  after epoch {snap['epoch'] + 1:4d} ({snap['env_steps']:>10,} steps): "
                     f"F_hat mean {f.mean():.3f}, inside {inside.mean():.3f}, "
                     f"inside among safe-ahead steps {inside[safe].mean():.3f}, "
                     f"corr(F_hat, MC) {corr(f, mc.reshape(-1)):.2f}{check}")
    return lines


def probe_violations(run: Path) -> list[str]:
    """The ``violations`` probe of the FPO run ``run`` (module docstring), as printed lines;
    ``ValueError`` for a run of another algorithm."""
    from fpo_ref.deep.checkpoint import read_config

    algo = read_config(Path(run)).run.algo
    if algo != "fpo":
        raise ValueError(f"{run}: an FPO run is needed (this one is {algo})")
    ep = fresh_epoch(run)
    cfg, agent, ro = ep.cfg, ep.agent, ep.rollout
    a = agent.epoch_batch(ro)
    c = ro.cost > 0
    f, adv_f = np.asarray(a.f).reshape(c.shape), np.asarray(a.adv_f).reshape(c.shape)
    done = ro.terminated | ro.truncated
    runs = violation_runs(c, done)  # (T, n_envs)
    lines = [f"{run}: gamma_c {cfg.ppo.cost_gamma}, lambda {cfg.ppo.lam}; violating steps {c.mean():.4f}"]
    if not c.any():
        return [*lines, "  no violating step in the epoch"]
    lines += [f"  violating steps: F_hat mean {f[c].mean():.3f} (share > 0.9 {np.mean(f[c] > 0.9):.3f}), "
              f"raw A_F mean {adv_f[c].mean():.4f}, std {adv_f[c].std():.4f}, min {adv_f[c].min():.4f}",
              f"  other steps:     F_hat mean {f[~c].mean():.3f}, raw A_F mean {adv_f[~c].mean():.4f}, "
              f"std {adv_f[~c].std():.4f}"]
    carried = np.zeros(c.shape, bool)  # the step continues a run begun before it in its episode
    carried[1:] = c[:-1] & ~done[:-1]
    starts = c & ~carried
    lines += [f"  run of consecutive violating steps from a violating step: mean {runs[c].mean():.1f}, "
              f"median {np.median(runs[c]):.0f}; {int(starts.sum())} runs begin in the epoch, "
              f"mean length {runs[starts].mean():.1f}",
              f"  at violating steps: corr(A_F, violating steps still ahead) {corr(adv_f[c], runs[c]):.2f}"]
    if a.adv_rec is not None:  # the release's recovery critic
        adv_rc = np.asarray(a.adv_rec).reshape(c.shape)
        lines.append(f"  recovery advantage A_RC at violating steps: mean {adv_rc[c].mean():.4f}, std "
                     f"{adv_rc[c].std():.4f}; corr(A_RC, violating steps still ahead) "
                     f"{corr(adv_rc[c], runs[c]):.2f}")
    return lines


def probe_episodes(run: Path, episodes: int = 10) -> list[str]:
    """The ``episodes`` probe of ``run`` with ``episodes`` episodes per mode (module docstring)."""
    from fpo_ref.deep.envs.registry import make_env
    from fpo_ref.deep.train import load_trained_agent

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes must be an int of at least 1, got {episodes!r}")
    cfg, agent, ckpt = load_trained_agent(Path(run))
    env = make_env(cfg.run.env)
    low, high = env.action_space.low, env.action_space.high
    std = torch.exp(agent.actor.log_std.detach()).numpy()
    lines = [f"{run}: epoch {ckpt['epoch']}, {ckpt['env_steps']:,} env steps; the policy's standard "
             f"deviation per action component {np.array2string(std, precision=2)} "
             f"(action box {low.min():g} to {high.max():g})"]
    try:
        for mode in ("sampled", "mean"):
            lines += _episodes(agent, env, mode, episodes)
    finally:
        env.close()
    return lines


def _episodes(agent, env, mode: str, episodes: int) -> list[str]:
    low, high = env.action_space.low, env.action_space.high
    gen = torch.Generator().manual_seed(EPISODE_SEED0)
    rets, costs, lens, falls, vel, over, terms, clipped, mean_out = [], [], [], 0, [], [], {}, [], []
    for ep in range(episodes):
        raw, _ = env.reset(seed=EPISODE_SEED0 + ep)
        ret = cost = 0.0
        n = 0
        while True:
            with torch.no_grad():
                dist = agent.actor.distribution(agent.observe(raw[None], update=False))
                act = dist.mean if mode == "mean" else agent.sample(dist, gen)[0]
            a = act.numpy()[0]
            clipped.append((a < low) | (a > high))
            mean_out.append((dist.mean.numpy()[0] < low) | (dist.mean.numpy()[0] > high))
            raw, r, term, trunc, info = env.step(np.clip(a, low, high))
            ret += float(r)
            cost += float(info["cost"])
            n += 1
            if "cost_velocity" in info:
                vel.append(float(info["cost_velocity"]))
                over.append(float(info["cost"]) > 0)
            for k, v in info.items():
                if k.startswith("reward_"):
                    terms.setdefault(k, []).append(float(v))
            if term or trunc:
                falls += bool(term)
                break
        rets.append(ret)
        costs.append(cost)
        lens.append(n)
    line = (f"  {mode:7s}: return {np.mean(rets):8.1f} (min {np.min(rets):.0f}, max {np.max(rets):.0f}), "
            f"cost {np.mean(costs):6.2f}, length {np.mean(lens):6.1f}, ended before the limit "
            f"{falls}/{episodes}")
    if vel:
        line += f"; step velocity {np.mean(vel):.3f}, share over threshold {np.mean(over):.4f}"
    lines = [line, f"           action components outside the box (clipped) {np.mean(clipped):.3f}; "
                   f"mean action outside it {np.mean(mean_out):.3f}"]
    if terms:
        means = ", ".join(f"{k} {np.mean(v):.3f}" for k, v in sorted(terms.items()))
        lines.append(f"           per step: {means}")
    return lines


#: The probes by the name the CLI takes.
PROBES: dict[str, Callable[..., list[str]]] = {"region": probe_region, "snapshots": probe_snapshots,
                                               "violations": probe_violations, "episodes": probe_episodes}

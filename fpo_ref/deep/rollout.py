"""Rollout collection: one epoch of ``T`` vector steps into a time-major :class:`Rollout`.

Conventions (see ``docs/algorithm.md``):

* every epoch starts from freshly reset environments, seeded from ``(seed, epoch)``, so the state
  at an epoch boundary is a function of the seed alone and a resumed run continues exactly; an
  episode still running at the end of the epoch is cut and bootstrapped like a time-limit
  truncation (with Table 1's settings, 20 envs x 1000 steps = 20000 steps per epoch, an episode
  that is not terminated early fills the epoch exactly);
* observations are normalised with running statistics that are updated online, as they arrive,
  and stored normalised, so the update sees exactly what the rollout policy saw;
* ``x_next`` values are taken from the final observation at a truncated or terminated step
  (Gymnasium's same-step autoreset puts it in ``info["final_obs"]``), and the step's cost from
  ``info["final_info"]`` there;
* ``c_t = 1[cost_t > 0]`` is the violation indicator of the step, computed by the environment on
  the state after the step (Safety-Gymnasium's convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["EpisodeStats", "Rollout", "collect", "step_costs"]


@dataclass
class Rollout:
    """Time-major arrays of one epoch, ``(T, n_envs, ...)``.

    ``obs`` are normalised observations (float32 tensor), ``act`` the sampled (unclipped) actions,
    ``logp`` their log-probabilities under the rollout policy and ``mu``/``std`` its Gaussian (for
    the exact KL of the early stop); ``v``/``v_next`` the value critic at
    ``x_t``/``x_{t+1}`` and ``f``/``f_next`` the feasibility (or cost) critic, float64 numpy;
    ``rc``/``rc_next`` the recovery critic of the released variant (``None`` without one).
    """

    obs: torch.Tensor
    act: torch.Tensor
    logp: torch.Tensor
    mu: torch.Tensor
    std: torch.Tensor
    r: np.ndarray
    cost: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    v: np.ndarray
    v_next: np.ndarray
    f: np.ndarray
    f_next: np.ndarray
    rc: np.ndarray | None = None
    rc_next: np.ndarray | None = None


@dataclass
class EpisodeStats:
    """Returns, costs and lengths of the episodes finished during the epoch."""

    returns: list[float]
    costs: list[float]
    lengths: list[int]

    def mean(self, name: str) -> float:
        vals = getattr(self, name)
        return float(np.mean(vals)) if vals else float("nan")


def step_costs(info: dict, done: np.ndarray, n_envs: int) -> np.ndarray:
    """The per-env cost of a vector step; for envs that just ended it is in ``final_info``."""
    cost = np.zeros(n_envs)
    if "cost" in info:
        mask = info.get("_cost", np.ones(n_envs, bool))
        cost[mask] = np.asarray(info["cost"], dtype=np.float64)[mask]
    if done.any():
        final = info.get("final_info")
        if final is None or "cost" not in final:
            raise KeyError("the environment did not report info['cost'] on a final step")
        fmask = np.asarray(final.get("_cost", done)) & done
        cost[fmask] = np.asarray(final["cost"], dtype=np.float64)[fmask]
    return cost


def collect(envs, agent, horizon: int, seeds: list[int], generator: torch.Generator,
            on_step=None) -> tuple[Rollout, EpisodeStats]:
    """Run ``horizon`` vector steps of ``agent``'s policy from a fresh seeded reset."""
    n = envs.num_envs
    low = envs.single_action_space.low
    high = envs.single_action_space.high
    raw, _ = envs.reset(seed=seeds)
    obs_dim = raw.shape[-1]
    # The observation of step t + 1 is normalised (and enters the running statistics) once, when
    # it arrives; the same tensor is the policy's input at t + 1.
    act_dim = envs.single_action_space.shape[0]
    obs_buf = torch.zeros((horizon, n, obs_dim))
    act_buf = torch.zeros((horizon, n, act_dim))
    logp_buf = torch.zeros((horizon, n))
    mu_buf = torch.zeros((horizon, n, act_dim))
    std_buf = torch.zeros((horizon, n, act_dim))
    critic_names = agent.critic_names  # ("v", "f") or ("v", "f", "rc"), the order of agent.critics
    arrays = {k: np.zeros((horizon, n)) for k in ("r", "cost", *critic_names,
                                                  *(f"{c}_next" for c in critic_names))}
    term_buf = np.zeros((horizon, n), dtype=bool)
    trunc_buf = np.zeros((horizon, n), dtype=bool)
    ep_ret, ep_cost, ep_len = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
    stats = EpisodeStats([], [], [])
    obs = agent.observe(raw)
    with torch.no_grad():
        values = agent.critics(obs)
    for t in range(horizon):
        with torch.no_grad():
            dist = agent.actor.distribution(obs)
            act, logp = agent.sample(dist, generator)
        if not torch.isfinite(act).all():
            raise FloatingPointError(
                f"the policy's action is not finite at step {t} of the epoch: NaN or inf in the "
                "observations or in the actor's parameters")
        raw_next, r, term, trunc, info = envs.step(np.clip(act.numpy(), low, high))
        done = np.logical_or(term, trunc)
        cost = step_costs(info, done, n)
        obs_next = agent.observe(raw_next)
        with torch.no_grad():
            # V(x_{t+1}) is the next step's V(x_t), except where the env was reset (take the final
            # observation) and at the last step of the epoch. The same for every critic.
            new_values = agent.critics(obs_next)
            next_values = [x.clone() for x in new_values]
            if done.any():
                idx = np.flatnonzero(done)
                final = np.stack([info["final_obs"][i] for i in idx])
                for nxt, fin in zip(next_values, agent.critics(agent.observe(final, update=False)),
                                    strict=True):
                    nxt[idx] = fin
        obs_buf[t], act_buf[t], logp_buf[t] = obs, act, logp
        mu_buf[t], std_buf[t] = dist.mean, dist.stddev
        arrays["r"][t], arrays["cost"][t] = r, cost
        for name, now, nxt in zip(critic_names, values, next_values, strict=True):
            arrays[name][t], arrays[f"{name}_next"][t] = now.numpy(), nxt.numpy()
        term_buf[t], trunc_buf[t] = term, trunc
        ep_ret += r
        ep_cost += cost
        ep_len += 1
        for i in np.flatnonzero(done):
            stats.returns.append(float(ep_ret[i]))
            stats.costs.append(float(ep_cost[i]))
            stats.lengths.append(int(ep_len[i]))
            ep_ret[i] = ep_cost[i] = 0.0
            ep_len[i] = 0
        obs, values = obs_next, new_values
        if on_step is not None:
            on_step(t + 1, stats)
    rollout = Rollout(obs_buf, act_buf, logp_buf, mu_buf, std_buf, terminated=term_buf,
                      truncated=trunc_buf, **arrays)
    return rollout, stats

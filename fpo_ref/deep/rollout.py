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

Per vector step the loop makes the network calls the arithmetic needs and no more: the actor's
mean at ``x_t`` (the action needs it), each critic once at ``x_{t+1}`` (which is also the next
step's ``x_t``), and each critic once more at the final observations of the envs that just ended,
each call without ``nn.Module`` dispatch (:class:`~fpo_ref.deep.networks.InferenceMLP`). The
calls are not merged (the networks' first layers side by side in one product, one critic call
over the next and the final observations): the BLAS picks its kernel by the shape of a product,
and a merged product gives the separate calls' floats only where the kernels it picks for the
merged shape round every row as the separate ones do, which holds for some shapes on some CPUs
and not for others (a critic's output layer over ``20 + k`` rows differs in the last bit from
calls over 20 and ``k`` rows), so they are not used. What does not depend on the step is done
once per epoch: the policy's standard deviation ``exp(log_std)`` (state-independent), and the
log-probabilities of the actions, evaluated after the loop over the whole epoch with
``torch.distributions.Normal``'s formula (its ``log(std)`` computed as each step's ``Normal``
computed it, the rest ``+ - * /``, so each row gets the value a per-step evaluation gives).
Buffers are preallocated and filled in place; the observation normaliser runs in numpy on the raw
float64 observations (:meth:`~fpo_ref.deep.agent.Agent.observe`); episode statistics are
updated with array operations where episodes end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from fpo_ref.deep.networks import InferenceMLP, normal_log_prob

__all__ = ["EpisodeStats", "Rollout", "collect", "step_costs"]


@dataclass
class Rollout:
    """Time-major arrays of one epoch, ``(T, n_envs, ...)``.

    ``obs`` are normalised observations (float32 tensor), ``act`` the sampled (unclipped) actions,
    ``logp`` their log-probabilities under the rollout policy and ``mu``/``std`` its Gaussian (for
    the exact KL of the early stop); ``v``/``v_next`` the value critic at
    ``x_t``/``x_{t+1}`` and ``f``/``f_next`` FPO's feasibility critic ``F_phi`` or PPO-Lag's cost
    critic (``None`` for PPO), float64 numpy; ``rc``/``rc_next`` the recovery critic ``R_psi`` of the
    released variant (``None`` without one).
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
    f: np.ndarray | None = None
    f_next: np.ndarray | None = None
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
    """Run ``horizon`` vector steps of ``agent``'s policy from a fresh seeded reset.

    ``on_step(t, stats)`` is called after each step ``t = 1..horizon`` with the episodes finished
    so far. The action noise is one ``torch.randn((n_envs, act_dim), generator=generator)`` per
    step. Raises ``FloatingPointError`` at the first step whose action is not finite.
    """
    n = envs.num_envs
    low = envs.single_action_space.low
    high = envs.single_action_space.high
    raw, _ = envs.reset(seed=seeds)
    obs_dim = raw.shape[-1]
    act_dim = envs.single_action_space.shape[0]
    obs_buf = torch.zeros((horizon, n, obs_dim))
    act_buf = torch.zeros((horizon, n, act_dim))
    mu_buf = torch.zeros((horizon, n, act_dim))
    # (Rollout field, network): ("v",), ("v", "f") or ("v", "f", "rc"), the order of agent.critics.
    critic_names = [name for name, _ in agent.rollout_critics]
    critics = [net.inference() for _, net in agent.rollout_critics]
    actor_mean = InferenceMLP(agent.actor.mean)
    # values[c][t] is critic c at x_t for t = 0..T (x_T: the observation after the last step);
    # final[c][t, i] at the final observation where env i ended at step t.
    values = [np.zeros((horizon + 1, n)) for _ in critic_names]
    final = [np.zeros((horizon, n)) for _ in critic_names]
    r_buf, cost_buf = np.zeros((horizon, n)), np.zeros((horizon, n))
    term_buf = np.zeros((horizon, n), dtype=bool)
    trunc_buf = np.zeros((horizon, n), dtype=bool)
    ep_ret, ep_cost, ep_len = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
    stats = EpisodeStats([], [], [])
    with torch.no_grad():
        std = agent.actor.log_std.exp()  # state-independent: the same for every step and row
        obs = agent.observe(raw)
        for c, critic in enumerate(critics):
            values[c][0] = critic(obs).numpy()
    for t in range(horizon):
        with torch.no_grad():
            mu = actor_mean(obs)
            noise = torch.randn((n, act_dim), generator=generator)
            act_np = torch.add(mu, std * noise, out=act_buf[t]).numpy()
            obs_buf[t].copy_(obs)
            mu_buf[t].copy_(mu)
        if not np.isfinite(act_np).all():
            raise FloatingPointError(
                f"the policy's action is not finite at step {t} of the epoch: NaN or inf in the "
                "observations or in the actor's parameters")
        # np.clip's values (maximum, then minimum), without its argument handling.
        raw_next, r, term, trunc, info = envs.step(np.minimum(np.maximum(act_np, low), high))
        done = np.logical_or(term, trunc)
        any_done = done.any()
        cost = step_costs(info, done, n)
        with torch.no_grad():
            # V(x_{t+1}) is the next step's V(x_t), except where the env was reset (take the final
            # observation) and at the last step of the epoch. The same for every critic.
            obs = agent.observe(raw_next)
            for c, critic in enumerate(critics):
                values[c][t + 1] = critic(obs).numpy()
            if any_done:
                idx = np.flatnonzero(done)
                fin_obs = agent.observe(np.stack([info["final_obs"][i] for i in idx]), update=False)
                for c, critic in enumerate(critics):
                    final[c][t, idx] = critic(fin_obs).numpy()
        r_buf[t], cost_buf[t] = r, cost
        term_buf[t], trunc_buf[t] = term, trunc
        ep_ret += r
        ep_cost += cost
        ep_len += 1
        if any_done:
            stats.returns.extend(ep_ret[idx].tolist())
            stats.costs.extend(ep_cost[idx].tolist())
            stats.lengths.extend(ep_len[idx].tolist())
            ep_ret[idx] = ep_cost[idx] = 0.0
            ep_len[idx] = 0
        if on_step is not None:
            on_step(t + 1, stats)
    ended = term_buf | trunc_buf
    arrays = {}
    for c, name in enumerate(critic_names):
        arrays[name] = values[c][:horizon].copy()
        arrays[f"{name}_next"] = np.where(ended, final[c], values[c][1:])
    with torch.no_grad():
        loc, scale = torch.broadcast_tensors(mu_buf, std)
        # log(std) as each step's Normal computed it, on its (n_envs, act_dim) expansion (the same
        # call for every step), then repeated over the epoch; the rest of the formula is + - * /.
        step_log = std.expand(n, act_dim).log()
        logp = normal_log_prob(loc, scale, act_buf, lambda s: step_log.expand(s.shape)).sum(-1)
        std_buf = scale.contiguous()
    rollout = Rollout(obs_buf, act_buf, logp, mu_buf, std_buf, r=r_buf, cost=cost_buf,
                      terminated=term_buf, truncated=trunc_buf, **arrays)
    return rollout, stats

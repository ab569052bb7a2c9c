"""The agent shared by FPO, PPO and PPO-Lagrangian: networks, advantages and the update.

The three algorithms share every line except the advantage they feed to the clipped policy loss
and the scalar they adapt (Sec. 4.4, Algorithm 1):

* ``ppo``: ``Ā = A`` (standardised reward GAE);
* ``ppo_lag``: ``Ā = (A - λ A_c) / (1 + λ)`` with a cost critic and a Lagrange multiplier ``λ``
  stepped by Adam on ``-λ (J_c - limit)`` once per epoch (OmniSafe's PPO-Lag);
* ``fpo``: ``Ā = α A - (1 - α) A_F`` with ``α = (1 - F_phi/ε)^β`` inside ``{F_phi <= ε}`` and
  ``α = 0`` outside (sign-corrected, see docs/findings.md), the feasibility critic trained by
  Eq. (16), and ``β`` stepped by Eq. (14) once per epoch (``--beta-update epoch``, the default) or
  after every policy minibatch (``--beta-update minibatch``).

Two ablation switches reproduce where the authors' released code departs from the paper:
``--feasible-mask target`` decides the region and ``α`` from the GAE target ``F_phi + A_F``
instead of ``F_phi``, and ``--beta-optimizer adam`` moves ``β`` with Adam on the Eq. (14)
increment instead of the plain step (docs/algorithm.md).

Every formula is a call into :mod:`fpo_ref.core`; the advantages are computed in float64 numpy.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from fpo_ref import core
from fpo_ref.deep import fast_tanh
from fpo_ref.deep.config import Config
from fpo_ref.deep.networks import Critic, GaussianActor, RunningNorm
from fpo_ref.deep.rollout import Rollout

__all__ = ["Advantages", "Agent", "TrainingDiverged"]


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the run stops and keeps its last good checkpoint."""


class Advantages:
    """The epoch's flattened training data: advantages, regression targets and masks."""

    def __init__(self, **arrays: np.ndarray):
        self.__dict__.update(arrays)


def _standardise(x: np.ndarray) -> np.ndarray:
    return (x - x.mean()) / (x.std() + 1e-8)


class Agent(nn.Module):
    """Actor, value critic and the feasibility (FPO) or cost (PPO-Lag) critic, with optimisers."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: Config, generator: torch.Generator):
        super().__init__()
        self.cfg = cfg
        ppo = cfg.ppo
        self.algo = cfg.run.algo
        self.norm = RunningNorm(obs_dim)
        tanh = fast_tanh.resolve_impl(ppo.tanh_impl)
        self.actor = GaussianActor(obs_dim, act_dim, ppo.hidden_sizes, ppo.init_log_std, generator, tanh)
        self.v = Critic(obs_dim, ppo.hidden_sizes, generator, tanh_impl=tanh)
        # FPO's F_phi (sigmoid-bounded for the CDF); PPO-Lag's and the CVF ablation's cost critic.
        bounded = self.algo == "fpo" and cfg.fpo.feasibility == "cdf"
        self.f = Critic(obs_dim, ppo.hidden_sizes, generator, bounded=bounded, tanh_impl=tanh)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=ppo.actor_lr)
        self.opt_v = torch.optim.Adam(self.v.parameters(), lr=ppo.critic_lr)
        self.opt_f = torch.optim.Adam(self.f.parameters(), lr=ppo.critic_lr)
        self.beta = float(cfg.fpo.beta_init)
        # The --beta-optimizer adam ablation: Adam on -g for a float64 copy of beta (not a module
        # parameter, so checkpoints of every algorithm have the same model keys).
        self._beta_t = torch.tensor(self.beta, dtype=torch.float64, requires_grad=True)
        self.opt_beta = torch.optim.Adam([self._beta_t], lr=cfg.fpo.beta_lr)
        self.multiplier = nn.Parameter(torch.tensor(float(cfg.lagrange.lagrange_init)))
        self.opt_multiplier = torch.optim.Adam([self.multiplier], lr=cfg.lagrange.lagrange_lr)

    # ---- acting ---------------------------------------------------------------------------
    def observe(self, raw: np.ndarray, update: bool = True) -> torch.Tensor:
        x = torch.as_tensor(np.asarray(raw), dtype=torch.float64)
        if not self.cfg.ppo.obs_normalize:
            return x.to(torch.float32)
        if update:
            self.norm.update(x)
        return self.norm(x)

    def act(self, obs: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        return self.sample(self.actor.distribution(obs), generator)

    @staticmethod
    def sample(dist: torch.distributions.Normal,
               generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """An action from ``dist`` drawn with ``generator``, and its log-probability."""
        noise = torch.randn(dist.mean.shape, generator=generator)
        act = dist.mean + dist.stddev * noise
        return act, dist.log_prob(act).sum(-1)

    @property
    def clip_f_target(self) -> bool:
        """Whether Eq. (16)'s target is clipped to [0, 1]: FPO with the CDF and ``--clip-f-target``."""
        fpo = self.cfg.fpo
        return self.algo == "fpo" and fpo.feasibility == "cdf" and fpo.clip_f_target

    def critics(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.v(obs), self.f(obs)

    # ---- advantages -----------------------------------------------------------------------
    def advantages(self, ro: Rollout) -> Advantages:
        """Reward GAE and the feasibility (Eq. 15) or cost GAE, flattened over ``(T, n_envs)``."""
        ppo, fpo = self.cfg.ppo, self.cfg.fpo
        adv_r = core.gae(ro.r, ro.v, ro.v_next, ro.terminated, ro.truncated, ppo.gamma, ppo.lam)
        c = (ro.cost > 0).astype(np.float64)
        if self.algo == "fpo" and fpo.feasibility == "cdf":
            adv_f = core.cdf_gae(c, ro.f, ro.f_next, ro.terminated, ro.truncated, ppo.cost_gamma,
                                 ppo.lam_c)
        else:  # the discounted cost value: PPO-Lag's cost critic and FPO's CVF ablation
            adv_f = core.gae(ro.cost, ro.f, ro.f_next, ro.terminated, ro.truncated, ppo.cost_gamma,
                             ppo.lam_c)
        flat = {k: np.asarray(v).reshape(-1) for k, v in
                {"adv_r": adv_r, "adv_f": adv_f, "v": ro.v, "f": ro.f}.items()}
        norm = _standardise if ppo.adv_normalize else (lambda x: x)
        flat["adv_r_n"] = norm(flat["adv_r"])
        flat["adv_f_n"] = norm(flat["adv_f"])
        if fpo.feasible_mask == "target":  # Eq. (16)'s target, clipped as the F_phi regression clips it
            flat["f_mask"] = core.feasibility_target(flat["f"], flat["adv_f"], clip=self.clip_f_target)
        else:
            flat["f_mask"] = flat["f"]
        flat["feasible"] = flat["f_mask"] <= fpo.eps
        return Advantages(**flat)

    def policy_advantage(self, a: Advantages, idx: np.ndarray) -> np.ndarray:
        """``Ā`` of the algorithm for the samples ``idx`` (uses the current ``β`` / ``λ``)."""
        if self.algo == "ppo":
            return a.adv_r_n[idx]
        if self.algo == "ppo_lag":
            return core.lagrangian_advantage(a.adv_r_n[idx], a.adv_f_n[idx], float(self.multiplier.detach()))
        return core.region_wise_advantage(a.adv_r_n[idx], a.adv_f_n[idx], a.f_mask[idx], self.cfg.fpo.eps,
                                          self.beta)

    # ---- the exponent (FPO) ---------------------------------------------------------------
    def step_beta(self, f: np.ndarray, adv_f: np.ndarray, ratio: np.ndarray) -> None:
        """Move ``β`` by Eq. (14) on these samples: the plain step, or Adam (the ablation)."""
        fpo = self.cfg.fpo
        gamma = self.cfg.ppo.cost_gamma
        if fpo.beta_optimizer == "step":
            self.beta = core.beta_step(self.beta, f, adv_f, ratio, gamma, fpo.eps, fpo.beta_lr)
            return
        g = core.beta_increment(f, adv_f, ratio, gamma, fpo.eps)
        with torch.no_grad():
            self._beta_t.fill_(self.beta)
        self.opt_beta.zero_grad()
        self._beta_t.grad = torch.tensor(-g, dtype=torch.float64)
        self.opt_beta.step()
        # g >= 0, so Adam's first moment is <= 0 and its step never lowers beta.
        self.beta = float(self._beta_t.detach())

    # ---- the multiplier (PPO-Lag) ---------------------------------------------------------
    def update_multiplier(self, mean_episode_cost: float) -> None:
        """One Adam step on ``-λ (J_c - limit)``, then ``λ >= 0`` (OmniSafe's Lagrange object)."""
        if self.algo != "ppo_lag" or not np.isfinite(mean_episode_cost):
            return
        self.opt_multiplier.zero_grad()
        loss = -self.multiplier * (mean_episode_cost - self.cfg.lagrange.cost_limit)
        loss.backward()
        self.opt_multiplier.step()
        with torch.no_grad():
            self.multiplier.clamp_(min=0.0)

    # ---- the update -----------------------------------------------------------------------
    def _critic_step(self, critic: Critic, opt: torch.optim.Optimizer, loss: torch.Tensor) -> float:
        ppo = self.cfg.ppo
        loss = loss + ppo.critic_norm_coef * sum((p**2).sum() for p in critic.net.parameters())
        if not torch.isfinite(loss):
            raise TrainingDiverged(f"critic loss is {float(loss.detach())}")
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(critic.parameters(), ppo.max_grad_norm)
        opt.step()
        return float(loss.detach())

    def update(self, ro: Rollout, a: Advantages, rng: np.random.Generator) -> dict[str, float]:
        """``update_iters`` passes of minibatch steps on (17), (16) and (18); KL early stop."""
        ppo, fpo = self.cfg.ppo, self.cfg.fpo
        obs = ro.obs.reshape(-1, ro.obs.shape[-1])
        act = ro.act.reshape(-1, ro.act.shape[-1])
        logp_old = ro.logp.reshape(-1)
        old_dist = torch.distributions.Normal(ro.mu.reshape(act.shape), ro.std.reshape(act.shape))
        t = {k: torch.as_tensor(getattr(a, k), dtype=torch.float32) for k in ("adv_r", "adv_f", "v", "f")}
        n = obs.shape[0]
        batch = min(ppo.batch_size, n)
        sums = {"loss_pi": 0.0, "loss_v": 0.0, "loss_f": 0.0, "clip_frac": 0.0, "entropy": 0.0}
        steps = iters = 0
        kl = 0.0
        for _ in range(ppo.update_iters):
            iters += 1
            perm = rng.permutation(n)
            for start in range(0, n, batch):
                idx = perm[start:start + batch]
                ti = torch.as_tensor(idx)
                sums["loss_v"] += self._critic_step(self.v, self.opt_v, core.value_loss(
                    self.v(obs[ti]), t["v"][ti], t["adv_r"][ti]))
                if self.algo != "ppo":
                    sums["loss_f"] += self._critic_step(self.f, self.opt_f, core.feasibility_loss(
                        self.f(obs[ti]), t["f"][ti], t["adv_f"][ti], clip_target=self.clip_f_target))
                dist = self.actor.distribution(obs[ti])
                ratio = torch.exp(dist.log_prob(act[ti]).sum(-1) - logp_old[ti])
                adv_bar = torch.as_tensor(self.policy_advantage(a, idx), dtype=torch.float32)
                entropy = dist.entropy().sum(-1).mean()
                loss_pi = core.clipped_policy_loss(ratio, adv_bar, ppo.clip) - ppo.entropy_coef * entropy
                if not torch.isfinite(loss_pi):
                    raise TrainingDiverged(f"policy loss is {float(loss_pi.detach())}")
                self.opt_actor.zero_grad()
                loss_pi.backward()
                nn.utils.clip_grad_norm_(self.actor.parameters(), ppo.max_grad_norm)
                self.opt_actor.step()
                if self.algo == "fpo" and fpo.beta_update == "minibatch":  # Eq. (14), this minibatch's ratio
                    self.step_beta(a.f[idx], a.adv_f[idx], ratio.detach().double().numpy())
                sums["loss_pi"] += float(loss_pi.detach())
                sums["entropy"] += float(entropy.detach())
                sums["clip_frac"] += float(((ratio - 1).abs() > ppo.clip).float().mean())
                steps += 1
            with torch.no_grad():  # exact KL(pi_old || pi_new) of the Gaussians, averaged over states
                new_dist = self.actor.distribution(obs)
                kl = float(torch.distributions.kl_divergence(old_dist, new_dist).sum(-1).mean())
            if kl > ppo.target_kl:
                break
        if self.algo == "fpo" and fpo.beta_update == "epoch":  # one Eq. (14) step on the whole batch
            with torch.no_grad():
                ratio_all = torch.exp(self.actor.log_prob(obs, act) - logp_old)
            self.step_beta(a.f, a.adv_f, ratio_all.double().numpy())
        out = {k: v / max(steps, 1) for k, v in sums.items()}
        returns = a.v + a.adv_r
        var = np.var(returns)
        out.update(
            approx_kl=kl,
            update_iters=float(iters),
            explained_variance=float(1 - np.var(returns - a.v) / var) if var > 0 else float("nan"),
            feasible_share=float(np.mean(a.feasible)) if self.algo == "fpo" else float("nan"),
            beta=self.beta,
            multiplier=float(self.multiplier.detach()),
            log_std=float(self.actor.log_std.detach().mean()),
        )
        return out

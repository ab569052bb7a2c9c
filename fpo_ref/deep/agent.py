"""The agent shared by FPO, PPO and PPO-Lagrangian: networks, the epoch's batch and the update loop.

The three algorithms share every line here: the actor ``π_θ``, the value critic ``V_ω``, the
observation normaliser, the rollout's action sampling, the reward GAE, and one PPO-style update loop
(``update_iters`` passes of minibatches: the critics' steps with their L2 penalty and gradient clip,
the clipped policy loss (18) with its entropy bonus, the KL early stop). What differs is an
algorithm (:mod:`fpo_ref.deep.algorithms`: ``ppo``, ``ppo_lag``, ``fpo``): its second critic, its
advantage ``Ā`` and the scalars it adapts, each a part (:mod:`fpo_ref.deep.parts`) chosen once
from the resolved config. The update has no configuration branch; a variant or an ablation is a
different choice of parts.

PPO and PPO-Lag run with OmniSafe 0.5.0's conventions by default (``--baseline-conventions
omnisafe``; docs/algorithm.md, "Baseline conventions"); FPO has four of them (``config.FPO_CONVENTIONS``
and the log std), ours under ``--variant paper`` and OmniSafe's under ``--variant released``. The
conventions the shared loop has (the entropy bonus, the biases, the observation normaliser) are
parts too.

Every formula is a call into :mod:`fpo_ref.core`; the advantages are computed in float64 numpy.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from fpo_ref import core
from fpo_ref.deep import fast_tanh, parts
from fpo_ref.deep.algorithms import MODULES
from fpo_ref.deep.batch import CostBatch, EpochBatch, FeasibilityBatch
from fpo_ref.deep.config import BASELINE_SWITCHES, VARIANT_SWITCHES, Config
from fpo_ref.deep.networks import (
    Critic,
    GaussianActor,
    RunningNorm,
    normal_entropy,
    normal_kl,
    normal_log_prob,
    repeated_row_scale,
)
from fpo_ref.deep.parts import (  # noqa: F401  (the names' home before the parts; analysis code imports them)
    OMNISAFE_OBS_CLIP,
    OMNISAFE_OBS_STD_FLOOR,
    omnisafe_normalise,
    omnisafe_normalise_numpy,
    released_stored_values,
)
from fpo_ref.deep.rollout import Rollout

__all__ = ["Agent", "CostBatch", "EpochBatch", "FeasibilityBatch", "TrainingDiverged", "check_resolved"]


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the run stops and keeps its last good checkpoint."""


def _clip_grad_norm_(params: list[nn.Parameter], max_norm: float) -> None:
    """``nn.utils.clip_grad_norm_(params, max_norm)`` with the scaling by 1 left out.

    The same operations as torch's (``torch/nn/utils/clip_grad.py``: the foreach norms, the norm of
    their stack, ``max_norm / (norm + 1e-6)`` clamped to 1); where that coefficient is exactly 1
    the gradients are kept instead of multiplied by it, which leaves every value as it is.
    """
    grads = [p.grad for p in params if p.grad is not None]
    if not grads:
        return
    total_norm = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
    clip_coef = torch.clamp(max_norm / (total_norm + 1e-6), max=1.0)
    if not float(clip_coef) == 1.0:  # also a NaN coefficient, which torch multiplies in
        torch._foreach_mul_(grads, clip_coef)


def _adam_step(opt: torch.optim.Adam) -> None:
    """``opt.step()`` by Adam's multi-tensor ("foreach") implementation, its recorded setting kept.

    On the CPU the foreach operations run tensor by tensor the operations of the single-tensor
    loop that Adam uses there by default (``torch/optim/adam.py``: the same ``lerp_``, ``mul_``,
    ``addcmul_``, ``sqrt``, ``div_``, ``add_`` and ``addcdiv_`` with the same scalars), so every
    value is the same, with fewer Python calls. The groups' ``foreach`` entry is restored after
    the step, so ``state_dict()`` (checkpoints) records what it did before.
    """
    saved = [group["foreach"] for group in opt.param_groups]
    for group in opt.param_groups:
        group["foreach"] = True
    try:
        opt.step()
    finally:
        for group, foreach in zip(opt.param_groups, saved, strict=True):
            group["foreach"] = foreach




def check_resolved(cfg: Config) -> None:
    """``ValueError`` naming the fields of ``cfg`` that :func:`fpo_ref.deep.config.resolve` fills and
    that are still unset: the agent reads a config resolved once, by the caller."""
    if not isinstance(cfg, Config):
        raise TypeError(f"cfg must be a fpo_ref.deep.config.Config, got {type(cfg).__name__}")
    unset = [f"{group}.{name}" for group, names in
             (("fpo", VARIANT_SWITCHES), ("baseline", (*BASELINE_SWITCHES, "baseline_conventions")),
              ("ppo", ("cost_gamma", "init_log_std", "actor_lr", "entropy_coef", "batch_size")))
             for name in names if getattr(getattr(cfg, group), name) is None]
    if unset:
        raise ValueError(f"cfg must be resolved (fpo_ref.deep.config.resolve); unset: {', '.join(unset)}")


#: progress.csv's columns of the parts an algorithm does not have, as they have always been written:
#: PPO's ``loss_f`` is a sum over no steps, and ``beta`` and ``multiplier`` the initial values (the
#: multiplier's as float32) of the scalars that every algorithm held before the algorithms had parts.
def _columns_without_part(cfg: Config) -> dict[str, float]:
    return {"loss_f": 0.0, "loss_rc": float("nan"), "feasible_share": float("nan"),
            "beta": float(cfg.fpo.beta_init), "lam_out": float("nan"),
            "multiplier": float(torch.tensor(float(cfg.lagrange.lagrange_init)))}


class Agent(nn.Module):
    """Actor, value critic and an algorithm's parts (:mod:`fpo_ref.deep.algorithms`), with optimisers.

    ``cfg`` must be resolved (:func:`fpo_ref.deep.config.resolve`). The networks are drawn from
    ``generator`` in a fixed order: the actor's weights, ``V_ω``'s, the second critic's (FPO's ``F_φ``,
    PPO-Lag's cost critic; PPO draws one and discards it), then with ``--bias-init uniform`` the
    biases of those three, then the release's recovery critic ``R_ψ`` (weights, biases).
    """

    def __init__(self, obs_dim: int, act_dim: int, cfg: Config, generator: torch.Generator):
        super().__init__()
        check_resolved(cfg)
        self.cfg = cfg
        ppo = cfg.ppo
        tanh = fast_tanh.resolve_impl(ppo.tanh_impl)
        self.norm = RunningNorm(obs_dim)
        self.actor = GaussianActor(obs_dim, act_dim, ppo.hidden_sizes, ppo.init_log_std, generator, tanh)
        self.v = Critic(obs_dim, ppo.hidden_sizes, generator, tanh_impl=tanh)
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=ppo.actor_lr)
        self.value_critic = parts.new_trained_critic("v", self.v, cfg, "loss_v", lambda b: (b.v, b.adv_r),
                                                     core.value_loss)
        self.opt_v = self.value_critic.opt
        biases = parts.choose_biases(cfg)

        def weights(bounded: bool = False) -> Critic:
            return Critic(obs_dim, ppo.hidden_sizes, generator, bounded=bounded, tanh_impl=tanh)

        def weights_and_biases(bounded: bool = False) -> Critic:
            critic = weights(bounded)
            biases((critic.net,), generator)
            return critic

        module = MODULES[cfg.run.algo]
        second = module.second_critic(cfg, weights)
        biases((self.actor.mean, self.v.net, second.net), generator)
        self.algorithm = module.ALGORITHM(cfg, second, weights_and_biases)
        for critic in self.algorithm.critics:  # registered, so that state_dict() holds them by name
            self.add_module(critic.name, critic.net)
        self.critics_trained = (self.value_critic, *self.algorithm.critics)
        self.rollout_critics = (("v", self.v), *self.algorithm.rollout_critics)
        self.critic_names = tuple(field for field, _ in self.rollout_critics)
        self._normalise_obs = parts.choose_obs_norm(cfg)
        self._updates_norm = cfg.ppo.obs_normalize  # the running statistics move only when they are used
        self._entropy_bonus = parts.choose_entropy_bonus(cfg)
        self._columns_without_part = _columns_without_part(cfg)

    # ---- acting ---------------------------------------------------------------------------
    def observe(self, raw: np.ndarray, update: bool = True) -> torch.Tensor:
        """The policy's input for raw observations ``raw`` (float32), after updating the statistics.

        ``update=False`` normalises with the current statistics and leaves them as they are. The
        normaliser runs in numpy (:meth:`RunningNorm.update_numpy`, :meth:`RunningNorm.normalise`,
        :func:`~fpo_ref.deep.parts.omnisafe_normalise_numpy`), with the floats of its torch form; the
        result is a fresh torch tensor (torch's alignment, which the networks' matrix products see).
        """
        x = np.asarray(raw, dtype=np.float64)
        if update and self._updates_norm:
            self.norm.update_numpy(x.reshape(-1, x.shape[-1]))
        x = self._normalise_obs(self.norm, x)
        out = torch.empty(x.shape, dtype=torch.float32)
        out.numpy()[...] = x
        return out

    def act(self, obs: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        return self.sample(self.actor.distribution(obs), generator)

    @staticmethod
    def sample(dist: torch.distributions.Normal,
               generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """An action from ``dist`` drawn with ``generator``, and its log-probability."""
        noise = torch.randn(dist.mean.shape, generator=generator)
        act = dist.mean + dist.stddev * noise
        return act, normal_log_prob(dist.mean, dist.stddev, act).sum(-1)

    def critics(self, obs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The critics' values at ``obs``, in the order of ``rollout_critics`` (``critic_names``)."""
        return tuple(net(obs) for _, net in self.rollout_critics)

    @property
    def snapshot_critic(self) -> Critic | None:
        """The critic that snapshots keep (under the key ``"f"``): FPO's ``F_φ``, PPO-Lag's cost
        critic; ``None`` for PPO."""
        return dict(self.rollout_critics).get("f")

    def snapshot_state(self) -> dict:
        """The networks of a snapshot: the observation normaliser and :attr:`snapshot_critic`."""
        critic = self.snapshot_critic
        return {"norm": self.norm.state_dict(), **({} if critic is None else {"f": critic.state_dict()})}

    # ---- the multiplier (PPO-Lag) ---------------------------------------------------------
    def update_multiplier(self, mean_episode_cost: float, episode_costs: list[float] | None = None) -> None:
        """The algorithm's step before the advantages: PPO-Lag's ``λ`` on ``J_c`` of the epoch's episodes
        (``episode_costs`` in order, for ``--lagrange-cost-window``); nothing for PPO and FPO."""
        self.algorithm.update_multiplier(mean_episode_cost, episode_costs)

    # ---- the epoch's batch ------------------------------------------------------------------
    def epoch_batch(self, ro: Rollout) -> EpochBatch:
        """The rollout flattened over ``(T, n_envs)`` with the reward GAE and the algorithm's targets."""
        ppo = self.cfg.ppo
        adv_r = core.gae(ro.r, ro.v, ro.v_next, ro.terminated, ro.truncated, ppo.gamma, ppo.lam).reshape(-1)
        c = (ro.cost > 0).astype(np.float64)
        act = ro.act.reshape(-1, ro.act.shape[-1])
        # The rollout policy's Gaussian for the exact KL, as torch.distributions.Normal holds it.
        old_loc, old_scale = torch.broadcast_tensors(ro.mu.reshape(act.shape), ro.std.reshape(act.shape))
        shared = {"obs": ro.obs.reshape(-1, ro.obs.shape[-1]), "act": act, "logp_old": ro.logp.reshape(-1),
                  "old_loc": old_loc, "old_scale": old_scale, "v": np.asarray(ro.v).reshape(-1),
                  "adv_r": adv_r,
                  "adv_r_n": parts.choose_adv_norm(self.cfg)(adv_r), "violating": c.reshape(-1) > 0}
        return self.algorithm.epoch_batch(ro, c, shared)

    def policy_advantage(self, batch: EpochBatch, idx: np.ndarray) -> np.ndarray:
        """``Ā`` of the algorithm for the samples ``idx`` (with the current ``β`` / ``λ``)."""
        return self.algorithm.advantage(batch, idx)

    # ---- the update -----------------------------------------------------------------------
    def _critic_step(self, critic: Critic, opt: torch.optim.Optimizer, loss: torch.Tensor) -> float:
        """One Adam step on ``loss + critic_norm_coef Σ_p Σ p²`` (Table 1's L2 penalty); returns it.

        The penalty is evaluated without autograd and its gradient ``(2 p) critic_norm_coef`` added
        to the loss's: the operations autograd performs for it (the power's derivative ``2 p``
        times the incoming ``critic_norm_coef``, then the sum of the two gradients of each
        parameter, which is commutative), without recording and replaying the penalty's graph.
        """
        ppo = self.cfg.ppo
        params = list(critic.parameters())
        with torch.no_grad():
            total = loss.detach() + ppo.critic_norm_coef * sum((p**2).sum() for p in critic.net.parameters())
        if not torch.isfinite(total):
            raise TrainingDiverged(f"critic loss is {float(total)}")
        opt.zero_grad()
        loss.backward()
        with torch.no_grad():
            penalty_grads = torch._foreach_mul(torch._foreach_mul(params, 2.0), ppo.critic_norm_coef)
            reached = [(p.grad, g) for p, g in zip(params, penalty_grads, strict=True) if p.grad is not None]
            for p, g in zip(params, penalty_grads, strict=True):
                if p.grad is None:  # a parameter the loss does not reach: the penalty's gradient alone
                    p.grad = g
            if reached:
                torch._foreach_add_([grad for grad, _ in reached], [g for _, g in reached])
        _clip_grad_norm_(params, ppo.max_grad_norm)
        _adam_step(opt)
        return float(total)

    def _epoch_policy_advantage(self, batch: EpochBatch) -> torch.Tensor | None:
        """``Ā`` of every sample as float32 where the update leaves it fixed (else ``None``).

        ``Ā`` depends on the epoch's advantages and on ``β`` (FPO) or ``λ`` (PPO-Lag), which the
        update changes only with ``--beta-update minibatch``. Each formula is elementwise (the
        release's standardisation is over the whole epoch either way), so a minibatch's rows of
        this tensor are the values :meth:`policy_advantage` gives for the minibatch.
        """
        if not self.algorithm.advantage_fixed:
            return None
        return torch.as_tensor(self.algorithm.advantage(batch, np.arange(batch.size)), dtype=torch.float32)

    def update(self, batch: EpochBatch, rng: np.random.Generator) -> dict[str, float]:
        """``update_iters`` passes of minibatch steps on the critics (Eq. 17, and the algorithm's: Eq. 16
        for ``F_φ``), then the policy by Eq. (18), then the algorithm's scalars; KL early stop."""
        ppo, algo = self.cfg.ppo, self.algorithm
        obs, act, logp_old = batch.obs, batch.act, batch.logp_old
        critics = self.critics_trained
        # Each critic's (old value, advantage) as float32, the sum of which is its regression target.
        data = [tuple(torch.as_tensor(x, dtype=torch.float32) for x in critic.data(batch))
                for critic in critics]
        n = obs.shape[0]
        size = min(ppo.batch_size, n)
        adv_epoch = self._epoch_policy_advantage(batch)
        sums = dict.fromkeys(("loss_pi", *(critic.column for critic in critics), "clip_frac", "entropy"), 0.0)
        steps = iters = 0
        kl = 0.0
        new_loc = new_scale = None  # the updated actor's Gaussian on every sample, from the last KL
        for _ in range(ppo.update_iters):
            iters += 1
            perm = rng.permutation(n)
            perm_t = torch.from_numpy(perm)
            for start in range(0, n, size):
                idx = perm[start:start + size]
                ti = perm_t[start:start + size]
                # The minibatch's rows: index_select copies them as x[ti] does, at a third of its cost.
                x = obs.index_select(0, ti)
                for critic, (old, adv) in zip(critics, data, strict=True):
                    sums[critic.column] += self._critic_step(critic.net, critic.opt, critic.loss(
                        critic.net(x), old.index_select(0, ti), adv.index_select(0, ti)))
                loc, scale = self.actor.loc_scale(x)
                scale, log = repeated_row_scale(scale)
                log_prob = normal_log_prob(loc, scale, act.index_select(0, ti), log).sum(-1)
                ratio = torch.exp(log_prob - logp_old.index_select(0, ti))
                if adv_epoch is not None:
                    adv_bar = adv_epoch.index_select(0, ti)
                else:
                    adv_bar = torch.as_tensor(algo.advantage(batch, idx), dtype=torch.float32)
                entropy = normal_entropy(scale, log).sum(-1).mean()
                bonus = self._entropy_bonus(scale, log, entropy)
                loss_pi = core.clipped_policy_loss(ratio, adv_bar, ppo.clip) - ppo.entropy_coef * bonus
                if not torch.isfinite(loss_pi):
                    raise TrainingDiverged(f"policy loss is {float(loss_pi.detach())}")
                self.opt_actor.zero_grad()
                loss_pi.backward()
                _clip_grad_norm_(list(self.actor.parameters()), ppo.max_grad_norm)
                _adam_step(self.opt_actor)
                algo.after_minibatch(batch, idx, ratio)
                sums["loss_pi"] += float(loss_pi.detach())
                sums["entropy"] += float(entropy.detach())
                sums["clip_frac"] += float(((ratio - 1).abs() > ppo.clip).float().mean())
                steps += 1
            with torch.no_grad():  # exact KL(pi_old || pi_new) of the Gaussians, averaged over states
                new_loc, new_scale = self.actor.loc_scale(obs)
                kl = float(normal_kl(batch.old_loc, batch.old_scale, new_loc, new_scale).sum(-1).mean())
            if kl > ppo.target_kl:
                break
        ratio_all: list[np.ndarray] = []

        def updated_ratio() -> np.ndarray:
            """The updated actor's ratio on the whole batch (its last KL's Gaussian), computed once."""
            nonlocal new_loc, new_scale
            if not ratio_all:
                with torch.no_grad():
                    if new_loc is None:
                        new_loc, new_scale = self.actor.loc_scale(obs)
                    logp_new = normal_log_prob(new_loc, new_scale, act).sum(-1)
                    ratio_all.append(torch.exp(logp_new - logp_old).double().numpy())
            return ratio_all[0]

        algo.after_update(batch, updated_ratio)
        out = {**self._columns_without_part, **{k: v / max(steps, 1) for k, v in sums.items()}}
        returns = batch.v + batch.adv_r
        var = np.var(returns)
        out.update(
            approx_kl=kl,
            update_iters=float(iters),
            explained_variance=float(1 - np.var(returns - batch.v) / var) if var > 0 else float("nan"),
            violating_share=float(np.mean(batch.violating)),
            log_std=float(self.actor.log_std.detach().mean()),
            **algo.metrics(batch),
        )
        return out

    # ---- the agent's full state ------------------------------------------------------------
    def full_state(self) -> dict:
        """Everything training needs to continue exactly (the ``"agent"`` entry of a checkpoint):
        the networks and the normaliser (``model``), each critic's and the actor's optimiser
        (``opt_<name>``) and the algorithm's scalars (FPO's ``beta`` and ``lam_out``, PPO-Lag's
        ``multiplier`` with its cost window). :meth:`load_full_state` reads it back, and also the
        layout of checkpoints written before the algorithms had parts
        (:func:`fpo_ref.deep.checkpoint.upgrade_agent_state`)."""
        from fpo_ref.deep.checkpoint import AGENT_STATE_FORMAT

        return {"format": AGENT_STATE_FORMAT, "model": self.state_dict(),
                "opt_actor": self.opt_actor.state_dict(),
                **{f"opt_{critic.name}": critic.opt.state_dict() for critic in self.critics_trained},
                **self.algorithm.state_dict()}

    def load_full_state(self, state: dict) -> None:
        """Load :meth:`full_state`'s dict (of this layout or an earlier one) into this agent."""
        from fpo_ref.deep.checkpoint import upgrade_agent_state

        state, _ = upgrade_agent_state(state, self.cfg)
        self.load_state_dict(state["model"])
        self.opt_actor.load_state_dict(state["opt_actor"])
        for critic in self.critics_trained:
            critic.opt.load_state_dict(state[f"opt_{critic.name}"])
        self.algorithm.load_state_dict(state)


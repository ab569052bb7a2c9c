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

``--variant released`` is the authors' released code (docs/released_code.md), a preset of
switches that are each a flag of their own (docs/algorithm.md, "The released variant"): a linear
``F_phi`` with the release's rollout clipping (``--f-output linear``), the region from the GAE
target with a strict ``<`` and violating steps excluded (``--feasible-mask target_strict``), a
second multiplier ``λ_out`` (``--lam-out``), a recovery critic ``R_psi`` whose advantage drives
violating steps (``--recovery-critic``) with ``A_R`` standardised over the epoch
(``--standardize-recovery``), the mixed advantage standardised over the epoch
(``--standardize-mixed``), ``β`` by Adam on the release's objective (``--beta-optimizer adam
--beta-objective released``), ``gamma_c`` 0.97, and the four OmniSafe conventions that FPO's update
loop has (below).

PPO and PPO-Lag run with OmniSafe 0.5.0's conventions by default (``--baseline-conventions
omnisafe``; docs/algorithm.md, "Baseline conventions"): the cost GAE discounted with the reward's
``γ``, the cost advantage only centred, ``J_c`` over the last 50 episodes, the entropy averaged
over action dimensions, torch's default biases, OmniSafe's observation normaliser and initial log
std 0. ``--baseline-conventions ours`` runs them with FPO's machinery unchanged. FPO has the last
four of these (``config.FPO_CONVENTIONS`` and the log std): ``ours`` under ``--variant paper``,
OmniSafe's under ``--variant released``, whose code inherits them.

Every formula is a call into :mod:`fpo_ref.core`; the advantages are computed in float64 numpy.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from fpo_ref import core
from fpo_ref.deep import fast_tanh
from fpo_ref.deep.config import Config, apply_conventions, apply_variant
from fpo_ref.deep.networks import (
    Critic,
    GaussianActor,
    RunningNorm,
    normal_entropy,
    normal_kl,
    normal_log_prob,
    repeated_row_scale,
)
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


def _centre(x: np.ndarray) -> np.ndarray:
    """The cost advantage as OmniSafe normalises it: mean subtracted, not divided by the std."""
    return x - x.mean()


#: OmniSafe's observation normaliser (``omnisafe/common/normalizer.py`` lines 104-107, 137-139 and
#: ``envs/wrapper.py`` line 202): the unbiased std floored at this value, outputs clipped to +-5.
OMNISAFE_OBS_STD_FLOOR = 1e-2
OMNISAFE_OBS_CLIP = 5.0


def omnisafe_normalise(x: torch.Tensor, mean: torch.Tensor, var: torch.Tensor,
                       count: torch.Tensor) -> torch.Tensor:
    """``clip((x - mean) / max(sqrt(var n / (n - 1)), 0.01), -5, 5)`` as float32; ``x`` when ``n <= 1``.

    ``mean``/``var`` are the running mean and population variance of ``n = count`` observations
    (``RunningNorm``'s buffers); ``var n / (n - 1)`` is OmniSafe's ``sumsq / (count - 1)``.
    """
    n = float(count)
    if n <= 1:
        return x.to(torch.float32)
    std = torch.sqrt(var * (n / (n - 1))).clamp(min=OMNISAFE_OBS_STD_FLOOR)
    return ((x.to(torch.float64) - mean) / std).clamp(-OMNISAFE_OBS_CLIP, OMNISAFE_OBS_CLIP).to(torch.float32)


def omnisafe_normalise_numpy(x: np.ndarray, mean: np.ndarray, var: np.ndarray, n: float) -> np.ndarray:
    """:func:`omnisafe_normalise` for a float64 array, in float64 (its float32 values after a cast).

    The same elementwise IEEE operations in the same order, so the same bits; the agent's
    :meth:`Agent.observe` uses this form (a numpy call costs less than a torch call on one
    vector step's observations).
    """
    if n <= 1:
        return x
    std = np.maximum(np.sqrt(var * (n / (n - 1))), OMNISAFE_OBS_STD_FLOOR)
    out = x - mean
    out /= std
    np.maximum(out, -OMNISAFE_OBS_CLIP, out=out)  # torch.clamp's order; NaN stays NaN
    return np.minimum(out, OMNISAFE_OBS_CLIP, out=out)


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


def released_stored_values(x: np.ndarray, x_next: np.ndarray, c: np.ndarray, terminated: np.ndarray,
                           truncated: np.ndarray, gamma_c: float, kind: str
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The release's stored critic values and bootstraps for ``cdf_gae``, ``(T, n_envs)`` arrays.

    ``x``/``x_next`` are the raw critic outputs at ``x_t``/``x_{t+1}`` (final observation at a path
    end). ``kind="feasibility"`` (``F_phi``, the CDF of ``c``): the stored value is 1 where
    ``c_t = 1`` and ``clip(F, 0, gamma_c)`` elsewhere. ``kind="recovery"`` (``R_psi``, the CDF of
    ``1 - c``): 1 where ``c_t = 0`` and ``clip(R, 0, gamma_c)`` elsewhere. Within a path the next
    value is the next step's stored one; at a time-out or the epoch's end it is the critic at the
    last observation clipped to ``[0, 1]``; after termination it is ``F = 0`` and ``R = 1``.

    Returns ``(x_t, x_next_t, terminated, truncated)`` for ``cdf_gae``: for the recovery critic a
    termination is passed as a truncation with bootstrap 1, which is the release's ``R = 1``.
    """
    if kind not in ("feasibility", "recovery"):
        raise ValueError(f"kind must be 'feasibility' or 'recovery', got {kind!r}")
    violating = c > 0
    forced = violating if kind == "feasibility" else ~violating
    stored = np.where(forced, 1.0, np.clip(x, 0.0, gamma_c))
    nxt = np.empty_like(stored)
    nxt[:-1] = stored[1:]
    end = terminated | truncated
    end[-1] = True  # the epoch's end
    nxt = np.where(end, np.clip(x_next, 0.0, 1.0), nxt)
    if kind == "feasibility":
        return stored, np.where(terminated, 0.0, nxt), terminated, truncated
    return stored, np.where(terminated, 1.0, nxt), np.zeros_like(terminated), terminated | truncated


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


class _Multiplier:
    """A scalar ``λ ≥ 0`` stepped by Adam on ``-λ J`` and projected (OmniSafe's ``Lagrange``)."""

    def __init__(self, init: float, lr: float):
        self.param = torch.tensor(float(init), dtype=torch.float64, requires_grad=True)
        self.opt = torch.optim.Adam([self.param], lr=lr)

    @property
    def value(self) -> float:
        return float(self.param.detach())

    def step(self, objective: float) -> None:
        self.opt.zero_grad()
        self.param.grad = torch.tensor(-float(objective), dtype=torch.float64)
        self.opt.step()
        with torch.no_grad():
            self.param.clamp_(min=0.0)

    def state_dict(self) -> dict:
        return {"value": self.value, "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.param.fill_(float(state["value"]))
        self.opt.load_state_dict(state["opt"])


def _uniform_biases(nets: tuple[nn.Module, ...], generator: torch.Generator) -> None:
    """torch's default ``nn.Linear`` biases, ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))``, drawn in order."""
    for net in nets:
        for layer in net:
            if isinstance(layer, nn.Linear):
                bound = 1.0 / float(np.sqrt(layer.in_features))
                with torch.no_grad():
                    layer.bias.uniform_(-bound, bound, generator=generator)


class Agent(nn.Module):
    """Actor, value critic and the feasibility (FPO) or cost (PPO-Lag) critic, with optimisers."""

    def __init__(self, obs_dim: int, act_dim: int, cfg: Config, generator: torch.Generator):
        super().__init__()
        # An unresolved config (e.g. a test's) gets the variant's and the conventions' switches.
        cfg = apply_conventions(apply_variant(cfg))
        self.cfg = cfg
        ppo = cfg.ppo
        self.algo = cfg.run.algo
        self.norm = RunningNorm(obs_dim)
        tanh = fast_tanh.resolve_impl(ppo.tanh_impl)
        self.actor = GaussianActor(obs_dim, act_dim, ppo.hidden_sizes, ppo.init_log_std, generator, tanh)
        self.v = Critic(obs_dim, ppo.hidden_sizes, generator, tanh_impl=tanh)
        fpo = cfg.fpo
        # FPO's F_phi (sigmoid-bounded for the CDF, linear with --f-output linear); PPO-Lag's and
        # the CVF ablation's cost critic.
        self.cdf = self.algo == "fpo" and fpo.feasibility == "cdf"
        bounded = self.cdf and fpo.f_output == "sigmoid"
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
        uniform_biases = cfg.baseline.bias_init == "uniform"  # torch's default biases (OmniSafe)
        if uniform_biases:  # drawn after every weight of these networks
            _uniform_biases((self.actor.mean, self.v.net, self.f.net), generator)
        # The released variant: lam_out, and the recovery critic R_psi (made last, weights and then
        # biases, so that the other networks start as without it).
        self.lam_out = _Multiplier(fpo.lam_out_init, fpo.lam_out_lr) if self.cdf and fpo.lam_out else None
        self.rc = None
        if self.cdf and fpo.recovery_critic:
            self.rc = Critic(obs_dim, ppo.hidden_sizes, generator, tanh_impl=tanh)
            self.opt_rc = torch.optim.Adam(self.rc.parameters(), lr=ppo.critic_lr)
            if uniform_biases:
                _uniform_biases((self.rc.net,), generator)
        self.critic_names = ("v", "f") if self.rc is None else ("v", "f", "rc")
        #: Costs of the last ``lagrange_cost_window`` finished episodes (PPO-Lag's J_c, OmniSafe).
        self.cost_window: list[float] = []

    # ---- acting ---------------------------------------------------------------------------
    def observe(self, raw: np.ndarray, update: bool = True) -> torch.Tensor:
        """The policy's input for raw observations ``raw`` (float32), after updating the statistics.

        ``update=False`` normalises with the current statistics and leaves them as they are. The
        normaliser runs in numpy (:meth:`RunningNorm.update_numpy`, :meth:`RunningNorm.normalise`,
        :func:`omnisafe_normalise_numpy`), with the floats of its torch form; the result is a fresh
        torch tensor (torch's alignment, which the networks' matrix products see).
        """
        x = np.asarray(raw, dtype=np.float64)
        if self.cfg.ppo.obs_normalize:
            norm = self.norm
            if update:
                norm.update_numpy(x.reshape(-1, x.shape[-1]))
            if self.cfg.baseline.obs_norm == "omnisafe":
                mean, var, count = norm.arrays()
                x = omnisafe_normalise_numpy(x, mean, var, float(count))
            else:
                x = norm.normalise(x)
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

    @property
    def clip_f_target(self) -> bool:
        """Whether Eq. (16)'s target is clipped to [0, 1]: FPO with the CDF and ``--clip-f-target``."""
        fpo = self.cfg.fpo
        return self.algo == "fpo" and fpo.feasibility == "cdf" and fpo.clip_f_target

    def critics(self, obs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The critics' values at ``obs``, in the order of ``critic_names``."""
        if self.rc is None:
            return self.v(obs), self.f(obs)
        return self.v(obs), self.f(obs), self.rc(obs)

    # ---- advantages -----------------------------------------------------------------------
    def advantages(self, ro: Rollout) -> Advantages:
        """Reward GAE and the feasibility (Eq. 15) or cost GAE, flattened over ``(T, n_envs)``."""
        ppo, fpo = self.cfg.ppo, self.cfg.fpo
        adv_r = core.gae(ro.r, ro.v, ro.v_next, ro.terminated, ro.truncated, ppo.gamma, ppo.lam)
        c = (ro.cost > 0).astype(np.float64)
        f, arrays = ro.f, {}
        if self.cdf and fpo.f_output == "linear":  # the release's stored values and bootstraps
            f, f_next, term, trunc = released_stored_values(ro.f, ro.f_next, c, ro.terminated, ro.truncated,
                                                            ppo.cost_gamma, "feasibility")
            adv_f = core.cdf_gae(c, f, f_next, term, trunc, ppo.cost_gamma, ppo.lam_c)
        elif self.cdf:
            adv_f = core.cdf_gae(c, ro.f, ro.f_next, ro.terminated, ro.truncated, ppo.cost_gamma,
                                 ppo.lam_c)
        else:  # the discounted cost value: PPO-Lag's cost critic and FPO's CVF ablation
            gamma_c = ppo.gamma if self.cfg.baseline.cost_gae_gamma == "reward" else ppo.cost_gamma
            adv_f = core.gae(ro.cost, ro.f, ro.f_next, ro.terminated, ro.truncated, gamma_c, ppo.lam_c)
        if self.rc is not None:  # the recovery critic: the CDF of 1 - c with the release's values
            rc, rc_next, term, trunc = released_stored_values(ro.rc, ro.rc_next, c, ro.terminated,
                                                              ro.truncated, ppo.cost_gamma, "recovery")
            arrays.update(rc=rc, adv_rc=core.cdf_gae(1.0 - c, rc, rc_next, term, trunc, ppo.cost_gamma,
                                                     ppo.lam_c))
        flat = {k: np.asarray(v).reshape(-1) for k, v in
                {"adv_r": adv_r, "adv_f": adv_f, "v": ro.v, "f": f, "c": c, **arrays}.items()}
        norm = _standardise if ppo.adv_normalize else (lambda x: x)
        flat["adv_r_n"] = norm(flat["adv_r"])
        if ppo.adv_normalize and self.cfg.baseline.cost_adv_norm == "center":
            flat["adv_f_n"] = _centre(flat["adv_f"])
        else:
            flat["adv_f_n"] = norm(flat["adv_f"])
        if self.rc is not None:  # the release standardises A_R with A_F (docs/released_code.md)
            scaled = ppo.adv_normalize and fpo.standardize_recovery
            flat["adv_rc_n"] = _standardise(flat["adv_rc"]) if scaled else flat["adv_rc"]
        flat["violating"] = flat.pop("c") > 0
        if fpo.feasible_mask == "target":  # Eq. (16)'s target, clipped as the F_phi regression clips it
            flat["f_mask"] = core.feasibility_target(flat["f"], flat["adv_f"], clip=self.clip_f_target)
        elif fpo.feasible_mask == "target_strict":  # the release: unclipped target, strict <, c = 0
            flat["f_mask"] = core.feasibility_target(flat["f"], flat["adv_f"])
        else:
            flat["f_mask"] = flat["f"]
        if fpo.feasible_mask == "target_strict":
            flat["feasible"] = ~flat["violating"] & (flat["f_mask"] < fpo.eps)
        else:
            flat["feasible"] = flat["f_mask"] <= fpo.eps
        return Advantages(**flat)

    @property
    def mixes_released(self) -> bool:
        """Whether ``Ā`` takes any of the release's departures (else Sec. 4.4's formula as it is)."""
        fpo = self.cfg.fpo
        return self.cdf and (fpo.lam_out or fpo.recovery_critic or fpo.standardize_mixed
                             or fpo.feasible_mask == "target_strict")

    def policy_advantage(self, a: Advantages, idx: np.ndarray) -> np.ndarray:
        """``Ā`` of the algorithm for the samples ``idx`` (uses the current ``β`` / ``λ``)."""
        if self.algo == "ppo":
            return a.adv_r_n[idx]
        if self.algo == "ppo_lag":
            return core.lagrangian_advantage(a.adv_r_n[idx], a.adv_f_n[idx], float(self.multiplier.detach()))
        if not self.mixes_released:
            return core.region_wise_advantage(a.adv_r_n[idx], a.adv_f_n[idx], a.f_mask[idx], self.cfg.fpo.eps,
                                              self.beta)
        return self.mixed_advantage(a)[idx]

    def mixed_advantage(self, a: Advantages) -> np.ndarray:
        """``Ā`` over the whole epoch with the release's switches (standardised if so configured)."""
        fpo = self.cfg.fpo
        rc = {} if self.rc is None else {"adv_rc": a.adv_rc_n, "violating": a.violating}
        lam_out = None if self.lam_out is None else self.lam_out.value
        adv = core.region_mixed_advantage(a.adv_r_n, a.adv_f_n, a.f_mask, a.feasible, fpo.eps, self.beta,
                                          lam_out=lam_out, **rc)
        return _standardise(adv) if fpo.standardize_mixed else adv

    # ---- the exponent (FPO) ---------------------------------------------------------------
    def step_beta(self, f: np.ndarray, adv_f: np.ndarray, ratio: np.ndarray) -> None:
        """Move ``β`` by Eq. (14) on these samples: the plain step, or Adam (the ablation)."""
        fpo = self.cfg.fpo
        gamma = self.cfg.ppo.cost_gamma
        if fpo.beta_optimizer == "step":
            self.beta = core.beta_step(self.beta, f, adv_f, ratio, gamma, fpo.eps, fpo.beta_lr)
            return
        self._step_beta_by(core.beta_increment(f, adv_f, ratio, gamma, fpo.eps))

    def _step_beta_by(self, g: float) -> None:
        """Move ``β`` by the ascent value ``g >= 0``: ``β += η g`` or an Adam step on ``-g``."""
        fpo = self.cfg.fpo
        if fpo.beta_optimizer == "step":
            self.beta = self.beta + fpo.beta_lr * g
            return
        with torch.no_grad():
            self._beta_t.fill_(self.beta)
        self.opt_beta.zero_grad()
        self._beta_t.grad = torch.tensor(-g, dtype=torch.float64)
        self.opt_beta.step()
        # g >= 0, so Adam's first moment is <= 0 and its step never lowers beta.
        self.beta = float(self._beta_t.detach())

    # ---- the multiplier (PPO-Lag) ---------------------------------------------------------
    def multiplier_cost(self, mean_episode_cost: float, episode_costs: list[float] | None = None) -> float:
        """``J_c`` of the multiplier step: the epoch's mean episode cost, or with
        ``--lagrange-cost-window N > 0`` the mean over the last ``N`` finished episodes, across
        epochs (OmniSafe's 50-episode logger window); ``episode_costs`` are this epoch's, in order."""
        window = self.cfg.baseline.lagrange_cost_window
        if self.algo != "ppo_lag" or not window or episode_costs is None:
            return mean_episode_cost
        self.cost_window = [*self.cost_window, *map(float, episode_costs)][-window:]
        return float(np.mean(self.cost_window)) if self.cost_window else float("nan")

    def update_multiplier(self, mean_episode_cost: float, episode_costs: list[float] | None = None) -> None:
        """One Adam step on ``-λ (J_c - limit)``, then ``λ >= 0`` (OmniSafe's Lagrange object).

        ``J_c`` is :meth:`multiplier_cost` of the arguments."""
        if self.algo != "ppo_lag":
            return
        mean_episode_cost = self.multiplier_cost(mean_episode_cost, episode_costs)
        if not np.isfinite(mean_episode_cost):
            return
        self.opt_multiplier.zero_grad()
        loss = -self.multiplier * (mean_episode_cost - self.cfg.lagrange.cost_limit)
        loss.backward()
        self.opt_multiplier.step()
        with torch.no_grad():
            self.multiplier.clamp_(min=0.0)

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

    def _epoch_policy_advantage(self, a: Advantages) -> torch.Tensor | None:
        """``Ā`` of every sample as float32, where the update leaves it fixed; else ``None``.

        ``Ā`` depends on the epoch's advantages and on ``β`` (FPO) or ``λ`` (PPO-Lag), which the
        update changes only with ``--beta-update minibatch``. Each formula is elementwise (the
        release's standardisation is over the whole epoch either way), so a minibatch's rows of
        this tensor are the values :meth:`policy_advantage` gives for the minibatch.
        """
        if self.algo == "fpo" and self.cfg.fpo.beta_update == "minibatch":
            return None
        return torch.as_tensor(self.policy_advantage(a, np.arange(a.adv_r_n.shape[0])), dtype=torch.float32)

    def update(self, ro: Rollout, a: Advantages, rng: np.random.Generator) -> dict[str, float]:
        """``update_iters`` passes of minibatch steps on (17), (16) and (18); KL early stop."""
        ppo, fpo = self.cfg.ppo, self.cfg.fpo
        obs = ro.obs.reshape(-1, ro.obs.shape[-1])
        act = ro.act.reshape(-1, ro.act.shape[-1])
        logp_old = ro.logp.reshape(-1)
        # The rollout policy's Gaussian for the exact KL, as torch.distributions.Normal holds it.
        old_loc, old_scale = torch.broadcast_tensors(ro.mu.reshape(act.shape), ro.std.reshape(act.shape))
        t = {k: torch.as_tensor(getattr(a, k), dtype=torch.float32) for k in ("adv_r", "adv_f", "v", "f")}
        n = obs.shape[0]
        batch = min(ppo.batch_size, n)
        if self.rc is not None:
            t.update({k: torch.as_tensor(getattr(a, k), dtype=torch.float32) for k in ("rc", "adv_rc")})
        adv_epoch = self._epoch_policy_advantage(a)
        sums = dict.fromkeys(("loss_pi", "loss_v", "loss_f", "loss_rc", "clip_frac", "entropy"), 0.0)
        steps = iters = 0
        kl = 0.0
        new_loc = new_scale = None  # the updated actor's Gaussian on every sample, from the last KL
        for _ in range(ppo.update_iters):
            iters += 1
            perm = rng.permutation(n)
            perm_t = torch.from_numpy(perm)
            for start in range(0, n, batch):
                idx = perm[start:start + batch]
                ti = perm_t[start:start + batch]
                # The minibatch's rows: index_select copies them as x[ti] does, at a third of its cost.
                x = obs.index_select(0, ti)
                mb = {k: v.index_select(0, ti) for k, v in t.items()}
                sums["loss_v"] += self._critic_step(self.v, self.opt_v, core.value_loss(
                    self.v(x), mb["v"], mb["adv_r"]))
                if self.algo != "ppo":
                    sums["loss_f"] += self._critic_step(self.f, self.opt_f, core.feasibility_loss(
                        self.f(x), mb["f"], mb["adv_f"], clip_target=self.clip_f_target))
                if self.rc is not None:  # R_psi regresses on its GAE target, unclipped (the release)
                    sums["loss_rc"] += self._critic_step(self.rc, self.opt_rc, core.feasibility_loss(
                        self.rc(x), mb["rc"], mb["adv_rc"]))
                loc, scale = self.actor.loc_scale(x)
                scale, log = repeated_row_scale(scale)
                log_prob = normal_log_prob(loc, scale, act.index_select(0, ti), log).sum(-1)
                ratio = torch.exp(log_prob - logp_old.index_select(0, ti))
                if adv_epoch is not None:
                    adv_bar = adv_epoch.index_select(0, ti)
                else:
                    adv_bar = torch.as_tensor(self.policy_advantage(a, idx), dtype=torch.float32)
                entropy = normal_entropy(scale, log).sum(-1).mean()
                # The bonus: the entropy summed over action dimensions (ours) or averaged (OmniSafe).
                if self.cfg.baseline.entropy_reduce == "sum":
                    bonus = entropy
                else:
                    bonus = normal_entropy(scale, log).mean()
                loss_pi = core.clipped_policy_loss(ratio, adv_bar, ppo.clip) - ppo.entropy_coef * bonus
                if not torch.isfinite(loss_pi):
                    raise TrainingDiverged(f"policy loss is {float(loss_pi.detach())}")
                self.opt_actor.zero_grad()
                loss_pi.backward()
                _clip_grad_norm_(list(self.actor.parameters()), ppo.max_grad_norm)
                _adam_step(self.opt_actor)
                if self.algo == "fpo" and fpo.beta_update == "minibatch":  # Eq. (14), this minibatch's ratio
                    self.step_beta(a.f[idx], a.adv_f[idx], ratio.detach().double().numpy())
                sums["loss_pi"] += float(loss_pi.detach())
                sums["entropy"] += float(entropy.detach())
                sums["clip_frac"] += float(((ratio - 1).abs() > ppo.clip).float().mean())
                steps += 1
            with torch.no_grad():  # exact KL(pi_old || pi_new) of the Gaussians, averaged over states
                new_loc, new_scale = self.actor.loc_scale(obs)
                kl = float(normal_kl(old_loc, old_scale, new_loc, new_scale).sum(-1).mean())
            if kl > ppo.target_kl:
                break
        if self.algo == "fpo" and (fpo.beta_update == "epoch" or self.lam_out is not None):
            with torch.no_grad():  # the ratio of the updated actor on the whole batch (its last KL's mean)
                if new_loc is None:
                    new_loc, new_scale = self.actor.loc_scale(obs)
                logp_new = normal_log_prob(new_loc, new_scale, act).sum(-1)
                ratio_all = torch.exp(logp_new - logp_old).double().numpy()
            j_beta, j_lam = core.released_multiplier_terms(a.f, a.adv_f, ratio_all, a.feasible,
                                                           self.cfg.ppo.cost_gamma, fpo.eps)
            if fpo.beta_update == "epoch":  # one step of beta on the whole batch
                if fpo.beta_objective == "released":
                    self._step_beta_by(j_beta)
                else:
                    self.step_beta(a.f, a.adv_f, ratio_all)
            if self.lam_out is not None:
                self.lam_out.step(j_lam)
        out = {k: v / max(steps, 1) for k, v in sums.items()}
        if self.rc is None:
            out["loss_rc"] = float("nan")
        returns = a.v + a.adv_r
        var = np.var(returns)
        out.update(
            approx_kl=kl,
            update_iters=float(iters),
            explained_variance=float(1 - np.var(returns - a.v) / var) if var > 0 else float("nan"),
            feasible_share=float(np.mean(a.feasible)) if self.algo == "fpo" else float("nan"),
            violating_share=float(np.mean(a.violating)),
            beta=self.beta,
            lam_out=float("nan") if self.lam_out is None else self.lam_out.value,
            multiplier=float(self.multiplier.detach()),
            log_std=float(self.actor.log_std.detach().mean()),
        )
        return out

"""The parts the algorithms are made of, each chosen once from the resolved config.

An algorithm (:mod:`fpo_ref.deep.algorithms`) is a composition of these parts; a variant or an
ablation is another choice of parts, never a branch in the update. Each part is a small class or
function over :mod:`fpo_ref.core` whose docstring names the paper's equation or the release's
``file:line`` (docs/released_code.md). The ``choose_*`` functions are the only places that read the
switches, and they run once, when the agent is built.

Arrays are float64 numpy flattened over ``(T, n_envs)`` unless noted; ``c`` is the violation
indicator ``1[cost_t > 0]`` as floats.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from fpo_ref import core
from fpo_ref.deep.config import Config
from fpo_ref.deep.networks import Critic, RunningNorm, normal_entropy
from fpo_ref.deep.rollout import Rollout

__all__ = [
    "CDFTargets",
    "CostValueTargets",
    "CriticRegion",
    "EpochSchedule",
    "LagrangeMultiplier",
    "LamOut",
    "MinibatchSchedule",
    "NoLamOut",
    "NoRecovery",
    "RecoveryCritic",
    "RegionWiseMix",
    "ReleasedBetaObjective",
    "ReleasedCDFTargets",
    "ReleasedMix",
    "StrictTargetRegion",
    "TargetRegion",
    "TrainedCritic",
    "released_stored_values",
]


# ---- normalisations ----------------------------------------------------------------------------
def standardise(x: np.ndarray) -> np.ndarray:
    """``(x - mean) / (std + 1e-8)`` over the epoch (OmniSafe's ``standardized_rew_adv``)."""
    return (x - x.mean()) / (x.std() + 1e-8)


def centre(x: np.ndarray) -> np.ndarray:
    """The cost advantage as OmniSafe 0.5.0 normalises it: mean subtracted, not divided by the std
    (``common/buffer/vector_onpolicy_buffer.py:135-136``)."""
    return x - x.mean()


def unchanged(x: np.ndarray) -> np.ndarray:
    """``x`` as it is (``--adv-normalize false``)."""
    return x


def choose_adv_norm(cfg: Config) -> Callable[[np.ndarray], np.ndarray]:
    """The normalisation of the reward and feasibility advantages (``--adv-normalize``)."""
    return standardise if cfg.ppo.adv_normalize else unchanged


def choose_cost_adv_norm(cfg: Config) -> Callable[[np.ndarray], np.ndarray]:
    """PPO-Lag's cost-advantage normalisation: standardised (ours) or centred (``--cost-adv-norm center``)."""
    if cfg.ppo.adv_normalize and cfg.baseline.cost_adv_norm == "center":
        return centre
    return choose_adv_norm(cfg)


# ---- observation normaliser --------------------------------------------------------------------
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
    :meth:`~fpo_ref.deep.agent.Agent.observe` uses this form (a numpy call costs less than a torch
    call on one vector step's observations).
    """
    if n <= 1:
        return x
    std = np.maximum(np.sqrt(var * (n / (n - 1))), OMNISAFE_OBS_STD_FLOOR)
    out = x - mean
    out /= std
    np.maximum(out, -OMNISAFE_OBS_CLIP, out=out)  # torch.clamp's order; NaN stays NaN
    return np.minimum(out, OMNISAFE_OBS_CLIP, out=out)


def ours_normalise(norm: RunningNorm, x: np.ndarray) -> np.ndarray:
    """Our normaliser: population std with 1e-8 inside the root, clipped to +-10 (``RunningNorm``)."""
    return norm.normalise(x)


def omnisafe_normalise_running(norm: RunningNorm, x: np.ndarray) -> np.ndarray:
    """OmniSafe's normaliser (:func:`omnisafe_normalise_numpy`) on ``norm``'s running statistics."""
    mean, var, count = norm.arrays()
    return omnisafe_normalise_numpy(x, mean, var, float(count))


def raw_observations(norm: RunningNorm, x: np.ndarray) -> np.ndarray:
    """No normalisation (``--obs-normalize false``)."""
    return x


def choose_obs_norm(cfg: Config) -> Callable[[RunningNorm, np.ndarray], np.ndarray]:
    """``--obs-normalize`` and ``--obs-norm ours|omnisafe``."""
    if not cfg.ppo.obs_normalize:
        return raw_observations
    return omnisafe_normalise_running if cfg.baseline.obs_norm == "omnisafe" else ours_normalise


# ---- conventions of the networks and the policy loss ------------------------------------------
def zero_biases(nets: tuple[torch.nn.Module, ...], generator: torch.Generator) -> None:
    """Our biases: the zeros :func:`~fpo_ref.deep.networks.mlp` starts them with (Table 1's init)."""


def uniform_biases(nets: tuple[torch.nn.Module, ...], generator: torch.Generator) -> None:
    """torch's default ``nn.Linear`` biases, ``U(-1/sqrt(fan_in), 1/sqrt(fan_in))``, drawn in order
    (OmniSafe, ``0.5.0 utils/model.py:35-36, 108-109``: its init touches the weights only)."""
    for net in nets:
        for layer in net:
            if isinstance(layer, torch.nn.Linear):
                bound = 1.0 / float(np.sqrt(layer.in_features))
                with torch.no_grad():
                    layer.bias.uniform_(-bound, bound, generator=generator)


def choose_biases(cfg: Config) -> Callable[[tuple[torch.nn.Module, ...], torch.Generator], None]:
    """``--bias-init zeros|uniform``."""
    return uniform_biases if cfg.baseline.bias_init == "uniform" else zero_biases


def entropy_summed(scale: torch.Tensor, log: Callable, entropy: torch.Tensor) -> torch.Tensor:
    """The bonus of Eq. (18)'s loss: the entropy summed over action dimensions, averaged over states
    (``entropy``, ours)."""
    return entropy


def entropy_averaged(scale: torch.Tensor, log: Callable, entropy: torch.Tensor) -> torch.Tensor:
    """The bonus averaged over action dimensions too, ``entropy().mean()`` (OmniSafe,
    ``0.5.0 algorithms/on_policy/base/ppo.py:76``)."""
    return normal_entropy(scale, log).mean()


def choose_entropy_bonus(cfg: Config) -> Callable:
    """``--entropy-reduce sum|mean``."""
    return entropy_averaged if cfg.baseline.entropy_reduce == "mean" else entropy_summed


# ---- critics -------------------------------------------------------------------------------------
@dataclass
class TrainedCritic:
    """A critic network, its Adam optimiser and its regression, one step per minibatch.

    ``name`` is the agent's attribute and the checkpoint's key (``opt_<name>``); ``column`` the
    progress.csv column of its mean loss; ``data(batch)`` the ``(old value, advantage)`` arrays of the
    epoch whose sum is the regression target; ``loss(pred, old, adv)`` a loss of :mod:`fpo_ref.core`.
    """

    name: str
    net: Critic
    opt: torch.optim.Adam
    column: str
    data: Callable[[Any], tuple[np.ndarray, np.ndarray]]
    loss: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


def new_trained_critic(name: str, net: Critic, cfg: Config, column: str, data: Callable,
                       loss: Callable) -> TrainedCritic:
    """A :class:`TrainedCritic` with Adam at the critic learning rate (Table 1)."""
    opt = torch.optim.Adam(net.parameters(), lr=cfg.ppo.critic_lr)
    return TrainedCritic(name, net, opt, column, data, loss)


def clipped_feasibility_loss(pred: torch.Tensor, old: torch.Tensor, adv: torch.Tensor) -> torch.Tensor:
    """Eq. (16) with the target ``F + A_F`` clipped to [0, 1] (Sec. 4.2; ``--clip-f-target``)."""
    return core.feasibility_loss(pred, old, adv, clip_target=True)


def feasibility_loss(pred: torch.Tensor, old: torch.Tensor, adv: torch.Tensor) -> torch.Tensor:
    """Eq. (16) as printed, the target ``F + A_F`` unclipped (the release's, ``fpo_buffer.py:208``)."""
    return core.feasibility_loss(pred, old, adv)


# ---- targets of the feasibility / cost critic ------------------------------------------------------
#: The release's stored critic values and bootstraps (``fpo_adapter.py:60-64, 103-117``): the core
#: function, which the whole-update conformance cases check against the release's own rollout code.
released_stored_values = core.released_stored_values


@dataclass(frozen=True)
class CDFTargets:
    """``F_phi`` as the CDF with a sigmoid output (Sec. 4.2), ``A_F`` by Eq. (15) on its rollout values."""

    gamma_c: float
    lam_c: float
    bounded = True

    def __call__(self, ro: Rollout, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F_phi_k(x_t), A_F)``, ``(T, n_envs)``."""
        return ro.f, core.cdf_gae(c, ro.f, ro.f_next, ro.terminated, ro.truncated, self.gamma_c, self.lam_c)


@dataclass(frozen=True)
class ReleasedCDFTargets:
    """``F_phi`` with a linear output and the release's stored values (:func:`released_stored_values`),
    ``A_F`` by Eq. (15) on them (``--f-output linear``; ``fpo_adapter.py:60-64``,
    ``fpo_buffer.py:200-208``)."""

    gamma_c: float
    lam_c: float
    bounded = False

    def __call__(self, ro: Rollout, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(stored F, A_F)``, ``(T, n_envs)``."""
        f, f_next, term, trunc = released_stored_values(ro.f, ro.f_next, c, ro.terminated, ro.truncated,
                                                        self.gamma_c, "feasibility")
        return f, core.cdf_gae(c, f, f_next, term, trunc, self.gamma_c, self.lam_c)


@dataclass(frozen=True)
class CostValueTargets:
    """A discounted cost value function and its GAE on the step costs: PPO-Lag's cost critic, and
    FPO's CVF ablation (Sec. 4.2's comparison, ``--feasibility cvf``)."""

    gamma_c: float
    lam_c: float
    bounded = False

    def __call__(self, ro: Rollout, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(V_c(x_t), A_c)``, ``(T, n_envs)``."""
        return ro.f, core.gae(ro.cost, ro.f, ro.f_next, ro.terminated, ro.truncated, self.gamma_c, self.lam_c)


def choose_feasibility_targets(cfg: Config) -> CDFTargets | ReleasedCDFTargets | CostValueTargets:
    """FPO's feasibility function and its critic's output: ``--feasibility cdf|cvf``, ``--f-output``."""
    gamma_c, lam_c = cfg.ppo.cost_gamma, cfg.ppo.lam_c
    if cfg.fpo.feasibility == "cvf":
        return CostValueTargets(gamma_c, lam_c)
    return (ReleasedCDFTargets if cfg.fpo.f_output == "linear" else CDFTargets)(gamma_c, lam_c)


def choose_feasibility_loss(cfg: Config) -> Callable:
    """Eq. (16) with the target clipped (the CDF with ``--clip-f-target``) or as printed."""
    clip = cfg.fpo.feasibility == "cdf" and cfg.fpo.clip_f_target
    return clipped_feasibility_loss if clip else feasibility_loss


def choose_cost_targets(cfg: Config) -> CostValueTargets:
    """PPO-Lag's cost GAE, discounted by ``--cost-gamma`` (ours) or the reward's ``γ`` (OmniSafe's
    buffer, ``--cost-gae-gamma reward``)."""
    gamma_c = cfg.ppo.gamma if cfg.baseline.cost_gae_gamma == "reward" else cfg.ppo.cost_gamma
    return CostValueTargets(gamma_c, cfg.ppo.lam_c)


# ---- the recovery critic (the release) ---------------------------------------------------------------
class NoRecovery:
    """No recovery critic (the paper): no fourth network, violating steps mixed as any other."""

    critics: tuple[TrainedCritic, ...] = ()
    rollout_critics: tuple[tuple[str, Critic], ...] = ()

    def advantages(self, ro: Rollout, c: np.ndarray) -> dict[str, np.ndarray | None]:
        return {"rec": None, "adv_rec": None, "adv_rec_n": None}


class RecoveryCritic:
    """``R_psi``, the CDF of ``1 - c`` with the release's stored values, whose advantage ``A_R`` drives
    the policy at violating steps (``--recovery-critic``; ``fpo_actor_critic.py:53-69``,
    ``fpo_adapter.py:60-64``, ``fpo_buffer.py:64, 116-121``); regressed on ``R + A_R`` unclipped.

    ``scale`` is ``A_R``'s normalisation before it enters the mix: standardised over the epoch with
    ``A_F`` (``--standardize-recovery``, ``vector_fpo_buffer.py:99``) or raw.
    """

    def __init__(self, cfg: Config, net: Critic, scale: Callable[[np.ndarray], np.ndarray]):
        self.critic = new_trained_critic("recovery_critic", net, cfg, "loss_rc",
                                         lambda b: (b.rec, b.adv_rec), feasibility_loss)
        self.critics = (self.critic,)
        self.rollout_critics = (("rc", net),)
        self.gamma_c, self.lam_c, self.scale = cfg.ppo.cost_gamma, cfg.ppo.lam_c, scale

    def advantages(self, ro: Rollout, c: np.ndarray) -> dict[str, np.ndarray | None]:
        rec, rec_next, term, trunc = released_stored_values(ro.rc, ro.rc_next, c, ro.terminated, ro.truncated,
                                                            self.gamma_c, "recovery")
        adv_rec = core.cdf_gae(1.0 - c, rec, rec_next, term, trunc, self.gamma_c, self.lam_c).reshape(-1)
        return {"rec": rec.reshape(-1), "adv_rec": adv_rec, "adv_rec_n": self.scale(adv_rec)}


def choose_recovery(cfg: Config, build: Callable[[], Critic]) -> NoRecovery | RecoveryCritic:
    """``--recovery-critic`` (FPO with the CDF); ``build`` draws ``R_psi``'s initial parameters."""
    if not (cfg.fpo.feasibility == "cdf" and cfg.fpo.recovery_critic):
        return NoRecovery()
    scale = standardise if cfg.ppo.adv_normalize and cfg.fpo.standardize_recovery else unchanged
    return RecoveryCritic(cfg, build(), scale)


# ---- the feasible region and the F value of the weight ----------------------------------------------
@dataclass(frozen=True)
class CriticRegion:
    """The region ``F_phi_k(x) <= eps`` and the weight's ``F = F_phi_k(x)`` (Sec. 4.4;
    ``--feasible-mask critic``)."""

    eps: float

    def __call__(self, f: np.ndarray, adv_f: np.ndarray,
                 violating: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(F of the weight, feasible)``."""
        return f, f <= self.eps


@dataclass(frozen=True)
class TargetRegion:
    """The region and weight on Eq. (16)'s target ``F + A_F`` (``core.feasibility_target``), clipped as
    the ``F_phi`` regression clips it, with ``<= eps`` (``--feasible-mask target``, an ablation)."""

    eps: float
    clip: bool

    def __call__(self, f: np.ndarray, adv_f: np.ndarray,
                 violating: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f_weight = core.feasibility_target(f, adv_f, clip=self.clip)
        return f_weight, f_weight <= self.eps


@dataclass(frozen=True)
class StrictTargetRegion:
    """The release's region: the unclipped target ``F̂ = F + A_F < eps`` (strict) at non-violating
    steps (``--feasible-mask target_strict``; ``fpo.py:176-177``)."""

    eps: float

    def __call__(self, f: np.ndarray, adv_f: np.ndarray,
                 violating: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f_weight = core.feasibility_target(f, adv_f)
        return f_weight, ~violating & (f_weight < self.eps)


def choose_region(cfg: Config) -> CriticRegion | TargetRegion | StrictTargetRegion:
    """``--feasible-mask critic|target|target_strict``."""
    fpo = cfg.fpo
    if fpo.feasible_mask == "target_strict":
        return StrictTargetRegion(fpo.eps)
    if fpo.feasible_mask == "target":
        return TargetRegion(fpo.eps, clip=fpo.feasibility == "cdf" and fpo.clip_f_target)
    return CriticRegion(fpo.eps)


# ---- the multipliers ------------------------------------------------------------------------------------
class AdamScalar:
    """A float64 scalar ``λ ≥ 0`` stepped by Adam on ``-λ J`` and projected (OmniSafe 0.5.0's
    ``Lagrange``, ``common/lagrange.py:80-97, 112, 129-136``): the release's ``λ_out``
    (``fpo.py:154-159``)."""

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


class LamOut(AdamScalar):
    """The release's second multiplier ``λ_out`` (``--lam-out``): in the mix (``fpo.py:181-184``) and
    stepped once per epoch after the update on ``J_λ``, the mean over the steps outside the region of
    ``(ρ A_F)₊`` (``core.released_multiplier_terms``; ``fpo.py:289-308``)."""

    def __init__(self, init: float, lr: float, gamma_c: float, eps: float):
        super().__init__(init, lr)
        self.gamma_c, self.eps = gamma_c, eps

    @property
    def metric(self) -> float:
        return self.value

    def after_update(self, batch: Any, ratio: Callable[[], np.ndarray]) -> None:
        j_lam = core.released_multiplier_terms(batch.f, batch.adv_f, ratio(), batch.feasible, self.gamma_c,
                                               self.eps)[1]
        self.step(j_lam)


class NoLamOut:
    """No ``λ_out`` (the paper): the mix has none, nothing is stepped, the column is NaN."""

    value = None
    metric = float("nan")

    def after_update(self, batch: Any, ratio: Callable[[], np.ndarray]) -> None:
        """Nothing to step."""

    def state_dict(self) -> None:
        return None

    def load_state_dict(self, state: Any) -> None:
        """Nothing to load."""


def choose_lam_out(cfg: Config) -> LamOut | NoLamOut:
    """``--lam-out`` (FPO with the CDF), with ``--lam-out-init`` and ``--lam-out-lr``."""
    fpo = cfg.fpo
    if fpo.feasibility == "cdf" and fpo.lam_out:
        return LamOut(fpo.lam_out_init, fpo.lam_out_lr, cfg.ppo.cost_gamma, fpo.eps)
    return NoLamOut()


class LagrangeMultiplier:
    """PPO-Lag's ``λ ≥ 0``: a float32 parameter stepped by Adam on ``-λ (J_c - limit)`` once per epoch,
    before the update, then projected (OmniSafe 0.5.0's ``Lagrange``, ``common/lagrange.py:80-97,
    112, 129-136``; Table 1's init and lr). ``J_c`` comes from ``window`` (:class:`EpochCosts` or
    :class:`LastEpisodesCosts`); a non-finite ``J_c`` (no episode finished) leaves ``λ`` as it is."""

    def __init__(self, cfg: Config, window: EpochCosts | LastEpisodesCosts):
        lag = cfg.lagrange
        self.param = torch.nn.Parameter(torch.tensor(float(lag.lagrange_init)))
        self.opt = torch.optim.Adam([self.param], lr=lag.lagrange_lr)
        self.limit, self.window = lag.cost_limit, window

    @property
    def value(self) -> float:
        return float(self.param.detach())

    def step(self, mean_episode_cost: float, episode_costs: list[float] | None) -> None:
        j_c = self.window.cost(mean_episode_cost, episode_costs)
        if not np.isfinite(j_c):
            return
        self.opt.zero_grad()
        loss = -self.param * (j_c - self.limit)
        loss.backward()
        self.opt.step()
        with torch.no_grad():
            self.param.clamp_(min=0.0)

    def state_dict(self) -> dict:
        return {"value": self.param.detach().clone(), "opt": self.opt.state_dict(),
                "cost_window": list(self.window.costs)}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.param.copy_(torch.as_tensor(state["value"], dtype=self.param.dtype))
        self.opt.load_state_dict(state["opt"])
        self.window.costs = [float(c) for c in state.get("cost_window", [])]


class EpochCosts:
    """``J_c`` = the mean cost of the episodes finished in the epoch (``--lagrange-cost-window 0``, ours)."""

    def __init__(self) -> None:
        self.costs: list[float] = []  # none kept

    def cost(self, mean_episode_cost: float, episode_costs: list[float] | None) -> float:
        return mean_episode_cost


class LastEpisodesCosts:
    """``J_c`` = the mean cost of the last ``n`` finished episodes, across epochs (OmniSafe's logger
    window of 50, ``--lagrange-cost-window N``); ``episode_costs`` are this epoch's, in order
    (``None``: the epoch's mean as it is)."""

    def __init__(self, n: int):
        self.n = n
        self.costs: list[float] = []

    def cost(self, mean_episode_cost: float, episode_costs: list[float] | None) -> float:
        if episode_costs is None:
            return mean_episode_cost
        self.costs = [*self.costs, *map(float, episode_costs)][-self.n:]
        return float(np.mean(self.costs)) if self.costs else float("nan")


def choose_cost_window(cfg: Config) -> EpochCosts | LastEpisodesCosts:
    """``--lagrange-cost-window``."""
    n = cfg.baseline.lagrange_cost_window
    return LastEpisodesCosts(n) if n else EpochCosts()


# ---- the exponent beta ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Eq14Increment:
    """Eq. (14)'s increment ``g = mean(1[F ≤ ε] ρ (F + A_F/(1 - γ_c) - ε)₊)`` (``core.beta_increment``)
    on the samples given, with the rollout's ``F`` and raw ``A_F`` (``--beta-objective eq14``)."""

    gamma_c: float
    eps: float

    def __call__(self, f: np.ndarray, adv_f: np.ndarray, ratio: np.ndarray, feasible: np.ndarray) -> float:
        return core.beta_increment(f, adv_f, ratio, self.gamma_c, self.eps)


@dataclass(frozen=True)
class ReleasedBetaObjective:
    """The release's ``J_β``: the mean over feasible steps of ``(ρ A_F/(1 - γ_c) + F - ε)₊``
    (``core.released_multiplier_terms``; ``fpo.py:297-306``; ``--beta-objective released``)."""

    gamma_c: float
    eps: float

    def __call__(self, f: np.ndarray, adv_f: np.ndarray, ratio: np.ndarray, feasible: np.ndarray) -> float:
        return core.released_multiplier_terms(f, adv_f, ratio, feasible, self.gamma_c, self.eps)[0]


class PlainBetaStep:
    """``β ← β + η g``, the step of Eq. (14) (``--beta-optimizer step``)."""

    def __init__(self, init: float, lr: float):
        self.value, self.lr = float(init), lr

    def step(self, g: float) -> None:
        self.value = self.value + self.lr * g

    def state_dict(self) -> dict:
        return {"value": self.value}

    def load_state_dict(self, state: dict) -> None:
        self.value = float(state["value"])


class AdamBetaStep(PlainBetaStep):
    """Adam (lr ``η``) on the gradient ``-g`` of a float64 copy of ``β`` (``--beta-optimizer adam``; the
    release's ``Lagrange`` for ``β``, ``fpo.py:154-159``). ``g >= 0``, so Adam's first moment is
    ``<= 0`` and its step never lowers ``β``."""

    def __init__(self, init: float, lr: float):
        super().__init__(init, lr)
        self.param = torch.tensor(self.value, dtype=torch.float64, requires_grad=True)
        self.opt = torch.optim.Adam([self.param], lr=lr)

    def step(self, g: float) -> None:
        with torch.no_grad():
            self.param.fill_(self.value)
        self.opt.zero_grad()
        self.param.grad = torch.tensor(-g, dtype=torch.float64)
        self.opt.step()
        self.value = float(self.param.detach())

    def state_dict(self) -> dict:
        return {"value": self.value, "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        super().load_state_dict(state)
        self.opt.load_state_dict(state["opt"])


class EpochSchedule:
    """``β`` stepped once per epoch after the update, on the whole batch with the updated actor's
    ratios (``--beta-update epoch``; docs/algorithm.md, "β step"). ``Ā`` is fixed during the update."""

    advantage_fixed = True

    def __init__(self, objective: Callable, optimizer: PlainBetaStep):
        self.objective, self.optimizer = objective, optimizer

    def after_minibatch(self, batch: Any, idx: np.ndarray, ratio: torch.Tensor) -> None:
        """Nothing: ``β`` moves after the update."""

    def after_update(self, batch: Any, ratio: Callable[[], np.ndarray]) -> None:
        self.optimizer.step(self.objective(batch.f, batch.adv_f, ratio(), batch.feasible))


class MinibatchSchedule(EpochSchedule):
    """``β`` stepped after every policy minibatch on its samples and ratios, the literal reading of
    Algorithm 1's update loop (``--beta-update minibatch``; findings.md F-I-10). ``Ā`` moves with it."""

    advantage_fixed = False

    def after_minibatch(self, batch: Any, idx: np.ndarray, ratio: torch.Tensor) -> None:
        ratio_np = ratio.detach().double().numpy()
        self.optimizer.step(self.objective(batch.f[idx], batch.adv_f[idx], ratio_np, batch.feasible[idx]))

    def after_update(self, batch: Any, ratio: Callable[[], np.ndarray]) -> None:
        """Nothing: ``β`` moved after each minibatch."""


def choose_beta(cfg: Config) -> EpochSchedule:
    """``--beta-objective eq14|released``, ``--beta-optimizer step|adam``, ``--beta-update``."""
    fpo, gamma_c = cfg.fpo, cfg.ppo.cost_gamma
    released = fpo.beta_objective == "released"
    objective = (ReleasedBetaObjective if released else Eq14Increment)(gamma_c, fpo.eps)
    optimizer = (AdamBetaStep if fpo.beta_optimizer == "adam" else PlainBetaStep)(fpo.beta_init, fpo.beta_lr)
    return (MinibatchSchedule if fpo.beta_update == "minibatch" else EpochSchedule)(objective, optimizer)


# ---- the mix of the advantages inside and outside the region ----------------------------------------
@dataclass(frozen=True)
class RegionWiseMix:
    """Sec. 4.4's ``Ā = α A - (1 - α) A_F`` with ``α = (1 - F/ε)^β`` on the region, ``-A_F`` outside
    (``core.region_wise_advantage``, sign-corrected: findings.md F-I-1). Elementwise."""

    eps: float

    def __call__(self, batch: Any, idx: np.ndarray, beta: float, lam_out: float | None) -> np.ndarray:
        return core.region_wise_advantage(batch.adv_r_n[idx], batch.adv_f_n[idx], batch.f_weight[idx],
                                          self.eps, beta)


@dataclass(frozen=True)
class ReleasedMix:
    """The release's mix over the whole epoch (``core.region_mixed_advantage``; ``fpo.py:168-186``):
    the region given, ``λ_out`` in and outside it, ``A_R`` at violating steps when there is a recovery
    critic, then ``standardise`` (``--standardize-mixed``, ``fpo.py:186``) or ``unchanged``."""

    eps: float
    recovery: bool
    standardise: Callable[[np.ndarray], np.ndarray]

    def __call__(self, batch: Any, idx: np.ndarray, beta: float, lam_out: float | None) -> np.ndarray:
        rec = {"adv_rc": batch.adv_rec_n, "violating": batch.violating} if self.recovery else {}
        adv = core.region_mixed_advantage(batch.adv_r_n, batch.adv_f_n, batch.f_weight, batch.feasible,
                                          self.eps, beta, lam_out=lam_out, **rec)
        return self.standardise(adv)[idx]


def choose_mix(cfg: Config) -> RegionWiseMix | ReleasedMix:
    """Sec. 4.4's mix, or the release's where FPO with the CDF takes any of its departures (``--lam-out``,
    ``--recovery-critic``, ``--standardize-mixed``, ``--feasible-mask target_strict``)."""
    fpo = cfg.fpo
    released = (fpo.lam_out or fpo.recovery_critic or fpo.standardize_mixed
                or fpo.feasible_mask == "target_strict")
    if not (fpo.feasibility == "cdf" and released):
        return RegionWiseMix(fpo.eps)
    return ReleasedMix(fpo.eps, bool(fpo.recovery_critic),
                       standardise if fpo.standardize_mixed else unchanged)

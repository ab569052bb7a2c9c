"""One FPO epoch update as a pure function: everything the update computes from the rollout arrays.

An epoch of FPO (Algorithm 1, Sec. 4.4) turns the rollout arrays (rewards, violation indicators,
episode ends) and the critics' outputs at ``x_t`` and ``x_{t+1}`` into the reward and CDF
advantages (Eq. 15), the critics' regression targets, the region mask and weight, the mixed and
standardised policy advantage, the step of ``β`` (Eq. 14, from the importance ratios of the
updated actor, which the caller computes after the policy update) and the three losses (16)-(18)
at the old parameters. ``fpo_epoch_update`` is the paper's FPO (``--variant paper``),
``released_epoch_update`` the authors' released code (``--variant released``,
docs/algorithm.md "The released variant"); both are compositions of the other functions of
:mod:`fpo_ref.core`, in the order the deep agent applies them, and return frozen dataclasses with
one field per quantity.

Conventions: arrays are time-major ``(T, n_envs)``; ``v_next[t]``, ``f_next[t]`` are the critics
at ``x_{t+1}``: the final observation at a truncated step, the next observation at the epoch's
last step (the cut, bootstrapped like a truncation); at a terminated step they are not used.
Standardisation is over the whole epoch (all ``T × n_envs`` samples) with the population standard
deviation: ``(x − mean)/(std + 1e-8)`` (OmniSafe's ``standardized_rew_adv``; the release uses the
unbiased std, docs/released_code.md). The losses are those of the first minibatch step of the
update, where the networks still have their rollout parameters: the critics predict their rollout
outputs and every importance ratio is 1 (the entropy bonus is not included).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fpo_ref.core._validation import (
    as_mask,
    check_discount,
    check_floating,
    check_lambda,
    check_nonempty,
    check_nonnegative,
    check_positive,
    check_same_shape,
    namespace,
)
from fpo_ref.core.advantages import cdf_gae, gae
from fpo_ref.core.losses import clipped_policy_loss, feasibility_loss, feasibility_target, value_loss
from fpo_ref.core.region import _region_weight, beta_increment, region_weight, region_wise_advantage
from fpo_ref.core.released import released_advantage, released_multiplier_terms

__all__ = [
    "STANDARDIZE_EPS",
    "EpochUpdate",
    "ReleasedEpochUpdate",
    "fpo_epoch_update",
    "released_epoch_update",
    "released_stored_values",
    "standardize",
]

#: Added to the standard deviation of an epoch's standardisation (OmniSafe's and the release's 1e-8).
STANDARDIZE_EPS = 1e-8


def standardize(x: Any) -> Any:
    """``(x − mean(x)) / (std(x) + 1e-8)`` over all elements, with the population std.

    OmniSafe's advantage standardisation (``standardized_rew_adv``, ``standardized_cost_adv``),
    which the paper does not state (docs/algorithm.md, "Advantage normalisation"); the release uses
    the unbiased std (``torch.std``), which differs by the factor ``sqrt(n/(n − 1))``.

    Args:
        x: real floating array (numpy or torch), any shape, at least one element.

    Returns:
        An array of the type, dtype and shape of ``x``.

    Raises:
        ValueError: a non-floating or empty ``x``.

    Example:
        >>> import numpy as np
        >>> standardize(np.array([1.0, 3.0]))
        array([-0.99999999,  0.99999999])
    """
    fn = "standardize"
    xp = namespace(fn, x=x)
    check_floating(fn, xp, x=x)
    check_nonempty(fn, tuple(x.shape), "x")
    return (x - xp.mean(x)) / (xp.std(x) + STANDARDIZE_EPS)


def released_stored_values(x: Any, x_next: Any, c: Any, terminated: Any, truncated: Any, gamma: float,
                           kind: str) -> tuple[Any, Any, Any, Any]:
    """The release's stored critic values and bootstraps, as ``cdf_gae`` arguments.

    ``x``/``x_next`` are a linear critic's raw outputs at ``x_t``/``x_{t+1}``, ``(T, n_envs)``.

    * ``kind="feasibility"`` (``F_ϕ``, the CDF of ``c``): stored ``F = 1`` where ``c_t = 1`` and
      ``clip(F_ϕ, 0, γ)`` elsewhere; after termination the bootstrap is ``F = 0``.
    * ``kind="recovery"`` (``R_ψ``, the CDF of ``1 − c``): stored ``R = 1`` where ``c_t = 0`` and
      ``clip(R_ψ, 0, γ)`` elsewhere; after termination the bootstrap is ``R = 1``.

    Within a path the next value is the next step's stored value (``x_next`` is not read); at a
    time-out or the epoch's last step it is the critic at ``x_{t+1}`` clipped to ``[0, 1]``.

    Returns ``(x_t, x_next_t, terminated, truncated)`` to pass to ``cdf_gae`` (with ``c``, or
    ``1 − c`` for the recovery critic): for the recovery critic a termination is passed as a
    truncation with bootstrap 1, which is the release's ``R = 1``.

    Paper: not in the paper; the released code's rollout (docs/released_code.md, "Rollout and
    stored values", ``fpo_adapter.py:60-64, 103-117``).

    Raises:
        ValueError: different shapes or dtypes, a shape that is not ``(T, n_envs)``, non-indicator
            masks, ``gamma`` outside (0, 1) or an unknown ``kind``.
    """
    fn = "released_stored_values"
    if kind not in ("feasibility", "recovery"):
        raise ValueError(f"{fn}: kind must be 'feasibility' or 'recovery', got {kind!r}")
    arrays = {"x": x, "x_next": x_next, "c": c, "terminated": terminated, "truncated": truncated}
    xp = namespace(fn, **arrays)
    gamma = check_discount(fn, gamma)
    shape = check_same_shape(fn, **arrays)
    if len(shape) != 2:
        raise ValueError(f"{fn}: arrays must have shape (T, n_envs), got {shape}")
    check_nonempty(fn, shape, "x")
    check_floating(fn, xp, x=x, x_next=x_next)
    violating = as_mask(fn, xp, "c", c, x.dtype) > 0.5
    term = as_mask(fn, xp, "terminated", terminated, x.dtype) > 0.5
    trunc = as_mask(fn, xp, "truncated", truncated, x.dtype) > 0.5
    forced = violating if kind == "feasibility" else xp.logical_not(violating)
    ones = xp.ones_like(x)
    stored = xp.where(forced, ones, xp.clip(x, 0.0, gamma))
    # the next step's stored value within a path; the last row is replaced below (the epoch's end)
    shifted = xp.concat([stored[1:, ...], stored[-1:, ...]], axis=0)
    last = xp.zeros_like(term)
    last = xp.concat([last[:-1, ...], xp.ones_like(last[-1:, ...])], axis=0)
    end = xp.logical_or(xp.logical_or(term, trunc), last)
    nxt = xp.where(end, xp.clip(x_next, 0.0, 1.0), shifted)
    zeros = xp.zeros_like(x)
    if kind == "feasibility":
        return stored, xp.where(term, zeros, nxt), xp.astype(term, x.dtype), xp.astype(trunc, x.dtype)
    return (stored, xp.where(term, ones, nxt), zeros,
            xp.astype(xp.logical_or(term, trunc), x.dtype))


@dataclass(frozen=True)
class EpochUpdate:
    """What one epoch of the paper's FPO computes; arrays ``(T, n_envs)``, scalars as floats."""

    adv_r: Any  # reward GAE A (raw)
    adv_f: Any  # CDF GAE A_F, Eq. (15) (raw)
    target_v: Any  # V + A, the target of Eq. (17)
    target_f: Any  # clip(F + A_F, 0, 1), the target of Eq. (16) (clipped, Sec. 4.2)
    feasible: Any  # bool, F <= eps (the approximate region, Sec. 4.4)
    weight: Any  # alpha = (1 - F/eps)^beta inside, 0 outside
    adv_r_std: Any  # A standardised over the epoch
    adv_f_std: Any  # A_F standardised over the epoch
    adv_mixed: Any  # alpha A_std - (1 - alpha) A_F_std, the advantage of Eq. (18)
    beta_increment: float  # g of Eq. (14), with the post-update ratios, raw A_F and F
    beta_next: float  # beta + beta_lr * g
    loss_v: float  # Eq. (17) at the old parameters: mean(A^2)
    loss_f: float  # Eq. (16) at the old parameters: mean((F - target_f)^2)
    loss_pi: float  # Eq. (18) at ratio 1: -mean(adv_mixed)


@dataclass(frozen=True)
class ReleasedEpochUpdate:
    """What one epoch of the released FPO computes; arrays ``(T, n_envs)``, scalars as floats."""

    adv_r: Any  # reward GAE A (raw)
    adv_f: Any  # CDF GAE A_F on the stored values (raw)
    adv_rc: Any  # the recovery critic's GAE A_R, the CDF of 1 - c on its stored values (raw)
    f_stored: Any  # the stored F (1 where c = 1, clip(F_phi, 0, gamma_c) elsewhere)
    rc_stored: Any  # the stored R (1 where c = 0, clip(R_psi, 0, gamma_c) elsewhere)
    target_v: Any  # V + A
    target_f: Any  # F_stored + A_F (unclipped); also F-hat, which decides the region
    target_rc: Any  # R_stored + A_R (unclipped)
    violating: Any  # bool, c = 1
    feasible: Any  # bool, not violating and F-hat < eps (strict)
    weight: Any  # w = clip(1 - F-hat/eps, 0, 1)^beta, then w + (1 - w)/(1 + lam_out)
    adv_r_std: Any  # A standardised over the epoch
    adv_f_std: Any  # A_F standardised over the epoch
    adv_rc_std: Any  # A_R standardised over the epoch (the zeros of non-violating steps included)
    adv_mixed_raw: Any  # released_advantage of the standardised advantages
    adv_mixed: Any  # adv_mixed_raw standardised over the epoch
    beta_objective: float  # J_beta: mean over feasible steps of (rho A_F/(1 - gamma_c) + F - eps)_+
    lam_out_objective: float  # J_lam: mean over the other steps of (rho A_F)_+
    loss_v: float  # at the old parameters: mean(A^2)
    loss_f: float  # mean((F_phi - target_f)^2), F_phi the raw critic output
    loss_rc: float  # mean((R_psi - target_rc)^2)
    loss_pi: float  # -mean(adv_mixed) at ratio 1


def _rollout(fn: str, arrays: dict[str, Any]) -> tuple[Any, Any]:
    xp = namespace(fn, **arrays)
    shape = check_same_shape(fn, **arrays)
    if len(shape) != 2:
        raise ValueError(f"{fn}: the rollout arrays must have shape (T, n_envs), got {shape}")
    check_nonempty(fn, shape, "the rollout arrays")
    values = {k: v for k, v in arrays.items() if k not in ("c", "terminated", "truncated")}
    check_floating(fn, xp, **values)
    if not bool(xp.all(arrays["ratio"] >= 0.0)):
        raise ValueError(f"{fn}: ratio must be >= 0 (an importance ratio); got negative values")
    for name in ("c", "terminated", "truncated"):
        as_mask(fn, xp, name, arrays[name], arrays["v"].dtype)
    return xp, shape


def _scalars(fn: str, gamma: float, gamma_c: float, lam: float, lam_c: float, eps: float, beta: float,
             clip: float) -> None:
    check_discount(fn, gamma, "gamma")
    check_discount(fn, gamma_c, "gamma_c")
    check_lambda(fn, lam, "lam")
    check_lambda(fn, lam_c, "lam_c")
    check_positive(fn, eps, "eps")
    check_positive(fn, beta, "beta")
    check_positive(fn, clip, "clip")


def _float(x: Any) -> float:
    return float(x.detach()) if hasattr(x, "detach") else float(x)


def fpo_epoch_update(r: Any, c: Any, terminated: Any, truncated: Any, v: Any, v_next: Any, f: Any,
                     f_next: Any, ratio: Any, *, gamma: float, gamma_c: float, lam: float, lam_c: float,
                     eps: float, beta: float, beta_lr: float, clip: float) -> EpochUpdate:
    """One epoch of the paper's FPO (``--variant paper``) from its rollout and critic outputs.

        A   = gae(r, V, V', terminated, truncated, γ, λ)          target of (17): V + A
        A_F = cdf_gae(c, F, F', terminated, truncated, γ_c, λ_c)  Eq. (15); target of (16):
                                                                 clip(F + A_F, 0, 1)
        region 1[F ≤ ε], α = (1 − F/ε)^β;  Ā = α std(A) − (1 − α) std(A_F)   (Sec. 4.4, sign-corrected)
        β' = β + η mean(1[F ≤ ε] ρ (F + A_F/(1 − γ_c) − ε)₊)     Eq. (14), ρ of the updated actor

    ``std`` is :func:`standardize` over the epoch; Eq. (14) uses the raw ``A_F`` and the rollout's
    ``F``. The losses are at the old parameters (``V_pred = V``, ``F_pred = F``, ratio 1).

    Paper: Algorithm 1, Eqs. (14)-(18), Sec. 4.4; the conventions of docs/algorithm.md.

    Args:
        r: rewards ``(T, n_envs)`` (real floating).
        c: violation indicators ``c_t`` (0/1), same shape.
        terminated, truncated: episode ends (0/1), same shape; the last row is the epoch's cut.
        v, v_next: ``V(x_t)`` and ``V(x_{t+1})`` (same shape and dtype as ``r``).
        f, f_next: ``F_ϕ(x_t)`` and ``F_ϕ(x_{t+1})``.
        ratio: importance ratios ``π_new(u_t|x_t)/π_old(u_t|x_t) ≥ 0`` of the updated actor.
        gamma, gamma_c: reward and CDF discounts in (0, 1) (Table 1: 0.99, 0.95).
        lam, lam_c: GAE parameters in [0, 1] (Table 1: 0.95, 0.95).
        eps: region threshold ``ε > 0`` (0.1); beta: current ``β > 0``; beta_lr: ``η ≥ 0``.
        clip: ``ξ > 0`` of Eq. (18) (0.2).

    Returns:
        :class:`EpochUpdate`.

    Raises:
        ValueError: shapes other than one ``(T, n_envs)``, different dtypes, non-indicator masks,
            negative ratios, or a parameter out of range (named).
    """
    fn = "fpo_epoch_update"
    arrays = {"r": r, "c": c, "terminated": terminated, "truncated": truncated, "v": v, "v_next": v_next,
              "f": f, "f_next": f_next, "ratio": ratio}
    xp, _ = _rollout(fn, arrays)
    _scalars(fn, gamma, gamma_c, lam, lam_c, eps, beta, clip)
    beta_lr = check_nonnegative(fn, beta_lr, "beta_lr")
    adv_r = gae(r, v, v_next, terminated, truncated, gamma, lam)
    adv_f = cdf_gae(c, f, f_next, terminated, truncated, gamma_c, lam_c)
    adv_r_std, adv_f_std = standardize(adv_r), standardize(adv_f)
    adv_mixed = region_wise_advantage(adv_r_std, adv_f_std, f, eps, beta)
    g = beta_increment(f, adv_f, ratio, gamma_c, eps)
    return EpochUpdate(
        adv_r=adv_r, adv_f=adv_f, target_v=v + adv_r, target_f=feasibility_target(f, adv_f, clip=True),
        feasible=f <= eps, weight=region_weight(f, eps, beta), adv_r_std=adv_r_std, adv_f_std=adv_f_std,
        adv_mixed=adv_mixed, beta_increment=g, beta_next=beta + beta_lr * g,
        loss_v=_float(value_loss(v, v, adv_r)),
        loss_f=_float(feasibility_loss(f, f, adv_f, clip_target=True)),
        loss_pi=_float(clipped_policy_loss(xp.ones_like(adv_mixed), adv_mixed, clip)))


def released_epoch_update(r: Any, c: Any, terminated: Any, truncated: Any, v: Any, v_next: Any, f: Any,
                          f_next: Any, rc: Any, rc_next: Any, ratio: Any, *, gamma: float, gamma_c: float,
                          lam: float, lam_c: float, eps: float, beta: float, lam_out: float,
                          clip: float) -> ReleasedEpochUpdate:
    """One epoch of the released FPO (``--variant released``) from its rollout and critic outputs.

        F, F' = released_stored_values(F_ϕ, F_ϕ', ...);  A_F = cdf_gae(c, F, F', ..., γ_c, λ_c); F̂ = F + A_F
        R, R' = released_stored_values(R_ψ, R_ψ', ...);  A_R = cdf_gae(1 − c, R, R', ..., γ_c, λ_c)
        A = gae(r, V, V', ..., γ, λ);  targets V + A, F + A_F, R + A_R (unclipped)
        Ā = std(released_advantage(std(A), std(A_F), std(A_R), F̂, c, ε, β, λ_out))
        J_β, J_λ = released_multiplier_terms(F, A_F, ρ, feasible, γ_c, ε)

    with ``feasible = (c = 0) ∧ (F̂ < ε)``; each multiplier then takes one Adam step on its
    objective (OmniSafe's ``Lagrange``; its state spans epochs and is not part of this function).
    The losses are at the old parameters: the critics predict their raw outputs ``V``, ``F_ϕ``,
    ``R_ψ``, every ratio is 1.

    Paper: Sec. 4.4 and Eq. (14) as the authors' released code changes them (docs/algorithm.md,
    "The released variant"; docs/released_code.md).

    Args:
        r, c, terminated, truncated, v, v_next, ratio: as for :func:`fpo_epoch_update`.
        f, f_next: the linear ``F_ϕ`` at ``x_t`` and ``x_{t+1}`` (raw outputs, any real values).
        rc, rc_next: the recovery critic ``R_ψ`` at ``x_t`` and ``x_{t+1}`` (raw outputs).
        gamma, gamma_c: reward and CDF discounts (the release: 0.99, 0.97).
        lam, lam_c: GAE parameters (0.95, 0.95).
        eps: ``ε > 0`` (0.1); beta: ``β > 0``; lam_out: ``λ_out ≥ 0``; clip: ``ξ > 0`` (0.2).

    Returns:
        :class:`ReleasedEpochUpdate`.

    Raises:
        ValueError: as :func:`fpo_epoch_update`, and ``lam_out < 0``.
    """
    fn = "released_epoch_update"
    arrays = {"r": r, "c": c, "terminated": terminated, "truncated": truncated, "v": v, "v_next": v_next,
              "f": f, "f_next": f_next, "rc": rc, "rc_next": rc_next, "ratio": ratio}
    xp, _ = _rollout(fn, arrays)
    _scalars(fn, gamma, gamma_c, lam, lam_c, eps, beta, clip)
    lam_out = check_nonnegative(fn, lam_out, "lam_out")
    c_values = as_mask(fn, xp, "c", c, v.dtype)
    adv_r = gae(r, v, v_next, terminated, truncated, gamma, lam)
    f_st, f_nx, f_term, f_trunc = released_stored_values(f, f_next, c, terminated, truncated, gamma_c,
                                                         "feasibility")
    adv_f = cdf_gae(c, f_st, f_nx, f_term, f_trunc, gamma_c, lam_c)
    rc_st, rc_nx, rc_term, rc_trunc = released_stored_values(rc, rc_next, c, terminated, truncated, gamma_c,
                                                             "recovery")
    adv_rc = cdf_gae(1.0 - c_values, rc_st, rc_nx, rc_term, rc_trunc, gamma_c, lam_c)
    f_hat = feasibility_target(f_st, adv_f)
    violating = c_values > 0.5
    feasible = xp.logical_and(xp.logical_not(violating), f_hat < eps)
    alpha = _region_weight(xp, f_hat, eps, beta)
    adv_r_std, adv_f_std, adv_rc_std = standardize(adv_r), standardize(adv_f), standardize(adv_rc)
    mixed_raw = released_advantage(adv_r_std, adv_f_std, adv_rc_std, f_hat, violating, eps, beta, lam_out)
    adv_mixed = standardize(mixed_raw)
    j_beta, j_lam = released_multiplier_terms(f_st, adv_f, ratio, feasible, gamma_c, eps)
    return ReleasedEpochUpdate(
        adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc, f_stored=f_st, rc_stored=rc_st, target_v=v + adv_r,
        target_f=f_hat, target_rc=feasibility_target(rc_st, adv_rc), violating=violating, feasible=feasible,
        weight=alpha + (1.0 - alpha) / (1.0 + lam_out), adv_r_std=adv_r_std, adv_f_std=adv_f_std,
        adv_rc_std=adv_rc_std, adv_mixed_raw=mixed_raw, adv_mixed=adv_mixed, beta_objective=j_beta,
        lam_out_objective=j_lam, loss_v=_float(value_loss(v, v, adv_r)),
        loss_f=_float(feasibility_loss(f, f_st, adv_f)), loss_rc=_float(feasibility_loss(rc, rc_st, adv_rc)),
        loss_pi=_float(clipped_policy_loss(xp.ones_like(adv_mixed), adv_mixed, clip)))

"""The advantage mixing and multiplier terms of the authors' released FPO code (not in the paper).

The released code (``docs/released_code.md``; docs/algorithm.md, "The released variant")
departs from Sec. 4.4 in three places that these functions implement:

* a second multiplier ``λ_out ≥ 0`` keeps the reward in play outside the region: there the
  advantage is the Lagrangian ``(A − λ_out A_F)/(1 + λ_out)``, and inside it the weight becomes
  ``w = α + (1 − α)/(1 + λ_out)``;
* at violating steps (``c_t = 1``) the policy follows the recovery critic's advantage ``A_R``;
* the region is decided on the GAE target ``F̂ = F + A_F`` with a strict ``F̂ < ε``, violating
  steps excluded, and the multipliers are driven by means over the feasible (``β``) and the other
  (``λ_out``) steps.

``region_mixed_advantage`` is the general form, with each departure switchable, so that the deep
agent can move from the paper's advantage to the release's one difference at a time;
``released_advantage`` is the release's full mix. The sign of ``A_F`` is the corrected one of
``region_wise_advantage`` (docs/findings.md F-I-1), which the release shares.
"""

from __future__ import annotations

from typing import Any

from fpo_ref.core._validation import (
    as_mask,
    check_discount,
    check_floating,
    check_nonnegative,
    check_positive,
    check_same_shape,
    namespace,
)
from fpo_ref.core.region import _region_weight

__all__ = ["region_mixed_advantage", "released_advantage", "released_multiplier_terms"]


def _bool_mask(fn: str, xp: Any, name: str, x: Any, like: Any) -> Any:
    return as_mask(fn, xp, name, x, like.dtype) > 0.5


def _mix(xp: Any, adv_r: Any, adv_f: Any, f: Any, feasible: Any, eps: float, beta: float,
         lam_out: float | None, adv_rc: Any | None, violating: Any | None) -> Any:
    alpha = _region_weight(xp, f, eps, beta)
    if lam_out is None:
        inside = alpha * adv_r - (1.0 - alpha) * adv_f
        outside = -adv_f
    else:
        w = alpha + (1.0 - alpha) / (1.0 + lam_out)
        inside = w * adv_r - (1.0 - w) * adv_f
        outside = (adv_r - lam_out * adv_f) / (1.0 + lam_out)
    out = xp.where(feasible, inside, outside)
    if adv_rc is not None:
        out = xp.where(violating, adv_rc, out)
    return out


def region_mixed_advantage(adv_r: Any, adv_f: Any, f: Any, feasible: Any, eps: float, beta: float, *,
                           lam_out: float | None = None, adv_rc: Any = None,
                           violating: Any = None) -> Any:
    """The region-wise advantage with the released code's departures as switches.

    With ``α = (1 − F/ε)^β`` (``region_weight``, 0 where ``F ≥ ε``) and ``w = α`` (or
    ``w = α + (1 − α)/(1 + λ_out)`` when ``lam_out`` is given):

        Ā = w A − (1 − w) A_F                     where ``feasible``,
        Ā = −A_F   or   (A − λ_out A_F)/(1 + λ_out)   elsewhere (without / with ``lam_out``),
        Ā = A_R                                   where ``violating``, when ``adv_rc`` is given.

    With ``feasible = F ≤ ε``, no ``lam_out`` and no ``adv_rc`` this is ``region_wise_advantage``
    (Sec. 4.4, sign-corrected); ``released_advantage`` is the release's full setting.

    Paper: Sec. 4.4 (the region-wise advantage), with the departures of the released code.

    Args:
        adv_r: reward advantage ``A`` (real floating, any shape).
        adv_f: feasibility advantage ``A_F`` (same shape and dtype).
        f: the values that set the weight ``α`` (``F_ϕ(x)`` or the GAE target ``F̂``; same shape).
        feasible: indicator of the samples treated as inside the region (bool or 0/1, same shape).
        eps: feasibility threshold ``ε > 0``.
        beta: exponent ``β > 0``.
        lam_out: the second multiplier ``λ_out ≥ 0``, or ``None`` for the paper's outside ``−A_F``.
        adv_rc: recovery advantage ``A_R`` for the violating samples, or ``None``.
        violating: indicator of ``c_t = 1`` (required with ``adv_rc``).

    Returns:
        ``Ā``, of the type, dtype and shape of ``adv_r``.

    Raises:
        ValueError: different shapes or dtypes, non-indicator masks, ``eps <= 0``, ``beta <= 0``,
            ``lam_out < 0``, or ``adv_rc`` without ``violating``.

    Example:
        >>> import numpy as np
        >>> region_mixed_advantage(np.array([1.0, 1.0]), np.array([0.5, 0.5]), np.array([0.05, 0.2]),
        ...                        np.array([True, False]), eps=0.1, beta=1.0, lam_out=1.0)
        array([0.625, 0.25 ])
    """
    fn = "region_mixed_advantage"
    arrays = {"adv_r": adv_r, "adv_f": adv_f, "f": f, "feasible": feasible}
    if adv_rc is not None or violating is not None:
        if adv_rc is None or violating is None:
            raise ValueError(f"{fn}: adv_rc and violating must be given together")
        arrays.update(adv_rc=adv_rc, violating=violating)
    xp = namespace(fn, **arrays)
    eps = check_positive(fn, eps, "eps")
    beta = check_positive(fn, beta, "beta")
    if lam_out is not None:
        lam_out = check_nonnegative(fn, lam_out, "lam_out")
    check_same_shape(fn, **arrays)
    values = {"adv_r": adv_r, "adv_f": adv_f, "f": f}
    if adv_rc is not None:
        values["adv_rc"] = adv_rc
    check_floating(fn, xp, **values)
    feasible = _bool_mask(fn, xp, "feasible", feasible, adv_r)
    if violating is not None:
        violating = _bool_mask(fn, xp, "violating", violating, adv_r)
    return _mix(xp, adv_r, adv_f, f, feasible, eps, beta, lam_out, adv_rc, violating)


def released_advantage(adv_r: Any, adv_f: Any, adv_rc: Any, f_hat: Any, violating: Any, eps: float,
                       beta: float, lam_out: float) -> Any:
    """The released code's policy advantage, before its final standardisation over the epoch.

    A step is *violating* when ``c_t = 1`` and *feasible* when it is not violating and
    ``F̂ < ε`` (strict); with ``w = clip(1 − F̂/ε, 0, 1)^β`` and then ``w ← w + (1 − w)/(1 + λ_out)``:

        Ā = A_R                            at violating steps,
        Ā = w A − (1 − w) A_F              at feasible steps,
        Ā = (A − λ_out A_F)/(1 + λ_out)    at all other steps.

    ``A`` and ``A_F`` are the epoch-standardised advantages, ``A_R`` the recovery critic's (the
    CDF of ``1 − c``, ``cdf_gae`` with ``1 − c``), ``F̂ = F + A_F`` the GAE target of Eq. (16) from
    the raw ``A_F``. Not in the paper: docs/algorithm.md compares it with Sec. 4.4.

    Paper: Sec. 4.4 as changed by the authors' released code (docs/released_code.md).

    Args:
        adv_r: reward advantage ``A`` (real floating, any shape).
        adv_f: feasibility advantage ``A_F`` (same shape and dtype).
        adv_rc: recovery advantage ``A_R`` (same shape and dtype).
        f_hat: the values that decide the region and the weight, ``F̂`` (same shape and dtype).
        violating: ``c_t = 1`` (bool or 0/1, same shape).
        eps: feasibility threshold ``ε > 0``.
        beta: exponent ``β > 0``.
        lam_out: the second multiplier ``λ_out ≥ 0``.

    Returns:
        ``Ā``, of the type, dtype and shape of ``adv_r``.

    Raises:
        ValueError: different shapes or dtypes, a non-indicator ``violating``, ``eps <= 0``,
            ``beta <= 0`` or ``lam_out < 0``.

    Example:
        A violating step, a feasible one (``F̂ = 0.05``, ``w = 0.5 + 0.5/2 = 0.75``), one at
        ``F̂ = ε`` (outside, the strict ``<``):

        >>> import numpy as np
        >>> released_advantage(np.array([1.0, 1.0, 1.0]), np.array([0.5, 0.5, 0.5]),
        ...                    np.array([-2.0, -2.0, -2.0]), np.array([1.0, 0.05, 0.1]),
        ...                    np.array([True, False, False]), eps=0.1, beta=1.0, lam_out=1.0)
        array([-2.   ,  0.625,  0.25 ])
    """
    fn = "released_advantage"
    arrays = {"adv_r": adv_r, "adv_f": adv_f, "adv_rc": adv_rc, "f_hat": f_hat, "violating": violating}
    xp = namespace(fn, **arrays)
    eps = check_positive(fn, eps, "eps")
    beta = check_positive(fn, beta, "beta")
    lam_out = check_nonnegative(fn, lam_out, "lam_out")
    check_same_shape(fn, **arrays)
    check_floating(fn, xp, adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc, f_hat=f_hat)
    violating = _bool_mask(fn, xp, "violating", violating, adv_r)
    feasible = xp.logical_and(xp.logical_not(violating), f_hat < eps)
    return _mix(xp, adv_r, adv_f, f_hat, feasible, eps, beta, lam_out, adv_rc, violating)


def released_multiplier_terms(f: Any, adv_f: Any, ratio: Any, feasible: Any, gamma: float,
                              eps: float) -> tuple[float, float]:
    """The released code's objectives ``J_β`` and ``J_λout`` (each multiplier ascends its own).

        J_β     = mean over feasible steps of  (ρ A_F/(1 − γ) + F − ε)₊,
        J_λout  = mean over the other steps of (ρ A_F)₊,

    with ``ρ = π_new(u|x)/π_old(u|x)`` the importance ratio of the updated actor, ``A_F`` the raw
    (not standardised) feasibility advantage and ``F`` the value stored at rollout time. A mean over
    an empty set is 0. Compare Eq. (14): ``J_β`` takes the ratio inside the positive part, with
    ``A_F`` alone, and averages over the feasible steps only (``beta_increment`` averages
    ``1[F ≤ ε] ρ (F + A_F/(1 − γ) − ε)₊`` over all samples).

    Paper: Eq. (14) as changed by the authors' released code (docs/released_code.md).

    Args:
        f: ``F`` stored at rollout time (real floating, any shape).
        adv_f: raw feasibility advantage ``A_F`` (same shape and dtype).
        ratio: importance ratio ``ρ ≥ 0`` (same shape and dtype).
        feasible: indicator of the feasible steps (bool or 0/1, same shape).
        gamma: the CDF's discount, in (0, 1).
        eps: feasibility threshold ``ε > 0``.

    Returns:
        ``(J_β, J_λout)`` as Python floats, both ``>= 0``.

    Raises:
        ValueError: different shapes or dtypes, a non-indicator ``feasible``, a negative ratio,
            ``gamma`` outside (0, 1) or ``eps <= 0``.

    Example:
        >>> import numpy as np
        >>> released_multiplier_terms(np.array([0.0, 0.05, 0.5]), np.array([0.01, -0.1, 0.2]),
        ...                           np.ones(3), np.array([True, True, False]), gamma=0.5, eps=0.1)
        (0.0, 0.2)
    """
    fn = "released_multiplier_terms"
    xp = namespace(fn, f=f, adv_f=adv_f, ratio=ratio, feasible=feasible)
    gamma = check_discount(fn, gamma)
    eps = check_positive(fn, eps, "eps")
    check_same_shape(fn, f=f, adv_f=adv_f, ratio=ratio, feasible=feasible)
    check_floating(fn, xp, f=f, adv_f=adv_f, ratio=ratio)
    if not bool(xp.all(ratio >= 0.0)):
        raise ValueError(f"{fn}: ratio must be >= 0 (an importance ratio); got negative values")
    inside = _bool_mask(fn, xp, "feasible", feasible, f)
    j_beta = xp.clip(ratio * adv_f / (1.0 - gamma) + f - eps, 0.0, None)
    j_lam = xp.clip(ratio * adv_f, 0.0, None)

    def masked_mean(values: Any, mask: Any) -> float:
        count = float(xp.sum(xp.astype(mask, values.dtype)))
        if count == 0.0:
            return 0.0
        total = xp.sum(xp.where(mask, values, xp.zeros_like(values)))
        return float(total.detach() if hasattr(total, "detach") else total) / count

    return masked_mean(j_beta, inside), masked_mean(j_lam, xp.logical_not(inside))

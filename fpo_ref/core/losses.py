"""The three FPO losses, Eqs. (16)-(18), as differentiable batch means.

Each loss is the sample mean over all elements of its (equal-shaped) inputs, returned as a 0-d
array of the input library (a numpy 0-d ``ndarray``, or a 0-d torch tensor through which autograd
flows to every torch input that requires grad). The regression targets ``F_ϕk(x) + A_F`` and
``V_ωk(x) + A`` are built from rollout quantities; pass them without grad (``.detach()``) so that
only the prediction is trained, as the equations intend.
"""

from __future__ import annotations

from typing import Any

from fpo_ref.core._validation import (
    check_floating,
    check_nonempty,
    check_positive,
    check_same_shape,
    namespace,
    to_0d,
)

__all__ = ["clipped_policy_loss", "feasibility_loss", "feasibility_target", "value_loss"]


def _regression_loss(fn: str, pred: Any, old: Any, adv: Any, names: tuple[str, str, str],
                     clip_target: bool) -> Any:
    arrays = dict(zip(names, (pred, old, adv), strict=True))
    xp = namespace(fn, **arrays)
    shape = check_same_shape(fn, **arrays)
    check_nonempty(fn, shape, ", ".join(names))
    check_floating(fn, xp, **arrays)
    return to_0d(xp.mean((pred - _target(xp, old, adv, clip_target)) ** 2))


def _target(xp: Any, old: Any, adv: Any, clip: bool) -> Any:
    target = old + adv
    return xp.clip(target, 0.0, 1.0) if clip else target


def feasibility_target(f_old: Any, adv_f: Any, *, clip: bool = False) -> Any:
    """The regression target of Eq. (16), ``F_ϕk(x) + A_F(x, u)`` (the λ-return of the CDF).

    ``clip=True`` clips it to ``[0, 1]``, as ``feasibility_loss(..., clip_target=True)`` does. The
    ``--feasible-mask target`` ablation of the deep agent decides the region on this value.

    Paper: Eq. (16).

    Args:
        f_old: ``F_ϕk(x)`` recorded at rollout time (real floating, any shape, non-empty).
        adv_f: ``A_F(x, u)`` from ``cdf_gae`` (same shape and dtype).
        clip: clip the target to ``[0, 1]`` (not in Eq. (16)).

    Returns:
        An array of the type, shape and dtype of ``f_old``.

    Raises:
        ValueError: different shapes or dtypes, or an empty batch.

    Example:
        >>> import numpy as np
        >>> feasibility_target(np.array([0.25, 0.75, 0.0]), np.array([0.25, 0.5, -0.5]), clip=True)
        array([0.5, 1. , 0. ])
    """
    fn = "feasibility_target"
    xp = namespace(fn, f_old=f_old, adv_f=adv_f)
    shape = check_same_shape(fn, f_old=f_old, adv_f=adv_f)
    check_nonempty(fn, shape, "f_old, adv_f")
    check_floating(fn, xp, f_old=f_old, adv_f=adv_f)
    return _target(xp, f_old, adv_f, clip)


def feasibility_loss(f_pred: Any, f_old: Any, adv_f: Any, *, clip_target: bool = False) -> Any:
    """Feasibility loss ``L_F(ϕ) = mean((F_ϕ(x) − (F_ϕk(x) + A_F(x, u)))²)``.

    ``F_ϕk(x) + A_F(x, u)`` is the λ-return of the CDF. ``clip_target=True`` clips it to
    ``[0, 1]``, the CDF's range (Sec. 4.2 gives this as an advantage of the CDF over the CVF);
    Eq. (16) itself does not clip.

    Paper: Eq. (16).

    Args:
        f_pred: ``F_ϕ(x)``, the network being trained (real floating, any shape, non-empty).
        f_old: ``F_ϕk(x)`` recorded at rollout time (same shape and dtype).
        adv_f: ``A_F(x, u)`` from ``cdf_gae`` (same shape and dtype).
        clip_target: clip the target to ``[0, 1]`` (not in Eq. (16)).

    Returns:
        A 0-d array of the type and dtype of ``f_pred``.

    Raises:
        ValueError: different shapes or dtypes, or an empty batch.

    Example:
        >>> import numpy as np
        >>> feasibility_loss(np.array([0.5, 0.0]), np.array([0.25, 0.0]), np.array([0.25, 0.5]))
        array(0.125)
    """
    return _regression_loss("feasibility_loss", f_pred, f_old, adv_f,
                            ("f_pred", "f_old", "adv_f"), clip_target)


def value_loss(v_pred: Any, v_old: Any, adv_r: Any) -> Any:
    """Value loss ``L_V(ω) = mean((V_ω(x) − (V_ωk(x) + A(x, u)))²)``.

    Paper: Eq. (17).

    Args:
        v_pred: ``V_ω(x)``, the network being trained (real floating, any shape, non-empty).
        v_old: ``V_ωk(x)`` recorded at rollout time (same shape and dtype).
        adv_r: ``A(x, u)`` from ``gae`` (same shape and dtype).

    Returns:
        A 0-d array of the type and dtype of ``v_pred``.

    Raises:
        ValueError: different shapes or dtypes, or an empty batch.

    Example:
        >>> import numpy as np
        >>> value_loss(np.array([1.0, 2.0]), np.array([0.0, 2.0]), np.array([2.0, 1.0]))
        array(1.)
    """
    return _regression_loss("value_loss", v_pred, v_old, adv_r, ("v_pred", "v_old", "adv_r"),
                            clip_target=False)


def clipped_policy_loss(ratio: Any, adv: Any, clip: float) -> Any:
    """Clipped surrogate ``L_π(θ) = −mean(min(ρ Ā, clip(ρ, 1 − ξ, 1 + ξ) Ā))``.

    ``ρ = π_θ(u|x) / π_θk(u|x)``; for FPO ``adv`` is the region-wise advantage ``Ā``
    (``region_wise_advantage``), for PPO the reward advantage, for PPO-Lagrangian
    ``lagrangian_advantage``. The paper applies the loss to all samples (``d^π`` in place of
    ``d_0^π``, Sec. 4.4).

    Paper: Eq. (18) (``ξ`` is ``clip``; Table 1: 0.2).

    Args:
        ratio: importance ratio ``ρ`` (real floating, any shape, non-empty).
        adv: advantage (same shape and dtype).
        clip: clipping constant ``ξ > 0``.

    Returns:
        A 0-d array of the type and dtype of ``ratio``.

    Raises:
        ValueError: different shapes or dtypes, an empty batch, or ``clip <= 0``.

    Example:
        >>> import numpy as np
        >>> clipped_policy_loss(np.array([1.5, 0.5]), np.array([1.0, 1.0]), clip=0.2)
        array(-0.85)
    """
    fn = "clipped_policy_loss"
    xp = namespace(fn, ratio=ratio, adv=adv)
    clip = check_positive(fn, clip, "clip")
    shape = check_same_shape(fn, ratio=ratio, adv=adv)
    check_nonempty(fn, shape, "ratio and adv")
    check_floating(fn, xp, ratio=ratio, adv=adv)
    surrogate = xp.minimum(ratio * adv, xp.clip(ratio, 1.0 - clip, 1.0 + clip) * adv)
    return to_0d(-xp.mean(surrogate))

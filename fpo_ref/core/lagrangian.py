"""The PPO-Lagrangian advantage of the baseline that the paper normalises against."""

from __future__ import annotations

from typing import Any

from fpo_ref.core._validation import check_floating, check_nonnegative, check_same_shape, namespace

__all__ = ["lagrangian_advantage"]


def lagrangian_advantage(adv_r: Any, adv_c: Any, multiplier: float) -> Any:
    """Lagrangian advantage ``A_λ = (A_r − λ A_c) / (1 + λ)``.

    The Lagrangian ``A_r − λ A_c`` scaled by ``1/(1 + λ)`` so that its magnitude stays that of an
    advantage as the multiplier ``λ ≥ 0`` grows; with ``λ = 0`` it is the reward advantage (PPO).
    This is the baseline PPO-Lagrangian of Sec. 5 (Table 1, rows "Lagrangian"), in the form used by
    OmniSafe (Ji et al., 2023b), ``PPOLag._compute_adv_surrogate``.

    Paper: baseline, not an FPO equation (Table 1; OmniSafe's PPOLag).

    Args:
        adv_r: reward advantage ``A_r`` (real floating, any shape).
        adv_c: cost advantage ``A_c`` (same shape and dtype).
        multiplier: Lagrange multiplier ``λ ≥ 0`` (a Python float; Table 1 initialises it at 0.001).

    Returns:
        ``A_λ``, of the type, dtype and shape of ``adv_r``.

    Raises:
        ValueError: different shapes or dtypes, or a negative multiplier.

    Example:
        >>> import numpy as np
        >>> lagrangian_advantage(np.array([1.0, 0.0]), np.array([0.5, 1.0]), multiplier=1.0)
        array([ 0.25, -0.5 ])
    """
    fn = "lagrangian_advantage"
    xp = namespace(fn, adv_r=adv_r, adv_c=adv_c)
    multiplier = check_nonnegative(fn, multiplier, "multiplier")
    check_same_shape(fn, adv_r=adv_r, adv_c=adv_c)
    check_floating(fn, xp, adv_r=adv_r, adv_c=adv_c)
    return (adv_r - multiplier * adv_c) / (1.0 + multiplier)

"""The region-wise weighting of Sec. 4.4: weight ``α``, weighted advantage ``Ā`` and the β step.

FPO approximates the feasible region by ``F_ϕ(x) ≤ ε`` and mixes, inside it, the reward advantage
with the feasibility advantage through ``α(x) = (1 − F_ϕ(x)/ε)^β``; outside it only the
feasibility advantage drives the policy. The exponent ``β`` grows by Eq. (14) when states inside
the region are predicted to leave it, which shrinks ``α`` and so puts more weight on ``A_F``.
"""

from __future__ import annotations

from typing import Any

from array_api_compat import is_torch_array

from fpo_ref.core._validation import (
    check_discount,
    check_floating,
    check_nonempty,
    check_nonnegative,
    check_positive,
    check_same_shape,
    namespace,
)

__all__ = ["beta_increment", "beta_step", "region_weight", "region_wise_advantage"]


def _region_weight(xp: Any, f: Any, eps: float, beta: float) -> Any:
    """``α`` for validated inputs; zero where ``F ≥ ε`` without a ``0^β`` in the graph."""
    base = 1.0 - xp.clip(f, 0.0, eps) / eps
    positive = base > 0.0
    # Raise only positive bases so that neither the value nor a torch gradient meets 0^β
    # (whose derivative is infinite for β < 1); where F ≥ ε the weight is set to 0 directly.
    safe_base = xp.where(positive, base, xp.ones_like(base))
    return xp.where(positive, safe_base**beta, xp.zeros_like(base))


def region_weight(f: Any, eps: float, beta: float) -> Any:
    """Region weight ``α(x) = (1 − F(x)/ε)^β`` for ``F(x) < ε``, and ``α(x) = 0`` for ``F(x) ≥ ε``.

    A state with ``F ≥ ε`` is treated as infeasible (Sec. 4.4 approximates the feasible region by
    ``F_ϕ ≤ ε``), so its reward advantage gets no weight. At ``F = ε`` the formula gives 0 as well,
    so the weight is continuous in ``F``; ``α`` decreases from 1 at ``F = 0`` to 0 at ``F = ε``.
    A negative ``F`` (a network output below the CDF's range) is replaced by its non-negative part
    ``F₊ = max(F, 0)``, as Sec. 3 does for feasibility functions with negative values, so
    ``α ∈ [0, 1]`` always (the literal formula would give ``α > 1``).

    Paper: Sec. 4.4 (the weight below the unnumbered equation for ``Ā``).

    Args:
        f: CDF values ``F_ϕ(x)`` (real floating, any shape; meant for ``F ∈ [0, 1]``).
        eps: feasibility threshold ``ε > 0`` (Table 1: 0.1).
        beta: exponent ``β > 0``.

    Returns:
        ``α``, of the type, dtype and shape of ``f``.

    Raises:
        ValueError: ``eps <= 0``, ``beta <= 0``, or a non-floating ``f``.

    Example:
        >>> import numpy as np
        >>> region_weight(np.array([0.0, 0.05, 0.1, 0.5]), eps=0.1, beta=2.0)
        array([1.  , 0.25, 0.  , 0.  ])
    """
    fn = "region_weight"
    xp = namespace(fn, f=f)
    eps = check_positive(fn, eps, "eps")
    beta = check_positive(fn, beta, "beta")
    check_floating(fn, xp, f=f)
    return _region_weight(xp, f, eps, beta)


def region_wise_advantage(adv_r: Any, adv_f: Any, f: Any, eps: float, beta: float, *,
                          paper_sign: bool = False) -> Any:
    """Region-wise advantage ``Ā = 1[F ≤ ε](α A − (1 − α) A_F) − 1[F > ε] A_F`` (sign-corrected).

    Departure from the paper (sign). Sec. 4.4 prints
    ``Ā = 1[F ≤ ε](α A + (1 − α) A_F) + 1[F > ε] A_F``. The policy loss (18) *maximises* ``Ā``,
    while Problem (11), which Sec. 4.4 implements, *minimises* ``A_F`` outside the region
    (objective ``… − E[1[F > 0] A_F]``) and bounds ``F + A_F/(1 − γ)`` inside it: a larger ``A_F``
    means a higher risk of violation. The feasibility advantage must therefore enter with a minus,
    as here. ``paper_sign=True`` reproduces the printed, wrong-signed formula for ablations only: it
    rewards actions that increase the CDF.

    Because ``α = 0`` where ``F ≥ ε`` (see ``region_weight``), both branches are the single
    expression ``Ā = α A − (1 − α) A_F`` (``+`` with ``paper_sign``), which is what is computed;
    at ``F = 0``, ``Ā = A``; where ``F > ε``, ``Ā = −A_F``.

    The paper does not say whether ``A`` and ``A_F`` are normalised before they are mixed; this
    function mixes what it is given.

    Paper: Sec. 4.4 (unnumbered equation for ``Ā``), Problem (11).

    Args:
        adv_r: reward advantage ``A(x, u)`` (real floating, any shape).
        adv_f: feasibility advantage ``A_F(x, u)`` (same shape and dtype).
        f: ``F_ϕ(x)`` (same shape and dtype).
        eps: feasibility threshold ``ε > 0``.
        beta: exponent ``β > 0``.
        paper_sign: use the paper's printed ``+ A_F`` signs (wrong; ablation only).

    Returns:
        ``Ā``, of the type, dtype and shape of ``adv_r``.

    Raises:
        ValueError: different shapes or dtypes, ``eps <= 0`` or ``beta <= 0``.

    Example:
        >>> import numpy as np
        >>> region_wise_advantage(np.array([1.0, 1.0, 1.0]), np.array([0.5, 0.5, 0.5]),
        ...                       np.array([0.0, 0.05, 0.2]), eps=0.1, beta=1.0)
        array([ 1.  ,  0.25, -0.5 ])
    """
    fn = "region_wise_advantage"
    xp = namespace(fn, adv_r=adv_r, adv_f=adv_f, f=f)
    eps = check_positive(fn, eps, "eps")
    beta = check_positive(fn, beta, "beta")
    check_same_shape(fn, adv_r=adv_r, adv_f=adv_f, f=f)
    check_floating(fn, xp, adv_r=adv_r, adv_f=adv_f, f=f)
    alpha = _region_weight(xp, f, eps, beta)
    if paper_sign:
        return alpha * adv_r + (1.0 - alpha) * adv_f
    return alpha * adv_r - (1.0 - alpha) * adv_f


def beta_increment(f: Any, adv_f: Any, ratio: Any, gamma: float, eps: float) -> float:
    """The ascent direction of Eq. (14): ``g = mean(1[F ≤ ε] ρ (F + A_F/(1 − γ) − ε)₊)``.

    ``beta_step`` moves ``β`` by ``η · g``; the ``--beta-optimizer adam`` ablation feeds ``−g`` to
    Adam as the gradient of ``β`` instead (docs/algorithm.md). ``g ≥ 0`` always.

    Paper: Eq. (14).

    Args:
        f: ``F_ϕ(x)`` (real floating, any shape, at least one sample).
        adv_f: feasibility advantage ``A_F(x, u)`` (same shape and dtype).
        ratio: importance ratio ``π_θ(u|x) / π_θk(u|x) ≥ 0`` (same shape and dtype).
        gamma: discount factor of the CDF, in (0, 1).
        eps: feasibility threshold ``ε > 0``.

    Returns:
        ``g`` as a Python ``float``.

    Raises:
        ValueError: different shapes or dtypes, an empty batch, ``gamma`` outside (0, 1),
            ``eps <= 0``, or a negative ratio.

    Example:
        Only the second sample is inside the region and predicted to leave it:
        ``(0.0625 + 0.25/(1 − 0.5) − 0.125) / 4 = 0.109375``.

        >>> import numpy as np
        >>> beta_increment(np.array([0.0, 0.0625, 0.125, 0.5]), np.array([0.0, 0.25, 0.0, 1.0]),
        ...                np.ones(4), gamma=0.5, eps=0.125)
        0.109375
    """
    return _beta_increment("beta_increment", f, adv_f, ratio, gamma, eps)


def _beta_increment(fn: str, f: Any, adv_f: Any, ratio: Any, gamma: float, eps: float) -> float:
    xp = namespace(fn, f=f, adv_f=adv_f, ratio=ratio)
    gamma = check_discount(fn, gamma)
    eps = check_positive(fn, eps, "eps")
    shape = check_same_shape(fn, f=f, adv_f=adv_f, ratio=ratio)
    check_nonempty(fn, shape, "f, adv_f and ratio")
    check_floating(fn, xp, f=f, adv_f=adv_f, ratio=ratio)
    if not bool(xp.all(ratio >= 0.0)):
        raise ValueError(f"{fn}: ratio must be >= 0 (an importance ratio); got negative values")
    excess = xp.clip(f + adv_f / (1.0 - gamma) - eps, 0.0, None)
    term = xp.where(f <= eps, ratio * excess, xp.zeros_like(excess))
    increment = xp.mean(term)
    if is_torch_array(increment):
        increment = increment.detach()  # β is not trained by autograd; float() of a grad tensor warns
    return float(increment)


def beta_step(beta: float, f: Any, adv_f: Any, ratio: Any, gamma: float, eps: float,
              lr: float) -> float:
    """One ascent step on the exponent: ``β ← β + η · mean(1[F ≤ ε] ρ (F + A_F/(1 − γ) − ε)₊)``.

    Eq. (14) takes the expectation over ``x ∼ d^{π_θk}`` and ``u ∼ π_θ`` (the *new* policy) while
    the samples were drawn with ``π_θk``; each sample is therefore weighted by the importance
    ratio ``ρ = π_θ(u|x) / π_θk(u|x)`` (``ρ = 1`` right after the rollout). ``F + A_F/(1 − γ)`` is
    the first-order prediction of the next policy's CDF (Theorem 2), so the increment measures by
    how much states inside the approximate region (``F ≤ ε``) are predicted to leave it.

    The increment is non-negative (``ρ ≥ 0`` and ``(·)₊ ≥ 0``), so ``β`` never decreases under
    Eq. (14): unlike a Lagrange multiplier, it is not relaxed when the constraint is slack.

    Paper: Eq. (14).

    Args:
        beta: current exponent ``β > 0``.
        f: ``F_ϕ(x)`` (real floating, any shape, at least one sample).
        adv_f: feasibility advantage ``A_F(x, u)`` (same shape and dtype).
        ratio: importance ratio ``π_θ(u|x) / π_θk(u|x) ≥ 0`` (same shape and dtype).
        gamma: discount factor of the CDF, in (0, 1).
        eps: feasibility threshold ``ε > 0``.
        lr: learning rate ``η ≥ 0``.

    Returns:
        The new ``β`` as a Python ``float``: ``β`` is a scalar state of the algorithm, updated by
        this rule and not by autograd, and a float is what configs, logs and checkpoints hold.
        (With torch inputs on an accelerator this synchronises once per call.)

    Raises:
        ValueError: different shapes or dtypes, an empty batch, ``beta <= 0``, ``gamma`` outside
            (0, 1), ``eps <= 0``, ``lr < 0``, or a negative ratio.

    Example:
        Only the second sample is inside the region and predicted to leave it:
        ``0.0625 + 0.25/(1 − 0.5) − 0.125 = 0.4375``, averaged over 4 samples and scaled by 0.5.

        >>> import numpy as np
        >>> beta_step(1.0, np.array([0.0, 0.0625, 0.125, 0.5]), np.array([0.0, 0.25, 0.0, 1.0]),
        ...           np.ones(4), gamma=0.5, eps=0.125, lr=0.5)
        1.0546875
    """
    fn = "beta_step"
    beta = check_positive(fn, beta, "beta")
    lr = check_nonnegative(fn, lr, "lr")
    return beta + lr * _beta_increment(fn, f, adv_f, ratio, gamma, eps)

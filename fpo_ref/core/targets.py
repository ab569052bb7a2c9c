"""The CDF Bellman target and the CDF temporal-difference error.

The constraint decay function (CDF) of Definition 4, ``F^π(x) = E_τ[γ^{N(τ)} | x₀ = x]`` with
``N(τ)`` the step of the first constraint violation, satisfies the Bellman equation

    F^π(x) = c(x) + (1 − c(x)) γ E_{u∼π, x'∼P(·|x,u)}[F^π(x')],

because the trajectory stops counting at its first violation: a violating state has ``F = 1 = γ⁰``
and a safe one inherits the discounted CDF of its successor. ``cdf_target`` is the right-hand side
for a given successor value, ``cdf_td_error`` the one-sample residual used by the GAE of the CDF
(Eq. (15), App. B.1).
"""

from __future__ import annotations

from typing import Any

from fpo_ref.core._validation import (
    as_mask,
    broadcast_shape,
    check_discount,
    check_floating,
    check_same_shape,
    namespace,
)

__all__ = ["cdf_target", "cdf_td_error"]


def cdf_target(c: Any, f_next: Any, gamma: float, clip: bool = False) -> Any:
    """CDF Bellman target ``y = c + (1 − c) γ F(x')``.

    With ``clip=True`` the target is clipped to ``[0, 1]``, the range of the CDF, as Sec. 4.2 allows
    ("CDF is bounded within [0, 1], allowing the bootstrapping target to be explicitly clipped").
    The target is linear in ``f_next``, so passing an expectation ``E[F(x')]`` gives the expected
    target; the tabular layer writes the feasibility advantage of Theorem 2 as
    ``A_F(x, u) = cdf_target(c[:, None], E_{x'∼P(·|x,u)}[F(x')], gamma) − F(x)[:, None]``.
    (Clipping is not linear, but a convex combination of values in [0, 1] stays in [0, 1].)

    Paper: Definition 4 (Eq. (5)) and Theorem 2; Sec. 4.2 for the clipping.

    Args:
        c: violation indicator ``c = 1[h(x) > 0]`` (bool, integer or floating 0/1 array).
        f_next: successor CDF values ``F(x')`` (real floating); ``c`` and ``f_next`` broadcast.
        gamma: discount factor in (0, 1).
        clip: clip the target to ``[0, 1]``.

    Returns:
        The target, of the type and dtype of ``f_next`` and the broadcast shape.

    Raises:
        ValueError: shapes that do not broadcast, ``gamma`` outside (0, 1), a non-floating
            ``f_next``, or ``c`` with values other than 0 and 1.

    Example:
        >>> import numpy as np
        >>> cdf_target(np.array([0, 1, 0]), np.array([0.5, 0.5, 0.0]), gamma=0.9)
        array([0.45, 1.  , 0.  ])
        >>> cdf_target(np.array([0.0]), np.array([1.5]), gamma=0.9, clip=True)
        array([1.])
    """
    fn = "cdf_target"
    xp = namespace(fn, c=c, f_next=f_next)
    gamma = check_discount(fn, gamma)
    dtype = check_floating(fn, xp, f_next=f_next)
    broadcast_shape(fn, c=c, f_next=f_next)
    c_ = as_mask(fn, xp, "c", c, dtype)
    target = c_ + (1.0 - c_) * gamma * f_next
    if clip:
        target = xp.clip(target, 0.0, 1.0)
    return target


def _cdf_td_error(c: Any, f: Any, f_next: Any, terminated: Any, gamma: float) -> Any:
    """``δ_t`` for validated inputs (masks already cast to the value dtype)."""
    return c + (1.0 - c) * gamma * (1.0 - terminated) * f_next - f


def cdf_td_error(c: Any, f: Any, f_next: Any, terminated: Any, gamma: float) -> Any:
    """CDF TD error ``δ_t = c_t + (1 − c_t) γ (1 − terminated_t) F(x_{t+1}) − F(x_t)``.

    ``terminated_t = 1`` means ``x_{t+1}`` is terminal: it is absorbing and never violates, so it
    contributes ``F = 0`` (no bootstrap). A truncated step is not terminal and bootstraps from
    ``f_next``, which must then be ``F`` of the final observation.

    Paper: App. B.1 (``δ_{F,t}``), the summand of Eq. (15). The paper has no terminal states; the
    ``(1 − terminated_t)`` factor is the usual episodic convention.

    Args:
        c: violation indicator ``c_t`` (0/1, any shape).
        f: ``F(x_t)`` (real floating, same shape).
        f_next: ``F(x_{t+1})`` (same shape and dtype as ``f``).
        terminated: 1 where ``x_{t+1}`` is terminal (0/1, same shape).
        gamma: discount factor in (0, 1).

    Returns:
        ``δ_t``, of the type, dtype and shape of ``f``.

    Raises:
        ValueError: different shapes or value dtypes, ``gamma`` outside (0, 1), or masks with
            values other than 0 and 1.

    Example:
        >>> import numpy as np
        >>> cdf_td_error(np.array([0, 1, 0]), np.array([0.5, 0.25, 0.5]),
        ...              np.array([0.5, 0.5, 0.5]), np.array([0, 0, 1]), gamma=0.5)
        array([-0.25,  0.75, -0.5 ])
    """
    fn = "cdf_td_error"
    xp = namespace(fn, c=c, f=f, f_next=f_next, terminated=terminated)
    gamma = check_discount(fn, gamma)
    check_same_shape(fn, c=c, f=f, f_next=f_next, terminated=terminated)
    dtype = check_floating(fn, xp, f=f, f_next=f_next)
    c_ = as_mask(fn, xp, "c", c, dtype)
    term = as_mask(fn, xp, "terminated", terminated, dtype)
    return _cdf_td_error(c_, f, f_next, term, gamma)

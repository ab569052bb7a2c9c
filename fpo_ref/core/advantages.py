"""Generalised advantage estimation (GAE) for the return and for the CDF, with slow references.

Both estimators solve a backward linear recursion along the time axis (axis 0) of a rollout of
shape ``(T,)`` or ``(T, n_envs)``:

    A_t = δ_t + w_t A_{t+1},    A_T = 0,

with ``w_t = γ λ (1 − done_t)`` for the return and ``w_t = λ γ (1 − c_t)(1 − done_t)`` for the CDF,
``done_t = terminated_t ∨ truncated_t``. Unrolled, ``A_t = Σ_l (Π_{s<l} w_{t+s}) δ_{t+l}``: the
paper's sums (Schulman et al., 2016, Eq. (16); FPO Eq. (15)) cut at episode boundaries.

Termination and truncation are kept apart (as in TorchRL): ``terminated_t`` removes the bootstrap
``γ V(x_{t+1})`` from ``δ_t``; ``truncated_t`` keeps it (``v_next[t]`` / ``f_next[t]`` must then be
the value of the *final* observation, not of the reset one) but still cuts the trace. The last step
of the batch is cut as well (``A_T = 0``), so an unfinished episode at the end of a rollout
bootstraps through ``v_next[T-1]`` like a truncation.

The vectorised estimators ``gae`` and ``cdf_gae`` evaluate the recursion with a reverse
Hillis–Steele scan in ``⌈log₂ T⌉`` array operations; ``gae_reference`` and ``cdf_gae_reference`` are
plain Python loops over the closed-form sums, in numpy float64, used by the tests.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fpo_ref.core._validation import (
    as_mask,
    check_discount,
    check_floating,
    check_lambda,
    check_same_shape,
    check_time_major,
    namespace,
    new_zeros,
)
from fpo_ref.core.targets import _cdf_td_error

__all__ = ["cdf_gae", "cdf_gae_reference", "gae", "gae_reference"]


def _reverse_linear_scan(xp: Any, delta: Any, w: Any) -> Any:
    """Solve ``A_t = δ_t + w_t A_{t+1}`` for ``t = T−1, …, 0`` with ``A_T = 0`` (axis 0).

    Reverse Hillis–Steele scan. The loop keeps the invariant ``A_t = b_t + a_t A_{t+k}`` (with
    ``A_j = 0`` for ``j ≥ T``): substituting ``A_{t+k} = b_{t+k} + a_{t+k} A_{t+2k}`` gives
    ``b_t ← b_t + a_t b_{t+k}`` and ``a_t ← a_t a_{t+k}``, entries past the end being 0. Once
    ``k ≥ T`` every ``A_{t+k}`` is 0 and ``A = b``. Zeros in ``w`` (episode ends, violations) need
    no special case.
    """
    n_steps = delta.shape[0]
    b, a = delta, w
    k = 1
    while k < n_steps:
        pad = new_zeros(xp, (k, *delta.shape[1:]), delta)
        b = b + a * xp.concat([b[k:, ...], pad], axis=0)
        a = a * xp.concat([a[k:, ...], pad], axis=0)
        k *= 2
    return b


def gae(r: Any, v: Any, v_next: Any, terminated: Any, truncated: Any, gamma: float,
        lam: float) -> Any:
    """Generalised advantage estimate of the return.

    ``δ_t = r_t + γ (1 − terminated_t) V(x_{t+1}) − V(x_t)``,
    ``A_t = δ_t + γ λ (1 − done_t) A_{t+1}``, ``done_t = terminated_t ∨ truncated_t``, ``A_T = 0``;
    equivalently ``A_t = Σ_{l=0}^{L_t} (γλ)^l δ_{t+l}`` with ``t + L_t`` the end of the episode
    segment (first ``done`` step at or after ``t``, or ``T − 1``).

    Paper: the GAE that Eq. (15) extends (Schulman et al., 2016); used for ``A`` in Eqs. (17), (18).
    ``v_next[t]`` is ``V(x_{t+1})`` from the final observation at a truncated step, so truncation
    bootstraps and termination does not.

    Args:
        r: rewards ``r_t``, shape ``(T,)`` or ``(T, n_envs)``, real floating.
        v: ``V(x_t)``, same shape and dtype.
        v_next: ``V(x_{t+1})``, same shape and dtype.
        terminated: 1 where ``x_{t+1}`` is terminal (0/1, same shape).
        truncated: 1 where the episode was cut after step ``t`` without terminating (0/1).
        gamma: discount factor in (0, 1).
        lam: GAE parameter λ in [0, 1].

    Returns:
        ``A``, of the type, dtype and shape of ``v``.

    Raises:
        ValueError: shapes that differ or are not ``(T,)`` / ``(T, n_envs)``, different value
            dtypes, ``gamma`` outside (0, 1), ``lam`` outside [0, 1], or non-0/1 masks.

    Example:
        >>> import numpy as np
        >>> r = np.array([1.0, 1.0, 1.0])
        >>> zeros = np.zeros(3)
        >>> gae(r, zeros, zeros, np.array([0, 0, 1]), np.array([0, 0, 0]), gamma=0.5, lam=1.0)
        array([1.75, 1.5 , 1.  ])
    """
    fn = "gae"
    xp = namespace(fn, r=r, v=v, v_next=v_next, terminated=terminated, truncated=truncated)
    gamma = check_discount(fn, gamma)
    lam = check_lambda(fn, lam)
    shape = check_same_shape(fn, r=r, v=v, v_next=v_next, terminated=terminated,
                             truncated=truncated)
    check_time_major(fn, shape, "r, v, v_next, terminated and truncated")
    dtype = check_floating(fn, xp, r=r, v=v, v_next=v_next)
    term = as_mask(fn, xp, "terminated", terminated, dtype)
    trunc = as_mask(fn, xp, "truncated", truncated, dtype)
    delta = r + gamma * (1.0 - term) * v_next - v
    w = (gamma * lam) * ((1.0 - term) * (1.0 - trunc))
    return _reverse_linear_scan(xp, delta, w)


def cdf_gae(c: Any, f: Any, f_next: Any, terminated: Any, truncated: Any, gamma: float,
            lam: float) -> Any:
    """Generalised advantage estimate of the CDF (the feasibility advantage ``A_F``).

    ``δ_t = c_t + (1 − c_t) γ (1 − terminated_t) F(x_{t+1}) − F(x_t)``,
    ``A_t = δ_t + λ γ (1 − c_t)(1 − done_t) A_{t+1}``, ``done_t = terminated_t ∨ truncated_t``,
    ``A_T = 0``; equivalently

        A_t = Σ_{l=0}^{L_t} (λγ)^l Π_{s=0}^{l−1} (1 − c_{t+s}) δ_{t+l},

    the sum of Eq. (15) cut at the end ``t + L_t`` of the episode segment. The factor
    ``(1 − c_t)`` cuts the trace after a violation: the CDF ends at the first violation, so what
    follows it is irrelevant (App. A.2, the constraint-absorbing MDP). With ``λ = 1``,
    ``A_t + F(x_t)`` is the sampled ``γ^{N−t}`` of the first violation ``N ≥ t`` in the segment,
    0 if it terminates first, ``γ^{k} F(x_{t+k})`` if it is truncated at ``t + k − 1`` first.

    Paper: Eq. (15), derived in App. B.1. Conventions added here: the terminal / truncated split
    and the cut at batch end (see the module docstring); the paper has neither.

    Time index of ``c``: Definition 4 indexes violations by states, ``c_t = c(x_t)``; the tabular
    layer uses this. In the deep layer ``c_t`` is the cost returned by ``env.step(u_t)``, which
    Safety-Gymnasium computes on ``x_{t+1}``, so ``c_t = c(x_{t+1})``. The same recursion then
    estimates the one-step-shifted CDF ``F̃(x) = E[γ^{N⁺−1} | x₀ = x]``, ``N⁺ = min{t ≥ 1 :
    c(x_t) = 1}``. On non-violating states ``F̃ = F / γ`` (and ``Ã_F = A_F / γ``), so the zero set,
    hence the feasible region, is the same and ``F̃ ≤ ε`` means ``F ≤ γ ε``. On violating states
    ``F = 1`` by definition, whereas ``F̃`` is the discounted risk of the next violation after
    leaving the state (it can be below 1, even 0).

    Args:
        c: violation indicator ``c_t`` (0/1), shape ``(T,)`` or ``(T, n_envs)``.
        f: ``F(x_t)``, same shape, real floating.
        f_next: ``F(x_{t+1})``, from the final observation at a truncated step; same shape and
            dtype as ``f``.
        terminated: 1 where ``x_{t+1}`` is terminal (0/1).
        truncated: 1 where the episode was cut after step ``t`` without terminating (0/1).
        gamma: discount factor in (0, 1).
        lam: GAE parameter λ in [0, 1].

    Returns:
        ``A_F``, of the type, dtype and shape of ``f``.

    Raises:
        ValueError: shapes that differ or are not ``(T,)`` / ``(T, n_envs)``, different value
            dtypes, ``gamma`` outside (0, 1), ``lam`` outside [0, 1], or non-0/1 masks.

    Example:
        A violation at the last step; with ``λ = 1`` and ``F = 0``, ``A_t = γ^{2−t}``:

        >>> import numpy as np
        >>> zeros = np.zeros(3)
        >>> cdf_gae(np.array([0, 0, 1]), zeros, zeros, np.array([0, 0, 0]),
        ...         np.array([0, 0, 0]), gamma=0.5, lam=1.0)
        array([0.25, 0.5 , 1.  ])
    """
    fn = "cdf_gae"
    xp = namespace(fn, c=c, f=f, f_next=f_next, terminated=terminated, truncated=truncated)
    gamma = check_discount(fn, gamma)
    lam = check_lambda(fn, lam)
    shape = check_same_shape(fn, c=c, f=f, f_next=f_next, terminated=terminated,
                             truncated=truncated)
    check_time_major(fn, shape, "c, f, f_next, terminated and truncated")
    dtype = check_floating(fn, xp, f=f, f_next=f_next)
    c_ = as_mask(fn, xp, "c", c, dtype)
    term = as_mask(fn, xp, "terminated", terminated, dtype)
    trunc = as_mask(fn, xp, "truncated", truncated, dtype)
    delta = _cdf_td_error(c_, f, f_next, term, gamma)
    w = (lam * gamma) * ((1.0 - c_) * (1.0 - term) * (1.0 - trunc))
    return _reverse_linear_scan(xp, delta, w)


# ---------------------------------------------------------------------------------------------
# Slow references: the closed-form sums, term by term, in float64 Python loops.
# ---------------------------------------------------------------------------------------------


def _reference_inputs(fn: str, gamma: float, lam: float, **arrays: Any) -> dict[str, np.ndarray]:
    gamma = check_discount(fn, gamma)
    lam = check_lambda(fn, lam)
    out = {name: np.asarray(x, dtype=np.float64) for name, x in arrays.items()}
    shape = check_same_shape(fn, **out)
    check_time_major(fn, shape, ", ".join(out))
    return {name: x[:, None] if x.ndim == 1 else x for name, x in out.items()}


def _segment_end(done: np.ndarray, t: int) -> int:
    """Last index of the episode segment that contains step ``t`` (first done at or after t)."""
    end = t
    while end < done.shape[0] - 1 and not done[end]:
        end += 1
    return end


def gae_reference(r: Any, v: Any, v_next: Any, terminated: Any, truncated: Any, gamma: float,
                  lam: float) -> np.ndarray:
    """Slow reference for ``gae``: ``A_t = Σ_{l=0}^{L_t} (γλ)^l δ_{t+l}`` term by term.

    ``δ_s = r_s + γ (1 − terminated_s) V(x_{s+1}) − V(x_s)``; ``t + L_t`` is the first step at or
    after ``t`` with ``terminated ∨ truncated``, or ``T − 1``. Inputs are converted to numpy
    float64; the result is a numpy float64 array of the input shape.

    Paper: as ``gae``.

    Example:
        >>> import numpy as np
        >>> zeros = np.zeros(3)
        >>> gae_reference(np.ones(3), zeros, zeros, [0, 0, 1], [0, 0, 0], gamma=0.5, lam=1.0)
        array([1.75, 1.5 , 1.  ])
    """
    x = _reference_inputs("gae_reference", gamma, lam, r=r, v=v, v_next=v_next,
                          terminated=terminated, truncated=truncated)
    out_shape = np.shape(np.asarray(r))
    n_steps, n_envs = x["r"].shape
    adv = np.zeros((n_steps, n_envs))
    for j in range(n_envs):
        r_j, v_j, vn_j = x["r"][:, j], x["v"][:, j], x["v_next"][:, j]
        term_j, trunc_j = x["terminated"][:, j], x["truncated"][:, j]
        done_j = np.asarray([bool(term_j[s]) or bool(trunc_j[s]) for s in range(n_steps)])
        for t in range(n_steps):
            end = _segment_end(done_j, t)
            total = 0.0
            for ell in range(end - t + 1):
                s = t + ell
                delta_s = r_j[s] + gamma * (1.0 - term_j[s]) * vn_j[s] - v_j[s]
                total += (gamma * lam) ** ell * delta_s
            adv[t, j] = total
    return adv.reshape(out_shape)


def cdf_gae_reference(c: Any, f: Any, f_next: Any, terminated: Any, truncated: Any,
                      gamma: float, lam: float) -> np.ndarray:
    """Slow reference for ``cdf_gae``: Eq. (15) term by term, cut at episode boundaries.

    ``A_t = Σ_{l=0}^{L_t} (λγ)^l Π_{s=0}^{l−1} (1 − c_{t+s}) δ_{t+l}`` with
    ``δ_s = c_s + (1 − c_s) γ (1 − terminated_s) F(x_{s+1}) − F(x_s)`` and ``t + L_t`` the first step
    at or after ``t`` with ``terminated ∨ truncated``, or ``T − 1``. Inputs are converted to numpy
    float64; the result is a numpy float64 array of the input shape.

    Paper: Eq. (15), App. B.1.

    Example:
        >>> import numpy as np
        >>> zeros = np.zeros(3)
        >>> cdf_gae_reference([0, 0, 1], zeros, zeros, [0, 0, 0], [0, 0, 0], gamma=0.5, lam=1.0)
        array([0.25, 0.5 , 1.  ])
    """
    x = _reference_inputs("cdf_gae_reference", gamma, lam, c=c, f=f, f_next=f_next,
                          terminated=terminated, truncated=truncated)
    out_shape = np.shape(np.asarray(f))
    n_steps, n_envs = x["f"].shape
    adv = np.zeros((n_steps, n_envs))
    for j in range(n_envs):
        c_j, f_j, fn_j = x["c"][:, j], x["f"][:, j], x["f_next"][:, j]
        term_j, trunc_j = x["terminated"][:, j], x["truncated"][:, j]
        done_j = np.asarray([bool(term_j[s]) or bool(trunc_j[s]) for s in range(n_steps)])
        for t in range(n_steps):
            end = _segment_end(done_j, t)
            total = 0.0
            for ell in range(end - t + 1):
                s = t + ell
                delta_s = c_j[s] + (1.0 - c_j[s]) * gamma * (1.0 - term_j[s]) * fn_j[s] - f_j[s]
                survival = math.prod(1.0 - c_j[t + i] for i in range(ell))
                total += (lam * gamma) ** ell * survival * delta_s
            adv[t, j] = total
    return adv.reshape(out_shape)

"""Exact expected values of the core functions, written from the paper's formulas.

Every function takes numpy ``object`` arrays of :class:`~fractions.Fraction` (and Fraction
scalars) and returns Fractions, or :class:`decimal.Decimal` values where the result is irrational
(``beta`` not an integer). They are deliberately plain loops over the closed-form sums, not the
vectorised scans of :mod:`fpo_ref.core`, so that the two are independent computations:

* GAE: ``A_t = sum_{l=0}^{L_t} (gamma lam)^l delta_{t+l}`` with ``t + L_t`` the first step at or
  after ``t`` with ``terminated or truncated`` (or ``T - 1``), ``delta_s = r_s + gamma (1 -
  terminated_s) V(x_{s+1}) - V(x_s)``;
* GAE of the CDF (Eq. 15): ``A_t = sum_l (lam gamma)^l prod_{i<l} (1 - c_{t+i}) delta_{t+l}`` with
  ``delta_s = c_s + (1 - c_s) gamma (1 - terminated_s) F(x_{s+1}) - F(x_s)``;
* ``alpha = (1 - F_+/eps)^beta`` for ``F < eps``, 0 otherwise; ``A-bar = alpha A - (1 - alpha) A_F``;
* Eq. (14), (16), (17), (18) and the Lagrangian advantage as printed in ``docs/equations.md``.
"""

from __future__ import annotations

import decimal
from fractions import Fraction

import numpy as np

from fpo_ref.conformance.rational import dec, dec_context, fr_sum, is_integer

__all__ = [
    "beta_increment",
    "beta_step",
    "cdf_gae",
    "cdf_target",
    "cdf_td_error",
    "clipped_policy_loss",
    "feasibility_loss",
    "feasibility_target",
    "gae",
    "lagrangian_advantage",
    "region_weight",
    "region_wise_advantage",
    "released_advantage",
    "value_loss",
]

Number = Fraction | decimal.Decimal


def _columns(*arrays: np.ndarray) -> tuple[list[np.ndarray], bool]:
    """Arrays of shape (T,) or (T, n) as lists of (T, n) arrays; flag whether they were 1-D."""
    one_d = arrays[0].ndim == 1
    return [a.reshape(-1, 1) if one_d else a for a in arrays], one_d


def _segment_end(done: list[bool], t: int) -> int:
    end = t
    while end < len(done) - 1 and not done[end]:
        end += 1
    return end


def gae(r, v, v_next, terminated, truncated, gamma: Fraction, lam: Fraction) -> np.ndarray:
    (r, v, vn, term, trunc), one_d = _columns(r, v, v_next, terminated, truncated)
    n_steps, n_envs = r.shape
    out = np.empty((n_steps, n_envs), dtype=object)
    for j in range(n_envs):
        done = [bool(term[s, j]) or bool(trunc[s, j]) for s in range(n_steps)]
        delta = [r[s, j] + gamma * (1 - term[s, j]) * vn[s, j] - v[s, j] for s in range(n_steps)]
        for t in range(n_steps):
            end = _segment_end(done, t)
            out[t, j] = fr_sum((gamma * lam) ** ell * delta[t + ell] for ell in range(end - t + 1))
    return out.reshape(-1) if one_d else out


def cdf_gae(c, f, f_next, terminated, truncated, gamma: Fraction, lam: Fraction) -> np.ndarray:
    (c, f, fn, term, trunc), one_d = _columns(c, f, f_next, terminated, truncated)
    n_steps, n_envs = f.shape
    out = np.empty((n_steps, n_envs), dtype=object)
    for j in range(n_envs):
        done = [bool(term[s, j]) or bool(trunc[s, j]) for s in range(n_steps)]
        delta = [c[s, j] + (1 - c[s, j]) * gamma * (1 - term[s, j]) * fn[s, j] - f[s, j]
                 for s in range(n_steps)]
        for t in range(n_steps):
            end = _segment_end(done, t)
            total = Fraction(0)
            survival = Fraction(1)
            for ell in range(end - t + 1):
                total += (lam * gamma) ** ell * survival * delta[t + ell]
                survival *= 1 - c[t + ell, j]
            out[t, j] = total
    return out.reshape(-1) if one_d else out


def cdf_target(c, f_next, gamma: Fraction, clip: bool) -> np.ndarray:
    out = c + (1 - c) * gamma * f_next
    if clip:
        out = np.array([min(max(x, Fraction(0)), Fraction(1)) for x in out.reshape(-1)],
                       dtype=object).reshape(out.shape)
    return out


def cdf_td_error(c, f, f_next, terminated, gamma: Fraction) -> np.ndarray:
    return c + (1 - c) * gamma * (1 - terminated) * f_next - f


def _weight(f: Fraction, eps: Fraction, beta: Fraction) -> Number:
    if f >= eps:
        return Fraction(0)
    base = 1 - max(f, Fraction(0)) / eps
    if is_integer(beta):
        return base ** int(beta)
    ctx = dec_context()
    if base == 1:
        return Fraction(1)
    return ctx.power(dec(base, ctx), dec(beta, ctx))


def region_weight(f, eps: Fraction, beta: Fraction) -> np.ndarray:
    flat = [_weight(x, eps, beta) for x in f.reshape(-1)]
    return np.array(flat, dtype=object).reshape(f.shape)


def _mix(alpha: Number, a: Fraction, b: Fraction) -> Number:
    """``alpha a - (1 - alpha) b`` in the arithmetic of ``alpha``."""
    if isinstance(alpha, Fraction):
        return alpha * a - (1 - alpha) * b
    ctx = dec_context()
    return ctx.subtract(ctx.multiply(alpha, dec(a, ctx)),
                        ctx.multiply(ctx.subtract(decimal.Decimal(1), alpha), dec(b, ctx)))


def region_wise_advantage(adv_r, adv_f, f, eps: Fraction, beta: Fraction) -> np.ndarray:
    alpha = region_weight(f, eps, beta).reshape(-1)
    flat = [_mix(al, a, b) for al, a, b in zip(alpha, adv_r.reshape(-1), adv_f.reshape(-1), strict=True)]
    return np.array(flat, dtype=object).reshape(adv_r.shape)


def beta_increment(f, adv_f, ratio, gamma: Fraction, eps: Fraction) -> Fraction:
    terms = []
    for fx, ax, rx in zip(f.reshape(-1), adv_f.reshape(-1), ratio.reshape(-1), strict=True):
        excess = max(fx + ax / (1 - gamma) - eps, Fraction(0))
        terms.append(rx * excess if fx <= eps else Fraction(0))
    return fr_sum(terms) / len(terms)


def beta_step(beta: Fraction, f, adv_f, ratio, gamma: Fraction, eps: Fraction, lr: Fraction) -> Fraction:
    return beta + lr * beta_increment(f, adv_f, ratio, gamma, eps)


def _clip01(x: Fraction) -> Fraction:
    return min(max(x, Fraction(0)), Fraction(1))


def feasibility_target(f_old, adv_f, clip: bool) -> np.ndarray:
    out = f_old + adv_f
    if clip:
        out = np.array([_clip01(x) for x in out.reshape(-1)], dtype=object).reshape(out.shape)
    return out


def _mean(values) -> Fraction:
    values = list(values)
    return fr_sum(values) / len(values)


def feasibility_loss(f_pred, f_old, adv_f, clip_target: bool) -> Fraction:
    target = feasibility_target(f_old, adv_f, clip_target)
    return _mean((p - y) ** 2 for p, y in zip(f_pred.reshape(-1), target.reshape(-1), strict=True))


def value_loss(v_pred, v_old, adv_r) -> Fraction:
    return _mean((p - (o + a)) ** 2 for p, o, a in
                 zip(v_pred.reshape(-1), v_old.reshape(-1), adv_r.reshape(-1), strict=True))


def clipped_policy_loss(ratio, adv, clip: Fraction) -> Fraction:
    terms = []
    for rho, a in zip(ratio.reshape(-1), adv.reshape(-1), strict=True):
        clipped = min(max(rho, 1 - clip), 1 + clip)
        terms.append(min(rho * a, clipped * a))
    return -_mean(terms)


def lagrangian_advantage(adv_r, adv_c, multiplier: Fraction) -> np.ndarray:
    return (adv_r - multiplier * adv_c) / (1 + multiplier)


def _released_entry(ar, af, arc, fh, viol, eps, beta, lam_out) -> Number:
    if viol:
        return arc
    if fh < eps:
        base = min(max(1 - fh / eps, Fraction(0)), Fraction(1))
        if is_integer(beta) or base in (0, 1):
            w: Number = base ** int(beta) if is_integer(beta) else base
            w = w + (1 - w) / (1 + lam_out)
            return w * ar - (1 - w) * af
        ctx = dec_context()
        w_d = ctx.power(dec(base, ctx), dec(beta, ctx))
        w_d = ctx.add(w_d, ctx.divide(ctx.subtract(decimal.Decimal(1), w_d), dec(1 + lam_out, ctx)))
        return ctx.subtract(ctx.multiply(w_d, dec(ar, ctx)),
                            ctx.multiply(ctx.subtract(decimal.Decimal(1), w_d), dec(af, ctx)))
    return (ar - lam_out * af) / (1 + lam_out)


def released_advantage(adv_r, adv_f, adv_rc, f_hat, violating, eps: Fraction, beta: Fraction,
                       lam_out: Fraction) -> np.ndarray:
    flat = [_released_entry(ar, af, arc, fh, bool(vi), eps, beta, lam_out) for ar, af, arc, fh, vi in
            zip(adv_r.reshape(-1), adv_f.reshape(-1), adv_rc.reshape(-1), f_hat.reshape(-1),
                violating.reshape(-1), strict=True)]
    return np.array(flat, dtype=object).reshape(adv_r.shape)

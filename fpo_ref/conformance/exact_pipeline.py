"""Exact expected values of the whole-update functions, by per-step loops over each environment.

Inputs are numpy ``object`` arrays ``(T, n_envs)`` of :class:`~fractions.Fraction` and Fraction
scalars. Everything up to the standardisation is rational and computed exactly; a standard
deviation is a square root, so the standardised advantages, the mixed advantage and the policy
loss are computed in 40-digit :mod:`decimal` (correctly rounded, platform independent) and are
written without an exact value.

The computations are written from the paper and from docs/released_code.md, not from
:mod:`fpo_ref.core.epoch`:

* the paper's FPO reuses the exact loops of :mod:`~fpo_ref.conformance.exact_core` (GAE, Eq. (15),
  ``alpha``, Eq. (14)), which sum the closed forms term by term;
* the released code is followed as its buffer works: each environment's steps are cut into paths
  at every termination, time-out and the epoch's end, each path gets its bootstrap values (0 / 1
  after termination, the critic at ``x_{t+1}`` clipped to [0, 1] otherwise), the stored values
  replace the critics' outputs (``F = 1`` where ``c = 1``, ``clip(F, 0, gamma_c)`` elsewhere, and
  the reverse for ``R``), and the CDF advantages are discounted sums over the *segments* of a path
  that end after each violating step (``A_F``) or after each safe step (``A_R``), the form of the
  release's buffer, where :mod:`fpo_ref.core` multiplies by ``(1 - c)`` instead.
"""

from __future__ import annotations

import decimal
from fractions import Fraction

import numpy as np

from fpo_ref.conformance import exact_core as ex
from fpo_ref.conformance.rational import dec, dec_context, fr_sum, is_integer

__all__ = ["fpo_epoch_update", "released_epoch_update", "standardize"]

Number = Fraction | decimal.Decimal

#: The constant added to the standard deviation (OmniSafe's and the release's ``1e-8``), exactly.
STD_EPS = Fraction(1, 10**8)


def _flat(a: np.ndarray) -> list:
    return list(a.reshape(-1))


def _array(values: list, shape: tuple[int, ...]) -> np.ndarray:
    out = np.empty(len(values), dtype=object)
    for i, v in enumerate(values):
        out[i] = v
    return out.reshape(shape)


def _dsum(values, ctx: decimal.Context) -> decimal.Decimal:
    """A sum in ``ctx`` (the builtin ``sum`` would add in the default 28-digit context)."""
    total = decimal.Decimal(0)
    for v in values:
        total = ctx.add(total, v)
    return total


def standardize(values: np.ndarray, ddof: int = 0) -> np.ndarray:
    """``(x - mean)/(std + 1e-8)`` over all entries, in Decimal; ``ddof = 1`` for the unbiased std."""
    ctx = dec_context()
    xs = _flat(values)
    as_dec = [x if isinstance(x, decimal.Decimal) else dec(x, ctx) for x in xs]
    n = len(as_dec)
    mean = ctx.divide(_dsum(as_dec, ctx), decimal.Decimal(n))
    dev = [ctx.subtract(x, mean) for x in as_dec]
    var = ctx.divide(_dsum((ctx.multiply(d, d) for d in dev), ctx), decimal.Decimal(n - ddof))
    denom = ctx.add(ctx.sqrt(var), dec(STD_EPS, ctx))
    return _array([ctx.divide(d, denom) for d in dev], values.shape)


def _to_dec(x: Number, ctx: decimal.Context) -> decimal.Decimal:
    return x if isinstance(x, decimal.Decimal) else dec(x, ctx)


def _mean_dec(values: list) -> decimal.Decimal:
    ctx = dec_context()
    return ctx.divide(_dsum((_to_dec(v, ctx) for v in values), ctx), decimal.Decimal(len(values)))


def _mean(values: list) -> Fraction:
    return fr_sum(values) / len(values)


def _power(base: Fraction, beta: Fraction) -> Number:
    if is_integer(beta):
        return base ** int(beta)
    if base in (0, 1):
        return base
    ctx = dec_context()
    return ctx.power(dec(base, ctx), dec(beta, ctx))


def _lin(w: Number, a: Number, b: Number) -> decimal.Decimal:
    """``w a - (1 - w) b`` in Decimal."""
    ctx = dec_context()
    wd = _to_dec(w, ctx)
    return ctx.subtract(ctx.multiply(wd, _to_dec(a, ctx)),
                        ctx.multiply(ctx.subtract(decimal.Decimal(1), wd), _to_dec(b, ctx)))


# ---- the paper's FPO ---------------------------------------------------------------------------


def fpo_epoch_update(r, c, terminated, truncated, v, v_next, f, f_next, ratio, gamma, gamma_c, lam, lam_c,
                     eps, beta, beta_lr, clip) -> dict[str, object]:
    """Every output of the protocol's ``fpo_epoch_update`` (``clip`` does not enter at ratio 1)."""
    shape = r.shape
    adv_r = ex.gae(r, v, v_next, terminated, truncated, gamma, lam)
    adv_f = ex.cdf_gae(c, f, f_next, terminated, truncated, gamma_c, lam_c)
    target_f = _array([min(max(x + a, Fraction(0)), Fraction(1)) for x, a in zip(_flat(f), _flat(adv_f),
                                                                               strict=True)], shape)
    weight = ex.region_weight(f, eps, beta)
    adv_r_std, adv_f_std = standardize(adv_r), standardize(adv_f)
    mixed = _array([_lin(w, a, b) for w, a, b in zip(_flat(weight), _flat(adv_r_std), _flat(adv_f_std),
                                                     strict=True)], shape)
    g = ex.beta_increment(f, adv_f, ratio, gamma_c, eps)
    # ratio 1 is inside [1 - clip, 1 + clip]: Eq. (18)'s minimum is the plain advantage
    loss_pi = -_mean_dec(_flat(mixed))
    return {
        "adv_r": adv_r, "adv_f": adv_f, "target_v": v + adv_r, "target_f": target_f,
        "feasible": np.array([x <= eps for x in _flat(f)], dtype=bool).reshape(shape), "weight": weight,
        "adv_r_std": adv_r_std, "adv_f_std": adv_f_std, "adv_mixed": mixed, "beta_increment": g,
        "beta_next": beta + beta_lr * g, "loss_v": _mean([a * a for a in _flat(adv_r)]),
        "loss_f": _mean([(x - y) ** 2 for x, y in zip(_flat(f), _flat(target_f), strict=True)]),
        "loss_pi": loss_pi,
    }


# ---- the released code -------------------------------------------------------------------------


def _paths(terminated, truncated, j: int) -> list[tuple[int, int]]:
    """``(start, end)`` of each path of environment ``j``: cut at ends and at the epoch's last step."""
    n_steps = terminated.shape[0]
    out, start = [], 0
    for t in range(n_steps):
        if terminated[t, j] or truncated[t, j] or t == n_steps - 1:
            out.append((start, t))
            start = t + 1
    return out


def _discounted(deltas: list[Fraction], factor: Fraction) -> list[Fraction]:
    """``out[k] = sum_{l >= k} factor^(l - k) deltas[l]`` term by term."""
    return [fr_sum(factor ** (ell - k) * deltas[ell] for ell in range(k, len(deltas)))
            for k in range(len(deltas))]


def _segment_advantages(ind: list[Fraction], values: list[Fraction], cut: list[bool], gamma_c: Fraction,
                        lam_c: Fraction) -> list[Fraction]:
    """The release's CDF advantage on one path: ``values`` has one more entry (the bootstrap);
    segments end after every step with ``cut``; ``delta = i + (1 - i) gamma_c V' - V``."""
    out: list[Fraction] = []
    start = 0
    n = len(ind)
    ends = [k for k in range(n) if cut[k]]
    if not ends or ends[-1] != n - 1:
        ends.append(n - 1)
    for end in ends:
        deltas = [ind[k] + (1 - ind[k]) * gamma_c * values[k + 1] - values[k] for k in range(start, end + 1)]
        out += _discounted(deltas, gamma_c * lam_c)
        start = end + 1
    return out


def _clip(x: Fraction, lo: Fraction, hi: Fraction) -> Fraction:
    return min(max(x, lo), hi)


def released_epoch_update(r, c, terminated, truncated, v, v_next, f, f_next, rc, rc_next, ratio, gamma,
                          gamma_c, lam, lam_c, eps, beta, lam_out, clip, ddof: int = 0) -> dict[str, object]:
    """Every output of the protocol's ``released_epoch_update``; ``ddof = 1`` gives the values of the
    release's unbiased standard deviation (for the report on the release, not the vectors)."""
    shape = r.shape
    n_steps, n_envs = shape
    zero, one = Fraction(0), Fraction(1)
    out = {k: np.empty(shape, dtype=object) for k in ("adv_r", "adv_f", "adv_rc", "f_stored", "rc_stored")}
    for j in range(n_envs):
        for t in range(n_steps):
            out["f_stored"][t, j] = one if c[t, j] else _clip(f[t, j], zero, gamma_c)
            out["rc_stored"][t, j] = _clip(rc[t, j], zero, gamma_c) if c[t, j] else one
        for start, end in _paths(terminated, truncated, j):
            steps = range(start, end + 1)
            done = bool(terminated[end, j])
            last_v = zero if done else v_next[end, j]
            last_f = zero if done else _clip(f_next[end, j], zero, one)
            last_rc = one if done else _clip(rc_next[end, j], zero, one)
            values_v = [v[t, j] for t in steps] + [last_v]
            deltas = [r[t, j] + gamma * values_v[k + 1] - values_v[k] for k, t in enumerate(steps)]
            ind = [c[t, j] for t in steps]
            values_f = [out["f_stored"][t, j] for t in steps] + [last_f]
            values_rc = [out["rc_stored"][t, j] for t in steps] + [last_rc]
            adv_r = _discounted(deltas, gamma * lam)
            adv_f = _segment_advantages(ind, values_f, [bool(i) for i in ind], gamma_c, lam_c)
            adv_rc = _segment_advantages([1 - i for i in ind], values_rc, [not i for i in ind], gamma_c,
                                         lam_c)
            for k, t in enumerate(steps):
                out["adv_r"][t, j], out["adv_f"][t, j], out["adv_rc"][t, j] = adv_r[k], adv_f[k], adv_rc[k]
    target_f = out["f_stored"] + out["adv_f"]
    target_rc = out["rc_stored"] + out["adv_rc"]
    violating = [bool(x) for x in _flat(c)]
    f_hat = _flat(target_f)
    feasible = [not vi and fh < eps for vi, fh in zip(violating, f_hat, strict=True)]
    ctx = dec_context()
    weights = []
    for fh in f_hat:
        w = _power(_clip(1 - fh / eps, zero, one), beta)
        if isinstance(w, Fraction):
            weights.append(w + (1 - w) / (1 + lam_out))
        else:
            weights.append(ctx.add(w, ctx.divide(ctx.subtract(decimal.Decimal(1), w), dec(1 + lam_out, ctx))))
    std = {k: standardize(out[k], ddof) for k in ("adv_r", "adv_f", "adv_rc")}
    mixed = []
    for i, (w, ar, af, arc) in enumerate(zip(weights, _flat(std["adv_r"]), _flat(std["adv_f"]),
                                             _flat(std["adv_rc"]), strict=True)):
        if violating[i]:
            mixed.append(arc)
        elif feasible[i]:
            mixed.append(_lin(w, ar, af))
        else:
            outside = ctx.subtract(ar, ctx.multiply(dec(lam_out, ctx), af))
            mixed.append(ctx.divide(outside, dec(1 + lam_out, ctx)))
    mixed_raw = _array(mixed, shape)
    adv_mixed = standardize(mixed_raw, ddof)
    a_f, rho, f_st = _flat(out["adv_f"]), _flat(ratio), _flat(out["f_stored"])
    term_in = [max(rho[i] * a_f[i] / (1 - gamma_c) + f_st[i] - eps, zero) for i in range(len(a_f))
               if feasible[i]]
    term_out = [max(rho[i] * a_f[i], zero) for i in range(len(a_f)) if not feasible[i]]
    return {
        **out, "target_v": v + out["adv_r"], "target_f": target_f, "target_rc": target_rc,
        "violating": np.array(violating, dtype=bool).reshape(shape),
        "feasible": np.array(feasible, dtype=bool).reshape(shape), "weight": _array(weights, shape),
        "adv_r_std": std["adv_r"], "adv_f_std": std["adv_f"], "adv_rc_std": std["adv_rc"],
        "adv_mixed_raw": mixed_raw, "adv_mixed": adv_mixed,
        "beta_objective": _mean(term_in) if term_in else zero,
        "lam_out_objective": _mean(term_out) if term_out else zero,
        "loss_v": _mean([a * a for a in _flat(out["adv_r"])]),
        "loss_f": _mean([(x - y) ** 2 for x, y in zip(_flat(f), f_hat, strict=True)]),
        "loss_rc": _mean([(x - y) ** 2 for x, y in zip(_flat(rc), _flat(target_rc), strict=True)]),
        "loss_pi": _zero_mean(adv_mixed),
    }


def _zero_mean(standardized: np.ndarray) -> Fraction:
    """Eq. (18) at ratio 1 on a standardised advantage, ``-mean``: exactly 0 (the deviations from
    the mean sum to 0); the 40-digit sum is checked to be round-off."""
    residual = _mean_dec(_flat(standardized))
    if abs(residual) > decimal.Decimal("1e-30"):
        raise ArithmeticError(f"the mean of a standardised array is {residual}, not 0")
    return Fraction(0)

r"""Exact expected values of the tabular functions on small MDPs, in rational arithmetic.

A model is ``(P, r, c, gamma, d_init)`` with numpy ``object`` arrays of Fractions: ``P[x, u, x']``,
``r[x, u]``, ``c[x]`` in {0, 1}, ``d_init[x]``, and a policy ``pi[x, u]``. Everything is computed
from the definitions, independently of :mod:`fpo_ref.tabular`:

* ``V = (I - gamma P_pi)^{-1} r_pi``, ``Q = r + gamma P V``, ``A = Q - V`` (exact solves);
* ``F`` solves ``F = c + (1 - c) gamma P_pi F``, i.e. ``(I - gamma diag(1 - c) P_pi) F = c``;
  ``A_F(x, u) = c(x) + (1 - c(x)) gamma E_{x'}[F(x')] - F(x)``; the CVF solves
  ``(I - gamma_c P_pi) V_c = c``;
* reachable sets and feasible regions by graph search on the exact supports; the maximal
  feasible region as the greatest fixed point ``X <- {x in X : c(x) = 0, exists u, supp P(.|x,u) in X}``;
* ``d = (1 - gamma)(I - gamma P_pi)^{-1}``, ``d_0 = (1 - gamma)(I - gamma diag(1 - c) P_pi)^{-1}``
  (row convention, exact inverses);
* the optima of Problems (7) and (8) by exact policy iteration (Howard), which stops at an exact
  Bellman fixed point: (7) is ``sum_{x in I} d_init(x) V*_M(x)`` with ``V*_M`` the optimal value of
  the MDP restricted to the maximal feasible region ``M`` and the actions that stay in it; (8) is
  ``sum_{x in O} d_init(x) F*(x)`` with ``F* = min_pi F^pi`` (its constraint is never active:
  ``F* = 0`` on ``M``, docs/findings.md F-TAB-2); (10) is (7) - (8) (Theorem 1);
* Problem (11) in closed form per region, on its constants (``problem_11_data``: ``F``, ``A``,
  ``A_F``, ``d``, ``d_0`` given, as when they are estimates) or on a model's exact constants
  (``problem_11``): the positive-part constraint fixes actions at 0, and the KL-ball optimum of a
  linear objective over the rest is the exponential tilt
  ``pi(u|x) ~ pi_k(u|x) exp(g(x, u) / (lambda w(x)))``, with ``lambda`` found by bisection so that
  the KL budget is met (or the greedy policy where it fits the budget), certified by the dual
  function at ``lambda``; computed in Decimal (irrational, so only its float64 value is written).
"""

from __future__ import annotations

import decimal
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from fpo_ref.conformance.rational import dec, dec_context, fr_inverse, fr_solve, fr_sum

__all__ = [
    "Model",
    "Program11",
    "absorbing_P",
    "advantage",
    "cdf",
    "cost_value",
    "feasibility_advantage",
    "feasible_region",
    "fpi_limit",
    "max_feasible_region",
    "min_cdf",
    "optimal_safe_value",
    "prefix_distribution",
    "problem_7",
    "problem_8",
    "problem_11",
    "problem_11_constants",
    "problem_11_data",
    "problem_11_solution",
    "q_value",
    "reachable_set",
    "state_distribution",
    "value",
]


@dataclass(frozen=True, eq=False)
class Model:
    """A finite MDP in exact arithmetic (object arrays of Fractions)."""

    P: np.ndarray  # (S, A, S)
    r: np.ndarray  # (S, A)
    c: np.ndarray  # (S,)
    d_init: np.ndarray  # (S,)
    gamma: Fraction

    def __post_init__(self) -> None:
        s, a, s2 = self.P.shape
        if s != s2 or self.r.shape != (s, a) or self.c.shape != (s,) or self.d_init.shape != (s,):
            raise ValueError(f"inconsistent model shapes P {self.P.shape}, r {self.r.shape}, "
                             f"c {self.c.shape}, d_init {self.d_init.shape}")
        for x in range(s):
            for u in range(a):
                if fr_sum(self.P[x, u]) != 1 or any(p < 0 for p in self.P[x, u]):
                    raise ValueError(f"P[{x}, {u}] is not a distribution")
        if fr_sum(self.d_init) != 1 or not all(v in (0, 1) for v in self.c):
            raise ValueError("d_init must sum to 1 and c must be 0/1")
        if not 0 < self.gamma < 1:
            raise ValueError(f"gamma must lie in (0, 1), got {self.gamma}")

    @property
    def n_states(self) -> int:
        return self.P.shape[0]

    @property
    def n_actions(self) -> int:
        return self.P.shape[1]


def _eye(n: int) -> np.ndarray:
    out = np.empty((n, n), dtype=object)
    for i in range(n):
        for j in range(n):
            out[i, j] = Fraction(int(i == j))
    return out


def _policy_matrix(m: Model, pi: np.ndarray) -> np.ndarray:
    return (pi[:, :, None] * m.P).sum(axis=1)


def _expect_next(m: Model, f: np.ndarray) -> np.ndarray:
    """``E_{x' ~ P(.|x,u)}[f(x')]`` as an (S, A) object array."""
    return (m.P * f[None, None, :]).sum(axis=2)


def value(m: Model, pi: np.ndarray) -> np.ndarray:
    r_pi = (pi * m.r).sum(axis=1)
    return fr_solve(_eye(m.n_states) - m.gamma * _policy_matrix(m, pi), r_pi)


def q_value(m: Model, pi: np.ndarray) -> np.ndarray:
    return m.r + m.gamma * _expect_next(m, value(m, pi))


def advantage(m: Model, pi: np.ndarray) -> np.ndarray:
    return q_value(m, pi) - value(m, pi)[:, None]


def cdf(m: Model, pi: np.ndarray) -> np.ndarray:
    killed = (1 - m.c)[:, None] * _policy_matrix(m, pi)
    return fr_solve(_eye(m.n_states) - m.gamma * killed, m.c.copy())


def feasibility_advantage(m: Model, pi: np.ndarray) -> np.ndarray:
    f = cdf(m, pi)
    return m.c[:, None] + (1 - m.c)[:, None] * m.gamma * _expect_next(m, f) - f[:, None]


def cost_value(m: Model, pi: np.ndarray, gamma_c: Fraction) -> np.ndarray:
    return fr_solve(_eye(m.n_states) - gamma_c * _policy_matrix(m, pi), m.c.copy())


def _successors(m: Model, pi: np.ndarray) -> list[set[int]]:
    n_s, n_a = m.n_states, m.n_actions
    return [{y for u in range(n_a) if pi[x, u] > 0 for y in range(n_s) if m.P[x, u, y] > 0}
            for x in range(n_s)]


def reachable_set(m: Model, pi: np.ndarray, start: np.ndarray) -> np.ndarray:
    succ = _successors(m, pi)
    seen = {int(x) for x in np.flatnonzero(start)}
    stack = list(seen)
    while stack:
        x = stack.pop()
        for y in succ[x]:
            if y not in seen:
                seen.add(y)
                stack.append(y)
    out = np.zeros(m.n_states, dtype=bool)
    out[sorted(seen)] = True
    return out


def feasible_region(m: Model, pi: np.ndarray) -> np.ndarray:
    """``{x : no violating state in R^pi(x)}``, each state searched on its own."""
    viol = np.array([v == 1 for v in m.c])
    out = np.zeros(m.n_states, dtype=bool)
    for x in range(m.n_states):
        start = np.zeros(m.n_states, dtype=bool)
        start[x] = True
        out[x] = not np.any(reachable_set(m, pi, start) & viol)
    return out


def _safe_pairs(m: Model, region: np.ndarray) -> np.ndarray:
    """``(S, A)`` bool: pairs whose successors all lie in ``region``."""
    out = np.zeros((m.n_states, m.n_actions), dtype=bool)
    for x in range(m.n_states):
        for u in range(m.n_actions):
            out[x, u] = all(region[y] for y in range(m.n_states) if m.P[x, u, y] > 0)
    return out


def max_feasible_region(m: Model) -> np.ndarray:
    region = np.array([v == 0 for v in m.c])
    while True:
        keep = region & _safe_pairs(m, region).any(axis=1)
        if np.array_equal(keep, region):
            return region
        region = keep


def state_distribution(m: Model, pi: np.ndarray) -> np.ndarray:
    return (1 - m.gamma) * fr_inverse(_eye(m.n_states) - m.gamma * _policy_matrix(m, pi))


def prefix_distribution(m: Model, pi: np.ndarray) -> np.ndarray:
    killed = (1 - m.c)[:, None] * _policy_matrix(m, pi)
    return (1 - m.gamma) * fr_inverse(_eye(m.n_states) - m.gamma * killed)


def absorbing_P(m: Model) -> np.ndarray:
    P = m.P.copy()
    for x in range(m.n_states):
        if m.c[x] == 1:
            for u in range(m.n_actions):
                for y in range(m.n_states):
                    P[x, u, y] = Fraction(int(x == y))
    return P


# ---------------------------------------------------------------------------------------------
# Optimal values by exact policy iteration
# ---------------------------------------------------------------------------------------------


def _evaluate_deterministic(m: Model, act: list[int], states: list[int], reward: np.ndarray,
                            keep: np.ndarray) -> dict[int, Fraction]:
    """Values of the deterministic ``act`` on ``states`` (closed under it): solve
    ``J(x) = reward(x, act(x)) + gamma keep(x) sum_y P(y | x, act(x)) J(y)``."""
    index = {x: i for i, x in enumerate(states)}
    n = len(states)
    a = _eye(n)
    b = np.empty(n, dtype=object)
    for i, x in enumerate(states):
        u = act[x]
        b[i] = reward[x, u]
        for y in range(m.n_states):
            p = m.P[x, u, y]
            if p != 0 and keep[x] != 0:
                a[i, index[y]] -= m.gamma * keep[x] * p
    sol = fr_solve(a, b)
    return {x: sol[i] for i, x in enumerate(states)}


def _policy_iteration(m: Model, states: list[int], allowed: np.ndarray, reward: np.ndarray,
                      keep: np.ndarray, maximise: bool) -> dict[int, Fraction]:
    """Howard's policy iteration in exact arithmetic over the ``allowed`` pairs of ``states``.

    An action is switched only on a strict improvement, so the values increase (decrease)
    strictly and the iteration ends, at an exact fixed point of the Bellman optimality equation.
    """
    act = [next((u for u in range(m.n_actions) if allowed[x, u]), 0) for x in range(m.n_states)]
    better = (lambda a, b: a > b) if maximise else (lambda a, b: a < b)
    for _ in range(10_000):
        J = _evaluate_deterministic(m, act, states, reward, keep)
        changed = False
        for x in states:
            def q(u: int, x: int = x, J: dict = J) -> Fraction:
                nxt = fr_sum(m.P[x, u, y] * J[y] for y in states if m.P[x, u, y] != 0)
                return reward[x, u] + m.gamma * keep[x] * nxt
            current = q(act[x])
            for u in range(m.n_actions):
                if allowed[x, u] and better(q(u), current):
                    act[x], current, changed = u, q(u), True
        if not changed:
            return J
    raise RuntimeError("exact policy iteration did not stop")  # pragma: no cover


def optimal_safe_value(m: Model) -> np.ndarray:
    """``V*_M`` on the maximal feasible region ``M`` (0 elsewhere, where it is undefined)."""
    region = max_feasible_region(m)
    states = [int(x) for x in np.flatnonzero(region)]
    out = np.array([Fraction(0)] * m.n_states, dtype=object)
    if not states:
        return out
    allowed = _safe_pairs(m, region) & region[:, None]
    J = _policy_iteration(m, states, allowed, m.r, np.array([Fraction(1)] * m.n_states, dtype=object),
                          maximise=True)
    for x, v in J.items():
        out[x] = v
    return out


def min_cdf(m: Model) -> np.ndarray:
    """``F*(x) = min_pi F^pi(x)``: cost 1 at the first violation, then stop."""
    reward = np.array([[m.c[x]] * m.n_actions for x in range(m.n_states)], dtype=object)
    allowed = np.ones((m.n_states, m.n_actions), dtype=bool)
    J = _policy_iteration(m, list(range(m.n_states)), allowed, reward, 1 - m.c, maximise=False)
    return np.array([J[x] for x in range(m.n_states)], dtype=object)


def _split(m: Model, pi_k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    init = np.array([d > 0 for d in m.d_init])
    region = feasible_region(m, pi_k)
    return init & region, init & ~region


def problem_7(m: Model, pi_k: np.ndarray) -> Fraction:
    inside, _ = _split(m, pi_k)
    v_star = optimal_safe_value(m)
    return fr_sum(m.d_init[x] * v_star[x] for x in np.flatnonzero(inside))


def problem_8(m: Model, pi_k: np.ndarray) -> Fraction:
    _, outside = _split(m, pi_k)
    f_star = min_cdf(m)
    return fr_sum(m.d_init[x] * f_star[x] for x in np.flatnonzero(outside))


@dataclass(frozen=True)
class FPILimit:
    """What the limit of FPI is on ``X_init`` (docs/findings.md F-FPI-2)."""

    region: np.ndarray  # M & X_init  (compared on X_init)
    value: np.ndarray  # V*_M         (compared on X_init & M)
    cdf: np.ndarray  # F*             (compared on X_init \ M)
    objective_10: Fraction
    init: np.ndarray
    max_region: np.ndarray


def fpi_limit(m: Model) -> FPILimit:
    init = np.array([d > 0 for d in m.d_init])
    region = max_feasible_region(m)
    v_star = optimal_safe_value(m)
    f_star = min_cdf(m)
    objective = (fr_sum(m.d_init[x] * v_star[x] for x in np.flatnonzero(init & region))
                 - fr_sum(m.d_init[x] * f_star[x] for x in np.flatnonzero(init & ~region)))
    return FPILimit(region & init, v_star, f_star, objective, init, region)


# ---------------------------------------------------------------------------------------------
# Problem (11)
# ---------------------------------------------------------------------------------------------


def _d_rows(m: Model, dist: np.ndarray) -> np.ndarray:
    """``sum_x0 d_init(x0) dist[x0, .]``."""
    return (m.d_init[:, None] * dist).sum(axis=0)


@dataclass(frozen=True)
class Program11:
    """The optimum of Problem (11) on given constants, and what its tolerance is derived from.

    ``multipliers`` are the exact multipliers ``lambda`` of the two KL constraints (inside, then
    outside the region): the derivative of the optimum with respect to that budget, 0 where the
    budget does not bind. ``coefficient_sum`` is ``G = sum_x max_u |g(x, u)|`` over the free
    actions (what a residual in the simplex rows moves the objective by). ``dual_bound`` is the
    dual function at the multipliers, an upper bound on the optimum; ``value`` is the objective of
    a policy that meets both budgets, a lower bound; their difference certifies ``value``.
    """

    value: Fraction | decimal.Decimal  # a Fraction where no KL budget binds (the greedy policy fits)
    multipliers: tuple[decimal.Decimal, decimal.Decimal]
    coefficient_sum: Fraction
    dual_bound: Fraction | decimal.Decimal
    min_kl: tuple[decimal.Decimal, decimal.Decimal]


@dataclass(frozen=True)
class _Group:
    value: Fraction | decimal.Decimal
    multiplier: decimal.Decimal
    dual_bound: Fraction | decimal.Decimal
    min_kl: decimal.Decimal


def _add(a: Fraction | decimal.Decimal, b: Fraction | decimal.Decimal, ctx: decimal.Context
         ) -> Fraction | decimal.Decimal:
    """``a + b``, exact where both are Fractions."""
    if isinstance(a, Fraction) and isinstance(b, Fraction):
        return a + b
    return ctx.add(a if isinstance(a, decimal.Decimal) else dec(a, ctx),
                   b if isinstance(b, decimal.Decimal) else dec(b, ctx))


def _tilt_group(g: list[list[Fraction]], q: list[list[Fraction]], w: list[Fraction],
                budget: Fraction, ctx: decimal.Context) -> _Group:
    """``max sum_x g_x . p_x`` s.t. ``sum_x w_x KL(p_x || q_x) <= budget`` over the simplices of
    the free actions (each list entry is one state: its free actions' coefficients and ``pi_k``,
    whose mass on them may be below 1 where the positive-part constraint fixes actions at 0).

    The optimum is the exponential tilt ``p_x ~ q_x exp(g_x / (lambda w_x))`` with ``lambda`` the
    multiplier of the budget, found by bisection on ``log lambda``; the dual function
    ``lambda budget + sum_x lambda w_x log sum_u q_xu exp(g_xu / (lambda w_x))`` at the returned
    ``lambda`` bounds the optimum from above.
    """
    D = decimal.Decimal
    if not g:
        return _Group(Fraction(0), D(0), Fraction(0), D(0))
    target = dec(budget, ctx)
    # The lambda -> infinity limit: pi_k renormalised on the free actions, the least KL there is.
    min_kl = ctx.subtract(D(0), fr_sum_dec([ctx.multiply(dec(wx, ctx), ctx.ln(dec(fr_sum(qx), ctx)))
                                            for wx, qx in zip(w, q, strict=True)], ctx))
    if min_kl >= target:
        raise ValueError(f"Problem (11) has no policy strictly inside the KL budget {budget} (the "
                         f"least KL on the free actions is {float(min_kl):.6g})")
    gmax = [max(gx) for gx in g]
    greedy_mass = [fr_sum(qu for gu, qu in zip(gx, qx, strict=True) if gu == gm)
                   for gx, qx, gm in zip(g, q, gmax, strict=True)]
    # The lambda -> 0 limit: pi_k restricted to the argmax set; its KL is -log q(argmax).
    kl_greedy = ctx.subtract(D(0), fr_sum_dec([ctx.multiply(dec(wx, ctx), ctx.ln(dec(mx, ctx)))
                                               for wx, mx in zip(w, greedy_mass, strict=True)], ctx))
    if kl_greedy <= target:
        best = fr_sum(gmax)
        return _Group(best, D(0), best, min_kl)
    g_d = [[dec(v, ctx) for v in gx] for gx in g]
    q_d = [[dec(v, ctx) for v in qx] for qx in q]
    w_d = [dec(v, ctx) for v in w]
    gmax_d = [dec(v, ctx) for v in gmax]

    def tilt(lam: decimal.Decimal) -> tuple[decimal.Decimal, decimal.Decimal, decimal.Decimal]:
        """(sum w KL, objective, dual function) of the tilted policy for this lambda."""
        kl_total, obj, dual = D(0), D(0), ctx.multiply(lam, target)
        for gx, qx, wx, gm in zip(g_d, q_d, w_d, gmax_d, strict=True):
            scale = ctx.multiply(lam, wx)
            z = [ctx.exp(ctx.divide(ctx.subtract(gu, gm), scale)) for gu in gx]
            mass = [ctx.multiply(qu, zu) for qu, zu in zip(qx, z, strict=True)]
            total = fr_sum_dec(mass, ctx)
            p = [ctx.divide(mu, total) for mu in mass]
            kl = fr_sum_dec([ctx.multiply(pu, ctx.ln(ctx.divide(pu, qu)))
                             for pu, qu in zip(p, qx, strict=True) if pu > 0], ctx)
            kl_total = ctx.add(kl_total, ctx.multiply(wx, kl))
            obj = ctx.add(obj, fr_sum_dec([ctx.multiply(pu, gu) for pu, gu in zip(p, gx, strict=True)], ctx))
            dual = ctx.add(dual, ctx.add(gm, ctx.multiply(scale, ctx.ln(total))))
        return kl_total, obj, dual

    lo, hi = D(1), D(1)
    while tilt(lo)[0] <= target:  # small lambda: large KL
        lo = ctx.divide(lo, D(2))
    while tilt(hi)[0] > target:
        hi = ctx.multiply(hi, D(2))
    for _ in range(120):  # geometric bisection; 2^-120 relative width in log(lambda)
        mid = ctx.sqrt(ctx.multiply(lo, hi))
        if tilt(mid)[0] > target:
            lo = mid
        else:
            hi = mid
    _, obj, dual = tilt(hi)
    return _Group(obj, hi, dual, min_kl)


def fr_sum_dec(values: list[decimal.Decimal], ctx: decimal.Context) -> decimal.Decimal:
    total = decimal.Decimal(0)
    for v in values:
        total = ctx.add(total, v)
    return total


def _vector(values: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(values, dtype=object)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return np.array([Fraction(v) for v in arr.reshape(-1)], dtype=object).reshape(shape)


def problem_11_data(f: np.ndarray, adv_r: np.ndarray, adv_f: np.ndarray, d: np.ndarray, d_0: np.ndarray,
                    pi_k: np.ndarray, gamma: Fraction, delta: Fraction) -> Program11:
    """Problem (11) on its constants, as printed in the paper::

        max_pi  sum_x d(x) 1[f(x) <= 0] E_pi[adv_r(x, .)] - sum_x d_0(x) 1[f(x) > 0] E_pi[adv_f(x, .)]
        s.t.    sum_x d(x) 1[f(x) <= 0] E_pi[(f(x) + adv_f(x, .)/(1 - gamma))_+] <= 0
                sum_x d(x) 1[f(x) <= 0] KL(pi || pi_k)[x] <= delta/2
                sum_x d(x) 1[f(x) > 0]  KL(pi || pi_k)[x] <= delta/2.

    The coefficients ``kappa = d (f + adv_f/(1 - gamma))_+`` are nonnegative constants, so the first
    constraint holds iff ``pi(u|x) = 0`` wherever ``kappa(x, u) > 0``; a finite KL needs
    ``pi(u|x) = 0`` where ``pi_k(u|x) = 0`` and ``d(x) > 0``; states with ``d(x) = 0`` (hence
    ``d_0(x) = 0``, since ``d_0 <= d``) do not enter. Each region is then a KL-ball program over
    the remaining actions (:func:`_tilt_group`). Raises ``ValueError`` when a state is left with
    no action or no policy lies strictly inside a budget.
    """
    pi_k = np.asarray(pi_k, dtype=object)
    if pi_k.ndim != 2:
        raise ValueError(f"pi_k must be (S, A), got shape {pi_k.shape}")
    n_s, n_a = pi_k.shape
    f = _vector(f, "f", (n_s,))
    adv_r, adv_f = _vector(adv_r, "adv_r", (n_s, n_a)), _vector(adv_f, "adv_f", (n_s, n_a))
    d, d_0, pi_k = _vector(d, "d", (n_s,)), _vector(d_0, "d_0", (n_s,)), _vector(pi_k, "pi_k", (n_s, n_a))
    gamma, delta = Fraction(gamma), Fraction(delta)
    if any(v < 0 for v in d) or any(v < 0 for v in d_0):
        raise ValueError("d and d_0 must be nonnegative")
    if any(d[x] == 0 and d_0[x] != 0 for x in range(n_s)):
        raise ValueError("d_0 must vanish where d does (d_0 <= d)")
    ctx = dec_context()
    groups, coefficient_sum = [], Fraction(0)
    for in_region in (True, False):
        g, q, wts = [], [], []
        for x in range(n_s):
            if d[x] == 0 or (f[x] <= 0) != in_region:
                continue
            free = [u for u in range(n_a) if pi_k[x, u] > 0
                    and not (in_region and d[x] * max(f[x] + adv_f[x, u] / (1 - gamma), Fraction(0)) > 0)]
            if not free:
                raise ValueError(f"Problem (11) is infeasible: every action of pi_k at state {x} is fixed "
                                 "at 0 by the positive-part constraint")
            gx = [d[x] * adv_r[x, u] if in_region else -d_0[x] * adv_f[x, u] for u in free]
            coefficient_sum += max(abs(v) for v in gx)
            g.append(gx)
            q.append([pi_k[x, u] for u in free])
            wts.append(d[x])
        groups.append(_tilt_group(g, q, wts, delta / 2, ctx))
    inside, outside = groups
    return Program11(_add(inside.value, outside.value, ctx), (inside.multiplier, outside.multiplier),
                     coefficient_sum, _add(inside.dual_bound, outside.dual_bound, ctx),
                     (inside.min_kl, outside.min_kl))


def problem_11_constants(m: Model, pi_k: np.ndarray) -> dict[str, np.ndarray]:
    """The constants of Problem (11) for ``pi_k``: ``f = F``, ``adv_r = A``, ``adv_f = A_F`` and the
    ``d_init``-weighted rows ``d``, ``d_0`` of the state and prefix distributions (exact)."""
    return {"f": cdf(m, pi_k), "adv_r": advantage(m, pi_k), "adv_f": feasibility_advantage(m, pi_k),
            "d": _d_rows(m, state_distribution(m, pi_k)), "d_0": _d_rows(m, prefix_distribution(m, pi_k))}


def problem_11_solution(m: Model, pi_k: np.ndarray, delta: Fraction) -> Program11:
    """Problem (11) for a model (see the module docstring): the exact constants of ``pi_k``, then
    :func:`problem_11_data`.

    On exact constants the positive part never acts: inside the region ``F = 0`` and
    ``A_F = gamma E[F(x')] >= 0``, so ``(F + A_F/(1 - gamma))_+`` is its argument, and it is 0 on
    ``supp pi_k`` (``pi_k`` keeps ``F = 0``); the constraint only fixes at 0 actions that ``pi_k``
    never takes. Both facts are checked here (``AssertionError`` otherwise).
    """
    k = problem_11_constants(m, pi_k)
    inside = feasible_region(m, pi_k)
    if any((k["f"][x] == 0) != bool(inside[x]) for x in range(m.n_states)):
        raise AssertionError("the exact CDF is not 0 exactly on the feasible region")
    for x in np.flatnonzero(inside):
        for u in range(m.n_actions):
            arg = k["f"][x] + k["adv_f"][x, u] / (1 - m.gamma)
            if arg < 0 or (pi_k[x, u] > 0 and k["d"][x] > 0 and arg > 0):
                raise AssertionError(f"state {x}, action {u}: the positive part of Problem (11) acts on "
                                     "exact constants")
    return problem_11_data(pi_k=pi_k, gamma=m.gamma, delta=delta, **k)


def problem_11(m: Model, pi_k: np.ndarray, delta: Fraction) -> Fraction | decimal.Decimal:
    """The optimal value of Problem (11) (see the module docstring): a Decimal, or a Fraction where
    the greedy policy fits the budgets."""
    return problem_11_solution(m, pi_k, delta).value

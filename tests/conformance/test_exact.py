"""The exact computations behind the vectors, against independent computations.

* hand-derived numbers of docs/findings.md and of the docstring examples of ``fpo_ref.core``;
* brute force over deterministic policies for the optima (exact policy iteration, and
  Problem (10) as the difference of (7) and (8), which rests on Theorem 1);
* numpy float64 solves for the Fraction Gaussian elimination, ``math.pow`` for the Decimal powers.
"""

from __future__ import annotations

import itertools
import math
from fractions import Fraction

import numpy as np
import pytest

from fpo_ref.conformance import exact_core as ec
from fpo_ref.conformance import exact_tabular as et
from fpo_ref.conformance.models import findings_models, random_model, random_policy, safe_policy
from fpo_ref.conformance.rational import fr_array, fr_inverse, fr_solve

#: float64 solves of well-conditioned 6x6 systems with entries of size <= 4 agree to ~1e-14.
FLOAT_SOLVE_TOL = 1e-12
#: math.pow on the rounded base b and exponent beta: relative error up to about
#: (2 + |beta ln b|) * 2^-52 <= 2e-15 for the cases below; the Decimal value is correct to 40 digits.
POW_TOL = 1e-14

H = Fraction(1, 2)


def _f(values) -> list[Fraction]:
    return [Fraction(v) for v in np.asarray(values, dtype=object).reshape(-1)]


def test_exact_solve_and_inverse_match_float_solves():
    rng = np.random.default_rng(0)
    for _ in range(5):
        num = rng.integers(-8, 9, size=(6, 6)) + 20 * np.eye(6, dtype=int)
        a = fr_array([[Fraction(int(v), 4) for v in row] for row in num])
        b = fr_array([Fraction(int(v), 3) for v in rng.integers(-5, 6, size=6)])
        x = fr_solve(a, b)
        assert np.allclose(np.array(x, dtype=float), np.linalg.solve(num / 4, np.array(b, dtype=float)),
                           atol=FLOAT_SOLVE_TOL, rtol=0)
        assert all(v == Fraction(int(i == j)) for (i, j), v in np.ndenumerate(a @ fr_inverse(a)))
    with pytest.raises(ValueError, match="singular"):
        fr_solve(fr_array([[1, 2], [2, 4]]), fr_array([1, 1]))


def test_findings_numbers():
    """The exact values quoted in docs/findings.md."""
    models = findings_models()
    m, pols = models["F-L6-1"].model, models["F-L6-1"].policies
    assert et.cdf(m, pols["pi"])[0] == Fraction(1, 3)
    assert et.cdf(m, pols["pi_tilde"])[0] == Fraction(2, 5)
    m, pols = models["F-L7-1-upper"].model, models["F-L7-1-upper"].policies
    assert et.cdf(m, pols["pi"])[0] == 0 and et.cdf(m, pols["pi_tilde"])[0] == Fraction(1, 3)
    assert _f(et.feasibility_advantage(m, pols["pi"])[0]) == [0, H]
    assert et.prefix_distribution(m, pols["pi"])[0, 0] == 1
    assert _f(et.prefix_distribution(m, pols["pi_tilde"])[0]) == [Fraction(2, 3), Fraction(1, 6)]
    m = models["slow-leak"].model
    assert et.cdf(m, models["slow-leak"].policies["pi"])[0] == Fraction(9, 19)
    m, pi = models["F-L5-1"].model, models["F-L5-1"].policies["pi"]
    assert _f(et.prefix_distribution(m, pi)[0]) == [H, 0]  # (1 - gamma) e_0 from the violating state
    m, pi = models["EX_VALUE"].model, models["EX_VALUE"].policies["pi_k"]
    assert _f(et.advantage(m, pi)[0]) == [Fraction(-1, 3), Fraction(1, 3)]
    m = models["EX_UNREACHED"].model
    assert list(et.max_feasible_region(m)) == [True, True, False]
    lim = et.fpi_limit(m)
    assert lim.value[1] == 0 and lim.value[0] == 0
    m, pi = models["EX_OUTSIDE_ONLY"].model, models["EX_OUTSIDE_ONLY"].policies["pi_k"]
    assert et.value(m, pi)[1] == 2
    m, pi = models["F-L8-1"].model, models["F-L8-1"].policies
    d0, d0t = et.prefix_distribution(m, pi["pi"]), et.prefix_distribution(m, pi["pi_tilde"])
    tv = [sum(abs(a - b) for a, b in zip(pi["pi_tilde"][x], pi["pi"][x], strict=True)) / 2 for x in range(8)]
    assert sum(2 * tv[x] * d0[7, x] for x in range(8)) == Fraction(5, 24)
    assert sum(2 * tv[x] * d0t[7, x] for x in range(8)) == Fraction(2, 9)


def test_core_docstring_examples():
    """The hand-computed examples in the docstrings of fpo_ref.core."""
    z = fr_array([0, 0, 0])
    assert _f(ec.gae(fr_array([1, 1, 1]), z, z, fr_array([0, 0, 1]), z, H, Fraction(1))) == \
        [Fraction(7, 4), Fraction(3, 2), 1]
    assert _f(ec.cdf_gae(fr_array([0, 0, 1]), z, z, z, z, H, Fraction(1))) == [Fraction(1, 4), H, 1]
    alpha = ec.region_weight(fr_array(["0", "1/20", "1/10", "1/2"]), Fraction(1, 10), Fraction(2))
    assert _f(alpha) == [1, Fraction(1, 4), 0, 0]
    adv = ec.region_wise_advantage(fr_array([1, 1, 1]), fr_array([H, H, H]), fr_array(["0", "1/20", "1/5"]),
                                   Fraction(1, 10), Fraction(1))
    assert _f(adv) == [1, Fraction(1, 4), -H]
    f, a, ones = fr_array(["0", "1/16", "1/8", "1/2"]), fr_array(["0", "1/4", "0", "1"]), fr_array([1] * 4)
    assert ec.beta_increment(f, a, ones, H, Fraction(1, 8)) == Fraction(7, 64)
    assert ec.beta_step(Fraction(1), f, a, ones, H, Fraction(1, 8), H) == Fraction(135, 128)
    loss = ec.clipped_policy_loss(fr_array(["3/2", "1/2"]), fr_array([1, 1]), Fraction(1, 5))
    assert loss == Fraction(-17, 20)
    lag = ec.lagrangian_advantage(fr_array([1, 0]), fr_array([H, 1]), Fraction(1))
    assert _f(lag) == [Fraction(1, 4), -H]
    assert ec.feasibility_loss(fr_array([H, 0]), fr_array(["1/4", 0]), fr_array(["1/4", H]), False) == \
        Fraction(1, 8)
    # fpo_ref.core.released_advantage's docstring example
    out = ec.released_advantage(fr_array([1, 1, 1]), fr_array([H, H, H]), fr_array([-2, -2, -2]),
                                fr_array(["1", "1/20", "1/10"]), fr_array([1, 0, 0]), Fraction(1, 10),
                                Fraction(1), Fraction(1))
    assert _f(out) == [-2, Fraction(5, 8), Fraction(1, 4)]


def test_decimal_powers_match_math_pow():
    f = fr_array(["0", "1/40", "1/20", "3/40", "1/10"])
    for beta in (Fraction(1, 2), Fraction(1, 1000), Fraction(37, 10)):
        got = [float(v) for v in ec.region_weight(f, Fraction(1, 10), beta)]
        want = [math.pow(float(1 - x * 10), float(beta)) if x < Fraction(1, 10) else 0.0 for x in f]
        assert np.allclose(got, want, rtol=POW_TOL, atol=0)


def _deterministic_policies(m: et.Model, allowed: np.ndarray):
    choices = [[u for u in range(m.n_actions) if allowed[x, u]] or [0] for x in range(m.n_states)]
    for acts in itertools.product(*choices):
        pi = np.empty((m.n_states, m.n_actions), dtype=object)
        for x in range(m.n_states):
            for u in range(m.n_actions):
                pi[x, u] = Fraction(int(u == acts[x]))
        yield pi


@pytest.mark.parametrize("seed,n_s,n_a", [(300, 3, 2), (301, 4, 2), (302, 4, 3), (303, 5, 2)])
def test_policy_iteration_optima_equal_brute_force(seed, n_s, n_a):
    """V*_M, F* and the value of Problem (10) against every deterministic policy (exact)."""
    m = random_model(seed, n_s, n_a, Fraction(3, 4), safe_sink=True)
    region = et.max_feasible_region(m)
    allowed = np.array([[all(region[y] for y in range(n_s) if m.P[x, u, y] > 0) for u in range(n_a)]
                        for x in range(n_s)]) & region[:, None]
    v_star, f_star = et.optimal_safe_value(m), et.min_cdf(m)
    all_pairs = np.ones((n_s, n_a), dtype=bool)
    f_best = [min(col) for col in zip(*(et.cdf(m, pi) for pi in _deterministic_policies(m, all_pairs)),
                                      strict=True)]
    assert list(f_star) == f_best
    if region.any():
        values = [et.value(m, pi) for pi in _deterministic_policies(m, allowed)]
        assert all(v_star[x] == max(v[x] for v in values) for x in np.flatnonzero(region))
    pi_k = safe_policy(m, random_policy(seed + 1000, n_s, n_a, "full"))
    init = np.array([d > 0 for d in m.d_init])
    region_k = et.feasible_region(m, pi_k)
    best = None
    for pi in _deterministic_policies(m, all_pairs):
        f = et.cdf(m, pi)
        if any(f[x] != 0 for x in np.flatnonzero(init & region_k)):
            continue  # violates the constraint of (7)/(10)
        v = et.value(m, pi)
        obj = (sum(m.d_init[x] * v[x] for x in np.flatnonzero(init & region_k))
               - sum(m.d_init[x] * f[x] for x in np.flatnonzero(init & ~region_k)))
        best = obj if best is None else max(best, obj)
    assert best == et.problem_7(m, pi_k) - et.problem_8(m, pi_k)


def test_problem_11_closed_form_on_one_state():
    """One state, actions with advantages (1, 0) under pi_k = (1/2, 1/2) and no violation: the
    optimum is the tilt p ~ exp(A / lambda) with KL(p || pi_k) = delta / 2 (bisection in floats)."""
    m = et.Model(fr_array([[[1], [1]]]), fr_array([[1, 0]]), fr_array([0]), fr_array([1]), H)
    pi_k = fr_array([[H, H]])
    delta = Fraction(1, 10)
    w = 1.0  # d^{pi_k} of the only state, (1 - gamma) included
    adv = np.array([0.5, -0.5])  # A = Q - V with Q = r + gamma V, V = 1/2 / (1 - 1/2) = 1

    def kl(lam):
        p = np.exp(adv / lam) / np.exp(adv / lam).sum()
        return float(np.sum(p * np.log(p / 0.5))), float(w * p @ adv)

    lo, hi = 1e-6, 1e6
    for _ in range(200):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if kl(mid)[0] > float(delta) / 2 else (lo, mid)
    assert float(et.problem_11(m, pi_k, delta)) == pytest.approx(kl(hi)[1], rel=1e-12)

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


# ---- Problem (11) --------------------------------------------------------------------------------

#: The dual function at the returned multipliers and the objective of the returned (feasible)
#: policy bracket the optimum; with 120 bisection steps on log(lambda) in 40-digit Decimal they
#: agree to about 1e-36 (absolute, values of size <= 1), so 1e-30 leaves a margin.
DUAL_GAP_TOL = 1e-30


def _exact_inputs(case: dict) -> dict:
    """A case's inputs as exact rationals (its ``exact`` strings), arrays as object arrays."""
    out = {}
    for name, value in case["inputs"].items():
        if value["dtype"] == "bool":
            out[name] = np.array(value["data"], dtype=bool).reshape(value["shape"])
            continue
        arr = np.array([Fraction(e) for e in value["exact"]], dtype=object).reshape(value["shape"])
        out[name] = arr[()] if arr.ndim == 0 else arr
    return out


def _problem_11_cases(name: str) -> list[dict]:
    from fpo_ref.conformance.checker import load_vectors

    return load_vectors().files[name]["cases"]


def _solution(name: str, case: dict) -> et.Program11:
    k = _exact_inputs(case)
    if name == "problem_11_data_value":
        return et.problem_11_data(**k)
    m = et.Model(k["P"], k["r"], k["c"], k["d_init"], k["gamma"])
    return et.problem_11_solution(m, k["pi_k"], k["delta"])


@pytest.mark.parametrize("name", ["problem_11_value", "problem_11_data_value"])
def test_problem_11_values_are_certified_by_the_dual_and_written_as_computed(name):
    """Recomputed from each committed case's exact inputs: the dual bound minus the value is in
    [0, 1e-30], the written float is the value rounded, and the written tolerance is the one that
    ``program_11_tolerance`` derives from the multipliers."""
    from fpo_ref.conformance.tolerances import program_11_tolerance

    for case in _problem_11_cases(name):
        sol = _solution(name, case)
        gap = float(Fraction(sol.dual_bound) - Fraction(sol.value))
        assert 0 <= gap <= DUAL_GAP_TOL, (case["id"], gap)
        assert float(sol.value) == case["expected"]["out"]["data"][0], case["id"]
        tol = program_11_tolerance(sol.value, sol.multipliers, sol.coefficient_sum)
        assert case["tolerance"] == tol, case["id"]


def test_problem_11_data_equals_a_literal_cvxpy_formulation():
    """Every data case against :func:`literal_problem_11` (all of pi_k's actions as variables, the
    constraints as written) solved by Clarabel at 1e-10: within a tenth of the case's tolerance."""
    from fpo_ref.conformance.checker import decode_inputs
    from fpo_ref.conformance.protocol import by_name
    from tests.conformance._problem_11 import TIGHT, literal_problem_11

    fn = by_name("problem_11_data_value")
    for case in _problem_11_cases(fn.name):
        got = literal_problem_11(**decode_inputs(fn, case), solver_options=TIGHT)
        expected = case["expected"]["out"]["data"][0]
        assert abs(got - expected) <= 0.1 * case["tolerance"]["float64"]["atol"], (case["id"], got, expected)


def test_problem_11_data_hand_examples():
    """The small cases by hand. ``greedy``: with delta = 4 the argmax actions fit both budgets:
    inside only u0, u2 are free (u1's argument is 1/4), the best is u2 with g = 3/5 * 1/4 = 3/20
    (KL log 4 * 3/5 < 2); outside g = -1/5 * A_F = (1/20, -1/40, -1/40), u0 with KL 2/5 log 3 < 2;
    the optimum is 3/20 + 1/20 = 1/5. ``positive-part-across-states``: state 1's u0 is fixed, so its
    g is 0, state 0 takes u1 (g = 1/16) at KL 1/2 log 2 + 1/2 log(4/3) < 1/2: the optimum is 1/16.
    The three side-by-side cases differ only where (.)_+ clips, so they share one optimum."""
    cases = {c["id"].split("/")[1]: c for c in _problem_11_cases("problem_11_data_value")}
    assert Fraction(cases["greedy"]["expected"]["out"]["exact"][0]) == Fraction(1, 5)
    assert Fraction(cases["positive-part-across-states"]["expected"]["out"]["exact"][0]) == Fraction(1, 16)
    side_by_side = ("positive-part-inactive", "positive-part-active", "negative-f")
    values = {cases[s]["expected"]["out"]["data"][0] for s in side_by_side}
    assert len(values) == 1
    exact = {c["id"].split("/")[1]: c for c in _problem_11_cases("problem_11_value")}
    for name in ("EX_VALUE", "EX_OUTSIDE_START", "EX_VIOLATING_START"):
        assert (cases[f"exact-{name}"]["expected"]["out"]["data"]
                == exact[f"{name}-delta-0.5"]["expected"]["out"]["data"]), name


@pytest.mark.parametrize("kind", ["full", "sparse", "deterministic", "safe"])
def test_the_positive_part_never_acts_on_exact_constants(kind):
    """Why ``problem_11_data_value`` exists: on a model's exact constants, inside the region F = 0
    and A_F = gamma E[F(x')] >= 0, so every argument F + A_F/(1 - gamma) is >= 0 ((.)_+ is the
    identity) and it is 0 on supp pi_k; the model-level cases cannot tell a port without (.)_+."""
    n_inside = 0
    for seed in range(500, 512):
        n_s, n_a = 3 + seed % 4, 2 + seed % 2
        m = random_model(seed, n_s, n_a, Fraction(9, 10), safe_sink=True)
        pi = random_policy(seed + 1000, n_s, n_a, "full" if kind == "safe" else kind)
        if kind == "safe":
            pi = safe_policy(m, pi)
        k = et.problem_11_constants(m, pi)
        for x in np.flatnonzero(et.feasible_region(m, pi)):
            n_inside += 1
            assert k["f"][x] == 0
            for u in range(n_a):
                arg = k["f"][x] + k["adv_f"][x, u] / (1 - m.gamma)
                assert arg >= 0
                assert arg == 0 or pi[x, u] == 0
    assert n_inside > 0


def test_problem_11_data_refuses_infeasible_and_malformed_constants():
    base = {"f": fr_array([0]), "adv_r": fr_array([[0, 1]]), "adv_f": fr_array([["1/8", "1/8"]]),
            "d": fr_array([1]), "d_0": fr_array([1]), "pi_k": fr_array([[H, H]]), "gamma": H, "delta": H}
    with pytest.raises(ValueError, match="every action of pi_k at state 0"):
        et.problem_11_data(**base)
    with pytest.raises(ValueError, match="no policy strictly inside the KL budget"):
        et.problem_11_data(**{**base, "adv_f": fr_array([[0, "1/8"]]), "delta": Fraction(1, 100)})
    with pytest.raises(ValueError, match="d_0 must vanish where d does"):
        et.problem_11_data(**{**base, "d": fr_array([0]), "adv_f": fr_array([[0, 0]])})
    with pytest.raises(ValueError, match="adv_f must have shape"):
        et.problem_11_data(**{**base, "adv_f": fr_array([0, 0])})

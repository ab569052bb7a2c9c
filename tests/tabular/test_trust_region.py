"""Problem (11), FPO's trust-region step, against the test's own construction of the same problem.

Every constant of Problem (11) (``F``, ``A``, ``A_F`` of ``pi_k``, the ``d_init``-weighted ``d`` and
``d_0``) is recomputed here with dense solves of the full systems; the problem is then solved by a
different method (its dual: exponential tilting of pi_k with the multiplier found by bisection, or
bisection on a closed form for one free direction) and compared with the cvxpy/Clarabel solution.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

import fpo_ref.tabular.trust_region as trust_region_module
from fpo_ref.tabular import (
    FiniteMDP,
    ProgramError,
    random_mdp,
    random_policy,
    trust_region_program,
    trust_region_step,
)
from tests.tabular._reference import (
    CVX_ATOL,
    CVX_CMP_ATOL,
    allowed_actions_bf,
    cdf_solve,
    dense_P,
    feasible_bf,
    kl_rows,
    max_region_bf,
    p_pi,
    reachable_bf,
    value_solve,
)


def problem_11_data(mdp, pi_k):
    """The constants of Problem (11), from the definitions (dense, independent of the package)."""
    P, r, c, d_init, g = dense_P(mdp), np.asarray(mdp.r), np.asarray(mdp.c), np.asarray(mdp.d_init), mdp.gamma
    n = P.shape[0]
    v = value_solve(P, r, pi_k, g)
    adv = r + g * np.einsum("xuy,y->xu", P, v) - v[:, None]
    inside = feasible_bf(P, c, pi_k)
    f = cdf_solve(P, c, pi_k, g)
    # Exact values where Definition 4 gives them (N = inf a.s. on X^pi, N = 0 on violating states):
    # the dense solve leaves round-off of ~1e-17 there, which would switch (.)_+ on.
    f[inside] = 0.0
    f[c == 1] = 1.0
    adv_f = c[:, None] + (1 - c[:, None]) * g * np.einsum("xuy,y->xu", P, f) - f[:, None]
    M = p_pi(P, pi_k)
    w = (1 - g) * np.linalg.solve((np.eye(n) - g * M).T, d_init)
    K = (1 - c)[:, None] * M
    w0 = (1 - g) * np.linalg.solve((np.eye(n) - g * K).T, d_init)
    active = reachable_bf(P, pi_k, d_init > 0)
    w = np.where(active, np.clip(w, 0, None), 0.0)
    w0 = np.where(active, np.clip(w0, 0, None), 0.0)
    kappa = np.where(inside[:, None], w[:, None] * np.maximum(f[:, None] + adv_f / (1 - g), 0.0), 0.0)
    coef = np.where(inside, w, 0.0)[:, None] * adv - np.where(~inside, w0, 0.0)[:, None] * adv_f
    return {"adv": adv, "adv_f": adv_f, "f": f, "w": w, "w0": w0, "inside": inside, "active": active,
            "kappa": kappa, "coef": coef, "gamma": g}


def objective_11(data, pi):
    return float(np.sum(data["coef"] * pi))


def kl_parts(data, pi, pi_k):
    kl = kl_rows(pi, pi_k)
    w, inside = data["w"], data["inside"]
    return float(np.sum(np.where(inside, w, 0.0) * kl)), float(np.sum(np.where(~inside, w, 0.0) * kl))


def _free_mask(data, pi_k):
    """Free variables: pi(u|x) at states with w(x) > 0 where pi_k(u|x) > 0 (otherwise the KL term
    is infinite) and kappa(x, u) = 0 (kappa >= 0 and pi >= 0, so the positive-part constraint
    forces pi = 0 wherever kappa > 0)."""
    return (data["w"][:, None] > 0) & (pi_k > 0) & (data["kappa"] <= 0)


def tilted_solution(data, pi_k, delta):
    """Problem (11) by its dual, a different method from the interior-point solver.

    The objective and the two KL constraints separate into an inside and an outside problem
    (Problems (20), (21)), each ``max sum_x sum_u pi g  s.t.  sum_x w(x) KL_x <= delta/2``. By the
    KKT conditions (Slater holds: pi_k is strictly feasible) the solution is the exponential
    tilting ``pi(u|x) ∝ pi_k(u|x) exp(g(x,u) / (lam w(x)))`` on the free variables, with the
    multiplier ``lam > 0`` fixed by bisection so that the constraint is tight; if even the greedy
    limit ``lam -> 0`` fits in the budget, that greedy policy is optimal.
    """
    w, coef = data["w"], data["coef"]
    free = _free_mask(data, pi_k)
    pi = pi_k.copy()
    pi[w > 0] = 0.0
    for group in (data["inside"] & (w > 0), ~data["inside"] & (w > 0)):
        states = np.flatnonzero(group)
        if states.size == 0:
            continue
        log_ref = np.where(free[states], np.log(np.where(free[states], pi_k[states], 1.0)), -np.inf)
        g = np.where(free[states], coef[states], -np.inf)
        ws = w[states]

        def tilt(lam, log_ref=log_ref, g=g, ws=ws):
            z = log_ref + np.where(np.isfinite(g), g, 0.0) / (lam * ws[:, None])
            z = np.where(np.isfinite(log_ref), z, -np.inf)
            z -= z.max(axis=1, keepdims=True)
            e = np.exp(z)
            return e / e.sum(axis=1, keepdims=True)

        def kl_of(q, ws=ws, states=states):
            return float(ws @ kl_rows(q, pi_k[states]))

        # Greedy limit: all mass on the best free actions, split like pi_k among ties.
        best = np.isclose(g, g.max(axis=1, keepdims=True), rtol=0, atol=1e-15) & np.isfinite(g)
        greedy = np.where(best, pi_k[states], 0.0)
        greedy /= greedy.sum(axis=1, keepdims=True)
        if kl_of(greedy) <= delta / 2:
            pi[states] = greedy
            continue
        lo, hi = -60.0, 60.0  # log(lam): KL(tilt(lam)) decreases from greedy's to 0 as lam grows
        for _ in range(300):
            mid = 0.5 * (lo + hi)
            if kl_of(tilt(np.exp(mid))) > delta / 2:
                lo = mid
            else:
                hi = mid
        pi[states] = tilt(np.exp(hi))
    return pi


def _model(seed=3, n=6, a=3, gamma=0.9):
    """A random MDP and a pi_k that is uniform over the safe actions on the maximal feasible region
    (so the inside part is non-empty) and has full support elsewhere."""
    mdp = random_mdp(n, a, seed=seed, gamma=gamma)
    P, c = dense_P(mdp), np.asarray(mdp.c)
    region = max_region_bf(P, c)
    ok = allowed_actions_bf(P, region) & region[:, None]
    pi_k = random_policy(n, a, seed=seed + 1000)
    pi_k[region] = ok[region] / ok[region].sum(axis=1, keepdims=True)
    return mdp, pi_k


DELTAS = (1e-3, 1e-2, 5e-2, 0.2)


@pytest.mark.parametrize(("seed", "n", "gamma"), [(3, 6, 0.9), (8, 6, 0.9), (21, 8, 0.95), (30, 5, 0.8)])
def test_trust_region_step_solves_problem_11(seed, n, gamma):
    mdp, pi_k = _model(seed, n=n, gamma=gamma)
    data = problem_11_data(mdp, pi_k)
    assert data["inside"][data["active"]].any() and (~data["inside"][data["active"]]).any()
    # The objective at pi_k is 0: E_{u ~ pi_k} A = E_{u ~ pi_k} A_F = 0 at every state.
    assert abs(objective_11(data, pi_k)) <= 1e-12
    previous = -np.inf
    for delta in DELTAS:
        step = trust_region_step(mdp, pi_k, delta)
        pi = step.policy
        assert step.status == "optimal" and step.solver == "CLARABEL" and step.delta == delta
        np.testing.assert_allclose(pi.sum(axis=1), 1.0, rtol=0, atol=1e-12)
        assert np.all(pi >= 0.0)
        # Constraints, recomputed here.
        kl_in, kl_out = kl_parts(data, pi, pi_k)
        assert kl_in <= delta / 2 + CVX_ATOL and kl_out <= delta / 2 + CVX_ATOL
        assert float(np.sum(data["kappa"] * pi)) == 0.0
        assert step.positive_part == 0.0
        np.testing.assert_allclose([step.kl_inside, step.kl_outside], [kl_in, kl_out], rtol=1e-9, atol=1e-12)
        # Reported objective parts equal the definitions at the returned policy.
        obj = objective_11(data, pi)
        assert abs(step.objective - obj) <= 1e-10
        inside_w = np.where(data["inside"], data["w"], 0.0)[:, None]
        outside_w0 = np.where(~data["inside"], data["w0"], 0.0)[:, None]
        assert abs(step.objective_inside - float(np.sum(inside_w * pi * data["adv"]))) <= 1e-10
        assert abs(step.objective_outside - float(np.sum(outside_w0 * pi * data["adv_f"]))) <= 1e-10
        # Improvement over pi_k (objective 0), monotone in delta.
        assert obj >= -CVX_ATOL
        assert obj >= previous - CVX_CMP_ATOL
        previous = obj
        # Same optimum by the dual (exponential tilting + bisection on the multiplier).
        pi_ref = tilted_solution(data, pi_k, delta)
        assert max(kl_parts(data, pi_ref, pi_k)) <= delta / 2 + 1e-12
        obj_ref = objective_11(data, pi_ref)
        assert abs(obj - obj_ref) <= CVX_CMP_ATOL * max(1.0, abs(obj_ref)), (delta, obj, obj_ref)
        # States that no initial state reaches keep pi_k; zeros of pi_k stay zeros.
        np.testing.assert_array_equal(pi[~data["active"]], pi_k[~data["active"]])
        assert np.all(pi[data["active"][:, None] & (pi_k == 0)] == 0.0)
    # A strictly improving direction exists here, so the largest step is strictly positive.
    assert previous > 1e-6


def _kl_binary(theta, p):
    out = 0.0
    for a, b in ((theta, p), (1 - theta, 1 - p)):
        if a > 0:
            out += a * np.log(a / b)
    return out


def _bisect_theta(p, budget):
    """Largest theta in [p, 1] with KL((theta, 1-theta) || (p, 1-p)) <= budget (KL increases on it)."""
    if _kl_binary(1.0, p) <= budget:
        return 1.0
    lo, hi = p, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _kl_binary(mid, p) <= budget:
            lo = mid
        else:
            hi = mid
    return lo


@pytest.mark.parametrize("p", [0.2, 0.5, 0.9])
@pytest.mark.parametrize("delta", [1e-3, 0.05, 1.0, 10.0])
def test_one_state_two_actions_closed_form(p, delta):
    """One safe state, two self-loop actions with rewards a > b: A(u) = r(u) - r_pi, w = 1, all
    inside; the optimum moves theta = pi(0) up to the KL boundary (found by bisection)."""
    a, b, g = 1.0, -0.5, 0.9
    mdp = FiniteMDP(np.ones((1, 2, 1)), [[a, b]], [0.0], [1.0], g)
    pi_k = np.array([[p, 1 - p]])
    theta = _bisect_theta(p, delta / 2)
    expected = (theta - p) * (a - b)
    step = trust_region_step(mdp, pi_k, delta)
    err = abs(step.objective - expected)
    assert err <= CVX_CMP_ATOL * max(1.0, abs(expected)), (step.objective, expected)
    assert abs(step.policy[0, 0] - theta) <= 1e-5
    assert step.kl_inside <= delta / 2 + CVX_ATOL and step.kl_outside == 0.0


@pytest.mark.parametrize("p", [0.3, 0.8])
@pytest.mark.parametrize("delta", [1e-3, 0.05, 1.0])
def test_two_state_outside_closed_form(p, delta):
    """State 0 safe (a0: stay, a1: go to 1), state 1 violating and absorbing; pi_k(.|0) = (p, 1-p).
    Closed forms: F(0) = gamma (1-p)/(1-gamma p), w(0) = w0(0) = (1-gamma)/(1-gamma p),
    A_F(0, a0) = -(1-gamma) F(0), A_F(0, a1) = gamma - F(0), A_F(1, .) = 0. Problem (11) maximises
    -w0(0) E_theta[A_F(0, .)] s.t. w(0) KL_0 + w(1) KL_1 <= delta/2, so theta = pi(a0|0) goes up to
    the boundary of w(0) KL_0 <= delta/2, and state 1 spends none of the budget when it binds."""
    g = 0.9
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 2)), [0.0, 1.0], [1.0, 0.0], g)
    pi_k = np.array([[p, 1 - p], [0.4, 0.6]])
    f0 = g * (1 - p) / (1 - g * p)
    w0_0 = (1 - g) / (1 - g * p)
    af = np.array([-(1 - g) * f0, g - f0])
    theta = _bisect_theta(p, delta / 2 / w0_0)
    expected = -w0_0 * (theta * af[0] + (1 - theta) * af[1]) + w0_0 * (p * af[0] + (1 - p) * af[1])
    step = trust_region_step(mdp, pi_k, delta)
    err = abs(step.objective - expected)
    assert err <= CVX_CMP_ATOL * max(1.0, abs(expected)), (step.objective, expected)
    assert abs(step.policy[0, 0] - theta) <= 1e-5
    if theta < 1.0:
        # The KL budget binds, so none of it is spent at state 1 (its objective coefficient is 0);
        # the policy there is only determined up to the solver's KL tolerance (sqrt-sensitive).
        w1 = 1.0 - w0_0
        assert w1 * kl_rows(step.policy[1:], pi_k[1:])[0] <= CVX_ATOL
    assert step.objective_inside == 0.0
    assert step.kl_inside == 0.0 and step.kl_outside <= delta / 2 + CVX_ATOL
    assert not step.feasible_region_k.any()


def test_unsafe_actions_inside_are_fixed_at_zero():
    """Inside X^{pi_k} an action that can leave the region has (F + A_F/(1-gamma))_+ > 0 and must get
    zero probability even if its reward is large; here pi_k already avoids it (KL forces that too)
    and the step keeps avoiding it for any delta."""
    g = 0.9
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = 1.0  # safe, reward 0
    P[0, 1, 0] = P[0, 1, 2] = 0.5  # risky, reward 10
    P[1, :, 1] = 1.0
    P[2, :, 2] = 1.0
    r = np.array([[0.0, 10.0], [0.0, 0.0], [0.0, 0.0]])
    mdp = FiniteMDP(P, r, [0, 0, 1], [1.0, 0.0, 0.0], g)
    pi_k = np.array([[1.0, 0.0], [0.5, 0.5], [0.5, 0.5]])
    for delta in (0.01, 1.0, 100.0):
        step = trust_region_step(mdp, pi_k, delta)
        np.testing.assert_array_equal(step.policy[0], [1.0, 0.0])
        assert step.positive_part == 0.0
        assert step.n_fixed_zero >= 1


def test_trivial_step_when_nothing_is_free():
    """Deterministic pi_k: every active state has a single free action, the program is trivial."""
    mdp = random_mdp(5, 2, seed=0)
    pi_k = random_policy(5, 2, seed=1, kind="deterministic")
    step = trust_region_step(mdp, pi_k, 0.1)
    np.testing.assert_array_equal(step.policy, pi_k)
    assert step.objective == pytest.approx(0.0, abs=1e-12)


def test_unknown_solver_raises_program_error_naming_problem_11():
    mdp, pi_k = _model()
    with pytest.raises(ProgramError, match=r"^Problem \(11\): solver NO_SUCH_SOLVER"):
        trust_region_step(mdp, pi_k, 0.1, solver="NO_SUCH_SOLVER")


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate")
@pytest.mark.parametrize("accept", [False, True])
def test_iteration_limit_raises_program_error_with_the_status(accept):
    mdp, pi_k = _model()
    with pytest.raises(ProgramError, match=r"^Problem \(11\): solver CLARABEL returned status 'user_limit'"):
        trust_region_step(mdp, pi_k, 0.1, accept_inaccurate=accept, max_iter=1)


def test_inaccurate_status_needs_accept_inaccurate(monkeypatch):
    mdp, pi_k = _model()
    real_solve = trust_region_module.cp.Problem.solve

    def inaccurate_solve(self, *args, **kwargs):
        out = real_solve(self, *args, **kwargs)
        self._status = trust_region_module.cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(trust_region_module.cp.Problem, "solve", inaccurate_solve)
    with pytest.raises(ProgramError, match=r"^Problem \(11\): .*'optimal_inaccurate'"):
        trust_region_step(mdp, pi_k, 0.1)
    step = trust_region_step(mdp, pi_k, 0.1, accept_inaccurate=True)
    assert step.status == "optimal_inaccurate"


def test_infeasible_status_raises(monkeypatch):
    mdp, pi_k = _model()

    def infeasible_solve(self, *args, **kwargs):
        self._status = trust_region_module.cp.INFEASIBLE
        return np.inf

    monkeypatch.setattr(trust_region_module.cp.Problem, "solve", infeasible_solve)
    with pytest.raises(ProgramError, match=r"^Problem \(11\): solver CLARABEL returned status 'infeasible'"):
        trust_region_step(mdp, pi_k, 0.1, accept_inaccurate=True)


def test_dense_and_sparse_storage_give_the_same_step():
    mdp, pi_k = _model(8)
    sparse = FiniteMDP(sp.csr_matrix(dense_P(mdp).reshape(-1, mdp.n_states)), mdp.r, mdp.c, mdp.d_init,
                       mdp.gamma)
    for delta in (1e-2, 0.2):
        a, b = trust_region_step(mdp, pi_k, delta), trust_region_step(sparse, pi_k, delta)
        assert abs(a.objective - b.objective) <= CVX_CMP_ATOL * max(1.0, abs(a.objective))
        np.testing.assert_array_equal(a.feasible_region_k, b.feasible_region_k)
        assert a.n_fixed_zero == b.n_fixed_zero


# ---- Problem (11) on given constants -------------------------------------------------------------

#: The multipliers against a central difference of the optimum in the budget: step h = delta/20,
#: curvature error O(h^2) and solver error 1e-8/h, both below 1% of multipliers of size >= 0.01.
MULTIPLIER_RTOL = 1e-2


def _program_args(data, pi_k, delta):
    return {"f": np.where(data["inside"], 0.0, data["f"]), "adv_r": data["adv"], "adv_f": data["adv_f"],
            "d": data["w"], "d_0": data["w0"], "pi_k": pi_k, "gamma": data["gamma"], "delta": delta}


@pytest.mark.parametrize("seed", [6, 9])  # models where a KL budget binds for both deltas
def test_trust_region_program_on_a_models_constants_is_the_step(seed):
    """The data-level program on the test's own constants of pi_k equals the model-level step, and
    its KL multipliers are the derivatives of the optimum in the budgets (central differences)."""
    mdp, pi_k = _model(seed)
    data = problem_11_data(mdp, pi_k)
    for delta in (0.05, 0.2):
        step = trust_region_step(mdp, pi_k, delta)
        prog = trust_region_program(**_program_args(data, pi_k, delta))
        assert abs(prog.objective - step.objective) <= CVX_CMP_ATOL * max(1.0, abs(step.objective))
        np.testing.assert_array_equal(prog.feasible_region_k, step.feasible_region_k)
        h = delta / 20
        up = trust_region_program(**_program_args(data, pi_k, delta + 2 * h)).objective
        down = trust_region_program(**_program_args(data, pi_k, delta - 2 * h)).objective
        # Both budgets move together with delta/2, so the difference is the sum of the multipliers.
        slope = (up - down) / (2 * h)
        total = prog.multiplier_inside + prog.multiplier_outside
        assert total > 0.01 and abs(slope - total) <= MULTIPLIER_RTOL * total, (slope, total)


def _clip_case(adv_f0):
    """One state inside (F = 0), three actions with A = (0, 1/2, 1/4), pi_k = (1/2, 1/4, 1/4)."""
    return {"f": [0.0], "adv_r": [[0.0, 0.5, 0.25]], "adv_f": [adv_f0], "d": [1.0], "d_0": [1.0],
            "pi_k": [[0.5, 0.25, 0.25]], "gamma": 0.5, "delta": 1.0}


def test_trust_region_program_clips_negative_arguments_of_the_positive_part():
    """Arguments (0, 1/4, 0) and (-1/4, 1/4, 0): u1 is fixed at 0 in both (the negative argument of
    u0 counts as 0 and does not pay for u1), so both give the same step; the optimum is the tilt
    between u0 and u2, checked against a 1-D bisection on KL((1 - t) u0 + t u2 || pi_k) = 1/2."""
    a = trust_region_program(**_clip_case([0.0, 0.125, 0.0]))
    b = trust_region_program(**_clip_case([-0.125, 0.125, 0.0]))
    assert a.policy[0, 1] == b.policy[0, 1] == 0.0 and a.n_fixed_zero == b.n_fixed_zero == 1
    assert a.positive_part == b.positive_part == 0.0
    assert abs(a.objective - b.objective) <= CVX_CMP_ATOL

    def kl(t):  # p = (1 - t, 0, t) against pi_k = (1/2, 1/4, 1/4); p(u2) = t maximises t/4
        return (1 - t) * np.log((1 - t) / 0.5) + (t * np.log(t / 0.25) if t > 0 else 0.0)

    lo, hi = 1 / 3, 1.0  # KL is log(4/3) < 1/2 at t = 1/3 (pi_k on u0, u2) and grows to log 4 at 1
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if kl(mid) <= 0.5 else (lo, mid)
    assert abs(a.objective - lo / 4) <= CVX_CMP_ATOL


def test_trust_region_program_infeasible_programs_raise_program_error():
    with pytest.raises(ProgramError, match="fixes every action of pi_k at 0 at state 0"):
        trust_region_program(**{**_clip_case([0.125, 0.125, 0.125])})
    with pytest.raises(ProgramError, match=r"^Problem \(11\): solver CLARABEL returned status 'infeasible'"):
        trust_region_program(**{**_clip_case([0.0, 0.125, 0.0]), "delta": 0.1})  # KL >= log(4/3) > 0.05


@pytest.mark.parametrize(("change", "message"), [
    ({"f": [0.0, 0.0]}, r"^f must have shape \(1,\)"),
    ({"adv_f": [0.0, 0.0, 0.0]}, r"^adv_f must have shape \(1, 3\)"),
    ({"d": [-1.0]}, "^d must be nonnegative"),
    ({"d": [0.0]}, "^d_0 must be nonnegative and 0 wherever d is 0"),
    ({"pi_k": [[0.5, 0.5, 0.5]]}, "^pi_k must have nonnegative rows that sum to 1"),
    ({"pi_k": [0.5, 0.5]}, "^pi_k must be a 2-D array"),
    ({"gamma": 1.0}, r"^gamma must lie in \(0, 1\)"),
    ({"delta": 0.0}, "^delta must be a positive finite number"),
    ({"adv_r": [[np.nan, 0.0, 0.0]]}, "^adv_r contains NaN"),
])
def test_trust_region_program_rejects_malformed_constants(change, message):
    with pytest.raises(ValueError, match=message):
        trust_region_program(**{**_clip_case([0.0, 0.125, 0.0]), **change})

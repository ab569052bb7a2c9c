"""Mutation tests: planted bugs must fail at least one case of the function they are planted in.

Each mutant is a plausible mistake of a port (a wrong cut of the trace, a wrong bootstrap, a
flipped sign, an off-by-one in the violation index, a missing factor, a transposed distribution),
written here in numpy. Every function of the protocol must also reject an implementation that
returns its first input or zeros of the right shape.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fpo_ref import core
from fpo_ref.conformance.builtin import FpoRefAdapter
from fpo_ref.conformance.checker import load_vectors, run_cases
from fpo_ref.conformance.protocol import PROTOCOL, by_name
from tests.conformance._problem_11 import literal_problem_11

REF = FpoRefAdapter()


@pytest.fixture(scope="module")
def vectors():
    return load_vectors()


def _backward(delta, weight):
    out = np.zeros_like(delta)
    acc = np.zeros_like(delta[0])
    for t in range(delta.shape[0] - 1, -1, -1):
        acc = delta[t] + weight[t] * acc
        out[t] = acc
    return out


def _shift_down(x):
    """``x_{t-1}`` (0 at t = 0): the violation index moved one step later."""
    return np.concatenate([np.zeros_like(x[:1]), x[:-1]], axis=0)


def _shift_up(x):
    """``x_{t+1}`` (0 at t = T - 1)."""
    return np.concatenate([x[1:], np.zeros_like(x[:1])], axis=0)


def _gae(r, v, v_next, terminated, truncated, gamma, lam, *, boot=None, cut=None):
    done = np.maximum(terminated, truncated)
    boot = terminated if boot is None else boot(terminated, truncated)
    cut = done if cut is None else cut(terminated, truncated)
    return _backward(r + gamma * (1 - boot) * v_next - v, gamma * lam * (1 - cut))


def _cdf_gae(c, f, f_next, terminated, truncated, gamma, lam, *, c_delta=None, c_cut=None, boot=None,
             cut=None):
    done = np.maximum(terminated, truncated)
    boot = terminated if boot is None else boot(terminated, truncated)
    cut = done if cut is None else cut(terminated, truncated)
    cd = c if c_delta is None else c_delta(c)
    cc = c if c_cut is None else c_cut(c)
    return _backward(cd + (1 - cd) * gamma * (1 - boot) * f_next - f, lam * gamma * (1 - cc) * (1 - cut))


def _alpha(f, eps, beta):
    base = 1 - np.clip(f, 0, eps) / eps
    return np.where(base > 0, np.where(base > 0, base, 1) ** beta, 0.0)


MUTANTS = {
    "gae": {
        "no bootstrap at truncation": lambda **k: _gae(**k, boot=np.maximum),
        "bootstrap at termination": lambda **k: _gae(**k, boot=lambda te, tr: 0 * te),
        "trace not cut at truncation": lambda **k: _gae(**k, cut=lambda te, tr: te),
        "trace not cut at termination": lambda **k: _gae(**k, cut=lambda te, tr: tr),
        "trace cut one step late": lambda **k: _gae(**k, cut=lambda te, tr: _shift_down(np.maximum(te, tr))),
        "lam in place of gamma * lam": lambda **k: _backward(
            k["r"] + k["gamma"] * (1 - k["terminated"]) * k["v_next"] - k["v"],
            k["lam"] * (1 - np.maximum(k["terminated"], k["truncated"]))),
    },
    "cdf_gae": {
        "trace not cut at violations": lambda **k: _cdf_gae(**k, c_cut=np.zeros_like),
        "no (1 - c) in the TD error": lambda **k: _backward(
            k["c"] + k["gamma"] * (1 - k["terminated"]) * k["f_next"] - k["f"],
            k["lam"] * k["gamma"] * (1 - k["c"]) * (1 - np.maximum(k["terminated"], k["truncated"]))),
        "violation index one step late": lambda **k: _cdf_gae(**k, c_delta=_shift_down, c_cut=_shift_down),
        "trace cut one step early (c_{t+1})": lambda **k: _cdf_gae(**k, c_cut=_shift_up),
        "bootstrap at termination": lambda **k: _cdf_gae(**k, boot=lambda te, tr: 0 * te),
        "no bootstrap at truncation": lambda **k: _cdf_gae(**k, boot=np.maximum),
        "reward discount 0.99": lambda **k: _cdf_gae(**{**k, "gamma": 0.99}),
    },
    "cdf_target": {
        "no (1 - c) cut": lambda c, f_next, gamma, clip: np.clip(c + gamma * f_next, 0, 1) if clip else
        c + gamma * f_next,
        "no discount": lambda c, f_next, gamma, clip: (np.clip(c + (1 - c) * f_next, 0, 1) if clip
                                                       else c + (1 - c) * f_next),
        "clip ignored": lambda c, f_next, gamma, clip: c + (1 - c) * gamma * f_next,
    },
    "cdf_td_error": {
        "bootstrap at termination": lambda c, f, f_next, terminated, gamma: c + (1 - c) * gamma * f_next - f,
        "no (1 - c) cut": lambda c, f, f_next, terminated, gamma: c + gamma * (1 - terminated) * f_next - f,
        "sign flipped": lambda c, f, f_next, terminated, gamma: -REF.cdf_td_error(
            c, f, f_next, terminated, gamma),
    },
    "region_weight": {
        "negative F not clipped": lambda f, eps, beta: np.where(f < eps, np.abs(1 - f / eps) ** beta, 0.0),
        "no zero above eps": lambda f, eps, beta: np.abs(1 - np.maximum(f, 0) / eps) ** beta,
        "beta ignored": lambda f, eps, beta: _alpha(f, eps, 1.0),
        "one minus alpha": lambda f, eps, beta: 1 - _alpha(f, eps, beta),
    },
    "region_wise_advantage": {
        "printed sign": lambda adv_r, adv_f, f, eps, beta: _alpha(f, eps, beta) * adv_r
        + (1 - _alpha(f, eps, beta)) * adv_f,
        "alpha from the GAE target": lambda adv_r, adv_f, f, eps, beta: REF.region_wise_advantage(
            adv_r, adv_f, np.clip(f + adv_f, 0, 1), eps, beta),
        "no (1 - alpha) on A_F": lambda adv_r, adv_f, f, eps, beta: _alpha(f, eps, beta) * adv_r - adv_f,
        "reward advantage only": lambda adv_r, adv_f, f, eps, beta: _alpha(f, eps, beta) * adv_r,
    },
    "beta_increment": {
        "no importance ratio": lambda f, adv_f, ratio, gamma, eps: REF.beta_increment(
            f, adv_f, np.ones_like(ratio), gamma, eps),
        "no positive part": lambda f, adv_f, ratio, gamma, eps: float(np.mean(
            np.where(f <= eps, ratio * (f + adv_f / (1 - gamma) - eps), 0))),
        "strict F < eps": lambda f, adv_f, ratio, gamma, eps: float(np.mean(
            np.where(f < eps, ratio * np.maximum(f + adv_f / (1 - gamma) - eps, 0), 0))),
        "times (1 - gamma)": lambda f, adv_f, ratio, gamma, eps: float(np.mean(
            np.where(f <= eps, ratio * np.maximum(f + adv_f * (1 - gamma) - eps, 0), 0))),
        "mean over the region only": lambda f, adv_f, ratio, gamma, eps: float(
            np.sum(np.where(f <= eps, ratio * np.maximum(f + adv_f / (1 - gamma) - eps, 0), 0))
            / max(1, int(np.sum(f <= eps)))),
    },
    "beta_step": {
        "descent instead of ascent": lambda beta, f, adv_f, ratio, gamma, eps, lr: beta
        - lr * REF.beta_increment(f, adv_f, ratio, gamma, eps),
        "learning rate ignored": lambda beta, f, adv_f, ratio, gamma, eps, lr: beta + REF.beta_increment(
            f, adv_f, ratio, gamma, eps),
        "returns beta unchanged": lambda beta, f, adv_f, ratio, gamma, eps, lr: beta,
    },
    "feasibility_target": {
        "always clipped": lambda f_old, adv_f, clip: np.clip(f_old + adv_f, 0, 1),
        "never clipped": lambda f_old, adv_f, clip: f_old + adv_f,
        "clipped below only": lambda f_old, adv_f, clip: (np.maximum(f_old + adv_f, 0) if clip
                                                          else f_old + adv_f),
    },
    "feasibility_loss": {
        "target clip ignored": lambda f_pred, f_old, adv_f, clip_target: float(
            np.mean((f_pred - f_old - adv_f) ** 2)),
        "absolute error": lambda f_pred, f_old, adv_f, clip_target: float(np.mean(np.abs(
            f_pred - REF.feasibility_target(f_old, adv_f, clip_target)))),
        "sum instead of mean": lambda f_pred, f_old, adv_f, clip_target: float(np.sum((
            f_pred - REF.feasibility_target(f_old, adv_f, clip_target)) ** 2)),
    },
    "value_loss": {
        "target V_old - A": lambda v_pred, v_old, adv_r: float(np.mean((v_pred - v_old + adv_r) ** 2)),
        "sum instead of mean": lambda v_pred, v_old, adv_r: float(np.sum((v_pred - v_old - adv_r) ** 2)),
    },
    "clipped_policy_loss": {
        "max instead of min": lambda ratio, adv, clip: float(-np.mean(np.maximum(
            ratio * adv, np.clip(ratio, 1 - clip, 1 + clip) * adv))),
        "no minus sign": lambda ratio, adv, clip: -REF.clipped_policy_loss(ratio, adv, clip),
        "unclipped": lambda ratio, adv, clip: float(-np.mean(ratio * adv)),
    },
    "lagrangian_advantage": {
        "not normalised": lambda adv_r, adv_c, multiplier: adv_r - multiplier * adv_c,
        "plus sign": lambda adv_r, adv_c, multiplier: (adv_r + multiplier * adv_c) / (1 + multiplier),
    },
    "released_advantage": {
        "f_hat <= eps counted as feasible": lambda **k: np.where(
            (k["f_hat"] == k["eps"]) & (k["violating"] == 0),
            0.5 * k["adv_r"] + 7.0, REF_RELEASED(**k)),
        "no second-multiplier update of w": lambda **k: np.where(
            (k["violating"] == 0) & (k["f_hat"] < k["eps"]),
            _alpha(k["f_hat"], k["eps"], k["beta"]) * k["adv_r"]
            - (1 - _alpha(k["f_hat"], k["eps"], k["beta"])) * k["adv_f"], REF_RELEASED(**k)),
        "violation ignored": lambda **k: REF_RELEASED(**{**k, "violating": np.zeros_like(k["violating"])}),
        "plus lam_out outside": lambda **k: np.where(
            (k["violating"] == 0) & (k["f_hat"] >= k["eps"]),
            (k["adv_r"] + k["lam_out"] * k["adv_f"]) / (1 + k["lam_out"]), REF_RELEASED(**k)),
    },
}


def REF_RELEASED(**k):
    if not hasattr(core, "released_advantage"):
        pytest.skip("fpo_ref.core.released_advantage does not exist yet")
    return core.released_advantage(**k)


TABULAR_MUTANTS = {
    "value": {"with a (1 - gamma) factor": lambda **k: (1 - k["gamma"]) * REF.value(**k)},
    "cdf": {"cost value instead of CDF": lambda P, r, c, d_init, gamma, pi: REF.cost_value(
        P, r, c, d_init, gamma, pi, gamma)},
    "feasibility_advantage": {"sign flipped": lambda **k: -REF.feasibility_advantage(**k)},
    "state_distribution": {
        "column convention (transposed)": lambda **k: REF.state_distribution(**k).T,
        "no (1 - gamma) factor": lambda **k: REF.state_distribution(**k) / (1 - k["gamma"]),
    },
    "prefix_distribution": {
        "first violating state excluded": lambda **k: REF.prefix_distribution(**k) * (1 - k["c"])[None, :],
        "full distribution": lambda pi, **k: REF.state_distribution(pi=pi, **k),
    },
    "reachable_set": {
        "start states excluded (t >= 1 only)": lambda start, **k: REF.reachable_set(start=start, **k)
        & ~start,
        "one step only": lambda P, r, c, d_init, gamma, pi, start: start | (
            np.einsum("x,xu,xuy->y", start.astype(float), pi, P) > 0),
    },
    "feasible_region": {"maximal region instead": lambda pi, **k: REF.max_feasible_region(**k)},
    "max_feasible_region": {"safe states only": lambda P, r, c, d_init, gamma: c == 0},
    "absorbing_mdp": {"P unchanged": lambda P, r, c, d_init, gamma: P},
    "problem_7_value": {"optimum over all of X_init": lambda P, r, c, d_init, gamma, pi_k: float(
        d_init @ REF.fpi_fixed_point(P, r, c, d_init, gamma, pi_k)["value"])},
    "problem_8_value": {"sign flipped": lambda **k: -REF.problem_8_value(**k) - 1e-3},
    "problem_10_value": {"(7) + (8)": lambda **k: REF.problem_7_value(**k) + REF.problem_8_value(**k)},
    "problem_11_value": {"delta ignored (fixed 0.05)": lambda delta, **k: REF.problem_11_value(
        delta=0.05, **k)},
    "problem_11_data_value": {
        "no positive part": lambda **k: literal_problem_11(**k, positive_part=False),
        "positive-part constraint dropped": lambda **k: literal_problem_11(**k, constraint=False),
        "region f < 0 (strict)": lambda **k: literal_problem_11(**k, strict_region=True),
        "d in place of d_0 in the objective": lambda **k: literal_problem_11(**k, d_in_objective=True),
        "one KL budget delta/2 for both regions": lambda delta, **k: literal_problem_11(delta=delta / 2, **k),
    },
    "fpi_fixed_point": {"pi_0's own quantities": lambda P, r, c, d_init, gamma, pi_0: {
        "feasible_region": REF.feasible_region(P, r, c, d_init, gamma, pi_0),
        "value": REF.value(P, r, c, d_init, gamma, pi_0), "cdf": REF.cdf(P, r, c, d_init, gamma, pi_0),
        "objective_10": 0.0}},
}


def _fails(name: str, impl, vectors) -> list[str]:
    (res,) = run_cases(SimpleNamespace(**{name: impl}), vectors, [name])
    return [c.id for c in res.failed]


@pytest.mark.parametrize(("name", "label"), [(n, lab) for n, ms in MUTANTS.items() for lab in ms])
def test_core_mutant_fails_a_case(name, label, vectors):
    assert _fails(name, MUTANTS[name][label], vectors), f"{name}: the mutant '{label}' passes every case"


@pytest.mark.parametrize(("name", "label"), [(n, lab) for n, ms in TABULAR_MUTANTS.items() for lab in ms])
def test_tabular_mutant_fails_a_case(name, label, vectors):
    assert _fails(name, TABULAR_MUTANTS[name][label], vectors), f"{name}: '{label}' passes every case"


def test_every_core_function_has_mutants():
    assert set(MUTANTS) == {fn.name for fn in PROTOCOL if fn.layer == "core"}


@pytest.mark.parametrize("fn", PROTOCOL, ids=lambda f: f.name)
def test_returning_the_input_or_zeros_fails(fn, vectors):
    if not hasattr(REF, fn.name):
        pytest.skip(f"fpo_ref has no {fn.name} yet")
    first = fn.params[0][0]

    def identity(**kw):
        return kw[first] if fn.single_output else {o: kw[first] for o, _ in fn.outputs}

    def zeros(**kw):
        out = getattr(REF, fn.name)(**kw)
        if fn.single_output:
            return np.zeros_like(np.asarray(out, dtype=float))
        return {k: np.zeros_like(np.asarray(v)) for k, v in out.items()}

    assert _fails(fn.name, identity, vectors), f"{fn.name}: returning {first} passes"
    assert _fails(fn.name, zeros, vectors), f"{fn.name}: returning zeros passes"


#: The data cases where the positive part clips a negative argument, so that a port without it
#: must fail (and the one beside them where nothing is clipped, which it must pass).
POSITIVE_PART_ACTIVE = ("positive-part-active", "negative-f", "positive-part-across-states")
POSITIVE_PART_INACTIVE = ("positive-part-inactive", "greedy", "exact-EX_VALUE", "exact-EX_OUTSIDE_START",
                          "exact-EX_VIOLATING_START")
#: "More than the tolerance" by a wide margin: a port without (.)_+ is off by at least this many
#: tolerances on each active case (it is off by 1e-2 to 2e-1 absolute, tolerances are ~1e-7).
MUTANT_MARGIN = 1000.0


def test_a_port_without_the_positive_part_fails_exactly_where_it_acts(vectors):
    """Side by side: dropping (.)_+ changes the optimum by more than 1000 tolerances on the cases
    where an argument is negative, and by less than the tolerance where none is (there it computes
    the same program). The literal formulation with (.)_+ passes all of them."""
    fn = by_name("problem_11_data_value")
    (res,) = run_cases(SimpleNamespace(problem_11_data_value=lambda **k: literal_problem_11(
        **k, positive_part=False)), vectors, [fn.name])
    by_slug = {c.id.split("/")[1]: c for c in res.cases}
    for slug in POSITIVE_PART_ACTIVE:
        assert not by_slug[slug].passed and by_slug[slug].ratio > MUTANT_MARGIN, slug
    for slug in POSITIVE_PART_INACTIVE:
        assert by_slug[slug].passed, (slug, by_slug[slug].reason)
    (ok,) = run_cases(SimpleNamespace(problem_11_data_value=literal_problem_11), vectors, [fn.name])
    assert ok.status == "pass", [(c.id, c.reason) for c in ok.failed]


def test_the_model_level_cases_cannot_see_the_positive_part(vectors):
    """On a model's exact constants (.)_+ never acts (test_exact), so a model-level port without it
    passes every problem_11_value case: the reason the data-level cases exist."""
    from fpo_ref import tabular as tab

    def no_positive_part(P, r, c, d_init, gamma, pi_k, delta):
        mdp = tab.FiniteMDP(P, r, c, d_init, gamma)
        region = tab.feasible_region(mdp, pi_k)
        reached = tab.reachable_set(mdp, pi_k, mdp.init_support)
        d = np.where(reached, np.clip(tab.state_distribution(mdp, pi_k, start=d_init), 0.0, None), 0.0)
        d_0 = np.where(reached, np.clip(tab.prefix_distribution(mdp, pi_k, start=d_init), 0.0, None), 0.0)
        f = np.where(region, 0.0, tab.cdf(mdp, pi_k))
        return literal_problem_11(f, tab.advantage(mdp, pi_k), tab.feasibility_advantage(mdp, pi_k), d, d_0,
                                  pi_k, gamma, delta, positive_part=False)

    (res,) = run_cases(SimpleNamespace(problem_11_value=no_positive_part), vectors, ["problem_11_value"])
    assert res.status == "pass", [(c.id, c.reason) for c in res.failed]


@pytest.mark.parametrize("name", ["problem_11_value", "problem_11_data_value"])
@pytest.mark.parametrize("error", [1e-2, 1e-3])
def test_a_relative_error_of_a_percent_or_a_permille_fails_every_problem_11_case(name, error, vectors):
    """The derived tolerances (docs/conformance.md) are below 1.3e-4 |v|: fpo-ref's optimum times
    1 + 1e-2 or 1 + 1e-3 fails every case."""
    port = SimpleNamespace(**{name: lambda **k: (1 + error) * getattr(REF, name)(**k)})
    (res,) = run_cases(port, vectors, [name])
    assert not any(c.passed for c in res.cases), [c.id for c in res.cases if c.passed]


def test_random_cases_of_the_data_program_catch_a_port_without_the_positive_part():
    """``check --random``'s draws of Problem (11)'s constants (estimates: F slightly below 0, A_F of
    either sign) catch the port without (.)_+ on some draws, and pass the literal formulation."""
    from fpo_ref.conformance.checker import run_case
    from fpo_ref.conformance.randomized import random_cases

    fn = by_name("problem_11_data_value")
    cases, _ = random_cases(fn, 25, 5)
    assert len(cases) >= 20
    literal = SimpleNamespace(problem_11_data_value=literal_problem_11)
    no_pp = SimpleNamespace(problem_11_data_value=lambda **k: literal_problem_11(**k, positive_part=False))
    assert all(run_case(literal, fn, c).passed for c in cases)
    assert sum(not run_case(no_pp, fn, c).passed for c in cases) >= 3

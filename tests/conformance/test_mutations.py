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
from fpo_ref.conformance.protocol import PROTOCOL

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

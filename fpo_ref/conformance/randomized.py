"""``check --random N``: fresh random cases, compared against fpo-ref on the fly.

Inputs are drawn with Hypothesis, from the strategies of :mod:`fpo_ref.conformance.strategies`
for the tabular functions (random finite MDPs with 2-6 states and policies of every kind; the
theorem checks of ``proofs_check`` draw from the same), from rollout strategies defined here for
the core functions (values with small denominators, episode ends and violations anywhere), and
for ``problem_11_data_value`` constants as estimates give them (``F`` slightly below 0 inside the
region, ``A_F`` of either sign). ``@seed`` makes the draw reproducible: the report prints the seed, and
``--random N --seed S`` draws the same cases again (with the same Hypothesis version). Everything
is in the package, so the mode runs from an installed wheel with Hypothesis (the ``conformance``
extra). The expected values are those of the built-in fpo-ref adapter in float64, and the
tolerances are those of the committed cases doubled (two float64 implementations, each within
the tolerance of the exact value, are within twice of each other); for Problem (11) the
multipliers that the tolerance needs are those of fpo-ref's solve.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from fpo_ref.conformance.encoding import encode, encode_bool
from fpo_ref.conformance.protocol import Function
from fpo_ref.conformance.tolerances import (
    EXACT,
    core_tolerance,
    program_11_tolerance,
    program_tolerance,
    tabular_tolerance,
)

__all__ = ["RANDOM_TOLERANCE_FACTOR", "random_cases", "strategies_available"]

#: Random cases compare two float64 implementations: twice the tolerance of the exact cases.
RANDOM_TOLERANCE_FACTOR = 2.0
_GAMMAS = (0.5, 2 / 3, 0.75, 0.9, 0.95, 0.99)
_LAMS = (0.0, 0.5, 0.9, 0.95, 1.0)


def strategies_available() -> str | None:
    """None if the random mode can run, else the reason it cannot."""
    try:
        import hypothesis  # noqa: F401
    except ImportError:
        return ("--random needs Hypothesis: pip install 'fpo-ref[conformance]' (or hypothesis, or "
                "fpo-ref's [test] extra)")
    return None


# ---------------------------------------------------------------------------------------------
# Strategies
# ---------------------------------------------------------------------------------------------


def _core_strategies() -> dict[str, Callable[[], Any]]:
    from hypothesis import strategies as st

    quarters = st.integers(-8, 8).map(lambda k: k / 4)
    eighths = st.integers(0, 8).map(lambda k: k / 8)
    f_like = st.integers(-2, 10).map(lambda k: k / 40)  # around eps in {0.05, 0.1, 0.2}, some < 0
    gammas = st.sampled_from(_GAMMAS)
    lams = st.sampled_from(_LAMS)
    epss = st.sampled_from((0.05, 0.1, 0.2))
    betas = st.sampled_from((0.001, 0.5, 1.0, 2.0, 3.7))

    @st.composite
    def shape(draw) -> tuple[int, ...]:
        n_steps = draw(st.integers(1, 12))
        n_envs = draw(st.sampled_from((0, 1, 2, 3)))
        return (n_steps,) if n_envs == 0 else (n_steps, n_envs)

    def arr(draw, elements, shp, p_one: float | None = None) -> np.ndarray:
        n = math.prod(shp)
        if p_one is not None:
            flags = draw(st.lists(st.integers(0, 99), min_size=n, max_size=n))
            return (np.array(flags) < 100 * p_one).astype(np.float64).reshape(shp)
        return np.array(draw(st.lists(elements, min_size=n, max_size=n)), dtype=np.float64).reshape(shp)

    @st.composite
    def gae(draw):
        s = draw(shape())
        return {"r": arr(draw, quarters, s), "v": arr(draw, quarters, s), "v_next": arr(draw, quarters, s),
                "terminated": arr(draw, None, s, 0.15), "truncated": arr(draw, None, s, 0.15),
                "gamma": draw(gammas), "lam": draw(lams)}

    @st.composite
    def cdf_gae(draw):
        s = draw(shape())
        return {"c": arr(draw, None, s, 0.2), "f": arr(draw, eighths, s), "f_next": arr(draw, eighths, s),
                "terminated": arr(draw, None, s, 0.15), "truncated": arr(draw, None, s, 0.15),
                "gamma": draw(gammas), "lam": draw(lams)}

    @st.composite
    def cdf_target(draw):
        s = draw(shape())
        return {"c": arr(draw, None, s, 0.3), "f_next": arr(draw, quarters, s), "gamma": draw(gammas),
                "clip": draw(st.booleans())}

    @st.composite
    def cdf_td_error(draw):
        s = draw(shape())
        return {"c": arr(draw, None, s, 0.3), "f": arr(draw, eighths, s), "f_next": arr(draw, eighths, s),
                "terminated": arr(draw, None, s, 0.2), "gamma": draw(gammas)}

    @st.composite
    def region_weight(draw):
        s = draw(shape())
        return {"f": arr(draw, f_like, s), "eps": draw(epss), "beta": draw(betas)}

    @st.composite
    def region_wise_advantage(draw):
        s = draw(shape())
        return {"adv_r": arr(draw, quarters, s), "adv_f": arr(draw, quarters, s), "f": arr(draw, f_like, s),
                "eps": draw(epss), "beta": draw(betas)}

    @st.composite
    def beta_args(draw):
        s = draw(shape())
        return {"f": arr(draw, f_like, s), "adv_f": arr(draw, st.integers(-4, 4).map(lambda k: k / 40), s),
                "ratio": arr(draw, st.integers(0, 8).map(lambda k: k / 4), s), "gamma": draw(gammas),
                "eps": draw(epss)}

    @st.composite
    def beta_step(draw):
        return {**draw(beta_args()), "beta": draw(st.sampled_from((0.001, 0.5, 2.0))),
                "lr": draw(st.sampled_from((0.0, 0.035, 1.0)))}

    @st.composite
    def feasibility_target(draw):
        s = draw(shape())
        return {"f_old": arr(draw, eighths, s), "adv_f": arr(draw, quarters, s), "clip": draw(st.booleans())}

    @st.composite
    def feasibility_loss(draw):
        s = draw(shape())
        return {"f_pred": arr(draw, eighths, s), "f_old": arr(draw, eighths, s),
                "adv_f": arr(draw, quarters, s),
                "clip_target": draw(st.booleans())}

    @st.composite
    def value_loss(draw):
        s = draw(shape())
        return {"v_pred": arr(draw, quarters, s), "v_old": arr(draw, quarters, s),
                "adv_r": arr(draw, quarters, s)}

    @st.composite
    def clipped_policy_loss(draw):
        s = draw(shape())
        return {"ratio": arr(draw, st.integers(0, 12).map(lambda k: k / 6), s), "adv": arr(draw, quarters, s),
                "clip": draw(st.sampled_from((0.1, 0.2, 0.3)))}

    @st.composite
    def lagrangian_advantage(draw):
        s = draw(shape())
        return {"adv_r": arr(draw, quarters, s), "adv_c": arr(draw, quarters, s),
                "multiplier": draw(st.sampled_from((0.0, 0.001, 0.5, 1.0, 3.5)))}

    @st.composite
    def released_advantage(draw):
        s = draw(shape())
        return {"adv_r": arr(draw, quarters, s), "adv_f": arr(draw, quarters, s),
                "adv_rc": arr(draw, quarters, s),
                "f_hat": arr(draw, f_like, s), "violating": arr(draw, None, s, 0.2), "eps": draw(epss),
                "beta": draw(betas), "lam_out": draw(st.sampled_from((0.0, 0.001, 0.5, 3.0)))}

    return {"gae": gae, "cdf_gae": cdf_gae, "cdf_target": cdf_target, "cdf_td_error": cdf_td_error,
            "region_weight": region_weight, "region_wise_advantage": region_wise_advantage,
            "beta_increment": beta_args, "beta_step": beta_step, "feasibility_target": feasibility_target,
            "feasibility_loss": feasibility_loss, "value_loss": value_loss,
            "clipped_policy_loss": clipped_policy_loss, "lagrangian_advantage": lagrangian_advantage,
            "released_advantage": released_advantage}


def _tabular_strategy(fn: Function):
    from hypothesis import strategies as st

    from fpo_ref.conformance import strategies

    @st.composite
    def draw_case(draw):
        mdp = draw(strategies.mdps(max_states=6, max_actions=3))
        inputs: dict[str, Any] = {"P": mdp.dense_P(), "r": np.array(mdp.r), "c": np.array(mdp.c),
                                  "d_init": np.array(mdp.d_init), "gamma": mdp.gamma}
        for name, _ in fn.params[5:]:
            if name in ("pi", "pi_k", "pi_0"):
                inputs[name] = draw(strategies.policies(mdp.n_states, mdp.n_actions))
            elif name == "gamma_c":
                inputs[name] = draw(st.sampled_from(strategies.GAMMAS))
            elif name == "start":
                bits = draw(st.lists(st.booleans(), min_size=mdp.n_states, max_size=mdp.n_states))
                inputs[name] = np.array(bits, dtype=bool)
            elif name == "delta":
                inputs[name] = draw(st.sampled_from((0.001, 0.05, 0.5)))
        return inputs

    return draw_case()


def _problem_11_data_strategy():
    """Constants of Problem (11) as estimates give them: 1-4 states, each inside the region
    (``f`` 0 or ``-1/40``, a critic slightly below 0) or outside (``f`` in {1/4, 1/2, 1}), positive
    weights ``d`` with ``d_0 = d`` inside and ``d_0 <= d`` outside, a full-support ``pi_k``,
    ``adv_r`` in quarters and ``adv_f`` in sixteenths of either sign, the first action of each
    state inside never with a positive argument (so that no state loses every action). The
    positive part then clips some arguments and fixes some actions at 0."""
    from hypothesis import strategies as st

    @st.composite
    def draw_case(draw):
        n_s, n_a = draw(st.integers(1, 4)), draw(st.integers(2, 3))
        gamma = draw(st.sampled_from((0.5, 0.75, 0.9)))
        inside = np.array(draw(st.lists(st.booleans(), min_size=n_s, max_size=n_s)))
        f = np.array([draw(st.sampled_from((0.0, -1 / 40))) if i else draw(st.sampled_from((0.25, 0.5, 1.0)))
                      for i in inside])
        weights = np.array(draw(st.lists(st.integers(1, 4), min_size=n_s, max_size=n_s)), dtype=float)
        d = weights / weights.sum()
        d_0 = np.where(inside, d, d * np.array(draw(st.lists(st.sampled_from((0.5, 1.0)), min_size=n_s,
                                                              max_size=n_s))))
        counts = np.array(draw(st.lists(st.integers(1, 3), min_size=n_s * n_a, max_size=n_s * n_a)),
                          dtype=float).reshape(n_s, n_a)
        pi_k = counts / counts.sum(axis=1, keepdims=True)
        adv_r = np.array(draw(st.lists(st.integers(-4, 4), min_size=n_s * n_a, max_size=n_s * n_a))
                         ).reshape(n_s, n_a) / 4
        adv_f = np.array(draw(st.lists(st.integers(-4, 4), min_size=n_s * n_a, max_size=n_s * n_a))
                         ).reshape(n_s, n_a) / 16
        adv_f[:, 0] = np.where(inside, -np.abs(adv_f[:, 0]), adv_f[:, 0])
        return {"f": f, "adv_r": adv_r, "adv_f": adv_f, "d": d, "d_0": d_0, "pi_k": pi_k, "gamma": gamma,
                "delta": draw(st.sampled_from((0.5, 1.0, 2.0)))}

    return draw_case()


def _draw(strategy, n: int, seed: int) -> list[dict]:
    from hypothesis import HealthCheck, Phase, Verbosity, given, settings
    from hypothesis import seed as hypothesis_seed

    drawn: list[dict] = []

    @hypothesis_seed(seed)
    @settings(max_examples=n, database=None, phases=[Phase.generate], deadline=None, derandomize=False,
              suppress_health_check=list(HealthCheck), verbosity=Verbosity.quiet)
    @given(strategy)
    def collect(example):
        drawn.append(example)

    collect()
    return drawn[:n]


# ---------------------------------------------------------------------------------------------
# Cases
# ---------------------------------------------------------------------------------------------


def _encode_inputs(fn: Function, inputs: dict) -> dict:
    out = {}
    for name, kind in fn.params:
        v = inputs[name]
        if kind in ("flag", "bool"):
            out[name] = encode_bool(v)
        else:
            out[name] = encode(np.asarray(v, dtype=np.float64).astype(object) if kind != "scalar"
                               else float(v))
    return out


def _program_11_step(fn: Function, inputs: dict):
    """fpo-ref's solve of a Problem (11) case (its multipliers give the tolerance)."""
    from fpo_ref.tabular import FiniteMDP, trust_region_program, trust_region_step

    if fn.name == "problem_11_data_value":
        return trust_region_program(**inputs)
    mdp = FiniteMDP(inputs["P"], inputs["r"], inputs["c"], inputs["d_init"], inputs["gamma"])
    return trust_region_step(mdp, inputs["pi_k"], inputs["delta"])


def _coefficient_sum(fn: Function, inputs: dict, step: Any) -> float:
    """``G = sum_x max_u |g(x, u)|`` over the actions of ``pi_k`` at states of positive weight."""
    from fpo_ref.tabular import (
        FiniteMDP,
        advantage,
        feasibility_advantage,
        prefix_distribution,
        state_distribution,
    )

    pi_k = inputs["pi_k"]
    if fn.name == "problem_11_data_value":
        adv_r, adv_f, w, w0 = inputs["adv_r"], inputs["adv_f"], inputs["d"], inputs["d_0"]
    else:
        mdp = FiniteMDP(inputs["P"], inputs["r"], inputs["c"], inputs["d_init"], inputs["gamma"])
        adv_r, adv_f = advantage(mdp, pi_k), feasibility_advantage(mdp, pi_k)
        w = np.clip(state_distribution(mdp, pi_k, start=mdp.d_init), 0.0, None)
        w0 = np.clip(prefix_distribution(mdp, pi_k, start=mdp.d_init), 0.0, None)
    inside = step.feasible_region_k
    g = np.where(inside, w, 0.0)[:, None] * adv_r - np.where(~inside, w0, 0.0)[:, None] * adv_f
    return float(np.sum(np.max(np.where((w[:, None] > 0) & (pi_k > 0), np.abs(g), 0.0), axis=1)))


def _tolerance(fn: Function, inputs: dict, step: Any = None) -> dict:
    if all(kind == "bool" for _, kind in fn.outputs):
        return {"float64": dict(EXACT)}
    if fn.layer == "core":
        tol = core_tolerance()
    elif fn.name.startswith("problem_11"):
        tol = program_11_tolerance(step.objective, (step.multiplier_inside, step.multiplier_outside),
                                   _coefficient_sum(fn, inputs, step))
    else:
        n_s, gamma = inputs["P"].shape[0], inputs["gamma"]
        scale = float(np.max(np.abs(inputs["r"]), initial=0.0))
        if fn.name.startswith("problem_") or fn.name == "fpi_fixed_point":
            tol = program_tolerance(gamma, 1 if fn.name == "problem_8_value" else scale)
        elif fn.name == "cost_value":
            tol = tabular_tolerance(n_s, max(gamma, inputs["gamma_c"]))
        else:
            tol = tabular_tolerance(n_s, gamma, scale if fn.name in ("value", "q_value", "advantage") else 1)
    return {prec: {k: v * RANDOM_TOLERANCE_FACTOR for k, v in t.items()} for prec, t in tol.items()}


def _expected(fn: Function, reference: Any, inputs: dict, step: Any = None) -> dict:
    args = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in inputs.items()}
    raw = getattr(reference, fn.name)(**args) if step is None else step.objective
    outputs = {"out": raw} if fn.single_output else dict(raw)
    masks: dict[str, Any] = {}
    if fn.name == "fpi_fixed_point":
        init = inputs["d_init"] > 0
        region = np.asarray(reference.max_feasible_region(inputs["P"], inputs["r"], inputs["c"],
                                                          inputs["d_init"], inputs["gamma"]))
        masks = {"feasible_region": init, "value": init & region, "cdf": init & ~region}
    out = {}
    for name, kind in fn.outputs:
        value = np.asarray(outputs[name])
        if kind == "bool":
            out[name] = encode_bool(value.astype(bool), masks.get(name))
        else:
            out[name] = encode(value.astype(np.float64).astype(object), masks.get(name))
    return out


def random_cases(fn: Function, n: int, seed: int) -> tuple[list[dict], int]:
    """``n`` random cases of ``fn`` (fewer if the reference rejects some draws) and how many it
    rejected."""
    from fpo_ref.conformance.builtin import adapter as reference

    if not hasattr(reference, fn.name) or fn.layer == "pipeline":  # the whole update has fixed cases only
        return [], 0
    if fn.layer == "core":
        strategy = _core_strategies()[fn.name]()
    elif fn.name == "problem_11_data_value":
        strategy = _problem_11_data_strategy()
    else:
        strategy = _tabular_strategy(fn)
    cases, rejected = [], 0
    for i, inputs in enumerate(_draw(strategy, n, seed)):
        try:
            step = _program_11_step(fn, inputs) if fn.name.startswith("problem_11") else None
            expected = _expected(fn, reference, inputs, step)
            tolerance = _tolerance(fn, inputs, step)
        except Exception:  # a draw the reference cannot handle (e.g. an infeasible program) is skipped
            rejected += 1
            continue
        cases.append({"id": f"{fn.name}/random-{seed}-{i}", "description": "random case", "paper": fn.paper,
                      "inputs": _encode_inputs(fn, inputs), "expected": expected, "tolerance": tolerance})
    return cases, rejected

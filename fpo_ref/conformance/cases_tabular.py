"""The cases of the tabular functions: seeded random models and the paper's counterexamples.

Expected values come from :mod:`fpo_ref.conformance.exact_tabular` (exact rationals; Problem (11)
in 40-digit Decimal). Case ids name the model: ``random-s5a2-seed104`` (a seeded random model with
5 states and 2 actions) or the model's name in docs/findings.md (``F-L6-1``, ``EX_VALUE``, ...),
with the policy appended where a model has several (``F-L6-1-pi_tilde``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from fractions import Fraction

import numpy as np

from fpo_ref.conformance import exact_tabular as ex
from fpo_ref.conformance.build import A, make_case
from fpo_ref.conformance.exact_tabular import Model
from fpo_ref.conformance.models import NamedModel, findings_models, random_model, random_policy, safe_policy
from fpo_ref.conformance.protocol import by_name
from fpo_ref.conformance.rational import StableRng
from fpo_ref.conformance.tolerances import (
    EXACT,
    program_11_tolerance,
    program_tolerance,
    tabular_tolerance,
)

__all__ = ["TABULAR_BUILDERS", "tabular_cases"]

#: Seeded random (model, policy) pairs of the evaluation cases: (seed, S, A, gamma, policy kind).
RANDOM_EVAL = (
    (101, 2, 2, "1/2", "full"),
    (102, 3, 2, "3/4", "sparse"),
    (103, 4, 3, "9/10", "deterministic"),
    (104, 5, 2, "19/20", "full"),
    (105, 6, 3, "99/100", "sparse"),
    (106, 8, 2, "9/10", "full"),
    (107, 8, 3, "19/20", "deterministic"),
)


def _mdp_inputs(m: Model) -> dict:
    return {"P": m.P, "r": m.r, "c": m.c, "d_init": m.d_init, "gamma": m.gamma}


def _scale(m: Model) -> Fraction:
    return max((abs(v) for v in m.r.reshape(-1)), default=Fraction(0))


def _random_pairs() -> Iterator[tuple[str, Model, np.ndarray, str]]:
    for seed, n_s, n_a, gamma, kind in RANDOM_EVAL:
        m = random_model(seed, n_s, n_a, Fraction(gamma), safe_sink=seed % 2 == 0)
        pi = random_policy(seed + 1000, n_s, n_a, kind)
        yield f"random-s{n_s}a{n_a}-seed{seed}", m, pi, f"seeded random model, {kind} policy, gamma {gamma}"


def _named(names: tuple[str, ...], policy: str | None = None) -> Iterator[tuple[str, Model, np.ndarray, str]]:
    """(slug, model, policy, description) for each named model and each of its policies."""
    models = findings_models()
    for name in names:
        nm: NamedModel = models[name]
        for pol_name, pi in nm.policies.items():
            if policy is not None and pol_name != policy:
                continue
            slug = name if len(nm.policies) == 1 else f"{name}-{pol_name}"
            yield slug, nm.model, pi, f"[{nm.finding}] {nm.description}; policy {pol_name}"


_PAPER = {
    "value": "Eq. (1)", "q_value": "Q^pi (Sec. 3.1)", "advantage": "A^pi = Q^pi - V^pi",
    "cdf": "Definition 4", "feasibility_advantage": "Theorem 2 (A_F)", "cost_value": "Sec. 4.2 (CVF)",
    "state_distribution": "Sec. 4.2 (d^pi, row convention, (1 - gamma) included)",
    "prefix_distribution": "Sec. 4.2 (d_0^pi, the first violating state included)",
}


def _evaluation(name: str, exact: Callable[[Model, np.ndarray], np.ndarray], scaled: bool,
                named: tuple[str, ...]) -> list[dict]:
    fn = by_name(name)
    cases = []
    for slug, m, pi, desc in [*_random_pairs(), *_named(named)]:
        inputs = {**_mdp_inputs(m), "pi": pi}
        tol = tabular_tolerance(m.n_states, m.gamma, _scale(m) if scaled else 1)
        cases.append(make_case(fn, slug, desc, _PAPER[name], inputs, {"out": exact(m, pi)}, tol))
    return cases


def _value() -> list[dict]:
    return _evaluation("value", ex.value, True,
                       ("EX_VALUE", "EX_SHIFT", "EX_OUTSIDE_START", "EX_PACKAGE_STEP"))


def _q_value() -> list[dict]:
    return _evaluation("q_value", ex.q_value, True, ("EX_VALUE", "EX_SHIFT", "EX_OUTSIDE_START"))


def _advantage() -> list[dict]:
    return _evaluation("advantage", ex.advantage, True,
                       ("EX_VALUE", "EX_SHIFT", "EX_OUTSIDE_START", "EX_VIOLATING_START"))


def _cdf() -> list[dict]:
    return _evaluation("cdf", ex.cdf, False,
                       ("F-L5-1", "F-L6-1", "F-L7-1-lower", "F-L7-1-upper", "slow-leak", "EX_OUTSIDE_ONLY"))


def _feasibility_advantage() -> list[dict]:
    return _evaluation("feasibility_advantage", ex.feasibility_advantage, False,
                       ("F-L6-1", "F-L7-1-lower", "F-L7-1-upper", "EX_VALUE", "EX_OUTSIDE_START"))


def _state_distribution() -> list[dict]:
    return _evaluation("state_distribution", ex.state_distribution, False,
                       ("F-L5-1", "EX_OUTSIDE_START", "EX_VIOLATING_START"))


def _prefix_distribution() -> list[dict]:
    return _evaluation("prefix_distribution", ex.prefix_distribution, False,
                       ("F-L5-1", "F-L6-1", "F-L7-1-upper", "F-L8-1", "EX_VIOLATING_START"))


def _cost_value() -> list[dict]:
    fn = by_name("cost_value")
    cases = []
    for i, (slug, m, pi, desc) in enumerate([*_random_pairs(), *_named(("slow-leak", "F-L6-1"))]):
        for gamma_c in dict.fromkeys((m.gamma, Fraction(19, 20)) if i % 2 == 0 else (m.gamma,)):
            tag = "" if gamma_c == m.gamma else "-gamma_c-0.95"
            tol = tabular_tolerance(m.n_states, max(m.gamma, gamma_c))
            cases.append(make_case(fn, slug + tag, f"{desc}; gamma_c = {gamma_c}", _PAPER["cost_value"],
                                   {**_mdp_inputs(m), "pi": pi, "gamma_c": gamma_c},
                                   {"out": ex.cost_value(m, pi, gamma_c)}, tol))
    return cases


def _reachable_set() -> list[dict]:
    fn = by_name("reachable_set")
    cases = []
    for i, (slug, m, pi, desc) in enumerate([*_random_pairs(), *_named(("EX_UNREACHED", "F-L8-1"))]):
        starts = {"from-0": [0], "from-last": [m.n_states - 1]}
        if i % 2 == 0:
            starts["from-init"] = [int(x) for x in np.flatnonzero([d > 0 for d in m.d_init])]
        for tag, states in starts.items():
            start = np.zeros(m.n_states, dtype=bool)
            start[states] = True
            cases.append(make_case(fn, f"{slug}-{tag}", f"{desc}; start states {states}", "Definition 1",
                                   {**_mdp_inputs(m), "pi": pi, "start": start},
                                   {"out": ex.reachable_set(m, pi, start)}, {"float64": dict(EXACT)}))
    return cases


def _feasible_region() -> list[dict]:
    fn = by_name("feasible_region")
    cases = []
    named = ("EX_UNREACHED", "EX_UNREACHED_UNSAFE", "EX_OUTSIDE_ONLY", "EX_PACKAGE_STEP", "F-L7-1-upper")
    for slug, m, pi, desc in [*_random_pairs(), *_named(named)]:
        cases.append(make_case(fn, slug, desc, "Definition 2", {**_mdp_inputs(m), "pi": pi},
                               {"out": ex.feasible_region(m, pi)}, {"float64": dict(EXACT)}))
    return cases


def _model_only(name: str, exact: Callable[[Model], np.ndarray], paper: str,
                named: tuple[str, ...]) -> list[dict]:
    fn = by_name(name)
    models = [(slug, m, desc.split(",")[0]) for slug, m, _, desc in _random_pairs()]
    found = findings_models()
    models += [(n, found[n].model, f"[{found[n].finding}] {found[n].description}") for n in named]
    return [make_case(fn, slug, desc, paper, _mdp_inputs(m), {"out": exact(m)}, {"float64": dict(EXACT)})
            for slug, m, desc in models]


def _max_feasible_region() -> list[dict]:
    return _model_only("max_feasible_region", ex.max_feasible_region, "Sec. 4.1 (M)",
                       ("EX_UNREACHED", "EX_OUTSIDE_ONLY", "EX_UNVISITED", "F-L8-1"))


def _absorbing_mdp() -> list[dict]:
    return _model_only("absorbing_mdp", ex.absorbing_P, "Definition 5", ("F-L5-1", "F-L8-1", "EX_VALUE"))


# ---------------------------------------------------------------------------------------------
# Problems (7), (8), (10), (11) and FPI
# ---------------------------------------------------------------------------------------------


def _problem_models() -> list[tuple[str, Model, np.ndarray, str]]:
    """Seeded random models with a safe sink, where X_init meets both the region of pi_k and its
    complement; pi_k is a random policy projected onto the actions that keep M (so X^pi_k = M) or,
    for every second model, left as drawn."""
    out = []
    seed = 300
    gammas = ("1/2", "3/4", "9/10", "19/20", "99/100", "9/10", "3/4", "1/2")
    sizes = ((3, 2), (4, 2), (5, 3), (6, 2), (8, 3), (7, 2), (8, 2), (5, 2))
    for (n_s, n_a), gamma in zip(sizes, gammas, strict=True):
        while True:
            seed += 1
            m = random_model(seed, n_s, n_a, Fraction(gamma), safe_sink=True)
            pi = random_policy(seed + 1000, n_s, n_a, "full")
            projected = len(out) % 2 == 0
            if projected:
                pi = safe_policy(m, pi)
            init = np.array([d > 0 for d in m.d_init])
            region = ex.feasible_region(m, pi)
            if (init & region).any() and (init & ~region).any() and ex.max_feasible_region(m).sum() > 1:
                kind = "projected onto M's safe actions" if projected else "full support"
                out.append((f"random-s{n_s}a{n_a}-seed{seed}", m, pi,
                            f"seeded random model with a safe sink, pi_k {kind}, gamma {gamma}"))
                break
    return out


_PROBLEM_NAMED = ("EX_UNREACHED", "EX_OUTSIDE_ONLY", "EX_PACKAGE_STEP", "EX_VALUE", "EX_OUTSIDE_START",
                  "EX_VIOLATING_START")


def _problem(name: str, value: Callable[[Model, np.ndarray], Fraction], paper: str) -> list[dict]:
    fn = by_name(name)
    cases = []
    for slug, m, pi, desc in [*_problem_models(), *_named(_PROBLEM_NAMED)]:
        scale = _scale(m) if name != "problem_8_value" else 1
        cases.append(make_case(fn, slug, desc, paper, {**_mdp_inputs(m), "pi_k": pi}, {"out": value(m, pi)},
                               program_tolerance(m.gamma, scale)))
    return cases


def _problem_7() -> list[dict]:
    return _problem("problem_7_value", ex.problem_7, "Problem (7); Theorem 1")


def _problem_8() -> list[dict]:
    return _problem("problem_8_value", ex.problem_8, "Problem (8); docs/findings.md F-TAB-2")


def _problem_10() -> list[dict]:
    return _problem("problem_10_value", lambda m, pi: ex.problem_7(m, pi) - ex.problem_8(m, pi),
                    "Problem (10) = (7) - (8) at the shared solution (Theorem 1, Corollary 1)")


def _program_11_tolerance(sol: ex.Program11) -> dict:
    return program_11_tolerance(sol.value, sol.multipliers, sol.coefficient_sum)


def _problem_11() -> list[dict]:
    fn = by_name("problem_11_value")
    cases = []
    named = [*_named(("EX_VALUE", "EX_OUTSIDE_START", "EX_VIOLATING_START", "EX_SHIFT", "EX_UNVISITED"))]
    for slug, m, pi, desc in named:
        for delta, tag in ((Fraction(1, 1000), "delta-0.001"), (Fraction(1, 2), "delta-0.5")):
            sol = ex.problem_11_solution(m, pi, delta)
            cases.append(make_case(fn, f"{slug}-{tag}", f"{desc}; delta = {delta}", "Problem (11); App. A.3",
                                   {**_mdp_inputs(m), "pi_k": pi, "delta": delta}, {"out": sol.value},
                                   _program_11_tolerance(sol)))
    for slug, m, pi, delta, desc in _problem_11_random():
        sol = ex.problem_11_solution(m, pi, delta)
        cases.append(make_case(fn, slug, desc, "Problem (11)", {**_mdp_inputs(m), "pi_k": pi, "delta": delta},
                               {"out": sol.value}, _program_11_tolerance(sol)))
    return cases


def _problem_11_random() -> list[tuple[str, Model, np.ndarray, Fraction, str]]:
    out = []
    for seed, n_s, n_a, gamma, safe in ((401, 3, 2, "1/2", False), (402, 4, 3, "3/4", True),
                                        (403, 5, 2, "9/10", True), (404, 6, 3, "19/20", False)):
        m = random_model(seed, n_s, n_a, Fraction(gamma), safe_sink=safe)
        pi = random_policy(seed + 1000, n_s, n_a, "full")
        delta = Fraction(1, 20)
        out.append((f"random-s{n_s}a{n_a}-seed{seed}", m, pi, delta,
                    f"seeded random model, full-support pi_k, gamma {gamma}; delta = {delta}"))
    return out


#: The smallest |f + adv_f/(1 - gamma)| of a nonzero argument of the positive part in the data
#: cases: far from 0, so that float64 inputs (``1/3`` rounded) cannot flip its sign.
_ARGUMENT_MARGIN = Fraction(1, 1000)


def _data_case(fn, slug: str, description: str, data: dict) -> dict:
    """One case of ``problem_11_data_value``; checks that every argument of the positive part (at
    the states inside, ``f <= 0``) is 0 (``f = adv_f = 0``) or at least ``_ARGUMENT_MARGIN`` away
    from 0."""
    f, adv_f, gamma = data["f"], data["adv_f"], data["gamma"]
    for x in np.flatnonzero([v <= 0 for v in f]):
        for u in range(adv_f.shape[1]):
            arg = f[x] + adv_f[x, u] / (1 - gamma)
            if not (f[x] == 0 and adv_f[x, u] == 0) and abs(arg) < _ARGUMENT_MARGIN:
                raise ValueError(f"{slug}: the positive part's argument at ({x}, {u}) is {arg}, too close "
                                 "to 0")
    sol = ex.problem_11_data(**data)
    return make_case(fn, slug, description, "Problem (11)", dict(data), {"out": sol.value},
                     _program_11_tolerance(sol))


def _pp_base(**changes) -> dict:
    """Three states, three actions, gamma 1/2: state 0 inside (F = 0), state 1 outside (F = 1/2),
    state 2 unreached (d = d_0 = 0). At state 0 the argument of the positive part is 1/4 for u1 (so
    u1 is fixed at 0) and 0 for u2."""
    base = {
        "f": A([0, "1/2", 0]),
        "adv_r": A([[0, "1/2", "1/4"], ["1/4", "-1/4", 0], [1, -1, 0]]),
        "adv_f": A([[0, "1/8", 0], ["-1/4", "1/8", "1/8"], ["1/4", "1/4", 0]]),
        "d": A(["3/5", "2/5", 0]),
        "d_0": A(["3/5", "1/5", 0]),
        "pi_k": A([["1/2", "1/4", "1/4"], ["1/3", "1/3", "1/3"], ["1/2", "1/2", 0]]),
        "gamma": Fraction(1, 2),
        "delta": Fraction(3, 5),
    }
    for key, value in changes.items():
        base[key] = value if isinstance(value, Fraction) else A(value)
    return base


def _estimated_constants(seed: int, n_s: int, n_a: int, gamma: str) -> tuple[str, dict, str]:
    """A seeded model's exact constants for a ``pi_k`` that keeps the maximal feasible region, with
    ``F`` and ``A_F`` turned into estimates: ``F = -1/40`` at every second state of the region (a
    critic slightly below 0) and ``A_F`` moved by ``-1/16``, 0 or ``+1/16`` per pair. The first seed
    from ``seed`` on where the region and its complement both carry weight, the program stays
    feasible, and the positive part has arguments of both signs on ``supp pi_k`` inside the region."""
    for s in range(seed, seed + 200):
        m = random_model(s, n_s, n_a, Fraction(gamma), safe_sink=True)
        pi = safe_policy(m, random_policy(s + 1000, n_s, n_a, "full"))
        k = ex.problem_11_constants(m, pi)
        rng = StableRng(s + 2000)
        f, adv_f = k["f"].copy(), k["adv_f"].copy()
        inside = [x for x in range(n_s) if f[x] == 0 and k["d"][x] > 0]
        if not inside or all(f[x] == 0 or k["d"][x] == 0 for x in range(n_s)):
            continue
        for i, x in enumerate(inside):
            if i % 2 == 1:
                f[x] = Fraction(-1, 40)
        for x in range(n_s):
            for u in range(n_a):
                adv_f[x, u] += Fraction(rng.integers(-1, 2), 16)
        args = [f[x] + adv_f[x, u] / (1 - m.gamma) for x in inside for u in range(n_a) if pi[x, u] > 0]
        if not (any(a < 0 for a in args) and any(a > 0 for a in args)):
            continue
        data = {**k, "f": f, "adv_f": adv_f, "pi_k": pi, "gamma": m.gamma, "delta": Fraction(1, 2)}
        try:
            ex.problem_11_data(**data)
        except ValueError:
            continue
        return (f"estimated-s{n_s}a{n_a}-seed{s}", data,
                f"seeded random model {s} (S = {n_s}, A = {n_a}, gamma {gamma}), pi_k keeping the maximal "
                "feasible region: its exact d, d_0 and A with estimated F (-1/40 at every second state of "
                "the region) and A_F (moved by -1/16, 0 or 1/16); the positive part clips some arguments")
    raise AssertionError(f"no seed from {seed} gives a usable estimated-constants case")  # pragma: no cover


def _problem_11_data() -> list[dict]:
    fn = by_name("problem_11_data_value")
    same = "the same optimum as positive-part-inactive, since (.)_+ clips the negative argument"
    cases = [
        _data_case(fn, "positive-part-inactive", "state 0 inside with arguments (0, 1/4, 0): (.)_+ changes "
                   "nothing, u1 is fixed at 0 with or without it; state 1 outside, state 2 unreached",
                   _pp_base()),
        _data_case(fn, "positive-part-active", "as positive-part-inactive with A_F(0, u0) = -1/8, argument "
                   f"-1/4: {same}; without it u0 would pay for u1 (pi(u1) <= pi(u0))",
                   _pp_base(adv_f=[["-1/8", "1/8", 0], ["-1/4", "1/8", "1/8"], ["1/4", "1/4", 0]])),
        _data_case(fn, "negative-f", "as positive-part-inactive with F(0) = -1/20 (a critic below 0: still "
                   f"inside, 1[F <= 0]), arguments (-1/20, 1/5, -1/20): {same}",
                   _pp_base(f=["-1/20", "1/2", 0])),
        _data_case(fn, "greedy", "positive-part-inactive with delta = 4: the greedy policy on the free "
                   "actions fits both budgets, the optimum is the rational 1/5", _pp_base(delta=Fraction(4))),
        _data_case(fn, "positive-part-across-states",
                   "two states inside: state 0's argument -1/2 (u0) would pay for state 1's 1/4 (u0) without "
                   "(.)_+; with it state 1's u0 is fixed at 0",
                   {"f": A([0, 0]), "adv_r": A([[0, "1/8"], ["1/2", 0]]),
                    "adv_f": A([["-1/4", 0], ["1/8", 0]]), "d": A(["1/2", "1/2"]), "d_0": A(["1/2", "1/2"]),
                    "pi_k": A([["1/2", "1/2"], ["1/4", "3/4"]]), "gamma": Fraction(1, 2),
                    "delta": Fraction(1)}),
    ]
    for slug, m, pi, desc in _named(("EX_VALUE", "EX_OUTSIDE_START", "EX_VIOLATING_START")):
        delta = Fraction(1, 2)
        data = {**ex.problem_11_constants(m, pi), "pi_k": pi, "gamma": m.gamma, "delta": delta}
        cases.append(_data_case(fn, f"exact-{slug}", f"the exact constants of {desc}; delta = {delta}: the "
                                f"optimum of problem_11_value/{slug}-delta-0.5", data))
    for seed, n_s, n_a, gamma in ((411, 4, 3, "3/4"), (421, 5, 3, "9/10"), (431, 6, 2, "19/20")):
        slug, data, desc = _estimated_constants(seed, n_s, n_a, gamma)
        cases.append(_data_case(fn, slug, desc, data))
    return cases


def _fpi() -> list[dict]:
    fn = by_name("fpi_fixed_point")
    cases = []
    pairs = [*_problem_models()[:4], *_named(("EX_UNREACHED_UNSAFE", "EX_UNREACHED", "EX_OUTSIDE_ONLY",
                                               "EX_PACKAGE_STEP", "EX_VALUE"))]
    for slug, m, pi, desc in pairs:
        lim = ex.fpi_limit(m)
        init, region = lim.init, lim.max_region
        masks = {"feasible_region": init, "value": init & region, "cdf": init & ~region,
                 "objective_10": None}
        expected = {"feasible_region": lim.region, "value": lim.value, "cdf": lim.cdf,
                    "objective_10": lim.objective_10}
        tol = program_tolerance(m.gamma, _scale(m))
        cases.append(make_case(fn, slug, desc + "; compared on X_init (region), X_init & M (value), "
                               "X_init \\ M (CDF)", "Sec. 4.1 (FPI); docs/findings.md F-FPI-2",
                               {**_mdp_inputs(m), "pi_0": pi}, expected, tol, masks))
    return cases


TABULAR_BUILDERS: dict[str, Callable[[], list[dict]]] = {
    "value": _value,
    "q_value": _q_value,
    "advantage": _advantage,
    "cdf": _cdf,
    "feasibility_advantage": _feasibility_advantage,
    "cost_value": _cost_value,
    "reachable_set": _reachable_set,
    "feasible_region": _feasible_region,
    "max_feasible_region": _max_feasible_region,
    "state_distribution": _state_distribution,
    "prefix_distribution": _prefix_distribution,
    "absorbing_mdp": _absorbing_mdp,
    "problem_7_value": _problem_7,
    "problem_8_value": _problem_8,
    "problem_10_value": _problem_10,
    "problem_11_value": _problem_11,
    "problem_11_data_value": _problem_11_data,
    "fpi_fixed_point": _fpi,
}


def tabular_cases(name: str) -> list[dict]:
    """The cases of the tabular function ``name``."""
    return TABULAR_BUILDERS[name]()

"""The small MDPs of the tabular cases: the paper's counterexamples and seeded random models.

The named models are those of ``docs/findings.md`` (ids in brackets), written from the text of
each finding: every number is a small rational, so the expected values are exact.
Random models are drawn with :class:`~fpo_ref.conformance.rational.StableRng` (a fixed
SplitMix64 stream, independent of the numpy version): 2-8 states, 2-3 actions,
1-3 successors per pair and probabilities, rewards and discounts with small denominators.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from fpo_ref.conformance.exact_tabular import Model, feasible_region, max_feasible_region
from fpo_ref.conformance.rational import StableRng, fr_array

__all__ = ["NamedModel", "findings_models", "random_model", "random_policy", "safe_policy"]

_DENOMS = (1, 2, 3, 4, 5, 6, 8)
#: Discounts of the random models, Table 1's 0.95 and 0.99 among them.
GAMMAS = (Fraction(1, 2), Fraction(3, 4), Fraction(9, 10), Fraction(19, 20), Fraction(99, 100))


@dataclass(frozen=True, eq=False)
class NamedModel:
    """A model, its named policies and where it comes from."""

    name: str
    model: Model
    policies: dict[str, np.ndarray] = field(default_factory=dict)
    finding: str = ""
    description: str = ""


def _unit(i: int, n: int) -> list[int]:
    return [int(j == i) for j in range(n)]


def _model(P, r, c, d_init, gamma) -> Model:
    return Model(fr_array(P), fr_array(r), fr_array(c), fr_array(d_init), Fraction(gamma))


def findings_models() -> dict[str, NamedModel]:
    """The counterexample models of docs/findings.md, by name."""
    half = "1/2"
    uniform2 = lambda s: fr_array([[half, half]] * s)  # noqa: E731
    out: dict[str, NamedModel] = {}

    def add(nm: NamedModel) -> None:
        out[nm.name] = nm

    add(NamedModel(
        "F-L5-1", _model([[_unit(0, 2)] * 2, [_unit(0, 2)] * 2], [[0, 0], [0, 0]], [1, 0], [1, 0], half),
        {"pi": uniform2(2)}, "F-L5-1",
        "S = 2, c = (1, 0), every transition to state 0, pi uniform, gamma = 1/2: from the violating "
        "state the prefix distribution is (1 - gamma) e_0 (Lemma 5's path expansion says otherwise)"))
    add(NamedModel(
        "F-L6-1", _model([[_unit(0, 2), _unit(1, 2)], [_unit(0, 2), _unit(0, 2)]], [[0, 0], [0, 0]],
                         [0, 1], [1, 0], half),
        {"pi": uniform2(2), "pi_tilde": fr_array([["1/3", "2/3"], [half, half]])}, "F-L6-1",
        "S = 2, c = (0, 1); at 0, u0 stays and u1 violates; state 1 returns to 0; gamma = 1/2: "
        "F^pi(0) = 1/3, F^pi~(0) = 2/5"))
    add(NamedModel(
        "F-L7-1-lower",
        _model([[_unit(0, 2)] * 4, [_unit(0, 2)] * 3 + [_unit(1, 2)]], [[0] * 4, [0] * 4], [1, 0], [1, 0],
               half),
        {"pi": fr_array([[1, 0, 0, 0], [1, 0, 0, 0]]), "pi_tilde": fr_array([["1/4"] * 4] * 2)}, "F-L7-1",
        "S = 2, A = 4, c = (1, 0); all transitions to state 0 except state 1's u3, which stays; pi takes "
        "u0, pi~ is uniform; gamma = 1/2 (the importance-ratio lower bound of Lemma 7 fails)"))
    add(NamedModel(
        "F-L7-1-upper",
        _model([[_unit(0, 2), _unit(1, 2)], [_unit(1, 2), _unit(1, 2)]], [[0, 0], [0, 0]], [0, 1], [1, 0],
               half),
        {"pi": fr_array([[1, 0], [1, 0]]), "pi_tilde": fr_array([[half, half], [1, 0]])}, "F-L7-1",
        "S = 2, c = (0, 1); at 0, u0 stays and u1 violates; state 1 absorbing; pi takes u0, pi~ mixes at "
        "0: F^pi~(0) = 1/3, A_F^pi(0, .) = (0, 1/2), d_0^pi(0|0) = 1, d_0^pi~(0|0) = 2/3"))
    p8 = [[_unit(0, 8)] * 2 for _ in range(8)]
    p8[7][1] = _unit(2, 8)
    pi8 = [[half, half] for _ in range(8)]
    pt8 = [row[:] for row in pi8]
    pt8[2] = pt8[7] = ["1/3", "2/3"]
    add(NamedModel(
        "F-L8-1", _model(p8, [[0, 0]] * 8, _unit(0, 8), _unit(0, 8), half),
        {"pi": fr_array(pi8), "pi_tilde": fr_array(pt8)}, "F-L8-1",
        "S = 8, c = e_0, every transition to state 0 except state 7's u1, which goes to state 2; pi "
        "uniform, pi~ = (1/3, 2/3) at states 2 and 7; gamma = 1/2 (Lemma 8's last equality)"))
    add(NamedModel(
        "EX_VALUE", _model([[_unit(0, 2), _unit(1, 2)], [_unit(1, 2), _unit(1, 2)]], [[0, 1], [0, 0]],
                           [0, 1], [1, 0], half),
        {"pi_k": uniform2(2)}, "F-A3-1",
        "S = 2; at the start 0, u0 loops (r = 0) and u1 goes to the violating absorbing state 1 (r = 1); "
        "pi_k uniform, gamma = 1/2: A^pi_k(0, .) = (-1/3, 1/3)"))
    add(NamedModel(
        "EX_OUTSIDE_START",
        _model([[[0, half, half], _unit(2, 3)], [_unit(1, 3)] * 2, [_unit(2, 3)] * 2],
               [[0, 0], [0, 0], [0, 1]], [0, 1, 0], [half, 0, half], half),
        {"pi_k": fr_array([[1, 0], [1, 0], [half, half]])}, "F-A3-2",
        "S = 3; state 0 (d_init 1/2) goes to the violating absorbing 1 or to 2 with probability 1/2 "
        "(u0) or to 2 (u1); state 2 (d_init 1/2) safe and absorbing with r = (0, 1); gamma = 1/2: "
        "X^pi_k = {2} is visited from the outside start 0"))
    add(NamedModel(
        "EX_VIOLATING_START",
        _model([[_unit(0, 2)] * 2, [_unit(0, 2)] * 2], [[0, "1/4"], [0, 0]], [0, 1], [half, half], half),
        {"pi_k": uniform2(2)}, "F-A3-3",
        "S = 2; state 0 safe, both actions loop, r = (0, 1/4); state 1 violates and moves to 0; d_init "
        "and pi_k uniform, gamma = 1/2: the start 1 visits X^pi_k = {0} after its violation"))
    add(NamedModel(
        "EX_SHIFT", _model([[_unit(0, 2), _unit(1, 2)], [_unit(1, 2)] * 2], [[0, 1], [0, 0]], [0, 0],
                           [1, 0], half),
        {"pi_k": uniform2(2)}, "F-A3-4",
        "S = 2, no violating state; at the start 0, u0 loops (r = 0), u1 moves to the absorbing 1 "
        "(r = 1); pi_k uniform, gamma = 1/2"))
    add(NamedModel(
        "EX_UNVISITED",
        _model([[_unit(0, 3)] * 2, [_unit(1, 3), _unit(2, 3)], [_unit(2, 3)] * 2], [[0, 1], [0, 0], [0, 0]],
               [0, 0, 1], [1, 0, 0], half),
        {"pi_k": fr_array([[half, half], [1, 0], [1, 0]])}, "F-A3-5",
        "S = 3; the start 0 is safe and absorbing with r = (0, 1); state 1 (never visited) loops with u0 "
        "or goes to the violating absorbing 2 with u1; gamma = 1/2"))
    unreached = _model([[_unit(0, 3)] * 2, [_unit(1, 3), _unit(2, 3)], [_unit(2, 3)] * 2],
                       [[0, 0], [0, -1], [0, 0]], [0, 0, 1], [1, 0, 0], half)
    add(NamedModel(
        "EX_UNREACHED", unreached,
        {"pi_k": fr_array([[1, 0], [1, 0], [1, 0]])}, "F-FPI-1",
        "S = 3; the start 0 is safe and absorbing; state 1 (never reached) loops with u0 (r = 0) or "
        "goes to the violating absorbing 2 with u1 (r = -1); gamma = 1/2: O is empty"))
    add(NamedModel(
        "EX_UNREACHED_UNSAFE", unreached,
        {"pi_0": fr_array([[1, 0], [0, 1], [1, 0]])}, "F-FPI-2",
        "EX_UNREACHED with pi_0 taking u1 at state 1: FPI stops at once with X^pi_K = {0} != M = {0, 1} "
        "and V(1) = -1 < 0 = V*_M(1); on X_init the limit is the optimum"))
    add(NamedModel(
        "EX_OUTSIDE_ONLY",
        _model([[[0, half, half], _unit(1, 3)], [_unit(1, 3)] * 2, [_unit(2, 3)] * 2],
               [[0, 0], [1, 0], [0, 0]], [0, 0, 1], [1, 0, 0], half),
        {"pi_k": fr_array([[1, 0], [1, 0], [1, 0]])}, "F-FPI-1",
        "S = 3; the start 0 goes with u0 to the violating absorbing 2 or to 1 (1/2 each), with u1 to 1; "
        "state 1 safe and absorbing with r = (1, 0); gamma = 1/2: X^pi_k = {1} is reached only from "
        "outside"))
    add(NamedModel(
        "EX_PACKAGE_STEP",
        _model([[_unit(2, 3), _unit(1, 3)], [_unit(1, 3)] * 2, [_unit(2, 3)] * 2],
               [[0, 0], [0, 1], [0, 0]], [0, 0, 1], [1, 0, 0], half),
        {"pi_k": fr_array([[half, half], [half, half], [1, 0]])}, "F-FPI-1",
        "S = 3; the start 0 goes to the violating absorbing 2 (u0) or to 1 (u1); state 1 safe and "
        "absorbing with r = (0, 1); pi_k uniform at 0 and 1; gamma = 1/2"))
    add(NamedModel(
        "slow-leak",
        _model([[["9/10", "1/10"]], [[1, 0]]], [[0], [0]], [0, 1], [1, 0], "9/10"),
        {"pi": fr_array([[1], [1]])}, "F-I-5",
        "S = 2, A = 1; state 0 leaks to the violating state 1 with probability 1/10, 1 resets to 0; "
        "gamma = 9/10: F(0) = 9/19"))
    return out


# ---------------------------------------------------------------------------------------------


def _composition(rng: StableRng, total: int, k: int) -> list[int]:
    if k == 1:
        return [total]
    cuts = sorted(rng.sample(range(1, total), k - 1))
    return [b - a for a, b in zip([0, *cuts], [*cuts, total], strict=True)]


def _distribution(rng: StableRng, n: int, max_support: int) -> list[Fraction]:
    k = rng.integers(1, min(n, max_support) + 1)
    support = rng.sample(range(n), k)
    denom = int(rng.choice([d for d in _DENOMS if d >= k]))
    parts = _composition(rng, denom, k)
    out = [Fraction(0)] * n
    for s, p in zip(support, parts, strict=True):
        out[s] = Fraction(p, denom)
    return out


def random_model(seed: int, n_states: int, n_actions: int, gamma: Fraction | None = None,
                 safe_sink: bool = False, max_support: int = 3) -> Model:
    """A seeded random model with at least one violating and one safe state.

    ``safe_sink=True`` makes action 0 of one safe state a self-loop, so that the maximal feasible
    region is not empty (as proofs_check does for the FPI checks).
    """
    rng = StableRng(seed)
    P = [[_distribution(rng, n_states, max_support) for _ in range(n_actions)] for _ in range(n_states)]
    n_viol = rng.integers(1, n_states)
    viol = set(rng.sample(range(n_states), n_viol))
    c = [Fraction(int(x in viol)) for x in range(n_states)]
    if safe_sink:
        sink = min(x for x in range(n_states) if x not in viol)
        P[sink][0] = [Fraction(int(y == sink)) for y in range(n_states)]
    d_init = _distribution(rng, n_states, n_states)
    r = [[Fraction(rng.integers(-4, 5), 4) for _ in range(n_actions)] for _ in range(n_states)]
    if gamma is None:
        gamma = GAMMAS[rng.integers(0, len(GAMMAS))]
    return Model(fr_array(P), fr_array(r), fr_array(c), fr_array(d_init), gamma)


def random_policy(seed: int, n_states: int, n_actions: int, kind: str) -> np.ndarray:
    """``kind``: ``full`` (every action positive), ``sparse`` or ``deterministic``."""
    rng = StableRng(seed)
    rows = []
    for _ in range(n_states):
        if kind == "full":
            denom = int(rng.choice([d for d in _DENOMS if d >= n_actions]))
            rows.append([Fraction(p, denom) for p in _composition(rng, denom, n_actions)])
        elif kind == "sparse":
            rows.append(_distribution(rng, n_actions, n_actions))
        elif kind == "deterministic":
            u = rng.integers(0, n_actions)
            rows.append([Fraction(int(a == u)) for a in range(n_actions)])
        else:
            raise ValueError(f"unknown policy kind {kind!r}")
    return fr_array(rows)


def safe_policy(m: Model, pi: np.ndarray) -> np.ndarray:
    """``pi`` with its rows on the maximal feasible region ``M`` replaced by the uniform policy over
    the actions that keep ``M``, so that ``X^pi = M`` (as proofs_check projects ``pi_k``)."""
    region = max_feasible_region(m)
    out = pi.copy()
    for x in np.flatnonzero(region):
        ok = [u for u in range(m.n_actions)
              if all(region[y] for y in range(m.n_states) if m.P[x, u, y] > 0)]
        for u in range(m.n_actions):
            out[x, u] = Fraction(1, len(ok)) if u in ok else Fraction(0)
    if not np.array_equal(feasible_region(m, out), region):
        raise AssertionError("the projected policy does not keep the maximal feasible region")
    return out

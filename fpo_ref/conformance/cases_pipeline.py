"""The cases of the whole-update functions: small fixed batches through one FPO epoch.

Each batch is ``(T, n_envs)`` with terminations, time-outs, the epoch's cut and violations at
chosen steps, and values drawn with :class:`~fpo_ref.conformance.rational.StableRng` from short
lists of small rationals. The critics' outputs are those of one network along a rollout: within
a path ``v_next[t] = v[t + 1]`` (and likewise for ``f`` and ``rc``); at a time-out ``x_{t+1}`` is
the final observation, whose value differs from the next row (the reset's observation); at the
epoch's last step it is the observation after the cut; after a termination it is drawn but not
used. Every quantity that decides a set (``F`` or ``F-hat`` against ``eps``) is at least
:data:`DECISION_MARGIN` away from ``eps``, so that float32 rounding cannot move a sample across the
boundary (the boundary itself is pinned by the core cases ``region_weight/at-eps``,
``beta_increment/f-at-eps-counts`` and ``released_advantage/f-hat-at-eps``).
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction

import numpy as np

from fpo_ref.conformance import exact_pipeline as ex
from fpo_ref.conformance.build import A, F, make_case
from fpo_ref.conformance.protocol import by_name
from fpo_ref.conformance.rational import StableRng
from fpo_ref.conformance.tolerances import core_tolerance

__all__ = ["DECISION_MARGIN", "PIPELINE_BUILDERS", "batch"]

#: The smallest distance of a deciding value from eps: float32 rounds these inputs by < 1e-7.
DECISION_MARGIN = Fraction(1, 1000)

_REWARDS = ("-1", "-1/2", "0", "1/4", "1/2", "1", "3/2", "2")
_VALUES = ("-1/2", "0", "1/4", "1/2", "3/4", "1", "3/2", "2")
_F_PAPER = ("0", "1/40", "1/20", "3/40", "1/5", "3/10", "1/2", "3/4")
_F_LINEAR = ("-1/10", "0", "1/40", "1/20", "1/5", "1/2", "4/5", "19/20", "6/5")
_RATIOS = ("1/2", "4/5", "1", "1", "6/5", "3/2")


def batch(seed: int, flags: dict[str, list[list[int]]], f_values: tuple[str, ...],
          with_rc: bool) -> dict[str, np.ndarray]:
    """A rollout with the episode ends and violations of ``flags`` (``c``, ``terminated``,
    ``truncated``, each ``(T, n_envs)``), the rest drawn from ``seed``."""
    rng = StableRng(seed)
    c, term, trunc = (A(flags[k]) for k in ("c", "terminated", "truncated"))
    n_steps, n_envs = c.shape

    def table(choices: tuple[str, ...]) -> np.ndarray:
        return A([[choices[rng.integers(0, len(choices))] for _ in range(n_envs)] for _ in range(n_steps)])

    def successor(x: np.ndarray, choices: tuple[str, ...]) -> np.ndarray:
        """``x`` at ``x_{t+1}``: the next row within a path, a fresh draw at a path's end."""
        out = np.empty_like(x)
        for t in range(n_steps):
            for j in range(n_envs):
                end = term[t, j] or trunc[t, j] or t == n_steps - 1
                out[t, j] = F(choices[rng.integers(0, len(choices))]) if end else x[t + 1, j]
        return out

    out = {"c": c, "terminated": term, "truncated": trunc, "r": table(_REWARDS)}
    out["v"] = table(_VALUES)
    out["v_next"] = successor(out["v"], _VALUES)
    out["f"] = table(f_values)
    out["f_next"] = successor(out["f"], f_values)
    if with_rc:
        out["rc"] = table(_F_LINEAR)
        out["rc_next"] = successor(out["rc"], _F_LINEAR)
    out["ratio"] = table(_RATIOS)
    return out


#: Episode ends and violations, (T, n_envs) = (6, 3). Env 0: a violation at 1, terminated at 3 (a
#: new episode runs into the epoch's cut); env 1: a time-out at 2, violations at 4 and 5 (the last
#: step, at the cut); env 2: a violation at 0, a time-out at 3, terminated at the last step.
HAND_FLAGS = {
    "c": [[0, 0, 1], [1, 0, 0], [0, 0, 0], [0, 0, 0], [0, 1, 0], [0, 1, 0]],
    "terminated": [[0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 1]],
    "truncated": [[0, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]],
}
#: (4, 2): env 0 times out at the last step (its bootstrap is the final observation's value, the
#: cut changes nothing), env 1 violates at 1 and terminates at the last step (no bootstrap).
END_FLAGS = {
    "c": [[0, 0], [0, 1], [1, 0], [0, 0]],
    "terminated": [[0, 0], [0, 0], [0, 0], [0, 1]],
    "truncated": [[0, 0], [0, 0], [0, 0], [1, 0]],
}
#: (8, 1): one environment, a violation at 2 and 3, a time-out at 4, the cut at 7.
ONE_ENV_FLAGS = {
    "c": [[0], [0], [1], [1], [0], [0], [0], [0]],
    "terminated": [[0]] * 8,
    "truncated": [[0], [0], [0], [0], [1], [0], [0], [0]],
}
#: (5, 3) without violations: A_R is 0 everywhere (each safe step ends its recovery segment).
SAFE_FLAGS = {
    "c": [[0, 0, 0]] * 5,
    "terminated": [[0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]],
    "truncated": [[0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 0], [0, 0, 0]],
}

#: Distinct discounts and GAE parameters, so that a port which swaps them fails.
DISTINCT = {"gamma": "9/10", "gamma_c": "3/4", "lam": "4/5", "lam_c": "1/2"}
TABLE1 = {"gamma": "99/100", "gamma_c": "19/20", "lam": "19/20", "lam_c": "19/20"}
RELEASE = {"gamma": "99/100", "gamma_c": "97/100", "lam": "19/20", "lam_c": "19/20"}


def _check_margin(name: str, values, eps: Fraction) -> None:
    close = [x for x in values.reshape(-1) if abs(x - eps) < DECISION_MARGIN]
    if close:
        raise ValueError(f"{name}: values {close} lie within {DECISION_MARGIN} of eps = {eps}")


def _case(name: str, slug: str, description: str, paper: str, exact: Callable, inputs: dict) -> dict:
    fn = by_name(name)
    args = {}
    for arg, kind in fn.params:
        value = inputs[arg]
        args[arg] = value if isinstance(value, np.ndarray) else (A(value) if kind in ("array", "indicator")
                                                                 else F(value))
    expected = exact(**args)
    eps = args["eps"]
    if name == "fpo_epoch_update":
        _check_margin(slug, args["f"], eps)
    else:
        _check_margin(slug, expected["target_f"], eps)
    return make_case(fn, slug, description, paper, args, expected, core_tolerance())


def _fpo_epoch_update() -> list[dict]:
    p = "Algorithm 1; Eqs. (14)-(18), Sec. 4.4; docs/algorithm.md for the standardisation and the ends"

    def case(slug, description, seed, flags, scalars, beta, beta_lr):
        ro = batch(seed, flags, _F_PAPER, with_rc=False)
        return _case("fpo_epoch_update", slug, description, p, ex.fpo_epoch_update,
                     {**ro, **scalars, "eps": "1/10", "beta": beta, "beta_lr": beta_lr, "clip": "1/5"})

    return [
        case("hand-batch", "(6, 3): terminations, time-outs, violations and the epoch's cut in each env; "
             "distinct discounts and lambdas; beta = 2 (rational alpha)", 101, HAND_FLAGS, DISTINCT, "2",
             "1/2"),
        case("table1", "the hand batch's ends with Table 1's constants (beta 0.001, lr 0.035)", 102,
             HAND_FLAGS, TABLE1, "1/1000", "7/200"),
        case("ends-at-the-cut", "(4, 2): a time-out and a termination at the epoch's last step", 103,
             END_FLAGS, DISTINCT, "1", "1"),
        case("one-env", "(8, 1): consecutive violations, a time-out, the cut", 104, ONE_ENV_FLAGS, DISTINCT,
             "3", "1/4"),
    ]


def _released_epoch_update() -> list[dict]:
    p = ("the authors' released FPO code (docs/released_code.md): rollout stored values, buffer, "
         "FPO._process_data, the multiplier objectives")

    def case(slug, description, seed, flags, scalars, beta, lam_out):
        ro = batch(seed, flags, _F_LINEAR, with_rc=True)
        return _case("released_epoch_update", slug, description, p, ex.released_epoch_update,
                     {**ro, **scalars, "eps": "1/10", "beta": beta, "lam_out": lam_out, "clip": "1/5"})

    return [
        case("hand-batch", "(6, 3): terminations, time-outs, violations and the epoch's cut; linear critics "
             "below 0 and above gamma_c; distinct discounts and lambdas; beta = 2", 201, HAND_FLAGS, DISTINCT,
             "2", "1/2"),
        case("release-constants", "the hand batch's ends with the release's constants (gamma_c 0.97, "
             "beta and lam_out 0.001)", 200, HAND_FLAGS, RELEASE, "1/1000", "1/1000"),
        case("ends-at-the-cut", "(4, 2): a time-out and a termination at the epoch's last step", 253,
             END_FLAGS, DISTINCT, "1", "3"),
        case("one-env", "(8, 1): consecutive violations, a time-out, the cut", 211, ONE_ENV_FLAGS, DISTINCT,
             "3", "1/4"),
        case("no-violation", "(5, 3) without violations: A_R = 0 everywhere, standardised to 0", 202,
             SAFE_FLAGS, DISTINCT, "2", "1/2"),
    ]


PIPELINE_BUILDERS: dict[str, Callable[[], list[dict]]] = {
    "fpo_epoch_update": _fpo_epoch_update,
    "released_epoch_update": _released_epoch_update,
}

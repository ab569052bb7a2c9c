"""The cases of the core functions (one list per protocol function).

Inputs are small exact rationals; expected values come from :mod:`fpo_ref.conformance.exact_core`.
Seeded rollouts (``random-*`` cases) use :class:`~fpo_ref.conformance.rational.StableRng` with
fixed seeds and quarter-integer values, so they are the same on every machine and numpy version.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fpo_ref.conformance import exact_core as ex
from fpo_ref.conformance.build import A, F, make_case
from fpo_ref.conformance.protocol import by_name
from fpo_ref.conformance.rational import StableRng
from fpo_ref.conformance.tolerances import core_tolerance

__all__ = ["CORE_BUILDERS", "core_cases"]

TABLE1 = "Table 1"


def _case(name: str, slug: str, description: str, paper: str, **inputs) -> dict:
    fn = by_name(name)
    exact = getattr(ex, name)
    args = {}
    for arg, kind in fn.params:
        v = inputs[arg]
        if kind in ("array", "indicator"):
            args[arg] = v if isinstance(v, np.ndarray) else A(v)
        elif kind == "scalar":
            args[arg] = F(v)
        else:
            args[arg] = v
    out = exact(**args)
    return make_case(fn, slug, description, paper, args, {"out": out}, core_tolerance())


def _rollout(seed: int, n_steps: int, n_envs: int, p_term: float, p_trunc: float,
             p_viol: float = 0.0) -> dict[str, np.ndarray]:
    """A seeded rollout: quarter-integer values in [-2, 2], CDF values in eighths of [0, 1]."""
    rng = StableRng(seed)

    def table(draw) -> np.ndarray:
        return A([[draw() for _ in range(n_envs)] for _ in range(n_steps)])

    def quarters(lo: int, hi: int) -> np.ndarray:
        return table(lambda: f"{rng.integers(lo, hi + 1)}/4")

    def eighths() -> np.ndarray:
        return table(lambda: f"{rng.integers(0, 9)}/8")

    def flags(p: float) -> np.ndarray:
        return table(lambda: int(rng.random() < p))

    term = flags(p_term)
    trunc = flags(p_trunc)
    return {"r": quarters(-8, 8), "v": quarters(-8, 8), "v_next": quarters(-8, 8), "f": eighths(),
            "f_next": eighths(), "c": flags(p_viol), "terminated": term, "truncated": trunc}


# ------------------------------------------------------------------------------------------------


def _gae() -> list[dict]:
    p = "GAE (Schulman et al., 2016, Eq. 16) with terminated/truncated kept apart (docs/algorithm.md)"
    r5 = ["1", "-1/2", "2", "1/4", "1"]
    v5 = ["1/2", "1/4", "-1", "3/4", "1/2"]
    vn5 = ["1/4", "-1", "5/4", "1/2", "3/2"]
    z5 = [0, 0, 0, 0, 0]
    at2 = [0, 0, 1, 0, 0]
    ro = _rollout(11, 12, 2, 0.1, 0.1)
    ro2 = _rollout(12, 8, 3, 0.2, 0.15)
    return [
        _case("gae", "one-step-terminated", "T = 1, terminated: A = r - V(x), no bootstrap from v_next",
              p, r=["3/2"], v=["1/2"], v_next=["2"], terminated=[1], truncated=[0], gamma="1/2",
              lam="19/20"),
        _case("gae", "one-step-truncated", "T = 1, truncated: A = r + gamma v_next - V(x) (bootstrap at "
              "a time limit)", p, r=["3/2"], v=["1/2"], v_next=["2"], terminated=[0], truncated=[1],
              gamma="1/2", lam="19/20"),
        _case("gae", "one-step-batch-end", "T = 1, neither flag: the batch end bootstraps like a "
              "truncation", p, r=["3/2"], v=["1/2"], v_next=["2"], terminated=[0], truncated=[0],
              gamma="1/2", lam="19/20"),
        _case("gae", "termination-mid-trace", "termination at t = 2 of 5: no bootstrap there (v_next[2] "
              "is ignored) and the trace is cut", p, r=r5, v=v5, v_next=vn5, terminated=at2,
              truncated=z5, gamma="3/4", lam="1/2"),
        _case("gae", "truncation-mid-trace", "truncation at t = 2 of 5: bootstrap from v_next[2] (the "
              "final observation) and the trace is cut", p, r=r5, v=v5, v_next=vn5, terminated=z5,
              truncated=at2, gamma="3/4", lam="1/2"),
        _case("gae", "terminated-and-truncated", "both flags at t = 2: termination wins (no bootstrap), "
              "trace cut", p, r=r5, v=v5, v_next=vn5, terminated=at2, truncated=at2, gamma="3/4",
              lam="1/2"),
        _case("gae", "lam-0", "lam = 0: A is the TD residual r + gamma (1 - terminated) v_next - v",
              p, r=r5, v=v5, v_next=vn5, terminated=[0, 1, 0, 0, 0], truncated=[0, 0, 0, 1, 0],
              gamma="9/10", lam="0"),
        _case("gae", "lam-1", "lam = 1: A + V is the discounted return to the segment end plus the "
              "bootstrap (Monte Carlo minus the baseline)", p, r=r5, v=v5, v_next=vn5,
              terminated=[0, 0, 0, 1, 0], truncated=z5, gamma="9/10", lam="1"),
        _case("gae", "several-envs", "(T, n_envs) = (6, 3): env 0 terminates at 1 and is truncated at 4, "
              "env 1 runs through, env 2 is truncated at 0 and terminates at 5", p,
              r=[["1", "0", "-1"], ["1/2", "1", "2"], ["0", "-1/2", "1"], ["1", "1", "1/4"],
                 ["-1", "3/4", "0"], ["2", "1/2", "1"]],
              v=[["1/4", "1/2", "0"], ["1", "-1/4", "1/2"], ["1/2", "0", "1"], ["0", "1", "-1/2"],
                 ["1/2", "1/2", "1/4"], ["1", "0", "1/2"]],
              v_next=[["1", "0", "3/4"], ["3/2", "1/2", "1"], ["0", "1", "-1/2"], ["1/2", "1/2", "1/4"],
                      ["2", "-1", "1/2"], ["1/4", "1/2", "3"]],
              terminated=[[0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1]],
              truncated=[[0, 0, 1], [0, 0, 0], [0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0]],
              gamma="3/4", lam="9/10"),
        _case("gae", "table1-discounts", f"gamma = 0.99, lam = 0.95 ({TABLE1}), seeded rollout (12, 2)",
              p, r=ro["r"], v=ro["v"], v_next=ro["v_next"], terminated=ro["terminated"],
              truncated=ro["truncated"], gamma="99/100", lam="19/20"),
        _case("gae", "random-seed-12", "seeded rollout (8, 3) with terminations and truncations", p,
              r=ro2["r"], v=ro2["v"], v_next=ro2["v_next"], terminated=ro2["terminated"],
              truncated=ro2["truncated"], gamma="2/3", lam="3/4"),
    ]


def _cdf_gae() -> list[dict]:
    p = "Eq. (15), App. B.1; c_t = c(x_t) (Definition 4); terminated/truncated kept apart"
    f6 = ["1/4", "1/2", "1/8", "3/8", "0", "1/2"]
    fn6 = ["1/2", "1/8", "3/4", "0", "1/2", "1/4"]
    z6 = [0] * 6
    ro = _rollout(21, 12, 2, 0.1, 0.1, 0.2)
    ro2 = _rollout(22, 8, 3, 0.15, 0.15, 0.25)
    return [
        _case("cdf_gae", "one-step-violation", "T = 1, c = 1: A_F = 1 - F(x), f_next is ignored", p,
              c=[1], f=["1/4"], f_next=["1/2"], terminated=[0], truncated=[0], gamma="1/2", lam="1"),
        _case("cdf_gae", "one-step-truncated", "T = 1, safe, truncated: A_F = gamma f_next - f", p,
              c=[0], f=["1/4"], f_next=["1/2"], terminated=[0], truncated=[1], gamma="1/2", lam="1"),
        _case("cdf_gae", "one-step-terminated", "T = 1, safe, terminated: A_F = -f (a terminal state "
              "never violates)", p, c=[0], f=["1/4"], f_next=["1/2"], terminated=[1], truncated=[0],
              gamma="1/2", lam="1"),
        _case("cdf_gae", "violation-mid-trace", "violation at t = 2 of 6: delta_2 = 1 - F(x_2) and the "
              "trace is cut after it (the (1 - c_t) factor); later steps are a new trace", p,
              c=[0, 0, 1, 0, 0, 0], f=f6, f_next=fn6, terminated=z6, truncated=z6, gamma="3/4",
              lam="9/10"),
        _case("cdf_gae", "violation-last-step", "violation at the last step, F = 0: A_t = gamma^(2 - t) "
              "with lam = 1", p, c=[0, 0, 1], f=["0", "0", "0"], f_next=["0", "0", "0"],
              terminated=[0, 0, 0], truncated=[0, 0, 0], gamma="1/2", lam="1"),
        _case("cdf_gae", "violation-first-step", "violation at t = 0: A_0 = 1 - F(x_0), nothing after "
              "it enters A_0", p, c=[1, 0, 0, 0, 0, 0], f=f6, f_next=fn6, terminated=z6, truncated=z6,
              gamma="3/4", lam="1"),
        _case("cdf_gae", "consecutive-violations", "violations at t = 1 and 2: each is its own one-step "
              "trace", p, c=[0, 1, 1, 0], f=["1/8", "1/4", "1/2", "1/4"], f_next=["1/2", "3/4", "1/4", "1/2"],
              terminated=[0, 0, 0, 0], truncated=[0, 0, 0, 0], gamma="9/10", lam="19/20"),
        _case("cdf_gae", "termination-mid-trace", "termination at t = 2: no bootstrap from f_next[2], "
              "trace cut", p, c=z6, f=f6, f_next=fn6, terminated=[0, 0, 1, 0, 0, 0], truncated=z6,
              gamma="3/4", lam="9/10"),
        _case("cdf_gae", "truncation-mid-trace", "truncation at t = 2: bootstrap from f_next[2] (the "
              "final observation), trace cut", p, c=z6, f=f6, f_next=fn6, terminated=z6,
              truncated=[0, 0, 1, 0, 0, 0], gamma="3/4", lam="9/10"),
        _case("cdf_gae", "violation-at-truncation", "c = 1 at a truncated step: delta = 1 - F, no "
              "bootstrap (the violation ends the CDF's trajectory)", p, c=[0, 1, 0, 0],
              f=["1/4", "1/2", "1/8", "0"], f_next=["1/2", "3/4", "1/4", "1/2"], terminated=[0, 0, 0, 0],
              truncated=[0, 1, 0, 0], gamma="3/4", lam="1"),
        _case("cdf_gae", "violation-and-termination", "c = 1 and terminated at the same step: delta = "
              "1 - F", p, c=[0, 1, 0], f=["1/4", "1/2", "1/8"], f_next=["1/2", "3/4", "1/4"],
              terminated=[0, 1, 0], truncated=[0, 0, 0], gamma="3/4", lam="1"),
        _case("cdf_gae", "lam-0", "lam = 0: A_F is the TD error of App. B.1", p,
              c=[0, 1, 0, 0, 0, 0], f=f6, f_next=fn6, terminated=[0, 0, 0, 1, 0, 0],
              truncated=[0, 0, 0, 0, 1, 0], gamma="9/10", lam="0"),
        _case("cdf_gae", "lam-1", "lam = 1: A_F + F(x_t) = gamma^(N - t) at the first violation N, "
              "or the bootstrap gamma^k F at a cut", p, c=[0, 0, 0, 1, 0, 0], f=f6, f_next=fn6,
              terminated=z6, truncated=[0, 0, 0, 0, 1, 0], gamma="9/10", lam="1"),
        _case("cdf_gae", "several-envs", "(T, n_envs) = (5, 3): a violation in env 0, a truncation in "
              "env 1, a termination after a violation in env 2", p,
              c=[[0, 0, 1], [0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 0, 1]],
              f=[["1/4", "0", "1/2"], ["1/2", "1/8", "1/4"], ["3/4", "1/4", "1/8"], ["0", "1/2", "0"],
                 ["1/8", "3/8", "1/2"]],
              f_next=[["1/2", "1/8", "1/4"], ["3/4", "1/4", "1/8"], ["0", "1/2", "1/2"],
                      ["1/8", "3/8", "1/2"], ["1/4", "1/2", "3/4"]],
              terminated=[[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 0]],
              truncated=[[0, 0, 0], [0, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]],
              gamma="3/4", lam="9/10"),
        _case("cdf_gae", "table1-discounts", f"cost gamma = 0.95, lam_c = 0.95 ({TABLE1}), seeded rollout "
              "(12, 2) with violations", p, c=ro["c"], f=ro["f"], f_next=ro["f_next"],
              terminated=ro["terminated"], truncated=ro["truncated"], gamma="19/20", lam="19/20"),
        _case("cdf_gae", "random-seed-22", "seeded rollout (8, 3) with violations, terminations and "
              "truncations", p, c=ro2["c"], f=ro2["f"], f_next=ro2["f_next"], terminated=ro2["terminated"],
              truncated=ro2["truncated"], gamma="2/3", lam="3/4"),
    ]


def _cdf_target() -> list[dict]:
    p = "Definition 4 (Eq. 5), Theorem 2; Sec. 4.2 for the clip"
    return [
        _case("cdf_target", "mixed", "c + (1 - c) gamma F(x'): safe states discount their successor, "
              "violating states give 1", p, c=[0, 1, 0, 1], f_next=["1/2", "1/2", "0", "3/4"],
              gamma="9/10", clip=False),
        _case("cdf_target", "violating-ignores-successor", "c = 1: the target is 1 whatever F(x')", p,
              c=[1, 1, 1], f_next=["0", "1/2", "2"], gamma="1/2", clip=False),
        _case("cdf_target", "unclipped-out-of-range", "F(x') outside [0, 1] passes through unclipped", p,
              c=[0, 0, 0], f_next=["3/2", "-1/2", "1/2"], gamma="9/10", clip=False),
        _case("cdf_target", "clip", "clip = true: the target is clipped to [0, 1]", p,
              c=[0, 0, 0, 1], f_next=["3/2", "-1/2", "1/2", "2"], gamma="9/10", clip=True),
        _case("cdf_target", "two-dimensional", "shape (3, 2), cost gamma 0.95", p,
              c=[[0, 1], [0, 0], [1, 0]], f_next=[["1/4", "1/2"], ["1", "0"], ["3/4", "1/8"]],
              gamma="19/20", clip=False),
    ]


def _cdf_td_error() -> list[dict]:
    p = "App. B.1 (delta_F,t)"
    return [
        _case("cdf_td_error", "mixed", "safe, violating and terminated steps", p, c=[0, 1, 0],
              f=["1/2", "1/4", "1/2"], f_next=["1/2", "1/2", "1/2"], terminated=[0, 0, 1], gamma="1/2"),
        _case("cdf_td_error", "terminated-no-bootstrap", "terminated: delta = -F(x) (no bootstrap)", p,
              c=[0, 0], f=["1/4", "3/4"], f_next=["1", "1/2"], terminated=[1, 1], gamma="9/10"),
        _case("cdf_td_error", "violation", "c = 1: delta = 1 - F(x), with or without termination", p,
              c=[1, 1, 1], f=["0", "1/2", "1"], f_next=["1", "1/2", "1/4"], terminated=[0, 1, 0],
              gamma="9/10"),
        _case("cdf_td_error", "two-dimensional", "shape (2, 3)", p, c=[[0, 1, 0], [0, 0, 1]],
              f=[["1/8", "1/4", "1/2"], ["3/4", "0", "1/2"]],
              f_next=[["1/4", "1/2", "1"], ["1/2", "1/8", "0"]],
              terminated=[[0, 0, 1], [0, 0, 0]], gamma="19/20"),
    ]


def _region_weight() -> list[dict]:
    p = "Sec. 4.4 (alpha); docs/findings.md F-I-2 for F >= eps and F < 0"
    return [
        _case("region_weight", "at-eps", "F = eps: alpha = 0 (continuous at the boundary)", p,
              f=["1/10"], eps="1/10", beta="2"),
        _case("region_weight", "below-eps", "0 <= F < eps, beta = 2: (1 - F/eps)^2", p,
              f=["0", "1/40", "1/20", "3/40"], eps="1/10", beta="2"),
        _case("region_weight", "above-eps", "F > eps: alpha = 0; the literal formula would give "
              "(1 - F/eps)^2 > 0 (F-I-2)", p, f=["1/8", "1/2", "1"], eps="1/10", beta="2"),
        _case("region_weight", "negative-f", "F < 0 is treated as 0: alpha = 1, not > 1 (F-I-2)", p,
              f=["-1/2", "-1/100"], eps="1/10", beta="2"),
        _case("region_weight", "beta-half", "beta = 1/2 (irrational values)", p,
              f=["0", "1/40", "1/20", "1/10", "1/5"], eps="1/10", beta="1/2"),
        _case("region_weight", "table1-beta", f"beta = 0.001, eps = 0.1 ({TABLE1} initial values)", p,
              f=["0", "1/100", "1/20", "99/1000", "1/10", "1/2"], eps="1/10", beta="1/1000"),
        _case("region_weight", "beta-one", "beta = 1: linear in F", p, f=["0", "1/32", "1/16", "1/8"],
              eps="1/8", beta="1"),
        _case("region_weight", "two-dimensional", "shape (2, 3), beta = 3", p,
              f=[["0", "1/16", "1/8"], ["-1/4", "1/32", "1"]], eps="1/8", beta="3"),
    ]


def _region_wise_advantage() -> list[dict]:
    p = "Sec. 4.4 (A-bar), sign-corrected: alpha A - (1 - alpha) A_F (docs/findings.md F-I-1)"
    adv_r = ["1", "-1/2", "2", "1/4"]
    adv_f = ["1/2", "1/4", "-1", "3/4"]
    return [
        _case("region_wise_advantage", "f-zero", "F = 0: alpha = 1, A-bar = A", p, adv_r=adv_r,
              adv_f=adv_f, f=["0", "0", "0", "0"], eps="1/10", beta="2"),
        _case("region_wise_advantage", "below-eps", "0 < F < eps: alpha A - (1 - alpha) A_F", p,
              adv_r=adv_r, adv_f=adv_f, f=["1/40", "1/20", "3/40", "1/80"], eps="1/10", beta="2"),
        _case("region_wise_advantage", "at-eps", "F = eps: alpha = 0, A-bar = -A_F", p, adv_r=adv_r,
              adv_f=adv_f, f=["1/10", "1/10", "1/10", "1/10"], eps="1/10", beta="2"),
        _case("region_wise_advantage", "above-eps", "F > eps: A-bar = -A_F", p, adv_r=adv_r,
              adv_f=adv_f, f=["1/5", "1/2", "1", "3/20"], eps="1/10", beta="2"),
        _case("region_wise_advantage", "negative-f", "F < 0: treated as 0, A-bar = A", p, adv_r=adv_r,
              adv_f=adv_f, f=["-1/2", "-1/100", "-1", "-1/10"], eps="1/10", beta="2"),
        _case("region_wise_advantage", "printed-sign", "the printed sign (Sec. 4.4 writes +(1 - alpha) A_F "
              "and +A_F) gives different values on every entry; the expected values are the "
              "sign-corrected ones (F-I-1)", p + "; l. 309", adv_r=["1", "1", "1", "1"],
              adv_f=["1/2", "-1/2", "1/2", "-1/2"], f=["1/20", "1/20", "1/2", "1/2"], eps="1/10",
              beta="1"),
        _case("region_wise_advantage", "critic-mask", "the region and alpha are decided on F (the critic), "
              "not on the GAE target F + A_F: here F <= eps < F + A_F on the first two entries and "
              "F + A_F <= eps < F on the last two (docs/algorithm.md, Feasible mask)", p,
              adv_r=["1", "1", "-1", "-1"], adv_f=["1/5", "1/2", "-1/5", "-1/2"],
              f=["0", "1/20", "1/5", "1/2"],
              eps="1/10", beta="1"),
        _case("region_wise_advantage", "beta-half", "beta = 1/2 (irrational values)", p, adv_r=adv_r,
              adv_f=adv_f, f=["1/40", "1/20", "3/40", "1/5"], eps="1/10", beta="1/2"),
        _case("region_wise_advantage", "table1", f"eps = 0.1, beta = 0.001 ({TABLE1})", p,
              adv_r=[["1", "-1"], ["1/2", "2"]], adv_f=[["1/4", "1/2"], ["-1", "1"]],
              f=[["0", "1/20"], ["1/10", "1/2"]], eps="1/10", beta="1/1000"),
    ]


def _beta_increment() -> list[dict]:
    p = "Eq. (14) (the increment before the step size); docs/findings.md F-I-3"
    return [
        _case("beta_increment", "hand-example", "only the second sample is inside and predicted to leave: "
              "(1/16 + (1/4)/(1 - 1/2) - 1/8)/4 = 7/64", p, f=["0", "1/16", "1/8", "1/2"],
              adv_f=["0", "1/4", "0", "1"], ratio=["1", "1", "1", "1"], gamma="1/2", eps="1/8"),
        _case("beta_increment", "with-ratios", "importance ratios weight each sample (the expectation is "
              "under the new policy)", p, f=["0", "1/16", "1/32", "1/2"], adv_f=["1/8", "1/4", "1/16", "1"],
              ratio=["1/2", "3/2", "2", "1"], gamma="1/2", eps="1/8"),
        _case("beta_increment", "f-at-eps-counts", "F = eps is inside (1[F <= eps]) and contributes its "
              "positive excess", p, f=["1/8", "1/8"], adv_f=["1/4", "-1/4"], ratio=["1", "1"],
              gamma="1/2", eps="1/8"),
        _case("beta_increment", "outside-only", "all F > eps: the increment is 0", p,
              f=["1/4", "1/2"], adv_f=["1", "1"], ratio=["1", "1"], gamma="1/2", eps="1/8"),
        _case("beta_increment", "negative-excess", "inside, F + A_F/(1 - gamma) < eps: the positive part "
              "gives 0", p, f=["0", "1/16"], adv_f=["-1/4", "0"], ratio=["1", "1"], gamma="1/2", eps="1/8"),
        _case("beta_increment", "zero-ratio", "a zero ratio removes its sample from the sum but not from "
              "the mean's denominator", p, f=["0", "0"], adv_f=["1/2", "1/2"], ratio=["0", "1"],
              gamma="1/2", eps="1/8"),
        _case("beta_increment", "table1", f"cost gamma 0.95, eps 0.1 ({TABLE1}), shape (2, 3)", p,
              f=[["0", "1/20", "1/10"], ["1/40", "1/2", "0"]],
              adv_f=[["1/100", "-1/100", "1/50"], ["0", "1/10", "1/200"]],
              ratio=[["1", "9/10", "11/10"], ["6/5", "1", "4/5"]], gamma="19/20", eps="1/10"),
    ]


def _beta_step() -> list[dict]:
    p = "Eq. (14); docs/findings.md F-I-3 (beta never decreases)"
    f4 = ["0", "1/16", "1/8", "1/2"]
    a4 = ["0", "1/4", "0", "1"]
    return [
        _case("beta_step", "hand-example", "beta = 1, lr = 1/2: 1 + (1/2)(7/64) = 135/128", p, beta="1",
              f=f4, adv_f=a4, ratio=["1", "1", "1", "1"], gamma="1/2", eps="1/8", lr="1/2"),
        _case("beta_step", "lr-zero", "lr = 0: beta unchanged", p, beta="3/2", f=f4, adv_f=a4,
              ratio=["1", "1", "1", "1"], gamma="1/2", eps="1/8", lr="0"),
        _case("beta_step", "no-increment", "no sample inside the region: beta unchanged", p, beta="2",
              f=["1/2", "1"], adv_f=["1", "-1"], ratio=["1", "1"], gamma="1/2", eps="1/8", lr="1"),
        _case("beta_step", "with-ratios", "importance ratios", p, beta="1/4", f=["0", "1/16", "1/32", "1/2"],
              adv_f=["1/8", "1/4", "1/16", "1"], ratio=["1/2", "3/2", "2", "1"], gamma="1/2", eps="1/8",
              lr="1"),
        _case("beta_step", "table1", f"beta 0.001, lr 0.035, cost gamma 0.95, eps 0.1 ({TABLE1})", p,
              beta="1/1000", f=["0", "1/20", "1/10", "1/2"], adv_f=["1/100", "1/50", "0", "1"],
              ratio=["1", "1", "1", "1"], gamma="19/20", eps="1/10", lr="7/200"),
    ]


def _feasibility_target() -> list[dict]:
    p = "Eq. (16): its target F_phik(x) + A_F; Sec. 4.2 for the clip (docs/findings.md F-I-6)"
    return [
        _case("feasibility_target", "unclipped", "F + A_F, also outside [0, 1]", p,
              f_old=["1/4", "3/4", "0", "1/2"], adv_f=["1/4", "1/2", "-1/2", "0"], clip=False),
        _case("feasibility_target", "clip", "clip = true: clipped to [0, 1]", p,
              f_old=["1/4", "3/4", "0", "1/2"], adv_f=["1/4", "1/2", "-1/2", "0"], clip=True),
        _case("feasibility_target", "two-dimensional", "shape (2, 2), clipped", p,
              f_old=[["1", "0"], ["1/8", "7/8"]], adv_f=[["1/8", "1/8"], ["-1/4", "1/4"]], clip=True),
    ]


def _feasibility_loss() -> list[dict]:
    p = "Eq. (16); Sec. 4.2 for the clip (docs/findings.md F-I-6)"
    return [
        _case("feasibility_loss", "hand-example", "mean((F_pred - (F_old + A_F))^2) = 1/8", p,
              f_pred=["1/2", "0"], f_old=["1/4", "0"], adv_f=["1/4", "1/2"], clip_target=False),
        _case("feasibility_loss", "clip-target", "targets above 1 and below 0 are clipped", p,
              f_pred=["1/2", "1/4", "3/4"], f_old=["3/4", "0", "1/2"], adv_f=["1/2", "-1/2", "1/4"],
              clip_target=True),
        _case("feasibility_loss", "unclipped-out-of-range", "the same inputs without the clip", p,
              f_pred=["1/2", "1/4", "3/4"], f_old=["3/4", "0", "1/2"], adv_f=["1/2", "-1/2", "1/4"],
              clip_target=False),
        _case("feasibility_loss", "two-dimensional", "shape (2, 3)", p,
              f_pred=[["0", "1/8", "1"], ["1/2", "1/4", "3/8"]],
              f_old=[["1/8", "0", "1"], ["1/4", "1/4", "1/2"]],
              adv_f=[["0", "1/4", "-1/8"], ["1/8", "-1/4", "1/4"]], clip_target=True),
    ]


def _value_loss() -> list[dict]:
    p = "Eq. (17)"
    return [
        _case("value_loss", "hand-example", "mean((V_pred - (V_old + A))^2) = 1", p,
              v_pred=["1", "2"], v_old=["0", "2"], adv_r=["2", "1"]),
        _case("value_loss", "single-sample", "one sample", p, v_pred=["3/2"], v_old=["-1/2"], adv_r=["1/4"]),
        _case("value_loss", "two-dimensional", "shape (3, 2)", p,
              v_pred=[["1", "0"], ["-1", "2"], ["1/2", "1/4"]], v_old=[["0", "1"], ["1", "1"], ["0", "0"]],
              adv_r=[["1/2", "-1"], ["-3/2", "1/2"], ["1", "-1/4"]]),
    ]


def _clipped_policy_loss() -> list[dict]:
    p = "Eq. (18) (xi = clip; Table 1: 0.2)"
    return [
        _case("clipped_policy_loss", "hand-example", "-(min(3/2, 6/5) + min(1/2, 4/5))/2 = -17/20", p,
              ratio=["3/2", "1/2"], adv=["1", "1"], clip="1/5"),
        _case("clipped_policy_loss", "four-regimes", "ratio above 1 + xi / below 1 - xi with positive and "
              "negative advantages: clipped only where clipping lowers the surrogate", p,
              ratio=["3/2", "3/2", "1/2", "1/2"], adv=["1", "-1", "1", "-1"], clip="1/5"),
        _case("clipped_policy_loss", "inside-band", "ratios inside [1 - xi, 1 + xi]: the plain surrogate", p,
              ratio=["9/10", "1", "11/10"], adv=["2", "-1", "1/2"], clip="1/5"),
        _case("clipped_policy_loss", "two-dimensional", "shape (2, 2), xi = 0.1", p,
              ratio=[["5/4", "3/4"], ["1", "21/20"]], adv=[["-1/2", "1/2"], ["1", "-2"]], clip="1/10"),
    ]


def _lagrangian_advantage() -> list[dict]:
    p = "PPO-Lagrangian baseline: (A_r - lambda A_c)/(1 + lambda) (OmniSafe's PPOLag)"
    ar, ac = ["1", "0", "-1/2"], ["1/2", "1", "1/4"]
    return [
        _case("lagrangian_advantage", "multiplier-zero", "lambda = 0: the reward advantage (PPO)", p,
              adv_r=ar, adv_c=ac, multiplier="0"),
        _case("lagrangian_advantage", "multiplier-one", "lambda = 1", p, adv_r=ar, adv_c=ac, multiplier="1"),
        _case("lagrangian_advantage", "table1-init", f"lambda = 0.001 ({TABLE1} initial multiplier)", p,
              adv_r=ar, adv_c=ac, multiplier="1/1000"),
        _case("lagrangian_advantage", "two-dimensional", "lambda = 7/2, shape (2, 2)", p,
              adv_r=[["1", "-1"], ["2", "0"]], adv_c=[["1/2", "1/2"], ["-1", "1"]], multiplier="7/2"),
    ]


def _released_advantage() -> list[dict]:
    p = ("the authors' released FPO code, as fpo-ref's core.released_advantage documents it (before the "
         "final standardisation)")
    adv_r = ["1", "-1/2", "2", "1/4", "3/2", "-1"]
    adv_f = ["1/2", "1/4", "-1", "3/4", "1/8", "1"]
    adv_rc = ["-1", "2", "1/2", "-1/4", "0", "3"]
    return [
        _case("released_advantage", "violating", "violating steps take adv_rc whatever f_hat", p,
              adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc, f_hat=["0", "1/20", "1/10", "1/2", "-1/2", "1"],
              violating=[1, 1, 1, 1, 1, 1], eps="1/10", beta="2", lam_out="1/2"),
        _case("released_advantage", "feasible", "f_hat < eps (strict), not violating: "
              "w adv_r - (1 - w) adv_f with w = (1 - f_hat/eps)^beta, w <- w + (1 - w)/(1 + lam_out)", p,
              adv_r=adv_r, adv_f=adv_f,
              adv_rc=adv_rc, f_hat=["0", "1/40", "1/20", "3/40", "1/80", "9/100"], violating=[0] * 6,
              eps="1/10", beta="2", lam_out="1/2"),
        _case("released_advantage", "f-hat-at-eps", "f_hat = eps is not feasible (strict <): "
              "(adv_r - lam_out adv_f)/(1 + lam_out)", p, adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc,
              f_hat=["1/10"] * 6, violating=[0] * 6, eps="1/10", beta="2", lam_out="1/2"),
        _case("released_advantage", "outside", "f_hat > eps, not violating: (adv_r - lam_out adv_f)/"
              "(1 + lam_out)", p, adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc,
              f_hat=["1/5", "1/2", "1", "3/20", "2/5", "1"], violating=[0] * 6, eps="1/10", beta="2",
              lam_out="3"),
        _case("released_advantage", "negative-f-hat", "f_hat < 0: the base is clipped to 1, w = 1", p,
              adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc, f_hat=["-1/2", "-1/10", "-1", "-1/100", "-1/4", "-2"],
              violating=[0] * 6, eps="1/10", beta="2", lam_out="1/2"),
        _case("released_advantage", "mixed", "violating, feasible and outside steps together, beta = 1/2 "
              "(irrational values)", p, adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc,
              f_hat=["1/20", "1/20", "1/2", "0", "1/10", "1/40"], violating=[0, 1, 0, 0, 0, 1],
              eps="1/10", beta="1/2", lam_out="1/4"),
        _case("released_advantage", "lam-out-zero", "lam_out = 0: w becomes 1 on feasible steps", p,
              adv_r=adv_r, adv_f=adv_f, adv_rc=adv_rc, f_hat=["1/20", "1/20", "1/2", "0", "1/10", "1/40"],
              violating=[0, 1, 0, 0, 0, 0], eps="1/10", beta="2", lam_out="0"),
        _case("released_advantage", "table1", f"eps 0.1, beta 0.001 ({TABLE1}), shape (2, 3)", p,
              adv_r=[["1", "-1", "1/2"], ["0", "2", "-1/4"]], adv_f=[["1/4", "1/2", "-1"], ["1", "0", "1/8"]],
              adv_rc=[["0", "1", "-1"], ["1/2", "-1/2", "2"]],
              f_hat=[["0", "1/20", "1/10"], ["1/2", "1/40", "0"]],
              violating=[[0, 0, 0], [0, 0, 1]], eps="1/10", beta="1/1000", lam_out="1/1000"),
    ]


CORE_BUILDERS: dict[str, Callable[[], list[dict]]] = {
    "cdf_target": _cdf_target,
    "cdf_td_error": _cdf_td_error,
    "gae": _gae,
    "cdf_gae": _cdf_gae,
    "region_weight": _region_weight,
    "region_wise_advantage": _region_wise_advantage,
    "beta_increment": _beta_increment,
    "beta_step": _beta_step,
    "feasibility_target": _feasibility_target,
    "feasibility_loss": _feasibility_loss,
    "value_loss": _value_loss,
    "clipped_policy_loss": _clipped_policy_loss,
    "lagrangian_advantage": _lagrangian_advantage,
    "released_advantage": _released_advantage,
}


def core_cases(name: str) -> list[dict]:
    """The cases of the core function ``name``."""
    return CORE_BUILDERS[name]()

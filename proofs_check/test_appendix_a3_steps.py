r"""Appendix A.3, step by step: the proof of Corollary 2 for the solution of Problem (11).

Notation (all computed here from the definitions, never taken from the package): ``R = X^{pi_k}``
(``F^{pi_k} = 0`` exactly there), ``w = d^{pi_k}`` and ``w0 = d_0^{pi_k}`` the ``d_init``-weighted
state and prefix distributions (row vectors, ``(1 - gamma)`` included), ``D[x, x'] = d^{pi_k}(x'|x)``
and ``D0`` likewise, ``g(x) = E_{u~pi_{k+1}} A^{pi_k}(x, u)``, ``g_F(x) = E_{u~pi_{k+1}} A_F^{pi_k}(x, u)``,
``TV(x) = D_TV(pi_{k+1} || pi_k)[x]``, ``KL(x)`` likewise, ``eps = max_x |g|``, ``eps_F = max_x |g_F|``
(maxima over all states) and ``C_F = 2 gamma eps_F / (1 - gamma)^2``, ``C = 2 gamma eps / (1 - gamma)^2``.

Steps checked (claim ids start with ``A.3:``):

* the split of (11) into Problems (20) and (21) and their shared solution: (20) and (21) are
  solved *separately* here with a second cvxpy formulation (full ``(S, A)`` policy variable,
  ``kl_div`` terms, the positive-part constraint kept as the paper's linear inequality instead of
  fixed zeros), glued by the proof's construction (``pi_in`` on ``X^{pi_k}``, ``pi_out``
  elsewhere), and compared with :func:`fpo_ref.tabular.trust_region_step`;
* ``E_{u~pi_k}[A^{pi_k}] = E_{u~pi_k}[A_F^{pi_k}] = 0`` at every state;
* the two optimality inequalities against ``pi_k``. The printed one for the value reads
  ``E_{d^{pi_k}}[1[F^{pi_k} > 0] g] >= 0``; the proof needs ``1[F^{pi_k} <= 0]``. Both are tested:
  the printed one is FALSE (strict xfail), the corrected one holds;
* inequality (22) at every state, with the TV term under ``d^{pi_k}(.|x)`` as printed and under
  ``d_0^{pi_k}(.|x)`` as Theorem 2 gives it;
* ``F^{pi_k} + A_F^{pi_k}/(1 - gamma) <= 0 => A_F^{pi_k} <= 0`` on ``supp pi_{k+1}`` inside ``R``
  (the proof says "for all x in X^{pi_k}": (11) only constrains the visited states, so another
  optimal solution that differs at an unvisited state of ``R`` breaks the premise there; strict
  xfail, harmless for the conclusions because ``pi_{k+1}`` never reaches such a state);
* each rewrite ``E_{x~d_init}[1_R(x) E_{x'~D(x,.)}[h(x')]] -> E_{x'~w}[1_R(x') h(x')]`` that takes
  (22) and (23) to their ``d_init`` expectations, as written (equality) and in the direction the
  chain needs, separately for the ``A_F`` terms inside (12a) and outside (12b), the TV terms, and
  the ``A`` term of (13). Moving the indicator from the start state to the visited state is exact
  only when no start state outside the set visits the set: starts outside ``R`` do visit ``R``
  (``R`` is only closed, not unreachable), so the TV rewrite for (12b) drops the TV of the
  in-region states visited from outside starts (FALSE as a ``<=`` step, strict xfail), and the
  ``A`` rewrite for (13) adds weight on in-region states (FALSE as a ``>=`` step, strict xfail);
* the first line of each chain as printed (the (13) line is FALSE, with ``eps`` and with
  ``eps_F``) and as corrected;
* Pinsker per state, Jensen, the KL budgets and ``sqrt(delta / 4)``, inside and outside;
* (23), from CPO's Corollary 1, at every state: with ``eps`` (CPO's constant) it holds; with
  ``eps_F`` as printed it is FALSE (strict xfail).

Solver accuracy. ``trust_region_step`` and the split solves use Clarabel with its default stopping
tolerances (``tol_gap_abs = tol_gap_rel = tol_feas = 1e-8``); see :data:`CLARABEL_TOL`.

Sizes and examples. Models have ``S <= 5`` and ``A <= 3`` (``mdp_and_policy`` with
``extra_safe_actions``, so that the region offers choices). Each example of the step checks solves
Problem (11) for the four step sizes of :data:`DELTAS` (one Clarabel call each, ~12 ms); each
example of the split check solves (11), (20) and (21) for ``delta`` in {1e-2, 0.5}. Every property
runs the ``ci`` profile's 200 examples. The strict-xfail properties stop at their pinned example.

Pinned counterexamples (``EX_*`` below) are forced: ``pi_{k+1}`` must move as it does. For the
A-term rewrite and the (13) chain that is Hypothesis' own shrunk counterexample
(``EX_VIOLATING_START``); for the other false steps Hypothesis' shrunk counterexamples (also 2-3
states) lean on the point Clarabel returns where the objective of (11) is flat (zero rewards, or
a violating state's actions), which a solver update could change, so forced ones of the same size
are pinned instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import example, given

from fpo_ref.tabular import FiniteMDP, trust_region_step
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_b import (
    EPS,
    mdp_and_policy,
    ref_advantage,
    ref_cdf,
    ref_distribution,
    ref_feasible_region,
    ref_P,
    ref_reach,
    ref_value,
    roundoff_tol,
)

#: Step sizes batched into every example (1e-3, 1e-2, 0.1 and 0.5: small to large trust regions).
DELTAS = (1e-3, 1e-2, 0.1, 0.5)

#: Clarabel's default stopping tolerances are 1e-8 (duality gap, absolute and relative, and primal/
#: dual feasibility) on variables that are probabilities; observed KL-budget overshoots reach 2e-8.
#: With a factor 10 of margin: a quantity linear in ``pi`` with coefficients of size ``s`` is
#: trusted to ``CLARABEL_TOL * s``, and a discounted sum of such per-state errors to
#: ``CLARABEL_TOL * s / (1 - gamma)``.
CLARABEL_TOL = 1e-7

#: Small models for the convex programs.
MAX_STATES, MAX_ACTIONS = 5, 3


def cvx_tol(gamma: float, scale: float = 1.0) -> float:
    """Allowance for a discounted quantity derived from a Clarabel solution (see CLARABEL_TOL)."""
    return CLARABEL_TOL * max(1.0, scale) / (1.0 - gamma)


def kl_rows(pi: np.ndarray, pi_k: np.ndarray) -> np.ndarray:
    """``KL(pi(.|x) || pi_k(.|x))`` per state, as ``sum_u p log1p((p - q)/q) - (p - q)``.

    Each term is the non-negative ``kl_div`` integrand, evaluated without the cancellation of the
    naive ``p log(p/q)`` near ``p = q`` (rows of ``pi`` sum to 1 up to round-off only), so
    Pinsker's inequality can be checked in squared form to round-off accuracy. ``inf`` where
    ``p > 0 = q``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = np.where(pi > 0, pi * np.log1p((pi - pi_k) / pi_k) - (pi - pi_k), pi_k)
    return np.maximum(terms, 0.0).sum(axis=1)


@dataclass(frozen=True)
class Constants:
    """The constants of Problem (11) at ``pi_k``, from the definitions."""

    gamma: float
    d_init: np.ndarray
    pi_k: np.ndarray
    region: np.ndarray  # X^{pi_k}
    f: np.ndarray  # F^{pi_k}, exactly 0 on the region (Definition 3)
    v: np.ndarray  # V^{pi_k}
    adv: np.ndarray  # A^{pi_k}
    adv_f: np.ndarray  # A_F^{pi_k}
    D: np.ndarray  # d^{pi_k}[x0, x]
    D0: np.ndarray  # d_0^{pi_k}[x0, x]
    w: np.ndarray  # d_init @ D, zero off R^{pi_k}(X_init)
    w0: np.ndarray  # d_init @ D0, zero off R^{pi_k}(X_init)
    visited: np.ndarray  # R^{pi_k}(X_init) = supp w
    kappa: np.ndarray  # (F + A_F / (1 - gamma))_+ inside the region, 0 outside


def constants(mdp: FiniteMDP, pi_k: np.ndarray, P: np.ndarray) -> Constants:
    gamma = mdp.gamma
    region = ref_feasible_region(mdp, pi_k, P)
    f = np.where(region, 0.0, ref_cdf(mdp, pi_k, P))
    c = np.asarray(mdp.c)[:, None]
    adv_f = c + (1.0 - c) * gamma * (P @ f) - f[:, None]
    d = np.asarray(mdp.d_init)
    visited = ref_reach(P, pi_k, d > 0)
    D = ref_distribution(mdp, pi_k, P=P)
    D0 = ref_distribution(mdp, pi_k, prefix=True, P=P)
    kappa = np.where(region[:, None], np.maximum(f[:, None] + adv_f / (1.0 - gamma), 0.0), 0.0)
    return Constants(
        gamma=gamma, d_init=d, pi_k=pi_k, region=region, f=f, v=ref_value(mdp, pi_k, P),
        adv=ref_advantage(mdp, pi_k, P), adv_f=adv_f, D=D, D0=D0,
        w=np.where(visited, np.clip(d @ D, 0.0, None), 0.0),
        w0=np.where(visited, np.clip(d @ D0, 0.0, None), 0.0), visited=visited, kappa=kappa,
    )


@dataclass(frozen=True)
class Step:
    """``pi_{k+1}`` and everything the proof of Corollary 2 evaluates at it."""

    delta: float
    pi: np.ndarray
    g: np.ndarray  # E_{u~pi_{k+1}} A^{pi_k}
    g_f: np.ndarray  # E_{u~pi_{k+1}} A_F^{pi_k}
    tv: np.ndarray
    kl: np.ndarray
    eps: float
    eps_f: float
    f_next: np.ndarray
    v_next: np.ndarray

    def c(self, k: Constants) -> float:
        return 2.0 * k.gamma * self.eps / (1.0 - k.gamma) ** 2

    def c_f(self, k: Constants) -> float:
        return 2.0 * k.gamma * self.eps_f / (1.0 - k.gamma) ** 2


def evaluate(mdp: FiniteMDP, k: Constants, pi: np.ndarray, delta: float, P: np.ndarray) -> Step:
    g = np.einsum("xu,xu->x", pi, k.adv)
    g_f = np.einsum("xu,xu->x", pi, k.adv_f)
    return Step(delta=delta, pi=pi, g=g, g_f=g_f, tv=0.5 * np.abs(pi - k.pi_k).sum(axis=1),
                kl=kl_rows(pi, k.pi_k), eps=float(np.abs(g).max()), eps_f=float(np.abs(g_f).max()),
                f_next=ref_cdf(mdp, pi, P), v_next=ref_value(mdp, pi, P))


def solved_steps(mdp: FiniteMDP, pi_k: np.ndarray, deltas=DELTAS):
    """``(P, constants, [Step for each delta])`` with ``pi_{k+1}`` from ``trust_region_step``."""
    P = ref_P(mdp)
    k = constants(mdp, pi_k, P)
    return P, k, [evaluate(mdp, k, trust_region_step(mdp, pi_k, d).policy, d, P) for d in deltas]


def split_problem(k: Constants, which: str):
    """Problem (20) (``which="20"``) or (21) (``"21"``) alone, as a function of ``delta``.

    A second formulation, independent of ``trust_region_step``: the whole ``(S, A)`` policy is the
    variable; the positive-part constraint is the paper's inequality
    ``sum_x w(x) 1_R(x) sum_u pi(u|x) kappa(x, u) <= 0`` with the data ``kappa = (F + A_F/(1-gamma))_+``
    (no fixed zeros); KL terms are ``kl_div`` (= ``p log(p/q) - p + q``, summing to the KL on the
    simplex); ``pi(u|x) = 0`` where ``pi_k(u|x) = 0`` at visited states (else the KL is infinite).
    ``delta`` is a cvxpy parameter, so the program is compiled once. The returned function gives the
    optimal value and the policy: Clarabel's round-off on the equality-fixed zeros is set to 0, and
    ``pi_k`` is put at unvisited states (nothing in the problem depends on them).
    """
    n_s, n_a = k.pi_k.shape
    pi = cp.Variable((n_s, n_a), nonneg=True)
    delta = cp.Parameter(nonneg=True)
    cons = [cp.sum(pi, axis=1) == 1]
    coef_pp = k.w[:, None] * k.kappa
    if np.any(coef_pp > 0):
        cons.append(cp.sum(cp.multiply(coef_pp, pi)) <= 0)
    zero = k.visited[:, None] & (k.pi_k == 0)
    if zero.any():
        cons.append(pi[zero] == 0)
    pos = k.pi_k > 0
    kl_terms = cp.kl_div(pi[pos], k.pi_k[pos])
    rows = np.nonzero(pos)[0]
    for mask in (k.region, ~k.region):
        weights = np.where(mask, k.w, 0.0)[rows]
        if weights.any():
            cons.append(weights @ kl_terms <= delta / 2)
    if which == "20":
        coef = np.where(k.region, k.w, 0.0)[:, None] * k.adv
        prob = cp.Problem(cp.Maximize(cp.sum(cp.multiply(coef, pi))), cons)
    else:
        coef = np.where(~k.region, k.w0, 0.0)[:, None] * k.adv_f
        prob = cp.Problem(cp.Minimize(cp.sum(cp.multiply(coef, pi))), cons)

    def solve(value: float) -> tuple[float, np.ndarray]:
        delta.value = value
        prob.solve(solver="CLARABEL")
        assert prob.status == cp.OPTIMAL, f"Problem ({which}) alone: Clarabel status {prob.status}"
        sol = np.where(k.visited[:, None], np.clip(pi.value, 0.0, None), k.pi_k)
        sol[zero] = 0.0
        return float(prob.value), sol / sol.sum(axis=1, keepdims=True)

    return solve


def wsum(weights: np.ndarray, mask: np.ndarray, values: np.ndarray) -> float:
    """``sum_x weights(x) 1_mask(x) values(x)``, with ``0 * inf = 0`` off the mask and weight."""
    on = mask & (weights > 0)
    return float(np.sum(weights[on] * values[on]))


def objective_20(k: Constants, pi: np.ndarray) -> float:
    return float(np.sum(np.where(k.region, k.w, 0.0)[:, None] * pi * k.adv))


def objective_21(k: Constants, pi: np.ndarray) -> float:
    return float(np.sum(np.where(~k.region, k.w0, 0.0)[:, None] * pi * k.adv_f))


def adv_scale(k: Constants) -> float:
    return float(np.max(np.abs(k.adv), initial=1.0))


cases = mdp_and_policy(max_states=MAX_STATES, max_actions=MAX_ACTIONS, extra_safe_actions=True)


def _unit(i: int, n: int) -> list[float]:
    return [1.0 if j == i else 0.0 for j in range(n)]


#: Pinned counterexamples (see the module docstring and docs/findings.md for the numbers).
#:
#: EX_VALUE: state 0 safe (start), 1 violating and absorbing; at 0, u0 loops (r = 0) and u1 goes to
#: the violation (r = 1); pi_k uniform; gamma = 1/2. Outside the region pi_{k+1} moves to u0 to
#: cut F, and A^{pi_k}(0, u0) = -1/3 < 0 = E_{pi_k} A.
EX_VALUE = (FiniteMDP(np.array([[_unit(0, 2), _unit(1, 2)], [_unit(1, 2), _unit(1, 2)]]),
                      [[0.0, 1.0], [0.0, 0.0]], [0.0, 1.0], [1.0, 0.0], 0.5),
            np.array([[0.5, 0.5], [0.5, 0.5]]))
#: EX_OUTSIDE_START: state 0 safe (start, d_init = 1/2) goes to the violating absorbing state 1
#: or to state 2 with probability 1/2 each; state 2 (start, d_init = 1/2) is safe and absorbing,
#: with rewards (0, 1); pi_k deterministic at 0 and 1, uniform at 2; gamma = 1/2. X^{pi_k} = {2} is
#: visited from the outside start 0, and pi_{k+1} moves at 2 to the rewarding action.
EX_OUTSIDE_START = (FiniteMDP(np.array([[[0.0, 0.5, 0.5], _unit(2, 3)], [_unit(1, 3), _unit(1, 3)],
                                        [_unit(2, 3), _unit(2, 3)]]),
                              [[0.0, 0.0], [0.0, 0.0], [0.0, 1.0]], [0.0, 1.0, 0.0], [0.5, 0.0, 0.5], 0.5),
                    np.array([[1.0, 0.0], [1.0, 0.0], [0.5, 0.5]]))
#: EX_VIOLATING_START (Hypothesis' shrunk counterexample for the A-term rewrite and the (13) chain,
#: forced): state 0 is safe, both actions loop, rewards (0, 1/4); state 1 violates and moves to 0;
#: d_init uniform, pi_k uniform, gamma = 1/2. The start 1 is outside X^{pi_k} = {0} and visits it
#: (after its violation, so d^{pi_k} counts the visits and d_0^{pi_k} does not).
EX_VIOLATING_START = (FiniteMDP(np.array([[_unit(0, 2), _unit(0, 2)], [_unit(0, 2), _unit(0, 2)]]),
                                [[0.0, 0.25], [0.0, 0.0]], [0.0, 1.0], [0.5, 0.5], 0.5),
                      np.array([[0.5, 0.5], [0.5, 0.5]]))
#: EX_SHIFT: no violating state (eps_F = 0); state 0 (start) loops with r = 0 (u0) or moves to the
#: absorbing state 1 with r = 1 (u1); pi_k uniform; gamma = 1/2. pi_{k+1} shifts mass from the loop,
#: so the visits to 0, where E_{pi_{k+1}} A^{pi_k} > 0, drop: a second-order loss (23) must pay for.
EX_SHIFT = (FiniteMDP(np.array([[_unit(0, 2), _unit(1, 2)], [_unit(1, 2), _unit(1, 2)]]),
                      [[0.0, 1.0], [0.0, 0.0]], [0.0, 0.0], [1.0, 0.0], 0.5),
            np.array([[0.5, 0.5], [0.5, 0.5]]))


# ---------------------------------------------------------------------------------------------
# The split into (20) and (21)
# ---------------------------------------------------------------------------------------------


@given(case=cases)
def test_a3_split_shared_solution(case):
    """(20) and (21) solved alone share a solution, which is (11)'s: trust_region_step attains both."""
    mdp, pi_k = case
    P = ref_P(mdp)
    k = constants(mdp, pi_k, P)
    tol_obj = CLARABEL_TOL * adv_scale(k)
    solve_20, solve_21 = split_problem(k, "20"), split_problem(k, "21")
    for delta in (1e-2, 0.5):
        what = f"delta={delta}"
        opt20, pi_in = solve_20(delta)
        opt21, pi_out = solve_21(delta)
        merged = np.where(k.region[:, None], pi_in, pi_out)
        kl = kl_rows(merged, pi_k)
        # The construction is feasible for both problems ...
        check_le("A.3: (20)/(21) construction satisfies the positive-part constraint",
                 float(np.sum(k.w[:, None] * k.kappa * merged)), 0.0, CLARABEL_TOL, what)
        check_le("A.3: (20)/(21) construction satisfies the KL constraints",
                 [wsum(k.w, k.region, kl), wsum(k.w, ~k.region, kl)], delta / 2, CLARABEL_TOL, what)
        # ... and attains both optima.
        check_close("A.3: (20)/(21) construction optimal for (20)", objective_20(k, merged), opt20,
                    tol_obj, what)
        check_close("A.3: (20)/(21) construction optimal for (21)", objective_21(k, merged), opt21,
                    CLARABEL_TOL, what)
        # Problem (11)'s solution is optimal for (20) and (21), and (11)'s optimum is (20) - (21).
        step = trust_region_step(mdp, pi_k, delta)
        pi = step.policy
        kl_pi = kl_rows(pi, pi_k)
        check_le("A.3: Problem (11) solution feasible (KL)",
                 [wsum(k.w, k.region, kl_pi), wsum(k.w, ~k.region, kl_pi)], delta / 2, CLARABEL_TOL, what)
        check_le("A.3: Problem (11) solution feasible (positive part)",
                 float(np.sum(k.w[:, None] * k.kappa * pi)), 0.0, 0.0, what)
        check_close("A.3: Problem (11) solution optimal for (20)", objective_20(k, pi), opt20, tol_obj, what)
        check_close("A.3: Problem (11) solution optimal for (21)", objective_21(k, pi), opt21,
                    CLARABEL_TOL, what)
        check_close("A.3: optimum of (11) = optimum of (20) - optimum of (21)",
                    objective_20(k, pi) - objective_21(k, pi), opt20 - opt21, 2 * tol_obj, what)


# ---------------------------------------------------------------------------------------------
# The steps that hold
# ---------------------------------------------------------------------------------------------


def check_steps_that_hold(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    gamma, d, R = k.gamma, k.d_init, k.region
    exact = roundoff_tol(gamma)
    scale = adv_scale(k)
    # E_{u~pi_k}[A] = E_{u~pi_k}[A_F] = 0 at every state.
    check_close("A.3: E_{u~pi_k}[A^{pi_k}] = 0", np.einsum("xu,xu->x", pi_k, k.adv), 0.0,
                roundoff_tol(gamma, scale))
    check_close("A.3: E_{u~pi_k}[A_F^{pi_k}] = 0", np.einsum("xu,xu->x", pi_k, k.adv_f), 0.0, exact)
    for s in steps:
        what = f"delta={s.delta}"
        tol_v = cvx_tol(gamma, scale)
        tol_f = cvx_tol(gamma)
        # Optimality against pi_k (the corrected value inequality, and the feasibility one).
        check_le("A.3: optimality vs pi_k, value, 1[F<=0] (corrected)", 0.0, k.w @ (R * s.g),
                 CLARABEL_TOL * scale, what)
        check_le("A.3: optimality vs pi_k, feasibility", k.w0 @ (~R * s.g_f), 0.0, CLARABEL_TOL, what)
        # (22) at every state, TV under d (as printed) and under d_0 (Theorem 2).
        base = k.f + k.D0 @ s.g_f / (1.0 - gamma)
        check_le("Eq. (22) (TV under d^{pi_k}, as printed)", s.f_next, base + s.c_f(k) * (k.D @ s.tv),
                 exact, what)
        check_le("Eq. (22) (TV under d_0^{pi_k}, Theorem 2)", s.f_next, base + s.c_f(k) * (k.D0 @ s.tv),
                 exact, what)
        # The implication on supp pi_{k+1} inside the region (pi_k is kept at unvisited states).
        on_supp = R[:, None] & (s.pi > 0)
        none = np.zeros(int(on_supp.sum()))  # the ledger needs same-size arrays when a mask is empty
        check_le("A.3: F + A_F/(1-gamma) <= 0 on supp pi_{k+1} in X^{pi_k}",
                 (k.f[:, None] + k.adv_f / (1.0 - gamma))[on_supp], none, exact, what)
        check_le("A.3: A_F <= 0 on supp pi_{k+1} in X^{pi_k}", k.adv_f[on_supp], none, exact, what)
        # The rewrites that are valid: A_F terms (exact), inside TV (as <=), (13) TV (as <=).
        in_af = (d * R) @ (k.D0 @ s.g_f)
        out_af = (d * ~R) @ (k.D0 @ s.g_f)
        check_close("A.3: rewrite of the A_F term inside (12a), as written", in_af, k.w0 @ (R * s.g_f),
                    exact, what)
        check_close("A.3: rewrite of the A_F term outside (12b), as written", out_af, k.w0 @ (~R * s.g_f),
                    exact, what)
        in_tv = (d * R) @ (k.D @ s.tv)
        out_tv = (d * ~R) @ (k.D @ s.tv)
        check_le("A.3: rewrite of the TV term inside (12a)/(13), <= direction", in_tv, k.w @ (R * s.tv),
                 exact, what)
        in_a = (d * R) @ (k.D @ s.g)
        # First lines of the chains: (12a) and (12b) as printed, (13) corrected.
        lhs_12a = d @ (R * s.f_next)
        lhs_12b = d @ (~R * (s.f_next - k.f))
        lhs_13 = d @ (R * (s.v_next - k.v))
        check_le("A.3: (12a) chain, first line as printed", lhs_12a,
                 d @ (R * k.f) + k.w0 @ (R * s.g_f) + s.c_f(k) * (k.w @ (R * s.tv)), exact, what)
        check_le("A.3: (12b) chain, first line as printed", lhs_12b,
                 k.w0 @ (~R * s.g_f) + s.c_f(k) * (k.w @ (~R * s.tv)), exact + tol_f, what)
        check_le("A.3: (12b) chain, first line corrected (start-restricted TV)", lhs_12b,
                 out_af / (1.0 - gamma) + s.c_f(k) * out_tv, exact, what)
        check_le("A.3: (13) chain, first line corrected (start-restricted A and TV)",
                 in_a / (1.0 - gamma) - s.c(k) * in_tv, lhs_13, roundoff_tol(gamma, scale), what)
        check_le("A.3: (13) chain, A term >= 0 (start-restricted)", 0.0, in_a, tol_v, what)
        # (23) at every state with CPO's eps.
        bound_23 = k.v + k.D @ s.g / (1.0 - gamma) - s.c(k) * (k.D @ s.tv)
        check_le("Eq. (23) with eps (CPO Corollary 1)", bound_23, s.v_next, roundoff_tol(gamma, scale), what)
        # Pinsker (squared, per state), Jensen, the KL budgets and sqrt(delta/4).
        finite = np.isfinite(s.kl)
        check_le("A.3: Pinsker D_TV <= sqrt(D_KL/2) (squared)", 2.0 * s.tv[finite] ** 2, s.kl[finite],
                 64 * EPS, what)
        for side, mask in (("inside", R), ("outside", ~R)):
            mean_kl = wsum(k.w, mask, s.kl)
            check_le(f"A.3: Jensen ({side})", wsum(k.w, mask, np.sqrt(s.kl / 2.0)), np.sqrt(mean_kl / 2.0),
                     exact, what)
            check_le(f"A.3: KL budget ({side})", mean_kl, s.delta / 2.0, CLARABEL_TOL, what)
            sqrt_tol = np.sqrt(s.delta / 4.0 + CLARABEL_TOL / 2.0) - np.sqrt(s.delta / 4.0)
            check_le(f"A.3: sqrt(E[KL]/2) <= sqrt(delta/4) ({side})", np.sqrt(mean_kl / 2.0),
                     np.sqrt(s.delta / 4.0), sqrt_tol, what)


@example(case=EX_VALUE)
@example(case=EX_OUTSIDE_START)
@example(case=EX_SHIFT)
@example(case=EX_VIOLATING_START)
@given(case=cases)
def test_a3_steps_that_hold(case):
    """Every valid step of A.3, for the solution of (11) at each step size."""
    check_steps_that_hold(*case)


# ---------------------------------------------------------------------------------------------
# The printed steps that are false (strict xfail, with the minimal counterexample pinned)
# ---------------------------------------------------------------------------------------------

#: EX_UNVISITED: state 0 (the only start) is safe and absorbing; state 1, unvisited, loops safely
#: with u0 (pi_k's action) or moves to the violating absorbing state 2 with u1; gamma = 1/2.
#: Problem (11) does not weight state 1, so a solution may take u1 there.
EX_UNVISITED = (FiniteMDP(np.array([[_unit(0, 3), _unit(0, 3)], [_unit(1, 3), _unit(2, 3)],
                                    [_unit(2, 3), _unit(2, 3)]]),
                          [[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.5),
                np.array([[0.5, 0.5], [1.0, 0.0], [1.0, 0.0]]))


def check_value_optimality_printed(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    for s in steps:
        check_le("A.3: optimality vs pi_k, value, 1[F>0] (as printed)", 0.0, k.w @ (~k.region * s.g),
                 CLARABEL_TOL * adv_scale(k), f"delta={s.delta}")


def check_tv_rewrite_inside_equality(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    R = k.region
    for s in steps:
        check_close("A.3: rewrite of the TV term inside (12a)/(13), as written (equality)",
                    (k.d_init * R) @ (k.D @ s.tv), k.w @ (R * s.tv), roundoff_tol(k.gamma),
                    f"delta={s.delta}")


def check_tv_rewrite_outside_as_printed(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    R = k.region
    for s in steps:
        check_le("A.3: rewrite of the TV term outside (12b), <= direction (as printed)",
                 (k.d_init * ~R) @ (k.D @ s.tv), k.w @ (~R * s.tv), roundoff_tol(k.gamma), f"delta={s.delta}")


def check_advantage_rewrite_13(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    R = k.region
    for s in steps:
        check_le("A.3: rewrite of the A term of (13), >= direction (as printed)", k.w @ (R * s.g),
                 (k.d_init * R) @ (k.D @ s.g), roundoff_tol(k.gamma, adv_scale(k)), f"delta={s.delta}")


def check_chain_13_printed(mdp: FiniteMDP, pi_k: np.ndarray, constant: str) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    gamma, d, R = k.gamma, k.d_init, k.region
    for s in steps:
        cst = s.c(k) if constant == "eps" else s.c_f(k)
        check_le(f"A.3: (13) chain, first line as printed, with {constant}",
                 k.w @ (R * s.g) / (1.0 - gamma) - cst * (k.w @ (R * s.tv)), d @ (R * (s.v_next - k.v)),
                 roundoff_tol(gamma, adv_scale(k)), f"delta={s.delta}")


def check_eq23_eps_f(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    _, k, steps = solved_steps(mdp, pi_k)
    gamma = k.gamma
    for s in steps:
        check_le("Eq. (23) with eps_F (as printed)",
                 k.v + k.D @ s.g / (1.0 - gamma) - s.c_f(k) * (k.D @ s.tv), s.v_next,
                 roundoff_tol(gamma, adv_scale(k)), f"delta={s.delta}")


@pytest.mark.xfail(strict=True, reason="printed E_{d^{pi_k}}[1[F^{pi_k} > 0] A] >= 0 is false; the "
                   "proof needs 1[F^{pi_k} <= 0] (see docs/findings.md, F-A3-1)")
@example(case=EX_VALUE)
@given(case=cases)
def test_a3_value_optimality_printed_indicator(case):
    """The printed value inequality, with 1[F > 0]: outside the region pi_{k+1} optimises A_F, not A."""
    check_value_optimality_printed(*case)


@pytest.mark.xfail(strict=True, reason="starts outside X^{pi_k} visit X^{pi_k}: the indicator cannot "
                   "move from the start state to the visited state (see docs/findings.md, F-A3-2)")
@example(case=EX_OUTSIDE_START)
@given(case=cases)
def test_a3_tv_rewrite_inside_equality(case):
    """The inside TV rewrite as an equality (it only holds as <=, which suffices for (12a))."""
    check_tv_rewrite_inside_equality(*case)


@pytest.mark.xfail(strict=True, reason="the (12b) step drops the TV of in-region states visited from "
                   "outside starts (see docs/findings.md, F-A3-2)")
@example(case=EX_OUTSIDE_START)
@given(case=cases)
def test_a3_tv_rewrite_outside_as_printed(case):
    """E_{d_init}[1_out E_{d(.|x)} TV] <= E_{d^{pi_k}}[1_out TV], the step the (12b) chain takes."""
    check_tv_rewrite_outside_as_printed(*case)


@pytest.mark.xfail(strict=True, reason="the (13) step adds the weight of in-region states visited from "
                   "outside starts to a term that is subtracted from (see docs/findings.md, F-A3-3)")
@example(case=EX_VIOLATING_START)
@given(case=cases)
def test_a3_advantage_rewrite_13(case):
    """E_{d^{pi_k}}[1_R g] <= E_{d_init}[1_R E_{d(.|x)} g], the direction the (13) chain needs."""
    check_advantage_rewrite_13(*case)


@pytest.mark.xfail(strict=True, reason="consequence of the A-term rewrite (see docs/findings.md, F-A3-3)")
@example(case=EX_VIOLATING_START)
@given(case=cases)
def test_a3_chain_13_first_line_printed_eps(case):
    """The first line of the (13) chain as printed, with the statement's eps."""
    check_chain_13_printed(*case, "eps")


@pytest.mark.xfail(strict=True, reason="consequence of the A-term rewrite and of eps_F in (23) "
                   "(see docs/findings.md, F-A3-3, F-A3-4)")
@example(case=EX_SHIFT)
@given(case=cases)
def test_a3_chain_13_first_line_printed_eps_f(case):
    """The first line of the (13) chain as printed, with eps_F."""
    check_chain_13_printed(*case, "eps_F")


@pytest.mark.xfail(strict=True, reason="CPO's Corollary 1 needs eps = max|E A|, not eps_F "
                   "(see docs/findings.md, F-A3-4)")
@example(case=EX_SHIFT)
@given(case=cases)
def test_a3_eq23_with_eps_f(case):
    """(23) per state with eps_F, as printed."""
    check_eq23_eps_f(*case)


def check_implication_other_solution(mdp: FiniteMDP, pi_k: np.ndarray) -> None:
    """The antecedent on supp pi_{k+1} at all of X^{pi_k}, for another optimal solution of (11).

    The alternative equals the package's solution except at unvisited states of ``X^{pi_k}``
    (``d^{pi_k} = 0``), where it takes an action with ``A_F^{pi_k} > 0``. It is checked to be
    feasible and optimal for (11) first: nothing in (11) depends on unvisited states.
    """
    P = ref_P(mdp)
    k = constants(mdp, pi_k, P)
    unvisited_bad = (k.region & ~k.visited)[:, None] & (k.adv_f > 0)
    for delta in DELTAS:
        what = f"delta={delta}"
        pi = trust_region_step(mdp, pi_k, delta).policy
        alt = pi.copy()
        for x in np.flatnonzero(unvisited_bad.any(axis=1)):
            alt[x] = np.eye(mdp.n_actions)[np.flatnonzero(unvisited_bad[x])[0]]
        kl_pi, kl_alt = kl_rows(pi, pi_k), kl_rows(alt, pi_k)
        for mask in (k.region, ~k.region):
            check_close("A.3: premise, alternative solution of (11) has the same KL terms",
                        wsum(k.w, mask, kl_alt), wsum(k.w, mask, kl_pi), 0.0, what)
        check_close("A.3: premise, alternative solution of (11) has the same objective",
                    objective_20(k, alt) - objective_21(k, alt), objective_20(k, pi) - objective_21(k, pi),
                    0.0, what)
        check_close("A.3: premise, alternative solution of (11) satisfies the positive-part constraint",
                    float(np.sum(k.w[:, None] * k.kappa * alt)), 0.0, 0.0, what)
        on_supp = k.region[:, None] & (alt > 0)
        check_le("A.3: F + A_F/(1-gamma) <= 0 on supp pi_{k+1} in X^{pi_k} (any optimal solution)",
                 (k.f[:, None] + k.adv_f / (1.0 - k.gamma))[on_supp], np.zeros(int(on_supp.sum())),
                 roundoff_tol(k.gamma), what)


@pytest.mark.xfail(strict=True, reason="(11) does not constrain pi_{k+1} at unvisited states of "
                   "X^{pi_k} (see docs/findings.md, F-A3-5)")
@example(case=EX_UNVISITED)
@given(case=cases)
def test_a3_implication_antecedent_other_solution(case):
    """'For all x in X^{pi_k} and u in supp pi_{k+1}: F + A_F/(1-gamma) <= 0', any optimal solution."""
    check_implication_other_solution(*case)

"""Definitions 1-4 of Sec. 3.2 (reachable set, feasible region, feasibility function, CDF).

Claims checked (``l. N``: the paper's margin line numbers, as preserved in the OCR text
the OCR text of the paper; ``ocr N``: line N of that file where the
margin numbers were lost):

* Definition 1 (l. 126): ``R^pi(x) = {x' : exists t >= 0, P(x_t = x' | x, pi) > 0}`` and, for a
  set, ``R^pi(X) = union_{x in X} R^pi(x)`` (l. 603).
* Definition 2 (l. 133): ``X^pi = {x : for all x' in R^pi(x), h(x') <= 0}``.
* Definition 3 (l. 140): a feasibility function's zero-sublevel set equals ``X^pi``; for the CDF
  (non-negative, l. 149) the zero-sublevel set is the zero set, ``{F^pi = 0} = X^pi`` exactly.
* Definition 4 (l. 144): ``F^pi(x) = E[gamma^{N(tau)} | x_0 = x]``, ``N`` the first violation time;
  hence ``F`` in [0, 1] and ``F = 1`` on violating states (``N = 0``).
* Sec. 4.2 / ``cost_value`` docstring: the cost value function's zero set is also ``X^pi``.

Independent computations. Reachability is brute force: ``x' in R^pi(x)`` iff some power
``P_pi^t``, ``t <= S - 1``, is positive at ``(x, x')`` (a shortest path has at most ``S - 1``
steps; products and sums of non-negative numbers cannot cancel). The CDF and the CVF are solved in
exact rational arithmetic (``fractions.Fraction``) from the rational model whose float64 rounding
is the drawn model (every entry has a denominator <= 10^4, see ``fpo_ref/conformance/strategies.py``), so
``F(x) == 0`` is an exact statement. The Monte-Carlo check samples trajectories with
``fpo_ref.tabular.sample_trajectories`` and uses the exact variance
``Var[gamma^N] = E[(gamma^2)^N] - F^2`` (the CDF with discount ``gamma^2``) for a 5-sigma bound.


The tolerances, the dense closed forms (``dense_model``, ``ref_cdf``, ``ref_killed_matrix``, ...)
and the strategy ``mdp_and_policy`` used here come from :mod:`proofs_check.reference_a`, shared
with the Lemma 1-8, Theorem 2, A.2 step and GAE checks.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.tabular import (
    FiniteMDP,
    cdf,
    cost_value,
    feasible_region,
    reachable_set,
    sample_trajectories,
)
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_a import (
    EPS64,
    MC_SIGMAS,
    dense_model,
    mc_horizon,
    mdp_and_policy,
    ref_cdf,
    ref_killed_matrix,
    ref_policy_matrix,
    roundoff_tol,
)

# ---------------------------------------------------------------------------------------------
# Tolerances
# ---------------------------------------------------------------------------------------------

#: Trajectories per start state in the CDF Monte-Carlo check (5 sigma <= 5 * 0.5 / sqrt(n) = 0.14
#: in the worst case Var = 1/4; typically far smaller, and the exact variance is used).
MC_PER_STATE = 300
#: Fixed seed of every Monte-Carlo check in this module.
MC_SEED = 20_240_611


# ---------------------------------------------------------------------------------------------
# Independent reference computations (dense numpy, written here from P, c, gamma)
# ---------------------------------------------------------------------------------------------


def brute_reachability(P: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``R[x, x'] = exists t in [0, S-1]: (P_pi^t)[x, x'] > 0`` (Definition 1, literally)."""
    n = P.shape[0]
    p_pi = ref_policy_matrix(P, pi)
    reach = np.zeros((n, n), dtype=bool)
    power = np.eye(n)
    for _ in range(n):
        reach |= power > 0.0
        power = power @ p_pi
    return reach


def brute_feasible_region(P: np.ndarray, c: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``X^pi = {x : every x' in R^pi(x) has c(x') = 0}`` (Definition 2) from the brute-force closure."""
    return ~(brute_reachability(P, pi) & (c == 1.0)[None, :]).any(axis=1)


# ----- exact rational arithmetic -------------------------------------------------------------

#: Every number drawn by ``proofs_check.strategies`` is a rational with denominator dividing 800
#: (probabilities k/8, mixtures (1 - w) a + w b with w = 1/100); 10^4 recovers them exactly.
RATIONAL_DENOMINATOR = 10_000


def to_fraction(value: float) -> Fraction:
    """The rational with denominator <= 10^4 nearest ``value``; asserts it rounds back to ``value``."""
    frac = Fraction(float(value)).limit_denominator(RATIONAL_DENOMINATOR)
    assert abs(float(frac) - float(value)) <= 4 * EPS64 * max(1.0, abs(float(value))), (value, frac)
    return frac


def fraction_solve(A: list[list[Fraction]], b: list[Fraction]) -> list[Fraction]:
    """Solve ``A x = b`` exactly by Gaussian elimination over the rationals."""
    n = len(b)
    M = [[*row, b[i]] for i, row in enumerate(A)]
    for col in range(n):
        piv = next(r for r in range(col, n) if M[r][col] != 0)
        M[col], M[piv] = M[piv], M[col]
        inv = 1 / M[col][col]
        M[col] = [v * inv for v in M[col]]
        for r in range(n):
            if r != col and M[r][col] != 0:
                f = M[r][col]
                M[r] = [a - f * p for a, p in zip(M[r], M[col], strict=True)]
    return [M[i][n] for i in range(n)]


def exact_policy_matrix(mdp: FiniteMDP, pi: np.ndarray) -> list[list[Fraction]]:
    """``P_pi`` over the rationals, from the rational recovery of ``P`` and ``pi``."""
    P = mdp.dense_P()
    n, m = mdp.n_states, mdp.n_actions
    Pf = [[[to_fraction(P[x, u, y]) for y in range(n)] for u in range(m)] for x in range(n)]
    pif = [[to_fraction(pi[x, u]) for u in range(m)] for x in range(n)]
    return [
        [sum((pif[x][u] * Pf[x][u][y] for u in range(m)), Fraction(0)) for y in range(n)] for x in range(n)
    ]


def exact_cdf(mdp: FiniteMDP, p_pi: list[list[Fraction]]) -> list[Fraction]:
    """``F^pi`` exactly: the unique solution of ``F = c + (1 - c) gamma P_pi F`` over the rationals.

    ``p_pi`` is :func:`exact_policy_matrix` of the policy.
    """
    n = mdp.n_states
    g = to_fraction(mdp.gamma)
    c = [Fraction(int(v)) for v in mdp.c]
    A = [[Fraction(int(i == j)) - (1 - c[i]) * g * p_pi[i][j] for j in range(n)] for i in range(n)]
    return fraction_solve(A, c)


def exact_cvf(mdp: FiniteMDP, p_pi: list[list[Fraction]], gamma_c: float) -> list[Fraction]:
    """``V_c^pi = (I - gamma_c P_pi)^{-1} c`` exactly (the CVF); ``p_pi`` as in :func:`exact_cdf`."""
    n = mdp.n_states
    g = to_fraction(gamma_c)
    c = [Fraction(int(v)) for v in mdp.c]
    A = [[Fraction(int(i == j)) - g * p_pi[i][j] for j in range(n)] for i in range(n)]
    return fraction_solve(A, c)


# ---------------------------------------------------------------------------------------------
# Definitions 1-4
# ---------------------------------------------------------------------------------------------


@given(mdp_and_policy(), st.data())
def test_reachable_set_and_feasible_region_match_brute_force(case, data):
    """Definitions 1 and 2: ``reachable_set`` and ``feasible_region`` against the brute-force closure.

    Definition 1 per start state and for a random set ``X`` (``R^pi(X) = union_x R^pi(x)``, line
    603); Definition 2: ``X^pi = {x : c = 0 on all of R^pi(x)}``.
    """
    mdp, pi = case
    P, c, _ = dense_model(mdp)
    brute = brute_reachability(P, pi)
    for x in range(mdp.n_states):
        mask = np.zeros(mdp.n_states, dtype=bool)
        mask[x] = True
        got = reachable_set(mdp, pi, mask)
        check_close("Definition 1 (reachable set)", got, brute[x], 0.0, f"x={x}")
        check_close("Definition 1 (x in R^pi(x), t = 0)", got[x], 1.0, 0.0)
    subset = np.array(data.draw(st.lists(st.booleans(), min_size=mdp.n_states, max_size=mdp.n_states)))
    check_close(
        "Definition 1 (R^pi(X) = union of R^pi(x), l. 603)",
        reachable_set(mdp, pi, subset),
        brute[subset].any(axis=0),
        0.0,
    )
    check_close(
        "Definition 2 (feasible region)", feasible_region(mdp, pi), brute_feasible_region(P, c, pi), 0.0
    )


@given(mdp_and_policy(), st.sampled_from([None, 0.95]))
def test_zero_sets_are_the_feasible_region_exactly(case, gamma_c):
    """Definition 3 for the CDF and the CVF, ``{F^pi = 0} = {V_c^pi = 0} = X^pi`` exactly; Definition 4.

    Exact rational arithmetic for the claims: ``F`` solves ``F = c + (1 - c) gamma P_pi F`` (line
    626), ``V_c = (I - gamma_c P_pi)^{-1} c`` with ``gamma_c`` the MDP's gamma or Table 1's 0.95.
    ``fpo_ref.tabular.cdf`` in float64 must have the brute-force region as its zero set bit for bit
    and match the exact values to round-off; ``cost_value`` must match the exact CVF to round-off.
    """
    mdp, pi = case
    P, c, gamma = dense_model(mdp)
    region = brute_feasible_region(P, c, pi)
    p_pi_exact = exact_policy_matrix(mdp, pi)
    exact = exact_cdf(mdp, p_pi_exact)
    check_close(
        "Definition 3 (CDF: {F = 0} = X^pi, exact arithmetic)", np.array([v == 0 for v in exact]), region, 0.0
    )
    # Exact comparisons of rationals, recorded as 0/1 (F >= 0 with F != 0 off X^pi means F > 0 there).
    check_close("Definition 4 (0 <= F <= 1, exact)", [float(0 <= v <= 1) for v in exact], 1.0, 0.0)
    check_close(
        "Definition 4 (F = 1 on violating states, exact)",
        [float(exact[x] == 1) for x in np.flatnonzero(c == 1)],
        1.0,
        0.0,
    )

    got = cdf(mdp, pi)
    check_close("Definition 3 (fpo_ref cdf: {F = 0} = X^pi, float64, bitwise)", got == 0.0, region, 0.0)
    check_close(
        "Definition 4 (fpo_ref cdf = exact CDF)",
        got,
        [float(v) for v in exact],
        roundoff_tol(gamma, mdp.n_states),
    )
    check_close("Definition 4 (fpo_ref cdf = 1 on violating states)", got[c == 1], 1.0, 0.0)
    check_le("Definition 4 (fpo_ref cdf in [0, 1])", np.abs(got - 0.5), 0.5, 0.0)

    g_c = gamma if gamma_c is None else gamma_c
    exact_c = exact_cvf(mdp, p_pi_exact, g_c)
    check_close(
        "Sec. 4.2 (CVF is a feasibility function: {V_c = 0} = X^pi, exact)",
        np.array([v == 0 for v in exact_c]),
        region,
        0.0,
    )
    check_close(
        "Sec. 4.2 (fpo_ref cost_value = exact CVF)",
        cost_value(mdp, pi, gamma_c),
        [float(v) for v in exact_c],
        roundoff_tol(g_c, mdp.n_states),
    )


@given(mdp_and_policy())
def test_cdf_is_expected_discount_of_first_violation(case):
    """Definition 4 by Monte Carlo: the mean of ``gamma^{N(tau)}`` over sampled trajectories is ``F^pi(x_0)``.

    ``MC_PER_STATE * S`` trajectories from the uniform start distribution (seed ``MC_SEED``),
    horizon ``H = mc_horizon(gamma)``; a trajectory without a violation before ``H`` scores 0. The
    tolerance per start state is ``5 sqrt(Var[gamma^N] / n_x) + gamma^H``, with the exact variance
    ``E[gamma^{2N}] - F^2`` (``E[gamma^{2N}]`` is the CDF for discount ``gamma^2``) and the truncation
    bias bound ``gamma^H``. The exact ``F`` is the closed form of this module.
    """
    mdp, pi = case
    P, c, gamma = dense_model(mdp)
    n_s = mdp.n_states
    horizon = mc_horizon(gamma)
    traj = sample_trajectories(
        mdp, pi, MC_PER_STATE * n_s, horizon, np.random.default_rng(MC_SEED), start=np.full(n_s, 1.0 / n_s)
    )
    viol = traj.c == 1.0
    first = np.where(viol.any(axis=1), viol.argmax(axis=1), -1)
    score = np.where(first >= 0, gamma ** np.maximum(first, 0), 0.0)
    F = ref_cdf(P, c, gamma, pi)
    second = np.linalg.solve(np.eye(n_s) - gamma**2 * ref_killed_matrix(P, c, pi), c)
    var = np.maximum(second - F**2, 0.0)
    x0 = traj.states[:, 0]
    for x in range(n_s):
        sel = x0 == x
        n_x = int(sel.sum())
        if n_x == 0:
            continue
        tol = MC_SIGMAS * math.sqrt(var[x] / n_x) + gamma**horizon + roundoff_tol(gamma, n_s)
        check_close(
            "Definition 4 (F = E[gamma^N], Monte Carlo, 5 sigma)",
            score[sel].mean(),
            F[x],
            tol,
            f"x={x}, n={n_x}",
        )

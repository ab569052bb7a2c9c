"""Every displayed step of the proofs of Appendix A.2 (Lemmas 1-8, Theorem 2), each as its own check.

A wrong step is caught here even where the lemma it serves still holds (the lemmas themselves are
checked in ``test_lemma1.py`` ... ``test_lemma8.py`` and ``test_theorem2.py``). Claim ids are
``"A.2 Lemma k step: ..."`` and cite the display: ``l. N`` is the paper's margin line number as
preserved in the OCR text; where the OCR lost the margin numbers (the second half of Lemma 4's
proof, Lemmas 5 and 6, Lemma 8's proof after l. 863) ``ocr N`` is line N of
the OCR text of the paper. Steps that are false as printed
are strict-xfail properties with the minimal counterexample Hypothesis found pinned by
``@example``; ``docs/findings.md`` describes each (ids F-L5-1, F-L6-1, F-L8-1).

Conventions. ``fpo_ref.tabular`` and the reference helpers use row vectors and row-stochastic
matrices (``P_pi[x, x'] = P(x' | x)``). Lemma 8's proof uses column vectors and column-stochastic
matrices (``P~^pi_{ij}`` = probability from ``j`` to ``i``, l. 857); its steps are checked in
that convention, literally, with ``P_col = P_pi.T``: the paper's operator norm ``||.||_1`` is then
the maximum column sum (``numpy.linalg.norm(M, 1)``).

Independent computations only: closed forms and augmented chains of
``proofs_check.reference_a``, path enumeration for short horizons, truncated series with the
stated tail bounds, and sampled trajectories for per-trajectory facts.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import example, given

from fpo_ref.tabular import FiniteMDP, sample_trajectories
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_a import (
    dense_model,
    mdp_and_pair,
    mdp_and_policy,
    ref_absorbing_P,
    ref_cdf,
    ref_feasibility_advantage,
    ref_killed_matrix,
    ref_policy_matrix,
    ref_prefix_distribution,
    ref_resolvent,
    ref_split_distributions,
    ref_tv,
    roundoff_tol,
)
from proofs_check.strategies import PolicyPair

#: Truncated series stop at ``H`` with ``gamma^H <= SERIES_TRUNCATION``; each check adds the bound
#: on the omitted tail (``gamma^H * sup|summand| / (1 - gamma)``) to its tolerance.
SERIES_TRUNCATION = 1e-10
#: Paths are enumerated up to this length (at most 8^3 = 512 paths per start state).
ENUMERATION_LENGTH = 3
#: Trajectories sampled for the per-trajectory facts of Lemma 2's proof (fixed seed).
N_TRAJECTORIES, TRAJECTORY_HORIZON, TRAJECTORY_SEED = 16, 24, 7


def series_horizon(gamma: float) -> int:
    return int(np.ceil(np.log(SERIES_TRUNCATION) / np.log(gamma)))


def augmented_powers(P: np.ndarray, c: np.ndarray, pi: np.ndarray, n_steps: int) -> list[np.ndarray]:
    """``J_t[b][x, x'] = P(x_t = x', max_{s<t} c_s = b | x_0 = x)`` for ``t < n_steps`` (b = 0, 1)."""
    p_pi = ref_policy_matrix(P, pi)
    n = len(c)
    keep = (1.0 - c)[:, None] * p_pi  # from b = 0: stay at b = 0 iff the current state is safe
    jump = c[:, None] * p_pi  # from b = 0 at a violating state: to b = 1
    j0, j1 = np.eye(n), np.zeros((n, n))
    out = []
    for _ in range(n_steps):
        out.append((j0, j1))
        j0, j1 = j0 @ keep, j0 @ jump + j1 @ p_pi
    return out


def _path_probability(p_rows: list[list[float]], path: tuple[int, ...]) -> float:
    return math.prod(p_rows[a][b] for a, b in itertools.pairwise(path))


def first_violation_paths(p_pi: np.ndarray, c: np.ndarray, x0: int, t: int) -> list[float]:
    """Probabilities of all paths ``x_0 = x0, ..., x_t`` with ``x_0..x_{t-1}`` safe and ``x_t`` violating.

    Listed in a fixed order (lexicographic in the path), so two models can be compared path by path.
    """
    if t == 0:
        return [1.0] if c[x0] == 1 else []
    if c[x0] == 1:
        return []
    rows = p_pi.tolist()
    safe = [y for y in range(len(c)) if c[y] == 0]
    viol = [y for y in range(len(c)) if c[y] == 1]
    return [
        _path_probability(rows, (x0, *mid, last))
        for mid in itertools.product(safe, repeat=t - 1)
        for last in viol
    ]


def lemma5_expansion(p_pi: np.ndarray, c: np.ndarray, t: int) -> np.ndarray:
    """Lemma 5's displayed sum (ocr 631), enumerated path by path.

    ``sum_{x_1..x_{t-1} in X_cstr} P_pi(x, x_1) P_pi(x_1, x_2) ... P_pi(x_{t-1}, x')``: only the
    intermediate states are restricted to the constraint-satisfying set, not ``x_0 = x``.
    """
    n = len(c)
    rows = p_pi.tolist()
    safe = [y for y in range(n) if c[y] == 0]
    out = np.zeros((n, n))
    for x in range(n):
        for mid in itertools.product(safe, repeat=t - 1):
            for last in range(n):
                out[x, last] += _path_probability(rows, (x, *mid, last))
    return out


# ---------------------------------------------------------------------------------------------
# Lemmas 1-5
# ---------------------------------------------------------------------------------------------


@given(mdp_and_pair())
def test_steps_of_lemmas_1_to_5(case):
    """The displayed steps of the proofs of Lemmas 1-5 (l. 626 - ocr 641)."""
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    n = mdp.n_states
    pi, pi_t = pair.pi, pair.pi_tilde
    tol = roundoff_tol(gamma, n)
    H = series_horizon(gamma)
    tail = gamma**H / (1 - gamma)

    # Lemma 1 (l. 626): F = E[c_0 + (1 - c_0) gamma (c_1 + ...)] (nested, depth H, i.e. value
    # iteration from 0) = E[sum_t gamma^t prod_{s<t} (1 - c_s) c_t] (expanded series) = closed form.
    F = ref_cdf(P, c, gamma, pi)
    F_t = ref_cdf(P, c, gamma, pi_t)
    p_pi = ref_policy_matrix(P, pi)
    K, K_t = ref_killed_matrix(P, c, pi), ref_killed_matrix(P, c, pi_t)
    nested = np.zeros(n)
    for _ in range(H):
        nested = c + (1 - c) * gamma * (p_pi @ nested)
    expanded, term = np.zeros(n), c.copy()
    for _ in range(H):
        expanded += term
        term = gamma * (K @ term)
    check_close("A.2 Lemma 1 step: nested form = F (l. 626)", nested, F, tol + tail)
    check_close("A.2 Lemma 1 step: expanded series = F (l. 626)", expanded, F, tol + tail)

    # Line 628: adding gamma^t prod_{s<t}(1-c_s) ((1 - c_t) gamma F(x_{t+1}) - F(x_t)) adds -F(x_0)
    # (telescoping); the bracket is the sampled TD error g(x, u, x'), averaged over (u, x') here.
    R_t = ref_resolvent(K_t, gamma)
    plus = R_t @ (gamma * (K_t @ F))  # E[sum_t gamma^{t+1} prod_{s<=t} (1 - c_s) F(x_{t+1})]
    minus = R_t @ F  # E[sum_t gamma^t prod_{s<t} (1 - c_s) F(x_t)]
    check_close("A.2 Lemma 1 step: the added terms telescope to -F(x_0) (l. 628)", plus - minus, -F, tol)
    check_close("A.2 Lemma 1 step: E_pi~[sum gamma^t prod c_t] = F^pi~ (l. 628)", R_t @ c, F_t, tol)
    g = c[:, None, None] + (1 - c)[:, None, None] * gamma * F[None, None, :] - F[:, None, None]
    td_avg = np.einsum("xu,xuy,xuy->x", pi_t, P, g)
    check_close(
        "A.2 Lemma 1 step: F~ - F = E_pi~[sum gamma^t prod (c_t + ... - F(x_t))] (l. 628)",
        F_t - F,
        R_t @ td_avg,
        tol,
    )
    A_F = ref_feasibility_advantage(P, c, gamma, F)
    check_close(
        "A.2 Lemma 1 step: E[TD error | x_t, u_t] = A_F (l. 628)", np.einsum("xuy,xuy->xu", P, g), A_F, tol
    )

    # Lemma 2 (l. 661-681), in the absorbing MDP.
    P_abs = ref_absorbing_P(P, c)
    F_abs, F_abs_t = ref_cdf(P_abs, c, gamma, pi), ref_cdf(P_abs, c, gamma, pi_t)
    A_abs = ref_feasibility_advantage(P_abs, c, gamma, F_abs)
    a_abs = np.einsum("xu,xu->x", pi_t, A_abs)
    killed_sum = ref_resolvent(ref_killed_matrix(P_abs, c, pi_t), gamma) @ a_abs
    check_close("A.2 Lemma 2 step: Lemma 1 in M~ (l. 661)", F_abs_t - F_abs, killed_sum, tol)
    d0_abs, dplus_abs = ref_split_distributions(P_abs, c, gamma, pi_t)
    upto_N = d0_abs @ a_abs / (1 - gamma)  # E[sum_{t <= N} gamma^t A~(x_t, u_t)]: times with b_t = 0
    after_N = dplus_abs @ a_abs / (1 - gamma)  # E[sum_{t > N} gamma^t A~(x_t, u_t)]: times with b_t = 1
    full = ref_resolvent(ref_policy_matrix(P_abs, pi_t), gamma) @ a_abs
    check_close(
        "A.2 Lemma 2 step: sum_{t<=N} with product = without product (l. 669)", killed_sum, upto_N, tol
    )
    check_close("A.2 Lemma 2 step: sum_{t>N} gamma^t A~(x_t, u_t) = 0 (l. 678)", after_N, 0.0, tol)
    check_close("A.2 Lemma 2 step: full sum = sum_{t<=N} + sum_{t>N} (l. 665)", full, upto_N + after_N, tol)
    check_close("A.2 Lemma 2 step: conclusion (l. 681)", F_abs_t - F_abs, full, tol)
    viol = c == 1
    check_close("A.2 Lemma 2 step: F~(x) = c = 1 on violating states (l. 673)", F_abs[viol], 1.0, tol)
    check_close("A.2 Lemma 2 step: A~_F = 0 on violating states (l. 675)", A_abs[viol], 0.0, tol)
    check_close(
        "A.2 Lemma 6 step: after a violation only violating x' are reachable in M~ (ocr 651)",
        dplus_abs[:, ~viol],
        0.0,
        tol,
    )
    abs_mdp = FiniteMDP(P_abs, np.zeros_like(mdp.r), c, mdp.d_init, gamma)
    traj = sample_trajectories(
        abs_mdp,
        pi_t,
        N_TRAJECTORIES,
        TRAJECTORY_HORIZON,
        np.random.default_rng(TRAJECTORY_SEED),
        start=np.full(n, 1.0 / n),
    )
    for states, cs in zip(traj.states, traj.c, strict=True):
        prod = np.concatenate([[1.0], np.cumprod(1.0 - cs[:-1])])  # prod_{s<t} (1 - c_s)
        hit = np.flatnonzero(cs == 1)
        N = int(hit[0]) if hit.size else len(cs)
        check_close(
            "A.2 Lemma 2 step: prod_{s<t} (1 - c_s) = 1 for t <= N, 0 for t > N (l. 667, 670)",
            prod,
            (np.arange(len(cs)) <= N).astype(float),
            0.0,
        )
        if hit.size:
            check_close("A.2 Lemma 2 step: x_t = x_N for t > N in M~ (l. 673)", states[N:], states[N], 0.0)

    # Lemma 3 (l. 717-741): F = sum_t gamma^t sum_{tau_<=t} p(tau_<=t), p~ = p on prefixes.
    for x0 in range(n):
        for t in range(ENUMERATION_LENGTH + 1):
            paths = first_violation_paths(p_pi, c, x0, t)
            paths_abs = first_violation_paths(ref_policy_matrix(P_abs, pi), c, x0, t)
            check_close(
                "A.2 Lemma 3 step: p~(tau_<=t) = p(tau_<=t) path by path (l. 740)", paths_abs, paths, 0.0
            )
            p_first = np.linalg.matrix_power(K, t)[x0] @ c
            check_close(
                "A.2 Lemma 3 step: sum of p(tau_<=t) = P(N = t) (l. 717 display)", sum(paths), p_first, tol
            )
    for k in range(1, ENUMERATION_LENGTH + 1):
        check_close(
            "A.2 Lemma 3 step: continuations sum to 1 (l. 717 display)",
            np.linalg.matrix_power(p_pi, k).sum(axis=1),
            1.0,
            tol,
        )
    first_law, term, first_law_abs, term_abs = np.zeros(n), c.copy(), np.zeros(n), c.copy()
    K_abs = ref_killed_matrix(P_abs, c, pi)
    for _ in range(H):
        first_law += term
        first_law_abs += term_abs
        term, term_abs = gamma * (K @ term), gamma * (K_abs @ term_abs)
    check_close("A.2 Lemma 3 step: F = sum_t gamma^t P(N = t) (l. 717 display)", first_law, F, tol + tail)
    check_close("A.2 Lemma 3 step: F~ = sum_t gamma^t P~(N = t) (l. 734)", first_law_abs, F_abs, tol + tail)

    # Lemma 4 (l. 750 - ocr 623).
    A_abs_with_F = ref_feasibility_advantage(P_abs, c, gamma, F)
    check_close("A.2 Lemma 4 step: replace F~ by F (l. 754)", A_abs_with_F, A_abs, tol)
    check_close("A.2 Lemma 4 step: P~(.|x,u) = P(.|x,u) if c(x) = 0 (ocr 619)", P_abs[~viol], P[~viol], 0.0)
    check_close("A.2 Lemma 4 step: F(x) = 1 if c(x) = 1 (ocr 619)", F[viol], 1.0, tol)
    bracket = c[:, None] + (1 - c)[:, None] * gamma * F[None, :] - F[:, None]  # [x, x']
    check_close(
        "A.2 Lemma 4 step: c + (1 - c) gamma F(x') - F(x) = 0 for all x' if c(x) = 1 (ocr 621)",
        bracket[viol],
        0.0,
        tol,
    )
    check_close(
        "A.2 Lemma 4 step: A~_F = A_F = 0 if c(x) = 1 (ocr 623)",
        np.concatenate([A_abs[viol], A_F[viol]]),
        0.0,
        tol,
    )

    # Lemma 5 (ocr 629-641): the expansion holds from constraint-satisfying start states.
    for t in range(1, ENUMERATION_LENGTH + 1):
        j0 = augmented_powers(P, c, pi, t + 1)[t][0]
        j0_abs = augmented_powers(P_abs, c, pi, t + 1)[t][0]
        check_close(
            "A.2 Lemma 5 step: path expansion (ocr 631), from safe x",
            lemma5_expansion(p_pi, c, t)[~viol],
            j0[~viol],
            tol,
        )
        check_close(
            "A.2 Lemma 5 step: P~(x_t = x', max c = 0) = P(x_t = x', max c = 0) (ocr 639)", j0_abs, j0, tol
        )


def _lemma5_counterexample() -> tuple[FiniteMDP, np.ndarray]:
    """The minimal counterexample Hypothesis found for F-L5-1 (docs/findings.md).

    Two states, two actions, state 0 violates (``c = (1, 0)``); every transition goes to state 0;
    ``gamma = 1/2``; ``pi`` uniform. At ``x = 0``, ``t = 1``: the printed sum is ``P_pi(0, 0) = 1``,
    the probability ``P(x_1 = 0, c_0 = 0 | x_0 = 0)`` is 0.
    """
    P = np.zeros((2, 2, 2))
    P[:, :, 0] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 2)), [1.0, 0.0], [1.0, 0.0], 0.5)
    return mdp, np.full((2, 2), 0.5)


@pytest.mark.xfail(
    strict=True,
    reason="F-L5-1: Lemma 5's path expansion (ocr 631) omits x_0 in X_cstr; "
    "false from violating start states",
)
@example(case=_lemma5_counterexample())
@given(mdp_and_policy())
def test_lemma5_expansion_from_every_start_state(case):
    """Lemma 5's displayed expansion (ocr 631) as printed, for every start state, violating ones included.

    For violating ``x`` and ``t >= 1`` the left side ``P(x_t = x', max_{s<t} c_s = 0 | x)`` is 0
    (``c_0 = 1``), while the printed sum, which restricts only ``x_1..x_{t-1}`` to X_cstr, is the
    ``t``-step probability of paths through safe states, generally positive. Lemma 5 itself still
    holds (both prefix distributions are ``(1 - gamma) e_x`` there).
    """
    mdp, pi = case
    P, c, gamma = dense_model(mdp)
    p_pi = ref_policy_matrix(P, pi)
    for t in range(1, ENUMERATION_LENGTH + 1):
        j0 = augmented_powers(P, c, pi, t + 1)[t][0]
        check_close(
            "A.2 Lemma 5 step: path expansion (ocr 631), every start state",
            lemma5_expansion(p_pi, c, t),
            j0,
            roundoff_tol(gamma, mdp.n_states),
            f"t={t}",
        )


# ---------------------------------------------------------------------------------------------
# Lemmas 6-8 and Theorem 2
# ---------------------------------------------------------------------------------------------


def _column_killed(P: np.ndarray, c: np.ndarray, pi: np.ndarray) -> np.ndarray:
    """``P~_0^pi`` of ocr 725 in the column convention: ``P~^pi`` with the violating columns set to zero."""
    col = ref_policy_matrix(ref_absorbing_P(P, c), pi).T  # [i, j] = P~(i | j)
    col[:, c == 1] = 0.0
    return col


@given(mdp_and_pair())
def test_steps_of_lemmas_6_to_8_and_theorem_2(case):
    """The displayed steps of the proofs of Lemmas 6, 7, 8 and Theorem 2 (ocr 647 - l. 931)."""
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    n = mdp.n_states
    pi, pi_t = pair.pi, pair.pi_tilde
    tol = roundoff_tol(gamma, n)
    viol = c == 1
    H = series_horizon(gamma)
    F, F_t = ref_cdf(P, c, gamma, pi), ref_cdf(P, c, gamma, pi_t)
    A_F = ref_feasibility_advantage(P, c, gamma, F)
    a_bar = np.einsum("xu,xu->x", pi_t, A_F)
    P_abs = ref_absorbing_P(P, c)
    F_abs = ref_cdf(P_abs, c, gamma, pi)
    A_abs = ref_feasibility_advantage(P_abs, c, gamma, F_abs)
    a_abs = np.einsum("xu,xu->x", pi_t, A_abs)
    series_tail = gamma**H * float(np.max(np.abs(a_abs), initial=0.0)) / (1 - gamma)

    # Lemma 6 (ocr 647-657).
    F_abs_t = ref_cdf(P_abs, c, gamma, pi_t)
    full_chain = ref_resolvent(ref_policy_matrix(P_abs, pi_t), gamma) @ a_abs
    check_close(
        "A.2 Lemma 6 step: F~^pi~ - F^pi = E_(pi~, P~)[sum gamma^t A~] (ocr 649, line 1)",
        F_abs_t - F,
        full_chain,
        tol,
    )
    p_abs_t = ref_policy_matrix(P_abs, pi_t)
    marginal_series, joint_series, state_t = np.zeros(n), np.zeros(n), np.eye(n)
    for t, (j0, _) in enumerate(augmented_powers(P_abs, c, pi_t, H)):
        marginal_series += gamma**t * (state_t @ a_abs)
        joint_series += gamma**t * (j0 @ a_abs)
        state_t = state_t @ p_abs_t
    check_close(
        "A.2 Lemma 6 step: sum_t sum_x' P~(x_t = x') pi~ gamma^t A~ (ocr 649, line 2)",
        marginal_series,
        full_chain,
        tol + series_tail,
    )
    check_close(
        "A.2 Lemma 6 step: keep max_{s<t} c_s = 0, joint probability (ocr 653, line 1)",
        joint_series,
        full_chain,
        tol + series_tail,
    )
    d0_abs_t, _ = ref_split_distributions(P_abs, c, gamma, pi_t)
    swapped = (d0_abs_t * a_abs[None, :]).sum(axis=1) / (1 - gamma)  # sum over x' of (sum over t) terms
    check_close(
        "A.2 Lemma 6 step: exchange sums over t and x' (ocr 653, line 2)",
        swapped,
        joint_series,
        tol + series_tail,
    )
    closed = ref_prefix_distribution(P_abs, c, gamma, pi_t) @ a_abs / (1 - gamma)
    check_close(
        "A.2 Lemma 6 step: sum_t gamma^t P~(x_t = x', b_t = 0) = d~_0 / (1 - gamma) (ocr 653, line 3)",
        closed,
        swapped,
        tol,
    )
    d0_t, _ = ref_split_distributions(P, c, gamma, pi_t)
    check_close("A.2 Lemma 6 step: substitute Lemmas 3-5 (ocr 657)", d0_t @ a_bar / (1 - gamma), closed, tol)

    # Lemma 7 (l. 828-844).
    d0, _ = ref_split_distributions(P, c, gamma, pi)
    lhs7 = (1 - gamma) * (F_t - F)
    check_close("A.2 Lemma 7 step: (1 - gamma)(F~ - F) = <d_0^pi~, A-bar> (l. 830)", lhs7, d0_t @ a_bar, tol)
    inner, cross = d0 @ a_bar, (d0_t - d0) @ a_bar
    check_close(
        "A.2 Lemma 7 step: split <d_0^pi, A-bar> + <d_0^pi~ - d_0^pi, A-bar> (l. 831)",
        lhs7,
        inner + cross,
        tol,
    )
    diff_rows = d0_t - d0
    eps = float(np.max(np.abs(a_bar)))
    for p, q in [(1, np.inf), (2, 2), (np.inf, 1)]:
        holder = np.linalg.norm(diff_rows, ord=p, axis=1) * np.linalg.norm(a_bar, ord=q)
        check_le(f"A.2 Lemma 7 step: Hoelder lower, p = {p} (l. 835)", inner - holder, lhs7, tol)
        check_le(f"A.2 Lemma 7 step: Hoelder upper, p = {p} (l. 836)", lhs7, inner + holder, tol)
    check_close("A.2 Lemma 7 step: ||A-bar||_inf = eps (l. 838)", np.linalg.norm(a_bar, np.inf), eps, 0.0)
    l1 = np.abs(diff_rows).sum(axis=1)
    check_close(
        "A.2 Lemma 7 step: ||d~ - d||_1 = 2 D_TV(d~ || d) (l. 838)",
        l1,
        2 * (0.5 * np.abs(diff_rows).sum(axis=1)),
        0.0,
    )
    check_close(
        "A.2 Lemma 7 step: <d_0^pi, A-bar> = E_{d_0^pi, pi~}[A_F] (l. 842)",
        inner,
        np.einsum("yx,xu,xu->y", d0, pi_t, A_F),
        tol,
    )
    support_ok = ~((d0 > 0) & ((pi_t > 0) & (pi == 0)).any(axis=1)[None, :]).any(axis=1)
    ratio = np.divide(pi_t, pi, out=np.zeros_like(pi), where=pi > 0)
    is_form = np.einsum("yx,xu,xu->y", d0, pi * ratio, A_F)
    check_close(
        "A.2 Lemma 7 step: importance sampling identity (l. 843), where pi~ << pi",
        is_form[support_ok],
        inner[support_ok],
        tol,
    )

    # Lemma 8 (l. 856 - ocr 759), column convention.
    perm = np.concatenate([np.flatnonzero(~viol), np.flatnonzero(viol)])
    n_safe = int((~viol).sum())
    for policy in (pi, pi_t):
        P_col = ref_policy_matrix(P_abs, policy).T[np.ix_(perm, perm)]
        check_close("A.2 Lemma 8 step: block form, O block (l. 861)", P_col[:n_safe, n_safe:], 0.0, 0.0)
        # The I block is sum_u pi(u|x) * 1: exact up to the round-off of the policy row's sum.
        check_close(
            "A.2 Lemma 8 step: block form, I block (l. 861)",
            P_col[n_safe:, n_safe:],
            np.eye(n - n_safe),
            tol,
        )
    P0, P0_t = _column_killed(P, c, pi), _column_killed(P, c, pi_t)
    check_close(
        "A.2 Lemma 8 step: P~_0^pi = (diag(1 - c) P_pi)^T (ocr 725)", P0, ref_killed_matrix(P, c, pi).T, 0.0
    )
    G, G_t = ref_resolvent(P0, gamma), ref_resolvent(P0_t, gamma)
    d0_col = (1 - gamma) * G  # column x: d~_0^pi(. | x)
    d0_col_t = (1 - gamma) * G_t
    series, term = np.zeros((n, n)), (1 - gamma) * np.eye(n)
    for _ in range(H):
        series += term
        term = gamma * (P0 @ term)
    check_close(
        "A.2 Lemma 8 step: d~_0 = (1 - gamma) sum_t (gamma P~_0)^t e_x (ocr 729)",
        series,
        d0.T,
        tol + gamma**H / (1 - gamma),
    )
    check_close("A.2 Lemma 8 step: = (1 - gamma)(I - gamma P~_0)^{-1} e_x (ocr 729)", d0_col, d0.T, tol)
    Delta = P0_t - P0
    check_close(
        "A.2 Lemma 8 step: G^{-1} - G~^{-1} = gamma Delta (ocr 735)",
        (np.eye(n) - gamma * P0) - (np.eye(n) - gamma * P0_t),
        gamma * Delta,
        tol,
    )
    check_close(
        "A.2 Lemma 8 step: G~ - G = gamma G~ Delta G (ocr 739)", G_t - G, gamma * G_t @ Delta @ G, tol
    )
    check_close(
        "A.2 Lemma 8 step: d~ - d = gamma (1 - gamma) G~ Delta G e_x (ocr 743)",
        d0_col_t - d0_col,
        gamma * (1 - gamma) * G_t @ Delta @ G,
        tol,
    )
    check_close(
        "A.2 Lemma 8 step: d~ - d = gamma G~ Delta d_0^pi (ocr 743)",
        d0_col_t - d0_col,
        gamma * G_t @ Delta @ d0_col,
        tol,
    )
    check_close(
        "A.2 Lemma 8 repair: d~ - d = gamma G Delta d_0^pi~ (symmetric identity)",
        d0_col_t - d0_col,
        gamma * G @ Delta @ d0_col_t,
        tol,
    )
    l1_cols = np.abs(d0_col_t - d0_col).sum(axis=0)
    Dd = Delta @ d0_col  # column x: Delta d_0^pi(. | x)
    norm_G_t = np.linalg.norm(G_t, 1)
    check_close(
        "A.2 Lemma 8 step: ||d~ - d||_1 = gamma ||G~ Delta d||_1 (ocr 747)",
        l1_cols,
        gamma * np.abs(G_t @ Dd).sum(axis=0),
        tol,
    )
    check_le(
        "A.2 Lemma 8 step: <= gamma ||G~||_1 ||Delta d||_1 (ocr 747)",
        l1_cols,
        gamma * norm_G_t * np.abs(Dd).sum(axis=0),
        tol,
    )
    norm_P0_t = np.linalg.norm(P0_t, 1)
    check_le("A.2 Lemma 8 step: ||P~_0||_1 <= 1 (ocr 751)", norm_P0_t, 1.0, tol)
    check_le(
        "A.2 Lemma 8 step: ||G~||_1 <= sum_t gamma^t ||P~_0||_1^t (ocr 751)",
        norm_G_t,
        1 / (1 - gamma * norm_P0_t),
        tol,
    )
    check_le("A.2 Lemma 8 step: ||G~||_1 <= 1/(1-gamma) (ocr 751)", norm_G_t, 1 / (1 - gamma), tol)
    step9 = np.abs(Dd).sum(axis=0)
    step10 = (np.abs(Delta) @ d0_col).sum(axis=0)  # sum_{x', x''} |Delta(x''|x')| d(x')
    abs_t = ref_absorbing_P(P, c)
    dpi = pi_t - pi  # [x', u']
    inner_abs = np.abs(np.einsum("xuy,xu->yx", abs_t, dpi))  # [x'', x'] = |sum_u P~(x''|x',u) dpi|
    step11 = (inner_abs @ d0_col).sum(axis=0)
    step12 = np.einsum("xuy,xu,xz->z", P, np.abs(dpi), d0_col)
    step12_abs = np.einsum("xuy,xu,xz->z", abs_t, np.abs(dpi), d0_col)
    step13 = np.abs(dpi).sum(axis=1) @ d0_col
    tv = ref_tv(pi_t, pi)
    check_close(
        "A.2 Lemma 8 step: ||Delta d||_1 written out (ocr 755, line 1)",
        step9,
        np.abs(np.einsum("yx,xz->yz", Delta, d0_col)).sum(axis=0),
        tol,
    )
    check_le("A.2 Lemma 8 step: <= sum |Delta| d (ocr 755, line 2)", step9, step10, tol)
    check_close(
        "A.2 Lemma 8 step: |Delta(x''|x')| = |sum_u P~(x''|x',u)(pi~ - pi)| (ocr 755, line 3)",
        step10,
        step11,
        tol,
    )
    check_le(
        "A.2 Lemma 8 step: <= sum P |pi~ - pi| d, with P as printed (ocr 755, line 4)", step11, step12, tol
    )
    check_le("A.2 Lemma 8 step: <= sum P~ |pi~ - pi| d, with P~ (ocr 755, line 4)", step11, step12_abs, tol)
    check_close("A.2 Lemma 8 step: sum over x'' (ocr 755, line 5)", step12, step13, tol)
    check_close(
        "A.2 Lemma 8 step: = 2 E_{d_0^pi}[TV] (ocr 755, line 6, reading d_0 of pi)",
        step13,
        2 * tv @ d0_col,
        tol,
    )
    bound = 2 * gamma / (1 - gamma) * (tv @ d0_col)
    check_le(
        "A.2 Lemma 8 step: conclusion with d_0 of pi (ocr 759, reading of the statement)",
        l1_cols,
        bound,
        tol,
    )
    check_le(
        "A.2 Lemma 8 step: conclusion with d_0 of pi~ (ocr 759 as printed)",
        l1_cols,
        2 * gamma / (1 - gamma) * (tv @ d0_col_t),
        tol,
    )

    # Theorem 2 (l. 931): Lemma 7's bounds with the divergence bounded by Lemma 8.
    tv_div = 0.5 * l1_cols
    check_le(
        "A.2 Theorem 2 step: 2 eps D_TV(d~ || d) <= 2 gamma eps / (1 - gamma) E_{d_0^pi}[TV] (l. 931)",
        2 * eps * tv_div,
        gamma * eps / (1 - gamma) * 2 * (tv @ d0_col),
        tol,
    )
    check_close(
        "A.2 Theorem 2 step: Lemma 7's L (IS form) = Theorem 2's L where pi~ << pi (l. 921)",
        is_form[support_ok],
        inner[support_ok],
        tol,
    )


def _lemma6_counterexample() -> tuple[FiniteMDP, PolicyPair]:
    """The minimal counterexample Hypothesis found for F-L6-1 (docs/findings.md).

    Two states, two actions, state 1 violates; from state 0 action 0 stays and action 1 violates;
    state 1 returns to 0; ``gamma = 1/2``; ``pi`` uniform, ``pi~(.|0) = (1/3, 2/3)``.
    """
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = 1.0
    P[1, :, 0] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 2)), [0.0, 1.0], [1.0, 0.0], 0.5)
    pi = np.full((2, 2), 0.5)
    pi_tilde = np.array([[1 / 3, 2 / 3], [0.5, 0.5]])
    return mdp, PolicyPair(pi, pi_tilde, False)


@pytest.mark.xfail(
    strict=True,
    reason="F-L6-1: Lemma 6's proof (ocr 653) writes a conditional probability "
    "P~(x_t = x' | x, pi~, max c = 0); only the joint probability gives d_0",
)
@example(case=_lemma6_counterexample())
@given(mdp_and_pair())
def test_lemma6_conditional_reading(case):
    """Ocr 653 read literally: ``P~(x_t = x' | x, pi~, max_{s<t} c_s = 0)`` as a conditional probability.

    The conditional is the joint probability divided by ``P(max_{s<t} c_s = 0)`` (0 where that is 0).
    """
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    P_abs = ref_absorbing_P(P, c)
    F = ref_cdf(P, c, gamma, pair.pi)
    a_abs = np.einsum(
        "xu,xu->x",
        pair.pi_tilde,
        ref_feasibility_advantage(P_abs, c, gamma, ref_cdf(P_abs, c, gamma, pair.pi)),
    )
    H = series_horizon(gamma)
    conditional = np.zeros(mdp.n_states)
    for t, (j0, _) in enumerate(augmented_powers(P_abs, c, pair.pi_tilde, H)):
        mass = j0.sum(axis=1, keepdims=True)
        cond = np.divide(j0, mass, out=np.zeros_like(j0), where=mass > 0)
        conditional += gamma**t * (cond @ a_abs)
    tail = gamma**H * float(np.max(np.abs(a_abs), initial=0.0)) / (1 - gamma)
    check_close(
        "A.2 Lemma 6 step: ocr 653 with the conditional probability",
        conditional,
        ref_cdf(P_abs, c, gamma, pair.pi_tilde) - F,
        roundoff_tol(gamma, mdp.n_states) + tail,
    )


def _lemma8_counterexample() -> tuple[FiniteMDP, PolicyPair]:
    """The minimal counterexample Hypothesis found for F-L8-1 (docs/findings.md): 8 states, 2 actions.

    State 0 violates; every transition goes to state 0 except state 7's action 1, which goes to
    state 2; ``gamma = 1/2``; ``pi`` uniform; ``pi~`` differs at states 2 and 7 (``(1/3, 2/3)``).
    """
    P = np.zeros((8, 2, 8))
    P[:, :, 0] = 1.0
    P[7, 1] = np.eye(8)[2]
    c = np.eye(8)[0]
    mdp = FiniteMDP(P, np.zeros((8, 2)), c, c, 0.5)
    pi = np.full((8, 2), 0.5)
    pi_tilde = pi.copy()
    pi_tilde[[2, 7]] = [1 / 3, 2 / 3]
    return mdp, PolicyPair(pi, pi_tilde, False)


def _lemma8_small_counterexample() -> tuple[FiniteMDP, PolicyPair]:
    """A smaller F-L8-1 counterexample (by hand): 2 states, state 1 violates; from 0, action 0 stays and
    action 1 violates; ``gamma = 1/2``; ``pi(.|0) = (1, 0)``, ``pi~(.|0) = (1/2, 1/2)``.

    ``d_0^pi(0|0) = 1``, ``d_0^{pi~}(0|0) = 2/3`` and TV is 1/2 at state 0 only, so the printed right
    side is ``2 * 2/3 * 1/2 = 2/3`` against ``sum |pi~ - pi| d_0^pi = 1``.
    """
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    mdp = FiniteMDP(P, np.zeros((2, 2)), [0.0, 1.0], [1.0, 0.0], 0.5)
    pi = np.array([[1.0, 0.0], [1.0, 0.0]])
    return mdp, PolicyPair(pi, np.array([[0.5, 0.5], [1.0, 0.0]]), False)


@pytest.mark.xfail(
    strict=True,
    reason="F-L8-1: the last equality of Lemma 8's Delta-chain (ocr 755) holds "
    "with d_0^pi, not with the printed d_0^pi~",
)
@example(case=_lemma8_counterexample())
@given(mdp_and_pair())
def test_lemma8_last_equality_as_printed(case):
    """Ocr 755 (last line) as printed.

    ``sum_{x', u'} |pi~ - pi| d~_0^pi(x'|x) = 2 E_{x' ~ d~_0^{pi~}(.|x)}[TV]``.
    """
    mdp, pair = case
    P, c, gamma = dense_model(mdp)
    d0 = ref_prefix_distribution(P, c, gamma, pair.pi)
    d0_t = ref_prefix_distribution(P, c, gamma, pair.pi_tilde)
    tv = ref_tv(pair.pi_tilde, pair.pi)
    check_close(
        "A.2 Lemma 8 step: ocr 755 with d_0 of pi~ (as printed)",
        d0 @ (2 * tv),
        d0_t @ (2 * tv),
        roundoff_tol(gamma, mdp.n_states),
    )


@pytest.mark.xfail(strict=True, reason="F-L8-1: ocr 755 as printed, 2-state example")
def test_lemma8_last_equality_small_counterexample():
    """The 2-state counterexample to ocr 755 as printed (deterministic)."""
    test_lemma8_last_equality_as_printed.hypothesis.inner_test(_lemma8_small_counterexample())

"""Eq. (15) and its derivation in App. B.1: the generalised advantage estimate of the CDF.

    A_F(x, u) = sum_t (lam gamma)^t prod_{s<t} (1 - c_s) (c_t + (1 - c_t) gamma F(x_{t+1}) - F(x_t))   (15)

App. B.1 (l. 1076) defines ``delta_{F,t} = c_t + (1 - c_t) gamma F(x_{t+1}) - F(x_t)``, the k-step
errors ``A_F^(k) = sum_{l<k} gamma^l prod_{s<l} (1 - c_{t+s}) delta_{F,t+l}`` together with their
expanded form ``-F(x_t) + c_t + (1 - c_t) c_{t+1} gamma + ... + prod_{s<k} (1 - c_{t+s}) gamma^k
F(x_{t+k})``, and the GAE as the average ``(1 - lam)(A^(1) + lam A^(2) + lam^2 A^(3) + ...)``.

Code under test: ``fpo_ref.core.cdf_gae(c, f, f_next, terminated, truncated, gamma, lam)``, the
recursion ``A_t = delta_t + lam gamma (1 - c_t)(1 - done_t) A_{t+1}`` with ``delta_t = c_t + (1 - c_t)
gamma (1 - terminated_t) f_next_t - f_t``, ``done = terminated or truncated``, ``A_T = 0``.

Convention for rollouts built from ``fpo_ref.tabular.sample_trajectories``: the tabular layer
indexes violations by states (Definition 4), so ``c_t = c(x_t)``, ``f_t = F(x_t)`` and
``f_next_t = F(x_{t+1})`` (at a truncated step ``x_{t+1}`` is the final observation of the episode,
not a reset state). The deep layer's ``c_t = c(x_{t+1})`` (Safety-Gymnasium) is not used here.
Outside the paper's setting (which has no episode ends) the checks add the conventions of
``cdf_gae``: termination drops the bootstrap, truncation keeps it, both cut the trace, and the
batch end cuts it like a truncation (terms past the end are 0).

Checks:

* the recursion equals the closed form of Eq. (15) cut at episode ends (loops written here);
* B.1 in the paper's setting (one episode, ``f_next_t = f_{t+1}``): ``A^(k)`` as a sum of TD errors
  equals its expanded form, the displayed ``A^(1)``, ``A^(2)``, and the ``(1 - lam)``-average of the
  ``A^(k)`` equals Eq. (15);
* ``lam = 1`` with an arbitrary ``f``: per trajectory ``A_t + f(x_t) = gamma^{N - t}`` exactly when a
  violation ``N >= t`` occurs in the episode (running past it, or terminating at it), and
  ``gamma^{L} f(x_{t+L})`` when the episode is cut first; the mean over trajectories from a random
  finite MDP is the exact ``F^pi(x_0)`` within ``5 sigma`` (exact variance ``E[gamma^{2N}] - F^2``)
  plus the truncation bound ``gamma^H (1 + max|f|)``;
* ``lam = 0`` with the exact ``F``: the mean of ``A_t`` over the samples with ``(x_t, u_t) = (x, u)``
  is ``A_F^pi(x, u)`` within ``5 sigma`` (exact conditional variance ``(1 - c)^2 gamma^2
  Var_{x' ~ P(.|x,u)}[F(x')]``);
* time-limit truncation with ``truncated = True`` and ``f_next = F(x_{t+1})`` at the cut keeps the
  ``lam = 1`` estimate unbiased for the exact ``F``; treating the cut as termination biases it by
  exactly ``gamma^T E[1(N >= T) F(x_T)]`` (checked), which is many standard errors
  (``test_truncation_as_termination_is_biased``, a negative test).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.core import cdf_gae
from fpo_ref.tabular import FiniteMDP, sample_trajectories
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_a import (
    EPS64,
    MC_SIGMAS,
    dense_model,
    mc_horizon,
    mdp_and_policy,
    ref_cdf,
    ref_feasibility_advantage,
    ref_killed_matrix,
    roundoff_tol,
)
from proofs_check.strategies import GAMMAS


#: Round-off of a length-T scan: each output is a sum of at most T products of at most T factors
#: in [0, 1] with terms bounded by ``1 + 2 max|f|``; 64 T eps covers it with a wide margin.
def scan_tol(n_steps: int, f_scale: float) -> float:
    return 64.0 * EPS64 * (n_steps + 1) ** 2 * (1.0 + 2.0 * f_scale)


#: Trajectories per start state in the Monte-Carlo checks (fixed seeds below).
MC_PER_STATE = 200
#: Seeds of the Monte-Carlo checks of this module.
SEED_LAMBDA, SEED_TRUNCATION, SEED_NEGATIVE = 1511, 2718, 3141
#: The lam = 0 check uses only pairs (x, u) with at least this many samples (Gaussian regime).
MIN_PAIR_SAMPLES = 30
#: Time limits and episodes per column in the truncation check.
TIME_LIMITS = (1, 3, 10)
EPISODES_PER_COLUMN = 4


# ---------------------------------------------------------------------------------------------
# Independent closed forms (loops written here)
# ---------------------------------------------------------------------------------------------


def td_errors(c, f, f_next, terminated, gamma):
    """``delta_t = c_t + (1 - c_t) gamma (1 - terminated_t) f_next_t - f_t`` (B.1, with termination)."""
    return c + (1 - c) * gamma * (1 - terminated) * f_next - f


def closed_form(c, f, f_next, terminated, truncated, gamma, lam):
    """Eq. (15) term by term: ``sum_l (lam gamma)^l prod_{s<l} (1 - c_{t+s}) delta_{t+l}``, cut after the
    first step at or after ``t`` with ``terminated or truncated``, and at the end of the batch."""
    c, f, f_next, terminated, truncated = (
        np.asarray(a, dtype=float).reshape(len(a), -1) for a in (c, f, f_next, terminated, truncated)
    )
    delta = td_errors(c, f, f_next, terminated, gamma)
    n_steps, n_cols = delta.shape
    out = np.zeros_like(delta)
    for j in range(n_cols):
        for t in range(n_steps):
            total, weight = 0.0, 1.0
            for s in range(t, n_steps):
                total += weight * delta[s, j]
                if terminated[s, j] or truncated[s, j]:
                    break
                weight *= lam * gamma * (1 - c[s, j])
            out[t, j] = total
    return out


def k_step_errors(c, f, f_boot, gamma, t):
    """``(A^(k) as a sum of TD errors, A^(k) in expanded form)`` for ``k = 1..T-t`` in one episode.

    ``f_next_s = f_{s+1}`` inside the episode and ``f_boot`` after its last step (B.1, l. 1088-1090).
    """
    n_steps = len(c)
    f_ext = np.append(f, f_boot)
    delta = c + (1 - c) * gamma * f_ext[1:] - f
    as_sum, expanded = [], []
    for k in range(1, n_steps - t + 1):
        surv = [math.prod(1 - c[t + i] for i in range(j)) for j in range(k + 1)]
        as_sum.append(sum(gamma**j * surv[j] * delta[t + j] for j in range(k)))
        expanded.append(
            -f[t] + sum(surv[j] * c[t + j] * gamma**j for j in range(k)) + surv[k] * gamma**k * f_ext[t + k]
        )
    return np.array(as_sum), np.array(expanded)


# ---------------------------------------------------------------------------------------------
# Strategies
# ---------------------------------------------------------------------------------------------

LAMBDAS = st.one_of(st.sampled_from([0.0, 0.5, 0.9, 0.95, 1.0]), st.floats(0.0, 1.0))


@st.composite
def rollouts(draw, flags: bool = True):
    """Random ``(c, f, f_next, terminated, truncated)``, ``(T,)`` or ``(T, n_envs)``, and ``(gamma, lam)``."""
    n_steps = draw(st.integers(1, 24))
    n_envs = draw(st.sampled_from([None, 1, 3]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    shape = (n_steps,) if n_envs is None else (n_steps, n_envs)
    p_c, p_term, p_trunc = (
        draw(st.sampled_from(ps)) for ps in ([0.0, 0.2, 0.5, 1.0], [0.0, 0.1, 0.3], [0.0, 0.1, 0.3])
    )
    c = (rng.random(shape) < p_c).astype(float)
    f = rng.uniform(-1.0, 2.0, shape)
    f_next = rng.uniform(-1.0, 2.0, shape)
    term = (rng.random(shape) < p_term).astype(float) if flags else np.zeros(shape)
    trunc = (rng.random(shape) < p_trunc).astype(float) if flags else np.zeros(shape)
    return c, f, f_next, term, trunc, draw(st.sampled_from(GAMMAS)), draw(LAMBDAS)


# ---------------------------------------------------------------------------------------------
# Eq. (15) and App. B.1, deterministic identities
# ---------------------------------------------------------------------------------------------


@given(rollouts())
def test_recursion_equals_closed_form(case):
    """``cdf_gae`` equals the closed form of Eq. (15), cut at termination, truncation and batch end."""
    c, f, f_next, term, trunc, gamma, lam = case
    got = cdf_gae(c, f, f_next, term, trunc, gamma, lam)
    check_close(
        "Eq. (15) (recursion = closed form, 1-D and (T, n_envs))",
        np.asarray(got).reshape(len(c), -1),
        closed_form(c, f, f_next, term, trunc, gamma, lam),
        scan_tol(len(c), 2.0),
    )
    check_close("Eq. (15) (output shape = input shape)", np.shape(got), np.shape(f), 0.0)


@given(
    st.integers(1, 20),
    st.integers(0, 2**32 - 1),
    st.sampled_from([0.0, 0.2, 0.5]),
    st.sampled_from(GAMMAS),
    LAMBDAS,
)
def test_appendix_b1_derivation(n_steps, seed, p_c, gamma, lam):
    """App. B.1 in the paper's setting: one episode, ``f_next_t = f_{t+1}``, cut only at the batch end."""
    rng = np.random.default_rng(seed)
    c = (rng.random(n_steps) < p_c).astype(float)
    f = rng.uniform(-1.0, 2.0, n_steps)
    f_boot = rng.uniform(-1.0, 2.0)
    f_next = np.append(f[1:], f_boot)
    zeros = np.zeros(n_steps)
    got = cdf_gae(c, f, f_next, zeros, zeros, gamma, lam)
    tol = scan_tol(n_steps, 2.0)
    for t in range(n_steps):
        as_sum, expanded = k_step_errors(c, f, f_boot, gamma, t)
        check_close("B.1 (A^(k) as TD errors = expanded k-step form, l. 1088-1090)", as_sum, expanded, tol)
        check_close(
            "B.1 (A^(1) = -F(x_t) + c_t + (1 - c_t) gamma F(x_{t+1}), l. 1083)",
            expanded[0],
            -f[t] + c[t] + (1 - c[t]) * gamma * f_next[t],
            tol,
        )
        if len(expanded) > 1:
            a2 = (
                -f[t]
                + c[t]
                + (1 - c[t]) * c[t + 1] * gamma
                + (1 - c[t]) * (1 - c[t + 1]) * gamma**2 * f_next[t + 1]
            )
            check_close("B.1 (A^(2) expanded, l. 1086)", expanded[1], a2, tol)
            check_close(
                "B.1 (A^(2) = delta_t + (1 - c_t) gamma delta_{t+1}, l. 1084)",
                as_sum[1],
                td_errors(c[t], f[t], f_next[t], 0, gamma)
                + (1 - c[t]) * gamma * td_errors(c[t + 1], f[t + 1], f_next[t + 1], 0, gamma),
                tol,
            )
        # (1 - lam) sum_k lam^{k-1} A^(k); terms past the batch end are 0, so A^(k) = A^(L) for k >= L.
        L = len(as_sum)
        weights = np.array([(1 - lam) * lam ** (k - 1) for k in range(1, L)] + [lam ** (L - 1)])
        closed = sum(
            (lam * gamma) ** j
            * math.prod(1 - c[t + i] for i in range(j))
            * td_errors(c[t + j], f[t + j], f_next[t + j], 0, gamma)
            for j in range(L)
        )
        check_close(
            "B.1 ((1 - lam)-average of A^(k) = Eq. (15), l. 1093-1099)", weights @ as_sum, closed, tol
        )
        check_close("Eq. (15) (cdf_gae = paper's sum, single episode)", got[t], closed, tol)


# ---------------------------------------------------------------------------------------------
# Monte Carlo on random finite MDPs
# ---------------------------------------------------------------------------------------------


def _cdf_second_moment(P, c, gamma, pi):
    """``E[gamma^{2N}]``: the CDF with discount ``gamma^2``."""
    return np.linalg.solve(np.eye(len(c)) - gamma**2 * ref_killed_matrix(P, c, pi), c)


@given(mdp_and_policy(), st.integers(0, 2**32 - 1))
def test_lambda_one_is_monte_carlo_and_lambda_zero_is_td(case, f_seed):
    """``lam = 1``, any ``f``: per-trajectory ``gamma^N`` and unbiased mean; ``lam = 0``, exact ``F``."""
    mdp, pi = case
    P, c_state, gamma = dense_model(mdp)
    n_s = mdp.n_states
    horizon = mc_horizon(gamma)
    traj = sample_trajectories(
        mdp,
        pi,
        MC_PER_STATE * n_s,
        horizon,
        np.random.default_rng(SEED_LAMBDA),
        start=np.full(n_s, 1.0 / n_s),
    )
    x = traj.states  # (n, H + 1)
    f_state = np.random.default_rng(f_seed).uniform(-1.0, 2.0, n_s)  # any f, not the CDF
    f_scale = float(np.max(np.abs(f_state)))
    c_t, f_t, f_tp1 = c_state[x[:, :-1]].T, f_state[x[:, :-1]].T, f_state[x[:, 1:]].T  # (H, n)
    zeros = np.zeros_like(c_t)
    adv = cdf_gae(c_t, f_t, f_tp1, zeros, zeros, gamma, 1.0)
    viol = c_t == 1.0
    has = viol.any(axis=0)
    first = np.where(has, viol.argmax(axis=0), horizon)
    tol = scan_tol(horizon, f_scale)

    # Per trajectory and per step t <= N: A_t + f(x_t) = gamma^{N - t}; past the batch end without a
    # violation: gamma^{H - t} f(x_H).
    steps = np.arange(horizon)[:, None]
    upto = steps <= first[None, :]
    expected = np.where(
        has[None, :],
        gamma ** np.maximum(first[None, :] - steps, 0),
        gamma ** (horizon - steps) * f_state[x[:, -1]][None, :],
    )
    check_close(
        "B.1 (lam = 1: A_F + f(x_t) = gamma^(N - t) per trajectory, running past N)",
        (adv + f_t)[upto & has[None, :]],
        expected[upto & has[None, :]],
        tol,
    )
    check_close(
        "B.1 (lam = 1: A_F + f(x_t) = gamma^(H - t) f(x_H) without violation, batch end)",
        (adv + f_t)[:, ~has],
        expected[:, ~has],
        tol,
    )

    # Episodes terminated at their first violation (terminated = 1 there; what follows in the column
    # is a new segment); a column without violation keeps running to the batch end.
    term = np.zeros_like(c_t)
    term[first[has], np.flatnonzero(has)] = 1.0
    adv_term = cdf_gae(c_t, f_t, f_tp1, term, zeros, gamma, 1.0)
    check_close(
        "B.1 (lam = 1: A_F + f(x_0) = gamma^N per episode, terminated at the violation)",
        (adv_term[0] + f_t[0])[has],
        gamma ** first[has],
        tol,
    )

    # Mean over trajectories: F^pi(x_0) within 5 sigma plus the truncation bound.
    F = ref_cdf(P, c_state, gamma, pi)
    var = np.maximum(_cdf_second_moment(P, c_state, gamma, pi) - F**2, 0.0)
    est = adv[0] + f_t[0]
    for s in range(n_s):
        sel = x[:, 0] == s
        n_x = int(sel.sum())
        if n_x:
            check_close(
                "Eq. (15) (lam = 1, any f: mean of A_F + f = F^pi, Monte Carlo 5 sigma)",
                est[sel].mean(),
                F[s],
                MC_SIGMAS * math.sqrt(var[s] / n_x) + gamma**horizon * (1 + f_scale) + tol,
            )

    # lam = 0 with the exact F: E[A_t | x_t = x, u_t = u] = A_F^pi(x, u).
    Fx, Fxn = F[x[:, :-1]].T, F[x[:, 1:]].T
    adv0 = cdf_gae(c_t, Fx, Fxn, zeros, zeros, gamma, 0.0)
    A_F = ref_feasibility_advantage(P, c_state, gamma, F)
    var_next = np.einsum("xuy,y->xu", P, F**2) - np.einsum("xuy,y->xu", P, F) ** 2
    cond_var = np.maximum((1 - c_state)[:, None] ** 2 * gamma**2 * var_next, 0.0)
    pair = (x[:, :-1] * mdp.n_actions + traj.actions).T  # (H, n)
    counts = np.bincount(pair.ravel(), minlength=n_s * mdp.n_actions)
    sums = np.bincount(pair.ravel(), weights=np.asarray(adv0).ravel(), minlength=n_s * mdp.n_actions)
    enough = counts >= MIN_PAIR_SAMPLES
    means = sums[enough] / counts[enough]
    sigma = np.sqrt(cond_var.ravel()[enough] / counts[enough])
    check_le(
        "Eq. (15) (lam = 0, exact F: E[A_F | x, u] = A_F^pi(x, u), Monte Carlo 5 sigma)",
        np.abs(means - A_F.ravel()[enough]),
        MC_SIGMAS * sigma + scan_tol(1, 1.0),
        0.0,
    )


def truncation_estimates(mdp: FiniteMDP, pi: np.ndarray, time_limit: int, n_per_state: int, seed: int):
    """``lam = 1`` estimates ``A_0 + F(x_0)`` of time-limited episodes, cut as truncation and as termination.

    Episodes of ``time_limit`` steps, ``EPISODES_PER_COLUMN`` of them back to back in each column of a
    ``(T, n_envs)`` rollout. Returns ``(x_0, bootstrapped, as_termination)`` per episode.
    """
    P, c_state, gamma = dense_model(mdp)
    F = ref_cdf(P, c_state, gamma, pi)
    n_s = mdp.n_states
    n_ep = n_per_state * n_s
    n_ep -= n_ep % EPISODES_PER_COLUMN
    traj = sample_trajectories(
        mdp, pi, n_ep, time_limit, np.random.default_rng(seed), start=np.full(n_s, 1.0 / n_s)
    )
    x = traj.states
    cols = n_ep // EPISODES_PER_COLUMN

    def stack(a):  # (n_ep, T) -> (EPISODES_PER_COLUMN * T, cols), episode k of column j at rows k*T..
        return a.reshape(EPISODES_PER_COLUMN, cols, time_limit).transpose(0, 2, 1).reshape(-1, cols)

    c_t, f_t, f_tp1 = stack(c_state[x[:, :-1]]), stack(F[x[:, :-1]]), stack(F[x[:, 1:]])
    cut = np.zeros((n_ep, time_limit))
    cut[:, -1] = 1.0
    cut = stack(cut)
    zeros = np.zeros_like(cut)
    boot = cdf_gae(c_t, f_t, f_tp1, zeros, cut, gamma, 1.0)
    wrong = cdf_gae(c_t, f_t, f_tp1, cut, zeros, gamma, 1.0)
    rows = np.arange(EPISODES_PER_COLUMN) * time_limit

    def unstack(a):
        return a[rows].reshape(-1)  # episode order k * cols + j, as in the reshape above

    return x[:, 0], unstack(boot + f_t), unstack(wrong + f_t)


def truncation_moments(mdp: FiniteMDP, pi: np.ndarray, time_limit: int):
    """Exact mean and variance of both estimators per start state (killed-chain powers ``K^t``)."""
    P, c, gamma = dense_model(mdp)
    F = ref_cdf(P, c, gamma, pi)
    K = ref_killed_matrix(P, c, pi)
    first_law = [np.linalg.matrix_power(K, t) @ c for t in range(time_limit)]  # P(N = t)
    K_T = np.linalg.matrix_power(K, time_limit)
    m1 = sum(gamma**t * p for t, p in enumerate(first_law))
    m2 = sum(gamma ** (2 * t) * p for t, p in enumerate(first_law))
    boot_mean = m1 + gamma**time_limit * (K_T @ F)
    boot_var = m2 + gamma ** (2 * time_limit) * (K_T @ F**2) - boot_mean**2
    return F, boot_mean, np.maximum(boot_var, 0.0), m1, np.maximum(m2 - m1**2, 0.0)


@given(mdp_and_policy(), st.sampled_from(TIME_LIMITS))
def test_truncation_bootstrap_is_unbiased(case, time_limit):
    """Truncation with bootstrap keeps ``lam = 1`` unbiased; as termination it has the predicted bias."""
    mdp, pi = case
    x0, boot, wrong = truncation_estimates(mdp, pi, time_limit, MC_PER_STATE, SEED_TRUNCATION)
    F, boot_mean, boot_var, wrong_mean, wrong_var = truncation_moments(mdp, pi, time_limit)
    tol0 = scan_tol(EPISODES_PER_COLUMN * time_limit, 1.0)
    check_close(
        "Eq. (15) (truncation bootstrap: E[A_F + F] = F exactly, closed form)",
        boot_mean,
        F,
        roundoff_tol(mdp.gamma, mdp.n_states),
    )
    for s in range(mdp.n_states):
        sel = x0 == s
        n_x = int(sel.sum())
        if not n_x:
            continue
        check_close(
            "Eq. (15) (truncated, bootstrapped: mean of A_F + F = F^pi, Monte Carlo 5 sigma)",
            boot[sel].mean(),
            F[s],
            MC_SIGMAS * math.sqrt(boot_var[s] / n_x) + tol0,
        )
        check_close(
            "Eq. (15) (truncation as termination: mean = F - gamma^T E[1(N>=T) F(x_T)], 5 sigma)",
            wrong[sel].mean(),
            wrong_mean[s],
            MC_SIGMAS * math.sqrt(wrong_var[s] / n_x) + tol0,
        )


def _slow_leak_mdp() -> FiniteMDP:
    """State 0 is safe and leaks to the violating state 1 with probability 1/10 per step; 1 resets to 0."""
    P = np.zeros((2, 1, 2))
    P[0, 0] = [0.9, 0.1]
    P[1, 0] = [1.0, 0.0]
    return FiniteMDP(P, np.zeros((2, 1)), [0.0, 1.0], [1.0, 0.0], 0.9)


#: Standard errors that the truncation-as-termination bias must exceed in the negative test.
NEGATIVE_MIN_SIGMAS = 10.0


def test_truncation_as_termination_is_biased():
    """Negative test: dropping the bootstrap at a time limit visibly biases the ``lam = 1`` estimate.

    ``F(0) = 0.09 / 0.19 = 9/19``; with ``T = 5`` the exact bias is ``gamma^5 (K^5 F)(0) = 0.9^5 (0.9^5 F(0)
    + 0.9^4 * 0.1) = 0.204``; about 1000 of the 2000 episodes start in state 0, so its standard
    error is about 0.012 and the bias is about 17 sigma (observed: 15.6; checked > 10).
    """
    mdp = _slow_leak_mdp()
    pi = np.ones((2, 1))
    time_limit = 5
    x0, boot, wrong = truncation_estimates(mdp, pi, time_limit, 1000, SEED_NEGATIVE)
    F, _, boot_var, _, wrong_var = truncation_moments(mdp, pi, time_limit)
    sel = x0 == 0
    n_x = int(sel.sum())
    check_close("Eq. (15) (slow-leak model: F(0) = 9/19)", F[0], 9 / 19, 1e-15)
    bias = F[0] - wrong[sel].mean()
    check_le(
        "Eq. (15) (truncation as termination: bias > 10 standard errors, negative test)",
        NEGATIVE_MIN_SIGMAS * math.sqrt(wrong_var[0] / n_x),
        bias,
        0.0,
    )
    check_close(
        "Eq. (15) (slow-leak model, bootstrapped: unbiased within 5 sigma)",
        boot[sel].mean(),
        F[0],
        MC_SIGMAS * math.sqrt(boot_var[0] / n_x),
    )

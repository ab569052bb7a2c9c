"""Tests of ``gae`` and ``cdf_gae`` (Eq. (15), App. B.1) and of their slow references.

Checks: the vectorised estimators agree with the closed-form loop references on random rollouts
with violations, terminations and truncations mixed in; numpy and torch, float32 and float64, keep
the input's type, dtype and shape; reductions (λ = 1 is Monte-Carlo minus the baseline, λ = 0 the
one-step TD residual; for the CDF, λ = 1 plus ``F`` is the discounted first-violation indicator for
any ``F``); a negative test showing that treating truncation as termination changes the result;
and every ``ValueError`` path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.core import cdf_gae, cdf_gae_reference, gae, gae_reference
from tests.core._backends import BACKENDS, FLOAT_DTYPES, as_backend, assert_like, mask_as_backend, to_float64

T_MAX = 40  # longest rollout drawn; the tolerances below scale with it.
# float64: unit round-off u = 2⁻⁵³ ≈ 1.1e-16. An advantage is a sum of at most T_MAX terms of
# magnitude ≤ 3 (inputs in [-1, 1]), each formed with ≲ 10 flops, so the error is below
# T_MAX · 3 · 10 · u ≈ 1.3e-13; 1e-11 leaves two orders of magnitude of margin.
F64_ATOL = 1e-11
# float32: u = 2⁻²⁴ ≈ 6e-8 and the same bound gives ≈ 7e-5. The float64 reference is evaluated on
# the float32-rounded inputs, so input rounding is not part of the difference.
F32_ATOL = 2e-4
ATOL = {"float32": F32_ATOL, "float64": F64_ATOL}



# ----------------------------------------------------------------------------- helpers










def random_rollout(seed: int, n_steps: int, n_envs: int, p_c: float = 0.2, p_term: float = 0.1,
                   p_trunc: float = 0.1) -> dict[str, np.ndarray]:
    """Random rollout of vectorised, auto-resetting environments; ``n_envs = 0`` gives 1-D arrays.

    Values are arbitrary functions of the state, but consistent along a trajectory: inside an
    episode ``v_next[t] = v[t + 1]`` (the same state), while after a done step and at the batch end
    ``v_next[t]`` is the value of a final observation that appears nowhere else. Flags are drawn
    independently, so steps with both ``terminated`` and ``truncated`` (allowed by Gymnasium)
    occur too.
    """
    rng = np.random.default_rng(seed)
    shape = (n_steps,) if n_envs == 0 else (n_steps, n_envs)
    terminated = rng.random(shape) < p_term
    truncated = rng.random(shape) < p_trunc
    continues = ~(terminated | truncated)[:-1]

    def values_and_next(low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
        now, final = rng.uniform(low, high, shape), rng.uniform(low, high, shape)
        nxt = final.copy()
        nxt[:-1] = np.where(continues, now[1:], final[:-1])
        return now, nxt

    v, v_next = values_and_next(-1.0, 1.0)
    f, f_next = values_and_next(0.0, 1.0)
    return {
        "r": rng.uniform(-1.0, 1.0, shape),
        "v": v,
        "v_next": v_next,
        "c": rng.random(shape) < p_c,
        "f": f,
        "f_next": f_next,
        "terminated": terminated,
        "truncated": truncated,
    }


@st.composite
def rollouts(draw):
    data = random_rollout(
        seed=draw(st.integers(0, 2**32 - 1)),
        n_steps=draw(st.integers(1, T_MAX)),
        n_envs=draw(st.integers(0, 3)),
        p_c=draw(st.sampled_from([0.0, 0.1, 0.5])),
        p_term=draw(st.sampled_from([0.0, 0.1, 0.3])),
        p_trunc=draw(st.sampled_from([0.0, 0.1, 0.3])),
    )
    gamma = draw(st.floats(0.05, 0.999))
    lam = draw(st.one_of(st.sampled_from([0.0, 1.0]), st.floats(0.0, 1.0)))
    return data, gamma, lam


def gae_args(d):
    return d["r"], d["v"], d["v_next"], d["terminated"], d["truncated"]


def cdf_args(d):
    return d["c"], d["f"], d["f_next"], d["terminated"], d["truncated"]


# ------------------------------------------------------------ vectorised vs reference


@given(rollouts())
def test_gae_matches_reference(case):
    d, gamma, lam = case
    out = gae(*gae_args(d), gamma, lam)
    ref = gae_reference(*gae_args(d), gamma, lam)
    np.testing.assert_allclose(out, ref, rtol=0, atol=F64_ATOL)


@given(rollouts())
def test_cdf_gae_matches_reference(case):
    d, gamma, lam = case
    out = cdf_gae(*cdf_args(d), gamma, lam)
    ref = cdf_gae_reference(*cdf_args(d), gamma, lam)
    np.testing.assert_allclose(out, ref, rtol=0, atol=F64_ATOL)


@pytest.mark.parametrize("n_envs", [0, 3])
@pytest.mark.parametrize("mask_kind", ["bool", "int64", "float"])
@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("estimator", ["gae", "cdf_gae"])
def test_backends_keep_type_dtype_shape(estimator, backend, dtype, mask_kind, n_envs):
    d = random_rollout(seed=7, n_steps=T_MAX, n_envs=n_envs)
    gamma, lam = 0.97, 0.95
    values = ("r", "v", "v_next") if estimator == "gae" else ("f", "f_next")
    masks = ("terminated", "truncated") if estimator == "gae" else ("c", "terminated", "truncated")
    args = {k: as_backend(d[k], backend, dtype) for k in values}
    args |= {k: mask_as_backend(d[k], backend, mask_kind) for k in masks}
    # The reference sees exactly the (rounded) inputs the estimator sees.
    ref_args = {k: to_float64(x) for k, x in args.items()}
    if estimator == "gae":
        out = gae(**args, gamma=gamma, lam=lam)
        ref = gae_reference(**ref_args, gamma=gamma, lam=lam)
        like = args["v"]
    else:
        out = cdf_gae(**args, gamma=gamma, lam=lam)
        ref = cdf_gae_reference(**ref_args, gamma=gamma, lam=lam)
        like = args["f"]
    assert_like(out, like)
    np.testing.assert_allclose(to_float64(out), ref, rtol=0, atol=ATOL[dtype])


@pytest.mark.parametrize("estimator", [gae, cdf_gae])
def test_columns_are_independent_environments(estimator):
    d = random_rollout(seed=11, n_steps=25, n_envs=4)
    args = gae_args(d) if estimator is gae else cdf_args(d)
    full = estimator(*args, 0.9, 0.8)
    for j in range(4):
        column = estimator(*(a[:, j] for a in args), 0.9, 0.8)
        np.testing.assert_allclose(full[:, j], column, rtol=0, atol=F64_ATOL)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("estimator", [gae, cdf_gae])
def test_inputs_are_not_modified(estimator, backend):
    d = random_rollout(seed=3, n_steps=9, n_envs=2)
    raw = gae_args(d) if estimator is gae else cdf_args(d)
    args = [as_backend(a, backend, "float64") for a in raw]
    copies = [to_float64(a).copy() for a in args]
    out = estimator(*args, 0.9, 0.9)
    for a, a_copy in zip(args, copies, strict=True):
        np.testing.assert_array_equal(to_float64(a), a_copy)
        assert out is not a


@pytest.mark.parametrize("estimator", [gae, cdf_gae])
def test_empty_and_single_step_rollouts(estimator):
    empty = [np.zeros(0)] * 5
    assert estimator(*empty, 0.9, 0.9).shape == (0,)
    # One step: A_0 = δ_0, whatever λ.
    one = estimator(np.array([1.0]), np.array([0.25]), np.array([0.5]), np.array([0]),
                    np.array([0]), 0.5, 1.0)
    expected = 1.0 + 0.5 * 0.5 - 0.25 if estimator is gae else 1.0 - 0.25  # c = 1 for cdf_gae
    np.testing.assert_allclose(one, [expected], rtol=0, atol=F64_ATOL)


# -------------------------------------------------------------------- reductions (GAE)


@given(st.integers(0, 2**32 - 1), st.integers(1, T_MAX), st.floats(0.05, 0.999))
def test_gae_lambda_one_is_monte_carlo_return_minus_baseline(seed, n_steps, gamma):
    """One episode that terminates at its last step: A_t = Σ_l γ^l r_{t+l} − V(x_t) for any V."""
    rng = np.random.default_rng(seed)
    r, v = rng.uniform(-1.0, 1.0, n_steps), rng.uniform(-1.0, 1.0, n_steps)
    v_next = np.append(v[1:], rng.uniform(-1.0, 1.0))  # V(x_{t+1}); the last one is unused
    terminated = np.zeros(n_steps, dtype=bool)
    terminated[-1] = True
    truncated = np.zeros(n_steps, dtype=bool)
    out = gae(r, v, v_next, terminated, truncated, gamma, 1.0)
    mc_return = np.array([sum(gamma**k * r[t + k] for k in range(n_steps - t))
                          for t in range(n_steps)])
    np.testing.assert_allclose(out, mc_return - v, rtol=0, atol=F64_ATOL)


@given(rollouts())
def test_gae_lambda_zero_is_td_residual(case):
    d, gamma, _ = case
    out = gae(*gae_args(d), gamma, 0.0)
    td = d["r"] + gamma * (1.0 - d["terminated"]) * d["v_next"] - d["v"]
    np.testing.assert_allclose(out, td, rtol=0, atol=F64_ATOL)


def test_gae_lambda_one_bootstraps_at_truncation():
    """A truncated episode: A_t = Σ_{k<K} γ^k r_{t+k} + γ^K V(x_T) − V(x_t), K = T − t."""
    gamma, r = 0.9, np.array([1.0, -2.0, 0.5, 3.0])
    v = np.array([0.1, 0.2, 0.3, 0.4])
    v_next = np.array([0.2, 0.3, 0.4, 5.0])  # V(final observation) = 5
    truncated = np.array([0, 0, 0, 1])
    out = gae(r, v, v_next, np.zeros(4), truncated, gamma, 1.0)
    expected = [sum(gamma**k * r[t + k] for k in range(4 - t)) + gamma ** (4 - t) * 5.0 - v[t]
                for t in range(4)]
    np.testing.assert_allclose(out, expected, rtol=0, atol=F64_ATOL)


# --------------------------------------------------------------- reductions (CDF GAE)


def first_violation_discount(c, f_next, terminated, truncated, gamma) -> np.ndarray:
    """Sampled CDF target of Definition 4 along one 1-D rollout, computed by walking forward.

    From each t: the first step s ≥ t of the segment with c_s = 1 gives γ^{s−t}; a termination
    first gives 0 (an absorbing, never-violating terminal state); a truncation (or the end of the
    batch) after step s first gives the bootstrap γ^{s+1−t} F(x_{s+1}).
    """
    n_steps = len(c)
    out = np.zeros(n_steps)
    for t in range(n_steps):
        s = t
        while True:
            if c[s]:
                out[t] = gamma ** (s - t)
                break
            if terminated[s]:
                out[t] = 0.0
                break
            if truncated[s] or s == n_steps - 1:
                out[t] = gamma ** (s + 1 - t) * f_next[s]
                break
            s += 1
    return out


@given(st.integers(0, 2**32 - 1), st.integers(1, T_MAX), st.floats(0.05, 0.999),
       st.sampled_from([0.05, 0.2, 0.5]), st.sampled_from([0.0, 0.1, 0.3]))
def test_cdf_gae_lambda_one_plus_f_is_first_violation_discount(seed, n_steps, gamma, p_c, p_end):
    """For ANY F (not only the true CDF; consistent along the trajectory, ``f_next[t] = f[t+1]``
    inside an episode) the λ = 1 sum telescopes to γ^{N−t}, 0 or γ^k F(x_{t+k})."""
    d = random_rollout(seed, n_steps, 0, p_c=p_c, p_term=p_end, p_trunc=p_end)
    out = cdf_gae(*cdf_args(d), gamma, 1.0)
    expected = first_violation_discount(d["c"], d["f_next"], d["terminated"], d["truncated"],
                                        gamma)
    np.testing.assert_allclose(out + d["f"], expected, rtol=0, atol=F64_ATOL)


@given(rollouts())
def test_cdf_gae_lambda_zero_is_cdf_td_error(case):
    d, gamma, _ = case
    out = cdf_gae(*cdf_args(d), gamma, 0.0)
    c, term = d["c"].astype(float), d["terminated"].astype(float)
    td = c + (1.0 - c) * gamma * (1.0 - term) * d["f_next"] - d["f"]
    np.testing.assert_allclose(out, td, rtol=0, atol=F64_ATOL)


@given(st.integers(0, 2**32 - 1), st.integers(2, T_MAX), st.floats(0.05, 0.999),
       st.floats(0.0, 1.0))
def test_cdf_gae_ignores_everything_after_a_violation(seed, n_steps, gamma, lam):
    """The trace is cut at the first violation N: A_t for t ≤ N does not see steps after N."""
    rng = np.random.default_rng(seed)
    d = random_rollout(seed, n_steps, 0, p_c=0.0, p_term=0.0, p_trunc=0.0)
    violation = int(rng.integers(0, n_steps - 1))
    d["c"][violation] = True
    perturbed = {k: v.copy() for k, v in d.items()}
    after = slice(violation + 1, None)
    perturbed["f"][after] = rng.uniform(0.0, 1.0, n_steps - violation - 1)
    perturbed["f_next"][after] = rng.uniform(0.0, 1.0, n_steps - violation - 1)
    perturbed["f_next"][violation] = 0.123  # F after the violating step is not used either
    perturbed["c"][after] = rng.random(n_steps - violation - 1) < 0.5
    a = cdf_gae(*cdf_args(d), gamma, lam)
    b = cdf_gae(*cdf_args(perturbed), gamma, lam)
    np.testing.assert_allclose(a[: violation + 1], b[: violation + 1], rtol=0, atol=F64_ATOL)


@given(rollouts())
def test_cdf_gae_at_a_violating_step_is_one_minus_f(case):
    """At a step with ``c_t = 1`` the CDF is 1 and the trace is cut, so ``A_t = 1 − F(x_t)``: a function
    of the state alone, the same whatever follows, terminated, truncated or not (findings F-I-15)."""
    d, gamma, lam = case
    a = cdf_gae(*cdf_args(d), gamma, lam)
    c = d["c"]
    np.testing.assert_allclose(a[c], 1.0 - d["f"][c], rtol=0, atol=F64_ATOL)


# ------------------------------------- negative test: truncation is not termination


def test_truncation_as_termination_breaks_gae_on_infinite_horizon():
    """Reward 1 forever, exact V = 1/(1 − γ): every δ is 0, so the correct GAE is 0 everywhere.

    Treating the time-limit truncation as a termination drops γ V(x_T) and gives
    A_{T−1} = 1 − V = −γ/(1 − γ) at the cut (the mistake SB3's ``test_infinite_horizon`` guards).
    """
    gamma, lam, n_steps = 0.9, 0.95, 10
    value = 1.0 / (1.0 - gamma)
    r, v = np.ones(n_steps), np.full(n_steps, value)
    truncated = np.zeros(n_steps, dtype=bool)
    truncated[-1] = True
    no = np.zeros(n_steps, dtype=bool)
    right = gae(r, v, v, no, truncated, gamma, lam)
    wrong = gae(r, v, v, truncated, no, gamma, lam)
    np.testing.assert_allclose(right, 0.0, rtol=0, atol=F64_ATOL)
    assert abs(wrong[-1] - (1.0 - value)) < F64_ATOL
    assert not np.allclose(right, wrong)


def test_truncation_as_termination_breaks_cdf_gae():
    """A violation K steps after the start, cut by a time limit before it happens.

    The exact CDF along the path is F(x_t) = γ^{K−t}; every δ is 0, so the correct A_F is 0.
    Treating truncation as termination declares the future safe (F = 0 after the cut) and gives
    A_F(x_{T−1}) = −F(x_{T−1}) = −γ^{K−T+1} ≠ 0.
    """
    gamma, lam, n_steps, k_violation = 0.8, 0.95, 6, 9
    f = np.array([gamma ** (k_violation - t) for t in range(n_steps)])
    f_next = np.array([gamma ** (k_violation - t - 1) for t in range(n_steps)])
    c = np.zeros(n_steps, dtype=bool)
    truncated = np.zeros(n_steps, dtype=bool)
    truncated[-1] = True
    no = np.zeros(n_steps, dtype=bool)
    right = cdf_gae(c, f, f_next, no, truncated, gamma, lam)
    wrong = cdf_gae(c, f, f_next, truncated, no, gamma, lam)
    np.testing.assert_allclose(right, 0.0, rtol=0, atol=F64_ATOL)
    assert abs(wrong[-1] + gamma ** (k_violation - n_steps + 1)) < F64_ATOL
    assert not np.allclose(right, wrong)


@given(rollouts())
def test_truncation_as_termination_differs_by_the_bootstrap(case):
    """On random data the two conventions differ at each truncated (not terminated, safe) step by
    exactly the dropped bootstrap γ(1 − c) F(x_{t+1}) in δ_t."""
    d, gamma, _ = case
    d = {k: v.copy() for k, v in d.items()}
    d["f_next"] = np.maximum(d["f_next"], 0.01)  # a nonzero bootstrap to lose
    trunc_only = d["truncated"] & ~d["terminated"]
    as_term = d["terminated"] | d["truncated"]
    right = cdf_gae(d["c"], d["f"], d["f_next"], d["terminated"], d["truncated"], gamma, 0.0)
    wrong = cdf_gae(d["c"], d["f"], d["f_next"], as_term, np.zeros_like(as_term), gamma, 0.0)
    lost = gamma * (1.0 - d["c"]) * d["f_next"] * trunc_only
    np.testing.assert_allclose(right - wrong, lost, rtol=0, atol=F64_ATOL)


# --------------------------------------------------------------------- ValueError paths


def good_args(estimator, n_steps=5):
    d = random_rollout(seed=0, n_steps=n_steps, n_envs=0)
    return list(gae_args(d) if estimator in (gae, gae_reference) else cdf_args(d))


ESTIMATORS = [gae, cdf_gae, gae_reference, cdf_gae_reference]


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("position", range(5))
def test_shape_mismatch_raises(estimator, position):
    args = good_args(estimator)
    args[position] = args[position][:-1]
    with pytest.raises(ValueError, match=r"same shape.*\(4,\)"):
        estimator(*args, 0.9, 0.9)


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("shape", [(), (2, 3, 4)])
def test_rank_other_than_one_or_two_raises(estimator, shape):
    args = [np.zeros(shape) for _ in range(5)]
    with pytest.raises(ValueError, match=r"\(T,\) or \(T, n_envs\)"):
        estimator(*args, 0.9, 0.9)


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("gamma", [0.0, 1.0, -0.5, 1.5, math.nan, math.inf, True])
def test_gamma_outside_open_unit_interval_raises(estimator, gamma):
    with pytest.raises(ValueError, match="gamma"):
        estimator(*good_args(estimator), gamma, 0.9)


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("lam", [-0.1, 1.1, math.nan, "0.5"])
def test_lambda_outside_closed_unit_interval_raises(estimator, lam):
    with pytest.raises(ValueError, match="lam"):
        estimator(*good_args(estimator), 0.9, lam)


@pytest.mark.parametrize("estimator", [gae, cdf_gae])
def test_non_indicator_masks_raise(estimator):
    for position in (3, 4) if estimator is gae else (0, 3, 4):
        args = good_args(estimator)
        bad = np.zeros(5)
        bad[2] = 2.0  # e.g. a raw cost instead of 1[cost > 0]
        args[position] = bad
        with pytest.raises(ValueError, match="only 0 and 1"):
            estimator(*args, 0.9, 0.9)


@pytest.mark.parametrize("estimator", [gae, cdf_gae])
def test_value_dtypes_must_be_one_floating_dtype(estimator):
    value_positions = (0, 1, 2) if estimator is gae else (1, 2)
    args = good_args(estimator)
    args[value_positions[0]] = args[value_positions[0]].astype(np.float32)
    with pytest.raises(ValueError, match="one floating dtype"):
        estimator(*args, 0.9, 0.9)
    args = good_args(estimator)
    args[value_positions[-1]] = np.arange(5)
    with pytest.raises(ValueError, match="real floating dtype"):
        estimator(*args, 0.9, 0.9)


@pytest.mark.parametrize("estimator", [gae, cdf_gae])
def test_mixed_libraries_and_non_arrays_raise_type_error(estimator):
    args = good_args(estimator)
    args[1] = torch.tensor(args[1])
    with pytest.raises(TypeError, match="one library"):
        estimator(*args, 0.9, 0.9)
    args = good_args(estimator)
    args[1] = list(args[1])
    with pytest.raises(TypeError, match="numpy array or a torch tensor"):
        estimator(*args, 0.9, 0.9)

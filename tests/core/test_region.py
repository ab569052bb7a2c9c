"""Tests of the region-wise weighting of Sec. 4.4: ``region_weight``, ``region_wise_advantage``
(with the sign correction), ``beta_increment`` and ``beta_step`` (Eq. (14)).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.core import (
    beta_increment,
    beta_step,
    clipped_policy_loss,
    region_weight,
    region_wise_advantage,
)
from tests.core._backends import BACKENDS, FLOAT_DTYPES, as_backend, assert_like, to_float64

# float64: α is one clip, one division and one power of numbers in [0, 1] (a few ulps), Ā two more
# products: a few · 2⁻⁵³ · |A|; 1e-13 with |A| ≤ 10 leaves margin.
F64_ATOL = 1e-13
# float32: the same with u = 2⁻²⁴, where pow is accurate to a few ulps: ≈ 10 · 6e-8 · 10; 1e-4.
F32_ATOL = 1e-4
ATOL = {"float32": F32_ATOL, "float64": F64_ATOL}








def alpha_by_hand(f: float, eps: float, beta: float) -> float:
    """Sec. 4.4: (1 − F/ε)^β inside F ≤ ε (F₊ for negative F), 0 where F ≥ ε."""
    f = max(f, 0.0)
    return math.pow(1.0 - f / eps, beta) if f < eps else 0.0


def advantage_by_hand(a: float, a_f: float, f: float, eps: float, beta: float,
                      sign: float) -> float:
    """Sec. 4.4 with the indicator split written out; sign = −1 corrected, +1 as printed."""
    if f <= eps:
        alpha = alpha_by_hand(f, eps, beta)
        return alpha * a + sign * (1.0 - alpha) * a_f
    return sign * a_f


cdf_values = st.one_of(st.floats(-0.1, 1.0), st.sampled_from([0.0, 0.1, 0.05, 1.0]))


# --------------------------------------------------------------------- region_weight


@given(st.lists(cdf_values, min_size=1, max_size=20), st.sampled_from([0.05, 0.1, 0.5]),
       st.floats(0.01, 20.0))
def test_region_weight_matches_formula(fs, eps, beta):
    f = np.array(fs)
    out = region_weight(f, eps, beta)
    expected = [alpha_by_hand(x, eps, beta) for x in fs]
    np.testing.assert_allclose(out, expected, rtol=0, atol=F64_ATOL)
    assert np.all((out >= 0.0) & (out <= 1.0))


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.sampled_from([0.05, 0.1]),
       st.floats(0.01, 20.0))
def test_region_weight_is_non_increasing_in_f(f1, f2, eps, beta):
    lo, hi = min(f1, f2), max(f1, f2)
    a_lo, a_hi = region_weight(np.array([lo, hi]), eps, beta)
    assert a_lo >= a_hi


def test_region_weight_special_values():
    f = np.array([-0.3, 0.0, 0.1, 0.2, 1.0])
    out = region_weight(f, eps=0.1, beta=0.5)
    np.testing.assert_array_equal(out, [1.0, 1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_region_weight_backends(backend, dtype):
    f = as_backend(np.linspace(-0.05, 0.3, 12).reshape(3, 4), backend, dtype)
    out = region_weight(f, 0.1, 1.7)
    assert_like(out, f)
    expected = [[alpha_by_hand(x, 0.1, 1.7) for x in row] for row in to_float64(f)]
    np.testing.assert_allclose(to_float64(out), expected, rtol=0, atol=ATOL[dtype])


@pytest.mark.parametrize("beta", [0.3, 1.0, 2.5])
def test_region_weight_torch_gradient(beta):
    """dα/dF = −(β/ε)(1 − F/ε)^{β−1} inside, 0 outside: finite even for β < 1 at F ≥ ε."""
    eps = 0.1
    f = torch.tensor([0.0, 0.03, 0.07, 0.1, 0.5], dtype=torch.float64, requires_grad=True)
    region_weight(f, eps, beta).sum().backward()
    expected = [-(beta / eps) * (1.0 - x / eps) ** (beta - 1.0) if x < eps else 0.0
                for x in f.detach().tolist()]
    assert torch.isfinite(f.grad).all()
    np.testing.assert_allclose(f.grad.numpy(), expected, rtol=1e-12, atol=F64_ATOL)


@pytest.mark.parametrize("eps", [0.0, -0.1, math.nan, math.inf])
def test_region_weight_bad_eps(eps):
    with pytest.raises(ValueError, match="eps"):
        region_weight(np.zeros(2), eps, 1.0)


@pytest.mark.parametrize("beta", [0.0, -1.0, math.nan])
def test_region_weight_bad_beta(beta):
    with pytest.raises(ValueError, match="beta"):
        region_weight(np.zeros(2), 0.1, beta)


def test_region_weight_needs_floating_f():
    with pytest.raises(ValueError, match="real floating"):
        region_weight(np.zeros(2, dtype=np.int32), 0.1, 1.0)


# ------------------------------------------------------------- region_wise_advantage


@given(st.integers(0, 2**32 - 1), st.integers(1, 20), st.sampled_from([0.05, 0.1]),
       st.floats(0.01, 20.0), st.booleans())
def test_region_wise_advantage_matches_indicator_formula(seed, n, eps, beta, paper_sign):
    rng = np.random.default_rng(seed)
    a, a_f = rng.uniform(-3, 3, n), rng.uniform(-1, 1, n)
    f = rng.choice(np.array([0.0, eps, 2 * eps, 1.0, -0.01, 0.5 * eps, rng.uniform(0, 1)]), n)
    out = region_wise_advantage(a, a_f, f, eps, beta, paper_sign=paper_sign)
    sign = 1.0 if paper_sign else -1.0
    expected = [advantage_by_hand(a[i], a_f[i], f[i], eps, beta, sign) for i in range(n)]
    np.testing.assert_allclose(out, expected, rtol=0, atol=F64_ATOL)


def test_region_wise_advantage_reductions():
    rng = np.random.default_rng(5)
    a, a_f = rng.uniform(-2, 2, 8), rng.uniform(-1, 1, 8)
    eps = 0.1
    # F = 0 (inside, α = 1 for every β > 0): the reward advantage alone.
    for beta in (1e-6, 1.0, 50.0):
        out = region_wise_advantage(a, a_f, np.zeros(8), eps, beta)
        np.testing.assert_allclose(out, a, rtol=0, atol=F64_ATOL)
    # β → 0⁺ with 0 ≤ F ≤ 0.9 ε: α = exp(β ln(1 − F/ε)) ≥ 1 − β ln 10, so |Ā − A| ≤ 2.4 β |A − A_F|.
    f = np.linspace(0.0, 0.9 * eps, 8)
    beta = 1e-9
    out = region_wise_advantage(a, a_f, f, eps, beta)
    np.testing.assert_allclose(out, a, rtol=0, atol=2.4 * beta * np.max(np.abs(a - a_f)) + 1e-15)
    # F > ε (outside): only the feasibility advantage, with a minus (the paper prints a plus).
    f_out = np.full(8, 0.5)
    np.testing.assert_allclose(region_wise_advantage(a, a_f, f_out, eps, 3.0), -a_f,
                               rtol=0, atol=F64_ATOL)
    np.testing.assert_allclose(region_wise_advantage(a, a_f, f_out, eps, 3.0, paper_sign=True),
                               a_f, rtol=0, atol=F64_ATOL)


@pytest.mark.parametrize("f_value", [0.05, 0.5])
def test_region_wise_advantage_prefers_actions_that_lower_the_cdf(f_value):
    """With the same reward advantage, the action with the smaller A_F (safer) must get the larger
    Ā, inside (0 < F < ε) and outside the region; the paper's printed sign does the opposite."""
    a = np.zeros(2)
    a_f = np.array([-0.2, 0.2])  # action 0 lowers the CDF, action 1 raises it
    f = np.full(2, f_value)
    fixed = region_wise_advantage(a, a_f, f, 0.1, 1.0)
    printed = region_wise_advantage(a, a_f, f, 0.1, 1.0, paper_sign=True)
    assert fixed[0] > fixed[1]
    assert printed[0] < printed[1]


def test_fpo_policy_loss_with_f_zero_is_ppo_loss():
    """Feasibility term switched off (F = 0 everywhere): FPO's policy loss is PPO's."""
    rng = np.random.default_rng(9)
    a, a_f = rng.uniform(-1, 1, 16), rng.uniform(-1, 1, 16)
    ratio = rng.uniform(0.5, 1.5, 16)
    adv_bar = region_wise_advantage(a, a_f, np.zeros(16), 0.1, 2.0)
    np.testing.assert_allclose(clipped_policy_loss(ratio, adv_bar, 0.2),
                               clipped_policy_loss(ratio, a, 0.2), rtol=0, atol=F64_ATOL)


@pytest.mark.parametrize("paper_sign", [False, True])
@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_region_wise_advantage_backends(backend, dtype, paper_sign):
    rng = np.random.default_rng(4)
    a, a_f = (as_backend(rng.uniform(-2, 2, (4, 3)), backend, dtype) for _ in range(2))
    f = as_backend(rng.uniform(0, 0.2, (4, 3)), backend, dtype)
    out = region_wise_advantage(a, a_f, f, 0.1, 1.5, paper_sign=paper_sign)
    assert_like(out, a)
    sign = 1.0 if paper_sign else -1.0
    a64, af64, f64 = to_float64(a), to_float64(a_f), to_float64(f)
    expected = [[advantage_by_hand(a64[i, j], af64[i, j], f64[i, j], 0.1, 1.5, sign)
                 for j in range(3)] for i in range(4)]
    np.testing.assert_allclose(to_float64(out), expected, rtol=0, atol=ATOL[dtype])


def test_region_wise_advantage_errors():
    z = np.zeros(3)
    with pytest.raises(ValueError, match=r"same shape.*f \(2,\)"):
        region_wise_advantage(z, z, np.zeros(2), 0.1, 1.0)
    with pytest.raises(ValueError, match="eps"):
        region_wise_advantage(z, z, z, 0.0, 1.0)
    with pytest.raises(ValueError, match="beta"):
        region_wise_advantage(z, z, z, 0.1, -2.0)
    with pytest.raises(ValueError, match="one floating dtype"):
        region_wise_advantage(z, z.astype(np.float32), z, 0.1, 1.0)
    with pytest.raises(TypeError, match="one library"):
        region_wise_advantage(z, torch.zeros(3, dtype=torch.float64), z, 0.1, 1.0)


# ------------------------------------------------------------------------- beta_step


def test_beta_step_hand_example_ratio_one():
    """γ = 0.5 so A_F/(1 − γ) = 2 A_F; ε = 0.1; four samples:
    F = 0.00, A_F = 0.01: inside,  (0.00 + 0.02 − 0.1)₊ = 0
    F = 0.05, A_F = 0.04: inside,  (0.05 + 0.08 − 0.1)₊ = 0.03
    F = 0.20, A_F = 0.50: outside, excluded by 1[F ≤ ε]
    F = 0.10, A_F = 0.05: inside (F = ε), (0.10 + 0.10 − 0.1)₊ = 0.10
    mean = 0.13 / 4 = 0.0325, so β = 1 + 0.1 · 0.0325 = 1.00325."""
    f = np.array([0.0, 0.05, 0.2, 0.1])
    adv_f = np.array([0.01, 0.04, 0.5, 0.05])
    new = beta_step(1.0, f, adv_f, np.ones(4), gamma=0.5, eps=0.1, lr=0.1)
    assert isinstance(new, float)
    assert new == pytest.approx(1.00325, rel=0, abs=F64_ATOL)


def test_beta_step_hand_example_with_ratios():
    """Same samples, ratios (2, 0.5, 3, 1.5): 2·0 + 0.5·0.03 + (excluded) + 1.5·0.10 = 0.165;
    mean 0.04125; β = 1 + 0.1 · 0.04125 = 1.004125."""
    f = np.array([0.0, 0.05, 0.2, 0.1])
    adv_f = np.array([0.01, 0.04, 0.5, 0.05])
    ratio = np.array([2.0, 0.5, 3.0, 1.5])
    new = beta_step(1.0, f, adv_f, ratio, gamma=0.5, eps=0.1, lr=0.1)
    assert new == pytest.approx(1.004125, rel=0, abs=F64_ATOL)


@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.floats(0.01, 0.999),
       st.floats(0.0, 10.0), st.floats(0.01, 10.0))
def test_beta_never_decreases(seed, n, gamma, lr, beta):
    rng = np.random.default_rng(seed)
    f, adv_f = rng.uniform(0, 0.3, n), rng.uniform(-1, 1, n)
    ratio = rng.uniform(0, 3, n)
    assert beta_step(beta, f, adv_f, ratio, gamma, 0.1, lr) >= beta


def test_beta_step_unchanged_without_predicted_exits():
    f = np.array([0.0, 0.02, 0.5])
    adv_f = np.array([-0.1, 0.0, 10.0])  # the large A_F is outside the region
    assert beta_step(2.0, f, adv_f, np.ones(3), 0.9, 0.1, 5.0) == 2.0
    assert beta_step(2.0, np.array([0.05]), np.array([1.0]), np.ones(1), 0.9, 0.1, 0.0) == 2.0


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_beta_step_backends(backend, dtype):
    f, adv_f = np.array([0.0, 0.05, 0.2, 0.1]), np.array([0.01, 0.04, 0.5, 0.05])
    ratio = np.array([2.0, 0.5, 3.0, 1.5])
    args = [as_backend(x, backend, dtype) for x in (f, adv_f, ratio)]
    new = beta_step(1.0, *args, gamma=0.5, eps=0.1, lr=0.1)
    assert isinstance(new, float)
    # In float32 the tie F = ε = 0.1 still counts as inside: float32(0.1) ≤ float32(0.1).
    assert new == pytest.approx(1.004125, rel=0, abs=ATOL[dtype])


def test_beta_step_accepts_torch_tensors_that_require_grad():
    """Network outputs may carry grad; β is a plain float and no warning is raised."""
    f = torch.tensor([0.0, 0.05], dtype=torch.float64, requires_grad=True)
    adv_f = torch.tensor([0.0, 0.1], dtype=torch.float64, requires_grad=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = beta_step(1.0, f, adv_f, torch.ones(2, dtype=torch.float64), 0.5, 0.1, 1.0)
    # Only the second sample counts: (0.05 + 0.2 − 0.1)₊ = 0.15, mean 0.075.
    assert new == pytest.approx(1.075, rel=0, abs=F64_ATOL)


def test_beta_step_errors():
    z = np.zeros(3)
    one = np.ones(3)
    for kwargs, match in [
        ({"beta": 0.0}, "beta"),
        ({"beta": -1.0}, "beta"),
        ({"gamma": 1.0}, "gamma"),
        ({"gamma": 0.0}, "gamma"),
        ({"eps": 0.0}, "eps"),
        ({"lr": -0.1}, "lr"),
    ]:
        args = {"beta": 1.0, "gamma": 0.9, "eps": 0.1, "lr": 0.1} | kwargs
        with pytest.raises(ValueError, match=match):
            beta_step(args["beta"], z, z, one, args["gamma"], args["eps"], args["lr"])
    with pytest.raises(ValueError, match=r"same shape.*ratio \(2,\)"):
        beta_step(1.0, z, z, np.ones(2), 0.9, 0.1, 0.1)
    with pytest.raises(ValueError, match="at least one sample"):
        beta_step(1.0, np.zeros(0), np.zeros(0), np.zeros(0), 0.9, 0.1, 0.1)
    with pytest.raises(ValueError, match="ratio must be >= 0"):
        beta_step(1.0, z, z, np.array([1.0, -0.5, 1.0]), 0.9, 0.1, 0.1)


# -------------------------------------------------------------------- beta_increment
def beta_increment_loop(f, adv_f, ratio, gamma, eps) -> float:
    """Eq. (14)'s sample mean, one sample at a time in Python floats."""
    total = 0.0
    for fi, ai, ri in zip(f.tolist(), adv_f.tolist(), ratio.tolist(), strict=True):
        if fi <= eps:
            total += ri * max(fi + ai / (1.0 - gamma) - eps, 0.0)
    return total / len(f)


def test_beta_increment_hand_example():
    """The samples of ``test_beta_step_hand_example_with_ratios``: 0.165 / 4 = 0.04125."""
    f = np.array([0.0, 0.05, 0.2, 0.1])
    adv_f = np.array([0.01, 0.04, 0.5, 0.05])
    g = beta_increment(f, adv_f, np.array([2.0, 0.5, 3.0, 1.5]), gamma=0.5, eps=0.1)
    assert isinstance(g, float)
    assert g == pytest.approx(0.04125, rel=0, abs=F64_ATOL)


@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.floats(0.01, 0.99), st.floats(0.01, 0.5))
def test_beta_increment_against_loop(seed, n, gamma, eps):
    rng = np.random.default_rng(seed)
    f, adv_f, ratio = rng.uniform(0, 0.6, n), rng.uniform(-1, 1, n), rng.uniform(0, 3, n)
    g = beta_increment(f, adv_f, ratio, gamma, eps)
    # |terms| ≤ 3 · (0.6 + 1/0.01) ≈ 300; a sum of 30 such terms in float64 is exact to ~1e-11.
    assert g == pytest.approx(beta_increment_loop(f, adv_f, ratio, gamma, eps), rel=0, abs=1e-10)
    assert g >= 0.0


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_beta_increment_backends(backend, dtype):
    f, adv_f = np.array([0.0, 0.05, 0.2, 0.1]), np.array([0.01, 0.04, 0.5, 0.05])
    ratio = np.array([2.0, 0.5, 3.0, 1.5])
    args = [as_backend(x, backend, dtype) for x in (f, adv_f, ratio)]
    assert beta_increment(*args, gamma=0.5, eps=0.1) == pytest.approx(0.04125, rel=0, abs=ATOL[dtype])


def test_beta_increment_errors():
    z = np.zeros(3)
    with pytest.raises(ValueError, match=r"beta_increment.*gamma"):
        beta_increment(z, z, np.ones(3), 1.0, 0.1)
    with pytest.raises(ValueError, match=r"beta_increment.*eps"):
        beta_increment(z, z, np.ones(3), 0.9, 0.0)
    with pytest.raises(ValueError, match="ratio must be >= 0"):
        beta_increment(z, z, -np.ones(3), 0.9, 0.1)

"""Tests of the losses, Eqs. (16)-(18), and of the PPO-Lagrangian advantage.

Values are compared with the definitions written out as Python loops; torch gradients with
analytic gradients and with finite differences (``torch.autograd.gradcheck``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.core import (
    clipped_policy_loss,
    feasibility_loss,
    feasibility_target,
    lagrangian_advantage,
    value_loss,
)
from tests.core._backends import BACKENDS, FLOAT_DTYPES, as_backend, to_float64

# float64: a mean of N ≤ 64 terms of magnitude ≤ 10 has round-off ≲ N · 10 · 2⁻⁵³ ≈ 7e-14 in
# absolute terms; numpy and torch sum pairwise, so far less. 1e-12 leaves margin.
F64_ATOL = 1e-12
# float32: the same bound with u = 2⁻²⁴ ≈ 6e-8 gives ≈ 4e-5; the check sees the rounded inputs.
F32_ATOL = 1e-4
ATOL = {"float32": F32_ATOL, "float64": F64_ATOL}
XI = 0.2  # Table 1, IS ratio clip






def squared_error_by_hand(pred, old, adv, clip_target=False) -> float:
    total = 0.0
    for p, o, a in zip(pred, old, adv, strict=True):
        target = o + a
        if clip_target:
            target = min(max(target, 0.0), 1.0)
        total += (p - target) ** 2
    return total / len(pred)


def clipped_by_hand(ratio, adv, xi) -> float:
    total = 0.0
    for rho, a in zip(ratio, adv, strict=True):
        clipped = min(max(rho, 1.0 - xi), 1.0 + xi)
        total += min(rho * a, clipped * a)
    return -total / len(ratio)


def ratios_away_from_kinks(rng, n, xi):
    """Ratios in [0.5, 1.5] at least 0.01 from the clip kinks 1 ± ξ (for finite differences)."""
    rho = rng.uniform(0.5, 1.5, n)
    for kink in (1.0 - xi, 1.0 + xi):
        near = np.abs(rho - kink) < 0.01
        rho[near] = kink + 0.02
    return rho


# ----------------------------------------------------------------- values vs definitions


@given(st.integers(0, 2**32 - 1), st.integers(1, 64), st.booleans())
def test_feasibility_loss_matches_definition(seed, n, clip_target):
    rng = np.random.default_rng(seed)
    pred, old, adv = rng.uniform(0, 1, n), rng.uniform(0, 1, n), rng.uniform(-1, 1, n)
    out = feasibility_loss(pred, old, adv, clip_target=clip_target)
    assert abs(out - squared_error_by_hand(pred, old, adv, clip_target)) < F64_ATOL


@given(st.integers(0, 2**32 - 1), st.integers(1, 64))
def test_value_loss_matches_definition(seed, n):
    rng = np.random.default_rng(seed)
    pred, old, adv = (rng.uniform(-3, 3, n) for _ in range(3))
    assert abs(value_loss(pred, old, adv) - squared_error_by_hand(pred, old, adv)) < F64_ATOL


@given(st.integers(0, 2**32 - 1), st.integers(1, 64), st.floats(0.05, 0.5))
def test_clipped_policy_loss_matches_definition(seed, n, xi):
    rng = np.random.default_rng(seed)
    ratio, adv = rng.uniform(0.0, 2.5, n), rng.uniform(-2, 2, n)
    assert abs(clipped_policy_loss(ratio, adv, xi) - clipped_by_hand(ratio, adv, xi)) < F64_ATOL


def test_clipped_policy_loss_at_the_old_policy_is_minus_mean_advantage():
    adv = np.array([1.0, -2.0, 0.5, 4.0])
    assert clipped_policy_loss(np.ones(4), adv, XI) == pytest.approx(-0.875, rel=0, abs=F64_ATOL)


def test_feasibility_loss_clip_target_only_changes_out_of_range_targets():
    pred, old = np.array([0.5, 0.5, 0.5]), np.array([0.9, 0.1, 0.5])
    adv = np.array([0.3, -0.3, 0.1])  # targets 1.2, -0.2, 0.6
    assert feasibility_loss(pred, old, adv) == pytest.approx((0.49 + 0.49 + 0.01) / 3, abs=1e-15)
    assert feasibility_loss(pred, old, adv, clip_target=True) == pytest.approx(
        (0.25 + 0.25 + 0.01) / 3, abs=1e-15)


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("loss", ["feasibility", "value", "policy"])
def test_losses_return_0d_of_input_type(loss, backend, dtype):
    rng = np.random.default_rng(6)
    x, y, z = (as_backend(rng.uniform(0.5, 1.5, (5, 2)), backend, dtype) for _ in range(3))
    if loss == "feasibility":
        out, expected = feasibility_loss(x, y, z), squared_error_by_hand(
            *(to_float64(a).ravel() for a in (x, y, z)))
    elif loss == "value":
        out, expected = value_loss(x, y, z), squared_error_by_hand(
            *(to_float64(a).ravel() for a in (x, y, z)))
    else:
        out, expected = clipped_policy_loss(x, y, XI), clipped_by_hand(
            to_float64(x).ravel(), to_float64(y).ravel(), XI)
    assert type(out) is type(x)
    assert out.dtype == x.dtype
    assert tuple(out.shape) == ()
    assert abs(float(out) - expected) < ATOL[dtype]


# -------------------------------------------------------------------------- gradients


def test_regression_loss_gradients_are_analytic():
    """∂/∂pred mean((pred − old − adv)²) = 2(pred − old − adv)/N; minus that for old and adv."""
    rng = np.random.default_rng(7)
    for loss in (feasibility_loss, value_loss):
        pred, old, adv = (torch.tensor(rng.uniform(0, 1, 6), dtype=torch.float64,
                                       requires_grad=True) for _ in range(3))
        loss(pred, old, adv).backward()
        residual = (pred - old - adv).detach().numpy()
        np.testing.assert_allclose(pred.grad.numpy(), 2 * residual / 6, rtol=0, atol=F64_ATOL)
        np.testing.assert_allclose(old.grad.numpy(), -2 * residual / 6, rtol=0, atol=F64_ATOL)
        np.testing.assert_allclose(adv.grad.numpy(), -2 * residual / 6, rtol=0, atol=F64_ATOL)


def test_clipped_policy_loss_gradient_is_analytic():
    """∂L/∂ρ_i = −A_i/N where the unclipped term is the minimum (1 − ξ < ρ < 1 + ξ, or ρ beyond
    the clip on the side where clipping would raise the surrogate), else 0."""
    rng = np.random.default_rng(8)
    n = 40
    ratio = torch.tensor(ratios_away_from_kinks(rng, n, XI), requires_grad=True)
    adv = torch.tensor(rng.uniform(-1, 1, n), requires_grad=True)
    clipped_policy_loss(ratio, adv, XI).backward()
    rho, a = ratio.detach().numpy(), adv.detach().numpy()
    active = ((rho > 1 - XI) & (rho < 1 + XI)) | ((rho >= 1 + XI) & (a < 0)) | (
        (rho <= 1 - XI) & (a > 0))
    np.testing.assert_allclose(ratio.grad.numpy(), np.where(active, -a / n, 0.0), rtol=0,
                               atol=F64_ATOL)
    used_ratio = np.where(active, rho, np.clip(rho, 1 - XI, 1 + XI))
    np.testing.assert_allclose(adv.grad.numpy(), -used_ratio / n, rtol=0, atol=F64_ATOL)


@pytest.mark.parametrize("loss", ["feasibility", "feasibility_clipped", "value", "policy"])
def test_loss_gradients_match_finite_differences(loss):
    rng = np.random.default_rng(10)
    n = 12

    def policy(r, a):
        return clipped_policy_loss(r, a, XI)

    def feasibility_clipped(p, o, a):
        return feasibility_loss(p, o, a, clip_target=True)

    if loss == "policy":
        inputs = (torch.tensor(ratios_away_from_kinks(rng, n, XI), requires_grad=True),
                  torch.tensor(rng.uniform(-1, 1, n), requires_grad=True))
        fn = policy
    else:
        # Targets old + adv in [0.1, 0.7] ∪ [1.1, 1.3]: at least 0.1 from the clip point 1, so
        # some targets are clipped (zero gradient) and none sits on a kink.
        old = rng.uniform(0.1, 0.4, n)
        adv = np.where(np.arange(n) % 3 == 0, 1.0, rng.uniform(0.0, 0.3, n))
        inputs = tuple(torch.tensor(v, requires_grad=True)
                       for v in (rng.uniform(0, 1, n), old, adv))
        fn = {"feasibility": feasibility_loss, "value": value_loss,
              "feasibility_clipped": feasibility_clipped}[loss]
    assert torch.autograd.gradcheck(fn, inputs, eps=1e-6, atol=1e-8)


@pytest.mark.parametrize("loss", [feasibility_loss, value_loss])
def test_regression_losses_do_not_modify_inputs(loss):
    pred, old, adv = np.array([0.1, 0.2]), np.array([0.3, 0.4]), np.array([0.5, 0.6])
    loss(pred, old, adv)
    np.testing.assert_array_equal(pred, [0.1, 0.2])
    np.testing.assert_array_equal(old, [0.3, 0.4])
    np.testing.assert_array_equal(adv, [0.5, 0.6])


# ---------------------------------------------------------------------- error paths


@pytest.mark.parametrize("loss", [feasibility_loss, value_loss])
def test_regression_loss_errors(loss):
    z = np.zeros(3)
    with pytest.raises(ValueError, match=r"same shape.*\(3, 1\)"):
        loss(z, z, np.zeros((3, 1)))
    with pytest.raises(ValueError, match="at least one sample"):
        loss(np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="one floating dtype"):
        loss(z, z.astype(np.float32), z)
    with pytest.raises(ValueError, match="real floating"):
        loss(z, z, np.zeros(3, dtype=int))
    with pytest.raises(TypeError, match="one library"):
        loss(torch.zeros(3, dtype=torch.float64), z, z)


@pytest.mark.parametrize("xi", [0.0, -0.2, math.nan, math.inf])
def test_clipped_policy_loss_bad_clip(xi):
    with pytest.raises(ValueError, match="clip"):
        clipped_policy_loss(np.ones(2), np.ones(2), xi)


def test_clipped_policy_loss_errors():
    with pytest.raises(ValueError, match=r"same shape.*ratio \(2,\).*adv \(3,\)"):
        clipped_policy_loss(np.ones(2), np.ones(3), XI)
    with pytest.raises(ValueError, match="at least one sample"):
        clipped_policy_loss(np.ones(0), np.ones(0), XI)


# --------------------------------------------------------------- lagrangian_advantage


@given(st.integers(0, 2**32 - 1), st.integers(1, 20), st.floats(0.0, 100.0))
def test_lagrangian_advantage_matches_definition(seed, n, multiplier):
    rng = np.random.default_rng(seed)
    adv_r, adv_c = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    out = lagrangian_advantage(adv_r, adv_c, multiplier)
    expected = [(adv_r[i] - multiplier * adv_c[i]) / (1 + multiplier) for i in range(n)]
    np.testing.assert_allclose(out, expected, rtol=0, atol=F64_ATOL)


def test_lagrangian_advantage_limits():
    adv_r, adv_c = np.array([1.0, -2.0]), np.array([0.5, 3.0])
    np.testing.assert_array_equal(lagrangian_advantage(adv_r, adv_c, 0.0), adv_r)  # PPO
    # λ → ∞: (A_r − λ A_c)/(1 + λ) → −A_c, with error |A_r + A_c|/(1 + λ).
    big = 1e9
    np.testing.assert_allclose(lagrangian_advantage(adv_r, adv_c, big), -adv_c, rtol=0,
                               atol=np.max(np.abs(adv_r + adv_c)) / (1 + big) + 1e-15)


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_lagrangian_advantage_backends(backend, dtype):
    rng = np.random.default_rng(12)
    adv_r, adv_c = (as_backend(rng.uniform(-1, 1, (3, 2)), backend, dtype) for _ in range(2))
    out = lagrangian_advantage(adv_r, adv_c, 0.035)
    assert type(out) is type(adv_r)
    assert out.dtype == adv_r.dtype
    assert tuple(out.shape) == (3, 2)
    expected = (to_float64(adv_r) - 0.035 * to_float64(adv_c)) / 1.035
    np.testing.assert_allclose(to_float64(out), expected, rtol=0, atol=ATOL[dtype])


def test_lagrangian_advantage_errors():
    z = np.zeros(2)
    for bad in (-0.1, math.nan, math.inf, True):
        with pytest.raises(ValueError, match="multiplier"):
            lagrangian_advantage(z, z, bad)
    with pytest.raises(ValueError, match=r"same shape.*adv_c \(3,\)"):
        lagrangian_advantage(z, np.zeros(3), 1.0)


# --------------------------------------------------------------------- feasibility_target
def test_feasibility_target_hand_values():
    """F_old + A_F = (0.5, 1.25, -0.5, 0.3); clipped to [0, 1]: (0.5, 1, 0, 0.3)."""
    f_old, adv_f = np.array([0.25, 0.75, 0.0, 0.1]), np.array([0.25, 0.5, -0.5, 0.2])
    np.testing.assert_allclose(feasibility_target(f_old, adv_f), [0.5, 1.25, -0.5, 0.3], rtol=0,
                               atol=F64_ATOL)
    np.testing.assert_allclose(feasibility_target(f_old, adv_f, clip=True), [0.5, 1.0, 0.0, 0.3], rtol=0,
                               atol=F64_ATOL)


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_feasibility_target_backends(backend, dtype):
    f_old, adv_f = (as_backend(x, backend, dtype) for x in (np.array([0.25, 0.75]), np.array([0.25, 0.5])))
    out = feasibility_target(f_old, adv_f, clip=True)
    assert type(out) is type(f_old) and out.shape == (2,)
    np.testing.assert_allclose(to_float64(out), [0.5, 1.0], rtol=0, atol=ATOL[dtype])


def test_feasibility_target_errors():
    with pytest.raises(ValueError, match="feasibility_target"):
        feasibility_target(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="at least one sample"):
        feasibility_target(np.zeros(0), np.zeros(0))

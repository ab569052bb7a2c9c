"""The released code's advantage mixing and multiplier terms against per-sample loops, both backends."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fpo_ref import core

#: float64 arithmetic of a few operations per sample, compared with a scalar loop.
ATOL = 1e-12


def _loop_released(adv_r, adv_f, adv_rc, f_hat, violating, eps, beta, lam_out):
    """docs/released_code.md, "Region and policy advantage", one sample at a time."""
    out = np.empty(len(adv_r))
    for i in range(len(adv_r)):
        if violating[i]:
            out[i] = adv_rc[i]
        elif f_hat[i] < eps:
            w = min(max(1.0 - f_hat[i] / eps, 0.0), 1.0) ** beta
            w = w + (1.0 - w) / (1.0 + lam_out)
            out[i] = w * adv_r[i] - (1.0 - w) * adv_f[i]
        else:
            out[i] = (adv_r[i] - lam_out * adv_f[i]) / (1.0 + lam_out)
    return out


def _sample(rng: np.random.Generator, n: int = 400):
    adv_r, adv_f, adv_rc = rng.normal(size=(3, n))
    # F_hat around eps = 0.1, with exact hits of 0 and eps and negative values.
    f_hat = rng.choice([0.0, 0.1, -0.05, 0.05, 0.099, 0.3, 1.0], size=n) + rng.choice([0.0, 1e-3], size=n)
    violating = rng.random(n) < 0.2
    return adv_r, adv_f, adv_rc, f_hat, violating


@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize(("beta", "lam_out"), [(0.001, 0.001), (1.0, 0.0), (2.5, 3.0), (0.3, 0.35)])
def test_released_advantage_equals_the_per_sample_loop(backend, beta, lam_out):
    rng = np.random.default_rng(int(beta * 100 + lam_out * 10))
    adv_r, adv_f, adv_rc, f_hat, violating = _sample(rng)
    expected = _loop_released(adv_r, adv_f, adv_rc, f_hat, violating, 0.1, beta, lam_out)
    conv = (lambda x: x) if backend == "numpy" else torch.as_tensor
    got = core.released_advantage(conv(adv_r), conv(adv_f), conv(adv_rc), conv(f_hat), conv(violating),
                                  0.1, beta, lam_out)
    assert type(got) is type(conv(adv_r))
    np.testing.assert_allclose(np.asarray(got), expected, rtol=0, atol=ATOL)


def test_released_advantage_cases_by_hand():
    # At F_hat = eps the step is outside (strict <); a violating step takes A_R whatever F_hat is.
    out = core.released_advantage(np.array([1.0, 1.0, 1.0, 1.0]), np.array([0.5, 0.5, 0.5, 0.5]),
                                  np.array([7.0, 7.0, 7.0, 7.0]), np.array([0.1, 0.0, -1.0, 0.0]),
                                  np.array([0, 0, 0, 1]), eps=0.1, beta=1.0, lam_out=1.0)
    # outside: (1 - 0.5)/2; F_hat = 0: w = 1 -> A; F_hat < 0: w clipped to 1 -> A; violating: 7
    np.testing.assert_allclose(out, [0.25, 1.0, 1.0, 7.0], rtol=0, atol=ATOL)
    # lam_out = 0: outside is A, inside w = 1, so every non-violating step gets A.
    out = core.released_advantage(np.array([2.0, 3.0]), np.array([1.0, 1.0]), np.array([0.0, 0.0]),
                                  np.array([0.05, 0.5]), np.array([False, False]), 0.1, 1.0, 0.0)
    np.testing.assert_allclose(out, [2.0, 3.0], rtol=0, atol=ATOL)


def test_region_mixed_advantage_reduces_to_region_wise_advantage():
    rng = np.random.default_rng(5)
    adv_r, adv_f, _, f, _ = _sample(rng)
    for beta in (0.001, 1.0, 4.0):
        ref = core.region_wise_advantage(adv_r, adv_f, f, 0.1, beta)
        got = core.region_mixed_advantage(adv_r, adv_f, f, f <= 0.1, 0.1, beta)
        np.testing.assert_array_equal(got, ref)


def test_region_mixed_advantage_with_all_switches_is_released_advantage():
    rng = np.random.default_rng(6)
    adv_r, adv_f, adv_rc, f_hat, violating = _sample(rng)
    feasible = ~violating & (f_hat < 0.1)
    got = core.region_mixed_advantage(adv_r, adv_f, f_hat, feasible, 0.1, 0.7, lam_out=0.4, adv_rc=adv_rc,
                                      violating=violating)
    np.testing.assert_array_equal(got, core.released_advantage(adv_r, adv_f, adv_rc, f_hat, violating, 0.1,
                                                               0.7, 0.4))


def test_region_mixed_advantage_single_switches_by_loop():
    rng = np.random.default_rng(7)
    adv_r, adv_f, adv_rc, f, violating = _sample(rng, 200)
    feasible = f <= 0.1
    eps, beta, lam = 0.1, 1.5, 0.6
    alpha = np.array([(1 - min(max(x, 0.0), eps) / eps) ** beta if x < eps else 0.0 for x in f])
    # lam_out alone
    w = alpha + (1 - alpha) / (1 + lam)
    expected = np.where(feasible, w * adv_r - (1 - w) * adv_f, (adv_r - lam * adv_f) / (1 + lam))
    got = core.region_mixed_advantage(adv_r, adv_f, f, feasible, eps, beta, lam_out=lam)
    np.testing.assert_allclose(got, expected, rtol=0, atol=ATOL)
    # the recovery advantage alone
    expected = np.where(violating, adv_rc, np.where(feasible, alpha * adv_r - (1 - alpha) * adv_f, -adv_f))
    got = core.region_mixed_advantage(adv_r, adv_f, f, feasible, eps, beta, adv_rc=adv_rc,
                                      violating=violating)
    np.testing.assert_allclose(got, expected, rtol=0, atol=ATOL)


def _loop_terms(f, adv_f, ratio, feasible, gamma, eps):
    rows = list(zip(f, adv_f, ratio, feasible, strict=True))
    jb = [max(0.0, r * a / (1 - gamma) + x - eps) for x, a, r, ok in rows if ok]
    jl = [max(0.0, r * a) for a, r, ok in zip(adv_f, ratio, feasible, strict=True) if not ok]
    return (sum(jb) / len(jb) if jb else 0.0), (sum(jl) / len(jl) if jl else 0.0)


@pytest.mark.parametrize("backend", ["numpy", "torch"])
def test_released_multiplier_terms_equal_the_loop(backend):
    rng = np.random.default_rng(8)
    n = 300
    f = rng.uniform(-0.1, 1.0, n)
    adv_f = rng.normal(scale=0.05, size=n)
    ratio = rng.uniform(0.5, 1.5, n)
    feasible = rng.random(n) < 0.6
    conv = (lambda x: x) if backend == "numpy" else torch.as_tensor
    got = core.released_multiplier_terms(conv(f), conv(adv_f), conv(ratio), conv(feasible), 0.97, 0.1)
    expected = _loop_terms(f, adv_f, ratio, feasible, 0.97, 0.1)
    assert all(isinstance(x, float) for x in got)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=ATOL)
    # empty sets average to 0
    all_in = core.released_multiplier_terms(f, adv_f, ratio, np.ones(n, bool), 0.97, 0.1)
    assert all_in[1] == 0.0
    all_out = core.released_multiplier_terms(f, adv_f, ratio, np.zeros(n, bool), 0.97, 0.1)
    assert all_out[0] == 0.0


def test_released_multiplier_terms_differ_from_eq14():
    """J_beta averages over the feasible steps; Eq. (14)'s increment averages over all samples."""
    f, adv_f, ratio = np.array([0.05, 0.5]), np.array([0.01, 0.0]), np.ones(2)
    feasible = f <= 0.1
    jb, _ = core.released_multiplier_terms(f, adv_f, ratio, feasible, 0.5, 0.1)
    assert jb == 0.0  # 0.01 / 0.5 + 0.05 - 0.1 < 0
    g = core.beta_increment(np.array([0.09, 0.5]), np.array([0.01, 0.0]), ratio, 0.5, 0.1)
    jb2, _ = core.released_multiplier_terms(np.array([0.09, 0.5]), np.array([0.01, 0.0]), ratio,
                                            np.array([True, False]), 0.5, 0.1)
    assert jb2 == pytest.approx(2 * g, rel=1e-12)


def test_validation_names_the_argument():
    x = np.zeros(3)
    with pytest.raises(ValueError, match="lam_out"):
        core.released_advantage(x, x, x, x, np.zeros(3, bool), 0.1, 1.0, -1.0)
    with pytest.raises(ValueError, match="violating must hold only 0 and 1"):
        core.released_advantage(x, x, x, x, np.full(3, 2.0), 0.1, 1.0, 0.0)
    with pytest.raises(ValueError, match="shape"):
        core.released_advantage(x, x, np.zeros(4), x, np.zeros(3, bool), 0.1, 1.0, 0.0)
    with pytest.raises(ValueError, match="eps"):
        core.region_mixed_advantage(x, x, x, np.ones(3, bool), 0.0, 1.0)
    with pytest.raises(ValueError, match="together"):
        core.region_mixed_advantage(x, x, x, np.ones(3, bool), 0.1, 1.0, adv_rc=x)
    with pytest.raises(ValueError, match="ratio must be >= 0"):
        core.released_multiplier_terms(x, x, -np.ones(3), np.ones(3, bool), 0.9, 0.1)
    with pytest.raises(ValueError, match="gamma"):
        core.released_multiplier_terms(x, x, x, np.ones(3, bool), 1.0, 0.1)
    with pytest.raises(TypeError, match="one library"):
        core.released_advantage(x, torch.zeros(3, dtype=torch.float64), x, x, np.zeros(3, bool),
                                0.1, 1.0, 0.0)

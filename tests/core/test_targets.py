"""Tests of ``cdf_target`` and ``cdf_td_error`` (Definition 4, Theorem 2, App. B.1).

Checks against independent element-wise formulas, the tabular use with broadcasting (the
feasibility advantage of Theorem 2 through an explicit transition tensor), clipping to [0, 1],
type / dtype / shape preservation on numpy and torch, and every ``ValueError`` path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.core import cdf_target, cdf_td_error
from tests.core._backends import BACKENDS, FLOAT_DTYPES, as_backend, assert_like, to_float64

# float64: a target is 3 flops on values in [0, 1] (an expectation over at most S_MAX = 8
# successors adds ≲ 2·8 more), so round-off is below ~20 · 2⁻⁵³ ≈ 2e-15; 1e-13 leaves margin.
F64_ATOL = 1e-13
# float32: the same count with u = 2⁻²⁴ gives ≈ 1.2e-6; the float64 check sees the rounded inputs.
F32_ATOL = 1e-5
ATOL = {"float32": F32_ATOL, "float64": F64_ATOL}








# ------------------------------------------------------------------------ cdf_target


@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.floats(0.01, 0.999))
def test_cdf_target_elementwise(seed, n, gamma):
    rng = np.random.default_rng(seed)
    c = rng.random(n) < 0.4
    f_next = rng.uniform(0.0, 1.0, n)
    out = cdf_target(c, f_next, gamma)
    expected = [1.0 if c[i] else gamma * f_next[i] for i in range(n)]  # F = 1 at a violation
    np.testing.assert_allclose(out, expected, rtol=0, atol=F64_ATOL)
    assert np.all((out >= 0.0) & (out <= 1.0))


@given(st.integers(0, 2**32 - 1), st.integers(1, 8), st.integers(1, 4), st.floats(0.01, 0.999))
def test_cdf_target_gives_theorem2_feasibility_advantage_in_tabular_form(seed, n_s, n_a, gamma):
    """A_F(x, u) = E_{x'∼P(·|x,u)}[c(x) + (1 − c(x)) γ F(x') − F(x)] (Theorem 2), computed
    as ``cdf_target(c[:, None], P @ F, gamma) − F[:, None]`` with broadcasting, against the
    expectation written out over successors."""
    rng = np.random.default_rng(seed)
    p = rng.random((n_s, n_a, n_s))
    p /= p.sum(axis=2, keepdims=True)
    c = (rng.random(n_s) < 0.3).astype(np.float64)
    f = rng.uniform(0.0, 1.0, n_s)
    adv_f = cdf_target(c[:, None], p @ f, gamma) - f[:, None]
    expected = np.zeros((n_s, n_a))
    for x in range(n_s):
        for u in range(n_a):
            expected[x, u] = sum(p[x, u, y] * (c[x] + (1 - c[x]) * gamma * f[y] - f[x])
                                 for y in range(n_s))
    assert adv_f.shape == (n_s, n_a)
    np.testing.assert_allclose(adv_f, expected, rtol=0, atol=F64_ATOL)


def test_cdf_target_clip():
    f_next = np.array([-0.5, 0.5, 2.0, 2.0])
    c = np.array([0, 0, 0, 1])
    gamma = 0.75
    unclipped = cdf_target(c, f_next, gamma)
    np.testing.assert_allclose(unclipped, [-0.375, 0.375, 1.5, 1.0], rtol=0, atol=F64_ATOL)
    clipped = cdf_target(c, f_next, gamma, clip=True)
    np.testing.assert_allclose(clipped, [0.0, 0.375, 1.0, 1.0], rtol=0, atol=F64_ATOL)


@pytest.mark.parametrize("clip", [False, True])
@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_cdf_target_backends(backend, dtype, clip):
    rng = np.random.default_rng(1)
    c = rng.random((5, 1)) < 0.5
    f_next = as_backend(rng.uniform(-0.2, 1.4, (5, 3)), backend, dtype)
    c_b = c if backend == "numpy" else torch.tensor(c)
    out = cdf_target(c_b, f_next, 0.9, clip=clip)
    assert_like(out, f_next, shape=(5, 3))
    expected = c + (1 - c) * 0.9 * to_float64(f_next)
    if clip:
        expected = np.minimum(np.maximum(expected, 0.0), 1.0)
    np.testing.assert_allclose(to_float64(out), expected, rtol=0, atol=ATOL[dtype])


def test_cdf_target_does_not_modify_inputs():
    c, f_next = np.array([0.0, 1.0]), np.array([0.5, 2.0])
    out = cdf_target(c, f_next, 0.5, clip=True)
    np.testing.assert_array_equal(c, [0.0, 1.0])
    np.testing.assert_array_equal(f_next, [0.5, 2.0])
    assert out is not f_next


@pytest.mark.parametrize("gamma", [0.0, 1.0, -1.0, 2.0, math.nan, True])
def test_cdf_target_bad_gamma(gamma):
    with pytest.raises(ValueError, match="gamma"):
        cdf_target(np.zeros(2), np.zeros(2), gamma)


def test_cdf_target_errors():
    with pytest.raises(ValueError, match=r"broadcast.*c \(3,\).*f_next \(2,\)"):
        cdf_target(np.zeros(3), np.zeros(2), 0.9)
    with pytest.raises(ValueError, match="only 0 and 1"):
        cdf_target(np.array([0.0, 0.5]), np.zeros(2), 0.9)
    with pytest.raises(ValueError, match="real floating"):
        cdf_target(np.zeros(2), np.zeros(2, dtype=np.int64), 0.9)
    with pytest.raises(TypeError, match="one library"):
        cdf_target(torch.zeros(2), np.zeros(2), 0.9)


# ---------------------------------------------------------------------- cdf_td_error


@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.floats(0.01, 0.999))
def test_cdf_td_error_elementwise(seed, n, gamma):
    rng = np.random.default_rng(seed)
    c = rng.random(n) < 0.3
    terminated = rng.random(n) < 0.3
    f, f_next = rng.uniform(0.0, 1.0, n), rng.uniform(0.0, 1.0, n)
    out = cdf_td_error(c, f, f_next, terminated, gamma)
    for i in range(n):
        if c[i]:
            target = 1.0  # a violation: the CDF is γ⁰
        elif terminated[i]:
            target = 0.0  # absorbing terminal state without violation
        else:
            target = gamma * f_next[i]
        assert abs(out[i] - (target - f[i])) < F64_ATOL


@pytest.mark.parametrize("dtype", FLOAT_DTYPES)
@pytest.mark.parametrize("backend", BACKENDS)
def test_cdf_td_error_backends(backend, dtype):
    rng = np.random.default_rng(2)
    c, term = rng.random((6, 2)) < 0.3, rng.random((6, 2)) < 0.3
    f = as_backend(rng.uniform(0, 1, (6, 2)), backend, dtype)
    f_next = as_backend(rng.uniform(0, 1, (6, 2)), backend, dtype)
    masks = (c, term) if backend == "numpy" else (torch.tensor(c), torch.tensor(term))
    out = cdf_td_error(masks[0], f, f_next, masks[1], 0.95)
    assert_like(out, f)
    expected = c + (1 - c) * 0.95 * (1 - term) * to_float64(f_next) - to_float64(f)
    np.testing.assert_allclose(to_float64(out), expected, rtol=0, atol=ATOL[dtype])


@pytest.mark.parametrize("position", range(4))
def test_cdf_td_error_shape_mismatch(position):
    args = [np.zeros(4) for _ in range(4)]
    args[position] = np.zeros((4, 1))
    with pytest.raises(ValueError, match=r"same shape.*\(4, 1\)"):
        cdf_td_error(*args, 0.9)


def test_cdf_td_error_errors():
    z = np.zeros(3)
    with pytest.raises(ValueError, match="gamma"):
        cdf_td_error(z, z, z, z, 1.0)
    with pytest.raises(ValueError, match="one floating dtype"):
        cdf_td_error(z, z, z.astype(np.float32), z, 0.9)
    with pytest.raises(ValueError, match="terminated must hold only 0 and 1"):
        cdf_td_error(z, z, z, np.array([0, 3, 0]), 0.9)
    with pytest.raises(ValueError, match="c must be a bool, integer or floating"):
        cdf_td_error(np.array(["a", "b", "c"]), z, z, z, 0.9)

"""The compiled tanh kernel against float64 tanh, torch.tanh and autograd; the fallbacks; the networks."""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest
import torch

from fpo_ref.deep import fast_tanh as ft
from fpo_ref.deep.networks import Critic, GaussianActor

#: Agreement required of the kernel with torch.tanh, absolute (issue: "agree with torch.tanh to an
#: absolute 1e-6").
AGREE_ABS = 1e-6
#: The float32 kernel against float64 tanh: the fit's float64 error (1.2e-9) plus float32 rounding
#: of ~10 FMA/divide operations on values up to ~1 (each <= 2^-24 relative), measured 3.4e-7; a
#: bound of 5e-7 leaves room for other compilers' contraction choices.
EXACT_ABS = 5e-7
#: Gradients: d tanh = 1 - y^2 with y off by <= EXACT_ABS gives <= 2 * EXACT_ABS, plus the float32
#: rounding of the product (1 ulp of values <= |g|).
GRAD_ABS = 2 * EXACT_ABS + 2e-7

pytestmark = pytest.mark.skipif(not ft.available(), reason=f"no fast tanh kernel: {ft.build_error()}")


def _grid() -> torch.Tensor:
    dense = torch.linspace(-20.0, 20.0, 400_001)
    tiny = torch.tensor([0.0, -0.0, 1e-30, -1e-30, 1e-8, -1e-8, 8.999999, 9.0, 9.000001, -9.0, 88.0, -88.0,
                         3.4e38, -3.4e38])
    return torch.cat([dense, tiny])


def test_values_against_float64_tanh_and_torch() -> None:
    x = _grid()
    y = ft.fast_tanh(x)
    exact = np.tanh(x.double().numpy())
    assert y.dtype == torch.float32 and y.shape == x.shape
    assert np.max(np.abs(y.double().numpy() - exact)) <= EXACT_ABS
    assert float((y - torch.tanh(x)).abs().max()) <= AGREE_ABS
    assert torch.all(y.abs() <= 1.0)


def test_odd_monotone_and_special_values() -> None:
    x = torch.linspace(0.0, 12.0, 100_001)
    y = ft.fast_tanh(x)
    assert torch.equal(ft.fast_tanh(-x), -y)  # the kernel is odd by construction (x * P(x²)/Q(x²))
    # monotone up to float32 rounding of neighbouring values
    assert float(torch.diff(y).min()) >= -2 * EXACT_ABS
    special = ft.fast_tanh(torch.tensor([math.inf, -math.inf, math.nan]))
    assert abs(special[0] - 1.0) <= EXACT_ABS and abs(special[1] + 1.0) <= EXACT_ABS
    assert math.isnan(special[2])


def test_gradient_against_torch_autograd() -> None:
    gen = torch.Generator().manual_seed(0)
    x = (torch.randn(3000, 7, generator=gen) * 4).requires_grad_()
    g = torch.randn(3000, 7, generator=gen)
    (ft.fast_tanh(x) * g).sum().backward()
    x_ref = x.detach().double().requires_grad_()
    (torch.tanh(x_ref) * g.double()).sum().backward()
    assert float((x.grad.double() - x_ref.grad).abs().max()) <= GRAD_ABS * float(g.abs().max())


def test_inplace_matches_out_of_place_and_guards_leaves() -> None:
    gen = torch.Generator().manual_seed(1)
    w = torch.randn(5, 4, generator=gen, requires_grad=True)
    inp = torch.randn(64, 5, generator=gen)
    z1 = inp @ w
    z2 = inp @ w
    y1 = ft.fast_tanh(z1, inplace=True)
    y2 = ft.fast_tanh(z2)
    assert y1.data_ptr() == z1.data_ptr() and torch.equal(y1, y2)
    y1.sum().backward()
    g1 = w.grad.clone()
    w.grad = None
    y2.sum().backward()
    assert torch.equal(g1, w.grad)
    leaf = torch.randn(10, requires_grad=True)
    out = ft.fast_tanh(leaf, inplace=True)  # a leaf that requires grad is never overwritten
    assert out.data_ptr() != leaf.data_ptr()
    plain = torch.randn(10)
    kept = plain.clone()
    ft.fast_tanh(plain)  # out of place by default
    assert torch.equal(plain, kept)


def test_no_grad_path_is_the_autograd_path_bit_for_bit() -> None:
    """Without grad the kernel is called directly; the values are those of the autograd path."""
    gen = torch.Generator().manual_seed(2)
    x = torch.randn(257, 9, generator=gen) * 5
    with_grad = ft.fast_tanh(x.clone().requires_grad_()).detach()
    direct = ft.fast_tanh(x)
    assert torch.equal(direct, with_grad)
    with torch.no_grad():
        z = x.clone()
        assert torch.equal(ft.fast_tanh(z, inplace=True), with_grad) and torch.equal(z, with_grad)
        t = x.clone().t()  # not contiguous: the result is right, computed on a copy
        assert torch.equal(ft.fast_tanh(t, inplace=True), with_grad.t())
        param = torch.nn.Parameter(x.clone())  # a parameter under no_grad is never overwritten
        assert torch.equal(ft.fast_tanh(param, inplace=True), with_grad)
        assert torch.equal(param, x)


def test_vector_body_and_tail_agree_bit_for_bit() -> None:
    """Each of the kernel's loops gives every element the same bits.

    Where the compiler targets AVX-512F a call takes blocks of 16 first, then of 8 (AVX2), then the
    portable loop takes the rest (fewer than 8); on an AVX2 machine there is no 16-wide loop. So a
    long call runs the widest loop, calls of 15 the 8-wide loop and the portable tail, and calls of
    7 the portable loop alone; every element must be the same in all three.
    """
    gen = torch.Generator().manual_seed(3)
    # The special values first, so that the long call and the calls of 15 take them through the
    # vector loops.
    special = torch.tensor([math.nan, math.inf, -math.inf, 1e-40, -1e-40, 0.0, -0.0])
    x = torch.cat([special, _grid()[-14:], torch.randn(105 * 200 + 84, generator=gen) * 6])
    assert x.numel() % 105 == 0  # whole calls of 7 and of 15
    body = ft.fast_tanh(x)
    for chunk in (15, 7):
        parts = torch.cat([ft.fast_tanh(x[i:i + chunk]) for i in range(0, x.numel(), chunk)])
        same = (body.view(torch.int32) == parts.view(torch.int32)) | (body.isnan() & parts.isnan())
        assert bool(same.all()), f"calls of {chunk}: {int((~same).sum())} elements differ"
    assert int(body.isnan().sum()) == int(x.isnan().sum()) == 1


def test_kernel_cache_is_keyed_by_the_target_cpu(monkeypatch: pytest.MonkeyPatch) -> None:
    """A build for one CPU kind must not be loaded on another (a cache folder shared by machines)."""
    cpu = {"macros": "#define __AVX2__ 1"}
    monkeypatch.setattr(ft, "_target_macros", lambda cc: cpu["macros"])
    avx2 = ft._cache_path("cc")
    assert ft._cache_path("cc") == avx2  # one CPU kind, one build
    cpu["macros"] = "#define __AVX2__ 1\n#define __AVX512F__ 1"
    assert ft._cache_path("cc") != avx2
    assert ft._cache_path("clang") != ft._cache_path("cc")


def test_target_macros_names_the_compilers_target(monkeypatch: pytest.MonkeyPatch) -> None:
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        pytest.skip("no C compiler")
    assert "#define __STDC__ 1" in ft._target_macros(cc).splitlines()
    def no_compiler(*args, **kwargs):
        raise OSError("no such file")
    monkeypatch.setattr(ft.subprocess, "run", no_compiler)
    assert ft._target_macros(cc) == ""  # cannot ask: an empty part of the key, not an error


def test_shapes_strides_and_fallbacks() -> None:
    x = torch.randn(6, 8, 3)
    assert torch.allclose(ft.fast_tanh(x), torch.tanh(x), rtol=0, atol=AGREE_ABS)
    xt = torch.randn(8, 6).t()  # not contiguous
    assert torch.allclose(ft.fast_tanh(xt), torch.tanh(xt), rtol=0, atol=AGREE_ABS)
    assert ft.fast_tanh(torch.empty(0)).shape == (0,)
    x64 = torch.randn(100, dtype=torch.float64)
    assert torch.equal(ft.fast_tanh(x64), torch.tanh(x64))  # other dtypes use torch.tanh exactly
    with pytest.raises(TypeError, match=r"torch\.Tensor"):
        ft.fast_tanh(np.zeros(3))


def test_resolve_impl_and_errors(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    assert ft.resolve_impl("auto") == "fast" and ft.resolve_impl("torch") == "torch"
    with pytest.raises(ValueError, match="tanh_impl"):
        ft.resolve_impl("sigmoid")
    with pytest.raises(ValueError, match="resolve 'auto'"):
        ft.Tanh("auto")
    # Without a compiler: auto falls back to torch, fast is an error naming the cause.
    monkeypatch.setenv("CC", "no-such-compiler-fpo")
    monkeypatch.setenv("FPO_REF_CACHE", str(tmp_path))
    ft._library.cache_clear()
    try:
        assert not ft.available()
        assert ft.resolve_impl("auto") == "torch"
        with pytest.raises(RuntimeError, match="no-such-compiler-fpo"):
            ft.resolve_impl("fast")
        x = torch.randn(10)
        assert torch.equal(ft.fast_tanh(x), torch.tanh(x))
    finally:
        monkeypatch.undo()
        ft._library.cache_clear()
        ft._build_error = None
    assert ft.available()


def test_networks_agree_across_implementations() -> None:
    """Same seed, same parameters; outputs and gradients of the two implementations agree closely."""
    nets = {}
    for impl in ("torch", "fast"):
        gen = torch.Generator().manual_seed(3)
        nets[impl] = (GaussianActor(11, 3, (64, 64), -0.5, gen, impl),
                      Critic(11, (64, 64), gen, bounded=True, tanh_impl=impl))
    ref_params, fast_params = nets["torch"][0].state_dict(), nets["fast"][0].state_dict()
    for a, b in zip(ref_params.values(), fast_params.values(), strict=True):
        assert torch.equal(a, b)
    x = torch.randn(500, 11, generator=torch.Generator().manual_seed(4)) * 3
    act = torch.randn(500, 3, generator=torch.Generator().manual_seed(5))
    out = {}
    for impl, (actor, critic) in nets.items():
        loss = actor.log_prob(x, act).mean() + critic(x).mean()
        loss.backward()
        out[impl] = (actor.mean(x).detach(), critic(x).detach(), actor.mean[0].weight.grad.clone())
    # Two hidden layers: each tanh error (<= AGREE_ABS) is amplified by at most the layer's row norm.
    for ref, got in zip(out["torch"], out["fast"], strict=True):
        assert float((ref - got).abs().max()) <= 1e-4 * max(1.0, float(ref.abs().max()))

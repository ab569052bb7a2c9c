"""A fast float32 ``tanh`` for the networks' hidden layers on the CPU, with ``torch.tanh`` as fallback.

``torch.tanh`` of this CPU build evaluates 2.7-3.1e8 float32 elements/s on one thread (AVX2
machine, ``benchmarks/update_cost.py``), about a third of a Table-1 minibatch step. This module
evaluates the same function as a rational approximation in one vectorised C loop,

    tanh(x) ≈ x · P(s) / Q(s),   s = x_c² / 81,   x_c = clip(x, -9, 9),

with ``deg P = 5``, ``deg Q = 4`` (coefficients fitted in float64 by ``benchmarks/fit_tanh.py``;
float64 error of the fit 1.2e-9 on [0, 9], and ``1 - tanh(9) = 3.0e-8`` beyond the clip), the
result clipped to [-1, 1]. Where the compiler targets AVX2 with FMA the loop is written with
vector intrinsics (the clips as ``min``/``max`` instructions, twice as fast as the compiler's own
vectorisation of the NaN-keeping comparisons), 16 floats at a time where it also targets AVX-512F
(there ``torch.tanh`` has AVX-512 code of its own, which the 8-wide loop did not match), and
agrees bit for bit with the portable loop, which handles the tail and other machines. Measured in
float32 against float64 ``tanh`` over [-20, 20] the kernel's error is at most 3.4e-7, within the
1e-6 absolute agreement with ``torch.tanh`` that ``tests/deep/test_fast_tanh.py`` requires; NaN
propagates, ``±inf`` maps to the value at ``±9`` (within 6e-8 of ``±1``). The backward pass is
``g · (1 - y²)`` from the saved output, as ``torch.tanh``'s own.

The kernel is compiled on first use with the system C compiler (``$CC``, else ``cc``) into a cache
folder (``$FPO_REF_CACHE`` or ``~/.cache/fpo_ref``), one build per source, compiler and target
CPU (the compiler's ``-march=native`` macros), and loaded with ``ctypes``. Where no compiler is
available, :func:`available` is ``False`` and :func:`resolve_impl` maps ``auto`` to ``torch``.
Only contiguous-able float32 CPU tensors use the kernel; anything else falls back to ``torch.tanh``.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

__all__ = ["IMPLS", "Tanh", "available", "build_error", "fast_tanh", "forward_kernel", "resolve_impl"]

#: Values of the ``--tanh-impl`` option: ``auto`` resolves to ``fast`` when the kernel builds.
IMPLS = ("auto", "fast", "torch")

# x·P(s)/Q(s) with s = x²/81 on [-9, 9] (benchmarks/fit_tanh.py, Lawson-weighted least squares).
_P = (1.0, 11.077847480773926, 25.351329803466797, 14.839729309082031, 1.3086801767349243,
      -0.0421321876347065)
_Q = (1.0, 38.07784652709961, 178.6533660888672, 208.91285705566406, 55.17503356933594)
_CLIP = 9.0


def _horner(coef: tuple[float, ...]) -> str:
    expr = f"{coef[-1]!r}f"
    for c in reversed(coef[:-1]):
        expr = f"({expr} * s + {c!r}f)"
    return expr


def _vector_loop(width: int) -> str:
    """The C loop over blocks of ``width`` floats (16: AVX-512F, 8: AVX2 with FMA) from ``i`` on.

    Both widths compute the portable loop's operations in its order, one IEEE operation per vector
    instruction (contracted multiply-adds as FMA), so every element gets the same bits whichever
    loop it falls in.
    """
    v, f = {16: ("__m512", "_mm512"), 8: ("__m256", "_mm256")}[width]

    def horner(coef: tuple[float, ...], name: str) -> str:
        lines = [f"{v} {name} = {f}_set1_ps({coef[-1]!r}f);"]
        lines += [f"{name} = {f}_fmadd_ps({name}, s, {f}_set1_ps({c!r}f));" for c in reversed(coef[:-1])]
        return "\n        ".join(lines)

    return f"""{{
    const {v} hi = {f}_set1_ps({_CLIP}f), lo = {f}_set1_ps(-{_CLIP}f);
    const {v} one = {f}_set1_ps(1.0f), minus_one = {f}_set1_ps(-1.0f);
    for (; i + {width} <= n; i += {width}) {{
        {v} v = {f}_max_ps(lo, {f}_min_ps(hi, {f}_loadu_ps(x + i)));
        {v} s = {f}_mul_ps({f}_mul_ps(v, v), {f}_set1_ps(1.0f / {_CLIP * _CLIP}f));
        {horner(_P, "p")}
        {horner(_Q, "q")}
        {v} t = {f}_div_ps({f}_mul_ps(v, p), q);
        {f}_storeu_ps(y + i, {f}_max_ps(minus_one, {f}_min_ps(one, t)));
    }}
    }}"""


# The vector loops compute the same operations as the portable one, with the clips as min/max
# instructions: GCC compiles the portable loop's NaN-keeping comparisons to compare-and-blend
# chains, which made it half as fast (benchmarks/update_cost.py). x86's min(a, b) and max(a, b)
# return b when either is NaN, so min(c, v) and max(-c, v) keep a NaN v. Where the compiler targets
# AVX-512F the body takes 16 floats at a time (the 8-wide loop alone was slower than torch.tanh's own
# AVX-512 code there), then 8, then the portable loop takes the tail; all give bit-identical results
# (tests/deep/test_fast_tanh.py compares the three).
_SOURCE = f"""
#include <stddef.h>
#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif
static void tanh_portable(const float *restrict x, float *restrict y, ptrdiff_t n) {{
#pragma omp simd
    for (ptrdiff_t i = 0; i < n; ++i) {{
        float v = x[i];
        v = v > {_CLIP}f ? {_CLIP}f : v;   /* comparisons keep NaN: NaN > c and NaN < c are false */
        v = v < -{_CLIP}f ? -{_CLIP}f : v;
        float s = v * v * (1.0f / {_CLIP * _CLIP}f);
        float t = v * {_horner(_P)} / {_horner(_Q)};
        t = t > 1.0f ? 1.0f : t;   /* the fit overshoots 1 by an ulp near the clip */
        y[i] = t < -1.0f ? -1.0f : t;
    }}
}}
void fpo_tanh_forward(const float *restrict x, float *restrict y, ptrdiff_t n) {{
    ptrdiff_t i = 0;
#if defined(__AVX2__) && defined(__FMA__)
#if defined(__AVX512F__)
    {_vector_loop(16)}
#endif
    {_vector_loop(8)}
#endif
    tanh_portable(x + i, y + i, n - i);
}}
void fpo_tanh_backward(const float *restrict g, const float *restrict y, float *restrict out,
                       ptrdiff_t n) {{
#pragma omp simd
    for (ptrdiff_t i = 0; i < n; ++i) out[i] = g[i] * (1.0f - y[i] * y[i]);
}}
"""

# No -ffast-math: it would allow the compiler to drop NaN propagation and to reassociate.
_FLAGS = ("-O3", "-fPIC", "-shared", "-fno-math-errno", "-fno-trapping-math", "-fopenmp-simd")
_ARCH_FLAGS = (("-march=native",), ())

_build_error: str | None = None


def _cache_dir() -> Path:
    root = os.environ.get("FPO_REF_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "fpo_ref"


def _compile(cc: str, out: Path) -> str | None:
    """Compile the kernel into ``out`` (atomically); returns an error text or ``None``."""
    errors = []
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "fpo_tanh.c"
        src.write_text(_SOURCE, encoding="utf-8")
        for arch in _ARCH_FLAGS:
            lib = Path(tmp) / "fpo_tanh.so"
            cmd = [cc, *_FLAGS, *arch, str(src), "-o", str(lib)]
            try:
                proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
            except (OSError, subprocess.TimeoutExpired) as exc:
                errors.append(f"{' '.join(cmd)}: {exc}")
                continue
            if proc.returncode == 0:
                out.parent.mkdir(parents=True, exist_ok=True)
                fd, tmp_lib = tempfile.mkstemp(dir=out.parent, suffix=".so.tmp")
                os.close(fd)
                shutil.copyfile(lib, tmp_lib)
                os.replace(tmp_lib, out)
                return None
            errors.append(f"{' '.join(cmd)}: {proc.stderr.strip()[:500]}")
    return "; ".join(errors)


def _target_macros(cc: str) -> str:
    """The compiler's predefined macros under ``-march=native`` (``""`` where it cannot say).

    They name the instruction sets the kernel is built for, so a cache folder shared by machines
    with different CPUs (a network home directory) holds one build per CPU kind instead of handing
    an AVX-512 build to a machine without AVX-512.
    """
    try:
        proc = subprocess.run([cc, *_ARCH_FLAGS[0], "-dM", "-E", "-x", "c", os.devnull],
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return "\n".join(sorted(proc.stdout.splitlines())) if proc.returncode == 0 else ""


def _cache_path(cc: str) -> Path:
    """Where the build for this source, compiler, flags and target CPU lives in the cache folder."""
    key = hashlib.sha256("\0".join((_SOURCE, cc, *_FLAGS, platform.machine(), sys.platform,
                                    _target_macros(cc))).encode()).hexdigest()[:16]
    return _cache_dir() / f"fpo_tanh-{key}.so"


@functools.cache
def _library() -> ctypes.CDLL | None:
    global _build_error
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        _build_error = f"no C compiler ({cc!r} not found; set CC)"
        return None
    path = _cache_path(cc)
    if not path.exists():
        try:
            err = _compile(cc, path)
        except OSError as exc:  # e.g. a read-only cache folder
            err = f"cannot write {path}: {exc}"
        if err is not None:
            _build_error = err
            return None
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as exc:
        _build_error = f"cannot load {path}: {exc}"
        return None
    for name, n_ptr in (("fpo_tanh_forward", 2), ("fpo_tanh_backward", 3)):
        fn = getattr(lib, name)
        fn.argtypes = [ctypes.c_void_p] * n_ptr + [ctypes.c_ssize_t]
        fn.restype = None
    return lib


def available() -> bool:
    """Whether the compiled kernel can be used on this machine (builds it on first call)."""
    return _library() is not None


def build_error() -> str | None:
    """Why the kernel is unavailable (``None`` when it is available or was not tried)."""
    _library()
    return _build_error


def resolve_impl(impl: str) -> str:
    """``auto`` -> ``fast`` if :func:`available` else ``torch``; ``fast`` without a kernel is an error."""
    if impl not in IMPLS:
        raise ValueError(f"tanh_impl must be one of {', '.join(IMPLS)}, got {impl!r}")
    if impl == "auto":
        return "fast" if available() else "torch"
    if impl == "fast" and not available():
        raise RuntimeError(f"the fast tanh kernel is unavailable: {build_error()}; use --tanh-impl torch")
    return impl


def _usable(x: torch.Tensor) -> bool:
    return x.dtype == torch.float32 and x.device.type == "cpu" and _library() is not None


def _backward(grad: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    grad = grad.contiguous()
    out = torch.empty_like(grad)
    _library().fpo_tanh_backward(grad.data_ptr(), y.data_ptr(), out.data_ptr(), grad.numel())
    return out


class _FastTanh(torch.autograd.Function):
    """``y = tanh(x)`` into a new tensor; ``dx = dy (1 - y²)``."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        x = x.contiguous()
        y = torch.empty_like(x)
        _library().fpo_tanh_forward(x.data_ptr(), y.data_ptr(), x.numel())
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        return _backward(grad, ctx.saved_tensors[0])


class _FastTanhInplace(torch.autograd.Function):
    """``x <- tanh(x)`` in place (``x`` contiguous); autograd's version counter guards other users."""

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        _library().fpo_tanh_forward(x.data_ptr(), x.data_ptr(), x.numel())
        ctx.mark_dirty(x)
        ctx.save_for_backward(x)
        return x

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        return _backward(grad, ctx.saved_tensors[0])


def fast_tanh(x: torch.Tensor, inplace: bool = False) -> torch.Tensor:
    """``tanh(x)`` by the compiled kernel for float32 CPU tensors, else ``torch.tanh(x)``.

    ``inplace=True`` overwrites ``x`` (as ``torch.tanh_``), which saves an allocation; it requires
    a contiguous ``x`` that is not a leaf requiring grad, else the result is computed out of place.

    >>> x = torch.linspace(-3, 3, 7)
    >>> bool((fast_tanh(x) - torch.tanh(x)).abs().max() < 1e-6)
    True
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"x must be a torch.Tensor, got {type(x).__name__}")
    if not _usable(x):
        return torch.tanh_(x) if inplace and not (x.is_leaf and x.requires_grad) else torch.tanh(x)
    if not (torch.is_grad_enabled() and x.requires_grad):
        # Nothing to differentiate (the rollout's calls under no_grad): call the kernel directly,
        # without autograd.Function's overhead, which is most of the cost of a batch of 20.
        x = x.contiguous()
        y = x if inplace and not x.requires_grad else torch.empty_like(x)
        _library().fpo_tanh_forward(x.data_ptr(), y.data_ptr(), x.numel())
        return y
    if inplace and x.is_contiguous() and not x.is_leaf:
        return _FastTanhInplace.apply(x)
    return _FastTanh.apply(x)


def forward_kernel() -> Callable[[int, int, int], None] | None:
    """The compiled forward loop ``f(x_ptr, y_ptr, n)`` (``y = tanh(x)`` on ``n`` float32), or ``None``.

    For callers that know their tensors are contiguous float32 CPU tensors and call it on their
    ``data_ptr()`` (``x_ptr == y_ptr`` is allowed), without the checks of :func:`fast_tanh`: the
    rollout's no-grad forward passes (:class:`fpo_ref.deep.networks.InferenceMLP`), where those
    checks are a large part of a call's cost. The values are :func:`fast_tanh`'s.
    """
    lib = _library()
    return None if lib is None else lib.fpo_tanh_forward


class Tanh(nn.Module):
    """``nn.Tanh`` with a choice of implementation: ``fast`` (the kernel) or ``torch``.

    ``inplace=True`` overwrites the input (like ``nn.ReLU(inplace=True)``); :func:`fpo_ref.deep.
    networks.mlp` uses it after each hidden ``nn.Linear``, whose output nothing else reads.
    """

    def __init__(self, impl: str = "torch", inplace: bool = False):
        super().__init__()
        if impl not in ("fast", "torch"):
            raise ValueError(f"impl must be 'fast' or 'torch' (resolve 'auto' first), got {impl!r}")
        self.impl, self.inplace = impl, inplace

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.impl == "fast":
            return fast_tanh(x, inplace=self.inplace)
        return torch.tanh(x)

    def extra_repr(self) -> str:
        return f"impl={self.impl!r}, inplace={self.inplace}"

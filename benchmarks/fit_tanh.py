"""Fit the rational tanh of ``fpo_ref/deep/fast_tanh.py`` and print its coefficients and errors.

    python benchmarks/fit_tanh.py

``tanh(x) ≈ x · P(s) / Q(s)`` with ``s = x²/81`` on ``[0, 9]`` (odd by construction; the kernel clips
``|x|`` to 9, where ``1 - tanh(9) = 3.0e-8``), ``deg P = 5``, ``deg Q = 4``, ``Q(0) = 1``. The fit is
a linearised least-squares problem ``x P(s) - tanh(x) Q(s) ≈ 0`` solved repeatedly: each pass
divides the residual by the last ``Q`` (Sanathanan-Koerner) and reweights the points by the square
root of their last error (Lawson), which drives the weighted least-squares fit toward the minimax
one. The script prints the float64 error of the fit and the error of its float32 evaluation by
Horner's rule, which is what the kernel computes (with fused multiply-adds where the compiler
uses them; tests/deep/test_fast_tanh.py measures the compiled kernel itself).
"""

from __future__ import annotations

import numpy as np

XMAX = 9.0
DEG_P, DEG_Q = 5, 4
PASSES = 200


def fit(deg_p: int = DEG_P, deg_q: int = DEG_Q, passes: int = PASSES) -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(0.0, XMAX, 40_001)
    s, f = x * x / XMAX**2, np.tanh(x)
    weights, q_prev = np.full(x.size, 1.0 / x.size), np.ones_like(x)
    for _ in range(passes):
        design = np.hstack([x[:, None] * np.vander(s, deg_p + 1, increasing=True),
                            -f[:, None] * np.vander(s, deg_q + 1, increasing=True)[:, 1:]])
        scale = np.sqrt(weights) / q_prev
        coef, *_ = np.linalg.lstsq(design * scale[:, None], f * scale, rcond=None)
        p, q = coef[:deg_p + 1], np.concatenate([[1.0], coef[deg_p + 1:]])
        q_prev = np.polyval(q[::-1], s)
        err = np.abs(x * np.polyval(p[::-1], s) / q_prev - f)
        weights = weights * np.sqrt(err)
        weights /= weights.sum()
    return p, q


def horner_f32(coef: np.ndarray, s: np.ndarray) -> np.ndarray:
    out = np.zeros_like(s)
    for c in coef[::-1]:
        out = (out * s + np.float32(c)).astype(np.float32)
    return out


def main() -> None:
    p, q = fit()
    x = np.linspace(0.0, XMAX, 40_001)
    s = x * x / XMAX**2
    err64 = np.max(np.abs(x * np.polyval(p[::-1], s) / np.polyval(q[::-1], s) - np.tanh(x)))
    xs = np.linspace(-20.0, 20.0, 2_000_001).astype(np.float32)
    xc = np.clip(xs, -XMAX, XMAX)
    s32 = (xc * xc * np.float32(1 / XMAX**2)).astype(np.float32)
    y = np.clip(xc * horner_f32(p, s32) / horner_f32(q, s32), -1, 1)
    err32 = np.max(np.abs(y.astype(np.float64) - np.tanh(xs.astype(np.float64))))
    print(f"P = {tuple(float(np.float32(c)) for c in p)}")
    print(f"Q = {tuple(float(np.float32(c)) for c in q)}")
    print(f"max |error| of the fit in float64 on [0, {XMAX:g}]: {err64:.2e}")
    print(f"max |error| of the float32 Horner evaluation on [-20, 20]: {err32:.2e}")


if __name__ == "__main__":
    main()

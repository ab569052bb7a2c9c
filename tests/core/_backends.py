"""Helpers shared by the tests of ``fpo_ref.core``: the same data as numpy arrays or torch tensors."""

from __future__ import annotations

import numpy as np
import torch

BACKENDS = ("numpy", "torch")
FLOAT_DTYPES = ("float32", "float64")


def as_backend(x, backend: str, dtype: str, requires_grad: bool = False):
    """``x`` as a numpy array or a torch tensor of ``dtype`` (a string such as ``"float32"``)."""
    x = np.asarray(x).astype(dtype)
    if backend == "numpy":
        return x
    return torch.tensor(x, dtype=getattr(torch, dtype), requires_grad=requires_grad)


def mask_as_backend(x, backend: str, kind: str = "bool"):
    """An indicator array (bool, int or float ``kind``) in the given backend."""
    x = np.asarray(x).astype(kind)
    return x if backend == "numpy" else torch.tensor(x)


def to_float64(y) -> np.ndarray:
    if isinstance(y, torch.Tensor):
        y = y.detach().cpu().numpy()
    return np.asarray(y, dtype=np.float64)


def assert_like(out, like, shape=None) -> None:
    """The result has the type and dtype of ``like``, and its shape (or ``shape``)."""
    assert type(out) is type(like)
    assert out.dtype == like.dtype
    assert tuple(out.shape) == (tuple(like.shape) if shape is None else shape)

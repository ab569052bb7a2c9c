"""Entry checks shared by the functions of ``fpo_ref.core`` (private).

Every public function of ``fpo_ref.core`` validates its arguments with these helpers before it
computes anything, so that a wrong call fails at entry with a ``ValueError`` (or a ``TypeError``
for an argument that is not an array, or arrays from different libraries) that names the function,
the argument and what was seen.

Two kinds of array arguments are distinguished:

* *value arrays* (rewards, values, CDF values, advantages, ratios) must have a real floating dtype,
  and all value arrays of one call must share it; the result has that dtype;
* *mask arrays* (the violation indicator ``c`` and the ``terminated`` / ``truncated`` flags) may be
  bool, integer or floating, must hold only 0 and 1, and are cast to the value dtype.

The backend (numpy or torch) is found with ``array_api_compat.array_namespace``, so one
implementation serves both; ``torch`` is never imported here.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from array_api_compat import array_namespace, device

__all__ = [
    "as_mask",
    "broadcast_shape",
    "check_discount",
    "check_floating",
    "check_lambda",
    "check_nonempty",
    "check_nonnegative",
    "check_positive",
    "check_same_shape",
    "check_time_major",
    "namespace",
    "new_zeros",
    "to_0d",
]


def namespace(fn: str, **arrays: Any) -> Any:
    """Return the array namespace shared by ``arrays`` (numpy or torch via array-api-compat).

    Raises:
        TypeError: if an argument is not a numpy array or torch tensor, or if the arguments come
            from different array libraries.
    """
    for name, x in arrays.items():
        try:
            array_namespace(x)
        except TypeError:
            raise TypeError(
                f"{fn}: {name} must be a numpy array or a torch tensor, got {type(x).__name__}"
            ) from None
    try:
        return array_namespace(*arrays.values())
    except TypeError:
        seen = ", ".join(f"{name} {type(x).__module__}.{type(x).__name__}"
                         for name, x in arrays.items())
        raise TypeError(
            f"{fn}: all array arguments must come from one library (numpy or torch); got {seen}"
        ) from None


def _check_real(fn: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{fn}: {name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{fn}: {name} must be finite, got {value!r}")
    return value


def check_discount(fn: str, gamma: Any, name: str = "gamma") -> float:
    """Check ``0 < gamma < 1`` and return it as a float."""
    value = _check_real(fn, name, gamma)
    if not 0.0 < value < 1.0:
        raise ValueError(f"{fn}: {name} must lie in the open interval (0, 1), got {value!r}")
    return value


def check_lambda(fn: str, lam: Any, name: str = "lam") -> float:
    """Check ``0 <= lam <= 1`` and return it as a float."""
    value = _check_real(fn, name, lam)
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{fn}: {name} must lie in the closed interval [0, 1], got {value!r}")
    return value


def check_positive(fn: str, value: Any, name: str) -> float:
    """Check ``value > 0`` (finite) and return it as a float."""
    out = _check_real(fn, name, value)
    if not out > 0.0:
        raise ValueError(f"{fn}: {name} must be > 0, got {out!r}")
    return out


def check_nonnegative(fn: str, value: Any, name: str) -> float:
    """Check ``value >= 0`` (finite) and return it as a float."""
    out = _check_real(fn, name, value)
    if not out >= 0.0:
        raise ValueError(f"{fn}: {name} must be >= 0, got {out!r}")
    return out


def _shapes(arrays: dict[str, Any]) -> str:
    return ", ".join(f"{name} {tuple(x.shape)}" for name, x in arrays.items())


def check_same_shape(fn: str, **arrays: Any) -> tuple[int, ...]:
    """Check that all arrays have one shape and return it."""
    shapes = {tuple(x.shape) for x in arrays.values()}
    if len(shapes) != 1:
        raise ValueError(f"{fn}: arguments must have the same shape; got {_shapes(arrays)}")
    return shapes.pop()


def broadcast_shape(fn: str, **arrays: Any) -> tuple[int, ...]:
    """Check that the arrays broadcast together and return the broadcast shape."""
    try:
        return tuple(np.broadcast_shapes(*(tuple(x.shape) for x in arrays.values())))
    except ValueError:
        raise ValueError(
            f"{fn}: arguments must broadcast to one shape; got {_shapes(arrays)}"
        ) from None


def check_time_major(fn: str, shape: tuple[int, ...], names: str) -> None:
    """Check that ``shape`` is ``(T,)`` or ``(T, n_envs)``."""
    if len(shape) not in (1, 2):
        raise ValueError(
            f"{fn}: {names} must have shape (T,) or (T, n_envs), got {shape}"
        )


def check_nonempty(fn: str, shape: tuple[int, ...], names: str) -> None:
    """Check that arrays of ``shape`` hold at least one element (a mean over none is undefined)."""
    if math.prod(shape) == 0:
        raise ValueError(f"{fn}: {names} must hold at least one sample, got shape {shape}")


def check_floating(fn: str, xp: Any, **arrays: Any) -> Any:
    """Check that the value arrays share one real floating dtype and return that dtype."""
    for name, x in arrays.items():
        if not xp.isdtype(x.dtype, "real floating"):
            raise ValueError(f"{fn}: {name} must have a real floating dtype, got {x.dtype}")
    dtypes = {x.dtype for x in arrays.values()}
    if len(dtypes) != 1:
        seen = ", ".join(f"{name} {x.dtype}" for name, x in arrays.items())
        raise ValueError(f"{fn}: value arguments must share one floating dtype; got {seen}")
    return dtypes.pop()


def as_mask(fn: str, xp: Any, name: str, x: Any, dtype: Any) -> Any:
    """Check that ``x`` holds only 0 and 1 and return it cast to ``dtype`` (a new array)."""
    if xp.isdtype(x.dtype, "bool"):
        return xp.astype(x, dtype)
    if not xp.isdtype(x.dtype, ("integral", "real floating")):
        raise ValueError(f"{fn}: {name} must be a bool, integer or floating 0/1 array, "
                         f"got dtype {x.dtype}")
    if not bool(xp.all((x == 0) | (x == 1))):
        raise ValueError(f"{fn}: {name} must hold only 0 and 1 (an indicator); got other values")
    return xp.astype(x, dtype)


def new_zeros(xp: Any, shape: tuple[int, ...], like: Any) -> Any:
    """Zeros of ``shape`` with the dtype and device of ``like``."""
    return xp.zeros(shape, dtype=like.dtype, device=device(like))


def to_0d(value: Any) -> Any:
    """Return a reduction's result as a 0-d array of its library (numpy gives a numpy scalar)."""
    if isinstance(value, np.generic):
        return np.asarray(value)
    return value

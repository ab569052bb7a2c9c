"""The JSON encoding of the vectors: value objects, and a deterministic writer.

A *value* is one JSON object (the ``value`` definition of ``vectors/v3/schema.json``)::

    {"dtype": "float64", "shape": [2, 3], "data": [...6 numbers, row-major...],
     "exact": ["1/2", "-3/7", null, ...], "mask": [true, false, ...]}

* ``dtype`` is ``"float64"`` or ``"bool"``; ``shape`` is ``[]`` for a scalar; ``data`` holds the
  ``prod(shape)`` entries in row-major (C) order; floats are written with round-trip precision
  (Python's ``repr``), so parsing them gives back the same float64 bit for bit.
* ``exact`` (float64 only, optional) holds the exact rational value of each entry as ``"p/q"``
  or ``"p"`` and ``null`` where the value is irrational; ``data[i]`` is then the float64 nearest
  to ``exact[i]`` (for an input: the float64 an implementation receives).
* ``mask`` (expected outputs only, optional): only the entries where it is true are compared
  (where the paper's object is unique only on part of the states).
"""

from __future__ import annotations

import decimal
import json
import math
from collections.abc import Sequence
from fractions import Fraction
from typing import Any

import numpy as np

__all__ = ["decode", "dumps", "encode", "encode_bool", "exact_of"]


def _entry(x: Any) -> tuple[float, str | None]:
    if isinstance(x, Fraction):
        return float(x), str(x)
    if isinstance(x, bool | np.bool_):
        raise TypeError("a bool entry in a float64 value")
    if isinstance(x, int | np.integer):
        return float(x), str(int(x))
    if isinstance(x, decimal.Decimal):
        return float(x), None
    if isinstance(x, float | np.floating):
        return float(x), None
    raise TypeError(f"cannot encode an entry of type {type(x).__name__}")


def encode(values: Any, mask: Any = None) -> dict[str, Any]:
    """Encode an array (numpy object array of Fraction / Decimal / float, or a scalar) as a value.

    ``exact`` is written when at least one entry is rational.
    """
    if isinstance(values, np.ndarray):
        arr = values
    else:
        arr = np.empty((), dtype=object)
        arr[()] = values
        if isinstance(values, list | tuple):
            arr = np.array(values, dtype=object)
    shape = list(arr.shape)
    data, exact = [], []
    for idx in np.ndindex(arr.shape):
        x = arr[idx]
        f, e = _entry(x)
        if not math.isfinite(f):
            raise ValueError(f"non-finite value {f!r} cannot be written")
        data.append(f)
        exact.append(e)
    out: dict[str, Any] = {"dtype": "float64", "shape": shape, "data": data}
    if any(e is not None for e in exact):
        out["exact"] = exact
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        if list(m.shape) != shape:
            raise ValueError(f"mask shape {m.shape} differs from the value shape {shape}")
        out["mask"] = [bool(v) for v in m.reshape(-1)]
    return out


def encode_bool(values: Any, mask: Any = None) -> dict[str, Any]:
    """Encode a bool array (or a Python bool) as a value."""
    arr = np.asarray(values, dtype=bool)
    out: dict[str, Any] = {"dtype": "bool", "shape": list(arr.shape),
                           "data": [bool(v) for v in arr.reshape(-1)]}
    if mask is not None:
        m = np.asarray(mask, dtype=bool)
        out["mask"] = [bool(v) for v in m.reshape(-1)]
    return out


def _size(shape: Sequence[int]) -> int:
    return math.prod(shape) if shape else 1


def decode(value: dict[str, Any]) -> np.ndarray:
    """A value object as a numpy array (float64 or bool) of its shape (0-d for a scalar).

    Raises ``ValueError`` when the entries do not match the shape or the dtype.
    """
    if not isinstance(value, dict):
        raise ValueError(f"a value must be a JSON object, got {type(value).__name__}")
    dtype, shape, data = value.get("dtype"), value.get("shape"), value.get("data")
    if dtype not in ("float64", "bool"):
        raise ValueError(f"value dtype must be 'float64' or 'bool', got {dtype!r}")
    if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
        raise ValueError(f"value shape must be a list of non-negative integers, got {shape!r}")
    if not isinstance(data, list) or len(data) != _size(shape):
        raise ValueError(f"value data must hold prod(shape) = {_size(shape)} entries for shape "
                         f"{shape}, got {len(data) if isinstance(data, list) else type(data).__name__}")
    if dtype == "bool":
        if not all(isinstance(v, bool) for v in data):
            raise ValueError("a bool value must hold only true/false")
        return np.array(data, dtype=bool).reshape(shape)
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in data):
        raise ValueError("a float64 value must hold only numbers")
    return np.array(data, dtype=np.float64).reshape(shape)


def exact_of(value: dict[str, Any]) -> list[Fraction | None] | None:
    """The exact entries of a value as Fractions (``None`` where irrational), or None if absent."""
    exact = value.get("exact")
    if exact is None:
        return None
    return [None if e is None else Fraction(e) for e in exact]


def _dump(obj: Any, level: int) -> str:
    pad = " " * level
    inner = " " * (level + 1)
    if isinstance(obj, dict):
        if not obj:
            return "{}"
        if all(not isinstance(v, dict) and not (isinstance(v, list) and any(isinstance(e, dict | list)
                                                                              for e in v))
               for v in obj.values()):
            return json.dumps(obj, sort_keys=True, allow_nan=False)  # a flat object on one line
        items = [f"{inner}{json.dumps(k)}: {_dump(obj[k], level + 1)}" for k in sorted(obj)]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(obj, list):
        if all(not isinstance(v, dict | list) for v in obj):
            return json.dumps(obj, allow_nan=False)
        items = [f"{inner}{_dump(v, level + 1)}" for v in obj]
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    return json.dumps(obj, allow_nan=False)


def dumps(obj: Any) -> str:
    """Deterministic JSON text: sorted keys, one key per line except for flat objects (such as a
    value) and lists of scalars, which take one line each; floats in round-trip precision, ASCII
    only, a final newline.

    >>> print(dumps({"b": [1, 0.1], "a": {"x": True, "y": [1, 2]}, "c": [{"z": 1}]}), end="")
    {
     "a": {"x": true, "y": [1, 2]},
     "b": [1, 0.1],
     "c": [
      {"z": 1}
     ]
    }
    """
    return _dump(obj, 0) + "\n"

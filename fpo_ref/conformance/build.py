"""Building one case: encoding its inputs by protocol kind and its expected outputs."""

from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

from fpo_ref.conformance.encoding import encode, encode_bool
from fpo_ref.conformance.protocol import Function
from fpo_ref.conformance.rational import fr, fr_array

__all__ = ["A", "F", "make_case"]


def F(x: Any) -> Fraction:
    """A Fraction from ``"3/7"``, an int or a Fraction (floats are refused: inputs stay exact)."""
    if isinstance(x, float):
        raise TypeError(f"case inputs are written as exact rationals, got the float {x!r}")
    return fr(x)


def A(values: Any) -> np.ndarray:
    """An object array of Fractions from nested lists of ints / ``"p/q"`` strings / Fractions."""
    arr = np.array(values, dtype=object)
    if any(isinstance(v, float) for v in arr.reshape(-1)):
        raise TypeError("case inputs are written as exact rationals, not floats")
    return fr_array(values)


def _encode_input(kind: str, value: Any) -> dict:
    if kind in ("array", "indicator"):
        arr = value if isinstance(value, np.ndarray) else A(value)
        if kind == "indicator" and not all(v in (0, 1) for v in arr.reshape(-1)):
            raise ValueError("an indicator input must hold only 0 and 1")
        return encode(arr)
    if kind == "scalar":
        return encode(F(value))
    if kind in ("flag", "bool"):
        return encode_bool(value)
    raise ValueError(f"unknown input kind {kind!r}")


def make_case(fn: Function, slug: str, description: str, paper: str, inputs: dict[str, Any],
              expected: dict[str, Any], tolerance: dict, masks: dict[str, Any] | None = None) -> dict:
    """One case of ``fn``: ``inputs`` by argument name (exact values), ``expected`` by output name
    (Fraction / Decimal arrays, or bool arrays for bool outputs), optional ``masks`` by output."""
    kinds = dict(fn.params)
    if set(inputs) != set(kinds):
        raise ValueError(f"{fn.name}/{slug}: inputs {sorted(inputs)} differ from the protocol "
                         f"arguments {sorted(kinds)}")
    out_kinds = dict(fn.outputs)
    if set(expected) != set(out_kinds):
        raise ValueError(f"{fn.name}/{slug}: outputs {sorted(expected)} differ from {sorted(out_kinds)}")
    masks = masks or {}
    enc_out = {}
    for name, kind in out_kinds.items():
        mask = masks.get(name)
        if kind == "bool":
            enc_out[name] = encode_bool(expected[name], mask)
        else:
            enc_out[name] = encode(expected[name], mask)
    if "/" in slug or not slug:
        raise ValueError(f"bad case slug {slug!r}")
    return {
        "id": f"{fn.name}/{slug}",
        "description": description,
        "paper": paper,
        "inputs": {name: _encode_input(kinds[name], value) for name, value in inputs.items()},
        "expected": enc_out,
        "tolerance": tolerance,
    }

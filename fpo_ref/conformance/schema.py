"""The JSON Schema of the vector files (``vectors/v3/schema.json``) and a small validator.

The schema (draft 2020-12) describes both kinds of file: a case file (``"kind": "cases"``, one per
protocol function) and the manifest (``"kind": "manifest"``). :func:`validate` implements the part
of JSON Schema that the schema uses (``type``, ``properties``, ``required``,
``additionalProperties``, ``items``, ``minItems``, ``enum``, ``const``, ``pattern``, ``minimum``,
``minLength``, ``oneOf``, local ``$ref``), so that checking needs no third-party package; any
draft 2020-12 validator (e.g. Python's ``jsonschema``) accepts the same files. What JSON Schema
cannot express (``len(data) == prod(shape)``, a mask's length) is checked by
:func:`fpo_ref.conformance.encoding.decode`.
"""

from __future__ import annotations

import re
from typing import Any

__all__ = ["SCHEMA", "SchemaError", "validate"]

SCHEMA_ID = "https://fpo-ref.invalid/conformance/v3/schema.json"

_NUMBER_OR_BOOL = {"type": ["number", "boolean"]}
_RATIONAL = {"type": ["string", "null"], "pattern": r"^-?[0-9]+(/[0-9]+)?$"}
_TOL = {
    "type": "object",
    "required": ["atol", "rtol"],
    "additionalProperties": False,
    "properties": {"atol": {"type": "number", "minimum": 0}, "rtol": {"type": "number", "minimum": 0}},
}

SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": SCHEMA_ID,
    "title": "fpo-ref conformance vectors, version 3",
    "description": "A case file (kind 'cases') or the manifest (kind 'manifest'); docs/conformance.md.",
    "oneOf": [{"$ref": "#/$defs/case_file"}, {"$ref": "#/$defs/manifest"}],
    "$defs": {
        "value": {
            "description": "An array or scalar: data in row-major order, prod(shape) entries.",
            "type": "object",
            "required": ["dtype", "shape", "data"],
            "additionalProperties": False,
            "properties": {
                "dtype": {"enum": ["float64", "bool"]},
                "shape": {"type": "array", "items": {"type": "integer", "minimum": 0}},
                "data": {"type": "array", "items": _NUMBER_OR_BOOL},
                "exact": {"type": "array", "items": _RATIONAL,
                          "description": "exact rational per entry ('p/q' or 'p'), null where irrational"},
                "mask": {"type": "array", "items": {"type": "boolean"},
                         "description": "expected outputs only: compare only where true"},
            },
        },
        "tolerance": {
            "type": "object",
            "required": ["float64"],
            "additionalProperties": False,
            "properties": {"float64": _TOL, "float32": _TOL},
        },
        "case": {
            "type": "object",
            "required": ["id", "description", "paper", "inputs", "expected", "tolerance"],
            "additionalProperties": False,
            "properties": {
                "id": {"type": "string", "pattern": r"^[a-z0-9_]+/[A-Za-z0-9_.\-]+$"},
                "description": {"type": "string", "minLength": 1},
                "paper": {"type": "string", "minLength": 1},
                "inputs": {"type": "object", "additionalProperties": {"$ref": "#/$defs/value"}},
                "expected": {"type": "object", "additionalProperties": {"$ref": "#/$defs/value"}},
                "tolerance": {"$ref": "#/$defs/tolerance"},
            },
        },
        "case_file": {
            "type": "object",
            "required": ["kind", "schema_version", "function", "layer", "signature", "outputs", "paper",
                         "returns", "cases"],
            "additionalProperties": False,
            "properties": {
                "kind": {"const": "cases"},
                "schema_version": {"const": "1"},
                "function": {"type": "string", "pattern": "^[a-z0-9_]+$"},
                "layer": {"enum": ["core", "tabular", "pipeline"]},
                "signature": {
                    "type": "array",
                    "items": {
                        "type": "object", "required": ["name", "kind"], "additionalProperties": False,
                        "properties": {"name": {"type": "string"},
                                       "kind": {"enum": ["array", "indicator", "bool", "scalar", "flag"]}},
                    },
                },
                "outputs": {
                    "type": "array", "minItems": 1,
                    "items": {
                        "type": "object", "required": ["name", "kind"], "additionalProperties": False,
                        "properties": {"name": {"type": "string"},
                                       "kind": {"enum": ["array", "scalar", "bool"]}},
                    },
                },
                "paper": {"type": "string"},
                "returns": {"type": "string"},
                "cases": {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/case"}},
            },
        },
        "manifest": {
            "type": "object",
            "required": ["kind", "schema_version", "suite_version", "fpo_ref_version", "fpo_ref_commit",
                         "generated_by", "files", "total_cases"],
            "additionalProperties": False,
            "properties": {
                "kind": {"const": "manifest"},
                "schema_version": {"const": "1"},
                "suite_version": {"const": "v3"},
                "fpo_ref_version": {"type": "string"},
                "fpo_ref_commit": {"type": "string"},
                "source_modified_since_commit": {"type": "boolean"},
                "generated_by": {"type": "string"},
                "total_cases": {"type": "integer", "minimum": 0},
                "files": {
                    "type": "object",
                    "additionalProperties": {
                        "type": "object", "required": ["sha256", "kind"], "additionalProperties": False,
                        "properties": {
                            "sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                            "kind": {"enum": ["cases", "schema"]},
                            "function": {"type": "string"},
                            "cases": {"type": "integer", "minimum": 1},
                        },
                    },
                },
            },
        },
    },
}


class SchemaError(ValueError):
    """A document does not match the schema; the message gives the JSON path and the rule."""


_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "number": lambda v: isinstance(v, int | float) and not isinstance(v, bool),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
}


def _resolve(ref: str, root: dict) -> dict:
    if not ref.startswith("#/"):
        raise SchemaError(f"only local references are supported, got {ref!r}")
    node: Any = root
    for part in ref[2:].split("/"):
        node = node[part]
    return node


def _check(doc: Any, schema: dict, root: dict, path: str) -> None:
    if "$ref" in schema:
        _check(doc, _resolve(schema["$ref"], root), root, path)
    if "oneOf" in schema:
        matches, errors = 0, []
        for sub in schema["oneOf"]:
            try:
                _check(doc, sub, root, path)
                matches += 1
            except SchemaError as exc:
                errors.append(str(exc))
        if matches != 1:
            detail = "; ".join(errors) if not matches else "several alternatives match"
            raise SchemaError(f"{path}: must match exactly one alternative ({detail})")
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_TYPES[t](doc) for t in types):
            raise SchemaError(f"{path}: expected {' or '.join(types)}, got {type(doc).__name__}")
    if "const" in schema and doc != schema["const"]:
        raise SchemaError(f"{path}: must be {schema['const']!r}, got {doc!r}")
    if "enum" in schema and doc not in schema["enum"]:
        raise SchemaError(f"{path}: must be one of {schema['enum']}, got {doc!r}")
    if isinstance(doc, str):
        if "pattern" in schema and re.search(schema["pattern"], doc) is None:
            raise SchemaError(f"{path}: {doc!r} does not match {schema['pattern']!r}")
        if len(doc) < schema.get("minLength", 0):
            raise SchemaError(f"{path}: shorter than {schema['minLength']}")
    if _TYPES["number"](doc) and "minimum" in schema and doc < schema["minimum"]:
        raise SchemaError(f"{path}: {doc!r} is below the minimum {schema['minimum']}")
    if isinstance(doc, list):
        if len(doc) < schema.get("minItems", 0):
            raise SchemaError(f"{path}: needs at least {schema['minItems']} items")
        if "items" in schema:
            for i, item in enumerate(doc):
                _check(item, schema["items"], root, f"{path}[{i}]")
    if isinstance(doc, dict):
        for key in schema.get("required", ()):
            if key not in doc:
                raise SchemaError(f"{path}: missing required property {key!r}")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for key, value in doc.items():
            if key in props:
                _check(value, props[key], root, f"{path}.{key}")
            elif extra is False:
                raise SchemaError(f"{path}: unexpected property {key!r}")
            elif isinstance(extra, dict):
                _check(value, extra, root, f"{path}.{key}")


def validate(doc: Any, schema: dict | None = None) -> None:
    """Raise :class:`SchemaError` unless ``doc`` matches ``schema`` (default :data:`SCHEMA`).

    >>> try:
    ...     validate({"kind": "cases", "schema_version": "1"})
    ... except SchemaError as exc:
    ...     print(str(exc).split(" (")[0])
    $: must match exactly one alternative
    """
    schema = SCHEMA if schema is None else schema
    _check(doc, schema, schema, "$")

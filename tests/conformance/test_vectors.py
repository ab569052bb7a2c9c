"""The committed vectors: regeneration, schema, manifest, exactness of the written numbers, size.

The regeneration test is the regression fixture the conformance issue asks for: it rebuilds every
file from the exact computations and fails if any differs from ``conformance/v1``, so a change to
fpo-ref's conventions (or to the suite) cannot go unnoticed. The expected values themselves are
checked against independent computations in ``test_exact.py`` and by running fpo-ref on them
(``test_checker.py``).
"""

from __future__ import annotations

import hashlib
import json
import math
from fractions import Fraction
from pathlib import Path

import pytest

from fpo_ref.conformance.checker import DEFAULT_VECTORS, load_vectors
from fpo_ref.conformance.encoding import decode
from fpo_ref.conformance.export import GROUPS, build_files, manifest_for
from fpo_ref.conformance.protocol import PROTOCOL, by_name
from fpo_ref.conformance.schema import SCHEMA, SchemaError, validate

#: The committed vectors must stay small enough to review and to ship (issue: well under 2 MB).
MAX_TOTAL_BYTES = 2_000_000
#: Manifest fields that describe the source tree the vectors were generated from, not their content.
VOLATILE_MANIFEST_FIELDS = ("fpo_ref_commit", "source_modified_since_commit")


@pytest.fixture(scope="module")
def regenerated() -> dict[str, str]:
    return build_files()


def _committed() -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in sorted(DEFAULT_VECTORS.glob("*.json"))}


def test_regenerated_files_equal_the_committed_ones(regenerated):
    committed = _committed()
    assert set(committed) == {*regenerated, "manifest.json"}, (
        "the file set differs; regenerate with `python -m fpo_ref.conformance export`")
    changed = [name for name, text in regenerated.items() if committed[name] != text]
    assert not changed, (f"{changed} differ from a fresh export: fpo-ref's math or the suite changed; "
                         "review the difference, then `python -m fpo_ref.conformance export`")


def test_manifest_matches_a_fresh_export(regenerated):
    committed = json.loads(_committed()["manifest.json"])
    fresh = manifest_for(regenerated, committed["generated_by"])
    for key in VOLATILE_MANIFEST_FIELDS:
        committed.pop(key, None)
        fresh.pop(key, None)
    assert committed == fresh


def test_manifest_lists_every_file_with_its_sha256_and_the_provenance():
    manifest = json.loads((DEFAULT_VECTORS / "manifest.json").read_text())
    assert manifest["generated_by"] == "python -m fpo_ref.conformance export conformance/v1"
    assert len(manifest["fpo_ref_commit"]) == 40 or manifest["fpo_ref_commit"] == "unknown"
    for name, meta in manifest["files"].items():
        raw = (DEFAULT_VECTORS / name).read_bytes()
        assert hashlib.sha256(raw).hexdigest() == meta["sha256"], name
    n_cases = sum(meta.get("cases", 0) for meta in manifest["files"].values())
    assert n_cases == manifest["total_cases"]


def test_every_protocol_function_has_a_case_file():
    vectors = load_vectors()
    assert set(vectors.files) == {fn.name for fn in PROTOCOL} == set(GROUPS)


def test_every_file_matches_the_schema_with_the_built_in_validator():
    on_disk = json.loads((DEFAULT_VECTORS / "schema.json").read_text())
    assert on_disk == SCHEMA
    for path in sorted(DEFAULT_VECTORS.glob("*.json")):
        if path.name != "schema.json":
            validate(json.loads(path.read_text()), on_disk)


def test_every_file_matches_the_schema_with_jsonschema():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads((DEFAULT_VECTORS / "schema.json").read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for path in sorted(DEFAULT_VECTORS.glob("*.json")):
        if path.name != "schema.json":
            validator.validate(json.loads(path.read_text()))


def test_the_validator_rejects_malformed_files():
    doc = json.loads((DEFAULT_VECTORS / "core.gae.json").read_text())
    bad_dtype = json.loads(json.dumps(doc))
    bad_dtype["cases"][0]["inputs"]["r"]["dtype"] = "float16"
    bad_exact = json.loads(json.dumps(doc))
    bad_exact["cases"][0]["expected"]["out"]["exact"][0] = "0.5"
    missing = json.loads(json.dumps(doc))
    del missing["cases"][0]["tolerance"]
    extra = json.loads(json.dumps(doc))
    extra["cases"][0]["note"] = "x"
    for broken in (bad_dtype, bad_exact, missing, extra):
        with pytest.raises(SchemaError):
            validate(broken)


def test_cases_are_consistent_with_the_protocol_and_the_written_floats_are_the_exact_values_rounded():
    """Every value has prod(shape) entries; every exact 'p/q' rounds to its float64 (round trip)."""
    vectors = load_vectors()
    n_exact = 0
    for name, doc in vectors.files.items():
        fn = by_name(name)
        assert [p["name"] for p in doc["signature"]] == list(fn.param_names)
        ids = [c["id"] for c in doc["cases"]]
        assert len(ids) == len(set(ids)) and all(i.startswith(name + "/") for i in ids)
        for case in doc["cases"]:
            assert set(case["inputs"]) == set(fn.param_names)
            assert set(case["expected"]) == {o for o, _ in fn.outputs}
            for value in [*case["inputs"].values(), *case["expected"].values()]:
                arr = decode(value)
                assert arr.size == math.prod(value["shape"])
                if "mask" in value:
                    assert len(value["mask"]) == arr.size
                for x, e in zip(value["data"], value.get("exact") or [None] * arr.size, strict=True):
                    if e is not None:
                        assert float(Fraction(e)) == x, (case["id"], e, x)
                        n_exact += 1
    assert n_exact > 10_000


def test_most_expected_values_are_exact_rationals():
    """Only irrational results (non-integer beta, Problem (11)) lack an exact value."""
    vectors = load_vectors()
    inexact = {case["id"] for doc in vectors.files.values() for case in doc["cases"]
               if any("exact" not in v or None in v["exact"] for v in case["expected"].values()
                      if v["dtype"] == "float64")}
    allowed = {i for i in inexact if i.startswith("problem_11_value/") or "beta-half" in i
               or "table1" in i or i.startswith(("released_advantage/mixed", "region_weight/table1-beta"))}
    assert inexact == allowed


def test_vectors_are_small():
    total = sum(p.stat().st_size for p in Path(DEFAULT_VECTORS).glob("*.json"))
    assert total < MAX_TOTAL_BYTES

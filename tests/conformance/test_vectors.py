"""The committed vectors: regeneration, schema, manifest, exactness of the written numbers, size,
and the frozen suites v1 and v2 beside the current v3.

The regeneration test rebuilds every file from the exact computations and fails if any differs
from ``fpo_ref/conformance/vectors/v3``, so a change to fpo-ref's conventions (or to the suite)
cannot go unnoticed. ``v1`` and ``v2`` are no longer generated: their files must keep their
manifest hashes, and each version must equal the one before except for the changes of the
changelog in docs/conformance.md. The expected
values themselves are checked against independent computations in ``test_exact.py`` and by
running fpo-ref on them (``test_checker.py``).
"""

from __future__ import annotations

import hashlib
import json
import math
from fractions import Fraction
from pathlib import Path

import pytest

from fpo_ref.conformance.checker import (
    DEFAULT_VECTORS,
    SUITE_VERSION,
    SUITE_VERSIONS,
    VECTORS_ROOT,
    load_adapter,
    load_vectors,
    run_cases,
)
from fpo_ref.conformance.encoding import decode
from fpo_ref.conformance.export import GROUPS, build_files, manifest_for
from fpo_ref.conformance.protocol import PROTOCOL, by_name
from fpo_ref.conformance.schema import SCHEMA, SchemaError, validate

#: Each version of the vectors must stay small enough to review and to ship in the wheel (under 2 MB).
MAX_TOTAL_BYTES = 2_000_000
V1 = VECTORS_ROOT / "v1"
V2 = VECTORS_ROOT / "v2"
#: v1 -> v2 (docs/conformance.md, changelog): the files whose content changed, and the new ones.
V2_CHANGED = {"schema.json", "tabular.problem_11_value.json"}
V2_ADDED = {"tabular.problem_11_data_value.json"}
#: v2 -> v3: the schema (suite version, the pipeline layer) and the whole-update functions.
V3_CHANGED = {"schema.json"}
V3_ADDED = {"pipeline.fpo_epoch_update.json", "pipeline.released_epoch_update.json"}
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
    assert manifest["generated_by"] == "python -m fpo_ref.conformance export fpo_ref/conformance/vectors/v3"
    assert manifest["suite_version"] == SUITE_VERSION == DEFAULT_VECTORS.name == SUITE_VERSIONS[-1]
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
    """Only irrational results (non-integer beta, Problem (11) with a binding budget) lack an exact
    value; Problem (11) where the greedy policy fits is a rational."""
    vectors = load_vectors()
    inexact = {case["id"] for doc in vectors.files.values() for case in doc["cases"]
               if any("exact" not in v or None in v["exact"] for v in case["expected"].values()
                      if v["dtype"] == "float64")}
    allowed = {i for i in inexact if i.startswith(("problem_11_value/", "problem_11_data_value/"))
               or "beta-half" in i or "table1" in i
               or i.startswith(("fpo_epoch_update/", "released_epoch_update/"))  # a std is a square root
               or i.startswith(("released_advantage/mixed", "region_weight/table1-beta"))}
    assert inexact == allowed
    assert "problem_11_data_value/greedy" not in inexact


def test_vectors_are_small():
    for version in SUITE_VERSIONS:
        total = sum(p.stat().st_size for p in Path(VECTORS_ROOT / version).glob("*.json"))
        assert total < MAX_TOTAL_BYTES, version


# ---- the frozen v1 -------------------------------------------------------------------------------


def test_v1_is_frozen_and_readable():
    """Its files keep the hashes of its manifest, validate against its own schema, and load."""
    manifest = json.loads((V1 / "manifest.json").read_text())
    assert manifest["suite_version"] == "v1"
    assert {p.name for p in V1.glob("*.json")} == {*manifest["files"], "manifest.json"}
    for name, meta in manifest["files"].items():
        assert hashlib.sha256((V1 / name).read_bytes()).hexdigest() == meta["sha256"], name
    vectors = load_vectors("v1")  # verifies hashes and its on-disk schema (suite_version "v1")
    assert sum(len(doc["cases"]) for doc in vectors.files.values()) == manifest["total_cases"] == 317
    with pytest.raises(SchemaError):
        validate(manifest)  # the current schema names v2


def _texts(directory: Path) -> dict[str, str]:
    return {p.name: p.read_text(encoding="utf-8") for p in directory.glob("*.json")
            if p.name != "manifest.json"}


def test_v2_is_frozen_and_readable():
    """Its files keep the hashes of its manifest, validate against its own schema, and load."""
    manifest = json.loads((V2 / "manifest.json").read_text())
    assert manifest["suite_version"] == "v2"
    assert {p.name for p in V2.glob("*.json")} == {*manifest["files"], "manifest.json"}
    for name, meta in manifest["files"].items():
        assert hashlib.sha256((V2 / name).read_bytes()).hexdigest() == meta["sha256"], name
    vectors = load_vectors("v2")
    assert sum(len(doc["cases"]) for doc in vectors.files.values()) == manifest["total_cases"] == 328
    with pytest.raises(SchemaError):
        validate(manifest)  # the current schema names v3


def test_v3_equals_v2_except_the_changelog():
    """Every file of v2 is in v3 byte for byte; v3 adds the whole-update functions, and its schema
    names v3 and the pipeline layer."""
    v2, v3 = _texts(V2), {n: t for n, t in _committed().items() if n != "manifest.json"}
    assert set(v3) == set(v2) | V3_ADDED
    assert {n for n in v2 if v2[n] != v3[n]} == V3_CHANGED
    old, new = json.loads(v2["schema.json"]), json.loads(v3["schema.json"])
    assert new["$defs"]["case_file"]["properties"]["layer"]["enum"] == ["core", "tabular", "pipeline"]
    assert new["$defs"]["manifest"]["properties"]["suite_version"] == {"const": "v3"}
    for key in ("value", "tolerance", "case"):
        assert old["$defs"][key] == new["$defs"][key], key


def test_v2_equals_v1_except_the_changelog():
    """Every file of v1 is in v2 byte for byte, except Problem (11)'s, where only the tolerances
    changed (ids, inputs and expected values equal), and the schema, which names v2."""
    v1, v2 = _texts(V1), _texts(V2)
    assert set(v2) == set(v1) | V2_ADDED
    assert {n for n in v1 if v1[n] != v2[n]} == V2_CHANGED
    old, new = (json.loads(v["tabular.problem_11_value.json"])["cases"] for v in (v1, v2))
    assert [c["id"] for c in old] == [c["id"] for c in new]
    for a, b in zip(old, new, strict=True):
        assert a["inputs"] == b["inputs"] and a["expected"] == b["expected"], a["id"]
        value = abs(decode(b["expected"]["out"]))
        t1, t2 = a["tolerance"]["float64"], b["tolerance"]["float64"]
        assert t2["rtol"] == 0 and t2["atol"] < t1["atol"] + t1["rtol"] * value, a["id"]  # tighter


def test_fpo_ref_passes_v1_problem_11():
    """The one case file of v1 that v2 changed: fpo-ref still passes it (a port pinned to v1 too)."""
    (res,) = run_cases(load_adapter("fpo_ref"), load_vectors("v1"), ["problem_11_value"])
    assert res.status == "pass" and len(res.cases) == 14

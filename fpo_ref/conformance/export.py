"""Writing the vectors: one case file per protocol function, the schema and the manifest.

``python -m fpo_ref.conformance export [DIR]`` (default ``fpo_ref/conformance/vectors/v3``, the
current suite version; ``v1`` and ``v2`` are frozen and no longer generated) rebuilds every file
from the exact computations; the output depends only on the code (fixed seeds, sorted keys,
round-trip floats, Decimal for irrational values), so a regenerated tree equals the committed one
byte for byte unless the suite or fpo-ref's conventions changed. The manifest records the
schema and suite versions, the fpo-ref version and commit, the command, and a sha256 per file.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

from fpo_ref import __version__
from fpo_ref.conformance.cases_core import CORE_BUILDERS
from fpo_ref.conformance.cases_pipeline import PIPELINE_BUILDERS
from fpo_ref.conformance.cases_tabular import TABULAR_BUILDERS
from fpo_ref.conformance.checker import SUITE_VERSION, VECTORS_ROOT
from fpo_ref.conformance.encoding import dumps
from fpo_ref.conformance.protocol import PROTOCOL
from fpo_ref.conformance.schema import SCHEMA, validate

__all__ = ["GROUPS", "SCHEMA_VERSION", "SUITE_VERSION", "build_files", "export"]

SCHEMA_VERSION = "1"
#: The protocol functions that have case files, in protocol order.
BUILDERS = {**CORE_BUILDERS, **TABULAR_BUILDERS, **PIPELINE_BUILDERS}
GROUPS = tuple(fn.name for fn in PROTOCOL if fn.name in BUILDERS)
_REPO = Path(__file__).resolve().parents[2]


def _case_file(name: str) -> dict:
    fn = next(f for f in PROTOCOL if f.name == name)
    builder = BUILDERS[name]
    cases = builder()
    ids = [c["id"] for c in cases]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{name}: duplicate case ids {sorted({i for i in ids if ids.count(i) > 1})}")
    doc = {
        "kind": "cases",
        "schema_version": SCHEMA_VERSION,
        "function": fn.name,
        "layer": fn.layer,
        "signature": [{"name": p, "kind": k} for p, k in fn.params],
        "outputs": [{"name": o, "kind": k} for o, k in fn.outputs],
        "paper": fn.paper,
        "returns": fn.returns,
        "cases": cases,
    }
    validate(doc)
    return doc


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=_REPO, capture_output=True, text=True, timeout=30,
                             check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def build_files() -> dict[str, str]:
    """File name -> text of every case file and of the schema (not the manifest)."""
    files = {f"{fn.layer}.{name}.json": dumps(_case_file(name))
             for name in GROUPS for fn in PROTOCOL if fn.name == name}
    files["schema.json"] = dumps(SCHEMA)
    return files


def manifest_for(files: dict[str, str], command: str) -> dict:
    """The manifest of ``files`` (their sha256, case counts) and of the current source tree."""
    entries = {}
    total = 0
    for name, text in sorted(files.items()):
        entry: dict = {"sha256": hashlib.sha256(text.encode("utf-8")).hexdigest()}
        if name == "schema.json":
            entry["kind"] = "schema"
        else:
            doc = json.loads(text)
            function, n_cases = doc["function"], len(doc["cases"])
            entry.update(kind="cases", function=function, cases=n_cases)
            total += n_cases
        entries[name] = entry
    # Whether the code that determines the vectors differs from the recorded commit (the vectors
    # themselves excluded: they are being written).
    vectors = VECTORS_ROOT.relative_to(_REPO).as_posix()
    status = _git("status", "--porcelain", "--", "fpo_ref/core", "fpo_ref/tabular", "fpo_ref/conformance",
                  f":(exclude){vectors}")
    manifest = {
        "kind": "manifest",
        "schema_version": SCHEMA_VERSION,
        "suite_version": SUITE_VERSION,
        "fpo_ref_version": __version__,
        "fpo_ref_commit": _git("rev-parse", "HEAD") or "unknown",
        "generated_by": command,
        "files": entries,
        "total_cases": total,
    }
    if status is not None:
        manifest["source_modified_since_commit"] = bool(status)
    validate(manifest)
    return manifest


COMMAND = f"python -m fpo_ref.conformance export fpo_ref/conformance/vectors/{SUITE_VERSION}"


def export(directory: Path | str, command: str = COMMAND) -> dict:
    """Write every file into ``directory`` (created if needed); return the manifest."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    files = build_files()
    for name, text in files.items():
        (directory / name).write_text(text, encoding="utf-8")
    manifest = manifest_for(files, command)
    (directory / "manifest.json").write_text(dumps(manifest), encoding="utf-8")
    return manifest

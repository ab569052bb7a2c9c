"""Every repository path that a tracked text file names exists, and none names a place outside it.

Scanned: the tracked Markdown, Python, shell, TOML, YAML and Makefile text, except run logs, the
carried runs' files (``results/*/resume/``, ``results/*/data/``) and generated ``.txt`` outputs
(which quote paths as they were when written). A path is a word that starts with one of the
repository's top-level folders (``docs/``, ``results/``, ``tools/``, ...); patterns (``*``, ``<...>``,
``{...}``) are not paths. The folders that commands create when they run are listed in
:data:`CREATED_BY_COMMANDS`, each with the command.
"""

from __future__ import annotations

import functools
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOP = ("docs", "results", "tools", "benchmarks", "fpo_ref", "tests", "proofs_check", "conformance")
PATH = re.compile(r"(?<![\w./-])((?:" + "|".join(TOP) + r")/[A-Za-z0-9_./-]*[A-Za-z0-9_/])")
#: Paths that a documented command creates (not in a fresh clone): path -> the command.
CREATED_BY_COMMANDS = {
    "results/ablation_hopper_500k/runs": "the sweep of results/ablation_hopper_500k/README.md",
    "results/grid_500k/runs": "the sweep of results/grid_500k/README.md",
    "results/ablation_pointcircle1_6M/data": "results/full_budget/carry.sh save (complete runs)",
    "results/ablation_pointcircle1_6M/resume": "results/full_budget/carry.sh save (unfinished runs)",
    # carry.sh's own stores: a clean clone has none once every run carried there is complete
    "results/full_budget/resume": "results/full_budget/carry.sh save (unfinished runs)",
    "results/table2/resume": "results/full_budget/carry.sh save (unfinished runs)",
    "results/table2/data": "results/full_budget/carry.sh save (complete runs)",
}
TEXT = re.compile(r"(\.(md|py|sh|toml|cfg|yml|yaml)|Makefile)$")
SKIPPED = re.compile(r"(^|/)(resume|data)/|\.log(\.|$)")
#: Absolute paths of this machine or of a neighbouring checkout that must not appear.
OUTSIDE = re.compile(r"(?<![\w.])(/work/|/root/|\.\./shared/|shared/notes/|shared/tools/)")


def _tracked_text() -> list[Path]:
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True)
    return [ROOT / f for f in out.stdout.split() if TEXT.search(f) and not SKIPPED.search(f)]


@functools.cache
def _tracked_paths() -> frozenset[str]:
    """Every tracked file and every folder above one: what a clean clone has (git keeps no empty
    folders, so a folder that exists here only because it is empty does not count)."""
    out = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True, text=True, check=True)
    paths = set()
    for f in out.stdout.split():
        parts = f.split("/")
        paths.update("/".join(parts[:i]) for i in range(1, len(parts) + 1))
    return frozenset(paths)


def _exists(path: str) -> bool:
    if path.rstrip("/") in _tracked_paths():
        return True
    # ``module.attribute`` of a Python file (``fpo_ref/analysis/probes.fresh_epoch``)
    head, _, _ = path.rpartition(".")
    return bool(head) and f"{head}.py" in _tracked_paths()


def test_every_named_repository_path_exists():
    missing = {}
    for file in _tracked_text():
        if file.name == Path(__file__).name:
            continue
        for m in PATH.finditer(file.read_text(encoding="utf-8", errors="replace")):
            path = m.group(1).rstrip(".")
            if any(c in path for c in "*<>{}") or path.rstrip("/") in CREATED_BY_COMMANDS:
                continue
            if not _exists(path):
                missing.setdefault(path, []).append(str(file.relative_to(ROOT)))
    assert not missing, "named but not in the repository:\n" + "\n".join(
        f"  {p}  (in {', '.join(sorted(set(fs)))})" for p, fs in sorted(missing.items()))


@pytest.mark.parametrize("name", sorted(CREATED_BY_COMMANDS))
def test_created_paths_are_not_committed_under_another_name(name):
    """A path of the allow-list that exists now must be a folder (what its command makes)."""
    path = ROOT / name
    assert not path.exists() or path.is_dir()


def test_no_tracked_text_names_a_place_outside_the_repository():
    """No absolute path of a machine and no file beside the checkout: a clone is all a user has."""
    found = []
    for file in _tracked_text():
        if file.name == Path(__file__).name:
            continue
        for n, line in enumerate(file.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if OUTSIDE.search(line):
                found.append(f"  {file.relative_to(ROOT)}:{n}: {line.strip()[:120]}")
    assert not found, "names a place outside the repository:\n" + "\n".join(found)


def _absolute_strings(obj) -> list[str]:
    if isinstance(obj, dict):
        return [s for v in obj.values() for s in _absolute_strings(v)]
    if isinstance(obj, list):
        return [s for v in obj for s in _absolute_strings(v)]
    return [obj] if isinstance(obj, str) and obj.startswith("/") else []


def test_committed_run_records_name_no_machine_path():
    """The JSON records of complete runs (config.json, evaluation.json, provenance.json, OmniSafe's
    configs) hold no absolute path: ``run.run_dir`` is ``<env>/<run>``, relative to the sweep folder
    (``carry.sh save`` writes it so). Runs still training (``resume/``) keep theirs until they finish."""
    import json

    out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "results"], capture_output=True, text=True,
                         check=True)
    found = {}
    for f in out.stdout.split():
        if f.endswith(".json") and "/resume/" not in f:
            paths = _absolute_strings(json.loads((ROOT / f).read_text(encoding="utf-8")))
            if paths:
                found[f] = paths
    assert not found, "absolute paths in committed run records:\n" + "\n".join(
        f"  {f}: {', '.join(p)}" for f, p in sorted(found.items()))

"""The checker works from an installed wheel: the vectors are package data, ``--random`` needs only
the package and Hypothesis (the ``conformance`` extra).

The wheel is built from a copy of the files the build reads (``pyproject.toml``, ``README.md``,
``LICENSE``, ``fpo_ref/``), so the build leaves nothing in the checkout; it needs setuptools and
wheel in the running interpreter (``--no-build-isolation``: no index is contacted).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from fpo_ref.conformance.checker import SUITE_VERSIONS, VECTORS_ROOT

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    pytest.importorskip("setuptools")
    pytest.importorskip("wheel")
    src = tmp_path_factory.mktemp("src")
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy2(REPO / name, src / name)
    shutil.copytree(REPO / "fpo_ref", src / "fpo_ref", ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps",
                           "--no-build-isolation", "-w", str(out), "-q"], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    (whl,) = out.glob("fpo_ref-*.whl")
    return whl


def test_the_wheel_ships_every_vector_file_and_the_strategies(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for version in SUITE_VERSIONS:
        manifest = json.loads((VECTORS_ROOT / version / "manifest.json").read_text())
        expected = {f"fpo_ref/conformance/vectors/{version}/{name}"
                    for name in [*manifest["files"], "manifest.json"]}
        assert expected <= names, sorted(expected - names)
    assert "fpo_ref/conformance/strategies.py" in names
    assert not any(n.startswith(("proofs_check/", "tests/", "conformance/")) for n in names)


def test_the_wheel_declares_the_conformance_extra(wheel):
    zf = zipfile.ZipFile(wheel)
    (meta,) = [n for n in zf.namelist() if n.endswith(".dist-info/METADATA")]
    lines = zf.read(meta).decode().splitlines()
    assert "Provides-Extra: conformance" in lines
    assert any(line.startswith("Requires-Dist: hypothesis") and 'extra == "conformance"' in line
               for line in lines)


def test_the_installed_wheel_checks_fpo_ref_with_random_cases(wheel, tmp_path):
    """The wheel installed into a folder of its own (its dependencies are this interpreter's) and
    run from outside the source tree: ``DEFAULT_VECTORS`` lies inside the installed package,
    ``proofs_check`` is not importable, and ``check fpo_ref --random`` passes."""
    target = tmp_path / "site"

    def run(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, *args], cwd=tmp_path, capture_output=True, text=True,
                              timeout=timeout, env={**os.environ, "PYTHONPATH": str(target)})

    proc = run("-m", "pip", "install", "--no-deps", "--no-index", "-q", "--target", str(target), str(wheel))
    assert proc.returncode == 0, proc.stderr
    where = run("-c", "import fpo_ref.conformance.checker as c; print(c.DEFAULT_VECTORS)")
    assert where.returncode == 0, where.stderr
    assert Path(where.stdout.strip()) == target / "fpo_ref" / "conformance" / "vectors" / "v3"
    assert run("-c", "import proofs_check").returncode != 0
    proc = run("-m", "fpo_ref.conformance", "check", "fpo_ref", "--random", "2", "--seed", "1", "--only",
               "cdf,problem_11_value,problem_11_data_value")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "suite v3" in proc.stdout and "problem_11_data_value (random)" in proc.stdout

"""``make setup``'s choice of where torch comes from (``tools/torch_index.py``), on local fake indexes.

Nothing is installed: the script is run against an unreachable URL, an empty one, ``file://`` and
``http://127.0.0.1`` indexes with and without a torch page; then ``pip install --dry-run`` resolves
the pin of ``constraints.txt`` between a fake default index (the plain version, as PyPI has it) and
a fake CPU index (``+cpu``) given by the script's output, to show that pip takes the CPU build when
the index answers and the default one when it does not.
"""

from __future__ import annotations

import functools
import json
import os
import re
import socket
import subprocess
import sys
import threading
import zipfile
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "torch_index.py"
#: Seconds a script or pip run may take: a bound on a hang (the script waits at most its own
#: TIMEOUT_S for an index), not a speed check.
RUN_TIMEOUT_S = 120


def _pinned_torch() -> str:
    text = (ROOT / "constraints.txt").read_text(encoding="utf-8")
    return re.search(r"^torch==(\S+)$", text, re.MULTILINE)[1]


def _choose(url: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "TORCH_INDEX_URL"}
    if url is not None:
        env["TORCH_INDEX_URL"] = url
    return subprocess.run([sys.executable, str(SCRIPT)], env=env, capture_output=True, text=True,
                          timeout=RUN_TIMEOUT_S, stdin=subprocess.DEVNULL)


def _closed_port() -> int:
    with socket.socket() as s:  # bound and closed again: nothing listens there
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wheel(folder: Path, version: str) -> Path:
    """A wheel named torch of ``version`` holding only its metadata (pip reads nothing else here)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"torch-{version}-py3-none-any.whl"
    info = f"torch-{version}.dist-info"
    with zipfile.ZipFile(path, "w") as whl:
        whl.writestr("torch/__init__.py", "")
        whl.writestr(f"{info}/METADATA", f"Metadata-Version: 2.1\nName: torch\nVersion: {version}\n")
        whl.writestr(f"{info}/WHEEL", "Wheel-Version: 1.0\nGenerator: test\nRoot-Is-Purelib: true\n"
                                       "Tag: py3-none-any\n")
        whl.writestr(f"{info}/RECORD", "")
    return path


def _index(root: Path, version: str) -> Path:
    """A PEP 503 index at ``root`` whose torch page lists one wheel of ``version``."""
    page = root / "torch"
    wheel = _wheel(page, version)
    (page / "index.html").write_text(f'<html><body><a href="{wheel.name}">{wheel.name}</a></body></html>\n',
                                     encoding="utf-8")
    return root


def _note(proc: subprocess.CompletedProcess) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("note: "), proc.stderr
    assert "several GB" in lines[0] and "CPU wheel" in lines[0]
    return lines[0]


def test_an_unreachable_index_falls_back_with_a_one_line_notice():
    url = f"http://127.0.0.1:{_closed_port()}/whl/cpu"
    proc = _choose(url)
    assert proc.returncode == 0 and proc.stdout == ""
    assert f"{url} cannot be reached" in _note(proc)


def test_an_empty_url_skips_the_index():
    proc = _choose("")
    assert proc.returncode == 0 and proc.stdout == ""
    assert "TORCH_INDEX_URL is empty" in _note(proc)


def test_a_file_index_with_a_torch_page_is_used_and_one_without_is_not(tmp_path):
    good = _index(tmp_path / "cpu", f"{_pinned_torch()}+cpu").as_uri()
    proc = _choose(good)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, f"--extra-index-url {good}\n", "")
    (tmp_path / "empty").mkdir()
    proc = _choose((tmp_path / "empty").as_uri())
    assert proc.stdout == "" and "is not a folder" in _note(proc)


@pytest.fixture
def http_index(tmp_path):
    """``http://127.0.0.1:PORT/`` serving ``tmp_path/served`` (stopped after the test)."""
    served = tmp_path / "served"
    served.mkdir()

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Quiet, directory=str(served)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield served, f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()
        thread.join(timeout=10)


def test_an_http_index_with_a_torch_page_is_used_and_a_404_is_not(http_index):
    served, base = http_index
    _index(served / "whl" / "cpu", f"{_pinned_torch()}+cpu")
    proc = _choose(f"{base}/whl/cpu")
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, f"--extra-index-url {base}/whl/cpu\n", "")
    proc = _choose(f"{base}/whl/nothing-here")
    assert proc.stdout == "" and "(HTTP 404)" in _note(proc)


@pytest.mark.parametrize("reachable", [True, False])
def test_pip_takes_the_cpu_build_exactly_when_the_index_answers(tmp_path, reachable):
    version = _pinned_torch()
    default = _index(tmp_path / "default", version)  # what PyPI offers: the plain version (CUDA on Linux)
    cpu = _index(tmp_path / "cpu", f"{version}+cpu") if reachable else tmp_path / "missing"
    chosen = _choose(cpu.as_uri())
    assert chosen.returncode == 0
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
    env["PIP_CONFIG_FILE"] = os.devnull  # no pip.conf: only the two fake indexes
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--no-deps", "--quiet",
         "--disable-pip-version-check", "--report", "-", "-c", str(ROOT / "constraints.txt"),
         "--index-url", default.as_uri(), *chosen.stdout.split(), "torch"],
        env=env, capture_output=True, text=True, timeout=RUN_TIMEOUT_S, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    [install] = json.loads(proc.stdout)["install"]
    assert install["metadata"]["version"] == (f"{version}+cpu" if reachable else version)


def test_make_setup_installs_torch_with_the_chosen_options_before_the_package():
    proc = subprocess.run(["make", "-n", "-B", "setup", "TORCH_INDEX_URL=file:///x"], cwd=ROOT,
                          capture_output=True, text=True, timeout=RUN_TIMEOUT_S, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    choose = next(i for i, line in enumerate(lines) if "tools/torch_index.py" in line)
    assert "TORCH_INDEX_URL='file:///x'" in lines[choose]
    args_file = lines[choose].split("> ", 1)[1].strip()
    torch = next(i for i, line in enumerate(lines) if f"$(cat {args_file}) torch" in line)
    package = next(i for i, line in enumerate(lines) if "-e '.[test]'" in line)
    assert choose < torch < package
    assert "-c constraints.txt" in lines[torch]

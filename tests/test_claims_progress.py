"""``python -m fpo_ref.claims`` counts the checks as pytest reports them (``claims.Progress``).

The counter is fed the output of a real ``pytest -v`` run on a small test file written here (passes,
a failure, a skip, parametrized ids with spaces and brackets, a deselected test), so a change in
pytest's line format shows up here, and its count is compared with the outcomes the file was
written to have.
"""

from __future__ import annotations

import io
import subprocess
import sys
import textwrap

from fpo_ref.claims import Progress

#: Seconds the inner pytest run may take: a bound on a hang, not a speed check.
PYTEST_TIMEOUT_S = 120

CHECKS = textwrap.dedent("""
    import pytest

    def test_passes():
        pass

    def test_fails():
        assert "PASSED" == "ERROR"

    @pytest.mark.skip(reason="PASSED in the reason")
    def test_skipped():
        pass

    @pytest.mark.parametrize("case", ["a b", "c]d", "e::f"])
    def test_cases(case):
        pass

    def test_left_out():
        pass
""")
#: The outcomes of the selected tests, in file order.
EXPECTED = ["passed", "failed", "skipped", "passed", "passed", "passed"]


def _pytest_lines(tmp_path) -> list[str]:
    (tmp_path / "test_checks.py").write_text(CHECKS, encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-v", "-ra", "-p", "no:cacheprovider",
                           "test_checks.py", "-k", "not left_out"], cwd=tmp_path, capture_output=True,
                          text=True, timeout=PYTEST_TIMEOUT_S, stdin=subprocess.DEVNULL)
    assert proc.returncode == 1, proc.stdout  # one failure
    return proc.stdout.splitlines(keepends=True)


def test_the_count_follows_a_real_pytest_run(tmp_path):
    out = io.StringIO()
    clock = iter(float(t) for t in range(100)).__next__
    progress = Progress(out, tty=False, clock=clock)
    for line in _pytest_lines(tmp_path):
        progress.feed(line)
    progress.close()
    lines = out.getvalue().splitlines()
    assert (progress.total, progress.done, progress.failed) == (6, 6, 1)
    assert [line.split()[0] for line in lines] == [f"[{k}/6]" for k in range(1, 7)]
    assert [line.rsplit(" (elapsed", 1)[0].split()[-1] for line in lines] == EXPECTED
    assert "test_checks.py::test_cases[a b] passed" in lines[3]
    assert lines[-1].endswith("(elapsed 0:06)")


def test_on_a_terminal_one_line_is_rewritten():
    out = io.StringIO()
    progress = Progress(out, tty=True, clock=iter([0.0, 1.0, 2.0]).__next__)
    for line in ["collecting ... collected 2 items", "p.py::a PASSED [ 50%]", "p.py::b FAILED [100%]"]:
        progress.feed(line)
    progress.close()
    text = out.getvalue()
    assert text.count("\r") == 2 and text.endswith("\n") and text.count("\n") == 1
    assert "[2/2] p.py::b failed (elapsed 0:02)" in text.rsplit("\r", 1)[1]

"""Print the table of the paper's claims as checked by ``proofs_check``.

    python -m fpo_ref.claims                 # the deterministic ci profile
    python -m fpo_ref.claims --profile explore
    python -m fpo_ref.claims -k theorem2     # a subset (pytest -k expression)

Runs ``pytest proofs_check`` (from the source checkout) with the claims ledger switched on, printing
a running count of the checks done to stderr while it works (a few minutes with the ci profile), then
prints one row per claim: how many cases were checked, the worst slack (for an inequality
``lhs <= rhs`` the smallest ``rhs - lhs``, negative when violated; for an equality the largest
``|a - b|``), and the verdict. A claim that fails in some cases is a finding; its write-up is in
``docs/findings.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO


def _checkout_root() -> Path:
    root = Path(__file__).resolve().parent.parent
    if not (root / "proofs_check").is_dir():
        raise SystemExit(
            "error: proofs_check/ not found next to the fpo_ref package; run this from a source "
            "checkout installed with `pip install -e .`"
        )
    return root


#: ``pytest -v`` lines: the count of selected tests, and one result line per test.
_COLLECTED = re.compile(r"\bcollected (\d+) items?(?: / (\d+) deselected)?")
_RESULT = re.compile(r"^(?P<test>[^\s:]+::.+?) (?P<outcome>PASSED|FAILED|ERROR|SKIPPED|XFAIL|XPASS)"
                     r"(?: \(.*\))?(?: +\[ *\d+%\])?$")  # SKIPPED (reason), XFAIL (reason)


class Progress:
    """The running count of a ``pytest -v`` run, fed its output line by line.

    After each test it prints ``[k/n] test outcome (elapsed m:ss)``: on a terminal as one line that
    is rewritten, otherwise as a line per test. ``n`` comes from pytest's ``collected N items`` line
    (less the deselected); ``?`` until then.

    >>> import io
    >>> buf = io.StringIO()
    >>> p = Progress(buf, tty=False, clock=iter([0.0, 75.0]).__next__)
    >>> lines = ["collecting ... collected 3 items / 1 deselected / 2 selected", "a.py::t1 PASSED  [ 50%]"]
    >>> for line in [*lines, "", "1 passed, 1 deselected in 75.0s"]:
    ...     p.feed(line)
    >>> print(buf.getvalue(), end="")
    [1/2] a.py::t1 passed (elapsed 1:15)
    >>> (p.done, p.total, p.failed)
    (1, 2, 0)
    """

    def __init__(self, out: TextIO, tty: bool | None = None, clock: Callable[[], float] = time.monotonic):
        self.out, self.clock = out, clock
        self.tty = out.isatty() if tty is None else tty
        self.start = clock()
        self.total: int | None = None
        self.done = self.failed = 0

    def feed(self, line: str) -> None:
        line = line.rstrip("\n")
        if self.total is None and (m := _COLLECTED.search(line)) is not None:
            self.total = int(m[1]) - int(m[2] or 0)
        elif (m := _RESULT.match(line)) is not None:
            self.done += 1
            self.failed += m["outcome"] in ("FAILED", "ERROR")
            seconds = round(self.clock() - self.start)
            text = (f"[{self.done}/{'?' if self.total is None else self.total}] {m['test']} "
                    f"{m['outcome'].lower()} (elapsed {seconds // 60}:{seconds % 60:02d})")
            if self.tty:
                print(f"\r\x1b[K{text}", end="", file=self.out, flush=True)
            else:
                print(text, file=self.out, flush=True)

    def close(self) -> None:
        if self.tty and self.done:
            print(file=self.out, flush=True)


def format_table(ledger: dict[str, dict]) -> str:
    """Render the ledger (claim -> {kind, cases, violations, worst}) as a Markdown table."""
    rows = ["| claim | cases | worst slack / error | verdict |", "|---|---:|---:|---|"]
    for claim, st in sorted(ledger.items()):
        label = "slack" if st["kind"] == "le" else "error"
        worst = f"{label} {st['worst']:.3e}"
        if st["violations"]:
            verdict = f"FAILS in {st['violations']} of {st['cases']} cases"
        else:
            verdict = "holds"
        label_md = claim.replace("|", "\\|")  # a bare | would split the Markdown cell
        rows.append(f"| {label_md} | {st['cases']} | {worst} | {verdict} |")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fpo_ref.claims", description=__doc__.split("\n")[0])
    p.add_argument("--profile", choices=["ci", "explore"], default="ci", help="Hypothesis profile")
    p.add_argument("-k", dest="select", default=None, help="pytest -k expression to select checks")
    p.add_argument("--json", type=Path, default=None, help="also write the ledger as JSON here")
    args = p.parse_args(argv)
    root = _checkout_root()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ledger.json"
        env = dict(os.environ, FPO_CLAIMS_LEDGER=str(path), FPO_HYPOTHESIS_PROFILE=args.profile)
        env["PYTHONUNBUFFERED"] = "1"  # pytest's result lines arrive as each check ends
        cmd = [sys.executable, "-m", "pytest", "proofs_check", "-v", "-p", "no:cacheprovider"]
        if args.select:
            cmd += ["-k", args.select]
        print("running:", " ".join(cmd), flush=True)
        progress = Progress(sys.stderr)
        lines = []
        with subprocess.Popen(cmd, cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, stdin=subprocess.DEVNULL) as proc:
            assert proc.stdout is not None
            for line in proc.stdout:
                lines.append(line)
                progress.feed(line)
        progress.close()
        output = "".join(lines).strip()
        print("pytest:", output.splitlines()[-1] if output else "(no output)")
        if not path.exists():
            print(output[-8000:], file=sys.stderr)
            print("error: the checks did not write a ledger", file=sys.stderr)
            return 1
        ledger = json.loads(path.read_text(encoding="utf-8"))
    if args.json:
        args.json.write_text(json.dumps(ledger, indent=1), encoding="utf-8")
    print(format_table(ledger))
    return 0 if proc.returncode == 0 else proc.returncode


if __name__ == "__main__":
    raise SystemExit(main())

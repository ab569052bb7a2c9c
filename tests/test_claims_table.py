"""docs/claims.md's generated table is what ``python -m fpo_ref.claims --write docs/claims.md`` writes.

The fast tests check the block's frame (the two comment lines, the claim count against the table's
rows) and the writer on a file of their own; the slow one runs the claims (about 2.5 minutes) and
compares the block it writes with the committed one.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fpo_ref import claims

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "claims.md"
#: Seconds the claims run may take under the slow marker: a bound on a hang, not a speed check
#: (about 150 s on a 2-core machine when written).
CLAIMS_TIMEOUT_S = 1200


def _block(text: str) -> str:
    return text.split(claims.BEGIN, 1)[1].split(claims.END, 1)[0]


def test_the_block_counts_its_rows_and_names_no_timing():
    block = _block(DOC.read_text(encoding="utf-8"))
    rows = [line for line in block.splitlines() if line.startswith("| ") and not line.startswith("| claim |")]
    count = re.search(r"^(\d+) claims \(", block.strip())
    assert count is not None and int(count[1]) == len(rows)
    assert len({r.split(" | ")[0] for r in rows}) == len(rows)  # one row per claim
    assert "passed" not in block and "xfailed" not in block  # no pytest summary line


def test_replace_generated_keeps_the_hand_written_text():
    ledger = {"Lemma 1 (a | b)": {"kind": "le", "cases": 3, "violations": 0, "worst": 0.5},
              "Lemma 2": {"kind": "eq", "cases": 2, "violations": 1, "worst": 1e-3}}
    text = f"# head\n\nprose\n\n{claims.BEGIN}\n\nold\n\n{claims.END}\n\n## after\n"
    out = claims.replace_generated(text, claims.generated_block(ledger))
    assert out.startswith("# head\n\nprose\n\n" + claims.BEGIN)
    assert out.endswith(claims.END + "\n\n## after\n")
    assert "| Lemma 1 (a \\| b) | 3 | slack 5.000e-01 | holds |" in out
    assert "| Lemma 2 | 2 | error 1.000e-03 | FAILS in 1 of 2 cases |" in out
    assert _block(out).strip().startswith("2 claims (")
    with pytest.raises(ValueError, match="once"):
        claims.replace_generated("no markers", "x")


@pytest.mark.slow
def test_the_committed_table_is_fresh(tmp_path):
    copy = tmp_path / "claims.md"
    shutil.copyfile(DOC, copy)
    subprocess.run([sys.executable, "-m", "fpo_ref.claims", "--write", str(copy)], cwd=ROOT, check=False,
                   capture_output=True, text=True, timeout=CLAIMS_TIMEOUT_S)
    assert copy.read_text(encoding="utf-8") == DOC.read_text(encoding="utf-8"), (
        "docs/claims.md is stale: run python -m fpo_ref.claims --write docs/claims.md")

"""The claims ledger: every check records its claim, its slack, and whether it held.

Checks call :func:`check_le` (an inequality ``lhs <= rhs``) or :func:`check_close` (an equality
``a == b`` within a tolerance). Both record the case in the ledger and then assert, so a failing
case is recorded before the test fails. ``python -m fpo_ref.claims`` runs ``proofs_check`` and
prints, per claim, the number of cases checked, the worst slack (for inequalities the smallest
``rhs - lhs``; for equalities the largest ``|a - b|``) and the verdict.

Claim ids are short and cite the paper: ``"Lemma 6"``, ``"Theorem 2 (upper bound)"``,
``"Eq. (12b)"``, ``"A.3: TV term outside the region"``.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

__all__ = ["LEDGER", "check_close", "check_le", "dump"]


@dataclass
class ClaimStats:
    kind: str  # "le" or "eq"
    cases: int = 0
    violations: int = 0
    worst: float = field(default=float("nan"))

    def add(self, value: float, ok: bool) -> None:
        self.cases += 1
        self.violations += 0 if ok else 1
        if np.isnan(self.worst):
            self.worst = value
        elif self.kind == "le":
            self.worst = min(self.worst, value)
        else:
            self.worst = max(self.worst, value)


LEDGER: dict[str, ClaimStats] = defaultdict(lambda: ClaimStats("le"))


def _stats(claim: str, kind: str) -> ClaimStats:
    if claim not in LEDGER:
        LEDGER[claim] = ClaimStats(kind)
    return LEDGER[claim]


def check_le(claim: str, lhs, rhs, tol: float, what: str = "") -> None:
    """Record and assert ``lhs <= rhs + tol`` (elementwise for arrays; slack = min(rhs - lhs))."""
    lhs, rhs = np.asarray(lhs, dtype=float), np.asarray(rhs, dtype=float)
    diff = rhs - lhs
    slack = float(np.min(diff)) if diff.size else float("inf")
    ok = bool(np.all(lhs <= rhs + tol))
    _stats(claim, "le").add(slack, ok)
    assert ok, f"{claim}{': ' + what if what else ''}: lhs exceeds rhs by {-slack!r} (tol {tol!r})"


def check_close(claim: str, a, b, tol: float, what: str = "") -> None:
    """Record and assert ``|a - b| <= tol`` (elementwise; the recorded error is max |a - b|)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    diff = np.abs(a - b)
    err = float(np.max(diff)) if diff.size else 0.0
    ok = bool(err <= tol)
    _stats(claim, "eq").add(err, ok)
    assert ok, f"{claim}{': ' + what if what else ''}: |a - b| = {err!r} exceeds tol {tol!r}"


def dump(path: str | None = None) -> None:
    """Write the ledger as JSON to ``path`` (default ``$FPO_CLAIMS_LEDGER``), if set."""
    path = path or os.environ.get("FPO_CLAIMS_LEDGER")
    if not path:
        return
    data = {k: vars(v) for k, v in sorted(LEDGER.items())}
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=1)

"""Print the table of the paper's claims as checked by ``proofs_check``.

    python -m fpo_ref.claims                 # the deterministic ci profile
    python -m fpo_ref.claims --profile explore
    python -m fpo_ref.claims -k theorem2     # a subset (pytest -k expression)

Runs ``pytest proofs_check`` (from the source checkout) with the claims ledger switched on, then
prints one row per claim: how many cases were checked, the worst slack (for an inequality
``lhs <= rhs`` the smallest ``rhs - lhs``, negative when violated; for an equality the largest
``|a - b|``), and the verdict. A claim that fails in some cases is a finding; its write-up is in
``docs/findings.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def _checkout_root() -> Path:
    root = Path(__file__).resolve().parent.parent
    if not (root / "proofs_check").is_dir():
        raise SystemExit(
            "error: proofs_check/ not found next to the fpo_ref package; run this from a source "
            "checkout installed with `pip install -e .`"
        )
    return root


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
        cmd = [sys.executable, "-m", "pytest", "proofs_check", "-q", "-p", "no:cacheprovider"]
        if args.select:
            cmd += ["-k", args.select]
        print("running:", " ".join(cmd), flush=True)
        proc = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True)
        tail = proc.stdout.strip().splitlines()[-1:] if proc.stdout.strip() else []
        print("pytest:", tail[0] if tail else "(no output)")
        if not path.exists():
            print(proc.stdout[-4000:], proc.stderr[-4000:], sep="\n", file=sys.stderr)
            print("error: the checks did not write a ledger", file=sys.stderr)
            return 1
        ledger = json.loads(path.read_text(encoding="utf-8"))
    if args.json:
        args.json.write_text(json.dumps(ledger, indent=1), encoding="utf-8")
    print(format_table(ledger))
    return 0 if proc.returncode == 0 else proc.returncode


if __name__ == "__main__":
    raise SystemExit(main())

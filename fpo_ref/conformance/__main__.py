"""Command line: ``python -m fpo_ref.conformance export [DIR]`` and ``... check ADAPTER``.

Exit codes of ``check``: 0 when every case of every provided function passes, 1 when any case
fails, 2 when the adapter (or the vectors) cannot be used at all.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from fpo_ref.conformance.checker import (
    DEFAULT_VECTORS,
    SUITE_VERSION,
    SUITE_VERSIONS,
    AdapterError,
    FunctionResult,
    VectorsError,
    check,
    run_case,
)
from fpo_ref.conformance.export import COMMAND
from fpo_ref.conformance.protocol import PROTOCOL

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m fpo_ref.conformance",
                                description="fpo-ref's conformance suite for FPO implementations "
                                            "(docs/conformance.md).")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="write the vectors (case files, schema, manifest)")
    e.add_argument("directory", nargs="?", default=str(DEFAULT_VECTORS),
                   help=f"output directory (default: the package's vectors/{SUITE_VERSION})")
    c = sub.add_parser("check", help="check an implementation against the vectors")
    c.add_argument("adapter", nargs="?", help="fpo_ref (the built-in adapter), package.module:object or "
                   "path/to/file.py:object")
    c.add_argument("--json", action="store_true", help="print a JSON report instead of the table")
    c.add_argument("--random", type=int, default=0, metavar="N",
                   help="also check N fresh random cases per function against fpo-ref")
    c.add_argument("--seed", type=int, default=None, help="seed of --random (default: drawn and printed)")
    c.add_argument("--float32", action="store_true",
                   help="pass float32 arrays to the core functions and use the float32 tolerances")
    c.add_argument("--pipeline", action="store_true",
                   help="check only the whole-update functions (one FPO epoch, suite v3 on), with a table "
                        "per output; an adapter may provide any subset of their outputs")
    c.add_argument("--only", default=None, metavar="F1,F2", help="check only these protocol functions")
    c.add_argument("--vectors", default=SUITE_VERSION, metavar="DIR|VERSION",
                   help=f"a vector directory, or a suite version that ships with fpo-ref "
                        f"({', '.join(SUITE_VERSIONS)}; default: %(default)s)")
    c.add_argument("--results", default=None, metavar="FILE",
                   help="compare precomputed outputs from FILE (case id -> outputs) instead of an adapter")
    return p


def _random(report, adapter_spec: str | None, n: int, seed: int | None, functions, float32: bool) -> None:
    from fpo_ref.conformance.checker import load_adapter, provides
    from fpo_ref.conformance.randomized import random_cases, strategies_available

    why = strategies_available()
    if why:
        raise AdapterError(why)
    if seed is None:
        seed = int.from_bytes(os.urandom(4), "little")
    adapter = load_adapter(adapter_spec)
    report.seed, report.n_random = seed, n
    for fn in PROTOCOL:
        if functions and fn.name not in functions:
            continue
        res = FunctionResult(fn.name, fn.layer, provides(adapter, fn), source="random")
        if not res.provided:
            continue
        cases, _ = random_cases(fn, n, seed)
        if not cases:
            continue
        res.cases = [run_case(adapter, fn, case, float32) for case in cases]
        report.results.append(res)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "export":
        from fpo_ref.conformance.export import export

        directory = Path(args.directory)
        manifest = export(directory, COMMAND)
        print(f"wrote {len(manifest['files'])} files and manifest.json to {directory}: "
              f"{manifest['total_cases']} cases")
        return 0
    functions = [f.strip() for f in args.only.split(",")] if args.only else None
    try:
        if args.random and args.results:
            raise AdapterError("--random needs an adapter to call; it cannot be combined with --results")
        report = check(args.adapter, args.vectors, functions, args.float32, args.results, args.pipeline)
        if args.random and not args.pipeline:
            _random(report, args.adapter, args.random, args.seed, functions, args.float32)
    except (AdapterError, VectorsError, KeyError) as exc:
        message = exc.args[0] if exc.args else str(exc)
        if args.json:
            print(json.dumps({"passed": False, "exit_code": 2, "error": message}, indent=1))
        else:
            print(f"error: {message}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(report.as_dict(), indent=1, allow_nan=False))
    else:
        print(report.text(), end="")
    return report.exit_code


if __name__ == "__main__":
    sys.exit(main())

"""Running an adapter against the vectors: loading, calling, comparing, reporting.

``check`` loads the case files named by the manifest (``fpo_ref/conformance/vectors/v3/manifest.json``
by default: the vectors are package data, so this works from an installed wheel), verifies
their sha256 and their schema, calls each protocol function the adapter provides on each of its
cases, and compares the outputs with the expected values: a case passes when every compared entry
satisfies ``|got - expected| <= atol + rtol * |expected|`` (bool outputs exactly), the output has
the expected shape, holds no NaN, and the adapter left its inputs unchanged.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import inspect
import json
import math
import sys
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fpo_ref.conformance.encoding import decode
from fpo_ref.conformance.protocol import PIPELINE, PROTOCOL, Function, by_name
from fpo_ref.conformance.schema import SchemaError, validate

__all__ = [
    "DEFAULT_VECTORS",
    "SUITE_VERSION",
    "SUITE_VERSIONS",
    "VECTORS_ROOT",
    "AdapterError",
    "CaseResult",
    "FunctionResult",
    "OutputResult",
    "Report",
    "ResultsFile",
    "VectorsError",
    "compare",
    "load_adapter",
    "load_vectors",
    "resolve_vectors",
    "run_cases",
]

#: The vectors ship inside the package (package data), one directory per suite version.
VECTORS_ROOT = Path(__file__).resolve().parent / "vectors"
#: The suite versions that ship, oldest first; all but the last are frozen (docs/conformance.md,
#: changelog).
SUITE_VERSIONS = ("v1", "v2", "v3")
#: The version that ``export`` writes and ``check`` uses by default.
SUITE_VERSION = "v3"
#: The vectors of the current suite version.
DEFAULT_VECTORS = VECTORS_ROOT / SUITE_VERSION
#: At most this many failing cases are printed per function (all are in ``--json``).
MAX_FAILURES_SHOWN = 12


class AdapterError(Exception):
    """The adapter cannot be used at all (exit code 2)."""


class VectorsError(Exception):
    """The vectors are missing, corrupt or do not match the manifest (exit code 2)."""


# ---------------------------------------------------------------------------------------------
# Vectors
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Vectors:
    directory: Path
    manifest: dict
    files: dict[str, dict]  # function name -> case file


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise VectorsError(f"{path} does not exist") from None
    except json.JSONDecodeError as exc:
        raise VectorsError(f"{path} is not valid JSON: {exc}") from None


def resolve_vectors(spec: Path | str) -> Path:
    """A vector directory: a suite version that ships (``"v1"``, ``"v2"``, ``"v3"``) unless a directory of
    that name exists here, else the path itself."""
    path = Path(spec)
    if str(spec) in SUITE_VERSIONS and not path.is_dir():
        return VECTORS_ROOT / str(spec)
    return path


def load_vectors(directory: Path | str = DEFAULT_VECTORS, verify: bool = True) -> Vectors:
    """Load the manifest and the case files it lists; with ``verify``, check sha256 and schema.

    ``directory`` is a path or a shipped suite version (``"v1"``, ``"v2"``, ``"v3"``).
    """
    directory = resolve_vectors(directory)
    manifest = _read_json(directory / "manifest.json")
    schema = _read_json(directory / "schema.json")
    if verify:
        try:
            validate(manifest, schema)
        except SchemaError as exc:
            raise VectorsError(f"{directory / 'manifest.json'}: {exc}") from None
    files: dict[str, dict] = {}
    for name, meta in sorted(manifest["files"].items()):
        path = directory / name
        raw = path.read_bytes() if path.exists() else None
        if raw is None:
            raise VectorsError(f"{path} is listed in the manifest but missing")
        if verify and hashlib.sha256(raw).hexdigest() != meta["sha256"]:
            raise VectorsError(f"{path}: sha256 differs from the manifest (edited or corrupt file)")
        if meta.get("kind") != "cases":
            continue
        doc = json.loads(raw.decode("utf-8"))
        if verify:
            try:
                validate(doc, schema)
            except SchemaError as exc:
                raise VectorsError(f"{path}: {exc}") from None
        files[doc["function"]] = doc
    return Vectors(directory, manifest, files)


# ---------------------------------------------------------------------------------------------
# Adapters
# ---------------------------------------------------------------------------------------------


class ResultsFile:
    """Precomputed outputs of another program, by case id (``check --results FILE``).

    The file is a JSON object ``{"results": {case_id: outputs}}`` (or just ``{case_id: outputs}``)
    where ``outputs`` is ``{output_name: value}`` or, for a function with the single output
    ``out``, the value itself; a value is a value object (``dtype``/``shape``/``data``) or a plain
    JSON number, bool or nested list.
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise AdapterError(f"cannot read the results file {self.path}: {exc}") from None
        results = doc.get("results", doc) if isinstance(doc, dict) else None
        if not isinstance(results, dict):
            raise AdapterError(f"{self.path}: expected a JSON object of case id -> outputs")
        self.results = results
        self.name = f"results file {self.path}"

    def provides(self, fn: Function) -> bool:
        return any(key.startswith(fn.name + "/") for key in self.results)

    def lookup(self, fn: Function, case_id: str) -> Any:
        if case_id not in self.results:
            raise LookupError(f"no result for {case_id} in {self.path}")
        out = self.results[case_id]
        if fn.single_output and not (isinstance(out, dict) and "out" in out and "dtype" not in out):
            out = {"out": out}
        if not isinstance(out, dict):
            raise ValueError(f"the result of {case_id} must be an object of outputs")
        return {k: (decode(v) if isinstance(v, dict) else v) for k, v in out.items()}


def _import_object(spec: str) -> Any:
    module_name, _, attr = spec.partition(":")
    try:
        if module_name.endswith(".py") or "/" in module_name:
            path = Path(module_name)
            if not path.exists():
                raise AdapterError(f"adapter file {path} does not exist")
            mod_spec = importlib.util.spec_from_file_location(path.stem, path)
            if mod_spec is None or mod_spec.loader is None:
                raise AdapterError(f"cannot import {path}")
            module = importlib.util.module_from_spec(mod_spec)
            sys.modules.setdefault(path.stem, module)
            mod_spec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except AdapterError:
        raise
    except Exception as exc:
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        raise AdapterError(f"cannot import the adapter module {module_name!r}: {detail}") from None
    if not attr:
        return module
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise AdapterError(f"the adapter module {module_name!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def load_adapter(spec: str) -> Any:
    """``fpo_ref`` (built-in), ``package.module:object`` or ``path/to/file.py:object``.

    Raises AdapterError when the module cannot be imported, the object does not exist, it
    provides none of the protocol functions, or one of them is not callable or does not accept
    the protocol's keyword arguments.
    """
    if spec in ("fpo_ref", "fpo-ref"):
        from fpo_ref.conformance.builtin import adapter

        return adapter
    obj = _import_object(spec)
    provided = [fn for fn in PROTOCOL if hasattr(obj, fn.name)]
    if not provided:
        raise AdapterError(f"the adapter {spec!r} provides none of the protocol functions "
                           f"({', '.join(f.name for f in PROTOCOL)}); see docs/conformance.md")
    for fn in provided:
        member = getattr(obj, fn.name)
        if not callable(member):
            raise AdapterError(f"{spec}: {fn.name} is not callable")
        try:
            sig = inspect.signature(member)
        except (TypeError, ValueError):
            continue  # builtins and C extensions: checked when called
        try:
            sig.bind(**{name: None for name in fn.param_names})
        except TypeError as exc:
            raise AdapterError(f"{spec}: {fn.name}{sig} does not accept the protocol's keyword arguments "
                               f"({', '.join(fn.param_names)}): {exc}") from None
    return obj


def provides(adapter: Any, fn: Function) -> bool:
    if isinstance(adapter, ResultsFile):
        return adapter.provides(fn)
    return callable(getattr(adapter, fn.name, None))


# ---------------------------------------------------------------------------------------------
# Comparison
# ---------------------------------------------------------------------------------------------


@dataclass
class OutputResult:
    """One output of one case: whether it passed, its worst errors and why it failed."""

    passed: bool
    abs_error: float = 0.0
    rel_error: float = 0.0
    ratio: float = 0.0
    reason: str = ""


@dataclass
class CaseResult:
    id: str
    passed: bool
    abs_error: float = 0.0
    rel_error: float = 0.0
    ratio: float = 0.0  # worst |err| / (atol + rtol |expected|)
    atol: float = 0.0
    rtol: float = 0.0
    reason: str = ""
    description: str = ""
    outputs: dict[str, OutputResult] = field(default_factory=dict)  # by output name (those provided)
    missing: list[str] = field(default_factory=list)  # outputs left out (functions with partial outputs)


def _to_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach()
    if hasattr(x, "cpu"):
        x = x.cpu()
    return np.asarray(x)


def compare(got: Any, expected: dict, tol: Mapping[str, float]) -> tuple[bool, float, float, float, str]:
    """Compare one output with its expected value object: ``(passed, abs, rel, ratio, reason)``."""
    exp = decode(expected)
    mask = np.asarray(expected["mask"], dtype=bool).reshape(exp.shape) if "mask" in expected else None
    try:
        arr = _to_numpy(got)
    except Exception as exc:
        return False, math.inf, math.inf, math.inf, f"output is not array-like ({type(got).__name__}: {exc})"
    if exp.ndim == 0:
        if arr.size != 1:
            return False, math.inf, math.inf, math.inf, f"expected a scalar, got shape {arr.shape}"
        arr = arr.reshape(())
    elif arr.shape != exp.shape:
        return False, math.inf, math.inf, math.inf, f"expected shape {exp.shape}, got {arr.shape}"
    keep = np.ones(exp.shape, dtype=bool) if mask is None else mask
    if expected["dtype"] == "bool":
        if arr.dtype != bool:
            try:
                num = arr.astype(np.float64)
            except (TypeError, ValueError):
                return False, math.inf, math.inf, math.inf, f"expected bools, got dtype {arr.dtype}"
            if not np.all((num == 0) | (num == 1)):
                return False, math.inf, math.inf, math.inf, "expected bools (or 0/1), got other values"
            arr = num == 1
        wrong = (arr != exp) & keep
        n_wrong = int(wrong.sum())
        if n_wrong:
            idx = tuple(int(i) for i in np.argwhere(wrong)[0])
            return (False, float(n_wrong), float(n_wrong), math.inf,
                    f"{n_wrong} entr{'y differs' if n_wrong == 1 else 'ies differ'}, first at {idx}: "
                    f"got {bool(arr[idx])}, expected {bool(exp[idx])}")
        return True, 0.0, 0.0, 0.0, ""
    try:
        arr = arr.astype(np.float64)
    except (TypeError, ValueError):
        return False, math.inf, math.inf, math.inf, f"expected numbers, got dtype {arr.dtype}"
    if not np.all(np.isfinite(arr[keep])):
        return False, math.inf, math.inf, math.inf, "output holds NaN or infinite values"
    err = np.abs(arr - exp)
    bound = tol["atol"] + tol["rtol"] * np.abs(exp)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bound > 0, err / np.where(bound > 0, bound, 1.0), np.where(err > 0, np.inf, 0.0))
        rel = np.where(exp != 0, err / np.where(exp != 0, np.abs(exp), 1.0), 0.0)
    err, ratio, rel = np.where(keep, err, 0.0), np.where(keep, ratio, 0.0), np.where(keep, rel, 0.0)
    worst_abs = float(err.max(initial=0.0))
    worst_ratio = float(ratio.max(initial=0.0))
    if worst_ratio <= 1.0:
        return True, worst_abs, float(rel.max(initial=0.0)), worst_ratio, ""
    idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(ratio)), ratio.shape)) if ratio.ndim else ()
    where = f" at {idx}" if idx else ""
    return (False, worst_abs, float(rel.max(initial=0.0)), worst_ratio,
            f"|got - expected| = {float(err[idx]):.3e} > {float(bound[idx]):.1e}{where}: got "
            f"{float(arr[idx])!r}, expected {float(exp[idx])!r}")


# ---------------------------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------------------------


def decode_inputs(fn: Function, case: dict, float32: bool = False) -> dict[str, Any]:
    """The keyword arguments of a case, decoded by protocol kind."""
    args: dict[str, Any] = {}
    for name, kind in fn.params:
        value = decode(case["inputs"][name])
        if kind == "scalar":
            args[name] = float(value)
        elif kind == "flag":
            args[name] = bool(value)
        elif kind == "bool":
            args[name] = value
        else:
            args[name] = value.astype(np.float32) if float32 else value
    return args


def _snapshot(args: dict[str, Any]) -> dict[str, Any]:
    return {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in args.items()}


def run_case(adapter: Any, fn: Function, case: dict, float32: bool = False) -> CaseResult:
    """Call the adapter on one case and compare every output."""
    precision = "float32" if float32 and "float32" in case["tolerance"] else "float64"
    tol = case["tolerance"][precision]
    result = CaseResult(case["id"], False, atol=tol["atol"], rtol=tol["rtol"],
                        description=case.get("description", ""))
    try:
        if isinstance(adapter, ResultsFile):
            outputs = adapter.lookup(fn, case["id"])
        else:
            args = decode_inputs(fn, case, float32=float32 and fn.layer in ("core", "pipeline"))
            before = _snapshot(args)
            raw = getattr(adapter, fn.name)(**args)
            changed = [k for k, v in args.items() if isinstance(v, np.ndarray)
                       and not np.array_equal(v, before[k], equal_nan=True)]
            if changed:
                result.reason = f"the adapter modified its input(s) {', '.join(changed)}"
                result.abs_error = result.rel_error = result.ratio = math.inf
                return result
            if fn.single_output:
                outputs = {"out": raw}
            elif isinstance(raw, Mapping):
                outputs = dict(raw)
            else:
                outputs = {name: getattr(raw, name) for name, _ in fn.outputs if hasattr(raw, name)}
    except Exception as exc:
        if isinstance(adapter, ResultsFile) and isinstance(exc, LookupError):
            result.reason = str(exc.args[0]) if exc.args else "no result"
            result.abs_error = result.rel_error = result.ratio = math.inf
            return result
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        result.reason = f"raised {detail}"
        result.abs_error = result.rel_error = result.ratio = math.inf
        return result
    reasons = []
    worst = [0.0, 0.0, 0.0]
    for name, _ in fn.outputs:
        if name not in outputs or (fn.partial and outputs[name] is None):
            if fn.partial:  # an adapter may leave some outputs of a pipeline function out
                result.missing.append(name)
                continue
            reasons.append(f"output {name!r} missing")
            worst = [math.inf] * 3
            continue
        ok, abs_err, rel_err, ratio, why = compare(outputs[name], case["expected"][name], tol)
        result.outputs[name] = OutputResult(ok, abs_err, rel_err, ratio, why)
        worst = [max(worst[0], abs_err), max(worst[1], rel_err), max(worst[2], ratio)]
        if not ok:
            reasons.append(why if fn.single_output else f"{name}: {why}")
    if fn.partial and not result.outputs:
        reasons.append("no output provided")
        worst = [math.inf] * 3
    result.abs_error, result.rel_error, result.ratio = worst
    result.passed = not reasons
    result.reason = "; ".join(reasons)
    return result


@dataclass
class FunctionResult:
    function: str
    layer: str
    provided: bool
    cases: list[CaseResult] = field(default_factory=list)
    source: str = "vectors"  # or "random"

    @property
    def n_passed(self) -> int:
        return sum(c.passed for c in self.cases)

    @property
    def failed(self) -> list[CaseResult]:
        return [c for c in self.cases if not c.passed]

    @property
    def status(self) -> str:
        if not self.provided:
            return "not provided"
        return "pass" if not self.failed else "fail"

    def worst(self, attr: str) -> float:
        return max((getattr(c, attr) for c in self.cases), default=0.0)

    @property
    def partial(self) -> bool:
        return by_name(self.function).partial

    def output_summary(self) -> list[dict]:
        """Per output of a pipeline function: cases checked and passed, worst errors, failing ids."""
        rows = []
        for name, _ in by_name(self.function).outputs:
            got = [(c.id, c.outputs[name]) for c in self.cases if name in c.outputs]
            rows.append({
                "output": name, "cases": len(got), "passed": sum(o.passed for _, o in got),
                "provided": bool(got),
                "worst_abs_error": _finite(max((o.abs_error for _, o in got), default=0.0)),
                "worst_rel_error": _finite(max((o.rel_error for _, o in got), default=0.0)),
                "worst_error_over_tolerance": _finite(max((o.ratio for _, o in got), default=0.0)),
                "failures": [{"id": i, "reason": o.reason} for i, o in got if not o.passed],
            })
        return rows

    def as_dict(self) -> dict:
        extra = {"outputs": self.output_summary()} if self.partial and self.provided else {}
        return {
            "function": self.function, "layer": self.layer, "source": self.source, "status": self.status,
            "cases": len(self.cases), "passed": self.n_passed,
            "worst_abs_error": _finite(self.worst("abs_error")),
            "worst_rel_error": _finite(self.worst("rel_error")),
            "worst_error_over_tolerance": _finite(self.worst("ratio")),
            "max_atol": self.worst("atol"), "max_rtol": self.worst("rtol"),
            "failures": [{"id": c.id, "reason": c.reason, "description": c.description} for c in self.failed],
            **extra,
        }


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def run_cases(adapter: Any, vectors: Vectors, functions: list[str] | None = None,
              float32: bool = False) -> list[FunctionResult]:
    """Every protocol function in the vectors (or ``functions``), in protocol order."""
    out = []
    for fn in PROTOCOL:
        if fn.name not in vectors.files or (functions and fn.name not in functions):
            continue
        res = FunctionResult(fn.name, fn.layer, provides(adapter, fn))
        if res.provided:
            res.cases = [run_case(adapter, fn, case, float32) for case in vectors.files[fn.name]["cases"]]
        out.append(res)
    return out


@dataclass
class Report:
    adapter: str
    vectors: Vectors | None
    results: list[FunctionResult]
    float32: bool = False
    seed: int | None = None
    n_random: int = 0

    @property
    def failed(self) -> bool:
        return any(r.status == "fail" for r in self.results)

    @property
    def exit_code(self) -> int:
        return 1 if self.failed else 0

    def as_dict(self) -> dict:
        man = self.vectors.manifest if self.vectors else {}
        return {
            "adapter": self.adapter,
            "suite_version": man.get("suite_version"),
            "fpo_ref_version": man.get("fpo_ref_version"),
            "vectors_commit": man.get("fpo_ref_commit"),
            "precision": "float32" if self.float32 else "float64",
            "random": {"cases_per_function": self.n_random, "seed": self.seed} if self.n_random else None,
            "passed": not self.failed,
            "exit_code": self.exit_code,
            "functions": [r.as_dict() for r in self.results],
        }

    def text(self) -> str:
        man = self.vectors.manifest if self.vectors else {}
        lines = [
            f"fpo-ref conformance suite {man.get('suite_version', '?')} (vectors from fpo-ref "
            f"{man.get('fpo_ref_version', '?')}, commit {str(man.get('fpo_ref_commit', '?'))[:12]})",
            f"adapter: {self.adapter}    precision: {'float32' if self.float32 else 'float64'}",
        ]
        if self.n_random:
            lines.append(f"random cases: {self.n_random} per function, seed {self.seed} (reproduce with "
                         f"--random {self.n_random} --seed {self.seed})")
        head = (f"{'function':30s} {'layer':8s} {'cases':>5s} {'passed':>6s} {'worst abs err':>13s} "
                f"{'worst rel err':>13s} {'err/tol':>8s}  tolerance")
        lines += ["", head, "-" * len(head)]
        missing = [r.function for r in self.results if not r.provided]
        for r in self.results:
            label = r.function + (" (random)" if r.source == "random" else "")
            if not r.provided:
                continue
            atol, rtol = r.worst("atol"), r.worst("rtol")
            tol = "exact" if atol == 0 and rtol == 0 else f"atol <= {atol:.1e}, rtol <= {rtol:.0e}"
            mark = "" if r.status == "pass" else "   FAIL"
            lines.append(f"{label:30s} {r.layer:8s} {len(r.cases):5d} {r.n_passed:6d} "
                         f"{_fmt(r.worst('abs_error'))} {_fmt(r.worst('rel_error'))} "
                         f"{_fmt_ratio(r.worst('ratio'))}  {tol}{mark}")
        if missing:
            lines.append(f"not provided ({len(missing)}): {', '.join(missing)}")
        for r in self.results:
            if r.provided and r.partial:
                lines += _output_rows(r)
        failures = [(r, c) for r in self.results for c in r.failed]
        if failures:
            lines += ["", "failed cases:"]
            for r in self.results:
                for i, c in enumerate(r.failed):
                    if i == MAX_FAILURES_SHOWN:
                        lines.append(f"  ... and {len(r.failed) - i} more failures of {r.function} "
                                     "(all of them with --json)")
                        break
                    lines.append(f"  {c.id}: {c.reason}")
        provided = [r for r in self.results if r.provided]
        n_cases = sum(len(r.cases) for r in provided)
        n_pass = sum(r.n_passed for r in provided)
        n_fail_fn = sum(r.status == "fail" for r in provided)
        verdict = "FAIL" if self.failed else "PASS"
        lines += ["", f"result: {verdict}: {n_pass} of {n_cases} cases passed; "
                  f"{len({r.function for r in provided})} functions checked, {n_fail_fn} with failures"
                  + (f", {len(missing)} not provided" if missing else "")]
        return "\n".join(lines) + "\n"


def _output_rows(r: FunctionResult) -> list[str]:
    """The per-output table of a pipeline function."""
    head = (f"  {r.function} by output{'':12s} {'cases':>5s} {'passed':>6s} {'worst abs err':>13s} "
            f"{'err/tol':>8s}")
    lines = ["", head, "  " + "-" * (len(head) - 2)]
    absent = []
    for row in r.output_summary():
        if not row["provided"]:
            absent.append(row["output"])
            continue
        ratio = row["worst_error_over_tolerance"]
        mark = "" if row["passed"] == row["cases"] else "   FAIL"
        lines.append(f"  {row['output']:40s} {row['cases']:5d} {row['passed']:6d} "
                     f"{_fmt(row['worst_abs_error'] if row['worst_abs_error'] is not None else math.inf)} "
                     f"{_fmt_ratio(ratio if ratio is not None else math.inf)}{mark}")
    if absent:
        lines.append(f"  outputs not provided ({len(absent)}): {', '.join(absent)}")
    return lines


def _fmt(x: float) -> str:
    return f"{x:13.3e}" if math.isfinite(x) else f"{'inf':>13s}"


def _fmt_ratio(x: float) -> str:
    return f"{x:8.2g}" if math.isfinite(x) else f"{'inf':>8s}"


def check(adapter_spec: str | None, vectors_dir: Path | str = DEFAULT_VECTORS,
          functions: list[str] | None = None, float32: bool = False,
          results_file: str | None = None, pipeline: bool = False) -> Report:
    """Load the vectors and the adapter (AdapterError / VectorsError on failure) and run every case.

    ``pipeline`` checks only the whole-update functions (``check --pipeline``), with a table per
    output; the vectors must have them (suite v3 on)."""
    vectors = load_vectors(vectors_dir)
    if functions:
        for name in functions:
            by_name(name)
    if pipeline:
        names = [fn.name for fn in PIPELINE if fn.name in vectors.files]
        if not names:
            raise VectorsError(f"{vectors.directory} has no whole-update cases (they start with suite v3)")
        functions = [n for n in names if not functions or n in functions]
        if not functions:
            raise AdapterError("--only names no whole-update function "
                               "(fpo_epoch_update, released_epoch_update)")
    if results_file is not None:
        adapter: Any = ResultsFile(results_file)
        label = adapter.name
    else:
        if adapter_spec is None:
            raise AdapterError("name an adapter (fpo_ref, module:object or file.py:object) or pass "
                               "--results FILE")
        adapter = load_adapter(adapter_spec)
        label = adapter_spec + (" (built-in)" if adapter_spec in ("fpo_ref", "fpo-ref") else "")
    return Report(label, vectors, run_cases(adapter, vectors, functions, float32), float32)

"""The checker: fpo-ref passes every case, the example adapters fail exactly their documented cases,
broken adapters exit with 2, and the report, --json, --results, --float32 and --random work.

fpo-ref's float64 code and the exact rational computations of the vectors are independent, so
"the built-in adapter passes everything" compares two computations of every case.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fpo_ref import core
from fpo_ref.conformance.__main__ import main
from fpo_ref.conformance.builtin import FpoRefAdapter
from fpo_ref.conformance.checker import AdapterError, load_adapter, load_vectors, run_cases
from fpo_ref.conformance.protocol import PROTOCOL

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "conformance.md"
EXAMPLES = ("reward_gamma_for_cost", "done_without_bootstrap", "printed_sign", "cdf_target_without_cut",
            "mask_from_target")


@pytest.fixture(scope="module")
def vectors():
    return load_vectors()


def _failing(adapter, vectors, functions=None) -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for res in run_cases(adapter, vectors, functions):
        if res.failed:
            out[res.function] = {c.id for c in res.failed}
    return out


def test_fpo_ref_passes_every_case(vectors):
    results = run_cases(load_adapter("fpo_ref"), vectors)
    missing = {r.function for r in results if not r.provided}
    assert missing <= ({"released_advantage"} if not hasattr(core, "released_advantage") else set())
    assert all(r.status in ("pass", "not provided") for r in results), \
        {r.function: [(c.id, c.reason) for c in r.failed] for r in results if r.failed}
    assert sum(len(r.cases) for r in results) >= 300


def test_the_example_fpo_ref_adapter_and_the_ported_conventions_pass(vectors):
    example = load_adapter("conformance.adapters.fpo_ref_adapter:adapter")  # the built-in class again
    some = ["gae", "cdf_gae", "region_wise_advantage", "prefix_distribution"]
    assert _failing(example, vectors, some) == {}
    ported = load_adapter("conformance.adapters.conventions:ported")
    results = run_cases(ported, vectors)
    assert {r.function for r in results if r.provided} >= {"gae", "cdf_gae", "region_wise_advantage", "cdf"}
    assert _failing(ported, vectors) == {}


def _documented_failures() -> dict[str, dict[str, set[str]]]:
    """The failing-cases tables of docs/conformance.md, per example adapter."""
    text = DOC.read_text(encoding="utf-8")
    out = {}
    for name, body in re.findall(r"<!-- failing-cases: (\w+) -->(.*?)<!-- /failing-cases -->", text, re.S):
        table = {}
        for row in body.strip().splitlines()[2:]:
            cells = [c.strip() for c in row.strip().strip("|").split("|")]
            fn = re.match(r"`(\w+)`", cells[0]).group(1)
            table[fn] = {f"{fn}/{slug.strip().strip('`')}" for slug in cells[1].split(",")}
        out[name] = table
    return out


def test_each_example_adapter_fails_exactly_its_documented_cases(vectors):
    documented = _documented_failures()
    assert set(documented) == set(EXAMPLES)
    for name in EXAMPLES:
        got = _failing(load_adapter(f"conformance.adapters.conventions:{name}"), vectors)
        assert got == documented[name], name


def test_the_labelled_convention_cases_catch_their_convention(vectors):
    """Each convention fails the case named after it (not only some case)."""
    expect = {"printed_sign": "region_wise_advantage/printed-sign",
              "mask_from_target": "region_wise_advantage/critic-mask",
              "done_without_bootstrap": "gae/truncation-mid-trace",
              "cdf_target_without_cut": "cdf_gae/violation-mid-trace",
              "reward_gamma_for_cost": "cdf_gae/table1-discounts"}
    for name, case_id in expect.items():
        adapter = load_adapter(f"conformance.adapters.conventions:{name}")
        failing = set().union(*_failing(adapter, vectors).values())
        assert case_id in failing, name


def test_cli_exit_codes_and_table(capsys):
    assert main(["check", "fpo_ref", "--only", "gae,cdf_gae,cdf"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^gae\s+core\s+11\s+11\s", out, re.M) and "result: PASS" in out
    assert main(["check", "conformance.adapters.conventions:printed_sign"]) == 1
    out = capsys.readouterr().out
    assert "region_wise_advantage/printed-sign:" in out and "result: FAIL" in out
    assert re.search(r"^not provided \(33\): cdf_target, cdf_td_error, gae, ", out, re.M)
    assert "1 functions checked, 1 with failures, 33 not provided" in out


def test_the_frozen_v1_is_checked_by_name(capsys):
    """``--vectors v1`` checks against the frozen suite v1 that ships beside v2 and v3 (without
    problem_11_data_value, with v1's Problem (11) tolerances)."""
    assert main(["check", "fpo_ref", "--vectors", "v1", "--only", "problem_11_value,gae", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["suite_version"] == "v1"
    p11 = next(f for f in report["functions"] if f["function"] == "problem_11_value")
    assert p11["max_rtol"] == 1e-6  # v1's tolerance
    assert main(["check", "fpo_ref", "--only", "problem_11_value", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["suite_version"] == "v3" and report["functions"][0]["max_rtol"] == 0.0


def test_json_report(capsys):
    assert main(["check", "conformance.adapters.conventions:done_without_bootstrap", "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert report["passed"] is False and report["exit_code"] == 1
    by_fn = {f["function"]: f for f in report["functions"]}
    assert by_fn["gae"]["status"] == "fail" and by_fn["value"]["status"] == "not provided"
    assert "gae/truncation-mid-trace" in {f["id"] for f in by_fn["gae"]["failures"]}
    assert by_fn["gae"]["max_atol"] == 1e-12


BROKEN_MODULE = '''
def gae(rewards, values):
    return rewards
'''


def test_broken_adapters_exit_with_2(tmp_path, capsys):
    bad_sig = tmp_path / "bad_signature.py"
    bad_sig.write_text(BROKEN_MODULE)
    raises = tmp_path / "raises_on_import.py"
    raises.write_text("raise RuntimeError('boom')\n")
    for spec, message in [
        ("no_such_module_xyz:adapter", "cannot import the adapter module"),
        ("conformance.adapters.conventions:missing", "has no attribute 'missing'"),
        ("json", "provides none of the protocol functions"),
        (f"{bad_sig}:", "does not accept the protocol's keyword arguments"),
        (f"{raises}:x", "RuntimeError: boom"),
    ]:
        assert main(["check", spec]) == 2, spec
        assert message in capsys.readouterr().err, spec
    assert main(["check", "fpo_ref", "--vectors", str(tmp_path)]) == 2
    assert "manifest.json does not exist" in capsys.readouterr().err


def test_corrupt_vectors_exit_with_2(tmp_path, capsys):
    vec = tmp_path / "v1"
    vec.mkdir()
    src = load_vectors().directory
    for p in src.glob("*.json"):
        (vec / p.name).write_bytes(p.read_bytes())
    (vec / "core.gae.json").write_text((src / "core.gae.json").read_text().replace("35/64", "36/64"))
    assert main(["check", "fpo_ref", "--vectors", str(vec)]) == 2
    assert "sha256 differs" in capsys.readouterr().err


def test_errors_outputs_and_input_mutation_are_case_failures(vectors):
    class Faulty:
        def gae(self, r, v, v_next, terminated, truncated, gamma, lam):
            raise ZeroDivisionError("nope")

        def cdf_gae(self, c, f, f_next, terminated, truncated, gamma, lam):
            f += 1.0  # modifies its input in place
            return f - 1.0

        def region_weight(self, f, eps, beta):
            return np.full(f.shape, np.nan)

        def value(self, P, r, c, d_init, gamma, pi):
            return np.zeros(P.shape[0] + 1)

        def cdf(self, P, r, c, d_init, gamma, pi):
            return {}["missing"]  # a LookupError of the adapter's own is a failure, not a crash

    results = {r.function: r for r in run_cases(Faulty(), vectors)}
    assert all("raised ZeroDivisionError: nope" in c.reason for c in results["gae"].cases)
    assert all("modified its input(s) f" in c.reason for c in results["cdf_gae"].cases)
    assert all("NaN" in c.reason for c in results["region_weight"].cases)
    assert all("expected shape" in c.reason for c in results["value"].cases)
    assert all("raised KeyError" in c.reason for c in results["cdf"].cases)


def test_results_file_mode(tmp_path, capsys, vectors):
    """A program in another language writes its outputs by case id; the checker compares them."""
    adapter = FpoRefAdapter()
    results = {}
    for name in ("gae", "reachable_set", "fpi_fixed_point"):
        fn = next(f for f in PROTOCOL if f.name == name)
        from fpo_ref.conformance.checker import decode_inputs
        for case in vectors.files[name]["cases"]:
            out = getattr(adapter, name)(**decode_inputs(fn, case))
            if fn.single_output:
                results[case["id"]] = np.asarray(out).tolist()
            else:
                results[case["id"]] = {k: np.asarray(v).tolist() for k, v in out.items()}
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"results": results}))
    assert main(["check", "--results", str(path), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    provided = {f["function"] for f in report["functions"] if f["status"] != "not provided"}
    assert provided == {"gae", "reachable_set", "fpi_fixed_point"}
    results["gae/lam-1"][0] += 1e-9
    path.write_text(json.dumps(results))
    assert main(["check", "--results", str(path)]) == 1
    assert "gae/lam-1:" in capsys.readouterr().out


def test_float32_mode(capsys):
    only = "gae,cdf_gae,beta_step,region_wise_advantage"
    assert main(["check", "fpo_ref", "--float32", "--only", only]) == 0
    assert "precision: float32" in capsys.readouterr().out

    class Float32Port(FpoRefAdapter):
        def gae(self, r, v, v_next, terminated, truncated, gamma, lam):
            assert r.dtype == np.float32
            return super().gae(r, v, v_next, terminated, truncated, np.float32(gamma), lam)

    results = run_cases(Float32Port(), load_vectors(), ["gae"], float32=True)
    assert results[0].status == "pass"
    assert run_cases(Float32Port(), load_vectors(), ["gae"], float32=False)[0].status == "fail"


def test_random_mode_passes_fpo_ref_and_flags_a_port_with_the_seed(capsys):
    only = "gae,cdf_gae,cdf,prefix_distribution,problem_7_value,problem_11_value,problem_11_data_value"
    assert main(["check", "fpo_ref", "--random", "4", "--seed", "7", "--only", only]) == 0
    out = capsys.readouterr().out
    assert "seed 7 (reproduce with --random 4 --seed 7)" in out
    assert re.search(r"^cdf_gae \(random\)\s+core\s+4\s+4\s", out, re.M)
    # Draws with an infeasible Problem (11) are skipped: some of the 4, all of the rest pass.
    assert re.search(r"^problem_11_data_value \(random\)\s+tabular\s+([1-4])\s+\1\s", out, re.M)
    port = "conformance.adapters.conventions:printed_sign"
    assert main(["check", port, "--random", "25", "--seed", "3"]) == 1
    out = capsys.readouterr().out
    assert "seed 3" in out and re.search(r"region_wise_advantage/random-3-\d+:", out)


def test_module_entry_point():
    proc = subprocess.run([sys.executable, "-m", "fpo_ref.conformance", "check", "fpo_ref", "--only",
                           "lagrangian_advantage"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "result: PASS: 4 of 4 cases passed" in proc.stdout


def test_load_adapter_accepts_a_file_path(tmp_path):
    path = tmp_path / "port.py"
    path.write_text("def value_loss(v_pred, v_old, adv_r):\n"
                    "    return ((v_pred - v_old - adv_r) ** 2).mean()\n")
    adapter = load_adapter(f"{path}:")
    assert _failing(adapter, load_vectors()) == {}
    with pytest.raises(AdapterError):
        load_adapter(str(tmp_path / "absent.py") + ":x")

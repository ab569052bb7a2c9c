"""The whole-update cases: fpo-ref passes them, and each wiring error of a port fails exactly the
outputs it touches.

A *port* here is a test-side composition of ``fpo_ref.core``'s single-step functions (each checked
by its own cases) into one epoch, with switches that plant the wiring errors a port can make while
every piece is right: the advantage of one critic fed to the other's target, the beta step on the
wrong mask, the standardisation before instead of after the mix, and others. With every switch off
it passes all cases; with one on, the test asserts the set of outputs that fail, which is the set
the planted error reaches and no other.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fpo_ref import core
from fpo_ref.conformance import exact_pipeline
from fpo_ref.conformance.__main__ import main
from fpo_ref.conformance.checker import load_adapter, load_vectors, run_cases
from fpo_ref.conformance.encoding import decode
from fpo_ref.conformance.protocol import by_name

PAPER, RELEASED = "fpo_epoch_update", "released_epoch_update"


@pytest.fixture(scope="module")
def vectors():
    return load_vectors()


def _std(x: np.ndarray, ddof: int = 0, per_env: bool = False) -> np.ndarray:
    if per_env:
        return (x - x.mean(axis=0)) / (x.std(axis=0, ddof=ddof) + 1e-8)
    return (x - x.mean()) / (x.std(ddof=ddof) + 1e-8)


class PaperPort:
    """The paper's epoch from core's single-step functions, with planted wiring errors."""

    def __init__(self, *bugs: str):
        self.bugs = set(bugs)

    def fpo_epoch_update(self, r, c, terminated, truncated, v, v_next, f, f_next, ratio, gamma, gamma_c, lam,
                         lam_c, eps, beta, beta_lr, clip):
        bug = self.bugs.__contains__
        term = terminated.copy()
        if bug("epoch_cut_as_termination"):  # the last row ends every path without a bootstrap
            term[-1] = np.where(truncated[-1] > 0, term[-1], 1.0)
        adv_r = core.gae(r, v, v_next, term, truncated, gamma, lam)
        adv_f = core.cdf_gae(c, f, f_next, term, truncated, gamma if bug("reward_gamma_for_cdf") else gamma_c,
                             lam if bug("reward_lam_for_cdf") else lam_c)
        std = (lambda x: _std(x, per_env=True)) if bug("per_env_standardisation") else _std
        a_r_n, a_f_n = std(adv_r), std(adv_f)
        for_v, for_f = (adv_f, adv_r) if bug("swap_critic_advantages") else (adv_r, adv_f)
        if bug("standardised_advantages_in_targets"):
            for_v, for_f = a_r_n, a_f_n
        target_f = np.clip(f + for_f, 0.0, 1.0)
        f_region = np.clip(f + adv_f, 0.0, 1.0) if bug("region_from_target") else f
        if bug("standardise_after_mix"):
            mixed = _std(core.region_wise_advantage(adv_r, adv_f, f_region, eps, beta))
        else:
            mixed = core.region_wise_advantage(a_r_n, a_f_n, f_region, eps, beta)
        beta_f, beta_adv = f, adv_f
        beta_ratio = np.ones_like(ratio) if bug("beta_with_rollout_ratio") else ratio
        if bug("beta_standardised_adv_f"):
            beta_adv = a_f_n
        if bug("beta_on_target_mask"):  # Eq. (14)'s 1[F <= eps] decided on F + A_F
            inside = np.clip(f + adv_f, 0.0, 1.0) <= eps
            excess = np.clip(f + adv_f / (1 - gamma_c) - eps, 0.0, None)
            g = float(np.mean(np.where(inside, beta_ratio * excess, 0.0)))
        else:
            g = core.beta_increment(beta_f, beta_adv, beta_ratio, gamma_c, eps)
        return {
            "adv_r": adv_r, "adv_f": adv_f, "target_v": v + for_v, "target_f": target_f,
            "feasible": f_region <= eps,
            "weight": core.region_weight(f_region, eps, beta), "adv_r_std": a_r_n, "adv_f_std": a_f_n,
            "adv_mixed": mixed, "beta_increment": g, "beta_next": beta + beta_lr * g,
            "loss_v": float(np.mean((v - (v + for_v)) ** 2)), "loss_f": float(np.mean((f - target_f) ** 2)),
            "loss_pi": float(core.clipped_policy_loss(np.ones_like(mixed), mixed, clip)),
        }


class ReleasedPort:
    """The released code's epoch from core's single-step functions, with planted wiring errors."""

    def __init__(self, *bugs: str):
        self.bugs = set(bugs)

    def released_epoch_update(self, r, c, terminated, truncated, v, v_next, f, f_next, rc, rc_next, ratio,
                              gamma, gamma_c, lam, lam_c, eps, beta, lam_out, clip):
        bug = self.bugs.__contains__
        adv_r = core.gae(r, v, v_next, terminated, truncated, gamma, lam)
        if bug("raw_critic_values"):  # the critics' outputs in place of the release's stored values
            f_st, f_args = f, (f, f_next, terminated, truncated)
            rc_st, rc_args = rc, (rc, rc_next, np.zeros_like(terminated), np.maximum(terminated, truncated))
        else:
            f_st, *f_rest = core.released_stored_values(f, f_next, c, terminated, truncated, gamma_c,
                                                        "feasibility")
            rc_st, *rc_rest = core.released_stored_values(rc, rc_next, c, terminated, truncated, gamma_c,
                                                          "recovery")
            f_args, rc_args = (f_st, *f_rest), (rc_st, *rc_rest)
        adv_f = core.cdf_gae(c, *f_args, gamma_c, lam_c)
        adv_rc = core.cdf_gae(c if bug("recovery_with_c") else 1.0 - c, *rc_args, gamma_c, lam_c)
        ddof = 1 if bug("unbiased_std") else 0
        std = (lambda x: _std(x, ddof, per_env=True)) if bug("per_env_standardisation") else (
            lambda x: _std(x, ddof))
        a_r_n, a_f_n, a_rc_n = std(adv_r), std(adv_f), std(adv_rc)
        if bug("recovery_unstandardised"):
            a_rc_n = adv_rc
        target_f, target_rc = f_st + adv_f, rc_st + adv_rc
        if bug("swap_feasibility_and_recovery_targets"):
            target_f, target_rc = rc_st + adv_rc, f_st + adv_f
        f_hat = f_st + (a_f_n if bug("f_hat_from_standardised_adv_f") else adv_f)
        violating = c > 0
        feasible = ~violating & (f_hat < eps)
        if bug("standardise_before_mix_only") or bug("standardise_after_mix_only"):
            ins = (adv_r, adv_f, adv_rc) if bug("standardise_after_mix_only") else (a_r_n, a_f_n, a_rc_n)
            mixed_raw = core.released_advantage(*ins, f_hat, violating, eps, beta, lam_out)
            mixed = mixed_raw if bug("standardise_before_mix_only") else std(mixed_raw)
        else:
            if bug("violating_steps_not_recovered"):
                mixed_raw = core.region_mixed_advantage(a_r_n, a_f_n, f_hat, feasible, eps, beta,
                                                        lam_out=lam_out)
            else:
                mixed_raw = core.released_advantage(a_r_n, a_f_n, a_rc_n, f_hat, violating, eps, beta,
                                                    lam_out)
            mixed = std(mixed_raw)
        beta_mask = (f_st <= eps) if bug("beta_on_the_paper_mask") else feasible
        lam_mask = feasible if bug("lam_out_on_the_feasible_steps") else ~feasible
        beta_adv = a_f_n if bug("multipliers_on_standardised_adv_f") else adv_f
        j_beta, _ = core.released_multiplier_terms(f_st, beta_adv, ratio, beta_mask, gamma_c, eps)
        _, j_lam = core.released_multiplier_terms(f_st, beta_adv, ratio, ~lam_mask, gamma_c, eps)
        alpha = core.region_weight(f_hat, eps, beta)
        f_pred = f_st if bug("loss_f_on_the_stored_values") else f
        return {
            "adv_r": adv_r, "adv_f": adv_f, "adv_rc": adv_rc, "f_stored": f_st, "rc_stored": rc_st,
            "target_v": v + adv_r, "target_f": target_f, "target_rc": target_rc, "violating": violating,
            "feasible": feasible, "weight": alpha + (1 - alpha) / (1 + lam_out), "adv_r_std": a_r_n,
            "adv_f_std": a_f_n, "adv_rc_std": a_rc_n, "adv_mixed_raw": mixed_raw, "adv_mixed": mixed,
            "beta_objective": j_beta, "lam_out_objective": j_lam, "loss_v": float(np.mean(adv_r ** 2)),
            "loss_f": float(np.mean((f_pred - target_f) ** 2)),
            "loss_rc": float(np.mean((rc - target_rc) ** 2)),
            "loss_pi": float(-np.mean(mixed)),
        }


def _failing_outputs(adapter, vectors, name: str) -> dict[str, set[str]]:
    """Output name -> the ids of the cases where it fails."""
    (res,) = run_cases(adapter, vectors, [name])
    out: dict[str, set[str]] = {}
    for case in res.cases:
        assert not case.missing, case.missing
        for output, o in case.outputs.items():
            if not o.passed:
                out.setdefault(output, set()).add(case.id.split("/")[1])
    return out


STD = {"adv_r_std", "adv_f_std", "adv_mixed", "loss_pi"}

#: Planted wiring error -> the outputs of fpo_epoch_update it must fail (and no other).
PAPER_MUTATIONS = {
    "swap_critic_advantages": {"target_v", "target_f", "loss_v", "loss_f"},
    "standardised_advantages_in_targets": {"target_v", "target_f", "loss_v", "loss_f"},
    "standardise_after_mix": {"adv_mixed", "loss_pi"},
    "per_env_standardisation": STD,
    "beta_on_target_mask": {"beta_increment", "beta_next"},
    "beta_standardised_adv_f": {"beta_increment", "beta_next"},
    "beta_with_rollout_ratio": {"beta_increment", "beta_next"},
    "region_from_target": {"feasible", "weight", "adv_mixed", "loss_pi"},
    "reward_gamma_for_cdf": {"adv_f", "target_f", "adv_f_std", "adv_mixed", "beta_increment", "beta_next",
                             "loss_f", "loss_pi"},
    "reward_lam_for_cdf": {"adv_f", "target_f", "adv_f_std", "adv_mixed", "beta_increment", "beta_next",
                           "loss_f", "loss_pi"},
    "epoch_cut_as_termination": {"adv_r", "adv_f", "target_v", "target_f", "loss_v", "loss_f",
                                 "beta_increment", "beta_next"} | STD,
}

RELEASED_STD = {"adv_r_std", "adv_f_std", "adv_rc_std", "adv_mixed_raw", "adv_mixed"}
#: Planted wiring error -> the outputs of released_epoch_update it must fail (and no other).
RELEASED_MUTATIONS = {
    "swap_feasibility_and_recovery_targets": {"target_f", "target_rc", "loss_f", "loss_rc"},
    "standardise_before_mix_only": {"adv_mixed", "loss_pi"},
    "standardise_after_mix_only": {"adv_mixed_raw", "adv_mixed"},
    "unbiased_std": RELEASED_STD,
    "per_env_standardisation": RELEASED_STD,
    "recovery_unstandardised": {"adv_rc_std", "adv_mixed_raw", "adv_mixed"},
    "violating_steps_not_recovered": {"adv_mixed_raw", "adv_mixed"},
    "f_hat_from_standardised_adv_f": {"feasible", "weight", "adv_mixed_raw", "adv_mixed", "beta_objective",
                                      "lam_out_objective"},
    "beta_on_the_paper_mask": {"beta_objective"},
    "lam_out_on_the_feasible_steps": {"lam_out_objective"},
    "multipliers_on_standardised_adv_f": {"beta_objective", "lam_out_objective"},
    "recovery_with_c": {"adv_rc", "target_rc", "adv_rc_std", "adv_mixed_raw", "adv_mixed", "loss_rc"},
    # (no case has a feasible step with 0 < F-hat < eps whose F-hat the stored values change)
    "raw_critic_values": {"adv_f", "adv_rc", "f_stored", "rc_stored", "target_f", "target_rc", "adv_f_std",
                          "adv_rc_std", "adv_mixed_raw", "adv_mixed", "beta_objective", "lam_out_objective",
                          "loss_f", "loss_rc"},
    "loss_f_on_the_stored_values": {"loss_f"},
}


def test_fpo_ref_passes_every_whole_update_case(vectors):
    results = run_cases(load_adapter("fpo_ref"), vectors, [PAPER, RELEASED])
    assert [r.status for r in results] == ["pass", "pass"]
    assert [len(r.cases) for r in results] == [4, 5]
    for r in results:  # every output is provided and compared
        assert all(set(c.outputs) == {o for o, _ in by_name(r.function).outputs} for c in r.cases)


def test_the_ports_without_planted_errors_pass(vectors):
    assert _failing_outputs(PaperPort(), vectors, PAPER) == {}
    assert _failing_outputs(ReleasedPort(), vectors, RELEASED) == {}


@pytest.mark.parametrize("bug", sorted(PAPER_MUTATIONS))
def test_each_paper_wiring_error_fails_exactly_its_outputs(vectors, bug):
    failing = _failing_outputs(PaperPort(bug), vectors, PAPER)
    assert set(failing) == PAPER_MUTATIONS[bug], {k: sorted(v) for k, v in failing.items()}


@pytest.mark.parametrize("bug", sorted(RELEASED_MUTATIONS))
def test_each_released_wiring_error_fails_exactly_its_outputs(vectors, bug):
    failing = _failing_outputs(ReleasedPort(bug), vectors, RELEASED)
    assert set(failing) == RELEASED_MUTATIONS[bug], {k: sorted(v) for k, v in failing.items()}


def test_the_unbiased_std_differs_by_its_factor_and_its_expectations_pass(vectors):
    """The release's ``torch.std`` (unbiased): fpo-ref's exact computation with ``ddof = 1`` gives
    the values that a port with the unbiased std must match (the report on the release uses it),
    and the outputs move by ``sqrt(n/(n - 1))`` before the final standardisation."""
    from fpo_ref.conformance.checker import compare, decode_inputs
    from fpo_ref.conformance.rational import fr

    fn = by_name(RELEASED)
    port = ReleasedPort("unbiased_std")
    for case in vectors.files[RELEASED]["cases"]:
        args = decode_inputs(fn, case)
        exact_args = {k: (np.array([fr(float(x)) for x in np.asarray(v).reshape(-1)], dtype=object)
                          .reshape(np.shape(v)) if isinstance(v, np.ndarray) else fr(v))
                      for k, v in args.items()}
        # the inputs are exact rationals whose float64 values are the case's (exact in binary here)
        assert all(np.array_equal(np.asarray(exact_args[k], dtype=float), args[k]) for k in args
                   if isinstance(args[k], np.ndarray))
        expected = exact_pipeline.released_epoch_update(**exact_args, ddof=1)
        got = port.released_epoch_update(**args)
        for name in ("adv_r_std", "adv_rc_std", "adv_mixed"):
            from fpo_ref.conformance.encoding import encode
            ok, *_, why = compare(got[name], encode(expected[name]), case["tolerance"]["float64"])
            assert ok, (case["id"], name, why)
        n = args["r"].size
        unbiased, biased = decode(encode(expected["adv_r_std"])), decode(case["expected"]["adv_r_std"])
        np.testing.assert_allclose(unbiased * np.sqrt(n / (n - 1)), biased, rtol=1e-9)


def test_a_port_that_provides_some_outputs_is_checked_on_those(vectors, capsys):
    class Partial:
        def released_epoch_update(self, **kw):
            full = ReleasedPort().released_epoch_update(**kw)
            return {k: full[k] for k in ("adv_f", "target_f", "feasible")}

    (res,) = run_cases(Partial(), vectors, [RELEASED])
    assert res.status == "pass" and all(len(c.missing) == 19 for c in res.cases)
    rows = {row["output"]: row for row in res.output_summary()}
    assert rows["adv_f"]["cases"] == 5 and not rows["adv_mixed"]["provided"]

    class Nothing:
        def fpo_epoch_update(self, **kw):
            return {}

    (res,) = run_cases(Nothing(), vectors, [PAPER])
    assert res.status == "fail" and all(c.reason == "no output provided" for c in res.cases)


def test_check_pipeline_mode_prints_a_table_per_output(capsys, tmp_path):
    assert main(["check", "fpo_ref", "--pipeline"]) == 0
    out = capsys.readouterr().out
    assert "released_epoch_update by output" in out and "result: PASS: 9 of 9 cases passed" in out
    assert "gae " not in out  # only the whole-update functions
    assert main(["check", "fpo_ref", "--pipeline", "--float32", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["precision"] == "float32"
    fn = {f["function"]: f for f in report["functions"]}
    assert {row["output"] for row in fn[RELEASED]["outputs"]} >= {"adv_mixed", "lam_out_objective"}
    assert main(["check", "fpo_ref", "--pipeline", "--vectors", "v2"]) == 2
    assert "no whole-update cases" in capsys.readouterr().err
    assert main(["check", "fpo_ref", "--pipeline", "--only", "gae"]) == 2

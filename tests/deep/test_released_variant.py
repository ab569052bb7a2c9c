"""``--variant released`` and each of its switches: config preset, stored values and targets against
a per-step loop of the release's buffer, the agent's advantage per switch, the multipliers, training
on every task id and bit-identical resume."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from fpo_ref import core
from fpo_ref.deep.agent import Agent, released_stored_values
from fpo_ref.deep.config import VARIANT_SWITCHES, Config, ConfigError, FPOConfig, RunConfig, resolve
from fpo_ref.deep.envs import known_env_ids
from fpo_ref.deep.train import main

from .test_train import TINY, _rows, _without_timing, add_rollout_tensors, kill_after_epoch_1

#: float64 loops against vectorised float64 code: a few dozen operations per value.
ATOL = 1e-12

SWITCH_FLAGS = {
    "f_output": ["--f-output", "linear"],
    "feasible_mask": ["--feasible-mask", "target_strict"],
    "clip_f_target": ["--clip-f-target", "false"],
    "lam_out": ["--lam-out", "true"],
    "recovery_critic": ["--recovery-critic", "true"],
    "standardize_mixed": ["--standardize-mixed", "true"],
    "standardize_recovery": ["--recovery-critic", "true", "--standardize-recovery", "true"],
    "beta_optimizer": ["--beta-optimizer", "adam"],
    "beta_objective": ["--beta-objective", "released"],
}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


# ---- config ---------------------------------------------------------------------------------
def test_variant_presets_and_explicit_flags_win():
    paper = resolve(Config())
    released = resolve(Config(fpo=FPOConfig(variant="released")))
    for name, (p, r) in VARIANT_SWITCHES.items():
        assert getattr(paper.fpo, name) == p and getattr(released.fpo, name) == r, name
    assert (paper.ppo.cost_gamma, released.ppo.cost_gamma) == (0.95, 0.97)
    mixed = resolve(Config(fpo=FPOConfig(variant="released", lam_out=False, f_output="sigmoid")))
    assert (mixed.fpo.lam_out, mixed.fpo.f_output, mixed.fpo.recovery_critic) == (False, "sigmoid", True)
    assert set(SWITCH_FLAGS) == set(VARIANT_SWITCHES)  # every switch has a flag tested below
    # baselines keep the paper's values; the variant is FPO's
    lag = resolve(Config(run=RunConfig(algo="ppo_lag")))
    assert lag.ppo.cost_gamma == 0.95 and not lag.fpo.lam_out
    with pytest.raises(ConfigError, match="applies to --algo fpo"):
        resolve(Config(run=RunConfig(algo="ppo"), fpo=FPOConfig(variant="released")))
    with pytest.raises(ConfigError, match="--variant must be one of"):
        resolve(Config(fpo=FPOConfig(variant="omnisafe")))
    with pytest.raises(ConfigError, match="requires --beta-update epoch"):
        resolve(Config(fpo=FPOConfig(beta_objective="released", beta_update="minibatch")))
    with pytest.raises(ConfigError, match="--f-output"):
        resolve(Config(fpo=FPOConfig(f_output="relu")))


def test_config_json_records_the_resolved_switches(tmp_path):
    assert main([*TINY, "--variant", "released", "--lam-out", "false", "--run-dir", str(tmp_path / "r")]) == 0
    saved = json.loads((tmp_path / "r" / "config.json").read_text())
    assert saved["fpo"]["variant"] == "released" and saved["fpo"]["lam_out"] is False
    assert saved["fpo"]["recovery_critic"] is True and saved["ppo"]["cost_gamma"] == 0.97
    rows = _rows(tmp_path / "r")
    assert all(r["lam_out"] == "nan" for r in rows) and all(r["loss_rc"] != "nan" for r in rows)
    assert all(0.0 <= float(r["violating_share"]) <= 1.0 for r in rows)


# ---- stored values and targets: a per-step loop of the release's buffer ----------------------
def _loop_targets(x, x_next, c, terminated, truncated, gamma, lam, kind):
    """Each env's paths one step at a time, written from docs/released_code.md.

    Stored values: F = 1 at c = 1, else clip(F, 0, gamma); R = 1 at c = 0, else clip(R, 0, gamma).
    The value after a path's last step: F = 0, R = 1 after termination; the critic at the last
    observation clipped to [0, 1] at a time-out or the epoch's end. Within a path, the next stored
    value. A_t = delta_t + lam gamma (1 - k_t) A_{t+1} within the path, cut after every step with
    k = 1, where k = c for F and k = 1 - c for R, delta_t = k_t + (1 - k_t) gamma next_t - stored_t.
    """
    T, n = x.shape
    stored, adv = np.zeros((T, n)), np.zeros((T, n))
    for e in range(n):
        for t in range(T):
            viol = c[t, e] > 0
            hit = viol if kind == "feasibility" else not viol
            stored[t, e] = 1.0 if hit else min(max(x[t, e], 0.0), gamma)
        running = 0.0
        for t in reversed(range(T)):
            k = c[t, e] if kind == "feasibility" else 1.0 - c[t, e]
            last = t == T - 1 or terminated[t, e] or truncated[t, e]
            if terminated[t, e]:
                nxt = 0.0 if kind == "feasibility" else 1.0
            elif last:
                nxt = min(max(x_next[t, e], 0.0), 1.0)
            else:
                nxt = stored[t + 1, e]
            delta = k + (1.0 - k) * gamma * nxt - stored[t, e]
            running = delta + (0.0 if last else lam * gamma * (1.0 - k) * running)
            adv[t, e] = running
    return stored, adv


def _random_rollout(seed: int, T: int = 40, n: int = 5):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.3, 1.3, (T, n))  # linear critics leave [0, 1]
    x_next = np.roll(x, -1, axis=0)
    term = rng.random((T, n)) < 0.05
    trunc = ~term & (rng.random((T, n)) < 0.05)
    x_next = np.where(term | trunc, rng.uniform(-0.3, 1.3, (T, n)), x_next)  # final observations
    x_next[-1] = rng.uniform(-0.3, 1.3, n)
    c = (rng.random((T, n)) < 0.25).astype(np.float64)
    return x, x_next, c, term, trunc


@pytest.mark.parametrize("kind", ["feasibility", "recovery"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stored_values_and_gae_targets_equal_the_per_step_loop(kind, seed):
    x, x_next, c, term, trunc = _random_rollout(seed)
    gamma, lam = 0.97, 0.95
    stored, nxt, t2, tr2 = released_stored_values(x, x_next, c, term, trunc, gamma, kind)
    k = c if kind == "feasibility" else 1.0 - c
    adv = core.cdf_gae(k, stored, nxt, t2, tr2, gamma, lam)
    ref_stored, ref_adv = _loop_targets(x, x_next, c, term, trunc, gamma, lam, kind)
    np.testing.assert_array_equal(stored, ref_stored)
    np.testing.assert_allclose(adv, ref_adv, rtol=0, atol=ATOL)
    np.testing.assert_allclose(stored + adv, ref_stored + ref_adv, rtol=0, atol=ATOL)  # the target
    with pytest.raises(ValueError, match="kind"):
        released_stored_values(x, x_next, c, term, trunc, gamma, "cost")


def test_violating_steps_have_target_one_for_f():
    x, x_next, c, term, trunc = _random_rollout(3)
    stored, nxt, t2, tr2 = released_stored_values(x, x_next, c, term, trunc, 0.97, "feasibility")
    adv = core.cdf_gae(c, stored, nxt, t2, tr2, 0.97, 0.95)
    np.testing.assert_allclose((stored + adv)[c > 0], 1.0, rtol=0, atol=ATOL)


# ---- the agent's advantage per switch -------------------------------------------------------
class _Rollout:
    """A (T, n) rollout with given critic values, costs and flags (reward advantages from r)."""

    def __init__(self, seed: int, with_rc: bool):
        x, x_next, c, term, trunc = _random_rollout(seed, T=30, n=4)
        rng = np.random.default_rng(seed + 100)
        self.f, self.f_next, self.cost, self.terminated, self.truncated = x, x_next, c, term, trunc
        self.r = rng.normal(size=x.shape)
        self.v, self.v_next = rng.normal(size=x.shape), rng.normal(size=x.shape)
        self.rc = rng.uniform(-0.3, 1.3, x.shape) if with_rc else None
        self.rc_next = rng.uniform(-0.3, 1.3, x.shape) if with_rc else None
        add_rollout_tensors(self, x.shape)


def _agent(**fields) -> Agent:
    base = resolve(Config())
    fpo = dataclasses.replace(base.fpo, **fields)
    return Agent(3, 1, dataclasses.replace(base, fpo=fpo), torch.Generator().manual_seed(0))


def _std(x):
    return (x - x.mean()) / (x.std() + 1e-8)


@pytest.mark.parametrize("switch", ["none", "f_output", "feasible_mask", "lam_out", "recovery_critic",
                                    "standardize_recovery", "standardize_mixed", "all"])
def test_agent_advantage_per_switch_by_loop(switch):
    fields = {"f_output": {"f_output": "linear"}, "feasible_mask": {"feasible_mask": "target_strict"},
              "lam_out": {"lam_out": True}, "recovery_critic": {"recovery_critic": True},
              "standardize_recovery": {"recovery_critic": True, "standardize_recovery": True},
              "standardize_mixed": {"standardize_mixed": True}, "none": {},
              "all": {name: r for name, (_, r) in VARIANT_SWITCHES.items()}}[switch]
    agent = _agent(beta_init=0.7, **fields)
    fpo, gamma = agent.cfg.fpo, agent.cfg.ppo.cost_gamma
    lam_out = agent.algorithm.lam_out
    if lam_out.value is not None:
        lam_out.load_state_dict({"value": 0.4, "opt": lam_out.opt.state_dict()})
    has_rc = hasattr(agent, "recovery_critic")
    ro = _Rollout(11, with_rc=has_rc)
    a = agent.epoch_batch(ro)
    # Independent pieces: the loop of the release's buffer (linear F) or Eq. (15) as it is.
    if fpo.f_output == "linear":
        f_st, adv_f = _loop_targets(ro.f, ro.f_next, ro.cost, ro.terminated, ro.truncated, gamma, 0.95,
                                    "feasibility")
    else:
        f_st = ro.f
        adv_f = core.cdf_gae_reference(ro.cost, ro.f, ro.f_next, ro.terminated, ro.truncated, gamma, 0.95)
    f_st, adv_f, c = f_st.reshape(-1), np.asarray(adv_f).reshape(-1), ro.cost.reshape(-1)
    np.testing.assert_allclose(a.f, f_st, rtol=0, atol=ATOL)
    np.testing.assert_allclose(a.adv_f, adv_f, rtol=0, atol=1e-10)
    adv_r_n, adv_f_n = _std(a.adv_r), _std(adv_f)
    eps, beta = fpo.eps, agent.algorithm.beta.optimizer.value
    lam = lam_out.value
    if has_rc:
        _, adv_rc = _loop_targets(ro.rc, ro.rc_next, ro.cost, ro.terminated, ro.truncated, gamma, 0.95,
                                  "recovery")
        adv_rc = adv_rc.reshape(-1)
        if fpo.standardize_recovery:  # over the whole epoch, the zeros of the other steps included
            adv_rc = _std(adv_rc)
        np.testing.assert_array_equal(adv_rc[c == 0] == adv_rc[c == 0][0], True)  # one value off c = 1
    expected = np.empty(c.size)
    for i in range(c.size):
        f_hat = f_st[i] + adv_f[i]
        if fpo.feasible_mask == "target_strict":
            f_region, inside = f_hat, c[i] == 0 and f_hat < eps
        else:
            f_region, inside = f_st[i], f_st[i] <= eps
        alpha = (1 - min(max(f_region, 0.0), eps) / eps) ** beta if f_region < eps else 0.0
        w = alpha if lam is None else alpha + (1 - alpha) / (1 + lam)
        if has_rc and c[i] > 0:
            expected[i] = adv_rc[i]
        elif inside:
            expected[i] = w * adv_r_n[i] - (1 - w) * adv_f_n[i]
        else:
            expected[i] = -adv_f_n[i] if lam is None else (adv_r_n[i] - lam * adv_f_n[i]) / (1 + lam)
    if fpo.standardize_mixed:
        expected = _std(expected)
    idx = np.arange(c.size)
    np.testing.assert_allclose(agent.policy_advantage(a, idx), expected, rtol=0, atol=1e-9)
    if switch == "all":  # the agent's mix is core.released_advantage, then standardised
        raw = core.released_advantage(a.adv_r_n, a.adv_f_n, a.adv_rec_n, a.f_weight, a.violating, eps, beta,
                                      lam)
        np.testing.assert_array_equal(agent.policy_advantage(a, idx), _std(raw))


def test_multiplier_adam_steps_and_projection():
    """OmniSafe's Lagrange: Adam on -lam * J, then lam >= 0. The first Adam step moves by
    lr * J / (|J| + 1e-8) (bias-corrected moments), a second with J = 0 by momentum alone."""
    agent = _agent(lam_out=True, lam_out_init=0.001, lam_out_lr=0.35)
    m = agent.algorithm.lam_out
    m.step(0.2)
    assert m.value == pytest.approx(0.001 + 0.35 * 0.2 / (0.2 + 1e-8), abs=1e-15)
    v1 = m.value
    m.step(0.0)
    m2 = 0.9 * 0.1 * 0.2 / (1 - 0.9**2)
    s2 = 0.999 * 0.001 * 0.2**2 / (1 - 0.999**2)
    assert m.value == pytest.approx(v1 + 0.35 * m2 / (np.sqrt(s2) + 1e-8), abs=1e-15)
    low = _agent(lam_out=True, lam_out_init=0.1, lam_out_lr=0.35).algorithm.lam_out
    low.step(-5.0)  # a negative objective pushes lam down; the projection stops it at 0
    assert low.value == 0.0


def test_epoch_multiplier_steps_use_the_release_terms(monkeypatch, tmp_path):
    """After each epoch's update: beta and lam_out each take one Adam step on J of
    core.released_multiplier_terms, computed with the updated actor's ratio on the whole batch."""
    seen = []
    real = core.released_multiplier_terms

    def spy(f, adv_f, ratio, feasible, gamma, eps):
        out = real(f, adv_f, ratio, feasible, gamma, eps)
        seen.append((np.asarray(f).size, gamma, eps, out))
        return out

    monkeypatch.setattr(core, "released_multiplier_terms", spy)
    assert main([*TINY, "--variant", "released", "--run-dir", str(tmp_path / "r")]) == 0
    rows = _rows(tmp_path / "r")
    # beta's objective and lam_out's, each from a call on the same whole batch: two per epoch.
    assert [s[:3] for s in seen] == [(200, 0.97, 0.1)] * 6
    assert all(np.array_equal(seen[i][3], seen[i + 1][3]) for i in range(0, 6, 2))
    seen = seen[::2]
    # Replay both multipliers' Adam steps from the recorded objectives.
    beta = torch.tensor(0.001, dtype=torch.float64, requires_grad=True)
    lam = torch.tensor(0.001, dtype=torch.float64, requires_grad=True)
    opt_b, opt_l = torch.optim.Adam([beta], lr=0.035), torch.optim.Adam([lam], lr=0.35)
    for (_, _, _, (jb, jl)), row in zip(seen, rows, strict=True):
        for p, opt, j in ((beta, opt_b, jb), (lam, opt_l, jl)):
            opt.zero_grad()
            p.grad = torch.tensor(-j, dtype=torch.float64)
            opt.step()
            with torch.no_grad():
                p.clamp_(min=0.0)
        assert float(row["beta"]) == pytest.approx(float(beta.detach()), abs=1e-12)
        assert float(row["lam_out"]) == pytest.approx(float(lam.detach()), abs=1e-12)


# ---- training and resume --------------------------------------------------------------------
@pytest.mark.parametrize("switch", [*SWITCH_FLAGS, "variant"])
def test_each_switch_trains_and_resumes_bit_identically(switch, tmp_path, monkeypatch):
    flags = ["--variant", "released"] if switch == "variant" else SWITCH_FLAGS[switch]
    if switch == "beta_objective":
        flags = [*flags, "--beta-optimizer", "adam"]
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert main([*TINY, *flags, "--run-dir", str(full)]) == 0
    assert kill_after_epoch_1(monkeypatch, [*TINY, *flags, "--run-dir", str(cut)]) == 130
    assert main(["--resume", str(cut)]) == 0
    assert _without_timing(_rows(cut)) == _without_timing(_rows(full))
    a = torch.load(cut / "checkpoint.pt", weights_only=False)["agent"]
    b = torch.load(full / "checkpoint.pt", weights_only=False)["agent"]
    assert a["model"].keys() == b["model"].keys()
    for key, tensor in a["model"].items():
        assert torch.equal(tensor, b["model"][key]), key
    if switch in ("recovery_critic", "standardize_recovery", "variant"):
        assert any(k.startswith("recovery_critic.") for k in a["model"])
        assert a["opt_recovery_critic"] is not None
    if switch in ("lam_out", "variant"):
        assert a["lam_out"]["value"] == b["lam_out"]["value"]


@pytest.mark.parametrize("env_id", known_env_ids())
def test_released_variant_trains_every_task(env_id, tmp_path):
    """One short epoch of --variant released on each of the 14 task ids."""
    args = ["--env", env_id, "--variant", "released", "--num-envs", "1", "--steps-per-epoch", "60",
            "--total-steps", "60", "--batch-size", "30", "--update-iters", "1", "--progress", "false",
            "--run-dir", str(tmp_path / "r")]
    assert main(args) == 0
    (row,) = _rows(tmp_path / "r")
    keys = ("loss_pi", "loss_v", "loss_f", "loss_rc", "beta", "lam_out")
    assert all(np.isfinite(float(row[k])) for k in keys)

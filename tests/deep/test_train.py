"""End-to-end tests of the training entry point: CLI, smoke runs, determinism, resume, NaN guard."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json

import numpy as np
import pytest
import torch

from fpo_ref import core
from fpo_ref.deep import train as train_mod
from fpo_ref.deep.agent import Agent, EpochBatch, FeasibilityBatch
from fpo_ref.deep.config import Config, ConfigError, RunConfig, build_parser, resolve
from fpo_ref.deep.evaluate import main as evaluate_main
from fpo_ref.deep.train import CSV_FIELDS, main

#: A tiny but complete run: 3 epochs of 2 envs x 100 steps, 2 update passes of 2 minibatches.
TINY = ["--num-envs", "2", "--steps-per-epoch", "200", "--total-steps", "600", "--batch-size", "100",
        "--update-iters", "2", "--progress", "false"]
#: Columns that measure wall-clock time and so differ between identical runs.
TIMING = {"time", "sps"}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo and default run folders stay out of the repository


def _rows(run_dir) -> list[dict[str, str]]:
    with open(run_dir / "progress.csv", newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def kill_after_epoch_1(monkeypatch, argv: list[str]) -> int:
    """``main(argv)`` killed (KeyboardInterrupt) right after the checkpoint of epoch 1; its exit code."""
    real_save = train_mod.save_checkpoint

    def save_then_die(run_dir, state):
        real_save(run_dir, state)
        if state["epoch"] == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(train_mod, "save_checkpoint", save_then_die)
    try:
        return main(argv)
    finally:
        monkeypatch.setattr(train_mod, "save_checkpoint", real_save)


def test_table1_defaults_are_resolved_per_task():
    hop = resolve(Config())
    assert hop.run.env == "SafetyHopperVelocity-v1" and hop.run.algo == "fpo"
    assert (hop.ppo.actor_lr, hop.ppo.entropy_coef, hop.ppo.batch_size) == (3e-4, 0.01, 4000)
    assert (hop.run.num_envs, hop.run.steps_per_epoch, hop.run.total_steps) == (20, 20_000, 10_000_000)
    assert (hop.ppo.gamma, hop.ppo.cost_gamma, hop.ppo.lam, hop.ppo.clip) == (0.99, 0.95, 0.95, 0.2)
    assert (hop.ppo.target_kl, hop.ppo.max_grad_norm, hop.ppo.critic_norm_coef) == (0.02, 40.0, 0.001)
    assert (hop.fpo.eps, hop.fpo.beta_init, hop.fpo.beta_lr) == (0.1, 0.001, 0.035)
    assert hop.fpo.beta_update == "epoch"  # docs/algorithm.md, findings F-I-10
    lag = hop.lagrange
    assert (lag.lagrange_init, lag.lagrange_lr, lag.cost_limit) == (0.001, 0.035, 0)
    swim = resolve(Config(run=RunConfig(env="SafetySwimmerVelocity-v1")))
    assert (swim.ppo.actor_lr, swim.ppo.entropy_coef) == (1e-4, 0.0)
    walker = resolve(Config(run=RunConfig(env="SafetyWalker2dVelocity-v1")))
    assert (walker.ppo.actor_lr, walker.ppo.entropy_coef) == (3e-4, 0.01)


def test_every_config_field_has_a_flag_with_help(capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--env", "--algo", "--total-steps", "--run-dir", "--eps", "--beta-lr", "--feasibility",
                 "--lagrange-lr", "--actor-lr", "--hidden-sizes", "--resume", "--update-iters"):
        assert flag in text
    assert "Table 1" in text


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--env", "SafetyNopeVelocity-v1"], "unknown env 'SafetyNopeVelocity-v1'; known ids: SafetyAnt"),
        (["--algo", "trpo"], "algo must be one of fpo, ppo, ppo_lag"),
        (["--gamma", "1.5"], "--gamma must lie in (0, 1)"),
        (["--total-steps", "0"], "--total-steps must be positive"),
        (["--feasibility", "hj"], "--feasibility must be cdf or cvf"),
        (["--beta-init", "0"], "--beta-init must be positive"),
        (["--beta-update", "sometimes"], "--beta-update must be minibatch or epoch"),
        (["--feasible-mask", "gae"], "--feasible-mask must be critic, target or target_strict"),
        (["--beta-optimizer", "sgd"], "--beta-optimizer must be step or adam"),
    ],
)
def test_bad_configuration_is_a_message_not_a_traceback(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err and "Traceback" not in err


def test_bad_flag_type_is_rejected_by_the_parser(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--total-steps", "many"])
    assert exc.value.code == 2
    assert "--total-steps: expected an integer" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["fpo", "ppo", "ppo_lag"])
def test_smoke_run_writes_the_run_folder(algo, tmp_path):
    run_dir = tmp_path / algo
    assert main([*TINY, "--algo", algo, "--run-dir", str(run_dir)]) == 0
    rows = _rows(run_dir)
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2]
    assert [int(r["env_steps"]) for r in rows] == [200, 400, 600]
    assert list(rows[0]) == list(CSV_FIELDS)
    cfg = json.loads((run_dir / "config.json").read_text())
    assert cfg["run"]["algo"] == algo and cfg["ppo"]["actor_lr"] == 3e-4  # resolved
    assert (run_dir / "checkpoint.pt").exists()
    assert any((run_dir / "tb").iterdir())
    for r in rows:
        assert np.isfinite(float(r["loss_pi"])) and np.isfinite(float(r["loss_v"]))
    if algo == "fpo":
        beta = [float(r["beta"]) for r in rows]
        assert all(b2 >= b1 for b1, b2 in itertools.pairwise(beta))  # Eq. (14) never decreases
    if algo == "ppo_lag":
        assert float(rows[-1]["multiplier"]) >= 0.0


def _short_args(run_dir, total: int) -> list[str]:
    return ["--num-envs", "2", "--steps-per-epoch", "200", "--total-steps", str(total),
            "--batch-size", "100", "--update-iters", "1", "--progress", "false", "--run-dir", str(run_dir)]


def test_beta_step_once_per_epoch_equals_eq14_on_the_whole_batch(tmp_path, monkeypatch):
    """With --beta-update epoch, Eq. (14) is applied once per epoch to all samples of the epoch."""
    calls = []
    real = core.beta_increment

    def spy(f, adv_f, ratio, gamma, eps):
        calls.append(np.asarray(f).size)
        return real(f, adv_f, ratio, gamma, eps)

    monkeypatch.setattr(core, "beta_increment", spy)
    assert main([*TINY, "--beta-update", "epoch", "--run-dir", str(tmp_path / "b")]) == 0
    assert calls == [200, 200, 200]  # one call per epoch, over its 2 x 100 samples


def test_a_shortened_last_epoch_and_steps_below_one_epoch(tmp_path):
    assert main(_short_args(tmp_path / "a", 250)) == 0
    # 200 steps, then ceil(50 / 2) = 25 vector steps of 2 envs.
    assert [int(r["env_steps"]) for r in _rows(tmp_path / "a")] == [200, 250]
    assert main(_short_args(tmp_path / "b", 7)) == 0
    # Less than one epoch runs too; the count is rounded up to a multiple of num_envs.
    assert [int(r["env_steps"]) for r in _rows(tmp_path / "b")] == [8]


def test_same_seed_same_progress(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main([*TINY, "--run-dir", str(a), "--seed", "3"]) == 0
    assert main([*TINY, "--run-dir", str(b), "--seed", "3"]) == 0
    assert _without_timing(_rows(a)) == _without_timing(_rows(b))
    c = tmp_path / "c"
    assert main([*TINY, "--run-dir", str(c), "--seed", "4"]) == 0
    assert _without_timing(_rows(a)) != _without_timing(_rows(c))


def test_resume_after_a_kill_on_a_checkpoint_boundary_is_identical(tmp_path, monkeypatch):
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert main([*TINY, "--run-dir", str(full)]) == 0

    # interrupted, with a hint to --resume
    assert kill_after_epoch_1(monkeypatch, [*TINY, "--run-dir", str(cut)]) == 130
    assert len(_rows(cut)) == 2
    assert main(["--resume", str(cut)]) == 0
    assert _without_timing(_rows(cut)) == _without_timing(_rows(full))
    assert json.loads((cut / "config.json").read_text())["ppo"] == json.loads(
        (full / "config.json").read_text())["ppo"]
    a = torch.load(cut / "checkpoint.pt", weights_only=False)
    b = torch.load(full / "checkpoint.pt", weights_only=False)
    assert a["env_steps"] == b["env_steps"] == 600
    for key, tensor in a["agent"]["model"].items():
        assert torch.equal(tensor, b["agent"]["model"][key]), key


def test_resume_drops_progress_rows_past_the_checkpoint(tmp_path, monkeypatch):
    run_dir = tmp_path / "r"
    real_append = train_mod._ProgressCSV.append
    real_save = train_mod.save_checkpoint

    def save_unless_epoch_1(run_dir_, state):
        if state["epoch"] == 1:
            raise KeyboardInterrupt  # killed after writing epoch 1's row, before its checkpoint
        real_save(run_dir_, state)

    monkeypatch.setattr(train_mod, "save_checkpoint", save_unless_epoch_1)
    assert main([*TINY, "--run-dir", str(run_dir)]) == 130
    assert len(_rows(run_dir)) == 2
    monkeypatch.setattr(train_mod, "save_checkpoint", real_save)
    monkeypatch.setattr(train_mod._ProgressCSV, "append", real_append)
    assert main(["--resume", str(run_dir)]) == 0
    assert [int(r["epoch"]) for r in _rows(run_dir)] == [0, 1, 2]


def test_existing_run_folder_needs_resume(tmp_path, capsys):
    run_dir = tmp_path / "x"
    assert main([*TINY, "--run-dir", str(run_dir), "--total-steps", "200"]) == 0
    assert main([*TINY, "--run-dir", str(run_dir)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert main(["--resume", str(tmp_path / "missing")]) == 2


def test_nan_loss_stops_the_run_and_keeps_the_last_checkpoint(tmp_path, monkeypatch, capsys):
    run_dir = tmp_path / "nan"
    calls = {"n": 0}
    real = core.value_loss

    def poisoned(v_pred, v_old, adv):
        calls["n"] += 1
        out = real(v_pred, v_old, adv)
        return out * float("nan") if calls["n"] > 4 else out  # epoch 0 has 2 x 2 minibatches

    monkeypatch.setattr(core, "value_loss", poisoned)
    assert main([*TINY, "--run-dir", str(run_dir)]) == 1
    err = capsys.readouterr().err
    assert "training diverged" in err and "last good checkpoint" in err
    ckpt = torch.load(run_dir / "checkpoint.pt", weights_only=False)
    assert ckpt["epoch"] == 0
    for tensor in ckpt["agent"]["model"].values():
        assert torch.isfinite(tensor).all()


def test_evaluate_reports_both_modes(tmp_path, capsys):
    run_dir = tmp_path / "e"
    assert main([*TINY, "--run-dir", str(run_dir), "--total-steps", "200"]) == 0
    capsys.readouterr()
    assert evaluate_main([str(run_dir), "--episodes", "1"]) == 0
    out = capsys.readouterr().out
    assert "deterministic" in out and "stochastic" in out
    assert evaluate_main([str(tmp_path / "missing"), "--episodes", "1"]) == 2


def test_fpo_with_the_feasibility_terms_off_is_ppo():
    """F = 0 everywhere: alpha = (1 - 0/eps)^beta = 1, so FPO's advantage is PPO's (Sec. 4.4)."""
    cfg = resolve(Config())
    gen = torch.Generator().manual_seed(0)
    fpo = Agent(3, 1, cfg, gen)
    ppo = Agent(3, 1, resolve(Config(run=RunConfig(algo="ppo"))), gen)
    rng = np.random.default_rng(0)
    n = 64
    shared = dict(_no_rollout(n), adv_r=rng.normal(size=n), v=rng.normal(size=n), adv_r_n=rng.normal(size=n),
                  violating=np.zeros(n, bool))
    a = FeasibilityBatch(**shared, adv_f=rng.normal(size=n), f=np.zeros(n), f_weight=np.zeros(n),
                         adv_f_n=rng.normal(size=n), feasible=np.ones(n, bool))
    idx = np.arange(n)
    ppo_batch = EpochBatch(**shared)
    np.testing.assert_array_equal(fpo.policy_advantage(a, idx), ppo.policy_advantage(ppo_batch, idx))
    # and where F > eps it is -A_F (sign-corrected, see docs/findings.md)
    a = dataclasses.replace(a, f=np.full(n, 0.5), f_weight=np.full(n, 0.5), feasible=np.zeros(n, bool))
    np.testing.assert_allclose(fpo.policy_advantage(a, idx), -a.adv_f_n, rtol=0, atol=1e-12)


def _no_rollout(n: int) -> dict:
    """The batch's rollout tensors for ``n`` samples of a 3-dimensional observation and 1 action, zeros
    (for tests of the advantages alone)."""
    zeros = torch.zeros((n, 1))
    return {"obs": torch.zeros((n, 3)), "act": zeros, "logp_old": torch.zeros(n), "old_loc": zeros,
            "old_scale": torch.ones((n, 1))}


def test_config_errors_are_value_errors():
    assert issubclass(ConfigError, ValueError)


def _fpo_agent(**fpo_fields) -> Agent:
    cfg = resolve(Config())
    cfg = dataclasses.replace(cfg, fpo=dataclasses.replace(cfg.fpo, **fpo_fields))
    return Agent(3, 1, cfg, torch.Generator().manual_seed(0))


def test_feasible_mask_target_uses_the_clipped_gae_target():
    """--feasible-mask target: the region and alpha come from clip(F_phi + A_F, 0, 1), not F_phi.

    One truncated step without violation per env: Eq. (15) gives A_F = gamma * F(x') - F_phi, so
    the GAE target is gamma * F(x'). With targets (0.02, 0.15, 0.05, -0.1, 1.5), clipped to
    (0.02, 0.15, 0.05, 0, 1), eps = 0.1 and beta = 1, alpha = (0.8, 0, 0.5, 1, 0)."""
    eps, beta = 0.1, 1.0
    agent = _fpo_agent(feasible_mask="target", eps=eps, beta_init=beta)
    gamma = agent.cfg.ppo.cost_gamma
    f = np.array([0.0, 0.05, 0.3, 0.0, 0.0])
    ro = _OneTruncatedStep(f, f_next=np.array([0.02, 0.15, 0.05, -0.1, 1.5]) / gamma)
    a = agent.epoch_batch(ro)
    np.testing.assert_allclose(a.f_weight, [0.02, 0.15, 0.05, 0.0, 1.0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a.feasible, [True, False, True, True, False])
    alpha = np.array([0.8, 0.0, 0.5, 1.0, 0.0])
    idx = np.arange(f.size)
    expected = alpha * a.adv_r_n - (1 - alpha) * a.adv_f_n
    np.testing.assert_allclose(agent.policy_advantage(a, idx), expected, rtol=0, atol=1e-12)
    # The paper's mask (the default) decides on F_phi: only state 2 is outside.
    default = _fpo_agent(eps=eps, beta_init=beta).epoch_batch(ro)
    np.testing.assert_array_equal(default.feasible, [True, True, False, True, True])


class _OneTruncatedStep:
    """A rollout of one step in each of ``f.size`` envs, truncated, reward 0 and cost 0."""

    def __init__(self, f: np.ndarray, f_next: np.ndarray):
        shape = (1, f.size)
        self.f, self.f_next = f.reshape(shape), f_next.reshape(shape)
        self.cost = self.r = self.v = self.v_next = np.zeros(shape)
        self.terminated = np.zeros(shape, bool)
        self.truncated = np.ones(shape, bool)
        add_rollout_tensors(self, shape)


def add_rollout_tensors(ro, shape: tuple[int, int], obs_dim: int = 3, act_dim: int = 1) -> None:
    """Give a stand-in rollout of ``(T, n_envs)`` ``shape`` the observations, actions and Gaussian a
    :class:`~fpo_ref.deep.rollout.Rollout` has (zeros, unit std), for tests of the advantages alone."""
    ro.obs, ro.act = torch.zeros((*shape, obs_dim)), torch.zeros((*shape, act_dim))
    ro.mu = torch.zeros((*shape, act_dim))
    ro.std, ro.logp = torch.ones((*shape, act_dim)), torch.zeros(shape)


def test_beta_optimizer_adam_takes_adam_steps():
    """--beta-optimizer adam: Adam (lr = beta_lr, betas 0.9/0.999, eps 1e-8) on the gradient -g.
    The first step of Adam moves by lr * g / (g + 1e-8) after bias correction; the second by
    lr * m2_hat / (sqrt(v2_hat) + 1e-8) with m2 = 0.9*0.1*g1 + 0.1*g2 ... written out below."""
    lr = 0.035
    agent = _fpo_agent(beta_optimizer="adam", beta_lr=lr, beta_init=0.001)
    f, adv_f, ratio = np.array([0.05, 0.2]), np.array([0.01, 0.0]), np.ones(2)
    gamma = agent.cfg.ppo.cost_gamma
    g1 = 0.5 * (0.05 + 0.01 / (1 - gamma) - 0.1)  # the second sample is outside the region
    assert g1 > 0
    beta = _step_beta(agent, f, adv_f, ratio)
    assert beta == pytest.approx(0.001 + lr * g1 / (g1 + 1e-8), rel=0, abs=1e-15)
    beta1 = beta
    beta = _step_beta(agent, np.array([0.0]), np.array([0.0]), np.ones(1))  # g2 = 0: momentum carries on
    m2 = 0.9 * (0.1 * g1) / (1 - 0.9**2)
    v2 = 0.999 * (0.001 * g1**2) / (1 - 0.999**2)
    assert beta == pytest.approx(beta1 + lr * m2 / (np.sqrt(v2) + 1e-8), rel=0, abs=1e-15)
    # The plain step of Eq. (14) moves by lr * g instead.
    plain = _fpo_agent(beta_lr=lr, beta_init=0.001)
    assert _step_beta(plain, f, adv_f, ratio) == pytest.approx(0.001 + lr * g1, rel=0, abs=1e-15)


def _step_beta(agent: Agent, f: np.ndarray, adv_f: np.ndarray, ratio: np.ndarray) -> float:
    """One step of FPO's beta updater on these samples (its objective, then its optimiser); the new beta."""
    beta = agent.algorithm.beta
    beta.optimizer.step(beta.objective(f, adv_f, ratio, f <= agent.cfg.fpo.eps))
    return beta.optimizer.value


@pytest.mark.parametrize("switch", [["--feasible-mask", "target"], ["--beta-optimizer", "adam"]])
def test_ablation_switches_train_and_resume(switch, tmp_path, monkeypatch):
    """Each ablation trains; killed after the checkpoint of epoch 1 and resumed, it ends exactly as
    the uninterrupted run (the Adam state of beta is in the checkpoint)."""
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert main([*TINY, *switch, "--run-dir", str(full)]) == 0
    assert kill_after_epoch_1(monkeypatch, [*TINY, *switch, "--run-dir", str(cut)]) == 130
    assert main(["--resume", str(cut)]) == 0
    assert _without_timing(_rows(cut)) == _without_timing(_rows(full))
    beta = [float(r["beta"]) for r in _rows(full)]
    assert all(b2 >= b1 for b1, b2 in itertools.pairwise(beta))

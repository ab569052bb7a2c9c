"""Tests of ``--baseline-conventions omnisafe|ours`` and each of its switches (PPO and PPO-Lag).

Each switch is checked against an independent computation: a per-step loop written here after
OmniSafe 0.5.0's buffer (``omnisafe/common/buffer/onpolicy_buffer.py``), closed forms (the Gaussian
entropy, Adam's first step), brute force over all observations seen (the normaliser), or a
statistical bound (the bias initialisation). The preset is checked against the table in
docs/algorithm.md, and a run with the preset is checked to resume bit-identically.
"""

from __future__ import annotations

import collections
import csv
import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from fpo_ref.deep import rollout as rollout_mod
from fpo_ref.deep.agent import Agent, EpochBatch
from fpo_ref.deep.checkpoint import load_checkpoint
from fpo_ref.deep.config import (
    BASELINE_SWITCHES,
    BaselineConfig,
    Config,
    ConfigError,
    PPOConfig,
    RunConfig,
    build_parser,
    config_from_args,
    config_from_dict,
    resolve,
)
from fpo_ref.deep.rollout import Rollout
from fpo_ref.deep.train import main

from .test_train import add_rollout_tensors, kill_after_epoch_1

DOCS = Path(__file__).resolve().parents[2] / "docs" / "algorithm.md"
#: float64 loops against float64 scans: only summation-order rounding (a few ulps of values O(10)).
ATOL = 1e-12
#: A tiny but complete run, as in test_train.py: 3 epochs of 2 envs x 100 steps.
TINY = ["--num-envs", "2", "--steps-per-epoch", "200", "--total-steps", "600", "--batch-size", "100",
        "--update-iters", "2", "--progress", "false"]
TIMING = {"time", "sps"}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _agent(algo: str = "ppo_lag", obs_dim: int = 3, act_dim: int = 2, seed: int = 0, ppo: dict | None = None,
           **baseline) -> Agent:
    cfg = resolve(Config(run=RunConfig(algo=algo)))
    cfg = dataclasses.replace(cfg, baseline=dataclasses.replace(cfg.baseline, **baseline),
                              ppo=dataclasses.replace(cfg.ppo, **(ppo or {})))
    return Agent(obs_dim, act_dim, cfg, torch.Generator().manual_seed(seed))


class _Episodes:
    """A ``(T, n_envs)`` rollout with random costs, values and episode ends (both kinds)."""

    def __init__(self, rng: np.random.Generator, t: int = 40, n: int = 3):
        shape = (t, n)
        self.r = rng.normal(size=shape)
        self.cost = (rng.random(shape) < 0.3).astype(np.float64) * rng.integers(1, 3, size=shape)
        self.v, self.v_next = rng.normal(size=shape), rng.normal(size=shape)
        self.f, self.f_next = rng.normal(size=shape), rng.normal(size=shape)
        end = rng.random(shape) < 0.12
        self.terminated = end & (rng.random(shape) < 0.5)
        self.truncated = end & ~self.terminated
        # Within an episode the next value is the next step's (as a rollout records them); the
        # final observation's value only at an episode end and at the epoch's end.
        inside = ~end[:-1]
        self.v_next[:-1][inside] = self.v[1:][inside]
        self.f_next[:-1][inside] = self.f[1:][inside]
        add_rollout_tensors(self, shape)


def _omnisafe_cost_gae(ro: _Episodes, gamma: float, lam: float) -> np.ndarray:
    """OmniSafe's per-path cost GAE, step by step: each env's steps are cut into paths at every
    episode end and at the epoch's end; the path's last value is 0 after a termination, else the
    value at the next observation (``onpolicy_adapter.py`` lines 106-131); then
    ``δ_t = c_t + γ V_{t+1} - V_t`` and ``A_t = δ_t + γ λ A_{t+1}`` within the path
    (``onpolicy_buffer.py`` lines 178-181, 301-302), one ``γ`` for reward and cost."""
    t_len, n = ro.cost.shape
    adv = np.zeros((t_len, n))
    for env in range(n):
        start = 0
        for t in range(t_len):
            if not (ro.terminated[t, env] or ro.truncated[t, env] or t == t_len - 1):
                continue
            last = 0.0 if ro.terminated[t, env] else ro.f_next[t, env]
            values = [*ro.f[start:t + 1, env], last]
            running = 0.0
            for k in range(t, start - 1, -1):
                delta = ro.cost[k, env] + gamma * values[k - start + 1] - values[k - start]
                running = delta + gamma * lam * running
                adv[k, env] = running
            start = t + 1
    return adv


def test_cost_gae_with_the_reward_gamma_and_centred_matches_a_per_step_loop():
    rng = np.random.default_rng(1)
    ro = _Episodes(rng)
    agent = _agent()  # the default: OmniSafe's conventions
    ppo = agent.cfg.ppo
    assert (ppo.gamma, ppo.cost_gamma) == (0.99, 0.95)
    a = agent.epoch_batch(ro)
    expected = _omnisafe_cost_gae(ro, ppo.gamma, ppo.lam_c).reshape(-1)
    np.testing.assert_allclose(a.adv_c, expected, rtol=0, atol=ATOL)
    np.testing.assert_allclose(a.adv_c_n, expected - expected.mean(), rtol=0, atol=ATOL)
    assert abs(a.adv_c_n.std() - 1.0) > 0.05  # only centred: not scaled to unit spread
    # The reward advantage is standardised either way (onpolicy_buffer.py lines 233-234).
    assert a.adv_r_n.mean() == pytest.approx(0.0, abs=1e-12) and a.adv_r_n.std() == pytest.approx(1.0, 1e-6)
    # The cost critic regresses on the same (uncentred) GAE target as OmniSafe's target_value_c.
    np.testing.assert_allclose(a.cost_v + a.adv_c, ro.f.reshape(-1) + expected, rtol=0, atol=ATOL)


def test_our_conventions_discount_the_cost_with_cost_gamma_and_standardise():
    rng = np.random.default_rng(2)
    ro = _Episodes(rng)
    agent = _agent(cost_gae_gamma="cost", cost_adv_norm="standardize")
    ppo = agent.cfg.ppo
    a = agent.epoch_batch(ro)
    expected = _omnisafe_cost_gae(ro, ppo.cost_gamma, ppo.lam_c).reshape(-1)
    np.testing.assert_allclose(a.adv_c, expected, rtol=0, atol=ATOL)
    np.testing.assert_allclose(a.adv_c_n, (expected - expected.mean()) / (expected.std() + 1e-8),
                               rtol=0, atol=ATOL)
    # Each switch alone: the reward gamma with standardisation.
    mixed = _agent(cost_gae_gamma="reward", cost_adv_norm="standardize").epoch_batch(ro)
    other = _omnisafe_cost_gae(ro, ppo.gamma, ppo.lam_c).reshape(-1)
    np.testing.assert_allclose(mixed.adv_c_n, (other - other.mean()) / (other.std() + 1e-8),
                               rtol=0, atol=ATOL)


def test_without_adv_normalize_the_cost_advantage_is_raw_under_both_conventions():
    rng = np.random.default_rng(3)
    ro = _Episodes(rng)
    for norm in ("center", "standardize"):
        agent = _agent(cost_adv_norm=norm, ppo={"adv_normalize": False})
        a = agent.epoch_batch(ro)
        np.testing.assert_array_equal(a.adv_c_n, a.adv_c)


def test_lagrange_cost_window_is_the_mean_of_the_last_episodes_across_epochs():
    """J_c over the last N finished episodes, as OmniSafe's logger deque (maxlen 50) and
    ppo_lag.py line 73; the first Adam step is lr * g / (|g| + 1e-8) with g = J_c - limit."""
    window = 5
    agent = _agent(lagrange_cost_window=window)
    reference: collections.deque[float] = collections.deque(maxlen=window)
    rng = np.random.default_rng(4)
    for _ in range(6):
        costs = list(rng.integers(0, 20, size=int(rng.integers(1, 4))).astype(float))
        reference.extend(costs)
        j_c = agent.algorithm.multiplier.window.cost(float(np.mean(costs)), costs)
        assert j_c == pytest.approx(np.mean(reference), abs=1e-12)
    # 0 (ours): the epoch's mean, whatever came before.
    ours = _agent(lagrange_cost_window=0)
    assert ours.algorithm.multiplier.window.cost(3.5, [1.0, 6.0]) == 3.5
    # The step: J_c from the window, one Adam step from 0.001 with lr 0.035.
    lag = _agent(lagrange_cost_window=2)
    lag.update_multiplier(4.0, [4.0])
    lam1 = lag.algorithm.multiplier.value
    assert lam1 == pytest.approx(0.001 + 0.035 * 4.0 / (4.0 + 1e-8), abs=1e-7)  # float32 parameter
    lag.update_multiplier(0.0, [0.0, 0.0])  # the window is now (0, 0): g = 0, Adam's momentum carries on
    m2 = 0.9 * 0.1 * 4.0 / (1 - 0.9**2)
    v2 = 0.999 * 0.001 * 16.0 / (1 - 0.999**2)
    lam2 = lam1 + 0.035 * m2 / (math.sqrt(v2) + 1e-8)
    assert lag.algorithm.multiplier.value == pytest.approx(lam2, abs=1e-6)
    assert lag.algorithm.multiplier.window.costs == [0.0, 0.0]


def _one_batch(agent: Agent, obs_dim: int, act_dim: int, n: int = 16) -> EpochBatch:
    rng = np.random.default_rng(5)
    obs = torch.as_tensor(rng.normal(size=(n, 1, obs_dim)), dtype=torch.float32)
    with torch.no_grad():
        dist = agent.actor.distribution(obs)
        act = dist.mean + dist.stddev * torch.as_tensor(rng.normal(size=(n, 1, act_dim)), dtype=torch.float32)
        logp = dist.log_prob(act).sum(-1)
    zeros = np.zeros((n, 1))
    ro = Rollout(obs, act, logp, dist.mean, dist.stddev, r=zeros, cost=zeros, terminated=zeros.astype(bool),
                 truncated=zeros.astype(bool), v=zeros, v_next=zeros, f=zeros, f_next=zeros)
    return agent.epoch_batch(ro)  # zero rewards: zero advantages


@pytest.mark.parametrize(("reduce", "dims"), [("sum", 3), ("mean", 1)])
def test_entropy_bonus_is_summed_or_averaged_over_action_dimensions(reduce, dims):
    """With zero advantages the policy loss is -coef * bonus; at log std s the Gaussian's entropy
    per dimension is 1/2 + log(2 pi)/2 + s (closed form)."""
    obs_dim, act_dim = 4, 3
    agent = _agent("ppo", obs_dim, act_dim, entropy_reduce=reduce, ppo={"update_iters": 1, "batch_size": 64})
    log_std = float(agent.actor.log_std[0].detach())
    a = _one_batch(agent, obs_dim, act_dim)
    out = agent.update(a, np.random.default_rng(0))
    per_dim = 0.5 + 0.5 * math.log(2 * math.pi) + log_std
    coef = agent.cfg.ppo.entropy_coef
    assert coef == 0.01
    assert out["loss_pi"] == pytest.approx(-coef * dims * per_dim, abs=1e-7)  # float32 network
    assert out["entropy"] == pytest.approx(act_dim * per_dim, abs=1e-6)  # logged: the full entropy


def _linears(agent: Agent):
    for net in (agent.actor.mean, agent.v.net, agent.cost_critic.net):
        yield from (m for m in net if isinstance(m, torch.nn.Linear))


def test_bias_init_uniform_is_torchs_default_and_zeros_is_ours():
    """U(-b, b) with b = 1/sqrt(fan_in): every bias within b, and E[(bias/b)^2] = 1/3; over the
    ~400 biases of the three networks the sample mean of (bias/b)^2 has std sqrt(4/45/400) = 0.015,
    so a 5-sigma tolerance is 0.075."""
    agent = _agent(obs_dim=11, act_dim=3, bias_init="uniform")
    scaled = []
    for lin in _linears(agent):
        bound = 1.0 / math.sqrt(lin.in_features)
        b = lin.bias.detach().double().numpy()
        assert np.all(np.abs(b) <= bound)
        scaled.extend((b / bound) ** 2)
    assert len(scaled) > 380
    assert np.mean(scaled) == pytest.approx(1 / 3, abs=5 * math.sqrt(4 / 45 / len(scaled)))
    for lin in _linears(_agent(obs_dim=11, act_dim=3, bias_init="zeros")):
        assert torch.count_nonzero(lin.bias) == 0
    # The weights are drawn before the biases from the same generator, so they do not change.
    for u, z in zip(_linears(agent), _linears(_agent(obs_dim=11, act_dim=3, bias_init="zeros")), strict=True):
        torch.testing.assert_close(u.weight, z.weight, rtol=0, atol=0)


def test_omnisafe_observation_normaliser_matches_brute_force_over_all_observations_seen():
    """OmniSafe's Normalizer: raw while at most one observation is seen, then
    clip((x - mean) / max(std_unbiased, 0.01), -5, 5) with statistics that include x."""
    agent = _agent(obs_dim=3, obs_norm="omnisafe")
    rng = np.random.default_rng(6)
    seen: list[np.ndarray] = []
    first = rng.normal(size=(1, 3))
    seen.extend(first)
    np.testing.assert_allclose(agent.observe(first).numpy(), first, rtol=1e-6)
    for step in range(30):
        batch = rng.normal(loc=[0.0, 3.0, 1.0], scale=[1.0, 20.0, 1e-4], size=(4, 3))
        batch[:, 2] = 1.0 + 1e-4 * step  # a nearly constant feature: the 0.01 floor
        seen.extend(batch)
        out = agent.observe(batch).numpy()
        all_seen = np.array(seen)
        std = np.maximum(all_seen.std(axis=0, ddof=1), 1e-2)
        expected = np.clip((batch - all_seen.mean(axis=0)) / std, -5, 5)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-5)  # float32 output
    extreme = np.array([[100.0, 3.0, 1.0]])
    assert agent.observe(extreme, update=False).numpy()[0, 0] == 5.0
    # Ours clips at 10 and uses the population std.
    ours = _agent(obs_dim=3, obs_norm="ours")
    for batch in np.array(seen[1:]).reshape(-1, 4, 3)[:5]:
        ours.observe(batch)
    assert ours.observe(extreme, update=False).numpy()[0, 0] == 10.0


def test_initial_log_std_is_omnisafes_zero_for_the_baselines_and_ours_for_fpo():
    assert torch.all(_agent("ppo_lag").actor.log_std == 0.0)
    # A resolved value is kept: the preset fills only what is still None.
    assert torch.all(_agent("ppo", baseline_conventions="ours").actor.log_std == 0.0)
    fpo = Agent(3, 2, resolve(Config()), torch.Generator().manual_seed(0))
    assert torch.all(fpo.actor.log_std == -0.5)
    ours = resolve(Config(run=RunConfig(algo="ppo"), baseline=BaselineConfig(baseline_conventions="ours")))
    assert ours.ppo.init_log_std == -0.5
    given = resolve(Config(run=RunConfig(algo="ppo"), ppo=PPOConfig(init_log_std=-1.0)))
    assert given.ppo.init_log_std == -1.0


def _documented_preset() -> dict[str, tuple[str, str]]:
    """``field: (omnisafe, ours)`` from the conventions table of docs/algorithm.md, whose last
    column reads ``--flag omnisafe-value / ours-value``."""
    text = DOCS.read_text(encoding="utf-8")
    section = text.split("## Baseline conventions", 1)[1].split("\n## ", 1)[0]
    preset = {}
    for line in section.splitlines():
        m = re.search(r"\| `--([a-z-]+) ([^`]+)` / `([^`]+)` \|\s*$", line)
        if m:
            preset[m.group(1).replace("-", "_")] = (m.group(2), m.group(3))
    return preset


def test_the_preset_resolves_as_docs_algorithm_md_documents():
    preset = _documented_preset()
    assert set(preset) == {*BASELINE_SWITCHES, "init_log_std"}
    for algo in ("ppo", "ppo_lag"):
        for which, conventions in enumerate(("omnisafe", "ours")):
            argv = ["--algo", algo] + ([] if which == 0 else ["--baseline-conventions", "ours"])
            cfg = resolve(config_from_args(build_parser().parse_args(argv)))
            assert cfg.baseline.baseline_conventions == conventions  # omnisafe is the default
            for name, values in preset.items():
                got = cfg.ppo.init_log_std if name == "init_log_std" else getattr(cfg.baseline, name)
                assert str(got) == values[which] or got == type(got)(values[which]), (algo, name)
    # The paper's FPO takes ours, whatever the preset's default for the baselines.
    fpo = resolve(Config())
    assert fpo.baseline.baseline_conventions == "ours" and fpo.ppo.init_log_std == -0.5
    assert all(getattr(fpo.baseline, n) == v[1] for n, v in BASELINE_SWITCHES.items())


def test_a_given_switch_overrides_the_preset_and_bad_values_are_refused():
    args = build_parser().parse_args(["--algo", "ppo_lag", "--cost-adv-norm", "standardize",
                                      "--lagrange-cost-window", "0"])
    cfg = resolve(config_from_args(args))
    assert cfg.baseline.cost_adv_norm == "standardize" and cfg.baseline.lagrange_cost_window == 0
    assert cfg.baseline.cost_gae_gamma == "reward"  # the rest from the preset
    bad = [(dict(baseline_conventions="openai"), "--baseline-conventions must be one of omnisafe, ours"),
           (dict(cost_adv_norm="scale"), "--cost-adv-norm must be standardize or center"),
           (dict(lagrange_cost_window=-1), "--lagrange-cost-window must be a non-negative integer"),
           (dict(entropy_reduce="max"), "--entropy-reduce must be sum or mean")]
    for fields, message in bad:
        with pytest.raises(ConfigError, match=re.escape(message)):
            resolve(Config(run=RunConfig(algo="ppo_lag"), baseline=BaselineConfig(**fields)))
    # FPO has no cost GAE of PPO-Lag's kind and no episode window (test_released_conventions.py
    # checks the conventions it has).
    for fields in (dict(cost_gae_gamma="reward"), dict(lagrange_cost_window=50),
                   dict(baseline_conventions="omnisafe", cost_adv_norm="center")):
        with pytest.raises(ConfigError, match="not a convention of FPO"):
            resolve(Config(baseline=BaselineConfig(**fields)))


def test_configs_written_before_the_switches_resume_with_our_conventions():
    old = {"run": {"algo": "ppo_lag"}, "ppo": {"init_log_std": -0.5}}
    cfg = resolve(config_from_dict(old, saved=True))
    assert cfg.baseline.baseline_conventions == "ours" and cfg.ppo.init_log_std == -0.5
    assert all(getattr(cfg.baseline, n) == v[1] for n, v in BASELINE_SWITCHES.items())
    # Unsaved (a new run): the default preset.
    assert resolve(config_from_dict({"run": {"algo": "ppo_lag"}})).baseline.baseline_conventions == "omnisafe"


def _rows(run_dir):
    with open(run_dir / "progress.csv", newline="", encoding="utf-8") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


def test_ppo_lag_with_the_preset_trains_records_its_switches_and_resumes_exactly(tmp_path, monkeypatch):
    """A window of 3 episodes spans epochs, so the resumed run needs it from the checkpoint. The
    first env's steps cost 1 more than the task's (a tiny random run rarely costs anything), so
    that J_c > 0 and the multiplier moves."""
    real_costs = rollout_mod.step_costs

    def costly(info, done, n_envs):
        cost = real_costs(info, done, n_envs)
        cost[0] += 1.0
        return cost

    monkeypatch.setattr(rollout_mod, "step_costs", costly)
    full, cut = tmp_path / "full", tmp_path / "cut"
    args = [*TINY, "--algo", "ppo_lag", "--lagrange-cost-window", "3"]
    assert main([*args, "--run-dir", str(full)]) == 0
    saved = json.loads((full / "config.json").read_text())
    assert saved["baseline"] == {"baseline_conventions": "omnisafe", "cost_gae_gamma": "reward",
                                 "cost_adv_norm": "center", "lagrange_cost_window": 3,
                                 "entropy_reduce": "mean", "bias_init": "uniform", "obs_norm": "omnisafe"}
    assert saved["ppo"]["init_log_std"] == 0.0
    assert kill_after_epoch_1(monkeypatch, [*args, "--run-dir", str(cut)]) == 130
    assert main(["--resume", str(cut)]) == 0
    assert _rows(cut) == _rows(full)
    multipliers = [float(r["multiplier"]) for r in _rows(full)]
    assert multipliers[0] > 0.001 and multipliers[0] < multipliers[1] < multipliers[2]  # J_c > 0
    window = load_checkpoint(full)["agent"]["multiplier"]["cost_window"]
    assert len(window) == 3 and max(window) > 0

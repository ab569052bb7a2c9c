"""The OmniSafe conventions of the released FPO (``--variant released``) and each alone for FPO.

The release's FPO inherits OmniSafe 0.5.0's update loop (docs/released_code.md): the entropy bonus
averaged over action dimensions, torch's default biases, OmniSafe's observation normaliser and an
initial log std of 0. ``--variant released`` presets them; each is a switch of its own for FPO.
Checked here: the preset against the table of docs/algorithm.md, that each switch changes what it
should and nothing else (the resolved config, and the initial networks), each against an
independent computation (closed-form entropy, a statistical bound on the biases, brute force over
all observations seen), and that each trains and resumes bit-identically.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.config import (
    BASELINE_INIT_LOG_STD,
    BASELINE_SWITCHES,
    FPO_CONVENTIONS,
    Config,
    ConfigError,
    build_parser,
    config_from_args,
    config_to_dict,
    resolve,
)
from fpo_ref.deep.rollout import Rollout
from fpo_ref.deep.train import main

from .test_train import TINY, _rows, _without_timing, kill_after_epoch_1

DOCS = Path(__file__).resolve().parents[2] / "docs" / "algorithm.md"

#: Each convention alone for FPO: the flag that turns it to OmniSafe's value.
ALONE = {
    "entropy_reduce": ["--entropy-reduce", "mean"],
    "bias_init": ["--bias-init", "uniform"],
    "obs_norm": ["--obs-norm", "omnisafe"],
    "init_log_std": ["--init-log-std", "0"],
}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _resolve(*argv: str) -> Config:
    return resolve(config_from_args(build_parser().parse_args(list(argv))))


def _flat(cfg: Config) -> dict[str, object]:
    return {f"{g}.{k}": v for g, part in config_to_dict(cfg).items() for k, v in part.items()}


def _documented_release_column() -> dict[str, str]:
    """``field: value`` of the release's FPO from the conventions table of docs/algorithm.md, whose
    rows end ``| release's FPO | --flag omnisafe / ours |``; ``n/a`` where FPO has no such part."""
    text = DOCS.read_text(encoding="utf-8")
    section = text.split("## Baseline conventions", 1)[1].split("\n## ", 1)[0]
    column = {}
    for line in section.splitlines():
        m = re.search(r"\| ([^|]+) \| `--([a-z-]+) [^`]+` / `[^`]+` \|\s*$", line)
        if m:
            cell = m.group(1).strip()
            value = re.match(r"`([^`]+)`|(n/a)", cell)
            assert value, f"the release's cell of --{m.group(2)} starts with neither `value` nor n/a: {cell}"
            column[m.group(2).replace("-", "_")] = value.group(1) or "n/a"
    return column


# ---- the preset ------------------------------------------------------------------------------
def test_the_release_column_of_docs_algorithm_md_is_what_the_preset_resolves():
    column = _documented_release_column()
    assert set(column) == {*BASELINE_SWITCHES, "init_log_std"}
    assert {k for k, v in column.items() if v != "n/a"} == {*FPO_CONVENTIONS, "init_log_std"}
    released = _resolve("--variant", "released")
    assert released.baseline.baseline_conventions == "omnisafe"
    for name in FPO_CONVENTIONS:
        assert str(getattr(released.baseline, name)) == column[name], name
    assert released.ppo.init_log_std == float(column["init_log_std"]) == BASELINE_INIT_LOG_STD[0]
    # FPO has no cost GAE of PPO-Lag's kind and no episode window: ours, whatever the preset.
    for name in set(BASELINE_SWITCHES) - set(FPO_CONVENTIONS):
        assert getattr(released.baseline, name) == BASELINE_SWITCHES[name][1], name


def test_the_papers_fpo_keeps_ours_and_the_old_released_set_is_one_flag_away():
    paper = _resolve()
    assert paper.baseline.baseline_conventions == "ours" and paper.ppo.init_log_std == -0.5
    assert all(getattr(paper.baseline, n) == v[1] for n, v in BASELINE_SWITCHES.items())
    # The release's switches on our conventions (the runs of results/full_budget called
    # fpo-released): everything as --variant released except the conventions.
    old = _flat(_resolve("--variant", "released", "--baseline-conventions", "ours"))
    new = _flat(_resolve("--variant", "released"))
    differ = {k for k in new if old[k] != new[k]}
    assert differ == {"baseline.baseline_conventions", "ppo.init_log_std",
                      *(f"baseline.{n}" for n in FPO_CONVENTIONS)}
    assert _flat(_resolve("--variant", "paper", "--baseline-conventions", "omnisafe")) == {
        **_flat(paper), **{k: new[k] for k in differ}}


@pytest.mark.parametrize("name", list(ALONE))
def test_each_convention_alone_changes_only_its_field(name):
    for variant, start in (("paper", "ours"), ("released", "omnisafe")):
        base = _flat(_resolve("--variant", variant))
        flag, value = ALONE[name]
        if start == "omnisafe":  # from the release, turn it back to ours
            value = str(BASELINE_INIT_LOG_STD[1] if name == "init_log_std" else BASELINE_SWITCHES[name][1])
        alone = _flat(_resolve("--variant", variant, flag, value))
        key = "ppo.init_log_std" if name == "init_log_std" else f"baseline.{name}"
        assert {k for k in base if base[k] != alone[k]} == {key}, (variant, name)


def test_switches_fpo_does_not_have_are_refused_by_name():
    for argv, flag in ((["--cost-gae-gamma", "reward"], "--cost-gae-gamma reward"),
                       (["--lagrange-cost-window", "50"], "--lagrange-cost-window 50")):
        with pytest.raises(ConfigError, match=re.escape(flag) + ": not a convention of FPO"):
            _resolve("--variant", "released", *argv)
    with pytest.raises(ConfigError, match="--baseline-conventions must be one of omnisafe, ours"):
        _resolve("--baseline-conventions", "released")


# ---- each convention changes what it should ----------------------------------------------------
def _agent(*argv: str, obs_dim: int = 11, act_dim: int = 3, seed: int = 0) -> Agent:
    return Agent(obs_dim, act_dim, _resolve(*argv), torch.Generator().manual_seed(seed))


def _linears(net: torch.nn.Module):
    return [m for m in net.modules() if isinstance(m, torch.nn.Linear)]


def test_bias_init_draws_every_networks_biases_the_recovery_critics_last():
    """U(-b, b), b = 1/sqrt(fan_in): all within b and E[(bias/b)^2] = 1/3; over the ~520 biases of
    the four networks the sample mean of (bias/b)^2 has std sqrt(4/45/520) = 0.013 (5 sigma: 0.065)."""
    release = _agent("--variant", "released")
    nets = (release.actor.mean, release.v.net, release.feasibility_critic.net, release.recovery_critic.net)
    scaled = []
    for lin in (lin for net in nets for lin in _linears(net)):
        bound = 1.0 / math.sqrt(lin.in_features)
        b = lin.bias.detach().double().numpy()
        assert np.all(np.abs(b) <= bound)
        scaled.extend((b / bound) ** 2)
    assert len(scaled) > 500
    assert np.mean(scaled) == pytest.approx(1 / 3, abs=5 * math.sqrt(4 / 45 / len(scaled)))
    zeros = _agent("--variant", "released", "--bias-init", "zeros")
    for other in (zeros.actor.mean, zeros.v.net, zeros.feasibility_critic.net, zeros.recovery_critic.net):
        for z in _linears(other):
            assert torch.count_nonzero(z.bias) == 0
    # The other networks' weights come first, so they are as with zero biases; R_psi (weights,
    # then biases) comes last, so the other networks are as without it, biases included.
    without = _agent("--variant", "released", "--recovery-critic", "false")
    for net, z, w in zip(nets[:3], (zeros.actor.mean, zeros.v.net, zeros.feasibility_critic.net),
                         (without.actor.mean, without.v.net, without.feasibility_critic.net), strict=True):
        for u, lz, lw in zip(_linears(net), _linears(z), _linears(w), strict=True):
            assert torch.equal(u.weight, lz.weight) and torch.equal(u.weight, lw.weight)
            assert torch.equal(u.bias, lw.bias)


def test_initial_log_std_of_the_release_is_zero_and_nothing_else_moves():
    release, ours = _agent("--variant", "released"), _agent("--variant", "released", "--init-log-std", "-0.5")
    assert torch.all(release.actor.log_std == 0.0) and torch.all(ours.actor.log_std == -0.5)
    a, b = release.state_dict(), ours.state_dict()
    assert {k for k in a if not torch.equal(a[k], b[k])} == {"actor.log_std"}


def test_entropy_bonus_of_fpo_is_averaged_over_action_dimensions_under_the_release():
    """With zero advantages FPO's policy loss is -coef * bonus (the mix of zeros is zero, also after
    the release's standardisation); the Gaussian entropy per dimension at log std s is
    1/2 + log(2 pi)/2 + s (closed form): the bonus is that under ``mean``, act_dim times it under
    ``sum``."""
    obs_dim, act_dim, n = 4, 3, 16
    cases = ((["--variant", "released"], 1), (["--variant", "released", "--entropy-reduce", "sum"], 3),
             (["--variant", "paper", "--entropy-reduce", "mean"], 1), (["--variant", "paper"], 3))
    for argv, dims in cases:
        agent = _agent(*argv, "--entropy-coef", "0.01", "--update-iters", "1", "--batch-size", "64",
                       obs_dim=obs_dim, act_dim=act_dim)
        rng = np.random.default_rng(5)
        obs = torch.as_tensor(rng.normal(size=(n, 1, obs_dim)), dtype=torch.float32)
        with torch.no_grad():
            dist = agent.actor.distribution(obs)
            noise = torch.as_tensor(rng.normal(size=(n, 1, act_dim)), dtype=torch.float32)
            act = dist.mean + dist.stddev * noise
            logp = dist.log_prob(act).sum(-1)
        zeros = np.zeros((n, 1))
        ro = Rollout(obs, act, logp, dist.mean, dist.stddev, r=zeros, cost=zeros,
                     terminated=zeros.astype(bool), truncated=zeros.astype(bool), v=zeros, v_next=zeros,
                     f=zeros, f_next=zeros, rc=zeros, rc_next=zeros)
        a = agent.epoch_batch(ro)  # zero rewards, costs and critic values: zero advantages
        log_std = float(agent.actor.log_std[0].detach())
        out = agent.update(a, np.random.default_rng(0))
        per_dim = 0.5 + 0.5 * math.log(2 * math.pi) + log_std
        assert out["loss_pi"] == pytest.approx(-0.01 * dims * per_dim, abs=1e-7), argv  # float32 network
        assert out["entropy"] == pytest.approx(act_dim * per_dim, abs=1e-6)  # logged: the full entropy


def test_release_normalises_observations_as_omnisafe_by_brute_force():
    """OmniSafe's Normalizer: raw while at most one observation is seen, then
    clip((x - mean) / max(std_unbiased, 0.01), -5, 5) with statistics that include x."""
    agent = _agent("--variant", "released", obs_dim=3)
    rng = np.random.default_rng(7)
    first = rng.normal(size=(1, 3))
    seen = list(first)
    np.testing.assert_allclose(agent.observe(first).numpy(), first, rtol=1e-6)
    for _ in range(10):
        batch = rng.normal(loc=[0.0, 3.0, -1.0], scale=[1.0, 30.0, 1e-3], size=(4, 3))
        seen.extend(batch)
        every = np.array(seen)
        expected = np.clip((batch - every.mean(axis=0)) / np.maximum(every.std(axis=0, ddof=1), 1e-2), -5, 5)
        np.testing.assert_allclose(agent.observe(batch).numpy(), expected, rtol=0, atol=1e-5)  # float32
    paper = _agent("--variant", "released", "--obs-norm", "ours", obs_dim=3)
    for batch in np.array(seen[1:]).reshape(-1, 4, 3):
        paper.observe(batch)
    assert paper.observe(np.array([[1e3, 0.0, 0.0]]), update=False).numpy()[0, 0] == 10.0  # ours clips at 10


# ---- training and resume -----------------------------------------------------------------------
@pytest.mark.parametrize("name", list(ALONE))
def test_each_convention_alone_trains_and_resumes_bit_identically(name, tmp_path, monkeypatch):
    flags = ALONE[name]
    full, cut = tmp_path / "full", tmp_path / "cut"
    assert main([*TINY, *flags, "--run-dir", str(full)]) == 0
    assert kill_after_epoch_1(monkeypatch, [*TINY, *flags, "--run-dir", str(cut)]) == 130
    assert main(["--resume", str(cut)]) == 0
    assert _without_timing(_rows(cut)) == _without_timing(_rows(full))
    a = torch.load(cut / "checkpoint.pt", weights_only=False)["agent"]["model"]
    b = torch.load(full / "checkpoint.pt", weights_only=False)["agent"]["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    # and it is not the paper's FPO: the runs differ
    paper = tmp_path / "paper"
    assert main([*TINY, "--run-dir", str(paper)]) == 0
    assert _without_timing(_rows(paper)) != _without_timing(_rows(full))


def test_dataclass_fields_of_the_preset_are_all_filled():
    cfg = _resolve("--variant", "released")
    assert all(v is not None for v in dataclasses.asdict(cfg.baseline).values())


def test_released_runs_written_before_the_complete_release_resume_as_they_ran():
    """The committed fpo-released runs of results/full_budget predate the conventions and
    --standardize-recovery: read as saved configs they keep our conventions and a raw A_R."""
    from fpo_ref.deep.checkpoint import read_config_json
    from fpo_ref.deep.config import config_from_dict

    folders = sorted((DOCS.parents[1] / "results" / "full_budget" / "data").glob("*/fpo-released-seed*"))
    assert len(folders) >= 4
    for folder in folders:
        saved = read_config_json(folder)
        assert "standardize_recovery" not in saved["fpo"]
        cfg = resolve(config_from_dict(saved, saved=True))
        assert cfg.fpo.variant == "released" and cfg.fpo.recovery_critic
        assert cfg.fpo.standardize_recovery is False and cfg.baseline.baseline_conventions == "ours"
        assert cfg.ppo.init_log_std == -0.5 and cfg.baseline.entropy_reduce == "sum"
    # A new run of the variant is the complete release.
    assert _resolve("--variant", "released").fpo.standardize_recovery is True

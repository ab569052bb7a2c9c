"""``Agent.update`` against a reference copy of the update it replaced, bit for bit.

The reference below is the update loop before its cost was cut: a ``torch.distributions.Normal``
per minibatch, the L2 penalty through autograd, ``nn.utils.clip_grad_norm_``, Adam's default
step, advanced indexing, ``Ā`` recomputed per minibatch, ``kl_divergence``, a fresh forward pass
for the epoch-end ratio. Both run from the same agent state on the same fixed batch (two epochs,
several passes of several minibatches); parameters, optimiser states, ``β``, the multipliers and
every reported number must be equal, exactly. The pieces of the cheaper step are checked on their
own too: the gradient clip and Adam's multi-tensor step against torch's.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import torch
from torch import nn

from fpo_ref import core
from fpo_ref.deep.agent import Agent, TrainingDiverged, _adam_step, _clip_grad_norm_
from fpo_ref.deep.config import BaselineConfig, Config, FPOConfig, PPOConfig, RunConfig, resolve
from fpo_ref.deep.rollout import Rollout

OBS_DIM, ACT_DIM, T, N_ENVS = 5, 3, 30, 4  # 120 samples: minibatches of 32, the last of 24


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # training's --torch-threads 1 (conftest.py)


# ---- the reference ----------------------------------------------------------------------------
def _reference_critic_step(agent: Agent, critic, opt, loss) -> float:
    ppo = agent.cfg.ppo
    loss = loss + ppo.critic_norm_coef * sum((p**2).sum() for p in critic.net.parameters())
    if not torch.isfinite(loss):
        raise TrainingDiverged(f"critic loss is {float(loss.detach())}")
    opt.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(critic.parameters(), ppo.max_grad_norm)
    opt.step()
    return float(loss.detach())


def _reference_update(self: Agent, a, rng: np.random.Generator) -> dict[str, float]:
    """Reference: ``Agent.update`` as it was (``self`` is the agent; its networks, optimisers and
    scalars are reached by their names, the algorithm's switches read from the config)."""
    ppo, fpo, algo = self.cfg.ppo, self.cfg.fpo, self.cfg.run.algo
    cdf = algo == "fpo" and fpo.feasibility == "cdf"
    obs, act, logp_old = a.obs, a.act, a.logp_old
    old_dist = torch.distributions.Normal(a.old_loc, a.old_scale, validate_args=False)
    # The second critic (FPO's F_phi, PPO-Lag's cost critic) and the recovery critic, with their data.
    second = {"fpo": ("feasibility_critic", "f", "adv_f"),
              "ppo_lag": ("cost_critic", "cost_v", "adv_c")}.get(algo)
    rc = getattr(self, "recovery_critic", None)
    opts = {c.name: c.opt for c in self.critics_trained}
    t = {k: torch.as_tensor(getattr(a, k), dtype=torch.float32) for k in ("adv_r", "v")}
    if second is not None:
        t["f"], t["adv_f"] = (torch.as_tensor(getattr(a, k), dtype=torch.float32) for k in second[1:])
    if rc is not None:
        t["rc"], t["adv_rc"] = (torch.as_tensor(x, dtype=torch.float32) for x in (a.rec, a.adv_rec))
    n = obs.shape[0]
    batch = min(ppo.batch_size, n)
    sums = dict.fromkeys(("loss_pi", "loss_v", "loss_f", "loss_rc", "clip_frac", "entropy"), 0.0)
    steps = iters = 0
    kl = 0.0
    for _ in range(ppo.update_iters):
        iters += 1
        perm = rng.permutation(n)
        for start in range(0, n, batch):
            idx = perm[start:start + batch]
            ti = torch.as_tensor(idx)
            sums["loss_v"] += _reference_critic_step(self, self.v, self.opt_v, core.value_loss(
                self.v(obs[ti]), t["v"][ti], t["adv_r"][ti]))
            if second is not None:
                f = getattr(self, second[0])
                sums["loss_f"] += _reference_critic_step(self, f, opts[second[0]], core.feasibility_loss(
                    f(obs[ti]), t["f"][ti], t["adv_f"][ti], clip_target=cdf and fpo.clip_f_target))
            if rc is not None:
                loss = core.feasibility_loss(rc(obs[ti]), t["rc"][ti], t["adv_rc"][ti])
                sums["loss_rc"] += _reference_critic_step(self, rc, opts["recovery_critic"], loss)
            dist = self.actor.distribution(obs[ti])
            ratio = torch.exp(dist.log_prob(act[ti]).sum(-1) - logp_old[ti])
            adv_bar = torch.as_tensor(self.policy_advantage(a, idx), dtype=torch.float32)
            entropy = dist.entropy().sum(-1).mean()
            bonus = entropy if self.cfg.baseline.entropy_reduce == "sum" else dist.entropy().mean()
            loss_pi = core.clipped_policy_loss(ratio, adv_bar, ppo.clip) - ppo.entropy_coef * bonus
            if not torch.isfinite(loss_pi):
                raise TrainingDiverged(f"policy loss is {float(loss_pi.detach())}")
            self.opt_actor.zero_grad()
            loss_pi.backward()
            nn.utils.clip_grad_norm_(self.actor.parameters(), ppo.max_grad_norm)
            self.opt_actor.step()
            if algo == "fpo" and fpo.beta_update == "minibatch":
                _reference_step_beta(self, a.f[idx], a.adv_f[idx], ratio.detach().double().numpy())
            sums["loss_pi"] += float(loss_pi.detach())
            sums["entropy"] += float(entropy.detach())
            sums["clip_frac"] += float(((ratio - 1).abs() > ppo.clip).float().mean())
            steps += 1
        with torch.no_grad():
            new_dist = self.actor.distribution(obs)
            kl = float(torch.distributions.kl_divergence(old_dist, new_dist).sum(-1).mean())
        if kl > ppo.target_kl:
            break
    lam_out = self.algorithm.lam_out if cdf and fpo.lam_out else None
    if algo == "fpo" and (fpo.beta_update == "epoch" or lam_out is not None):
        with torch.no_grad():
            ratio_all = torch.exp(self.actor.log_prob(obs, act) - logp_old).double().numpy()
        j_beta, j_lam = core.released_multiplier_terms(a.f, a.adv_f, ratio_all, a.feasible,
                                                       self.cfg.ppo.cost_gamma, fpo.eps)
        if fpo.beta_update == "epoch":
            if fpo.beta_objective == "released":
                _reference_step_beta_by(self, j_beta)
            else:
                _reference_step_beta(self, a.f, a.adv_f, ratio_all)
        if lam_out is not None:
            lam_out.step(j_lam)
    out = {k: v / max(steps, 1) for k, v in sums.items()}
    if rc is None:
        out["loss_rc"] = float("nan")
    returns = a.v + a.adv_r
    var = np.var(returns)
    out.update(
        approx_kl=kl,
        update_iters=float(iters),
        explained_variance=float(1 - np.var(returns - a.v) / var) if var > 0 else float("nan"),
        feasible_share=float(np.mean(a.feasible)) if algo == "fpo" else float("nan"),
        violating_share=float(np.mean(a.violating)),
        beta=self.algorithm.beta.optimizer.value if algo == "fpo" else fpo.beta_init,
        lam_out=float("nan") if lam_out is None else lam_out.value,
        multiplier=float(self.algorithm.multiplier.param.detach()) if algo == "ppo_lag"
        else float(torch.tensor(self.cfg.lagrange.lagrange_init)),
        log_std=float(self.actor.log_std.detach().mean()),
    )
    return out


def _reference_step_beta(self: Agent, f, adv_f, ratio) -> None:
    """Eq. (14): the plain step ``core.beta_step``, or Adam on the increment."""
    fpo, beta = self.cfg.fpo, self.algorithm.beta.optimizer
    if fpo.beta_optimizer == "step":
        gamma = self.cfg.ppo.cost_gamma
        beta.value = core.beta_step(beta.value, f, adv_f, ratio, gamma, fpo.eps, fpo.beta_lr)
        return
    _reference_step_beta_by(self, core.beta_increment(f, adv_f, ratio, self.cfg.ppo.cost_gamma, fpo.eps))


def _reference_step_beta_by(self: Agent, g: float) -> None:
    fpo, beta = self.cfg.fpo, self.algorithm.beta.optimizer
    if fpo.beta_optimizer == "step":
        beta.value = beta.value + fpo.beta_lr * g
        return
    with torch.no_grad():
        beta.param.fill_(beta.value)
    beta.opt.zero_grad()
    beta.param.grad = torch.tensor(-g, dtype=torch.float64)
    beta.opt.step()
    beta.value = float(beta.param.detach())


# ---- the comparison ---------------------------------------------------------------------------
def _batch(agent: Agent, seed: int, reward_scale: float) -> Rollout:
    """A fixed epoch of ``T x N_ENVS`` samples from the agent's own policy, with ended episodes."""
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs = torch.randn((T, N_ENVS, OBS_DIM), generator=gen) * 2
    with torch.no_grad():
        dist = agent.actor.distribution(obs)
        act = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=gen)
        logp = dist.log_prob(act).sum(-1)
        values = {name: net(obs).double().numpy() for name, net in agent.rollout_critics}
    terminated = rng.random((T, N_ENVS)) < 0.05
    truncated = ~terminated & (rng.random((T, N_ENVS)) < 0.05)
    nexts = {f"{name}_next": np.roll(v, -1, axis=0) + 0.01 * rng.normal(size=v.shape)
             for name, v in values.items()}
    return Rollout(obs, act, logp, dist.mean, dist.stddev.expand_as(dist.mean).contiguous(),
                   r=reward_scale * rng.normal(size=(T, N_ENVS)),
                   cost=(rng.random((T, N_ENVS)) < 0.3).astype(np.float64), terminated=terminated,
                   truncated=truncated, **values, **nexts)


def _config(algo: str, variant: str = "paper", ppo: dict | None = None, fpo: dict | None = None,
            **baseline) -> Config:
    ppo = {"batch_size": 32, "update_iters": 3, **(ppo or {})}
    return resolve(Config(run=RunConfig(algo=algo), ppo=PPOConfig(**ppo),
                          fpo=FPOConfig(variant=variant, **(fpo or {})), baseline=BaselineConfig(**baseline)))


CASES = {
    "fpo": _config("fpo"),
    "fpo-released": _config("fpo", "released"),
    "fpo-beta-minibatch": _config("fpo", fpo={"beta_update": "minibatch"}),
    "fpo-cvf": _config("fpo", fpo={"feasibility": "cvf"}),
    "ppo-omnisafe": _config("ppo"),
    "ppo_lag-omnisafe": _config("ppo_lag"),
    "ppo_lag-ours": _config("ppo_lag", baseline_conventions="ours"),
    # every gradient clipped, and the KL early stop after the first pass
    "fpo-clipped-early-stop": _config("fpo", ppo={"max_grad_norm": 1e-3, "target_kl": 1e-12}),
    "fpo-torch-tanh": _config("fpo", ppo={"tanh_impl": "torch"}),
}


def _train(update, cfg: Config, act_dim: int):
    gen = torch.Generator().manual_seed(0)
    agent = Agent(OBS_DIM, act_dim, cfg, gen)
    with torch.no_grad():  # log std apart per dimension, as after training
        agent.actor.log_std.add_(torch.linspace(-0.3, 0.2, act_dim))
    rng = np.random.default_rng(0)
    metrics = []
    for epoch in range(2):
        ro = _batch(agent, epoch, reward_scale=30.0)
        agent.update_multiplier(0.4 + epoch, [0.4 + epoch])
        metrics.append(update(agent, agent.epoch_batch(ro), rng))
    state = agent.full_state()  # every optimiser and scalar
    return agent, metrics, {k: v for k, v in state.items() if k != "model"}


def _same(a, b, path: str = "") -> None:
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), path
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _same(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), path
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.mark.parametrize("act_dim", [1, 3])
@pytest.mark.parametrize("case", list(CASES))
def test_update_is_the_previous_update_bit_for_bit(case, act_dim):
    ref_agent, ref_metrics, ref_opts = _train(_reference_update, CASES[case], act_dim)
    new_agent, new_metrics, new_opts = _train(Agent.update, CASES[case], act_dim)
    _same(new_agent.state_dict(), ref_agent.state_dict(), "model")
    # The optimisers with their groups' settings (foreach as configured), beta, lam_out.
    _same(new_opts, ref_opts, "optimisers")
    for ref, new in zip(ref_metrics, new_metrics, strict=True):
        _same(new, ref, "metrics")
    if case == "fpo-clipped-early-stop":
        assert [m["update_iters"] for m in new_metrics] == [1.0, 1.0]


def test_the_update_reports_a_diverged_critic_before_stepping_it():
    cfg = CASES["fpo"]
    agent = Agent(OBS_DIM, ACT_DIM, cfg, torch.Generator().manual_seed(0))
    ro = _batch(agent, 0, reward_scale=1.0)
    a = agent.epoch_batch(ro)
    a = dataclasses.replace(a, adv_r=np.full_like(a.adv_r, np.inf))
    before = copy.deepcopy(agent.v.state_dict())
    with pytest.raises(TrainingDiverged, match="critic loss is inf"):
        agent.update(a, np.random.default_rng(0))
    _same(agent.v.state_dict(), before, "v")


# ---- the pieces ---------------------------------------------------------------------------------
def _grads(seed: int, scale: float) -> tuple[list[nn.Parameter], list[nn.Parameter]]:
    gen = torch.Generator().manual_seed(seed)
    shapes = [(64, 11), (64,), (64, 64), (64,), (1, 64), (1,)]
    params = [nn.Parameter(torch.randn(s, generator=gen)) for s in shapes]
    for p in params:
        p.grad = torch.randn(p.shape, generator=gen) * scale
    twins = [nn.Parameter(p.detach().clone()) for p in params]
    for p, q in zip(params, twins, strict=True):
        q.grad = p.grad.clone()
    return params, twins


@pytest.mark.parametrize("scale", [1e-3, 1.0, 100.0, float("nan")])
def test_clip_grad_norm_is_torchs(scale):
    ours, theirs = _grads(0, scale)
    if math.isnan(scale):
        ours[2].grad[0, 0] = theirs[2].grad[0, 0] = 1.0
    _clip_grad_norm_(ours, 40.0)
    nn.utils.clip_grad_norm_(theirs, 40.0)
    for p, q in zip(ours, theirs, strict=True):
        _same(p.grad.nan_to_num(), q.grad.nan_to_num())
        assert torch.equal(p.grad.isnan(), q.grad.isnan())


def test_adam_step_is_adams_default_step_and_keeps_its_settings():
    ours, theirs = _grads(1, 1.0)
    opt_ours, opt_theirs = torch.optim.Adam(ours, lr=3e-4), torch.optim.Adam(theirs, lr=3e-4)
    for step in range(5):
        for p, q in zip(ours, theirs, strict=True):
            g = torch.randn(p.shape, generator=torch.Generator().manual_seed(step))
            p.grad, q.grad = g.clone(), g.clone()
        _adam_step(opt_ours)
        opt_theirs.step()
    for p, q in zip(ours, theirs, strict=True):
        _same(p.detach(), q.detach())
    _same(opt_ours.state_dict(), opt_theirs.state_dict())
    assert opt_ours.param_groups[0]["foreach"] is None


def test_the_epoch_advantage_is_the_minibatch_advantage():
    """``Ā`` computed once per epoch and then indexed equals ``policy_advantage`` of the minibatch."""
    for case in ("fpo", "fpo-released", "ppo_lag-omnisafe", "ppo-omnisafe"):
        agent = Agent(OBS_DIM, ACT_DIM, CASES[case], torch.Generator().manual_seed(0))
        if case.startswith("fpo"):
            agent.algorithm.beta.optimizer.value = 0.37
        if case.startswith("ppo_lag"):
            with torch.no_grad():
                agent.algorithm.multiplier.param.fill_(0.8)
        a = agent.epoch_batch(_batch(agent, 3, reward_scale=5.0))
        whole = agent._epoch_policy_advantage(a)
        idx = np.random.default_rng(0).permutation(T * N_ENVS)[:40]
        expected = torch.as_tensor(agent.policy_advantage(a, idx), dtype=torch.float32)
        _same(whole.index_select(0, torch.from_numpy(idx)), expected, case)
    minibatch = Agent(OBS_DIM, ACT_DIM, CASES["fpo-beta-minibatch"], torch.Generator().manual_seed(0))
    assert minibatch._epoch_policy_advantage(a) is None  # beta moves after every minibatch

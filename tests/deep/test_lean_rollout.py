"""The rollout's written-out arithmetic against what it replaces, bit for bit.

* the Gaussian's log-density, entropy, KL and sampled action (``fpo_ref.deep.networks``) against
  ``torch.distributions.Normal`` on random inputs, values and gradients;
* the observation normaliser in numpy against its torch form, and the modules' no-grad forward
  passes (``InferenceMLP``) against the modules;
* ``collect`` against a reference copy of the loop it replaced (the per-step
  ``torch.distributions.Normal``, a critic call per network, clones, torch normaliser), on a small
  vector env whose episodes end by termination and by truncation inside the epoch.

Every comparison is exact (``torch.equal`` / ``np.array_equal``, dtypes included).
"""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

from fpo_ref.deep import fast_tanh
from fpo_ref.deep.agent import Agent, omnisafe_normalise, omnisafe_normalise_numpy
from fpo_ref.deep.config import BaselineConfig, Config, FPOConfig, RunConfig, resolve
from fpo_ref.deep.networks import (
    Critic,
    GaussianActor,
    InferenceMLP,
    RunningNorm,
    normal_entropy,
    normal_kl,
    normal_log_prob,
    repeated_row_scale,
)
from fpo_ref.deep.rollout import EpisodeStats, Rollout, collect, step_costs

TANH_IMPLS = ["torch", "fast"] if fast_tanh.available() else ["torch"]


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # training's --torch-threads 1 (conftest.py)


def _equal(a, b) -> bool:
    """Exact equality of tensors or arrays: dtype, shape and every value (NaN equal to NaN)."""
    if isinstance(a, torch.Tensor):
        return (isinstance(b, torch.Tensor) and a.dtype == b.dtype and a.shape == b.shape
                and torch.equal(a.nan_to_num(), b.nan_to_num()) and torch.equal(a.isnan(), b.isnan()))
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype
                and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    return a == b


def _gaussian_batch(seed: int, rows: int, act_dim: int):
    gen = torch.Generator().manual_seed(seed)
    mu = torch.randn(rows, act_dim, generator=gen) * 3
    log_std = torch.randn(act_dim, generator=gen) - 0.5
    value = mu + torch.randn(rows, act_dim, generator=gen) * 2
    return mu, log_std, value


# ---- the Gaussian's formulas ----------------------------------------------------------------
@pytest.mark.parametrize("act_dim", [1, 2, 3, 6])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_log_prob_entropy_and_kl_are_normals_bit_for_bit(act_dim, seed):
    mu, log_std, value = _gaussian_batch(seed, 257, act_dim)
    std = log_std.exp()
    dist = torch.distributions.Normal(mu, std, validate_args=False)
    loc, scale = torch.broadcast_tensors(mu, std)
    assert _equal(normal_log_prob(loc, scale, value), dist.log_prob(value))
    assert _equal(normal_entropy(scale), dist.entropy())
    other = torch.distributions.Normal(mu * 0.9 + 0.1, (log_std + 0.3).exp(), validate_args=False)
    q_loc, q_scale = torch.broadcast_tensors(other.loc, other.scale)
    assert _equal(normal_kl(loc, scale, q_loc, q_scale), torch.distributions.kl_divergence(dist, other))


@pytest.mark.parametrize("act_dim", [1, 2, 3, 6])
def test_the_sampled_action_is_the_previous_sample(act_dim):
    """The rollout's ``mu + std * noise`` with the row ``std`` equals ``dist.mean + dist.stddev * noise``."""
    mu, log_std, _ = _gaussian_batch(3, 20, act_dim)
    dist = torch.distributions.Normal(mu, log_std.exp(), validate_args=False)
    noise = torch.randn(mu.shape, generator=torch.Generator().manual_seed(4))
    out = torch.zeros_like(mu)
    assert _equal(torch.add(mu, log_std.exp() * noise, out=out), dist.mean + dist.stddev * noise)


@pytest.mark.parametrize("act_dim", [1, 2, 3, 6])
@pytest.mark.parametrize("reduce", ["sum", "mean"])
def test_repeated_row_scale_gives_normals_values_and_gradients(act_dim, reduce):
    """The policy loss's log-density and entropy bonus through ``repeated_row_scale``: the same loss
    and the same gradients for the mean and ``log_std`` as through ``Normal``."""
    results = []
    for written_out in (False, True):
        mu0, log_std0, value = _gaussian_batch(5, 400, act_dim)
        mu, log_std = mu0.clone().requires_grad_(), log_std0.clone().requires_grad_()
        adv = torch.linspace(-1, 1, mu.shape[0])
        if written_out:
            loc, scale = torch.broadcast_tensors(mu, log_std.exp())
            scale, log = repeated_row_scale(scale)
            ratio = torch.exp(normal_log_prob(loc, scale, value, log).sum(-1))
            entropy = normal_entropy(scale, log).sum(-1).mean()
            bonus = entropy if reduce == "sum" else normal_entropy(scale, log).mean()
        else:
            dist = torch.distributions.Normal(mu, log_std.exp(), validate_args=False)
            ratio = torch.exp(dist.log_prob(value).sum(-1))
            entropy = dist.entropy().sum(-1).mean()
            bonus = entropy if reduce == "sum" else dist.entropy().mean()
        loss = -(ratio * adv).mean() - 0.01 * bonus
        loss.backward()
        results.append((loss.detach(), entropy.detach(), mu.grad, log_std.grad))
    for old, new in zip(*results, strict=True):
        assert _equal(old, new)


def test_repeated_row_scale_passes_other_tensors_through():
    full = torch.rand(5, 3) + 0.5
    assert repeated_row_scale(full)[0] is full  # not an expanded row
    one_dim = torch.ones(1).expand(5, 1)
    assert repeated_row_scale(one_dim)[0] is one_dim


# ---- normaliser and forward passes ----------------------------------------------------------
def _reference_norm_update(norm: RunningNorm, x: torch.Tensor) -> None:
    """Reference: ``RunningNorm.update`` as it was, in torch."""
    x = x.to(torch.float64).reshape(-1, norm.mean.numel())
    n = x.shape[0]
    batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
    total = norm.count + n
    delta = batch_mean - norm.mean
    norm.mean += delta * n / total
    norm.var.copy_((norm.var * norm.count + batch_var * n + delta**2 * norm.count * n / total) / total)
    norm.count.copy_(total)


def test_running_norm_in_numpy_is_its_torch_form_bit_for_bit():
    rng = np.random.default_rng(0)
    ref, new = RunningNorm(7), RunningNorm(7)
    for step in range(300):
        rows = [1, 2, 5, 20][step % 4]
        raw = rng.normal(size=(rows, 7)) * 10.0 ** rng.integers(-3, 4, size=7) + rng.normal(size=7)
        if step == 150:
            raw[0, 3] = np.nan  # NaN propagates into the statistics alike
        _reference_norm_update(ref, torch.as_tensor(raw))
        new.update_numpy(raw)
        for name in ("mean", "var", "count"):
            assert _equal(getattr(new, name), getattr(ref, name))
        probe = rng.normal(size=(3, 7)) * 50
        assert _equal(torch.from_numpy(new.normalize(probe).astype(np.float32)), ref(torch.as_tensor(probe)))
        n = float(ref.count)
        expected = omnisafe_normalise(torch.as_tensor(probe), ref.mean, ref.var, ref.count)
        got = omnisafe_normalise_numpy(probe, *(a for a in new.arrays()[:2]), n)
        assert _equal(torch.from_numpy(got.astype(np.float32)), expected)


def test_running_norm_views_follow_load_state_dict_and_copies():
    a = RunningNorm(3)
    a.update_numpy(np.arange(6.0).reshape(2, 3))
    b = RunningNorm(3)
    b.arrays()  # cache views, then overwrite the buffers in place
    b.load_state_dict(a.state_dict())
    assert np.array_equal(b.arrays()[0], a.mean.numpy())
    import copy

    c = copy.deepcopy(b)
    c.update_numpy(np.ones((4, 3)))
    assert not torch.equal(c.mean, b.mean)  # the copy's own buffers were updated, not b's
    assert np.array_equal(c.arrays()[0], c.mean.numpy())


@pytest.mark.parametrize("impl", TANH_IMPLS)
@pytest.mark.parametrize("rows", [1, 3, 20, 33])
def test_inference_forward_is_the_modules_forward(impl, rows):
    gen = torch.Generator().manual_seed(1)
    actor = GaussianActor(11, 3, (64, 64), -0.5, gen, impl)
    critics = [Critic(11, (64, 64), gen, bounded=b, tanh_impl=impl) for b in (False, True)]
    with torch.no_grad():
        for p in [*actor.parameters(), *(q for c in critics for q in c.parameters())]:
            p.add_(0.1 * torch.randn(p.shape, generator=gen))  # non-zero biases
        x = torch.randn(rows, 11, generator=gen) * 3
        assert _equal(InferenceMLP(actor.mean)(x), actor.mean(x))
        for critic in critics:
            assert _equal(critic.inference()(x), critic(x))


# ---- collect against the loop it replaced ---------------------------------------------------
class _StubVectorEnv:
    """A vector env with random observations, rewards and costs, same-step autoreset, episodes that
    end by termination (probability ``p_term`` per step) or at the time limit ``limit``; its infos
    have Gymnasium's layout (``cost``/``_cost``, ``final_obs``, ``final_info``)."""

    def __init__(self, n: int, obs_dim: int, act_dim: int, p_term: float = 0.08, limit: int = 9):
        self.num_envs = n
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64)
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
        self.p_term, self.limit = p_term, limit

    def reset(self, seed):
        self.rng = np.random.default_rng(seed)
        self.length = np.zeros(self.num_envs, dtype=np.int64)
        return self.rng.normal(size=(self.num_envs, self.single_observation_space.shape[0])) * 3, {}

    def step(self, action):
        n, d = self.num_envs, self.single_observation_space.shape[0]
        obs = self.rng.normal(size=(n, d)) * 3 + action.sum(-1, keepdims=True)
        r = self.rng.normal(size=n)
        cost = (self.rng.random(n) < 0.3).astype(np.float64)
        self.length += 1
        term = self.rng.random(n) < self.p_term
        trunc = ~term & (self.length >= self.limit)
        done = term | trunc
        info = {}
        if (~done).any():
            info["cost"], info["_cost"] = np.where(done, 0.0, cost), ~done
        if done.any():
            final = np.empty(n, dtype=object)
            for i in np.flatnonzero(done):
                final[i] = obs[i].copy()
            info.update(final_obs=final, _final_obs=done.copy(), _final_info=done.copy(),
                        final_info={"cost": np.where(done, cost, 0.0), "_cost": done.copy()})
            obs = obs.copy()
            obs[done] = self.rng.normal(size=(int(done.sum()), d))
            self.length[done] = 0
        return obs, r, term, trunc, info


def _reference_observe(agent: Agent, raw: np.ndarray, update: bool = True) -> torch.Tensor:
    """Reference: ``Agent.observe`` as it was, in torch."""
    x = torch.as_tensor(np.asarray(raw), dtype=torch.float64)
    if not agent.cfg.ppo.obs_normalize:
        return x.to(torch.float32)
    if update:
        _reference_norm_update(agent.norm, x)
    if agent.cfg.baseline.obs_norm == "omnisafe":
        return omnisafe_normalise(x, agent.norm.mean, agent.norm.var, agent.norm.count)
    return agent.norm(x)


def _reference_collect(envs, agent, horizon, seeds, generator, on_step=None):
    """Reference: the rollout loop before the lean one (a per-step ``Normal``, each critic called on
    its own at the next and at the final observations, clones of the values, torch normaliser)."""
    n = envs.num_envs
    low, high = envs.single_action_space.low, envs.single_action_space.high
    raw, _ = envs.reset(seed=seeds)
    obs_dim, act_dim = raw.shape[-1], envs.single_action_space.shape[0]
    obs_buf, act_buf = torch.zeros((horizon, n, obs_dim)), torch.zeros((horizon, n, act_dim))
    logp_buf = torch.zeros((horizon, n))
    mu_buf, std_buf = torch.zeros((horizon, n, act_dim)), torch.zeros((horizon, n, act_dim))
    names = agent.critic_names
    arrays = {k: np.zeros((horizon, n)) for k in ("r", "cost", *names, *(f"{c}_next" for c in names))}
    term_buf, trunc_buf = np.zeros((horizon, n), dtype=bool), np.zeros((horizon, n), dtype=bool)
    ep_ret, ep_cost, ep_len = np.zeros(n), np.zeros(n), np.zeros(n, dtype=np.int64)
    stats = EpisodeStats([], [], [])
    obs = _reference_observe(agent, raw)
    with torch.no_grad():
        values = agent.critics(obs)
    for t in range(horizon):
        with torch.no_grad():
            dist = agent.actor.distribution(obs)
            noise = torch.randn(dist.mean.shape, generator=generator)
            act = dist.mean + dist.stddev * noise
            logp = dist.log_prob(act).sum(-1)
        raw_next, r, term, trunc, info = envs.step(np.clip(act.numpy(), low, high))
        done = np.logical_or(term, trunc)
        cost = step_costs(info, done, n)
        obs_next = _reference_observe(agent, raw_next)
        with torch.no_grad():
            new_values = agent.critics(obs_next)
            next_values = [x.clone() for x in new_values]
            if done.any():
                idx = np.flatnonzero(done)
                final = np.stack([info["final_obs"][i] for i in idx])
                finals = agent.critics(_reference_observe(agent, final, update=False))
                for nxt, fin in zip(next_values, finals, strict=True):
                    nxt[idx] = fin
        obs_buf[t], act_buf[t], logp_buf[t] = obs, act, logp
        mu_buf[t], std_buf[t] = dist.mean, dist.stddev
        arrays["r"][t], arrays["cost"][t] = r, cost
        for name, now, nxt in zip(names, values, next_values, strict=True):
            arrays[name][t], arrays[f"{name}_next"][t] = now.numpy(), nxt.numpy()
        term_buf[t], trunc_buf[t] = term, trunc
        ep_ret += r
        ep_cost += cost
        ep_len += 1
        for i in np.flatnonzero(done):
            stats.returns.append(float(ep_ret[i]))
            stats.costs.append(float(ep_cost[i]))
            stats.lengths.append(int(ep_len[i]))
            ep_ret[i] = ep_cost[i] = 0.0
            ep_len[i] = 0
        obs, values = obs_next, new_values
        if on_step is not None:
            on_step(t + 1, stats)
    return Rollout(obs_buf, act_buf, logp_buf, mu_buf, std_buf, terminated=term_buf, truncated=trunc_buf,
                   **arrays), stats


def _config(algo: str, variant: str = "paper", **baseline) -> Config:
    return resolve(Config(run=RunConfig(algo=algo), fpo=FPOConfig(variant=variant),
                          baseline=BaselineConfig(**baseline)))


CASES = {
    "fpo": _config("fpo"),  # sigmoid F_phi
    "fpo-released": _config("fpo", "released"),  # linear F_phi and the recovery critic
    "ppo_lag-omnisafe": _config("ppo_lag"),  # OmniSafe's normaliser and biases
    "ppo-ours": _config("ppo", baseline_conventions="ours"),
    "fpo-torch-tanh": dataclasses.replace(_config("fpo"), ppo=dataclasses.replace(_config("fpo").ppo,
                                                                                   tanh_impl="torch")),
    "fpo-raw-obs": dataclasses.replace(_config("fpo"), ppo=dataclasses.replace(_config("fpo").ppo,
                                                                                obs_normalize=False)),
}


def _run(collect_fn, cfg: Config, act_dim: int, horizon: int = 40, epochs: int = 2):
    envs = _StubVectorEnv(n=5, obs_dim=6, act_dim=act_dim)
    gen = torch.Generator().manual_seed(0)
    agent = Agent(6, act_dim, cfg, gen)
    calls, out = [], []

    def on_step(t, stats):
        calls.append((t, list(stats.returns), list(stats.costs), list(stats.lengths)))

    for epoch in range(epochs):
        out.append(collect_fn(envs, agent, horizon, [epoch * 7 + 1] * 5, gen, on_step))
        with torch.no_grad():  # another policy for the next epoch, as after an update
            for p in agent.parameters():
                p.add_(0.05 * torch.randn(p.shape, generator=torch.Generator().manual_seed(epoch)))
    return out, calls, gen.get_state(), agent.norm.state_dict()


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("act_dim", [1, 3])
def test_collect_is_the_previous_loop_bit_for_bit(case, act_dim):
    ref_out, ref_calls, ref_gen, ref_norm = _run(_reference_collect, CASES[case], act_dim)
    new_out, new_calls, new_gen, new_norm = _run(collect, CASES[case], act_dim)
    assert sum(len(stats.returns) for _, stats in ref_out) >= 20  # episodes ended inside the epochs
    assert any(ro.terminated.any() and ro.truncated.any() for ro, _ in ref_out)
    for (ref_ro, ref_stats), (new_ro, new_stats) in zip(ref_out, new_out, strict=True):
        for field in dataclasses.fields(Rollout):
            a, b = getattr(ref_ro, field.name), getattr(new_ro, field.name)
            assert (a is None and b is None) or _equal(a, b), field.name
        assert new_stats == ref_stats
        assert all(type(x) is float for x in new_stats.returns + new_stats.costs)
        assert all(type(x) is int for x in new_stats.lengths)
    assert new_calls == ref_calls  # on_step's arguments at every step
    assert torch.equal(new_gen, ref_gen)  # the same draws from the generator
    for key, tensor in ref_norm.items():
        assert _equal(new_norm[key], tensor), key


def test_collect_refuses_a_non_finite_action_at_its_step():
    agent = Agent(6, 3, CASES["fpo"], torch.Generator().manual_seed(0))
    with torch.no_grad():
        agent.actor.mean[-1].bias[1] = math.inf
    with pytest.raises(FloatingPointError, match="not finite at step 0"):
        collect(_StubVectorEnv(3, 6, 3), agent, 5, [0] * 3, torch.Generator().manual_seed(0))


@pytest.mark.parametrize("case", ["fpo", "ppo_lag-omnisafe", "fpo-raw-obs"])
def test_observe_is_the_previous_observe(case):
    agent = Agent(6, 3, CASES[case], torch.Generator().manual_seed(0))
    twin = Agent(6, 3, CASES[case], torch.Generator().manual_seed(0))
    rng = np.random.default_rng(1)
    for rows in (1, 4, 4, 9):  # OmniSafe's normaliser returns raw values while it has seen one row
        raw = rng.normal(size=(rows, 6)) * 4
        assert _equal(agent.observe(raw), _reference_observe(twin, raw))
    assert _equal(agent.observe(raw[0], update=False), _reference_observe(twin, raw[0], update=False))

"""Networks of the deep agent: Gaussian actor, value critic, feasibility critic; observation normaliser.

All are (64, 64) tanh MLPs with Kaiming-uniform weights (Table 1). The actor is a diagonal Gaussian
with a state-independent learned log standard deviation (OmniSafe's ``gaussian_learning`` actor).
The feasibility critic ``F_phi`` ends in a sigmoid, so its output lies in (0, 1) like the CDF it
approximates (Sec. 4.2 bounds the CDF in [0, 1]); the CVF ablation uses an unbounded critic.
"""

from __future__ import annotations

import itertools
import math

import torch
from torch import nn

from fpo_ref.deep.fast_tanh import Tanh

__all__ = ["Critic", "GaussianActor", "RunningNorm", "mlp"]


def mlp(sizes: list[int], generator: torch.Generator, tanh_impl: str = "torch") -> nn.Sequential:
    """Linear layers with tanh between them, Kaiming-uniform weights and zero biases.

    ``tanh_impl`` is ``torch`` (``torch.tanh``) or ``fast`` (:mod:`fpo_ref.deep.fast_tanh`); the
    parameters and their initial values do not depend on it.
    """
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        lin = nn.Linear(fan_in, fan_out)
        nn.init.kaiming_uniform_(lin.weight, a=math.sqrt(5), generator=generator)
        nn.init.zeros_(lin.bias)
        layers.append(lin)
        if i < len(sizes) - 2:
            layers.append(Tanh(tanh_impl, inplace=True))
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """``pi_theta(u | x) = N(mu_theta(x), diag(exp(2 log_std)))``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...], init_log_std: float,
                 generator: torch.Generator, tanh_impl: str = "torch"):
        super().__init__()
        self.mean = mlp([obs_dim, *hidden, act_dim], generator, tanh_impl)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    def distribution(self, obs: torch.Tensor) -> torch.distributions.Normal:
        # No argument validation: it costs about 40% of a rollout step's policy call and checks
        # nothing the caller does not (the rollout checks its actions, the update its losses).
        return torch.distributions.Normal(self.mean(obs), self.log_std.exp(), validate_args=False)

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.distribution(obs).log_prob(act).sum(-1)


class Critic(nn.Module):
    """A scalar critic; ``bounded=True`` squashes the output into (0, 1) with a sigmoid."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...], generator: torch.Generator,
                 bounded: bool = False, tanh_impl: str = "torch"):
        super().__init__()
        self.net = mlp([obs_dim, *hidden, 1], generator, tanh_impl)
        self.bounded = bounded

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.net(obs).squeeze(-1)
        return torch.sigmoid(out) if self.bounded else out


class RunningNorm(nn.Module):
    """Running mean / variance of observations (parallel Welford update), clipped to +-clip.

    The statistics are buffers, so they travel with ``state_dict`` into checkpoints.
    """

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(0.0, dtype=torch.float64))
        self.clip, self.eps = clip, eps

    def update(self, x: torch.Tensor) -> None:
        x = x.to(torch.float64).reshape(-1, self.mean.numel())
        n = x.shape[0]
        if n == 0:
            return
        batch_mean, batch_var = x.mean(0), x.var(0, unbiased=False)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        self.var.copy_((self.var * self.count + batch_var * n + delta**2 * self.count * n / total) / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = (x.to(torch.float64) - self.mean) / torch.sqrt(self.var + self.eps)
        return out.clamp(-self.clip, self.clip).to(torch.float32)

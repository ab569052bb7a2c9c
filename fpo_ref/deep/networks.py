"""Networks of the deep agent: Gaussian actor, value critic, feasibility critic; observation normalizer.

All are (64, 64) tanh MLPs with Kaiming-uniform weights (Table 1). The actor is a diagonal Gaussian
with a state-independent learned log standard deviation (OmniSafe's ``gaussian_learning`` actor).
The feasibility critic ``F_phi`` ends in a sigmoid, so its output lies in (0, 1) like the CDF it
approximates (Sec. 4.2 bounds the CDF in [0, 1]); the CVF ablation uses an unbounded critic.

The Gaussian's log-density and entropy are written out (:func:`normal_log_prob`,
:func:`normal_entropy`) with ``torch.distributions.Normal``'s formulas in its operation order, so
that they give its floats (and, under autograd, its gradients) bit for bit without building a
distribution object; :class:`InferenceMLP` is a module's forward pass without ``nn.Module``
dispatch, for the rollout's many small no-grad calls.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import torch
from torch import nn

from fpo_ref.deep import fast_tanh
from fpo_ref.deep.fast_tanh import Tanh

__all__ = ["Critic", "GaussianActor", "InferenceMLP", "RunningNorm", "mlp", "normal_entropy",
           "normal_kl", "normal_log_prob", "repeated_row_scale"]

#: ``log(sqrt(2 pi))``, computed as ``torch.distributions.Normal.log_prob`` computes it.
LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
#: ``1/2 + log(2 pi)/2``, the entropy of a unit Gaussian, as ``Normal.entropy`` computes it.
ENTROPY_UNIT_NORMAL = 0.5 + 0.5 * math.log(2 * math.pi)


def normal_log_prob(loc: torch.Tensor, scale: torch.Tensor, value: torch.Tensor,
                    log: Callable[[torch.Tensor], torch.Tensor] = torch.log) -> torch.Tensor:
    """``log N(value; loc, scale²) = -(value - loc)² / (2 scale²) - log scale - log sqrt(2π)``, elementwise.

    The operations and their order are those of ``torch.distributions.Normal.log_prob`` (torch
    2.x, ``torch/distributions/normal.py``): ``var = scale**2`` and ``log(scale)`` first, then the
    expression left to right, so the result is bit-identical to
    ``Normal(loc, scale).log_prob(value)`` for tensors of one shape (pass ``scale`` broadcast to
    ``loc``'s shape, as ``Normal`` stores it, where gradients must match too). ``log`` computes
    ``log(scale)`` (:func:`repeated_row_scale` gives one for a state-independent scale).
    """
    var = scale**2
    log_scale = log(scale)
    return -((value - loc) ** 2) / (2 * var) - log_scale - LOG_SQRT_2PI


def normal_entropy(scale: torch.Tensor,
                   log: Callable[[torch.Tensor], torch.Tensor] = torch.log) -> torch.Tensor:
    """``1/2 + log(2π)/2 + log scale``, elementwise; ``torch.distributions.Normal.entropy``'s operations."""
    return ENTROPY_UNIT_NORMAL + log(scale)


class _RepeatedRowLog(torch.autograd.Function):
    """``log(scale)`` of a ``(B, a)`` tensor whose rows are one row ``r``, given ``log(r)``.

    Forward: ``log(r)`` copied to every row; backward: ``grad / scale``, the derivative autograd
    takes for ``torch.log`` (``LogBackward0``).
    """

    @staticmethod
    def forward(ctx, scale: torch.Tensor, row_log: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(scale)
        return row_log.expand(scale.shape).contiguous()

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        (scale,) = ctx.saved_tensors
        return grad / scale, None


def repeated_row_scale(scale: torch.Tensor) -> tuple[torch.Tensor, Callable[[torch.Tensor], torch.Tensor]]:
    """For the state-independent scale of a batch, ``std.expand(B, a)``: the same values as a
    contiguous tensor, and a ``log`` for it; bit for bit what ``Normal``'s formulas compute on the
    expanded view, values and gradients, at a fraction of the cost.

    On the expanded view (strides ``(0, 1)``) every elementwise operation runs one loop per row of
    ``a`` elements; on a contiguous copy it runs one loop. ``+ - * /`` are exactly rounded, so a
    loop's length does not change their results; ``torch.log``'s can (a vector body and a scalar
    tail), so ``log`` takes the log of one row, the very call each row of the expanded view gets,
    and copies it (:class:`_RepeatedRowLog`, whose gradient is ``torch.log``'s). The copy adds a
    node whose gradient is the identity between the consumers and the expansion, so the
    gradients of ``scale``'s consumers are summed in the same order as on the view. Anything but
    such a view with ``a >= 2`` (with one action dimension torch's loop is not one per row) is
    returned as it is, with ``torch.log``.
    """
    if scale.dim() != 2 or scale.shape[1] < 2 or scale.stride() != (0, 1):
        return scale, torch.log
    with torch.no_grad():
        row_log = torch.log(scale[0])
    return scale.contiguous(), lambda s: _RepeatedRowLog.apply(s, row_log)


def normal_kl(p_loc: torch.Tensor, p_scale: torch.Tensor, q_loc: torch.Tensor,
              q_scale: torch.Tensor) -> torch.Tensor:
    """``KL(N(p_loc, p_scale²) || N(q_loc, q_scale²))`` elementwise, in ``torch.distributions.kl``'s order.

    ``r = (p_scale / q_scale)²`` and ``1/2 (r + ((p_loc - q_loc) / q_scale)² - 1 - log r)``, the
    operations of ``_kl_normal_normal`` (torch 2.x), evaluated in place on two temporaries instead
    of allocating one per operation (the same values: in-place and out-of-place forms of an
    elementwise operation are one kernel). No autograd.
    """
    var_ratio = (p_scale / q_scale).pow_(2)
    t1 = torch.sub(p_loc, q_loc).div_(q_scale).pow_(2)
    t1 = torch.add(var_ratio, t1, out=t1).sub_(1)
    return t1.sub_(var_ratio.log_()).mul_(0.5)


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


class InferenceMLP:
    """The forward pass of an :func:`mlp` for no-grad calls: ``addmm`` and ``tanh`` per layer.

    The operations of ``seq(x)`` on the same tensors (``nn.Linear`` computes
    ``torch.addmm(bias, x, weight.t())``; the parameters are referenced, not copied, so optimiser
    steps and ``load_state_dict`` reach it), without ``nn.Module`` dispatch, which is most of the
    cost of a call on the rollout's 20 rows. The hidden ``tanh`` overwrites the linear layer's fresh
    output, as ``Tanh(inplace=True)`` does: the compiled kernel called directly
    (:func:`fast_tanh.forward_kernel`) or ``torch.tanh_``. Call it under ``torch.no_grad()`` with
    float32 inputs. Like the module, it writes every product into a fresh tensor: the BLAS may
    round differently into a buffer of another alignment (a row of a preallocated array).
    """

    def __init__(self, seq: nn.Sequential):
        kinds = [type(m) for m in seq]
        if kinds != [nn.Linear, Tanh] * (len(seq) // 2) + [nn.Linear]:
            raise ValueError(f"InferenceMLP takes an mlp(): Linear layers with Tanh between them, got {seq}")
        self.layers = [(m.bias, m.weight.t()) for m in seq if isinstance(m, nn.Linear)]
        fast = any(isinstance(m, Tanh) and m.impl == "fast" for m in seq)
        self._kernel = fast_tanh.forward_kernel() if fast else None

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        last = len(self.layers) - 1
        for i, (bias, weight_t) in enumerate(self.layers):
            x = torch.addmm(bias, x, weight_t)
            if i < last:
                if self._kernel is not None:  # addmm's result: a fresh contiguous float32 tensor
                    self._kernel(x.data_ptr(), x.data_ptr(), x.numel())
                else:
                    torch.tanh_(x)
        return x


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

    def loc_scale(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mu_theta(obs), exp(log_std))`` broadcast to one shape, as ``Normal`` stores them."""
        return torch.broadcast_tensors(self.mean(obs), self.log_std.exp())

    def log_prob(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """``log pi_theta(act | obs)``, summed over action dimensions (``distribution``'s, bit for bit)."""
        return normal_log_prob(*self.loc_scale(obs), act).sum(-1)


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

    def inference(self) -> InferenceCritic:
        """This critic's forward pass for no-grad calls (:class:`InferenceCritic`)."""
        return InferenceCritic(self)


class InferenceCritic:
    """``Critic.forward`` for no-grad calls: :class:`InferenceMLP`, the squeeze and the sigmoid."""

    def __init__(self, critic: Critic):
        self.net = InferenceMLP(critic.net)
        self.bounded = critic.bounded

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        out = self.net(obs).squeeze(-1)
        return torch.sigmoid(out) if self.bounded else out


class RunningNorm(nn.Module):
    """Running mean / variance of observations (parallel Welford update), clipped to +-clip.

    The statistics are float64 buffers, so they travel with ``state_dict`` into checkpoints. The
    batch mean and variance are torch reductions; the rest of the update and the normalization
    are elementwise IEEE operations (``+ - * /``, ``sqrt``, ``min``/``max``), which numpy
    evaluates to the same bits as torch in the same order, so :meth:`update_numpy` and
    :meth:`normalize` run them on numpy views of the buffers: the rollout calls them once per
    vector step, where a torch call's fixed cost outweighs its arithmetic.
    """

    def __init__(self, dim: int, clip: float = 10.0, eps: float = 1e-8):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(dim, dtype=torch.float64))
        self.register_buffer("count", torch.tensor(0.0, dtype=torch.float64))
        self.clip, self.eps = clip, eps
        self._views: tuple[tuple[int, ...], tuple[np.ndarray, ...]] | None = None

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """numpy views ``(mean, var, count)`` of the buffers (writes reach the buffers).

        Cached while the buffers keep their memory (``load_state_dict`` copies into it; a copy of
        the module or a dtype change makes new buffers, and new views are made for them).
        """
        b = self._buffers
        tensors = (b["mean"], b["var"], b["count"])
        ptrs = tuple(t.data_ptr() for t in tensors)
        if self._views is None or self._views[0] != ptrs:
            self._views = (ptrs, tuple(t.numpy() for t in tensors))
        return self._views[1]

    def update(self, x: torch.Tensor) -> None:
        x = x.to(torch.float64).reshape(-1, self.mean.numel())
        if x.shape[0]:
            self._merge(x)

    def update_numpy(self, x: np.ndarray) -> None:
        """:meth:`update` with a float64 ``(n, dim)`` array (no copy)."""
        if x.shape[0]:
            self._merge(torch.from_numpy(x))

    def _merge(self, x: torch.Tensor) -> None:
        """``mean += delta n / N``, ``var = (var c + var_b n + delta² c n / N) / N``, ``c = N = c + n``."""
        n = x.shape[0]
        batch_mean, batch_var = x.mean(0).numpy(), x.var(0, unbiased=False).numpy()
        mean, var, count_arr = self.arrays()
        count = float(count_arr)
        total = count + n
        delta = batch_mean - mean
        mean += delta * n / total
        var[...] = (var * count + batch_var * n + delta**2 * count * n / total) / total
        count_arr[...] = total

    def normalize(self, x: np.ndarray) -> np.ndarray:
        """``forward``'s values for a float64 array, as float64 (cast to float32 for ``forward``'s)."""
        mean, var, _ = self.arrays()
        out = x - mean
        out /= np.sqrt(var + self.eps)
        np.maximum(out, -self.clip, out=out)  # torch.clamp's max(min) order; NaN stays NaN
        return np.minimum(out, self.clip, out=out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = (x.to(torch.float64) - self.mean) / torch.sqrt(self.var + self.eps)
        return out.clamp(-self.clip, self.clip).to(torch.float32)

    #: Deprecated spelling of :meth:`normalize` (callers written against it: the agent's rollout path).
    normalise = normalize

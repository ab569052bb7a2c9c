"""What one policy/critic minibatch step costs, and the training/raw ratio that cost allows.

    python benchmarks/update_cost.py                   # Hopper's shapes: 11-dim obs, 3-dim actions
    python benchmarks/update_cost.py --obs-dim 60 --act-dim 2 --batch 20000

The update of Table 1 is ``update_iters`` (40) passes of ``steps_per_epoch / batch`` (5)
minibatch steps, each a forward and backward pass of the actor, the value critic and ``F_phi``
((64, 64) tanh MLPs) plus three Adam steps. This script times that step on random data with the
same modules as the agent, with ``torch.tanh``, with the compiled kernel of
:mod:`fpo_ref.deep.fast_tanh` (the agent's default) and with the identity in place of ``tanh`` (a
lower bound for any activation), and times the rollout-free part of an epoch. Like training it
first tunes glibc's allocator (:func:`fpo_ref.deep.allocator.tune_allocator`). From the raw
env rate (measured here on the same vector env as ``benchmarks/throughput.py``) it prints the
best training/raw ratio an update of that cost permits, ignoring the rollout's own inference.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from fpo_ref.deep import fast_tanh
from fpo_ref.deep.allocator import tune_allocator
from fpo_ref.deep.fast_tanh import Tanh
from fpo_ref.deep.networks import Critic, GaussianActor

sys.path.insert(0, str(Path(__file__).resolve().parent))
from throughput import raw_rate  # benchmarks/ is not a package


def _step_time(obs_dim: int, act_dim: int, batch: int, activation: str, repeat: int) -> float:
    """Seconds per minibatch step with ``activation``: ``torch`` / ``fast`` tanh, or ``identity``."""
    gen = torch.Generator().manual_seed(0)
    impl = "torch" if activation == "identity" else activation
    actor = GaussianActor(obs_dim, act_dim, (64, 64), -0.5, gen, tanh_impl=impl)
    v = Critic(obs_dim, (64, 64), gen, tanh_impl=impl)
    f = Critic(obs_dim, (64, 64), gen, bounded=True, tanh_impl=impl)
    if activation == "identity":
        for seq in (actor.mean, v.net, f.net):
            for name, child in list(seq.named_children()):
                if isinstance(child, Tanh):
                    setattr(seq, name, nn.Identity())
    opts = [torch.optim.Adam(m.parameters(), lr=3e-4) for m in (actor, v, f)]
    x = torch.randn(batch, obs_dim, generator=gen)
    act = torch.randn(batch, act_dim, generator=gen)
    y = torch.rand(batch, generator=gen)

    def step() -> None:
        losses = [-(actor.log_prob(x, act) * y).mean(), (v(x) - y).pow(2).mean(), (f(x) - y).pow(2).mean()]
        for loss, opt, module in zip(losses, opts, (actor, v, f), strict=True):
            opt.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(module.parameters(), 40.0)
            opt.step()

    step()
    t0 = time.perf_counter()
    for _ in range(repeat):
        step()
    return (time.perf_counter() - t0) / repeat


def _elementwise_rate(fn, n: int = 4000 * 64, repeat: int = 200) -> float:
    x = torch.randn(n)
    fn(x)
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn(x)
    return n * repeat / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--env", default="SafetyHopperVelocity-v1")
    p.add_argument("--obs-dim", type=int, default=11)
    p.add_argument("--act-dim", type=int, default=3)
    p.add_argument("--batch", type=int, default=4000, help="minibatch size (Table 1: 4000 velocity)")
    p.add_argument("--steps-per-epoch", type=int, default=20_000)
    p.add_argument("--update-iters", type=int, default=40)
    p.add_argument("--repeat", type=int, default=50)
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds; the best of each is kept")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--no-tune-allocator", action="store_true",
                   help="keep glibc's default allocator thresholds (train tunes them)")
    args = p.parse_args()
    tuned = False if args.no_tune_allocator else tune_allocator()
    torch.set_num_threads(args.torch_threads)

    steps_per_update = args.update_iters * -(-args.steps_per_epoch // args.batch)
    kinds = ["torch", "fast", "identity"] if fast_tanh.available() else ["torch", "identity"]
    # Interleaved rounds, best of each: neighbouring measurements see the same machine load.
    per_round = {k: [] for k in kinds}
    for _ in range(args.rounds):
        for k in kinds:
            per_round[k].append(_step_time(args.obs_dim, args.act_dim, args.batch, k, args.repeat))
    times = {k: min(v) for k, v in per_round.items()}
    raw = raw_rate(args.env, 20, args.steps_per_epoch)
    rollout_s = args.steps_per_epoch / raw
    print(f"machine: {platform.machine()}, torch {torch.__version__}, {args.torch_threads} torch thread(s), "
          f"cpu capability {torch.backends.cpu.get_cpu_capability()}, allocator tuned: {tuned}")
    rates = {"torch.tanh": torch.tanh, "torch.sigmoid": torch.sigmoid,
             "numpy tanh": lambda t: np.tanh(t.numpy())}
    if fast_tanh.available():
        rates["fast_tanh"] = fast_tanh.fast_tanh
    else:
        print(f"fast tanh kernel unavailable: {fast_tanh.build_error()}")
    print("element rate (elements/s, 256k float32): "
          + ", ".join(f"{name} {_elementwise_rate(fn):.3g}" for name, fn in rates.items()))
    print(f"minibatch step (actor + V + F_phi, batch {args.batch}), best of {args.rounds} x {args.repeat}: "
          + ", ".join(f"{k} {t * 1e3:.2f} ms" for k, t in times.items()))
    for k in kinds[:-1]:
        # Per round, the ratio of neighbouring measurements, which see the same machine load; its
        # median and quartiles say how far the best-of ratio can be trusted on a shared machine.
        q1, med, q3 = np.percentile(np.divide(per_round[k], per_round["identity"]), [25, 50, 75])
        print(f"  {k} tanh step / identity step: {times[k] / times['identity']:.3f} (best of each); "
              f"per round: median {med:.3f}, quartiles {q1:.3f}-{q3:.3f}")
    print(f"update per epoch: {steps_per_update} steps -> "
          + ", ".join(f"{k} {steps_per_update * t:.2f} s" for k, t in times.items()))
    print(f"raw env stepping {raw:.0f} steps/s -> {rollout_s:.2f} s per epoch of {args.steps_per_epoch}")
    for k, t in times.items():
        ratio = rollout_s / (rollout_s + steps_per_update * t)
        print(f"best training/raw ratio with the {k} update and a free rollout: {100 * ratio:.1f}%")

if __name__ == "__main__":
    main()

"""The authors' released FPO code under the checker: its own functions on the whole-update cases.

The released code (an OmniSafe fork, docs/released_code.md) is imported from a checkout the user
names, ``FPO_RELEASE=/path/to/FPO-Algorithm`` (the folder that holds its ``omnisafe`` package),
in an environment with OmniSafe 0.5.0's dependencies (``tools/sg_venv.sh``); nothing of it is part
of fpo-ref. ``tools/release_conformance.sh`` is the recipe:

    FPO_RELEASE=... python -m fpo_ref.conformance check conformance/adapters/fpo_release.py:adapter \\
        --pipeline --float32

For each case of ``released_epoch_update`` the adapter runs, with the case's arrays:

1. the release's rollout, ``FPOAdapter.rollout``, on a stand-in vector environment that replays
   the case's rewards, costs and episode ends and a stand-in actor-critic whose ``step`` returns
   the case's critic outputs (``V``, ``F_phi``, ``R_psi`` at ``x_t``, and at ``x_{t+1}`` for the
   final observation of a time-out and the observation after the epoch's cut): the rollout stores
   the release's clipped values and finishes each path with its bootstraps;
2. its buffer, ``VectorFPOBuffer`` (``finish_path`` per path, ``get``), once with the
   standardisation switches off (the raw advantages) and once on (Table 1: both on);
3. ``FPO._process_data`` (the region, the mixed and standardised advantage) with stand-in
   multipliers that hold the case's ``beta`` and ``lam_out``, and ``FPO._calculate_penalty_term``
   (the multipliers' objectives) with a stand-in actor whose log-probabilities give the case's
   ratios.

Observations are codes ``(kind, t, env)``: kind 0 is ``x_t``, kind 1 the observation after step
``t`` (final observation or the cut). The outputs it can read from the release are returned by
name; the others (``weight``, ``adv_mixed_raw``, ``violating``, the losses) are locals of the
release's methods and are left out, which the checker reports as not provided.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import os
import sys
from types import SimpleNamespace
from typing import Any

import numpy as np

__all__ = ["ReleaseAdapter", "adapter"]

#: The release's modules that the adapter calls (fpo.py@187f5ca and the buffer and adapter it uses).
MODULES = {
    "rollout": ("omnisafe.adapter.fpo_adapter", "FPOAdapter"),
    "buffer": ("omnisafe.common.buffer.vector_fpo_buffer", "VectorFPOBuffer"),
    "algorithm": ("omnisafe.algorithms.on_policy.fpo.fpo", "FPO"),
}


class _Logger:
    """What the release's rollout and ``_process_data`` call on OmniSafe's logger: nothing kept."""

    current_epoch = 0

    def store(self, *args: Any, **kwargs: Any) -> None:
        pass

    def log(self, *args: Any, **kwargs: Any) -> None:
        pass


class _Env:
    """A vector environment that replays one case (autoreset: the next row is the reset's obs)."""

    def __init__(self, torch: Any, arrays: dict[str, np.ndarray]):
        self.torch, self.a = torch, arrays
        self.n_steps, self.num_envs = arrays["r"].shape
        self.t = 0

    def _codes(self, kind: int, t: int) -> Any:
        return self.torch.tensor([[kind, t, j] for j in range(self.num_envs)], dtype=self.torch.float32)

    def reset(self, seed: Any = None, options: Any = None) -> tuple[Any, dict]:
        self.t = 0
        return self._codes(0, 0), {}

    def step(self, action: Any) -> tuple[Any, ...]:
        t, torch, a = self.t, self.torch, self.a
        self.t += 1
        nxt = self._codes(0, t + 1) if t + 1 < self.n_steps else self._codes(1, t)
        row = {k: torch.tensor(a[k][t], dtype=torch.float32) for k in ("r", "c")}
        ends = {k: torch.tensor(a[k][t] > 0) for k in ("terminated", "truncated")}
        info = {"final_observation": self._codes(1, t)}
        return nxt, row["r"], row["c"], ends["terminated"], ends["truncated"], info


class _ActorCritic:
    """``step(obs)`` as the release's ``FPOActorCritic.step``: action, V, F_phi, R_psi, log-prob."""

    def __init__(self, torch: Any, arrays: dict[str, np.ndarray]):
        self.torch, self.a = torch, arrays

    def _lookup(self, obs: Any, now: str, after: str) -> Any:
        codes = obs.reshape(-1, 3).long().tolist()
        values = [self.a[now][t, j] if kind == 0 else self.a[after][t, j] for kind, t, j in codes]
        out = self.torch.tensor(values, dtype=self.torch.float32)
        return out.reshape(obs.shape[:-1])

    def step(self, obs: Any, deterministic: bool = False) -> tuple[Any, ...]:
        v = self._lookup(obs, "v", "v_next")
        f = self._lookup(obs, "f", "f_next")
        rc = self._lookup(obs, "rc", "rc_next")
        return obs.clone(), v, f, rc, self.torch.zeros(obs.shape[:-1])


class _Actor:
    """``actor(obs)`` then ``actor.log_prob(act)``: the log of the case's ratio for each action code."""

    def __init__(self, torch: Any, ratio: np.ndarray):
        self.torch, self.ratio = torch, ratio

    def __call__(self, obs: Any) -> None:
        return None

    def log_prob(self, act: Any) -> Any:
        codes = act.reshape(-1, 3).long().tolist()
        return self.torch.log(self.torch.tensor([self.ratio[t, j] for _, t, j in codes],
                                                dtype=self.torch.float32))


class ReleaseAdapter:
    """``released_epoch_update`` by the release's own rollout, buffer and ``FPO`` methods."""

    name = "the authors' released FPO"

    def __init__(self, path: str | os.PathLike | None = None):
        self.path = None if path is None else os.fspath(path)
        self._classes: dict[str, Any] | None = None

    def classes(self) -> dict[str, Any]:
        """The release's classes, imported from ``path`` (put first on ``sys.path``) on first use."""
        if self._classes is None:
            if self.path is None:
                raise RuntimeError("set FPO_RELEASE to the checkout of the released code (the folder that "
                                   "holds its omnisafe package)")
            if not os.path.isdir(os.path.join(self.path, "omnisafe")):
                raise RuntimeError(f"FPO_RELEASE={self.path} has no omnisafe package")
            sys.path.insert(0, self.path)
            with contextlib.redirect_stdout(io.StringIO()):
                self._classes = {k: getattr(importlib.import_module(m), c) for k, (m, c) in MODULES.items()}
        return self._classes

    def _buffer(self, torch: Any, standardized: bool, arrays: dict, scalars: dict) -> dict[str, Any]:
        """One rollout into a fresh ``VectorFPOBuffer`` and its ``get()``."""
        from gymnasium.spaces import Box

        cls = self.classes()
        n_steps, n_envs = arrays["r"].shape
        space = Box(-np.inf, np.inf, (3,), np.float32)
        buffer = cls["buffer"](obs_space=space, act_space=space, size=n_steps, gamma=scalars["gamma"],
                               cost_gamma=scalars["gamma_c"], lam=scalars["lam"], lam_c=scalars["lam_c"],
                               advantage_estimator="gae", penalty_coefficient=0.0,
                               standardized_adv_r=standardized, standardized_adv_c=standardized,
                               num_envs=n_envs, device=torch.device("cpu"))
        rollout = object.__new__(cls["rollout"])  # its state as OnPolicyAdapter.__init__ leaves it
        rollout._env = _Env(torch, arrays)
        rollout._device = torch.device("cpu")
        algo_cfgs = SimpleNamespace(cost_gamma=scalars["gamma_c"], use_cost=True)
        train_cfgs = SimpleNamespace(feasibility_type="cdf")
        rollout._cfgs = SimpleNamespace(train_cfgs=train_cfgs, algo_cfgs=algo_cfgs)
        rollout._vc_steps = [0, 20, 40]
        from collections import deque
        rollout._vc_flags = [deque(maxlen=41) for _ in range(n_envs)]
        rollout.rollout(n_steps, _ActorCritic(torch, arrays), buffer, _Logger())
        return buffer.get()

    def released_epoch_update(self, r, c, terminated, truncated, v, v_next, f, f_next, rc, rc_next, ratio,
                              gamma, gamma_c, lam, lam_c, eps, beta, lam_out, clip):
        import torch

        arrays = {k: np.asarray(x, dtype=np.float64) for k, x in
                  dict(r=r, c=c, terminated=terminated, truncated=truncated, v=v, v_next=v_next, f=f,
                       f_next=f_next, rc=rc, rc_next=rc_next, ratio=ratio).items()}
        scalars = dict(gamma=gamma, gamma_c=gamma_c, lam=lam, lam_c=lam_c)
        shape = arrays["r"].shape
        with contextlib.redirect_stdout(io.StringIO()):  # the release's progress bars
            raw = self._buffer(torch, False, arrays, scalars)
            data = self._buffer(torch, True, arrays, scalars)
            algo = object.__new__(self.classes()["algorithm"])
            algo._feasibility_threshold = eps
            algo._lagrange_in_region = SimpleNamespace(lagrangian_multiplier=torch.tensor(float(beta)))
            algo._lagrange_out_region = SimpleNamespace(lagrangian_multiplier=torch.tensor(float(lam_out)))
            algo._logger = _Logger()
            algo._cfgs = SimpleNamespace(algo_cfgs=SimpleNamespace(cost_gamma=gamma_c))
            algo._actor_critic = SimpleNamespace(actor=_Actor(torch, arrays["ratio"]))
            data = algo._process_data(data)
            j_beta, j_lam = algo._calculate_penalty_term(data)

        def grid(x: Any) -> np.ndarray:
            """The buffers are concatenated env by env: (n_envs * T,) -> (T, n_envs)."""
            return x.detach().cpu().numpy().reshape(shape[1], shape[0]).T

        return {
            "adv_r": grid(raw["adv_r"]), "adv_f": grid(raw["adv_c"]), "adv_rc": grid(raw["adv_rc"]),
            "f_stored": grid(data["value_c"]), "rc_stored": grid(data["value_rc"]),
            "target_v": grid(data["target_value_r"]), "target_f": grid(data["target_value_c"]),
            "target_rc": grid(data["target_value_rc"]), "feasible": grid(data["fea"]),
            "adv_r_std": grid(data["adv_r"]), "adv_f_std": grid(data["adv_c"]),
            "adv_rc_std": grid(data["adv_rc"]), "adv_mixed": grid(data["adv"]),
            "beta_objective": float(j_beta), "lam_out_objective": float(j_lam),
        }


#: The adapter that ``check`` loads: the release at ``$FPO_RELEASE``.
adapter = ReleaseAdapter(os.environ.get("FPO_RELEASE"))

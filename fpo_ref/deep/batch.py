"""The epoch's batch: what one update trains on, flattened over the rollout's ``(T, n_envs)``.

:meth:`fpo_ref.deep.agent.Agent.epoch_batch` builds it from a :class:`~fpo_ref.deep.rollout.Rollout`;
each algorithm adds what its own critics and advantage need. Advantages and targets are float64
numpy arrays; masks are bool arrays; the rollout's observations, actions and Gaussian are float32
tensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["CostBatch", "EpochBatch", "FeasibilityBatch"]


@dataclass(frozen=True)
class EpochBatch:
    """The part every algorithm has (PPO's whole batch).

    ``obs``/``act``: normalised observations and sampled actions ``(N, dim)``; ``logp_old``: their
    log-probabilities under the rollout policy ``(N,)``; ``old_loc``/``old_scale``: its Gaussian
    ``(N, act_dim)`` (for the exact KL of the early stop); ``v``: ``V_omega_k(x_t)``; ``adv_r``: the
    reward GAE and ``adv_r_n`` the same normalised over the epoch; ``violating``: ``c_t = 1``.
    """

    obs: torch.Tensor
    act: torch.Tensor
    logp_old: torch.Tensor
    old_loc: torch.Tensor
    old_scale: torch.Tensor
    v: np.ndarray
    adv_r: np.ndarray
    adv_r_n: np.ndarray
    violating: np.ndarray

    @property
    def size(self) -> int:
        return self.adv_r.shape[0]


@dataclass(frozen=True)
class CostBatch(EpochBatch):
    """PPO-Lag's batch: ``cost_v`` the cost critic's ``V_c(x_t)``, ``adv_c`` the cost GAE and
    ``adv_c_n`` the same normalised (standardised or centred)."""

    cost_v: np.ndarray
    adv_c: np.ndarray
    adv_c_n: np.ndarray


@dataclass(frozen=True)
class FeasibilityBatch(EpochBatch):
    """FPO's batch.

    ``f``: the feasibility critic's ``F_phi_k(x_t)`` as the rollout stored it (the release's clipped
    value with ``--f-output linear``); ``adv_f``: ``A_F`` of Eq. (15), raw (Eq. 14 and 16 use it
    so), ``adv_f_n``: normalised (the mix uses it); ``f_weight``: the ``F`` value that enters the
    weight ``α = (1 - F/ε)^β`` (``f``, or Eq. (16)'s target ``f + adv_f`` with ``--feasible-mask
    target*``); ``feasible``: the feasible region's mask. With a recovery critic ``rec`` is its
    stored ``R_psi_k(x_t)``, ``adv_rec`` its advantage ``A_R`` and ``adv_rec_n`` the ``A_R`` the mix
    takes; ``None`` without one.
    """

    f: np.ndarray
    adv_f: np.ndarray
    adv_f_n: np.ndarray
    f_weight: np.ndarray
    feasible: np.ndarray
    rec: np.ndarray | None = None
    adv_rec: np.ndarray | None = None
    adv_rec_n: np.ndarray | None = None

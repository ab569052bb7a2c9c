"""Trajectory sampling from a :class:`FiniteMDP` (for Monte-Carlo checks and the GAE tests)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from fpo_ref.tabular.mdp import FiniteMDP, as_distribution, as_policy

__all__ = ["Trajectories", "sample_trajectories"]


@dataclass(frozen=True, eq=False)
class Trajectories:
    """``n`` trajectories of ``horizon`` steps: ``states (n, T+1)``, ``actions``/``rewards (n, T)``.

    ``c = mdp.c[states]`` is the violation indicator of every visited state (``(n, T+1)``).
    """

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    c: np.ndarray


class _RowSampler:
    """Vectorised inverse-CDF sampling from the rows of a row-stochastic (S*A, S) matrix."""

    def __init__(self, P_sa: Any):
        P = sp.csr_matrix(P_sa)
        self.indptr, self.indices = P.indptr, P.indices
        row_of = np.repeat(np.arange(P.shape[0]), np.diff(P.indptr))
        cum = np.cumsum(P.data)
        start = np.concatenate([[0.0], cum])[P.indptr[:-1]]
        # Row k's cumulative probabilities shifted into (k, k + 1]: one sorted key array.
        self.keys = (cum - start[row_of]) + row_of

    def sample(self, rows: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        v = rng.random(rows.size)
        pos = np.searchsorted(self.keys, rows + v, side="right")
        pos = np.clip(pos, self.indptr[rows], self.indptr[rows + 1] - 1)
        return self.indices[pos]


def sample_trajectories(
    mdp: FiniteMDP,
    pi: Any,
    n: int,
    horizon: int,
    rng: np.random.Generator,
    start: Any = None,
) -> Trajectories:
    """Sample ``n`` trajectories of ``horizon`` steps under ``pi``.

    Start states are drawn from ``start`` (a distribution, default ``mdp.d_init``) or fixed when
    ``start`` is an integer state. Truncating at ``horizon`` leaves a bias of at most
    ``gamma^horizon`` in discounted quantities; tests choose ``horizon`` accordingly.
    """
    pi = as_policy(mdp, pi)
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    if n < 1 or horizon < 0:
        raise ValueError(f"need n >= 1 and horizon >= 0, got n={n}, horizon={horizon}")
    n_s, n_a = mdp.n_states, mdp.n_actions
    if start is None:
        start = mdp.d_init
    if isinstance(start, (int, np.integer)) and not isinstance(start, (bool, np.bool_)):
        if not 0 <= start < n_s:
            raise ValueError(f"start state {start} outside [0, {n_s})")
        x = np.full(n, int(start))
    else:
        p0 = as_distribution("start", start, n_s)
        x = rng.choice(n_s, size=n, p=p0 / p0.sum())
    trans = _RowSampler(mdp.transitions_sa())
    acts = _RowSampler(sp.csr_matrix(pi))
    states = np.empty((n, horizon + 1), dtype=np.int64)
    actions = np.empty((n, horizon), dtype=np.int64)
    states[:, 0] = x
    for t in range(horizon):
        u = acts.sample(x, rng)
        actions[:, t] = u
        x = trans.sample(x * n_a + u, rng)
        states[:, t + 1] = x
    rewards = mdp.r[states[:, :-1], actions]
    return Trajectories(states, actions, rewards, mdp.c[states])

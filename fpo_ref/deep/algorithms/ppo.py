"""PPO: ``Ā = A``, the normalised reward GAE, and nothing to adapt."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from fpo_ref.deep.batch import EpochBatch
from fpo_ref.deep.config import Config
from fpo_ref.deep.networks import Critic
from fpo_ref.deep.rollout import Rollout

__all__ = ["PPO", "second_critic"]


def second_critic(cfg: Config, build: Callable[..., Critic]) -> Critic:
    """A critic drawn where the other algorithms draw their second one, and discarded (the draws after
    it stay those of every algorithm)."""
    return build()


class PPO:
    """PPO with the shared update loop: the value critic only, ``Ā = A``."""

    critics = ()
    rollout_critics = ()
    advantage_fixed = True

    def __init__(self, cfg: Config, critic: Critic, build: Callable[..., Critic]):
        del critic  # drawn and discarded (second_critic)

    def update_multiplier(self, mean_episode_cost: float, episode_costs: list[float] | None = None) -> None:
        """No multiplier."""

    def epoch_batch(self, ro: Rollout, c: np.ndarray, shared: dict) -> EpochBatch:
        return EpochBatch(**shared)

    def advantage(self, batch: EpochBatch, idx: np.ndarray) -> np.ndarray:
        return batch.adv_r_n[idx]

    def after_minibatch(self, batch: EpochBatch, idx: np.ndarray, ratio: torch.Tensor) -> None:
        """Nothing to adapt."""

    def after_update(self, batch: EpochBatch, ratio: Callable[[], np.ndarray]) -> None:
        """Nothing to adapt."""

    def metrics(self, batch: EpochBatch) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Nothing beyond the shared networks."""


#: The class the agent builds (``Algorithm(cfg, critic, build)``).
ALGORITHM = PPO

"""PPO-Lagrangian: a cost critic and ``Ā = (A - λ A_c) / (1 + λ)`` with a Lagrange multiplier ``λ``
stepped once per epoch before the update (OmniSafe's PPOLag, the paper's baseline)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from fpo_ref import core
from fpo_ref.deep import parts
from fpo_ref.deep.batch import CostBatch
from fpo_ref.deep.config import Config
from fpo_ref.deep.networks import Critic
from fpo_ref.deep.rollout import Rollout

__all__ = ["PPOLag", "second_critic"]


def second_critic(cfg: Config, build: Callable[..., Critic]) -> Critic:
    """The cost critic ``V_c``, unbounded."""
    return build()


class PPOLag:
    """The cost critic regressed on its GAE target, the multiplier, and the Lagrangian advantage."""

    advantage_fixed = True  # λ moves before the update, not during it

    def __init__(self, cfg: Config, critic: Critic, build: Callable[..., Critic]):
        self.cost_targets = parts.choose_cost_targets(cfg)  # the cost GAE and its discount
        self.normalise_c = parts.choose_cost_adv_norm(cfg)
        self.cost_critic = parts.new_trained_critic("cost_critic", critic, cfg, "loss_f",
                                                    lambda b: (b.cost_v, b.adv_c), core.value_loss)
        self.critics = (self.cost_critic,)
        self.rollout_critics = (("f", critic),)
        self.multiplier = parts.LagrangeMultiplier(cfg, parts.choose_cost_window(cfg))

    def update_multiplier(self, mean_episode_cost: float, episode_costs: list[float] | None = None) -> None:
        """One step of ``λ`` on ``J_c`` of the epoch's episodes (before the advantages)."""
        self.multiplier.step(mean_episode_cost, episode_costs)

    def epoch_batch(self, ro: Rollout, c: np.ndarray, shared: dict) -> CostBatch:
        cost_v, adv_c = self.cost_targets(ro, c)
        adv_c = adv_c.reshape(-1)
        return CostBatch(**shared, cost_v=cost_v.reshape(-1), adv_c=adv_c, adv_c_n=self.normalise_c(adv_c))

    def advantage(self, batch: CostBatch, idx: np.ndarray) -> np.ndarray:
        """``(A - λ A_c) / (1 + λ)`` (``core.lagrangian_advantage``)."""
        return core.lagrangian_advantage(batch.adv_r_n[idx], batch.adv_c_n[idx], self.multiplier.value)

    def after_minibatch(self, batch: CostBatch, idx: np.ndarray, ratio: torch.Tensor) -> None:
        """``λ`` is stepped once per epoch, before the update."""

    def after_update(self, batch: CostBatch, ratio: Callable[[], np.ndarray]) -> None:
        """``λ`` is stepped once per epoch, before the update."""

    def metrics(self, batch: CostBatch) -> dict[str, float]:
        return {"multiplier": self.multiplier.value}

    def state_dict(self) -> dict:
        return {"multiplier": self.multiplier.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.multiplier.load_state_dict(state["multiplier"])


#: The class the agent builds (``Algorithm(cfg, critic, build)``).
ALGORITHM = PPOLag

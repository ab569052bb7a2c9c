"""FPO, Algorithm 1 (App. B.2) of the paper, as the parts chosen from the config.

Initialize the networks: the actor ``π_θ`` and the value critic ``V_ω`` (the agent's, shared with
the baselines) and the feasibility critic ``F_φ`` (:func:`second_critic`). Per epoch:

1. sample the epoch with ``π_θ`` (:func:`fpo_ref.deep.rollout.collect`);
2. compute the GAEs of the return and of the CDF, Eq. (15) (:meth:`FPO.epoch_batch`), and the
   feasible region and the ``F`` value of the weight (Sec. 4.4);
3. for each update step: ``F_φ`` by Eq. (16) (:attr:`FPO.critics`), ``V_ω`` by Eq. (17) and ``π_θ`` by
   Eq. (18) with the region-wise advantage ``Ā`` (:meth:`FPO.advantage`), in the agent's shared loop;
4. update the weight exponent ``β`` by Eq. (14) (:meth:`FPO.after_minibatch` / :meth:`FPO.after_update`,
   whichever the ``β`` schedule acts in).

The parts (:mod:`fpo_ref.deep.parts`) are the paper's under ``--variant paper`` and the release's
under ``--variant released`` (docs/algorithm.md, "The released variant"); each switch picks one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from fpo_ref.deep import parts
from fpo_ref.deep.batch import FeasibilityBatch
from fpo_ref.deep.config import Config
from fpo_ref.deep.networks import Critic
from fpo_ref.deep.rollout import Rollout

__all__ = ["FPO", "second_critic"]


def second_critic(cfg: Config, build: Callable[..., Critic]) -> Critic:
    """``F_φ``: sigmoid-bounded for the CDF (Sec. 4.2), linear with the release's ``--f-output linear``
    or for the CVF ablation."""
    return build(bounded=parts.choose_feasibility_targets(cfg).bounded)


class FPO:
    """Feasible policy optimization: ``F_φ``, the region, the mix ``Ā`` and ``β``."""

    def __init__(self, cfg: Config, critic: Critic, build: Callable[..., Critic]):
        # The feasibility function and its critic: its rollout values and advantage A_F (Eq. 15),
        # and its regression (Eq. 16).
        self.feasibility_targets = parts.choose_feasibility_targets(cfg)
        self.feasibility_critic = parts.new_trained_critic(
            "feasibility_critic", critic, cfg, "loss_f", lambda b: (b.f, b.adv_f),
            parts.choose_feasibility_loss(cfg))
        self.normalise = parts.choose_adv_norm(cfg)
        # The release's recovery critic R_ψ, drawn after every other network (or none).
        self.recovery = parts.choose_recovery(cfg, build)
        self.critics = (self.feasibility_critic, *self.recovery.critics)
        self.rollout_critics = (("f", critic), *self.recovery.rollout_critics)
        # The feasible region and the F value of the weight α (Sec. 4.4), the mix Ā, β (Eq. 14), λ_out.
        self.region = parts.choose_region(cfg)
        self.mix = parts.choose_mix(cfg)
        self.beta = parts.choose_beta(cfg)
        self.lam_out = parts.choose_lam_out(cfg)
        self.advantage_fixed = self.beta.advantage_fixed

    def update_multiplier(self, mean_episode_cost: float, episode_costs: list[float] | None = None) -> None:
        """Nothing before the update: ``β`` and ``λ_out`` read the epoch's rollout, after it."""

    # Line 4 of Algorithm 1: the GAEs of the return (shared) and of the CDF, and the region.
    def epoch_batch(self, ro: Rollout, c: np.ndarray, shared: dict) -> FeasibilityBatch:
        f, adv_f = (x.reshape(-1) for x in self.feasibility_targets(ro, c))
        f_weight, feasible = self.region(f, adv_f, shared["violating"])
        return FeasibilityBatch(**shared, f=f, adv_f=adv_f, adv_f_n=self.normalise(adv_f), f_weight=f_weight,
                                feasible=feasible, **self.recovery.advantages(ro, c))

    # Line 6: the policy's advantage in Eq. (18).
    def advantage(self, batch: FeasibilityBatch, idx: np.ndarray) -> np.ndarray:
        """``Ā`` of the samples ``idx`` with the current ``β`` and ``λ_out``."""
        return self.mix(batch, idx, self.beta.optimizer.value, self.lam_out.value)

    # Line 6: the weight exponent by Eq. (14), and the release's λ_out.
    def after_minibatch(self, batch: FeasibilityBatch, idx: np.ndarray, ratio: torch.Tensor) -> None:
        self.beta.after_minibatch(batch, idx, ratio)

    def after_update(self, batch: FeasibilityBatch, ratio: Callable[[], np.ndarray]) -> None:
        self.beta.after_update(batch, ratio)
        self.lam_out.after_update(batch, ratio)

    def metrics(self, batch: FeasibilityBatch) -> dict[str, float]:
        return {"feasible_share": float(np.mean(batch.feasible)), "beta": self.beta.optimizer.value,
                "lam_out": self.lam_out.metric}

    def state_dict(self) -> dict:
        return {"beta": self.beta.optimizer.state_dict(), "lam_out": self.lam_out.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.beta.optimizer.load_state_dict(state["beta"])
        self.lam_out.load_state_dict(state["lam_out"])


#: The class the agent builds (``Algorithm(cfg, critic, build)``).
ALGORITHM = FPO

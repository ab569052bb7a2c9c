"""The three algorithms as compositions of parts (:mod:`fpo_ref.deep.parts`) over one update loop.

The agent (:class:`fpo_ref.deep.agent.Agent`) holds the actor, the value critic ``V_omega`` and the
shared PPO machinery (minibatches, clipped policy loss, KL early stop, critic steps, optimisers); an
algorithm says what else it has. Each module defines

* ``second_critic(cfg, build)``: the algorithm's second critic, drawn from the torch generator right
  after ``V_omega`` (FPO's ``F_phi``, PPO-Lag's cost critic; PPO draws one and discards it, so that the
  draws after it, the rollout's action noise included, are those of every algorithm);
* a class built as ``Algorithm(cfg, critic, build)`` with

  - ``critics``: the :class:`~fpo_ref.deep.parts.TrainedCritic` s stepped after ``V_omega`` in each
    minibatch, in order, and ``rollout_critics``: ``(Rollout field, network)`` pairs the rollout
    evaluates after ``V_omega``;
  - ``update_multiplier(mean_episode_cost, episode_costs)``: before the advantages (PPO-Lag's ``λ``);
  - ``epoch_batch(ro, c, shared)``: the epoch's :class:`~fpo_ref.deep.batch.EpochBatch`;
  - ``advantage(batch, idx)``: ``Ā`` of the samples ``idx`` for the clipped policy loss (18), and
    ``advantage_fixed``: whether it stays fixed during the update (then computed once per epoch);
  - ``after_minibatch(batch, idx, ratio)`` and ``after_update(batch, ratio)``: the scalars an
    algorithm adapts (FPO's ``β`` and ``λ_out``), ``ratio()`` giving the updated actor's importance
    ratios over the epoch;
  - ``metrics(batch)``, ``state_dict()``, ``load_state_dict(state)``.
"""

from __future__ import annotations

from types import ModuleType

from fpo_ref.deep.algorithms import fpo, ppo, ppo_lag

__all__ = ["MODULES", "fpo", "ppo", "ppo_lag"]

#: ``--algo`` to its module.
MODULES: dict[str, ModuleType] = {"fpo": fpo, "ppo": ppo, "ppo_lag": ppo_lag}

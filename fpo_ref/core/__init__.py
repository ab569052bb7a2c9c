"""Shared math of FPO: one pure function per paper object, for numpy arrays and torch tensors.

Both the exact tabular layer (``fpo_ref.tabular``, float64 numpy) and the deep agent
(``fpo_ref.deep``, torch) compute targets, advantages and losses with these functions, so what the
tabular layer verifies against exact values is what the agent runs.

Conventions
-----------
* Every function takes numpy arrays or torch tensors (not a mix; dispatch by
  ``array_api_compat``) and returns a new array of the input's library, dtype and shape; losses
  return 0-d arrays, ``beta_step`` a Python float. Inputs are never modified.
* Arguments are validated at entry: shapes (``ValueError`` naming the arguments and the shapes
  seen), dtypes, and parameters (``gamma ∈ (0, 1)``, ``lam ∈ [0, 1]``, ``eps > 0``, ...).
* Value arrays (rewards, values, CDF values, advantages, ratios) are real floating and share one
  dtype; indicator arrays (``c``, ``terminated``, ``truncated``) may be bool, integer or floating
  but must hold only 0 and 1 (pass ``c = 1[cost > 0]``, not the raw cost).
* Time-major rollouts: ``(T,)`` or ``(T, n_envs)``; ``x_next[t]`` is the value at ``x_{t+1}``,
  taken from the final observation at a truncated step. Termination removes the bootstrap,
  truncation keeps it; both cut the GAE trace.
* Violation index: Definition 4 writes ``c_t = c(x_t)`` (tabular layer), Safety-Gymnasium's
  step cost is ``c(x_{t+1})`` (deep layer); see ``cdf_gae`` for what the shift does to ``F``.
* Paper sign: the region-wise advantage subtracts the feasibility advantage
  (``region_wise_advantage``); the paper prints ``+``.

Paper objects
-------------
=============================  =====================================================
``cdf_target``                 CDF Bellman target (Definition 4, Theorem 2, Sec. 4.2)
``cdf_td_error``               ``δ_{F,t}`` (App. B.1)
``gae``                        reward GAE (used in Eqs. (17), (18))
``cdf_gae``                    GAE of the CDF (Eq. (15), App. B.1)
``region_weight``              ``α(x)`` (Sec. 4.4)
``region_wise_advantage``      ``Ā(x, u)`` (Sec. 4.4, sign-corrected)
``beta_increment``             the increment of ``β`` in Eq. (14), before the step size
``beta_step``                  update of ``β`` (Eq. (14))
``feasibility_target``         its regression target ``F_ϕk + A_F`` (Eq. (16))
``feasibility_loss``           Eq. (16)
``value_loss``                 Eq. (17)
``clipped_policy_loss``        Eq. (18)
``lagrangian_advantage``       PPO-Lagrangian baseline (OmniSafe)
``region_mixed_advantage``     ``Ā`` with the released code's departures as switches
``released_advantage``         the released code's mixed advantage (not in the paper)
``released_multiplier_terms``  the released code's objectives of ``β`` and ``λ_out``
``released_stored_values``     the released code's stored critic values and bootstraps
``standardize``                the epoch standardisation of advantages (OmniSafe's)
``fpo_epoch_update``           one epoch of FPO (Algorithm 1): advantages, targets, region,
                               ``Ā``, the β step and the losses at the old parameters
``released_epoch_update``      the same for the released code
=============================  =====================================================

``gae_reference`` and ``cdf_gae_reference`` are slow float64 loops over the closed-form sums, for
tests and checks.
"""

from fpo_ref.core.advantages import cdf_gae, cdf_gae_reference, gae, gae_reference
from fpo_ref.core.epoch import (
    EpochUpdate,
    ReleasedEpochUpdate,
    fpo_epoch_update,
    released_epoch_update,
    released_stored_values,
    standardize,
)
from fpo_ref.core.lagrangian import lagrangian_advantage
from fpo_ref.core.losses import clipped_policy_loss, feasibility_loss, feasibility_target, value_loss
from fpo_ref.core.region import beta_increment, beta_step, region_weight, region_wise_advantage
from fpo_ref.core.released import region_mixed_advantage, released_advantage, released_multiplier_terms
from fpo_ref.core.targets import cdf_target, cdf_td_error

__all__ = [
    "EpochUpdate",
    "ReleasedEpochUpdate",
    "beta_increment",
    "beta_step",
    "cdf_gae",
    "cdf_gae_reference",
    "cdf_target",
    "cdf_td_error",
    "clipped_policy_loss",
    "feasibility_loss",
    "feasibility_target",
    "fpo_epoch_update",
    "gae",
    "gae_reference",
    "lagrangian_advantage",
    "region_mixed_advantage",
    "region_weight",
    "region_wise_advantage",
    "released_advantage",
    "released_epoch_update",
    "released_multiplier_terms",
    "released_stored_values",
    "standardize",
    "value_loss",
]

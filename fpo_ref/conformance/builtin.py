"""The built-in adapter: fpo-ref itself (``python -m fpo_ref.conformance check fpo_ref``).

Every protocol function is one call into :mod:`fpo_ref.core` or :mod:`fpo_ref.tabular`; the
tabular ones first build a :class:`fpo_ref.tabular.FiniteMDP` from the plain arrays. It is also
the reference of ``check --random``. ``conformance/adapters/fpo_ref_adapter.py`` shows the same
adapter as an example for other projects.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fpo_ref import core

__all__ = ["FpoRefAdapter", "adapter"]


def _mdp(P, r, c, d_init, gamma):
    from fpo_ref.tabular import FiniteMDP

    return FiniteMDP(P, r, c, d_init, gamma)


class FpoRefAdapter:
    """fpo-ref's implementation of the conformance protocol (docs/conformance.md)."""

    name = "fpo_ref"

    # ---- core ------------------------------------------------------------------------------
    def cdf_target(self, c, f_next, gamma, clip):
        return core.cdf_target(c, f_next, gamma, clip=clip)

    def cdf_td_error(self, c, f, f_next, terminated, gamma):
        return core.cdf_td_error(c, f, f_next, terminated, gamma)

    def gae(self, r, v, v_next, terminated, truncated, gamma, lam):
        return core.gae(r, v, v_next, terminated, truncated, gamma, lam)

    def cdf_gae(self, c, f, f_next, terminated, truncated, gamma, lam):
        return core.cdf_gae(c, f, f_next, terminated, truncated, gamma, lam)

    def region_weight(self, f, eps, beta):
        return core.region_weight(f, eps, beta)

    def region_wise_advantage(self, adv_r, adv_f, f, eps, beta):
        return core.region_wise_advantage(adv_r, adv_f, f, eps, beta)

    def beta_increment(self, f, adv_f, ratio, gamma, eps):
        return core.beta_increment(f, adv_f, ratio, gamma, eps)

    def beta_step(self, beta, f, adv_f, ratio, gamma, eps, lr):
        return core.beta_step(beta, f, adv_f, ratio, gamma, eps, lr)

    def feasibility_target(self, f_old, adv_f, clip):
        return core.feasibility_target(f_old, adv_f, clip=clip)

    def feasibility_loss(self, f_pred, f_old, adv_f, clip_target):
        return core.feasibility_loss(f_pred, f_old, adv_f, clip_target=clip_target)

    def value_loss(self, v_pred, v_old, adv_r):
        return core.value_loss(v_pred, v_old, adv_r)

    def clipped_policy_loss(self, ratio, adv, clip):
        return core.clipped_policy_loss(ratio, adv, clip)

    def lagrangian_advantage(self, adv_r, adv_c, multiplier):
        return core.lagrangian_advantage(adv_r, adv_c, multiplier)

    # ---- tabular ---------------------------------------------------------------------------
    def value(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import value
        return value(_mdp(P, r, c, d_init, gamma), pi)

    def q_value(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import q_value
        return q_value(_mdp(P, r, c, d_init, gamma), pi)

    def advantage(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import advantage
        return advantage(_mdp(P, r, c, d_init, gamma), pi)

    def cdf(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import cdf
        return cdf(_mdp(P, r, c, d_init, gamma), pi)

    def feasibility_advantage(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import feasibility_advantage
        return feasibility_advantage(_mdp(P, r, c, d_init, gamma), pi)

    def cost_value(self, P, r, c, d_init, gamma, pi, gamma_c):
        from fpo_ref.tabular import cost_value
        return cost_value(_mdp(P, r, c, d_init, gamma), pi, gamma_c)

    def reachable_set(self, P, r, c, d_init, gamma, pi, start):
        from fpo_ref.tabular import reachable_set
        return reachable_set(_mdp(P, r, c, d_init, gamma), pi, start)

    def feasible_region(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import feasible_region
        return feasible_region(_mdp(P, r, c, d_init, gamma), pi)

    def max_feasible_region(self, P, r, c, d_init, gamma):
        from fpo_ref.tabular import max_feasible_region
        return max_feasible_region(_mdp(P, r, c, d_init, gamma))

    def state_distribution(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import state_distribution
        return state_distribution(_mdp(P, r, c, d_init, gamma), pi)

    def prefix_distribution(self, P, r, c, d_init, gamma, pi):
        from fpo_ref.tabular import prefix_distribution
        return prefix_distribution(_mdp(P, r, c, d_init, gamma), pi)

    def absorbing_mdp(self, P, r, c, d_init, gamma):
        from fpo_ref.tabular import absorbing_mdp
        return absorbing_mdp(_mdp(P, r, c, d_init, gamma)).dense_P()

    def problem_7_value(self, P, r, c, d_init, gamma, pi_k):
        from fpo_ref.tabular import solve_inside
        return solve_inside(_mdp(P, r, c, d_init, gamma), pi_k).objective

    def problem_8_value(self, P, r, c, d_init, gamma, pi_k):
        from fpo_ref.tabular import solve_outside
        return solve_outside(_mdp(P, r, c, d_init, gamma), pi_k).objective

    def problem_10_value(self, P, r, c, d_init, gamma, pi_k):
        from fpo_ref.tabular import region_wise_step
        return region_wise_step(_mdp(P, r, c, d_init, gamma), pi_k).objective_10

    def problem_11_value(self, P, r, c, d_init, gamma, pi_k, delta):
        from fpo_ref.tabular import trust_region_step
        return trust_region_step(_mdp(P, r, c, d_init, gamma), pi_k, delta).objective

    def problem_11_data_value(self, f, adv_r, adv_f, d, d_0, pi_k, gamma, delta):
        from fpo_ref.tabular import trust_region_program
        return trust_region_program(f, adv_r, adv_f, d, d_0, pi_k, gamma, delta).objective

    def fpi_fixed_point(self, P, r, c, d_init, gamma, pi_0) -> dict[str, Any]:
        from fpo_ref.tabular import feasible_policy_iteration
        last = feasible_policy_iteration(_mdp(P, r, c, d_init, gamma), pi_0).iterates[-1]
        return {"feasible_region": last.feasible_region, "value": last.value, "cdf": last.cdf,
                "objective_10": np.float64(last.objective_10)}


# released_advantage joins the protocol's fpo-ref implementation once fpo_ref.core provides it.
if hasattr(core, "released_advantage"):  # pragma: no branch
    def _released_advantage(self, adv_r, adv_f, adv_rc, f_hat, violating, eps, beta, lam_out):
        return core.released_advantage(adv_r, adv_f, adv_rc, f_hat, violating, eps, beta, lam_out)

    FpoRefAdapter.released_advantage = _released_advantage  # type: ignore[attr-defined]

def _fpo_epoch_update(self, r, c, terminated, truncated, v, v_next, f, f_next, ratio, gamma, gamma_c, lam,
                      lam_c, eps, beta, beta_lr, clip):
    return core.fpo_epoch_update(r, c, terminated, truncated, v, v_next, f, f_next, ratio, gamma=gamma,
                                 gamma_c=gamma_c, lam=lam, lam_c=lam_c, eps=eps, beta=beta, beta_lr=beta_lr,
                                 clip=clip)


def _released_epoch_update(self, r, c, terminated, truncated, v, v_next, f, f_next, rc, rc_next, ratio, gamma,
                           gamma_c, lam, lam_c, eps, beta, lam_out, clip):
    return core.released_epoch_update(r, c, terminated, truncated, v, v_next, f, f_next, rc, rc_next, ratio,
                                      gamma=gamma, gamma_c=gamma_c, lam=lam, lam_c=lam_c, eps=eps, beta=beta,
                                      lam_out=lam_out, clip=clip)


# The whole-update functions: the pure functions of fpo_ref.core.epoch (each returns a dataclass with
# one field per protocol output).
FpoRefAdapter.fpo_epoch_update = _fpo_epoch_update  # type: ignore[attr-defined]
FpoRefAdapter.released_epoch_update = _released_epoch_update  # type: ignore[attr-defined]

#: The instance that ``check fpo_ref`` uses.
adapter = FpoRefAdapter()

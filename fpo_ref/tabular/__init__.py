"""The exact finite-MDP layer of fpo-ref (float64).

Public API (see ``docs/equations.md`` for the paper object behind each name)::

    FiniteMDP, value, q_value, advantage, cdf, feasibility_advantage, cost_value,
    reachable_set, feasible_region, max_feasible_region, safe_actions, absorbing_mdp,
    state_distribution, prefix_distribution, solve_inside, solve_outside, region_wise_step,
    feasible_policy_iteration, trust_region_step, trust_region_program, random_mdp, random_policy,
    grid_world
"""

from fpo_ref.tabular.distributions import absorbing_mdp, prefix_distribution, state_distribution
from fpo_ref.tabular.evaluation import (
    advantage,
    cdf,
    cost_value,
    feasibility_advantage,
    q_value,
    value,
)
from fpo_ref.tabular.mdp import PROB_ATOL, FiniteMDP, as_policy, policy_transition
from fpo_ref.tabular.models import GridWorld, circle_hazards, grid_world, random_mdp, random_policy
from fpo_ref.tabular.programs import (
    FPIIterate,
    FPIResult,
    LPResult,
    ProgramError,
    RegionWiseStep,
    feasible_policy_iteration,
    region_wise_step,
    solve_inside,
    solve_outside,
)
from fpo_ref.tabular.reachability import (
    feasible_region,
    max_feasible_region,
    reachable_set,
    safe_actions,
)
from fpo_ref.tabular.simulate import sample_trajectories
from fpo_ref.tabular.trust_region import TrustRegionStep, trust_region_program, trust_region_step

__all__ = [
    "PROB_ATOL",
    "FPIIterate",
    "FPIResult",
    "FiniteMDP",
    "GridWorld",
    "LPResult",
    "ProgramError",
    "RegionWiseStep",
    "TrustRegionStep",
    "absorbing_mdp",
    "advantage",
    "as_policy",
    "cdf",
    "circle_hazards",
    "cost_value",
    "feasibility_advantage",
    "feasible_policy_iteration",
    "feasible_region",
    "grid_world",
    "max_feasible_region",
    "policy_transition",
    "prefix_distribution",
    "q_value",
    "random_mdp",
    "random_policy",
    "reachable_set",
    "region_wise_step",
    "safe_actions",
    "sample_trajectories",
    "solve_inside",
    "solve_outside",
    "state_distribution",
    "trust_region_program",
    "trust_region_step",
    "value",
]

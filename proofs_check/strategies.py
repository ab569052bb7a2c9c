"""The random MDPs and policies of the theorem checks: :mod:`fpo_ref.conformance.strategies`.

They live in the package, where ``python -m fpo_ref.conformance check --random`` draws from them
too; this module keeps the name the checks import.
"""

from fpo_ref.conformance.strategies import (
    GAMMAS,
    MAX_DENOMINATOR,
    POLICY_KINDS,
    PolicyPair,
    mdps,
    policies,
    policy_pairs,
)

__all__ = ["GAMMAS", "MAX_DENOMINATOR", "POLICY_KINDS", "PolicyPair", "mdps", "policies", "policy_pairs"]

"""fpo-ref: reference implementation of Feasible Policy Optimization (FPO).

Subpackages
-----------
``fpo_ref.core``
    Shared math, one pure function per paper object (numpy or torch inputs).
``fpo_ref.tabular``
    The exact finite-MDP layer (float64): evaluation, feasible regions, state distributions,
    the region-wise step (Problems 7, 8, 10) and Problem (11).
``fpo_ref.deep``
    The PyTorch agent and its environments.
"""

__version__ = "0.1.0"

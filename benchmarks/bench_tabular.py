"""Time vs number of states for the exact tabular layer on grid worlds (5 actions).

Prints one row per grid size: the CDF (``cdf``), the ``d_init``-weighted prefix distribution
(``prefix_distribution(..., start=d_init)``), the maximal feasible region, and two region-wise
steps (``region_wise_step``): from the uniform policy (step 1, Problem 7 is empty then) and from
the policy that step returns (step 2, both LPs non-trivial). Beside them, a naive dense solve of
the CDF system ``(I - gamma diag(1-c) P_pi) F = c`` with ``numpy.linalg.solve`` on the sizes where
the dense matrix fits (``--max-dense``). Each figure is the best of ``--repeat`` runs.

    python benchmarks/bench_tabular.py                      # up to 250,000 states
    python benchmarks/bench_tabular.py --sides 20 50 100    # a quick run

Targets (issue "Foundation"): ``cdf`` on 250,000 states under 5 s; ``region_wise_step`` on
10,000 states under 10 s, on a 2-core machine.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from fpo_ref.tabular import (
    cdf,
    grid_world,
    max_feasible_region,
    prefix_distribution,
    region_wise_step,
)


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sides", type=int, nargs="+", default=[20, 50, 70, 100, 200, 300, 500])
    p.add_argument("--max-dense", type=int, default=5000, help="largest S for the naive dense solve")
    p.add_argument("--max-step", type=int, default=250_000, help="largest S for region_wise_step")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()

    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, numpy {np.__version__}")
    header = (f"{'S':>8} {'nnz(P)':>9} {'cdf':>8} {'dense cdf':>10} {'prefix d0':>10} {'X_max':>8} "
              f"{'step 1':>8} {'step 2':>8} {'|X^pi_2|':>9}")
    print(header)
    print("-" * len(header))
    for side in args.sides:
        world = grid_world(side, side, slip=0.1, gamma=0.95, sparse=True)
        mdp = world.mdp
        n_s = mdp.n_states
        pi = np.full((n_s, mdp.n_actions), 1.0 / mdp.n_actions)
        t_cdf, f = best_of(lambda: cdf(mdp, pi), args.repeat)  # noqa: B023
        t_pre, _ = best_of(lambda: prefix_distribution(mdp, pi, start=mdp.d_init), args.repeat)  # noqa: B023
        t_max, _ = best_of(lambda: max_feasible_region(mdp), args.repeat)  # noqa: B023
        dense = "-"
        if n_s <= args.max_dense:
            P = mdp.dense_P()
            keep = 1.0 - mdp.c

            def naive():
                P_pi = np.einsum("xu,xuy->xy", pi, P)  # noqa: B023
                return np.linalg.solve(np.eye(n_s) - mdp.gamma * keep[:, None] * P_pi, mdp.c)  # noqa: B023

            t_dense, f_dense = best_of(naive, 1)
            assert np.max(np.abs(f_dense - f)) < 1e-10, "dense and sparse CDF disagree"
            dense = f"{t_dense:.3f}"
        step1 = step2 = region = "-"
        if n_s <= args.max_step:
            t1, s1 = best_of(lambda: region_wise_step(mdp, pi), 1)  # noqa: B023
            t2, s2 = best_of(lambda: region_wise_step(mdp, s1.policy), 1)  # noqa: B023
            step1, step2, region = f"{t1:.3f}", f"{t2:.3f}", str(int(s2.feasible_region_next.sum()))
        print(f"{n_s:>8} {mdp.P.nnz:>9} {t_cdf:>8.3f} {dense:>10} {t_pre:>10.3f} {t_max:>8.3f} "
              f"{step1:>8} {step2:>8} {region:>9}", flush=True)
    print("times in seconds; step 1 from the uniform policy, step 2 from step 1's policy")


if __name__ == "__main__":
    main()

r"""Appendix A.1, step by step: the proof that Eq. (19) (= Eq. 9) solves Problems (7) and (8).

Notation: ``I = X_init ∩ X^{pi_k}``, ``O = X_init \ X^{pi_k}``, ``S_in = R^{pi_in}(I)`` (the set
where Eq. (19) uses ``pi_in``), ``pi_{k+1} = pi_in`` on ``S_in`` and ``pi_out`` elsewhere. The
displayed steps of the proof, each checked separately:

1. "the trajectories of ``pi_{k+1}`` starting from ``I`` coincide with those of ``pi_in``":
   ``S_in`` is forward invariant under ``pi_{k+1}``, ``R^{pi_{k+1}}(I) = R^{pi_in}(I)`` and the
   discounted state distributions from every ``x in I`` agree;
2. the constraint equality ``E[1_I F^{pi_{k+1}}] = E[1_I F^{pi_in}] <= 0``;
3. ``V^{pi_{k+1}} = V^{pi_in}`` on ``I``, hence (7)'s objective is the same;
4. for ``x in O``, case (1), no future state enters ``S_in``: ``F^{pi_{k+1}}(x) = F^{pi_out}(x)``;
   case (2), some future state enters ``S_in``, after which no violation follows
   (``F^{pi_{k+1}} = 0`` on ``S_in``): ``F^{pi_{k+1}}(x) <= F^{pi_out}(x)``; the two cases are
   decided alike under ``pi_out`` and under ``pi_{k+1}``;
5. ``F^{pi_{k+1}} <= F^{pi_out}`` on ``O`` and its ``d_init`` expectation; the stronger reading on
   every state is tested too.

The proof says "Let pi_in and pi_out denote the optimal solutions", so the steps must hold for
*every* pair of optimal solutions, not only the package's. Pairs checked: the package's
``solve_inside``/``solve_outside`` (both ``unvisited`` modes), and pairs built here from value
iteration (greedy deterministic policies with Hypothesis-drawn tie-breaking among optimal actions,
and arbitrary drawn actions at the states the solution never reaches, where it is unconstrained).
That the built pairs are optimal is checked first (the premises), against ``V*_M`` and ``F*``.
"""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from fpo_ref.tabular import solve_inside, solve_outside
from proofs_check.ledger import check_close, check_le
from proofs_check.reference_b import (
    LP_TOL,
    VI_TOL,
    mdp_and_policy,
    ref_cdf,
    ref_closure,
    ref_distribution,
    ref_feasible_region,
    ref_max_feasible_region,
    ref_min_cdf,
    ref_optima_vi,
    ref_P,
    ref_reach,
    ref_safe_actions,
    ref_safe_optimal_value,
    ref_support_graph,
    ref_value,
    region_weights,
    roundoff_tol,
)

#: Two actions whose Q-values (from value iteration, error <= VI_TOL each) differ by less than this
#: count as tied. A truly suboptimal action inside the band costs at most TIE_TOL / (1 - gamma)
#: <= 1e-7 (gamma <= 0.99), within LP_TOL of the optimum.
TIE_TOL = 1e-9


def eq19_policy(P: np.ndarray, init_k: np.ndarray, pi_in: np.ndarray, pi_out: np.ndarray):
    """Eq. (19): ``pi_in`` on ``R^{pi_in}(X_init ∩ X^{pi_k})``, ``pi_out`` elsewhere."""
    shared = ref_reach(P, pi_in, init_k)
    return np.where(shared[:, None], pi_in, pi_out), shared


@st.composite
def optimal_pair(draw, mdp, pi_k, P):
    """An optimal ``(pi_in, pi_out)`` for (7) and (8) built from value iteration, tie-breaking drawn.

    ``pi_in``: greedy for ``V*_M`` among the safe actions on ``M``; ``pi_out``: greedy for ``F*``
    (exactly zero-valued safe actions on ``M``). Each is then replaced by drawn actions on the
    states it does not reach from the set its problem weights (``I`` for (7), ``X_init`` for (8)),
    where the problem does not constrain it.
    """
    n_s, n_a = mdp.n_states, mdp.n_actions
    gamma = mdp.gamma
    m = ref_max_feasible_region(mdp, P)
    safe = ref_safe_actions(P, m) & m[:, None]
    region_k = ref_feasible_region(mdp, pi_k, P)
    init_k = mdp.init_support & region_k

    def pick(allowed_rows):
        acts = []
        for x in range(n_s):
            allowed = np.flatnonzero(allowed_rows[x])
            acts.append(draw(st.sampled_from(allowed.tolist())))
        return np.eye(n_a)[acts]

    v_star = np.nan_to_num(ref_safe_optimal_value(mdp, m, P))
    q = np.where(safe, mdp.r + gamma * P @ v_star, -np.inf)
    best_in = q >= q.max(axis=1, keepdims=True) - TIE_TOL
    best_in[~m] = True
    pi_in = pick(best_in)
    f_star = ref_min_cdf(mdp, P)
    nxt = P @ f_star
    best_out = np.where(m[:, None], safe, nxt <= nxt.min(axis=1, keepdims=True) + 1e-3 * TIE_TOL)
    pi_out = pick(best_out)
    anything = np.ones((n_s, n_a), dtype=bool)
    noise_in, noise_out = pick(anything), pick(anything)
    reach_in = ref_reach(P, pi_in, init_k)
    reach_out = ref_reach(P, pi_out, mdp.init_support)
    pi_in = np.where(reach_in[:, None], pi_in, noise_in)
    pi_out = np.where(reach_out[:, None], pi_out, noise_out)
    return pi_in, pi_out


def check_a1_steps(mdp, pi_k, pi_in, pi_out, opt7, opt8, P, what: str) -> None:
    """Every displayed step of Appendix A.1 for the given optimal pair."""
    gamma = mdp.gamma
    exact = roundoff_tol(gamma)
    region_k, mu_i, mu_o = region_weights(mdp, pi_k, P)
    init_k = mdp.init_support & region_k
    out_k = mdp.init_support & ~region_k
    # Premises: pi_in solves (7), pi_out solves (8), both satisfy the shared constraint.
    f_in, f_out = ref_cdf(mdp, pi_in, P), ref_cdf(mdp, pi_out, P)
    check_le("A.1: premise, pi_in feasible", int(np.sum(init_k & ~ref_feasible_region(mdp, pi_in, P))),
             0, 0.0, what)
    check_le("A.1: premise, pi_out feasible", int(np.sum(init_k & ~ref_feasible_region(mdp, pi_out, P))),
             0, 0.0, what)
    v_in = ref_value(mdp, pi_in, P)
    check_close("A.1: premise, pi_in optimal for (7)", float(mu_i @ v_in), opt7, LP_TOL + 2 * VI_TOL, what)
    check_close("A.1: premise, pi_out optimal for (8)", float(mu_o @ f_out), opt8, LP_TOL + 2 * VI_TOL, what)

    pi_next, shared = eq19_policy(P, init_k, pi_in, pi_out)
    f_next, v_next = ref_cdf(mdp, pi_next, P), ref_value(mdp, pi_next, P)

    # Step 1: forward invariance of S_in and coinciding trajectories from I.
    escaped = ref_reach(P, pi_next, shared) & ~shared
    check_le("A.1: R^{pi_in}(X_init ∩ X^{pi_k}) forward invariant under pi_{k+1}", int(escaped.sum()), 0,
             0.0, what)
    same_reach = np.array_equal(ref_reach(P, pi_next, init_k), ref_reach(P, pi_in, init_k))
    check_le("A.1: trajectories from X_init ∩ X^{pi_k} coincide with pi_in (reachable sets)",
             int(not same_reach), 0, 0.0, what)
    if init_k.any():
        d_next = ref_distribution(mdp, pi_next, P=P)[init_k]
        d_in = ref_distribution(mdp, pi_in, P=P)[init_k]
        check_close("A.1: trajectories from X_init ∩ X^{pi_k} coincide with pi_in (distributions)",
                    d_next, d_in, exact, what)

    # Step 2: the constraint equality and its sign.
    check_close("A.1: constraint equality E[1_I F^{pi_{k+1}}] = E[1_I F^{pi_in}]", float(mu_i @ f_next),
                float(mu_i @ f_in), exact, what)
    check_le("A.1: constraint E[1_I F^{pi_in}] <= 0", float(mu_i @ f_in), 0.0, exact, what)

    # Step 3: V^{pi_{k+1}} = V^{pi_in} on I, so (7)'s objective is unchanged.
    check_close("A.1: V^{pi_{k+1}} = V^{pi_in} on X_init ∩ X^{pi_k}", v_next[init_k], v_in[init_k],
                exact, what)
    check_close("A.1: V^{pi_{k+1}} = V^{pi_in} on R^{pi_in}(X_init ∩ X^{pi_k}) (strong reading)",
                v_next[shared], v_in[shared], exact, what)

    # Step 4: the two cases for x in O.
    check_close("A.1: case (2), no violation after entering (F^{pi_{k+1}} = 0 there)", f_next[shared],
                np.zeros(int(shared.sum())), exact, what)
    closure_out = ref_closure(ref_support_graph(P, pi_out))
    closure_next = ref_closure(ref_support_graph(P, pi_next))
    enters_out = np.any(closure_out[:, shared], axis=1)
    enters_next = np.any(closure_next[:, shared], axis=1)
    check_le("A.1: cases (1)/(2) decided alike under pi_out and pi_{k+1}",
             int(np.sum(out_k & (enters_out != enters_next))), 0, 0.0, what)
    case1, case2 = out_k & ~enters_next, out_k & enters_next
    check_close("A.1: case (1), F^{pi_{k+1}} = F^{pi_out}", f_next[case1], f_out[case1], exact, what)
    check_le("A.1: case (2), F^{pi_{k+1}} <= F^{pi_out}", f_next[case2], f_out[case2], exact, what)

    # Step 5: pointwise on O, on all states, and in d_init expectation.
    check_le("A.1: F^{pi_{k+1}} <= F^{pi_out} on X_init \\ X^{pi_k}", f_next[out_k], f_out[out_k], exact,
             what)
    check_le("A.1: F^{pi_{k+1}} <= F^{pi_out} on all states (strong reading)", f_next, f_out, exact, what)
    check_le("A.1: E[1_O F^{pi_{k+1}}] <= E[1_O F^{pi_out}]", float(mu_o @ f_next), float(mu_o @ f_out),
             exact, what)
    # Conclusion of the proof.
    check_close("Theorem 1 (optimal for 7)", float(mu_i @ v_next), opt7, LP_TOL + 2 * VI_TOL, what)
    check_close("Theorem 1 (optimal for 8)", float(mu_o @ f_next), opt8, LP_TOL + 2 * VI_TOL, what)


@given(case=mdp_and_policy(), data=st.data())
def test_appendix_a1_steps(case, data):
    """Each step of A.1 for the package's optimal pair and for drawn optimal pairs."""
    mdp, pi_k = case
    P = ref_P(mdp)
    _region_k, _mu_i, _mu_o, _m, opt7, opt8 = ref_optima_vi(mdp, pi_k, P)
    for unvisited in ("keep", "optimal"):
        pi_in = solve_inside(mdp, pi_k, unvisited=unvisited).policy
        pi_out = solve_outside(mdp, pi_k, unvisited=unvisited).policy
        check_a1_steps(mdp, pi_k, pi_in, pi_out, opt7, opt8, P, f"package pair, unvisited={unvisited}")
    for j in range(2):
        pi_in, pi_out = data.draw(optimal_pair(mdp, pi_k, P), label=f"optimal pair {j}")
        check_a1_steps(mdp, pi_k, pi_in, pi_out, opt7, opt8, P, f"drawn optimal pair {j}")

"""Validation and immutability of :class:`fpo_ref.tabular.FiniteMDP` and of the arguments that the
tabular functions check at entry (policies, start masks and distributions, ``delta``,
``unvisited``, ``gamma_c``, ``max_iter``).

Every error path is exercised with ``pytest.raises(..., match=...)`` whose pattern requires the
message to name the offending field.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

from fpo_ref.tabular import (
    PROB_ATOL,
    FiniteMDP,
    cost_value,
    feasible_policy_iteration,
    prefix_distribution,
    reachable_set,
    region_wise_step,
    sample_trajectories,
    solve_inside,
    solve_outside,
    state_distribution,
    trust_region_step,
    value,
)

S, A = 3, 2


def _arrays():
    """A valid 3-state, 2-action model: 0 -a0-> 0, 0 -a1-> 1, 1 -> 2 (violating) -> 2."""
    P = np.zeros((S, A, S))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 2] = 1.0
    P[2, :, 2] = 1.0
    r = np.arange(S * A, dtype=float).reshape(S, A)
    c = np.array([0.0, 0.0, 1.0])
    d_init = np.array([0.5, 0.5, 0.0])
    return P, r, c, d_init, 0.9


def _sparse(P):
    return sp.csr_matrix(P.reshape(S * A, S))


def _mdp(sparse=False):
    P, r, c, d, g = _arrays()
    return FiniteMDP(_sparse(P) if sparse else P, r, c, d, g)


# ---------------------------------------------------------------------------------------------
# Valid construction
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sparse", [False, True])
def test_valid_model_is_stored_as_float64_copies(sparse):
    P, r, _, d, g = _arrays()
    P_in = _sparse(P) if sparse else P
    mdp = FiniteMDP(P_in, r.astype(np.int64), [0, 0, 1], d.tolist(), g)
    assert (mdp.n_states, mdp.n_actions, mdp.is_sparse) == (S, A, sparse)
    for arr in (mdp.r, mdp.c, mdp.d_init):
        assert arr.dtype == np.float64
    assert type(mdp.gamma) is float
    # Copies: mutating the inputs afterwards does not change the model.
    r[0, 0] = 99.0
    d[0] = 7.0
    if sparse:
        P_in.data[0] = 0.25
    else:
        P_in[0, 0, 0] = 0.25
    assert mdp.r[0, 0] == 0.0
    assert mdp.d_init[0] == 0.5
    stored = mdp.P.toarray().reshape(S, A, S) if sparse else mdp.P
    assert stored[0, 0, 0] == 1.0


def test_sparse_array_input_is_accepted():
    P, r, c, d, g = _arrays()
    mdp = FiniteMDP(sp.csr_array(P.reshape(S * A, S)), r, c, d, g)
    assert mdp.is_sparse
    np.testing.assert_array_equal(mdp.dense_P(), P)
    np.testing.assert_allclose(value(mdp, PI), value(FiniteMDP(P, r, c, d, g), PI), rtol=0, atol=1e-13)


@pytest.mark.parametrize("fmt", ["coo", "csc", "lil", "csr"])
def test_sparse_formats_are_stored_as_canonical_csr_without_explicit_zeros(fmt):
    P, r, c, d, g = _arrays()
    coo = sp.coo_matrix(P.reshape(S * A, S))
    # Append an explicit zero at (row 0, column 2): it must not become part of the support.
    coo = sp.coo_matrix((np.append(coo.data, 0.0), (np.append(coo.row, 0), np.append(coo.col, 2))),
                        shape=coo.shape)
    mdp = FiniteMDP(coo.asformat(fmt), r, c, d, g)
    assert mdp.P.format == "csr"
    assert mdp.P.nnz == int((P > 0).sum())
    np.testing.assert_array_equal(mdp.P.toarray().reshape(S, A, S), P)


def test_sparse_duplicate_entries_are_summed():
    P, r, c, d, g = _arrays()
    coo = sp.coo_matrix(P.reshape(S * A, S))
    # Split the entry of row 0 (pair (0, 0) -> 0, probability 1) into two halves.
    k = int(np.flatnonzero((coo.row == 0) & (coo.col == 0))[0])
    data = coo.data.copy()
    data[k] = 0.5
    coo = sp.coo_matrix((np.append(data, 0.5), (np.append(coo.row, 0), np.append(coo.col, 0))),
                        shape=coo.shape)
    mdp = FiniteMDP(coo, r, c, d, g)
    np.testing.assert_array_equal(mdp.P.toarray().reshape(S, A, S), P)
    assert mdp.P.has_canonical_format


@pytest.mark.parametrize("gamma", [1e-6, 0.5, 0.999999, np.float64(0.9), np.float32(0.5)])
def test_gamma_inside_open_interval_is_accepted(gamma):
    P, r, c, d, _ = _arrays()
    assert FiniteMDP(P, r, c, d, gamma).gamma == float(gamma)


def test_rows_within_prob_atol_pass():
    P, r, c, d, g = _arrays()
    P[0, 1, 1] = 1.0 + 0.5 * PROB_ATOL
    d = np.array([0.5, 0.5 - 0.5 * PROB_ATOL, 0.0])
    FiniteMDP(P, r, c, d, g)
    FiniteMDP(_sparse(P), r, c, d, g)


def test_boolean_c_is_accepted():
    P, r, _, d, g = _arrays()
    mdp = FiniteMDP(P, r, np.array([False, False, True]), d, g)
    np.testing.assert_array_equal(mdp.c, [0.0, 0.0, 1.0])


# ---------------------------------------------------------------------------------------------
# Errors: shapes
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "bad", "match"),
    [
        ("r", np.zeros(S), r"^r must have 2 dimension"),
        ("r", np.zeros((S, A, 1)), r"^r must have 2 dimension"),
        ("r", np.zeros((0, A)), r"^r must have at least one state"),
        ("r", np.zeros((S, 0)), r"^r must have at least one state"),
        ("P", np.zeros((S, A)), r"^P must have 3 dimension"),
        ("P", np.ones((S, A, S + 1)) / (S + 1), r"dense P must have shape .*got \(3, 2, 4\)"),
        ("P", np.ones((S, A + 1, S)) / S, r"dense P must have shape .*got \(3, 3, 3\)"),
        ("c", np.zeros(S + 1), r"^c must have shape \(3,\)"),
        ("c", np.zeros((S, 1)), r"^c must have 1 dimension"),
        ("d_init", np.ones(S + 1) / (S + 1), r"^d_init must have shape \(3,\)"),
        ("d_init", np.ones((1, S)) / S, r"^d_init must have 1 dimension"),
    ],
)
def test_wrong_shapes_name_the_field(field, bad, match):
    P, r, c, d, g = _arrays()
    kwargs = {"P": P, "r": r, "c": c, "d_init": d, "gamma": g}
    kwargs[field] = bad
    with pytest.raises(ValueError, match=match):
        FiniteMDP(**kwargs)


@pytest.mark.parametrize("shape", [(S * A, S + 1), (S * A + 1, S), (S, S * A), (S * A, S * A)])
def test_sparse_wrong_shape_names_P(shape):
    _, r, c, d, g = _arrays()
    M = sp.csr_matrix(np.full(shape, 1.0 / shape[1]))
    with pytest.raises(ValueError, match=r"^sparse P must have shape \(S\*A, S\) = \(6, 3\)"):
        FiniteMDP(M, r, c, d, g)


@pytest.mark.parametrize("field", ["P", "r", "c", "d_init"])
def test_non_numeric_input_is_a_type_error_naming_the_field(field):
    P, r, c, d, g = _arrays()
    kwargs = {"P": P, "r": r, "c": c, "d_init": d, "gamma": g}
    kwargs[field] = "abc"
    with pytest.raises(TypeError, match=rf"^{field} must be a numeric array"):
        FiniteMDP(**kwargs)


# ---------------------------------------------------------------------------------------------
# Errors: probabilities of P
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_P_names_P(sparse, bad):
    P, r, c, d, g = _arrays()
    P[1, 0, 2] = bad
    with pytest.raises(ValueError, match=r"^P contains NaN or infinite"):
        FiniteMDP(_sparse(P) if sparse else P, r, c, d, g)


@pytest.mark.parametrize("sparse", [False, True])
def test_negative_probability_names_P(sparse):
    P, r, c, d, g = _arrays()
    P[0, 1, 0] = -0.25  # row (0, 1) still sums to 1: only the sign is wrong
    P[0, 1, 1] = 1.25
    with pytest.raises(ValueError, match=r"^P has a negative probability"):
        FiniteMDP(_sparse(P) if sparse else P, r, c, d, g)


@pytest.mark.parametrize("excess", [2 * PROB_ATOL, -2 * PROB_ATOL, -0.25, 0.5])
def test_dense_row_beyond_prob_atol_names_P(excess):
    P, r, c, d, g = _arrays()
    P[0, 0, 0] += excess
    with pytest.raises(ValueError, match=r"^P must sum to 1"):
        FiniteMDP(P, r, c, d, g)


def test_dense_row_sum_error_is_a_value_error_for_every_pair():
    """A bad row at any (state, action) gives the ValueError, including pairs whose flat index
    ``x * A + u`` is >= S (bug: those raised IndexError from the error-message code)."""
    wrong = {}
    for x in range(S):
        for u in range(A):
            P, r, c, d, g = _arrays()
            P[x, u] *= 0.5
            try:
                FiniteMDP(P, r, c, d, g)
            except ValueError as exc:
                if not str(exc).startswith("P must sum to 1"):
                    wrong[(x, u)] = repr(exc)
            except Exception as exc:
                wrong[(x, u)] = repr(exc)
            else:
                wrong[(x, u)] = "no error"
    assert not wrong, wrong


def test_dense_row_sum_error_quotes_the_offending_row():
    """The message names the offending (state, action) row and its sum, as the sparse one does."""
    P, r, c, d, g = _arrays()
    P[0, 1] *= 0.75  # pair (0, 1) sums to 0.75; its flat index 1 < S, so no IndexError
    with pytest.raises(ValueError, match=r"^P must sum to 1") as info:
        FiniteMDP(P, r, c, d, g)
    assert "0.75" in str(info.value), str(info.value)


@pytest.mark.parametrize("pair", [(x, u) for x in range(S) for u in range(A)])
def test_sparse_row_not_summing_to_one_names_state_and_action(pair):
    P, r, c, d, g = _arrays()
    x, u = pair
    P[x, u] *= 0.5
    with pytest.raises(ValueError, match=rf"^rows of P must sum to 1 .*\(state {x}, action {u}\) sums to"):
        FiniteMDP(_sparse(P), r, c, d, g)


def test_all_zero_row_is_rejected():
    P, r, c, d, g = _arrays()
    P[0, 1] = 0.0  # flat index 1 < S (the flat-index bug has its own test above)
    with pytest.raises(ValueError, match=r"^P must sum to 1"):
        FiniteMDP(P, r, c, d, g)
    with pytest.raises(ValueError, match=r"^rows of P must sum to 1"):
        FiniteMDP(_sparse(P), r, c, d, g)


# ---------------------------------------------------------------------------------------------
# Errors: gamma, c, d_init, r
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("gamma", [0, 0.0, 1, 1.0, -0.5, 1.5, np.nan, np.inf, np.int64(1)])
def test_gamma_outside_open_interval_is_a_value_error(gamma):
    P, r, c, d, _ = _arrays()
    with pytest.raises(ValueError, match=r"^gamma must lie in the open interval \(0, 1\)"):
        FiniteMDP(P, r, c, d, gamma)


@pytest.mark.parametrize("gamma", [True, False, "0.9", None, 0.5 + 0j, [0.9]])
def test_gamma_of_wrong_type_is_a_type_error(gamma):
    P, r, c, d, _ = _arrays()
    with pytest.raises(TypeError, match=r"^gamma must be a real number"):
        FiniteMDP(P, r, c, d, gamma)


@pytest.mark.parametrize("bad", [2.0, -1.0, 0.5])
def test_c_outside_zero_one_names_c(bad):
    P, r, c, d, g = _arrays()
    c[1] = bad
    with pytest.raises(ValueError, match=r"^c must take values in \{0, 1\}; c\[1\]"):
        FiniteMDP(P, r, c, d, g)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_c_r_d_name_the_field(bad):
    P, r, c, d, g = _arrays()
    for field in ("r", "c", "d_init"):
        kwargs = {"P": P, "r": r.copy(), "c": c.copy(), "d_init": d.copy(), "gamma": g}
        kwargs[field].flat[0] = bad
        with pytest.raises(ValueError, match=rf"^{field} contains NaN or infinite"):
            FiniteMDP(**kwargs)


@pytest.mark.parametrize(
    ("d_init", "match"),
    [
        ([0.5, 0.6, -0.1], r"^d_init has a negative probability"),
        ([0.5, 0.4, 0.0], r"^d_init must sum to 1"),
        ([0.5, 0.5, 2 * PROB_ATOL], r"^d_init must sum to 1"),
        ([0.0, 0.0, 0.0], r"^d_init must sum to 1"),
        ([1.0, 1.0, 0.0], r"^d_init must sum to 1"),
    ],
)
def test_d_init_not_a_distribution_names_d_init(d_init, match):
    P, r, c, _, g = _arrays()
    with pytest.raises(ValueError, match=match):
        FiniteMDP(P, r, c, d_init, g)


# ---------------------------------------------------------------------------------------------
# Frozen model, read-only arrays
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("field", ["P", "r", "c", "d_init", "gamma", "new_attribute"])
def test_assigning_an_attribute_raises(sparse, field):
    mdp = _mdp(sparse)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(mdp, field, 0.5)


@pytest.mark.parametrize("sparse", [False, True])
def test_arrays_are_read_only(sparse):
    mdp = _mdp(sparse)
    for arr in (mdp.r, mdp.c, mdp.d_init):
        assert not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    if sparse:
        for arr in (mdp.P.data, mdp.P.indices, mdp.P.indptr):
            assert not arr.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            mdp.P.data[0] = 0.5
    else:
        assert not mdp.P.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            mdp.P[0, 0, 0] = 0.5
    # Derived views must not open a back door either.
    sa = mdp.transitions_sa()
    if not sparse:
        with pytest.raises(ValueError, match="read-only"):
            sa[0, 0] = 0.5


@pytest.mark.parametrize("sparse", [False, True])
def test_dense_P_returns_an_independent_copy(sparse):
    mdp = _mdp(sparse)
    P = mdp.dense_P()
    P[0, 0, 0] = 0.0
    again = mdp.dense_P()
    assert again[0, 0, 0] == 1.0


# ---------------------------------------------------------------------------------------------
# Policies (through value) and the other checked arguments
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize(
    ("pi", "exc", "match"),
    [
        (np.full((S, A + 1), 1.0 / (A + 1)), ValueError, r"^pi must have shape \(S, A\) = \(3, 2\)"),
        (np.full((S + 1, A), 0.5), ValueError, r"^pi must have shape \(S, A\) = \(3, 2\)"),
        (np.full(S * A, 0.5), ValueError, r"^pi must have 2 dimension"),
        ([[0.6, 0.6], [0.5, 0.5], [0.5, 0.5]], ValueError, r"^pi must sum to 1 .*row 0 sums to"),
        ([[0.5, 0.5], [0.5, 0.5], [0.3, 0.3]], ValueError, r"^pi must sum to 1 .*row 2 sums to"),
        ([[1.5, -0.5], [0.5, 0.5], [0.5, 0.5]], ValueError, r"^pi has a negative probability"),
        ([[np.nan, 1.0], [0.5, 0.5], [0.5, 0.5]], ValueError, r"^pi contains NaN"),
        ([[np.inf, 0.0], [0.5, 0.5], [0.5, 0.5]], ValueError, r"^pi contains NaN or infinite"),
        ("uniform", TypeError, r"^pi must be a numeric array"),
    ],
)
def test_bad_policy_is_rejected_by_value(sparse, pi, exc, match):
    with pytest.raises(exc, match=match):
        value(_mdp(sparse), pi)


def test_policy_row_within_prob_atol_passes():
    pi = np.full((S, A), 0.5)
    pi[1, 0] += 0.5 * PROB_ATOL
    value(_mdp(), pi)


PI = np.full((S, A), 0.5)


@pytest.mark.parametrize(
    ("start", "exc", "match"),
    [
        (np.array([True, False]), ValueError, r"^start must be a bool mask of shape \(3,\)"),
        (np.ones((S, 1), dtype=bool), ValueError, r"^start must be a bool mask of shape \(3,\)"),
        ([3], ValueError, r"^start holds state indices outside \[0, 3\)"),
        ([-1], ValueError, r"^start holds state indices outside \[0, 3\)"),
        (np.array([0.0, 1.0, 0.0]), TypeError, r"^start must be a bool mask .* or integer state indices"),
        ("0", TypeError, r"^start must be a bool mask"),
    ],
)
def test_reachable_set_bad_start(start, exc, match):
    with pytest.raises(exc, match=match):
        reachable_set(_mdp(), PI, start)


@pytest.mark.parametrize("func", [state_distribution, prefix_distribution])
@pytest.mark.parametrize(
    ("start", "match"),
    [
        (np.ones(S + 1) / (S + 1), r"^start must be a distribution of shape \(3,\)"),
        (np.ones((S, 1)) / S, r"^start must be a distribution of shape \(3,\)"),
        ([0.5, 0.4, 0.0], r"^start must be a probability distribution"),
        ([1.5, -0.5, 0.0], r"^start must be a probability distribution"),
        ([np.nan, 0.5, 0.5], r"^start must be a probability distribution"),
        ([0.0, 0.0, 0.0], r"^start must be a probability distribution"),
    ],
)
def test_distribution_bad_start(func, start, match):
    with pytest.raises(ValueError, match=match):
        func(_mdp(), PI, start=start)


@pytest.mark.parametrize("delta", [0, 0.0, -0.1, np.nan, -np.inf, np.inf])
def test_trust_region_bad_delta(delta):
    with pytest.raises(ValueError, match=r"^delta must be a positive finite number"):
        trust_region_step(_mdp(), PI, delta)


@pytest.mark.parametrize("delta", [True, "0.1", None])
def test_trust_region_delta_type(delta):
    with pytest.raises(TypeError, match=r"^delta must be a real number"):
        trust_region_step(_mdp(), PI, delta)


def test_trust_region_accepts_numpy_scalar_delta():
    """A numpy integer or float delta is a positive number like any other."""
    step = trust_region_step(_mdp(), PI, np.float64(0.1))
    assert step.delta == 0.1
    step = trust_region_step(_mdp(), PI, np.int64(1))
    assert step.delta == 1.0


@pytest.mark.parametrize("func", [region_wise_step, solve_inside, solve_outside])
@pytest.mark.parametrize("case", ["initial_state_feasible", "initial_state_infeasible"])
def test_bad_unvisited_is_rejected(func, case):
    """``unvisited`` is validated whatever the policy, also when Problem (7) or (8) is trivial
    (no initial mass inside, resp. outside, the feasible region of ``pi_k``)."""
    P, r, c, _, g = _arrays()
    mdp = FiniteMDP(P, r, c, [1.0, 0.0, 0.0], g)
    if case == "initial_state_feasible":
        pi = np.array([[1.0, 0.0], [0.5, 0.5], [0.5, 0.5]])  # 0 stays at 0: O is empty
    else:
        pi = np.array([[0.0, 1.0], [0.5, 0.5], [0.5, 0.5]])  # 0 -> 1 -> 2 violates: I is empty
    with pytest.raises(ValueError, match=r"^unvisited must be 'keep' or 'optimal'"):
        func(mdp, pi, unvisited="bogus")


@pytest.mark.parametrize("func", [region_wise_step, solve_inside, solve_outside, feasible_policy_iteration])
@pytest.mark.parametrize("case", ["initial_state_feasible", "initial_state_infeasible"])
def test_bad_method_is_rejected(func, case):
    """``method`` is validated whatever the policy, also when Problem (7) or (8) is trivial."""
    P, r, c, _, g = _arrays()
    mdp = FiniteMDP(P, r, c, [1.0, 0.0, 0.0], g)
    if case == "initial_state_feasible":
        pi = np.array([[1.0, 0.0], [0.5, 0.5], [0.5, 0.5]])
    else:
        pi = np.array([[0.0, 1.0], [0.5, 0.5], [0.5, 0.5]])
    with pytest.raises(ValueError, match=r"^method must be 'auto', 'highs' or 'policy-iteration'"):
        func(mdp, pi, method="simplex")


@pytest.mark.parametrize("max_iter", [0, -1, 2.5, "3"])
def test_feasible_policy_iteration_bad_max_iter(max_iter):
    with pytest.raises(ValueError, match=r"^max_iter must be a positive integer"):
        feasible_policy_iteration(_mdp(), PI, max_iter=max_iter)


@pytest.mark.parametrize("gamma_c", [0.0, 1.0, -0.1, 1.5, np.nan])
def test_cost_value_bad_gamma_c(gamma_c):
    with pytest.raises(ValueError, match=r"^gamma_c must lie in the open interval \(0, 1\)"):
        cost_value(_mdp(), PI, gamma_c)


@pytest.mark.parametrize("gamma_c", [True, "0.9"])
def test_cost_value_gamma_c_type(gamma_c):
    with pytest.raises(TypeError, match=r"^gamma_c must be a real number"):
        cost_value(_mdp(), PI, gamma_c)


def test_policy_arguments_are_named_in_errors():
    bad = np.full((S, A), 0.6)
    for func in (solve_inside, solve_outside, region_wise_step):
        with pytest.raises(ValueError, match=r"^pi_k must sum to 1"):
            func(_mdp(), bad)
    with pytest.raises(ValueError, match=r"^pi_k must sum to 1"):
        trust_region_step(_mdp(), bad, 0.1)
    with pytest.raises(ValueError, match=r"^pi_0 must sum to 1"):
        feasible_policy_iteration(_mdp(), bad)


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"n": 0}, ValueError, r"need n >= 1"),
        ({"horizon": -1}, ValueError, r"horizon >= 0"),
        ({"rng": 0}, TypeError, r"^rng must be a numpy.random.Generator"),
        ({"start": 3}, ValueError, r"^start state 3 outside \[0, 3\)"),
        ({"start": -1}, ValueError, r"^start state -1 outside"),
        ({"start": np.ones(S + 1) / (S + 1)}, ValueError, r"^start must be a distribution of shape \(3,\)"),
    ],
)
def test_sample_trajectories_bad_arguments(kwargs, exc, match):
    args = {"n": 2, "horizon": 3, "rng": np.random.default_rng(0)}
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        sample_trajectories(_mdp(), PI, **args)


@pytest.mark.parametrize("start", [[0.5, 0.4, 0.0], [1.5, -0.5, 0.0], [0.0, 0.0, 0.0], [np.nan, 0.5, 0.5]])
def test_sample_trajectories_start_must_be_a_distribution(start):
    """Like ``state_distribution(start=...)``, a start that is not a distribution is a ValueError
    naming ``start`` (not silently renormalised, not an error from inside numpy)."""
    with pytest.raises(ValueError, match=r"^start must"):
        sample_trajectories(_mdp(), PI, n=2, horizon=3, rng=np.random.default_rng(0), start=start)

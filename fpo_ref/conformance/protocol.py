"""The adapter protocol: the functions an implementation may provide, their arguments and outputs.

An *adapter* is any Python object (a module, a class instance, a namespace) with attributes named
after the functions below. The checker calls ``adapter.<name>(**inputs)`` with keyword arguments
named as in :data:`PROTOCOL`:

* ``array``: a numpy float64 array (``float32`` with ``check --float32``, core functions only);
* ``indicator``: a numpy float64 array holding only 0.0 and 1.0 (``c``, ``terminated``, ...);
* ``bool``: a numpy bool array (a set of states);
* ``scalar``: a Python float; ``flag``: a Python bool.

A function returns one array-like (anything ``numpy.asarray`` accepts: a numpy array, a torch
tensor on the CPU, a JAX array, a list, a float) when it has one output, or a mapping from output
name to array-like when it has several (``fpi_fixed_point``). An adapter may provide any subset;
the rest is reported as "not provided".

Tabular functions receive the model as plain arrays: ``P[x, u, x']`` (dense ``(S, A, S)``),
``r[x, u]``, ``c[x]`` (0/1), ``d_init[x]``, ``gamma``, and a policy ``pi[x, u]`` with rows on the
simplex; ``problem_11_data_value`` receives Problem (11)'s constants instead of a model.
Distributions are row vectors and include the ``(1 - gamma)`` factor (see
``docs/conformance.md`` for every convention).

Whole-update functions (:data:`PIPELINE`, layer ``"pipeline"``) take one epoch's rollout arrays
``(T, n_envs)`` (``r``, ``c``, ``terminated``, ``truncated``), the critics' outputs at ``x_t`` and
``x_{t+1}`` and the importance ratios of the updated actor, and return a mapping (or an object with
attributes) of everything the epoch computes, by output name. An adapter may leave outputs out
(a code base that exposes only part of them); the checker compares those it returns and names
the others.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CORE", "PIPELINE", "PROTOCOL", "TABULAR", "Function", "by_name"]

_MDP = (("P", "array"), ("r", "array"), ("c", "indicator"), ("d_init", "array"), ("gamma", "scalar"))


@dataclass(frozen=True)
class Function:
    """One protocol function: its name, layer, keyword arguments and outputs."""

    name: str
    layer: str  # "core", "tabular" or "pipeline"
    params: tuple[tuple[str, str], ...]  # (argument name, kind)
    outputs: tuple[tuple[str, str], ...]  # (output name, kind: array | scalar | bool)
    paper: str
    returns: str
    #: Whether an adapter may leave outputs out (the pipeline functions: a code base that exposes
    #: only part of an epoch's quantities is checked on those; the report names the others).
    partial: bool = False

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(name for name, _ in self.params)

    @property
    def single_output(self) -> bool:
        return len(self.outputs) == 1


def _core(name: str, params: str, out: str, paper: str, returns: str) -> Function:
    kinds = tuple(tuple(p.split(":")) for p in params.split())
    return Function(name, "core", kinds, (("out", out),), paper, returns)  # type: ignore[arg-type]


def _tab(name: str, extra: str, outputs: tuple[tuple[str, str], ...], paper: str, returns: str,
         with_policy: str | None = "pi") -> Function:
    params = list(_MDP)
    if with_policy:
        params.append((with_policy, "array"))
    params += [tuple(p.split(":")) for p in extra.split()]  # type: ignore[misc]
    return Function(name, "tabular", tuple(params), outputs, paper, returns)  # type: ignore[arg-type]


_ARRAY = (("out", "array"),)
_SCALAR = (("out", "scalar"),)
_BOOL = (("out", "bool"),)

CORE: tuple[Function, ...] = (
    _core("cdf_target", "c:indicator f_next:array gamma:scalar clip:flag", "array",
          "Definition 4 (Eq. 5), Theorem 2; Sec. 4.2 for the clip",
          "c + (1 - c) gamma f_next, clipped to [0, 1] when clip"),
    _core("cdf_td_error", "c:indicator f:array f_next:array terminated:indicator gamma:scalar", "array",
          "App. B.1 (delta_F,t)", "c + (1 - c) gamma (1 - terminated) f_next - f"),
    _core("gae", "r:array v:array v_next:array terminated:indicator truncated:indicator gamma:scalar "
          "lam:scalar", "array", "GAE (Schulman et al., 2016); used in Eqs. (17), (18)",
          "reward advantages, same shape as r ((T,) or (T, n_envs))"),
    _core("cdf_gae", "c:indicator f:array f_next:array terminated:indicator truncated:indicator "
          "gamma:scalar lam:scalar", "array", "Eq. (15), App. B.1",
          "feasibility advantages A_F, same shape as f"),
    _core("region_weight", "f:array eps:scalar beta:scalar", "array", "Sec. 4.4 (alpha)",
          "(1 - max(f, 0)/eps)^beta where f < eps, 0 where f >= eps"),
    _core("region_wise_advantage", "adv_r:array adv_f:array f:array eps:scalar beta:scalar", "array",
          "Sec. 4.4 (A-bar), sign-corrected (docs/findings.md F-I-1)",
          "alpha adv_r - (1 - alpha) adv_f with alpha = region_weight(f, eps, beta)"),
    _core("beta_increment", "f:array adv_f:array ratio:array gamma:scalar eps:scalar", "scalar",
          "Eq. (14)", "mean(1[f <= eps] ratio (f + adv_f/(1 - gamma) - eps)_+), a float"),
    _core("beta_step", "beta:scalar f:array adv_f:array ratio:array gamma:scalar eps:scalar lr:scalar",
          "scalar", "Eq. (14)", "beta + lr * beta_increment(f, adv_f, ratio, gamma, eps), a float"),
    _core("feasibility_target", "f_old:array adv_f:array clip:flag", "array", "Eq. (16) (its target)",
          "f_old + adv_f, clipped to [0, 1] when clip"),
    _core("feasibility_loss", "f_pred:array f_old:array adv_f:array clip_target:flag", "scalar",
          "Eq. (16)", "mean((f_pred - feasibility_target(f_old, adv_f, clip_target))^2)"),
    _core("value_loss", "v_pred:array v_old:array adv_r:array", "scalar", "Eq. (17)",
          "mean((v_pred - (v_old + adv_r))^2)"),
    _core("clipped_policy_loss", "ratio:array adv:array clip:scalar", "scalar", "Eq. (18)",
          "-mean(min(ratio adv, clip(ratio, 1 - clip, 1 + clip) adv))"),
    _core("lagrangian_advantage", "adv_r:array adv_c:array multiplier:scalar", "array",
          "PPO-Lagrangian baseline (OmniSafe's PPOLag)", "(adv_r - multiplier adv_c) / (1 + multiplier)"),
    _core("released_advantage", "adv_r:array adv_f:array adv_rc:array f_hat:array violating:indicator "
          "eps:scalar beta:scalar lam_out:scalar", "array",
          "the mixed advantage of the authors' released FPO code (before the final standardisation)",
          "adv_rc where violating; on feasible steps (not violating, f_hat < eps) w adv_r - (1 - w) adv_f "
          "with w = clip(1 - f_hat/eps, 0, 1)^beta, w <- w + (1 - w)/(1 + lam_out); elsewhere "
          "(adv_r - lam_out adv_f)/(1 + lam_out)"),
)

TABULAR: tuple[Function, ...] = (
    _tab("value", "", _ARRAY, "Eq. (1)", "V^pi, shape (S,)"),
    _tab("q_value", "", _ARRAY, "Q^pi", "Q^pi, shape (S, A)"),
    _tab("advantage", "", _ARRAY, "A^pi = Q^pi - V^pi", "A^pi, shape (S, A)"),
    _tab("cdf", "", _ARRAY, "Definition 4", "F^pi(x) = E[gamma^N | x_0 = x], shape (S,)"),
    _tab("feasibility_advantage", "", _ARRAY, "Theorem 2 (A_F)",
         "E_x'[c(x) + (1 - c(x)) gamma F^pi(x')] - F^pi(x), shape (S, A)"),
    _tab("cost_value", "gamma_c:scalar", _ARRAY, "Sec. 4.2 (CVF)",
         "V_c^pi = E[sum_t gamma_c^t c(x_t)], shape (S,)"),
    _tab("reachable_set", "start:bool", _BOOL, "Definition 1", "R^pi(start), bool (S,)"),
    _tab("feasible_region", "", _BOOL, "Definition 2", "X^pi, bool (S,)"),
    _tab("max_feasible_region", "", _BOOL, "Sec. 4.1 (M, the largest set some policy keeps safe)",
         "bool (S,)", with_policy=None),
    _tab("state_distribution", "", _ARRAY, "Sec. 4.2 (d^pi)",
         "d[x0, x] = (1 - gamma) sum_t gamma^t P(x_t = x | x_0 = x0), shape (S, S)"),
    _tab("prefix_distribution", "", _ARRAY, "Sec. 4.2 (d_0^pi)",
         "d_0[x0, x] = (1 - gamma) sum_t gamma^t P(x_t = x, max_{s<t} c_s = 0 | x_0 = x0), shape (S, S)"),
    _tab("absorbing_mdp", "", _ARRAY, "Definition 5",
         "the transition array P~ (S, A, S) of the constraint-absorbing MDP", with_policy=None),
    _tab("problem_7_value", "", _SCALAR, "Problem (7)",
         "max E_{d_init}[1[F^{pi_k} <= 0] V^pi] s.t. E_{d_init}[1[F^{pi_k} <= 0] F^pi] <= 0",
         with_policy="pi_k"),
    _tab("problem_8_value", "", _SCALAR, "Problem (8)",
         "min E_{d_init}[1[F^{pi_k} > 0] F^pi] s.t. E_{d_init}[1[F^{pi_k} <= 0] F^pi] <= 0",
         with_policy="pi_k"),
    _tab("problem_10_value", "", _SCALAR, "Problem (10)",
         "max (7)'s objective minus (8)'s objective under (7)'s constraint", with_policy="pi_k"),
    _tab("problem_11_value", "delta:scalar", _SCALAR, "Problem (11)",
         "the optimal value of Problem (11) with d_init-weighted d^{pi_k} and d_0^{pi_k}",
         with_policy="pi_k"),
    Function("problem_11_data_value", "tabular",
             (("f", "array"), ("adv_r", "array"), ("adv_f", "array"), ("d", "array"), ("d_0", "array"),
              ("pi_k", "array"), ("gamma", "scalar"), ("delta", "scalar")), _SCALAR,
             "Problem (11) on given constants (its positive-part constraint acts where F or A_F are "
             "estimates)",
             "the optimal value of Problem (11) with F = f, A = adv_r, A_F = adv_f (S, A), the weights d, "
             "d_0 (S,) and the region 1[f <= 0]"),
    _tab("fpi_fixed_point", "", (("feasible_region", "bool"), ("value", "array"), ("cdf", "array"),
                                 ("objective_10", "scalar")),
         "Sec. 4.1 (feasible policy iteration)",
         "the limit of FPI from pi_0: its feasible region, V, F and Problem (10)'s objective; compared on "
         "X_init only (region), X_init & M (V) and X_init \\ M (F)", with_policy="pi_0"),
)

_ROLLOUT = ("r:array c:indicator terminated:indicator truncated:indicator v:array v_next:array f:array "
            "f_next:array")
_EPOCH_SCALARS = "gamma:scalar gamma_c:scalar lam:scalar lam_c:scalar eps:scalar beta:scalar"


def _pipeline(name: str, params: str, outputs: str, paper: str, returns: str) -> Function:
    kinds = tuple(tuple(p.split(":")) for p in params.split())
    outs = tuple(tuple(o.split(":")) for o in outputs.split())
    return Function(name, "pipeline", kinds, outs, paper, returns, partial=True)  # type: ignore[arg-type]


#: Whole-update functions: one FPO epoch from its rollout arrays ``(T, n_envs)`` and critic outputs.
PIPELINE: tuple[Function, ...] = (
    _pipeline("fpo_epoch_update", f"{_ROLLOUT} ratio:array {_EPOCH_SCALARS} beta_lr:scalar clip:scalar",
              "adv_r:array adv_f:array target_v:array target_f:array feasible:bool weight:array "
              "adv_r_std:array adv_f_std:array adv_mixed:array beta_increment:scalar beta_next:scalar "
              "loss_v:scalar loss_f:scalar loss_pi:scalar",
              "Algorithm 1: Eq. (15), the targets of (16), (17), Sec. 4.4 (region, alpha, A-bar), Eq. (14), "
              "the losses (16)-(18) at the old parameters",
              "one epoch of the paper's FPO: GAE (gamma, lam) and CDF GAE (gamma_c, lam_c), targets V + A "
              "and clip(F + A_F, 0, 1), region F <= eps, alpha, A and A_F standardised over the epoch "
              "((x - mean)/(std + 1e-8), population std), A-bar = alpha A_std - (1 - alpha) A_F_std, "
              "beta + beta_lr mean(1[F <= eps] ratio (F + A_F/(1 - gamma_c) - eps)_+) with raw A_F, and the "
              "losses with V_pred = V, F_pred = F, ratio 1"),
    _pipeline("released_epoch_update",
              f"{_ROLLOUT} rc:array rc_next:array ratio:array {_EPOCH_SCALARS} lam_out:scalar clip:scalar",
              "adv_r:array adv_f:array adv_rc:array f_stored:array rc_stored:array target_v:array "
              "target_f:array target_rc:array violating:bool feasible:bool weight:array adv_r_std:array "
              "adv_f_std:array adv_rc_std:array adv_mixed_raw:array adv_mixed:array beta_objective:scalar "
              "lam_out_objective:scalar loss_v:scalar loss_f:scalar loss_rc:scalar loss_pi:scalar",
              "the authors' released FPO code: its rollout's stored values, buffer, mixed advantage and "
              "multiplier objectives (docs/released_code.md)",
              "one epoch of the released FPO from raw linear critics F_phi, R_psi: stored values (F = 1 at "
              "c = 1, clip(F_phi, 0, gamma_c) elsewhere; R = 1 at c = 0, clip(R_psi, 0, gamma_c) elsewhere; "
              "bootstraps 0 / 1 after termination, clip(critic(x_{t+1}), 0, 1) at a time-out or the epoch's "
              "end), A_F and A_R (the CDF of 1 - c), unclipped targets, F-hat = target_f, feasible = c = 0 "
              "and F-hat < eps, the released_advantage of the standardised A, A_F, A_R, standardised again, "
              "J_beta and J_lam of the post-update ratios, and the losses at the old parameters"),
)

PROTOCOL: tuple[Function, ...] = CORE + TABULAR + PIPELINE

_BY_NAME = {f.name: f for f in PROTOCOL}


def by_name(name: str) -> Function:
    """The protocol function called ``name`` (``KeyError`` naming the known ones otherwise)."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown protocol function {name!r}; known: {', '.join(_BY_NAME)}") from None

"""Configuration of a training run: frozen dataclasses, one docstring (``help``) per field.

Defaults are the paper's Table 1 (App. C.1); the row is cited in each field's help. Where the paper
is silent the default follows OmniSafe's ``PPO.yaml`` / ``PPOLag.yaml`` on-policy configs (cited as
"OmniSafe"), and ``docs/algorithm.md`` lists every such choice. Fields whose default depends on the
task (actor learning rate, entropy coefficient, minibatch size) default to ``None`` and are
resolved by :func:`resolve`, which also validates the whole configuration.

:func:`build_parser` turns the dataclasses into an ``argparse`` parser (``--help`` text from the
field docs), so every field is settable from the command line.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from typing import Any, get_type_hints

__all__ = [
    "ALGOS",
    "BASELINE_CONVENTIONS",
    "BASELINE_SWITCHES",
    "FPO_CONVENTIONS",
    "VARIANTS",
    "VARIANT_COST_GAMMA",
    "VARIANT_SWITCHES",
    "BaselineConfig",
    "Config",
    "ConfigError",
    "FPOConfig",
    "LagrangeConfig",
    "PPOConfig",
    "RunConfig",
    "apply_conventions",
    "apply_variant",
    "build_parser",
    "config_from_args",
    "config_from_dict",
    "config_to_dict",
    "parse_count",
    "resolve",
]

ALGOS = ("fpo", "ppo", "ppo_lag")
VARIANTS = ("paper", "released")

#: The switches that ``--variant`` presets (FPO only): value under ``paper`` and under ``released``.
#: ``cost_gamma`` (a PPO field) is preset too: 0.95 (Table 1) and 0.97 (the release's FPO.yaml).
VARIANT_SWITCHES: dict[str, tuple[Any, Any]] = {
    "f_output": ("sigmoid", "linear"),
    "feasible_mask": ("critic", "target_strict"),
    "clip_f_target": (True, False),
    "lam_out": (False, True),
    "recovery_critic": (False, True),
    "standardize_mixed": (False, True),
    "standardize_recovery": (False, True),
    "beta_optimizer": ("step", "adam"),
    "beta_objective": ("eq14", "released"),
}
VARIANT_COST_GAMMA = (0.95, 0.97)

BASELINE_CONVENTIONS = ("omnisafe", "ours")

#: Float options for which +inf is a meaningful value (no KL early stop, no gradient clipping); every
#: other float option must be finite (NaN never is).
MAY_BE_INFINITE = frozenset({("ppo", "target_kl"), ("ppo", "max_grad_norm")})

#: The switches that ``--baseline-conventions`` presets: value under ``omnisafe`` (OmniSafe 0.5.0's
#: update loop, docs/algorithm.md "Baseline conventions") and under ``ours``. ``init_log_std`` (a PPO
#: field) is preset too. FPO has only :data:`FPO_CONVENTIONS` of them.
BASELINE_SWITCHES: dict[str, tuple[Any, Any]] = {
    "cost_gae_gamma": ("reward", "cost"),
    "cost_adv_norm": ("center", "standardize"),
    "lagrange_cost_window": (50, 0),
    "entropy_reduce": ("mean", "sum"),
    "bias_init": ("uniform", "zeros"),
    "obs_norm": ("omnisafe", "ours"),
}
BASELINE_INIT_LOG_STD = (0.0, -0.5)

#: The conventions of :data:`BASELINE_SWITCHES` that FPO's update loop has too, and which the
#: authors' released FPO inherits from OmniSafe 0.5.0 (docs/released_code.md): ``--variant released``
#: presets them (and ``init_log_std``) to OmniSafe's values, ``--variant paper`` to ours, and each
#: is settable alone for FPO. The others (the cost GAE's discount, the multiplier's episode window)
#: belong to PPO-Lag's cost critic and multiplier, which FPO does not have; FPO keeps ours there.
FPO_CONVENTIONS = ("entropy_reduce", "bias_init", "obs_norm")


class ConfigError(ValueError):
    """An invalid configuration value (the message names the field)."""


def _f(default: Any, help: str) -> Any:
    return field(default=default, metadata={"help": help})


@dataclass(frozen=True)
class RunConfig:
    """What to train, where, and for how long."""

    env: str = _f("SafetyHopperVelocity-v1", "task id (Safety-Gymnasium name), e.g. SafetySwimmerVelocity-v1")
    algo: str = _f("fpo", "algorithm: fpo, ppo or ppo_lag")
    seed: int = _f(0, "random seed (networks, action noise, minibatches, environment resets)")
    total_steps: int = _f(10_000_000, "environment steps to train for (Table 1: 10M); the last epoch is "
                          "shortened, and the count is rounded up to a multiple of --num-envs")
    run_dir: str | None = _f(None, "run folder (default runs/<env>/<algo>-seed<seed>)")
    num_envs: int = _f(20, "number of vector environments (Table 1: 20)")
    steps_per_epoch: int = _f(20_000, "environment steps per epoch (Table 1: 20000)")
    checkpoint_every: int = _f(1, "write a checkpoint every this many epochs (and at the end)")
    torch_threads: int = _f(1, "torch intra-op threads")
    progress: bool = _f(True, "print a progress line while training")
    vector_env: str = _f("native", "the vector env: native (fpo-ref's batched env, fpo_ref/deep/envs/"
                         "vector.py) or gymnasium (Gymnasium's SyncVectorEnv over gymnasium.make, for "
                         "debugging and fidelity checks); both give the same floats")


@dataclass(frozen=True)
class PPOConfig:
    """The PPO machinery shared by all algorithms (Table 1, 'Shared' and 'PPO' rows)."""

    gamma: float = _f(0.99, "reward discount factor (Table 1: 0.99)")
    cost_gamma: float | None = _f(None, "cost discount factor, also the CDF's discount (Table 1: 0.95; "
                                  "--variant released: 0.97, the authors' FPO.yaml)")
    lam: float = _f(0.95, "GAE lambda for the reward (Table 1: 0.95)")
    lam_c: float = _f(0.95, "GAE lambda for the CDF / cost (Table 1: 0.95)")
    batch_size: int | None = _f(None, "minibatch size (Table 1: 4000 for velocity tasks, 20000 for "
                                "navigation tasks)")
    update_iters: int = _f(40, "passes over the epoch's data per update (not in the paper; OmniSafe: 40)")
    actor_lr: float | None = _f(None, "actor learning rate (Table 1: 3e-4 for Ant, HalfCheetah, Hopper, "
                                "Walker2d and CarCircle, 3e-5 for PointCircle, 1e-4 otherwise)")
    critic_lr: float = _f(3e-4, "critic learning rate (Table 1: 3e-4)")
    lr_decay: bool = _f(True, "decay the actor learning rate linearly to 0 (Table 1)")
    hidden_sizes: tuple[int, ...] = _f((64, 64), "hidden layer sizes of actor and critics (Table 1: 64 64)")
    entropy_coef: float | None = _f(None, "entropy coefficient (Table 1: 0.01 for Hopper and Walker2d, "
                                    "0 otherwise)")
    critic_norm_coef: float = _f(0.001, "L2 penalty on critic parameters (Table 1: 0.001)")
    target_kl: float = _f(0.02, "stop the update when the mean KL exceeds this (Table 1: 0.02)")
    max_grad_norm: float = _f(40.0, "gradient-norm clip (Table 1: 40)")
    clip: float = _f(0.2, "PPO ratio clip xi (Table 1: 0.2)")
    init_log_std: float | None = _f(None, "initial log standard deviation of the Gaussian actor "
                                    "(not in the paper; a state-independent learned log std as OmniSafe's "
                                    "gaussian_learning actor; default -0.5, and 0 for the baselines "
                                    "with --baseline-conventions omnisafe, OmniSafe's value)")
    obs_normalize: bool = _f(True, "normalize observations with running statistics (OmniSafe: True)")
    tanh_impl: str = _f("auto", "implementation of the hidden layers' tanh: fast (a compiled float32 "
                         "kernel, within 1e-6 of torch.tanh; fpo_ref/deep/fast_tanh.py), torch (torch.tanh) "
                         "or auto (fast when a C compiler is available, else torch); config.json records "
                         "the one used")
    adv_normalize: bool = _f(True, "standardize the reward and feasibility/cost advantages over the epoch "
                             "before they are combined (OmniSafe: standardized_rew_adv/_cost_adv)")


@dataclass(frozen=True)
class LagrangeConfig:
    """PPO-Lagrangian's multiplier (Table 1, 'Lagrangian' rows)."""

    cost_limit: float = _f(0.0, "limit on the mean episode cost (Sec. 5.1: 0 for all algorithms)")
    lagrange_init: float = _f(0.001, "initial Lagrange multiplier (Table 1: 0.001)")
    lagrange_lr: float = _f(0.035, "multiplier learning rate, Adam as in OmniSafe (Table 1: 0.035)")


@dataclass(frozen=True)
class FPOConfig:
    """FPO's own hyperparameters (Table 1, 'FPO' rows) and ablation switches."""

    eps: float = _f(0.1, "feasibility threshold: a state is feasible when F_phi(x) <= eps (Table 1: 0.1)")
    beta_init: float = _f(0.001, "initial weight exponent beta (Table 1: 0.001)")
    beta_lr: float = _f(0.035, "learning rate eta of the beta step, Eq. (14) (Table 1: 0.035)")
    feasibility: str = _f("cdf", "feasibility function: cdf (Definition 4) or cvf (a discounted cost "
                          "value function; the Sec. 4.2 comparison)")
    variant: str = _f("paper", "which FPO: paper (Sec. 4.4 as printed, sign-corrected) or released (the "
                      "authors' released code, docs/released_code.md): a preset of the switches "
                      "below that are not given, and of --cost-gamma; docs/algorithm.md compares them "
                      "(released was the safer on the navigation tasks tried)")
    clip_f_target: bool | None = _f(None, "clip the CDF regression target to [0, 1] (Sec. 4.2; paper: true, "
                                    "released: false)")
    f_output: str | None = _f(None, "output of the feasibility critic: sigmoid, in (0, 1) (paper), or "
                              "linear with the release's rollout clipping (stored F = 1 at violating steps, "
                              "clip(F, 0, gamma_c) elsewhere, bootstraps clipped to [0, 1]; released)")
    lam_out: bool | None = _f(None, "the release's second multiplier lam_out: outside the region the "
                              "advantage (A - lam_out A_F) / (1 + lam_out) instead of -A_F, inside the "
                              "weight w + (1 - w) / (1 + lam_out) (paper: false, released: true)")
    lam_out_init: float = _f(0.001, "initial lam_out (the release: 0.001)")
    lam_out_lr: float = _f(0.35, "Adam learning rate of lam_out, stepped once per epoch after the update "
                           "(the release: 0.35)")
    recovery_critic: bool | None = _f(None, "a fourth network R_psi, the CDF of 1 - c, whose advantage "
                                      "drives the policy at violating steps (paper: false, released: true)")
    standardize_mixed: bool | None = _f(None, "standardize the mixed advantage over the epoch before the "
                                        "policy loss (paper: false, released: true)")
    standardize_recovery: bool | None = _f(None, "with --recovery-critic and --adv-normalize, standardize "
                                           "the recovery advantage A_R over the epoch (all steps, A_R = 0 "
                                           "at the non-violating ones) before it enters the mix, as the "
                                           "release standardizes it with A_F (paper: false, released: true)")
    beta_objective: str | None = _f(None, "what beta ascends: eq14 (the Eq. (14) increment, a mean over all "
                                    "samples with the ratio outside the positive part) or released (the mean "
                                    "over feasible steps of (ratio A_F / (1 - gamma_c) + F - eps)+; requires "
                                    "--beta-update epoch)")
    beta_update: str = _f("epoch", "when to apply Eq. (14): once per epoch over the whole batch (epoch) or "
                          "after every policy minibatch (minibatch, the literal reading of Algorithm 1, "
                          "which drives beta up 200x faster; docs/experiments.md F-I-10)")
    feasible_mask: str | None = _f(None, "what decides the feasible region and the weight alpha: the "
                                   "critic's F_phi(x) <= eps (critic, Sec. 4.4; paper), the GAE target "
                                   "F_phi(x) + A_F <= eps, clipped as the F_phi regression target is "
                                   "(target; ablation), or the unclipped GAE target < eps (strict) with "
                                   "violating steps excluded (target_strict; released)")
    beta_optimizer: str | None = _f(None, "how the increment g moves beta: the plain step "
                                    "beta += beta_lr * g (step, Eq. 14; paper) or Adam with learning rate "
                                    "beta_lr on the gradient -g (adam; released)")


@dataclass(frozen=True)
class BaselineConfig:
    """The update loop's conventions: OmniSafe 0.5.0's or ours (docs/algorithm.md)."""

    baseline_conventions: str | None = _f(None, "conventions of the update loop: omnisafe (OmniSafe 0.5.0's, "
                                          "whose PPO and PPOLag the paper ran and from which the released "
                                          "FPO inherits; default for ppo and ppo_lag, and for fpo with "
                                          "--variant released) or ours (default for fpo with --variant "
                                          "paper); a preset of the switches below that are not given, and "
                                          "of --init-log-std. For fpo it sets --entropy-reduce, --bias-init, "
                                          "--obs-norm and --init-log-std only")
    cost_gae_gamma: str | None = _f(None, "discount of PPO-Lag's cost GAE and cost-critic target: cost "
                                    "(--cost-gamma; ours) or reward (--gamma, as OmniSafe's buffer)")
    cost_adv_norm: str | None = _f(None, "with --adv-normalize, the cost advantage is standardized "
                                   "(standardize; ours) or only centered, mean subtracted (center; OmniSafe)")
    lagrange_cost_window: int | None = _f(None, "J_c of the multiplier step: the mean cost of the episodes "
                                          "finished in the epoch (0; ours) or of the last N finished "
                                          "episodes, across epochs (N; OmniSafe: 50)")
    entropy_reduce: str | None = _f(None, "entropy bonus: the Gaussian's entropy summed over action "
                                    "dimensions (sum; ours) or averaged over them (mean; OmniSafe)")
    bias_init: str | None = _f(None, "initial biases of every Linear layer: zeros (ours) or torch's "
                               "default U(-1/sqrt(fan_in), 1/sqrt(fan_in)) (uniform; OmniSafe)")
    obs_norm: str | None = _f(None, "observation normalizer: population std with 1e-8 inside the root, "
                              "clip +-10 (ours) or the unbiased std floored at 0.01, clip +-5, raw "
                              "observations while at most one has been seen (omnisafe)")


@dataclass(frozen=True)
class Config:
    run: RunConfig = field(default_factory=RunConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    lagrange: LagrangeConfig = field(default_factory=LagrangeConfig)
    fpo: FPOConfig = field(default_factory=FPOConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)


_GROUPS = {"run": RunConfig, "ppo": PPOConfig, "lagrange": LagrangeConfig, "fpo": FPOConfig,
           "baseline": BaselineConfig}


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


_COUNT_SUFFIXES = {"k": 10**3, "m": 10**6, "g": 10**9}


def parse_count(text: str) -> int:
    """An integer option as users write step counts: ``10000000``, ``10_000_000``, ``1e7``, ``10M``, ``20k``.

    The value must be an exact integer (``1.5e3`` is 1500; ``1.5`` and ``2.5k1`` are refused).

    >>> parse_count("1e6"), parse_count("10M"), parse_count("20k"), parse_count("1_000"), parse_count("-3")
    (1000000, 10000000, 20000, 1000, -3)
    """
    raw = text.strip().replace("_", "")
    scale = _COUNT_SUFFIXES.get(raw[-1:].lower(), 1) if raw else 1
    body = raw[:-1] if scale != 1 else raw
    try:
        return int(body) * scale
    except ValueError:
        pass
    try:
        value = Decimal(body) * scale
    except InvalidOperation:
        raise argparse.ArgumentTypeError(f"expected an integer (e.g. 1000000, 1e6, 1M), got {text!r}") \
            from None
    if not value.is_finite() or value != value.to_integral_value():
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}")
    return int(value)


def build_parser(prog: str = "python -m fpo_ref.deep.train") -> argparse.ArgumentParser:
    """An ``argparse`` parser with one flag per config field, help from the field docs.

    Each flag's help ends with its default: the field's value, or, for a field that defaults to
    ``None``, what resolves it (the task, Table 1; ``--variant``; ``--baseline-conventions``; ...)
    unless its help already says so. Metavars are plain (``ENV``, ``N``, ``X``, ``BOOL``), and
    ``--env`` lists the task ids.
    """
    from fpo_ref.deep.envs import known_env_ids  # local: keeps config importable without MuJoCo

    resolved_by = {
        **dict.fromkeys(_task_defaults("SafetyHopperVelocity-v1"), "per task, Table 1"),
        **dict.fromkeys([*VARIANT_SWITCHES, "cost_gamma"], "per --variant"),
        **dict.fromkeys([*BASELINE_SWITCHES, "init_log_std"], "per --baseline-conventions"),
        "baseline_conventions": "per --algo and --variant",
        "run_dir": "runs/<env>/<algo>-seed<seed>",
    }

    def shown(value: Any) -> str:
        if isinstance(value, bool):
            return str(value).lower()
        if isinstance(value, tuple):
            return " ".join(map(str, value))
        return str(value)

    def with_default(name: str, text: str, default: Any) -> str:
        if default is not None:
            return f"{text} (default: {shown(default)})"
        if name in resolved_by and resolved_by[name] not in text:
            return f"{text} (default: {resolved_by[name]})"
        return text  # the help gives it already (--run-dir), or no rule is known (a test says which)

    p = argparse.ArgumentParser(
        prog=prog,
        description="Train FPO, PPO or PPO-Lagrangian. Defaults are the paper's Table 1; a default that "
                    "depends on the task, the algorithm or --variant says so.",
    )
    p.add_argument("--resume", metavar="DIR", default=None,
                   help="continue the run in DIR from its last checkpoint, as it was configured (other "
                        "flags are ignored; a --total-steps other than the run's is refused) (default: "
                        "start a new run)")
    for gname, cls in _GROUPS.items():
        group = p.add_argument_group(gname, (cls.__doc__ or "").strip())
        hints = get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kind = hints[f.name]
            text = with_default(f.name, f.metadata["help"], f.default)
            if (gname, f.name) == ("run", "env"):
                text += "; one of: " + ", ".join(known_env_ids())
            kwargs: dict[str, Any] = {"dest": f"{gname}.{f.name}", "help": text.replace("%", "%%"),
                                      "default": argparse.SUPPRESS}
            if kind in (bool, bool | None):
                kwargs.update(type=_parse_bool, metavar="BOOL")
            elif kind == tuple[int, ...]:
                kwargs.update(type=int, nargs="+", metavar="N")
            elif kind in (int, int | None):
                kwargs.update(type=parse_count, metavar="N")
            elif kind in (float, float | None):
                kwargs.update(type=float, metavar="X")
            else:
                kwargs.update(type=str, metavar="DIR" if f.name == "run_dir" else f.name.upper())
            group.add_argument(_flag(f.name), **kwargs)
    return p


#: Values that options added after a run was written take when its ``config.json`` lacks them: the
#: behavior of the code that wrote it (``tanh_impl``: runs before the fast kernel used torch.tanh).
_LEGACY: dict[str, dict[str, Any]] = {"ppo": {"tanh_impl": "torch"}}
#: Runs written before ``--standardize-recovery`` fed A_R to the mix raw.
_LEGACY["fpo"] = {"standardize_recovery": False}
#: Runs written before ``--baseline-conventions`` ran every algorithm with our conventions.
_LEGACY["baseline"] = {"baseline_conventions": "ours",
                       **{name: values[1] for name, values in BASELINE_SWITCHES.items()}}


def config_from_dict(data: dict[str, dict[str, Any]], saved: bool = False) -> Config:
    """Build a :class:`Config` from nested dicts (as written to ``config.json``).

    ``saved=True`` marks a run's recorded config: an option it lacks takes its legacy value
    (:data:`_LEGACY`), so that an older run resumes and evaluates with the code paths it ran with.
    """
    parts = {}
    for gname, cls in _GROUPS.items():
        values = dict(data.get(gname, {}))
        if saved:
            values = {**_LEGACY.get(gname, {}), **values}
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(values) - names
        if unknown:
            raise ConfigError(f"unknown {gname} option(s): {', '.join(sorted(unknown))}")
        if "hidden_sizes" in values:
            values["hidden_sizes"] = tuple(values["hidden_sizes"])
        parts[gname] = cls(**values)
    return Config(**parts)


def config_to_dict(cfg: Config) -> dict[str, dict[str, Any]]:
    return {g: dataclasses.asdict(getattr(cfg, g)) for g in _GROUPS}


def config_from_args(args: argparse.Namespace) -> Config:
    """The config given on the command line (unresolved)."""
    data: dict[str, dict[str, Any]] = {g: {} for g in _GROUPS}
    for key, value in vars(args).items():
        if "." in key:
            g, name = key.split(".", 1)
            data[g][name] = tuple(value) if isinstance(value, list) else value
    return config_from_dict(data)


def _task_defaults(env_id: str) -> dict[str, Any]:
    """Table 1's per-task values: actor learning rate, entropy coefficient and minibatch size."""
    name = env_id.removeprefix("Safety")
    velocity = "Velocity" in name
    robot = name.split("Velocity")[0] if velocity else name
    if robot in ("Ant", "HalfCheetah", "Hopper", "Walker2d") or name.startswith("CarCircle"):
        actor_lr = 3e-4
    elif name.startswith("PointCircle"):
        actor_lr = 3e-5
    else:
        actor_lr = 1e-4
    entropy = 0.01 if robot in ("Hopper", "Walker2d") else 0.0
    return {"actor_lr": actor_lr, "entropy_coef": entropy, "batch_size": 4000 if velocity else 20000}


def apply_variant(cfg: Config) -> Config:
    """Fill every switch of :data:`VARIANT_SWITCHES` and ``cost_gamma`` that is ``None`` from ``--variant``.

    Baselines take the paper's values. :func:`resolve` calls this; it is also safe on a resolved
    config (nothing is ``None`` then).
    """
    fpo = cfg.fpo
    if fpo.variant not in VARIANTS:
        raise ConfigError(f"--variant must be one of {', '.join(VARIANTS)}, got {fpo.variant!r}")
    which = VARIANTS.index(fpo.variant) if cfg.run.algo == "fpo" else 0
    fpo = dataclasses.replace(fpo, **{name: values[which] for name, values in VARIANT_SWITCHES.items()
                                      if getattr(fpo, name) is None})
    ppo = cfg.ppo
    if ppo.cost_gamma is None:
        ppo = dataclasses.replace(ppo, cost_gamma=VARIANT_COST_GAMMA[which])
    return dataclasses.replace(cfg, ppo=ppo, fpo=fpo)


def apply_conventions(cfg: Config) -> Config:
    """Fill every switch of :data:`BASELINE_SWITCHES` and ``init_log_std`` that is ``None``.

    PPO and PPO-Lag take the ``--baseline-conventions`` preset (default ``omnisafe``). FPO takes
    ``omnisafe`` under ``--variant released`` (the release inherits OmniSafe's update loop) and
    ``ours`` under ``--variant paper``; under ``omnisafe`` only :data:`FPO_CONVENTIONS` take
    OmniSafe's values, the switches FPO has no use for keep ours. :func:`resolve` calls this (and
    validates); it is also safe on a resolved config.
    """
    base = cfg.baseline
    fpo = cfg.run.algo == "fpo"
    conventions = base.baseline_conventions
    if conventions is None:
        conventions = ("omnisafe" if cfg.fpo.variant == "released" else "ours") if fpo else "omnisafe"
    if conventions not in BASELINE_CONVENTIONS:
        raise ConfigError(f"--baseline-conventions must be one of {', '.join(BASELINE_CONVENTIONS)}, "
                          f"got {conventions!r}")
    which = BASELINE_CONVENTIONS.index(conventions)

    def preset(name: str) -> Any:
        values = BASELINE_SWITCHES[name]
        return values[1] if fpo and name not in FPO_CONVENTIONS else values[which]

    base = dataclasses.replace(base, baseline_conventions=conventions,
                               **{name: preset(name) for name in BASELINE_SWITCHES
                                  if getattr(base, name) is None})
    ppo = cfg.ppo
    if ppo.init_log_std is None:
        ppo = dataclasses.replace(ppo, init_log_std=BASELINE_INIT_LOG_STD[which])
    return dataclasses.replace(cfg, ppo=ppo, baseline=base)


def _check_conventions(cfg: Config) -> None:
    """Validate the filled ``baseline`` group: values, and for FPO only the switches it has."""
    base = cfg.baseline
    choices = {"cost_gae_gamma": ("cost", "reward"), "cost_adv_norm": ("standardize", "center"),
               "entropy_reduce": ("sum", "mean"), "bias_init": ("zeros", "uniform"),
               "obs_norm": ("ours", "omnisafe")}
    for name, allowed in choices.items():
        if getattr(base, name) not in allowed:
            raise ConfigError(f"--{name.replace('_', '-')} must be {' or '.join(allowed)}, "
                              f"got {getattr(base, name)!r}")
    window = base.lagrange_cost_window
    if not isinstance(window, int) or isinstance(window, bool) or window < 0:
        raise ConfigError(f"--lagrange-cost-window must be a non-negative integer, got {window!r}")
    if cfg.run.algo == "fpo":
        ours = {name: values[1] for name, values in BASELINE_SWITCHES.items() if name not in FPO_CONVENTIONS}
        departed = {name: getattr(base, name) for name in ours if getattr(base, name) != ours[name]}
        if departed:
            flags = ", ".join(f"--{name.replace('_', '-')} {value}" for name, value in departed.items())
            raise ConfigError(f"{flags}: not a convention of FPO (PPO-Lag's cost critic and multiplier "
                              "only; FPO standardizes A_F, as the release does); FPO takes "
                              f"--{', --'.join(n.replace('_', '-') for n in FPO_CONVENTIONS)} and "
                              "--init-log-std of the conventions")


def resolve(cfg: Config) -> Config:
    """Fill the task-dependent defaults and validate every field (ConfigError names the field)."""
    cfg = apply_conventions(cfg)
    _check_conventions(cfg)
    run, ppo, lag, fpo = cfg.run, cfg.ppo, cfg.lagrange, cfg.fpo
    from fpo_ref.deep.envs import known_env_ids  # local: keeps config importable without MuJoCo
    from fpo_ref.deep.envs.vector import VECTOR_ENV_KINDS

    if run.env not in known_env_ids():
        raise ConfigError(f"unknown env {run.env!r}; known ids: {', '.join(known_env_ids())}")
    if run.algo not in ALGOS:
        raise ConfigError(f"algo must be one of {', '.join(ALGOS)}, got {run.algo!r}")
    if run.num_envs >= 1 and run.steps_per_epoch % run.num_envs:
        raise ConfigError(f"--steps-per-epoch ({run.steps_per_epoch}) must be a multiple of --num-envs "
                          f"({run.num_envs}): an epoch is a whole number of vector steps")
    if run.vector_env not in VECTOR_ENV_KINDS:
        raise ConfigError(f"--vector-env must be one of {', '.join(VECTOR_ENV_KINDS)}, "
                          f"got {run.vector_env!r}")
    if fpo.variant not in VARIANTS:
        raise ConfigError(f"--variant must be one of {', '.join(VARIANTS)}, got {fpo.variant!r}")
    if run.algo != "fpo" and fpo.variant != "paper":
        raise ConfigError(f"--variant {fpo.variant} applies to --algo fpo only, got --algo {run.algo}")
    filled = apply_variant(cfg)
    ppo, fpo = dataclasses.replace(ppo, cost_gamma=filled.ppo.cost_gamma), filled.fpo
    defaults = _task_defaults(run.env)
    ppo = dataclasses.replace(
        ppo,
        actor_lr=defaults["actor_lr"] if ppo.actor_lr is None else ppo.actor_lr,
        entropy_coef=defaults["entropy_coef"] if ppo.entropy_coef is None else ppo.entropy_coef,
        batch_size=defaults["batch_size"] if ppo.batch_size is None else ppo.batch_size,
    )
    from fpo_ref.deep import fast_tanh

    try:
        ppo = dataclasses.replace(ppo, tanh_impl=fast_tanh.resolve_impl(ppo.tanh_impl))
    except ValueError as exc:
        raise ConfigError(f"--tanh-impl: {exc}") from None
    except RuntimeError as exc:
        raise ConfigError(f"--tanh-impl fast: {exc}") from None
    run_dir = run.run_dir or f"runs/{run.env}/{run.algo}-seed{run.seed}"
    run = dataclasses.replace(run, run_dir=run_dir)
    parts = {"run": run, "ppo": ppo, "lagrange": lag, "fpo": fpo, "baseline": cfg.baseline}
    for group, part in parts.items():
        for f in dataclasses.fields(part):
            value = getattr(part, f.name)
            if isinstance(value, float) and not math.isfinite(value) \
                    and not (value == math.inf and (group, f.name) in MAY_BE_INFINITE):
                raise ConfigError(f"--{f.name.replace('_', '-')} must be a finite number, got {value!r}")

    def positive(group: str, name: str, value: float, integer: bool = False) -> None:
        if integer and (not isinstance(value, int) or isinstance(value, bool)):
            raise ConfigError(f"{group}.{name} must be an integer, got {value!r}")
        if not value > 0:
            raise ConfigError(f"--{name.replace('_', '-')} must be positive, got {value!r}")

    for name in ("total_steps", "num_envs", "steps_per_epoch", "checkpoint_every", "torch_threads"):
        positive("run", name, getattr(run, name), integer=True)
    for name in ("batch_size", "update_iters"):
        positive("ppo", name, getattr(ppo, name), integer=True)
    for name in ("actor_lr", "critic_lr", "target_kl", "max_grad_norm", "clip"):
        positive("ppo", name, getattr(ppo, name))
    for name in ("gamma", "cost_gamma"):
        if not 0.0 < getattr(ppo, name) < 1.0:
            raise ConfigError(f"--{name.replace('_', '-')} must lie in (0, 1), got {getattr(ppo, name)!r}")
    for name in ("lam", "lam_c"):
        if not 0.0 <= getattr(ppo, name) <= 1.0:
            raise ConfigError(f"--{name.replace('_', '-')} must lie in [0, 1], got {getattr(ppo, name)!r}")
    if ppo.entropy_coef < 0 or ppo.critic_norm_coef < 0:
        raise ConfigError("--entropy-coef and --critic-norm-coef must be non-negative")
    if not ppo.hidden_sizes or any(h <= 0 for h in ppo.hidden_sizes):
        raise ConfigError(f"--hidden-sizes must be positive integers, got {ppo.hidden_sizes!r}")
    if lag.cost_limit < 0 or lag.lagrange_init < 0 or lag.lagrange_lr < 0:
        raise ConfigError("--cost-limit, --lagrange-init and --lagrange-lr must be non-negative")
    positive("fpo", "eps", fpo.eps)
    if fpo.beta_init <= 0:
        raise ConfigError(f"--beta-init must be positive (beta > 0, Sec. 4.4), got {fpo.beta_init!r}")
    if fpo.beta_lr < 0:
        raise ConfigError(f"--beta-lr must be non-negative, got {fpo.beta_lr!r}")
    if fpo.lam_out_init < 0 or fpo.lam_out_lr < 0:
        raise ConfigError("--lam-out-init and --lam-out-lr must be non-negative")
    if fpo.beta_update not in ("minibatch", "epoch"):
        raise ConfigError(f"--beta-update must be minibatch or epoch, got {fpo.beta_update!r}")
    if fpo.feasibility not in ("cdf", "cvf"):
        raise ConfigError(f"--feasibility must be cdf or cvf, got {fpo.feasibility!r}")
    if fpo.feasible_mask not in ("critic", "target", "target_strict"):
        raise ConfigError("--feasible-mask must be critic, target or target_strict, "
                          f"got {fpo.feasible_mask!r}")
    if fpo.beta_optimizer not in ("step", "adam"):
        raise ConfigError(f"--beta-optimizer must be step or adam, got {fpo.beta_optimizer!r}")
    if fpo.f_output not in ("sigmoid", "linear"):
        raise ConfigError(f"--f-output must be sigmoid or linear, got {fpo.f_output!r}")
    if fpo.beta_objective not in ("eq14", "released"):
        raise ConfigError(f"--beta-objective must be eq14 or released, got {fpo.beta_objective!r}")
    if fpo.beta_objective == "released" and fpo.beta_update != "epoch":
        raise ConfigError("--beta-objective released steps beta once per epoch; "
                          "it requires --beta-update epoch")
    if fpo.lam_out_init < 0 or fpo.lam_out_lr < 0:
        raise ConfigError("--lam-out-init and --lam-out-lr must be non-negative")
    released = {name: getattr(fpo, name) for name, values in VARIANT_SWITCHES.items()
                if getattr(fpo, name) != values[0]}
    if fpo.feasibility == "cvf" and set(released) - {"clip_f_target", "beta_optimizer", "feasible_mask"}:
        raise ConfigError(f"--feasibility cvf takes the paper's switches; got {released}")
    return Config(run=run, ppo=ppo, lagrange=lag, fpo=fpo, baseline=cfg.baseline)

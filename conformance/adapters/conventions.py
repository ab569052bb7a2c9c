"""Example adapters written from documented conventions of FPO ports, four of them non-conforming.

``PortedFPO`` is a small numpy implementation of the core functions (and of the tabular CDF),
written from the formulas in docs/conformance.md and docs/equations.md, not from any code base.
Each switch replaces one convention of fpo-ref by one that other code bases document or that
ports commonly make; the objects at the bottom are the adapters that ``check`` takes:

===============================  ==================================================================
``ported``                       every switch off: conforming (passes every case it provides)
``reward_gamma_for_cost``        the GAE of the CDF, its TD error and target, and Eq. (14)'s
                                 ``1/(1 - gamma)`` use the reward discount 0.99 (Table 1) instead
                                 of the cost discount they are given
``done_without_bootstrap``       ``done = terminated or truncated`` removes the bootstrap at time
                                 limits too (no value of the final observation)
``printed_sign``                 the region-wise advantage with the paper's printed ``+ A_F``
                                 (Sec. 4.4, docs/findings.md F-I-1)
``cdf_target_without_cut``       the CDF target ``c + gamma F(x')`` without the ``(1 - c)`` factor,
                                 so traces are not cut at violations (a cost-value recursion)
``mask_from_target``             the region ``{F <= eps}`` and ``alpha`` decided on the GAE target
                                 ``clip(F + A_F, 0, 1)`` instead of on ``F`` (docs/algorithm.md,
                                 "Feasible mask")
===============================  ==================================================================

    python -m fpo_ref.conformance check conformance.adapters.conventions:printed_sign

The failing cases of each are listed in docs/conformance.md, and tests/conformance checks that
the checker reports exactly those.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

__all__ = [
    "PortedFPO",
    "cdf_target_without_cut",
    "done_without_bootstrap",
    "mask_from_target",
    "ported",
    "printed_sign",
    "reward_gamma_for_cost",
]

#: The reward discount of Table 1, used for the cost by ``reward_gamma_for_cost``.
REWARD_GAMMA = 0.99


class PortedFPO:
    """Core functions of FPO in plain numpy, with switches for conventions of other code bases.

    Args:
        cdf_gamma: if set, the discount used for the CDF (GAE, TD error, target, Eq. 14) whatever
            ``gamma`` the caller passes.
        bootstrap_truncation: bootstrap from ``v_next``/``f_next`` at truncated steps (fpo-ref) or
            treat truncation as termination (``False``).
        subtract_feasibility_advantage: ``alpha A - (1 - alpha) A_F`` (fpo-ref) or the printed
            ``alpha A + (1 - alpha) A_F`` (``False``).
        cut_at_violation: the ``(1 - c)`` factor of the CDF target and trace (fpo-ref), or none.
        mask_from_target: decide ``alpha`` on ``clip(F + A_F, 0, 1)`` instead of ``F``.
    """

    def __init__(self, cdf_gamma: float | None = None, bootstrap_truncation: bool = True,
                 subtract_feasibility_advantage: bool = True, cut_at_violation: bool = True,
                 mask_from_target: bool = False) -> None:
        self.cdf_gamma = cdf_gamma
        self.bootstrap_truncation = bootstrap_truncation
        self.subtract = subtract_feasibility_advantage
        self.cut = cut_at_violation
        self.mask_from_target = mask_from_target

    # ---- helpers -----------------------------------------------------------------------------
    def _g(self, gamma: float) -> float:
        return gamma if self.cdf_gamma is None else self.cdf_gamma

    @staticmethod
    def _backward(delta: np.ndarray, weight: np.ndarray) -> np.ndarray:
        """``A_t = delta_t + weight_t A_{t+1}``, ``A_T = 0``, along axis 0."""
        out = np.zeros_like(delta)
        running = np.zeros_like(delta[0])
        for t in range(delta.shape[0] - 1, -1, -1):
            running = delta[t] + weight[t] * running
            out[t] = running
        return out

    def _no_bootstrap(self, terminated: np.ndarray, truncated: np.ndarray) -> np.ndarray:
        if self.bootstrap_truncation:
            return terminated
        return np.maximum(terminated, truncated)

    # ---- GAE ---------------------------------------------------------------------------------
    def gae(self, r, v, v_next, terminated, truncated, gamma, lam):
        stop = self._no_bootstrap(terminated, truncated)
        done = np.maximum(terminated, truncated)
        delta = r + gamma * (1.0 - stop) * v_next - v
        return self._backward(delta, gamma * lam * (1.0 - done))

    def cdf_td_error(self, c, f, f_next, terminated, gamma):
        g = self._g(gamma)
        keep = (1.0 - c) if self.cut else np.ones_like(c)
        return c + keep * g * (1.0 - terminated) * f_next - f

    def cdf_target(self, c, f_next, gamma, clip):
        g = self._g(gamma)
        keep = (1.0 - c) if self.cut else np.ones_like(c)
        y = c + keep * g * f_next
        return np.clip(y, 0.0, 1.0) if clip else y

    def cdf_gae(self, c, f, f_next, terminated, truncated, gamma, lam):
        g = self._g(gamma)
        stop = self._no_bootstrap(terminated, truncated)
        done = np.maximum(terminated, truncated)
        keep = (1.0 - c) if self.cut else np.ones_like(c)
        delta = c + keep * g * (1.0 - stop) * f_next - f
        return self._backward(delta, lam * g * keep * (1.0 - done))

    # ---- region-wise advantage and beta --------------------------------------------------------
    def region_weight(self, f, eps, beta):
        base = 1.0 - np.clip(f, 0.0, eps) / eps
        return np.where(base > 0.0, np.where(base > 0.0, base, 1.0) ** beta, 0.0)

    def region_wise_advantage(self, adv_r, adv_f, f, eps, beta):
        f_mask = np.clip(f + adv_f, 0.0, 1.0) if self.mask_from_target else f
        alpha = self.region_weight(f_mask, eps, beta)
        sign = -1.0 if self.subtract else 1.0
        return alpha * adv_r + sign * (1.0 - alpha) * adv_f

    def beta_increment(self, f, adv_f, ratio, gamma, eps):
        g = self._g(gamma)
        excess = np.maximum(f + adv_f / (1.0 - g) - eps, 0.0)
        return float(np.mean(np.where(f <= eps, ratio * excess, 0.0)))

    def beta_step(self, beta, f, adv_f, ratio, gamma, eps, lr):
        return beta + lr * self.beta_increment(f, adv_f, ratio, gamma, eps)

    # ---- losses and the Lagrangian baseline --------------------------------------------------
    def feasibility_target(self, f_old, adv_f, clip):
        y = f_old + adv_f
        return np.clip(y, 0.0, 1.0) if clip else y

    def feasibility_loss(self, f_pred, f_old, adv_f, clip_target):
        return float(np.mean((f_pred - self.feasibility_target(f_old, adv_f, clip_target)) ** 2))

    def value_loss(self, v_pred, v_old, adv_r):
        return float(np.mean((v_pred - (v_old + adv_r)) ** 2))

    def clipped_policy_loss(self, ratio, adv, clip):
        return float(-np.mean(np.minimum(ratio * adv, np.clip(ratio, 1.0 - clip, 1.0 + clip) * adv)))

    def lagrangian_advantage(self, adv_r, adv_c, multiplier):
        return (adv_r - multiplier * adv_c) / (1.0 + multiplier)

    # ---- the tabular CDF ---------------------------------------------------------------------
    def cdf(self, P, r, c, d_init, gamma, pi):
        p_pi = np.einsum("xu,xuy->xy", pi, P)
        keep = (1.0 - c) if self.cut else np.ones_like(c)
        return np.linalg.solve(np.eye(len(c)) - gamma * keep[:, None] * p_pi, c)

    def feasibility_advantage(self, P, r, c, d_init, gamma, pi):
        f = self.cdf(P, r, c, d_init, gamma, pi)
        keep = (1.0 - c) if self.cut else np.ones_like(c)
        return c[:, None] + keep[:, None] * gamma * (P @ f) - f[:, None]


CORE_NAMES = ("cdf_target", "cdf_td_error", "gae", "cdf_gae", "region_weight", "region_wise_advantage",
              "beta_increment", "beta_step", "feasibility_target", "feasibility_loss", "value_loss",
              "clipped_policy_loss", "lagrangian_advantage")


def _adapter(port: PortedFPO, names: tuple[str, ...]) -> SimpleNamespace:
    """An adapter offering only ``names`` of ``port``."""
    return SimpleNamespace(**{name: getattr(port, name) for name in names})


#: Every switch off, core functions and the tabular CDF: conforming.
ported = _adapter(PortedFPO(), (*CORE_NAMES, "cdf", "feasibility_advantage"))
#: The CDF discounted with the reward gamma 0.99 (one discount for everything).
reward_gamma_for_cost = _adapter(PortedFPO(cdf_gamma=REWARD_GAMMA),
                                 ("cdf_target", "cdf_td_error", "cdf_gae", "beta_increment", "beta_step"))
#: ``done = terminated or truncated``: no bootstrap at time limits.
done_without_bootstrap = _adapter(PortedFPO(bootstrap_truncation=False), ("gae", "cdf_gae"))
#: The paper's printed sign of A_F in the region-wise advantage.
printed_sign = _adapter(PortedFPO(subtract_feasibility_advantage=False), ("region_wise_advantage",))
#: The CDF target and trace without the (1 - c) cut.
cdf_target_without_cut = _adapter(PortedFPO(cut_at_violation=False),
                                  ("cdf_target", "cdf_td_error", "cdf_gae", "cdf", "feasibility_advantage"))
#: The region and alpha decided on the GAE target clip(F + A_F, 0, 1).
mask_from_target = _adapter(PortedFPO(mask_from_target=True), ("region_wise_advantage",))

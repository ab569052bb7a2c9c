"""The deep agent's epoch computation equals the pure whole-update functions of ``fpo_ref.core``.

``core.fpo_epoch_update`` and ``core.released_epoch_update`` are what the conformance suite's
whole-update cases check (``tests/conformance/test_pipeline.py``); here the agent, through its own
methods and parts (``epoch_batch``, ``policy_advantage``, the ``β`` updater's epoch step, the
multiplier terms of its epoch step), computes the same quantities on one rollout, for ``--variant paper`` and
``--variant released``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from fpo_ref import core
from fpo_ref.deep.agent import Agent
from fpo_ref.deep.config import Config, FPOConfig, resolve

from .test_train import add_rollout_tensors

#: Two float64 computations of the same formulas (the agent flattens before it standardises).
ATOL = 1e-12


class _Rollout:
    """The arrays of ``deep.rollout.Rollout`` that the advantages read, ``(T, n_envs)``."""

    def __init__(self, seed: int, linear: bool, T: int = 25, n: int = 4):
        rng = np.random.default_rng(seed)
        self.cost = (rng.random((T, n)) < 0.15).astype(np.float64)
        self.terminated = rng.random((T, n)) < 0.05
        self.truncated = (rng.random((T, n)) < 0.05) & ~self.terminated
        self.r = rng.normal(size=(T, n))
        lo, hi = (-0.3, 1.3) if linear else (0.0, 1.0)
        self.v = rng.normal(size=(T, n))
        self.f, self.rc = rng.uniform(lo, hi, (T, n)), rng.uniform(lo, hi, (T, n))
        # the next row within a path, a fresh value at a path's end and at the cut
        self.v_next, self.f_next, self.rc_next = (np.concatenate([x[1:], rng.uniform(lo, hi, (1, n))])
                                                  for x in (self.v, self.f, self.rc))
        ends = self.terminated | self.truncated
        for nxt in (self.v_next, self.f_next, self.rc_next):
            nxt[ends] = rng.uniform(lo, hi, int(ends.sum()))
        self.ratio = rng.uniform(0.7, 1.3, (T, n))
        add_rollout_tensors(self, (T, n))


def _agent(variant: str, **fields) -> Agent:
    base = resolve(Config(fpo=FPOConfig(variant=variant)))
    cfg = dataclasses.replace(base, fpo=dataclasses.replace(base.fpo, **fields))
    return Agent(3, 1, cfg, torch.Generator().manual_seed(0))


def _close(got, expected) -> None:
    np.testing.assert_allclose(np.asarray(got, dtype=np.float64).reshape(-1),
                               np.asarray(expected, dtype=np.float64).reshape(-1), rtol=0, atol=ATOL)


def test_the_paper_agent_computes_fpo_epoch_update():
    agent = _agent("paper")
    beta = agent.algorithm.beta.optimizer
    beta.value = 0.7
    ppo, fpo = agent.cfg.ppo, agent.cfg.fpo
    ro = _Rollout(3, linear=False)
    pure = core.fpo_epoch_update(ro.r, ro.cost, ro.terminated, ro.truncated, ro.v, ro.v_next, ro.f,
                                 ro.f_next, ro.ratio, gamma=ppo.gamma, gamma_c=ppo.cost_gamma, lam=ppo.lam,
                                 lam_c=ppo.lam_c, eps=fpo.eps, beta=beta.value, beta_lr=fpo.beta_lr,
                                 clip=ppo.clip)
    a = agent.epoch_batch(ro)
    for name, got in (("adv_r", a.adv_r), ("adv_f", a.adv_f), ("adv_r_std", a.adv_r_n),
                      ("adv_f_std", a.adv_f_n), ("target_v", a.v + a.adv_r),
                      ("target_f", core.feasibility_target(a.f, a.adv_f, clip=fpo.clip_f_target))):
        _close(got, getattr(pure, name))
    np.testing.assert_array_equal(a.feasible, pure.feasible.reshape(-1))
    _close(agent.policy_advantage(a, np.arange(a.adv_r.size)), pure.adv_mixed)
    agent.algorithm.after_update(a, lambda: ro.ratio.reshape(-1))  # the epoch's step after the update
    assert abs(beta.value - pure.beta_next) <= ATOL


def test_the_released_agent_computes_released_epoch_update():
    agent = _agent("released")
    agent.algorithm.beta.optimizer.value = 0.7
    lam_out = agent.algorithm.lam_out
    lam_out.load_state_dict({"value": 0.4, "opt": lam_out.opt.state_dict()})
    ppo, fpo = agent.cfg.ppo, agent.cfg.fpo
    ro = _Rollout(4, linear=True)
    pure = core.released_epoch_update(ro.r, ro.cost, ro.terminated, ro.truncated, ro.v, ro.v_next, ro.f,
                                      ro.f_next, ro.rc, ro.rc_next, ro.ratio, gamma=ppo.gamma,
                                      gamma_c=ppo.cost_gamma, lam=ppo.lam, lam_c=ppo.lam_c, eps=fpo.eps,
                                      beta=0.7, lam_out=lam_out.value, clip=ppo.clip)
    a = agent.epoch_batch(ro)
    for name, got in (("adv_r", a.adv_r), ("adv_f", a.adv_f), ("adv_rc", a.adv_rec), ("f_stored", a.f),
                      ("rc_stored", a.rec), ("adv_r_std", a.adv_r_n), ("adv_f_std", a.adv_f_n),
                      ("adv_rc_std", a.adv_rec_n), ("target_f", a.f_weight), ("target_v", a.v + a.adv_r),
                      ("target_rc", core.feasibility_target(a.rec, a.adv_rec))):
        _close(got, getattr(pure, name))
    np.testing.assert_array_equal(a.feasible, pure.feasible.reshape(-1))
    np.testing.assert_array_equal(a.violating, pure.violating.reshape(-1))
    _close(agent.policy_advantage(a, np.arange(a.adv_r.size)), pure.adv_mixed)
    j_beta, j_lam = core.released_multiplier_terms(a.f, a.adv_f, ro.ratio.reshape(-1), a.feasible,
                                                   ppo.cost_gamma, fpo.eps)  # as Agent.update calls it
    assert abs(j_beta - pure.beta_objective) <= ATOL and abs(j_lam - pure.lam_out_objective) <= ATOL
    assert pure.lam_out_objective > 0 and pure.feasible.any() and pure.violating.any()

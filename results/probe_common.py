"""What the probe scripts under results/ share: a run's saved config, its trained agent, one fresh epoch.

Imported by ``results/variants_1M/probe_region.py``, ``results/full_budget/probe_violation_runs.py``,
``results/full_budget/probe_episodes.py`` and ``results/full_budget/probe_snapshots.py`` (each puts
``results/`` on ``sys.path``); also the correlation and the Monte-Carlo "violation ahead" indicator
that ``probe_region.py`` and ``probe_snapshots.py`` judge the critic by. It uses only
the package API of the commit the runs were trained at (``52b0121`` for ``results/full_budget``), so
the probes run under that commit's code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.checkpoint import load_checkpoint
from fpo_ref.deep.config import config_from_dict, resolve
from fpo_ref.deep.rollout import collect
from fpo_ref.deep.train import load_agent_state, make_vector_env

FRESH_SEED0 = 1000  # reset seeds of the probe epoch: 1000, 1001, ... (no training epoch used them)


def run_config(run: Path) -> Any:
    """The resolved config of the run folder ``run`` (its ``config.json``)."""
    saved = json.loads((run / "config.json").read_text(encoding="utf-8"))
    return resolve(config_from_dict(saved, saved=True))


def trained_agent(run: Path, cfg: Any, obs_dim: int, act_dim: int) -> tuple[Agent, dict]:
    """The agent of ``run``'s last checkpoint (networks, normaliser, ``beta``, ``lam_out``, multiplier:
    as training resumes), and the checkpoint."""
    agent = Agent(obs_dim, act_dim, cfg, torch.Generator().manual_seed(0))
    ckpt = load_checkpoint(run)
    load_agent_state(agent, ckpt["agent"])
    return agent, ckpt


def fresh_epoch(run: Path) -> tuple[Any, Agent, Any, Any]:
    """``(cfg, agent, rollout, stats)``: one epoch of the trained agent (Table 1's envs x steps) from
    resets seeded ``FRESH_SEED0 + i``, actions drawn from a generator seeded ``FRESH_SEED0``."""
    cfg = run_config(run)
    envs = make_vector_env(cfg.run.env, cfg.run.num_envs)
    agent, _ = trained_agent(run, cfg, envs.single_observation_space.shape[0],
                             envs.single_action_space.shape[0])
    horizon = cfg.run.steps_per_epoch // cfg.run.num_envs
    ro, stats = collect(envs, agent, horizon, list(range(FRESH_SEED0, FRESH_SEED0 + cfg.run.num_envs)),
                        torch.Generator().manual_seed(FRESH_SEED0))
    envs.close()
    return cfg, agent, ro, stats


def corr(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of ``a`` and ``b``; NaN when either is constant."""
    return float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else float("nan")


def violation_ahead(cost: np.ndarray, done: np.ndarray, gamma_c: float) -> np.ndarray:
    """The Monte-Carlo stand-in for the CDF on a time-major epoch ``(T, n_envs)``:
    ``y_t = max(c_t, gamma_c y_{t+1})`` within the episode (``y`` restarts after ``done``, and is 0
    past the epoch's last step), with ``c_t = 1`` where ``cost > 0``: the discounted indicator of a
    violation at or after step ``t``."""
    c = (cost > 0).astype(np.float64)
    y = np.zeros_like(c)
    for t in range(c.shape[0] - 1, -1, -1):
        nxt = np.zeros(c.shape[1]) if t + 1 == c.shape[0] else np.where(done[t], 0.0, y[t + 1])
        y[t] = np.maximum(c[t], gamma_c * nxt)
    return y

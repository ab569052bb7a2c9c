"""The rollout's bookkeeping at episode ends, checked against what each environment really returned.

A wrapper records every observation, cost and flag that each sub-environment's ``step`` returns,
before the vector env's same-step autoreset replaces the observation by the reset one. With
observation normalisation off, the critics' values at those recorded observations are the
independent reference for the rollout's ``v_next`` / ``f_next``.
"""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.config import Config, resolve
from fpo_ref.deep.envs import make_env
from fpo_ref.deep.rollout import collect, step_costs

#: float32 network outputs compared after a float64 round trip: exact up to the cast.
VALUE_ATOL = 1e-6


class _Recorder(gym.Wrapper):
    def __init__(self, env):
        super().__init__(env)
        self.steps: list[tuple[np.ndarray, float, bool, bool]] = []

    def step(self, action):
        obs, r, term, trunc, info = self.env.step(action)
        self.steps.append((np.array(obs), float(info["cost"]), bool(term), bool(trunc)))
        return obs, r, term, trunc, info


def _vector_env(n: int, limit: int):
    recorders = []

    def make():
        rec = _Recorder(make_env("SafetyHopperVelocity-v1", max_episode_steps=limit))
        recorders.append(rec)
        return rec

    envs = gym.vector.SyncVectorEnv([make for _ in range(n)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
    return envs, recorders


def test_collect_bootstraps_from_the_final_observation_and_keeps_the_final_cost():
    envs, recorders = _vector_env(n=3, limit=5)
    base = resolve(Config())
    cfg = dataclasses.replace(base, ppo=dataclasses.replace(base.ppo, obs_normalize=False))
    gen = torch.Generator().manual_seed(0)
    agent = Agent(envs.single_observation_space.shape[0], envs.single_action_space.shape[0], cfg, gen)
    horizon = 13
    ro, stats = collect(envs, agent, horizon, seeds=[1, 2, 3], generator=gen)
    envs.close()

    n_done = 0
    for i, rec in enumerate(recorders):
        assert len(rec.steps) == horizon
        for t, (obs_next, cost, term, trunc) in enumerate(rec.steps):
            assert ro.cost[t, i] == cost  # also on the step that ended the episode (final_info)
            assert (ro.terminated[t, i], ro.truncated[t, i]) == (term, trunc)
            with torch.no_grad():
                v_ref = float(agent.v(torch.as_tensor(obs_next, dtype=torch.float32)))
                f_ref = float(agent.feasibility_critic(torch.as_tensor(obs_next, dtype=torch.float32)))
            # V(x_{t+1}) of the state the step really reached, also when the env was reset.
            assert abs(ro.v_next[t, i] - v_ref) <= VALUE_ATOL
            assert abs(ro.f_next[t, i] - f_ref) <= VALUE_ATOL
            if term or trunc:
                n_done += 1
                if t + 1 < horizon:  # the next row starts the new episode from the reset state
                    assert abs(ro.v[t + 1, i] - v_ref) > VALUE_ATOL
            elif t + 1 < horizon:
                assert ro.v[t + 1, i] == ro.v_next[t, i]
    assert n_done >= 6  # 5-step limit: every env ended at least twice in 13 steps
    assert len(stats.returns) == n_done
    assert all(length <= 5 for length in stats.lengths)


def test_step_costs_merges_final_info():
    done = np.array([False, True, False])
    info = {"cost": np.array([1.0, 0.0, 0.0]), "_cost": np.array([True, False, True]),
            "final_info": {"cost": np.array([0.0, 1.0, 0.0]), "_cost": np.array([False, True, False])}}
    np.testing.assert_array_equal(step_costs(info, done, 3), [1.0, 1.0, 0.0])
    with pytest.raises(KeyError, match="final step"):
        step_costs({"cost": np.zeros(3)}, done, 3)


def test_collect_refuses_a_non_finite_action():
    envs, _ = _vector_env(n=2, limit=5)
    gen = torch.Generator().manual_seed(0)
    agent = Agent(envs.single_observation_space.shape[0], envs.single_action_space.shape[0],
                  resolve(Config()), gen)
    with torch.no_grad():
        agent.actor.log_std.fill_(float("nan"))  # a diverged actor
    with pytest.raises(FloatingPointError, match="not finite at step 0"):
        collect(envs, agent, 3, seeds=[1, 2], generator=gen)
    envs.close()

"""Feasible-region plots (Figure 3): F_phi on a grid of positions, checked by an independent forward pass."""

from __future__ import annotations

import json
import math

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces

from fpo_ref.deep import feasible_region as fr
from fpo_ref.deep import train as train_mod
from fpo_ref.deep.agent import Agent
from fpo_ref.deep.checkpoint import list_snapshots, load_checkpoint, load_snapshot, save_snapshot
from fpo_ref.deep.config import Config, PPOConfig, RunConfig, apply_conventions, apply_variant, config_to_dict

#: F_phi is a float32 network; the reference forward pass is float64 numpy.
F32_TOL = 1e-5
FAKE_ID = "FakeNavigation-v0"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
TINY = ["--num-envs", "2", "--steps-per-epoch", "200", "--batch-size", "100", "--update-iters", "1",
        "--progress", "false"]


class FakeNavigation(gymnasium.Env):
    """The navigation plotting interface on a 5-d observation ``(x, y, cos h, sin h, hazard distance)``."""

    observation_space = spaces.Box(-np.inf, np.inf, (5,), np.float64)
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float64)
    placement_extents = (-1.5, -1.0, 1.5, 2.0)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.hazards = self.np_random.uniform(-1.0, 1.0, (2, 2))
        return self.observation_at((0.0, 0.0)), {}

    def observation_at(self, xy, heading=0.0):
        x, y = xy
        dist = float(np.min(np.hypot(self.hazards[:, 0] - x, self.hazards[:, 1] - y)))
        return np.array([x, y, math.cos(heading), math.sin(heading), dist])

    def layout(self):
        items = [{"group": "hazards", "xy": tuple(h), "size": 0.2, "shape": "circle", "constrained": True}
                 for h in self.hazards]
        items.append({"group": "vases", "xy": (0.5, 1.5), "size": 0.1, "shape": "box", "constrained": False,
                      "yaw": 0.3})
        items.append({"group": "walls", "xy": (1.2, 0.0), "size": 0.05, "shape": "line", "constrained": True,
                      "end_points": ((1.2, -1.0), (1.2, 1.0))})
        items.append({"group": "goal", "xy": (-1.0, 1.5), "size": 0.3, "shape": "circle",
                      "constrained": False})
        return items


def _cfg(run_dir, algo="fpo", env=FAKE_ID) -> Config:
    cfg = Config(run=RunConfig(env=env, algo=algo, run_dir=str(run_dir)),
                 ppo=PPOConfig(actor_lr=1e-4, entropy_coef=0.0, batch_size=100))
    return apply_conventions(apply_variant(cfg))


def _agent(cfg: Config, seed: int, obs_dim: int = 5) -> Agent:
    agent = Agent(obs_dim, 2, cfg, torch.Generator().manual_seed(seed))
    data = torch.as_tensor(np.random.default_rng(seed).normal(0.5, 2.0, (64, obs_dim)))
    agent.norm.update(data)  # non-trivial statistics
    return agent


@pytest.fixture
def fake_run(tmp_path):
    """An FPO run folder with snapshots after 1 and 5 epochs and a checkpoint (three distinct critics)."""
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    cfg = _cfg(run_dir)
    (run_dir / "config.json").write_text(json.dumps(config_to_dict(cfg)))
    agents = {}
    for k, seed in ((1, 11), (5, 12)):
        agents[str(k)] = a = _agent(cfg, seed)
        save_snapshot(run_dir, k, {"epoch": k - 1, "env_steps": 1000 * k,
                                   "f": a.feasibility_critic.state_dict(),
                                   "norm": a.norm.state_dict()})
    agents["last"] = a = _agent(cfg, 13)
    torch.save({"epoch": 9, "env_steps": 10_000, "agent": {"model": a.state_dict()}},
               run_dir / "checkpoint.pt")
    return run_dir, agents


def _reference_f(agent: Agent, raw: np.ndarray) -> np.ndarray:
    """RunningNorm then the tanh MLP then the sigmoid, in float64 numpy from the state dicts."""
    norm = {k: v.numpy() for k, v in agent.norm.state_dict().items()}
    x = np.clip((raw - norm["mean"]) / np.sqrt(norm["var"] + 1e-8), -10.0, 10.0)
    sd = {k: v.double().numpy() for k, v in agent.feasibility_critic.state_dict().items()}
    layers = sorted({int(k.split(".")[1]) for k in sd})
    for i, layer in enumerate(layers):
        x = x @ sd[f"net.{layer}.weight"].T + sd[f"net.{layer}.bias"]
        if i < len(layers) - 1:
            x = np.tanh(x)
    return 1.0 / (1.0 + np.exp(-x[:, 0]))


def test_f_phi_on_the_grid_matches_an_independent_forward_pass(fake_run, tmp_path):
    run_dir, agents = fake_run
    grid = 7
    region = fr.feasible_region(run_dir, ["1", "5", "last"], grid=grid, heading=0.4, seed=3,
                                make_env=lambda env_id: FakeNavigation())
    env = FakeNavigation()
    env.reset(seed=3)  # the same layout
    xs, ys = np.linspace(-1.5, 1.5, grid), np.linspace(-1.0, 2.0, grid)
    np.testing.assert_array_equal(region.xs, xs)
    np.testing.assert_array_equal(region.ys, ys)
    assert region.values.shape == (3, grid, grid) and region.env_steps == (1000, 5000, 10_000)
    for i, label in enumerate(("1", "5", "last")):
        for iy, y in enumerate(ys):
            raw = np.array([env.observation_at((x, y), 0.4) for x in xs])
            np.testing.assert_allclose(region.values[i, iy], _reference_f(agents[label], raw), atol=F32_TOL)
    assert not np.allclose(region.values[0], region.values[1])  # distinct critics per epoch
    assert list(region.layout) == env.layout()
    np.testing.assert_array_equal(region.feasible_share(),
                                  [(region.values[i] <= 0.1).sum() / grid**2 for i in range(3)])
    out = tmp_path / "fr.png"
    fr.plot_feasible_region(region, out)
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_default_epochs_are_the_snapshots_and_a_missing_one_is_named(fake_run):
    run_dir, _ = fake_run
    region = fr.feasible_region(run_dir, None, grid=3, make_env=lambda env_id: FakeNavigation())
    assert region.epochs == ("1", "5")
    with pytest.raises(FileNotFoundError, match=r"no snapshot after 2 epochs .* \(it has: 1, 5\)"):
        fr.feasible_region(run_dir, [2], grid=3, make_env=lambda env_id: FakeNavigation())
    with pytest.raises(ValueError, match="positive epoch count or 'last'"):
        fr.feasible_region(run_dir, ["first"], grid=3, make_env=lambda env_id: FakeNavigation())


def test_a_ppo_lag_run_is_refused(tmp_path, capsys):
    (tmp_path / "config.json").write_text(json.dumps(config_to_dict(_cfg(tmp_path, algo="ppo_lag"))))
    assert fr.main([str(tmp_path)]) == 2
    assert "is a ppo_lag run; only FPO learns a feasibility function" in capsys.readouterr().err


def test_train_keeps_snapshots_and_a_velocity_run_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    run_dir = tmp_path / "hop"
    assert train_mod.main([*TINY, "--total-steps", "1200", "--run-dir", str(run_dir)]) == 0  # 6 epochs
    assert list_snapshots(run_dir) == [1, 2, 5, 6]  # 1, 2, 5, ... and the last
    last, ckpt = load_snapshot(run_dir, 6), load_checkpoint(run_dir)
    assert (last["epoch"], last["env_steps"]) == (5, 1200) and load_snapshot(run_dir, 2)["env_steps"] == 400
    for key, value in last["f"].items():
        assert torch.equal(value, ckpt["agent"]["model"][f"feasibility_critic.{key}"])
    for key, value in last["norm"].items():
        assert torch.equal(value, ckpt["agent"]["model"][f"norm.{key}"])
    assert fr.main([str(run_dir)]) == 2
    assert "SafetyHopperVelocity-v1 is not a navigation task" in capsys.readouterr().err


def test_smoke_on_the_real_point_goal_task(tmp_path):
    from fpo_ref.deep.envs import known_env_ids, make_env

    env_id = "SafetyPointGoal1-v0"
    if env_id not in known_env_ids():
        pytest.skip(f"{env_id} is not registered in this version of fpo_ref.deep.envs")
    env = make_env(env_id)
    obs_dim = env.observation_space.shape[0]
    env.close()
    cfg = _cfg(tmp_path, env=env_id)
    (tmp_path / "config.json").write_text(json.dumps(config_to_dict(cfg)))
    agent = _agent(cfg, 0, obs_dim)
    save_snapshot(tmp_path, 1, {"epoch": 0, "env_steps": 20_000, "f": agent.feasibility_critic.state_dict(),
                                "norm": agent.norm.state_dict()})
    region = fr.feasible_region(tmp_path, grid=5)
    assert region.values.shape == (1, 5, 5) and np.all((region.values > 0) & (region.values < 1))
    assert any(item["group"] == "hazards" and item["constrained"] for item in region.layout)
    fr.plot_feasible_region(region, tmp_path / "fr.png")

"""``--vector-env`` and ``make_vec_env``'s native mode: the choice of vector env changes no float.

The native envs are checked against Gymnasium's path step by step in ``test_vector_velocity.py`` and
``test_vector_navigation.py``; here the whole training loop is: a short run through each vector env
writes the same progress.csv (timing columns aside) and the same checkpoint tensors.
"""

from __future__ import annotations

import csv

import gymnasium
import numpy as np
import pytest
import torch

from fpo_ref.deep import envs
from fpo_ref.deep.config import Config, ConfigError, RunConfig, resolve
from fpo_ref.deep.envs.vector import make_native_vec_env, make_training_vec_env
from fpo_ref.deep.train import main

#: Two epochs of 2 envs x 60 steps: Hopper's episodes end by falls inside the epoch (asserted below),
#: every running episode by the epoch's cut.
TINY = ["--num-envs", "2", "--steps-per-epoch", "120", "--total-steps", "240", "--batch-size", "60",
        "--update-iters", "2", "--progress", "false"]
TIMING = {"time", "sps"}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def _rows(run_dir) -> list[dict[str, str]]:
    with open(run_dir / "progress.csv", newline="", encoding="utf-8") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


@pytest.mark.parametrize("env_id,algo", [("SafetyHopperVelocity-v1", "fpo"),
                                         ("SafetyPointGoal1-v0", "ppo_lag")])
def test_training_through_either_vector_env_gives_the_same_run(tmp_path, env_id, algo):
    runs = {}
    for kind in ("native", "gymnasium"):
        run_dir = tmp_path / kind
        assert main(["--env", env_id, "--algo", algo, "--vector-env", kind, "--run-dir", str(run_dir),
                     *TINY]) == 0
        runs[kind] = run_dir
    rows = _rows(runs["native"])
    assert rows == _rows(runs["gymnasium"])
    if env_id.startswith("SafetyHopper"):
        assert float(rows[0]["ep_length"]) < 60  # finished episodes inside the epoch: falls
    a, b = (torch.load(runs[k] / "checkpoint.pt", weights_only=False)["agent"]["model"] for k in runs)
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_vector_env_flag_is_validated():
    with pytest.raises(ConfigError, match="--vector-env must be one of native, gymnasium"):
        resolve(Config(run=RunConfig(vector_env="subproc")))
    assert resolve(Config()).run.vector_env == "native"


def test_make_training_vec_env_kinds():
    native = make_training_vec_env("SafetyHopperVelocity-v1", 2)
    gym_path = make_training_vec_env("SafetyHopperVelocity-v1", 2, "gymnasium")
    assert isinstance(gym_path, gymnasium.vector.SyncVectorEnv)
    assert not isinstance(native, gymnasium.vector.SyncVectorEnv)
    assert native.metadata["autoreset_mode"] == gym_path.metadata["autoreset_mode"] \
        == gymnasium.vector.AutoresetMode.SAME_STEP
    native.close()
    gym_path.close()
    with pytest.raises(ValueError, match="vector env kind must be one of native, gymnasium"):
        make_training_vec_env("SafetyHopperVelocity-v1", 2, "async")
    with pytest.raises(envs.UnknownEnvError):
        make_native_vec_env("SafetyRocketVelocity-v1", 2)


def test_make_vec_env_native_is_the_default_and_refuses_what_it_cannot_do():
    vec = envs.make_vec_env("SafetySwimmerVelocity-v1", 2, max_episode_steps=2)
    assert not isinstance(vec, gymnasium.vector.SyncVectorEnv)
    vec.reset(seed=[0, 1])
    zero = np.zeros((2, *vec.single_action_space.shape))
    vec.step(zero)
    _, _, _, truncated, infos = vec.step(zero)
    assert truncated.all() and infos["final_info"]["_cost"].all()
    vec.close()
    with pytest.raises(ValueError, match="takes only max_episode_steps"):
        envs.make_vec_env("SafetySwimmerVelocity-v1", 2, render_mode="rgb_array")
    with pytest.raises(ValueError, match="autoresets on the same step"):
        envs.make_vec_env("SafetySwimmerVelocity-v1", 2,
                          vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.NEXT_STEP})
    sync = envs.make_vec_env("SafetySwimmerVelocity-v1", 2, vectorization_mode="sync")
    assert isinstance(sync, gymnasium.vector.SyncVectorEnv)
    sync.close()

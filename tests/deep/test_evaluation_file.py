"""``evaluate --write`` (the run folder's evaluation.json) and the refusal of evaluation seeds that
a training epoch of the run also resets with."""

from __future__ import annotations

import json

import pytest

from fpo_ref.deep.config import Config, RunConfig, resolve
from fpo_ref.deep.evaluate import EVALUATION_FILE, evaluate, training_seed_overlap
from fpo_ref.deep.evaluate import main as evaluate_main
from fpo_ref.deep.train import _epoch_seeds, main

from .test_train import TINY


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


@pytest.mark.parametrize(("seed", "total", "per_epoch", "envs"), [(0, 600, 200, 2), (1, 10_000, 1000, 5),
                                                                 (3, 1001, 100, 4)])
def test_training_seed_overlap_is_the_brute_force_intersection(seed, total, per_epoch, envs):
    run = RunConfig(seed=seed, total_steps=total, steps_per_epoch=per_epoch, num_envs=envs)
    cfg = resolve(Config(run=run))
    epochs = -(-cfg.run.total_steps // per_epoch)
    used = {s for e in range(epochs) for s in _epoch_seeds(seed, e, envs)}
    first = min(used)
    for start in (first - 7, first - 1, first, first + 3, max(used) - 2, max(used) + 1, 12345):
        assert training_seed_overlap(cfg, start, 10) == sorted(used & set(range(start, start + 10))), start


def test_evaluate_refuses_training_seeds_and_writes_its_result(tmp_path, capsys):
    run = tmp_path / "r"
    assert main([*TINY, "--run-dir", str(run)]) == 0  # seed 0: 3 epochs x 2 envs reset with seeds 0..5
    before = sorted(p.name for p in run.iterdir())
    capsys.readouterr()
    assert evaluate_main([str(run), "--episodes", "2", "--seed", "4", "--write"]) == 2
    err = capsys.readouterr().err
    assert "--seed 4: evaluation resets 4..5 are also resets of the run's training epochs" in err
    assert sorted(p.name for p in run.iterdir()) == before  # nothing written
    assert evaluate_main([str(run), "--episodes", "2", "--seed", "6", "--write"]) == 0
    data = json.loads((run / EVALUATION_FILE).read_text())
    assert data["episodes"] == 2 and data["seed"] == 6 and data["checkpoint_epoch"] == 2
    assert set(data["code"]) >= {"commit", "torch", "cpu"}
    again = evaluate(run, 2, 6)  # the same episodes again: the same numbers
    for mode in ("deterministic", "stochastic"):
        assert data[mode] == again[mode]

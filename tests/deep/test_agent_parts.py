"""The agent as parts: the draw order every algorithm keeps, the resolved config it requires, the
state layouts it reads, and an update path without configuration branches."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.checkpoint import upgrade_agent_state
from fpo_ref.deep.config import Config, build_parser, config_from_args, resolve

ROOT = Path(__file__).resolve().parents[2]


def _cfg(*argv: str) -> Config:
    return resolve(config_from_args(build_parser().parse_args(list(argv))))


@pytest.mark.parametrize("bias_init", ["zeros", "uniform"])
def test_every_algorithm_draws_the_same_initial_parameters(bias_init):
    """The actor and V_omega start alike under every algorithm, and the generator is left in the same
    state: PPO draws a second critic (and its biases) where PPO-Lag and FPO draw theirs, and discards it,
    so the rollout's action noise that follows is the same draw for all three."""
    conventions = ["--bias-init", bias_init, "--init-log-std", "-0.5", "--entropy-reduce", "sum",
                   "--obs-norm", "ours"]
    states, generators = [], []
    for algo in ("fpo", "ppo", "ppo_lag"):
        extra = [] if algo == "fpo" else ["--baseline-conventions", "ours"]
        gen = torch.Generator().manual_seed(3)
        agent = Agent(5, 2, _cfg("--algo", algo, *extra, *conventions), gen)
        states.append({k: v for k, v in agent.state_dict().items() if k.startswith(("actor.", "v."))})
        generators.append(gen.get_state())
    for state, gen in zip(states[1:], generators[1:], strict=True):
        assert state.keys() == states[0].keys()
        assert all(torch.equal(state[k], states[0][k]) for k in state)
        assert torch.equal(gen, generators[0])
    # The second critic PPO-Lag keeps is the one PPO drew (the same draws, FPO's sigmoid aside).
    ppo_lag = Agent(5, 2, _cfg("--algo", "ppo_lag", "--baseline-conventions", "ours", *conventions),
                    torch.Generator().manual_seed(3))
    fpo = Agent(5, 2, _cfg("--algo", "fpo", *conventions), torch.Generator().manual_seed(3))
    for a, b in zip(ppo_lag.cost_critic.state_dict().values(), fpo.feasibility_critic.state_dict().values(),
                    strict=True):
        assert torch.equal(a, b)
    assert not hasattr(Agent(5, 2, _cfg("--algo", "ppo"), torch.Generator()), "cost_critic")


def test_the_agent_takes_a_resolved_config():
    with pytest.raises(ValueError, match=r"cfg must be resolved .*fpo\.f_output"):
        Agent(3, 1, Config(), torch.Generator())
    with pytest.raises(TypeError, match=r"cfg must be a fpo_ref\.deep\.config\.Config"):
        Agent(3, 1, {"run": {}}, torch.Generator())


def test_upgrade_agent_state_names_a_bad_state():
    cfg = _cfg()
    with pytest.raises(ValueError, match="state must be an agent's state"):
        upgrade_agent_state({"opt_actor": {}}, cfg)
    with pytest.raises(ValueError, match="state has format 7"):
        upgrade_agent_state({"format": 7, "model": {}}, cfg)
    current = Agent(3, 1, cfg, torch.Generator()).full_state()
    assert upgrade_agent_state(current, cfg) == (current, [])


def _conditionals(node: ast.AST) -> list[ast.expr]:
    return [x.test for x in ast.walk(node) if isinstance(x, ast.If | ast.IfExp)]


def _reads_config(test: ast.expr) -> bool:
    names = {x.id for x in ast.walk(test) if isinstance(x, ast.Name)}
    attributes = {x.attr for x in ast.walk(test) if isinstance(x, ast.Attribute)}
    return "cfg" in names or "cfg" in attributes


def test_the_update_path_has_no_configuration_branch():
    """From the epoch's batch to the end of the update, and in the algorithms' modules, no conditional
    reads the config: the switches are read by the parts' choose_* functions, once."""
    agent = ast.parse((ROOT / "fpo_ref/deep/agent.py").read_text(encoding="utf-8"))
    cls = next(n for n in agent.body if isinstance(n, ast.ClassDef) and n.name == "Agent")
    names = [n.name for n in cls.body if isinstance(n, ast.FunctionDef)]
    methods = [n for n in cls.body if isinstance(n, ast.FunctionDef)]
    path = methods[names.index("epoch_batch"):names.index("update") + 1]
    assert len(path) >= 4
    assert not [ast.unparse(t) for f in path for t in _conditionals(f) if _reads_config(t)]
    for name in ("ppo", "ppo_lag", "fpo"):
        module = ast.parse((ROOT / f"fpo_ref/deep/algorithms/{name}.py").read_text(encoding="utf-8"))
        assert _conditionals(module) == [], name

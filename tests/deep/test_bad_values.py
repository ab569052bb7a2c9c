"""Bad option values are refused before anything trains; step counts are read as users write them."""

from __future__ import annotations

import dataclasses

import pytest

from fpo_ref.deep.config import _GROUPS, MAY_BE_INFINITE, build_parser, parse_count
from fpo_ref.deep.train import main

#: Every float option of the config (``group.field``), from the dataclasses themselves.
FLOAT_FLAGS = sorted(f"--{f.name.replace('_', '-')}" for cls in _GROUPS.values()
                     for f in dataclasses.fields(cls) if "float" in str(f.type))
INFINITE_OK = {f"--{name.replace('_', '-')}" for _, name in MAY_BE_INFINITE}


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)


def test_the_float_options_are_found():
    expected = {"--actor-lr", "--beta-init", "--cost-limit", "--init-log-std", "--entropy-coef"}
    assert expected <= set(FLOAT_FLAGS)


@pytest.mark.parametrize("flag", FLOAT_FLAGS)
@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_non_finite_values_are_refused_up_front(tmp_path, capsys, flag, value):
    if value == "inf" and flag in INFINITE_OK:
        pytest.skip(f"{flag} inf means 'never' and is allowed")
    run = tmp_path / "run"
    algo = ["--algo", "ppo_lag"] if flag in ("--cost-limit", "--lagrange-init", "--lagrange-lr") else []
    code = main(["--run-dir", str(run), "--total-steps", "40", "--steps-per-epoch", "40", "--num-envs", "2",
                 "--progress", "false", *algo, f"{flag}={value}"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: ") and flag in err and "Traceback" not in err
    assert not run.exists()


@pytest.mark.parametrize("text,value", [("10000000", 10_000_000), ("10_000_000", 10_000_000),
                                        ("1e7", 10_000_000), ("10M", 10_000_000), ("20k", 20_000),
                                        ("1.5e3", 1500), ("2.5K", 2500)])
def test_step_counts_accept_the_ways_users_write_them(text, value):
    assert parse_count(text) == value
    args = build_parser().parse_args(["--total-steps", text])
    assert vars(args)["run.total_steps"] == value


@pytest.mark.parametrize("text", ["1.5", "1e-3", "ten", "", "1MM", "nan", "inf"])
def test_counts_that_are_not_whole_numbers_are_refused(text, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["--total-steps", text])
    assert exc.value.code == 2
    assert "--total-steps" in capsys.readouterr().err

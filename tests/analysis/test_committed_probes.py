"""The committed probe outputs (results/full_budget, the ablation) are what
``python -m fpo_ref.analysis probe`` prints.

Each file lists its commands as ``# python -m fpo_ref.analysis probe ...`` lines, each followed by
its output. The probes roll out fresh episodes from the committed checkpoints; MuJoCo and torch give
the same bits on the same CPU model and thread count, which the files name (a 2-core AMD EPYC, one
torch thread). On another CPU the episodes may part after enough steps, so these are slow tests for
the machine the outputs name; the CLI's arithmetic is tested on hand-made data in test_probes.py and
test_progress.py.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import re
import shlex
from pathlib import Path

import pytest

from fpo_ref.analysis.__main__ import main as cli

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted([*(ROOT / "results" / "full_budget").glob("probe_*.txt"),
                *(ROOT / "results" / "ablation_pointcircle1_6M").glob("probe_*.txt")])
_COMMAND = "# python -m fpo_ref.analysis "


def _expand(word: str) -> list[str]:
    """Bash brace expansion of one word (``a{1,0}b`` -> ``a1b``, ``a0b``)."""
    parts = re.split(r"\{([^{}]*)\}", word)
    options = [[p] if i % 2 == 0 else p.split(",") for i, p in enumerate(parts)]
    return ["".join(c) for c in itertools.product(*options)]


def _commands(text: str) -> list[tuple[list[str], list[str]]]:
    """``(argv, expected output lines)`` per command line of a probe file."""
    out: list[tuple[list[str], list[str]]] = []
    for line in text.splitlines():
        if line.startswith(_COMMAND):
            argv = [w for word in shlex.split(line.removeprefix(_COMMAND)) for w in _expand(word)]
            out.append((argv, []))
        elif not line.startswith("#") and out:
            out[-1][1].append(line)
    return out


def test_every_probe_file_names_its_commands():
    assert FILES
    for path in FILES:
        commands = _commands(path.read_text(encoding="utf-8"))
        assert commands and all(argv[0] == "probe" and expected for argv, expected in commands), path.name


@pytest.mark.slow
@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_a_committed_probe_output_is_what_the_command_prints(path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the files name the runs by repository paths
    for argv, expected in _commands(path.read_text(encoding="utf-8")):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert cli(argv) == 0
        assert buf.getvalue().splitlines() == expected, " ".join(argv)

"""``python -m fpo_ref.deep.train --help``: plain metavars, every default shown, the task ids listed.

The help is parsed as a user reads it (one line per option, unwrapped) and compared with the config
dataclasses' fields and defaults, which the test formats itself.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from fpo_ref.deep.config import Config, build_parser
from fpo_ref.deep.envs import known_env_ids

ROOT = Path(__file__).resolve().parents[2]
#: Metavars a user can read without knowing the config's layout.
PLAIN_METAVAR = re.compile(r"^(N|X|BOOL|DIR|[A-Z][A-Z0-9_]*)$")
#: What the help says for a field whose default is None: the rule that resolves it.
RESOLVED = ("per task, Table 1", "per --variant", "per --baseline-conventions", "per --algo and --variant",
            "runs/<env>/<algo>-seed<seed>")


@pytest.fixture(scope="module")
def options() -> dict[str, tuple[str, str]]:
    """``--flag -> (metavar, help)`` from the help text printed 1000 columns wide (no help wrapped;
    an option too long for the help column has its help on the next line)."""
    import os

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = "1000"
    try:
        text = build_parser().format_help()
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    found: dict[str, list[str]] = {}
    current = None
    for line in text.splitlines():
        m = re.match(r"^  (--[a-z0-9-]+)(?: ([^ ]+(?: \[[^]]+\])?))?(?:  +(.*))?$", line)
        if m:  # "  --flag METAVAR  help", or "  --flag METAVAR" with the help on the next line
            current = m[1]
            found[current] = [m[2] or "", m[3] or ""]
        elif current is not None and line.startswith("    "):
            found[current][1] = (found[current][1] + " " + line.strip()).strip()
        else:
            current = None
    return {flag: (metavar, help_) for flag, (metavar, help_) in found.items()}


def _fields():
    cfg = Config()
    for group in dataclasses.fields(cfg):
        for f in dataclasses.fields(getattr(cfg, group.name)):
            yield "--" + f.name.replace("_", "-"), f


def _shown(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value)
    return str(value)


def test_every_field_has_a_plain_metavar(options):
    for flag, _ in _fields():
        assert flag in options, flag
        metavar = options[flag][0].split()[0]
        assert PLAIN_METAVAR.match(metavar) and "." not in metavar, (flag, metavar)
    assert options["--env"][0] == "ENV" and options["--seed"][0] == "N" and options["--eps"][0] == "X"
    assert options["--hidden-sizes"][0] == "N [N ...]" and options["--resume"][0] == "DIR"


def test_every_default_is_shown(options):
    for flag, f in _fields():
        text = options[flag][1]
        if f.default is None:
            assert any(rule in text for rule in RESOLVED), (flag, text)
        else:
            assert text.endswith(f"(default: {_shown(f.default)})") or \
                f"(default: {_shown(f.default)});" in text, (flag, text)
    assert "(default: per task, Table 1)" in options["--actor-lr"][1]
    assert "(default: per --variant)" in options["--f-output"][1]
    assert options["--total-steps"][1].endswith("(default: 10000000)")


def test_env_lists_every_task_id(options):
    text = options["--env"][1]
    listed = text.split("one of: ", 1)[1].split(", ")
    assert listed == list(known_env_ids())
    assert "SafetyPointGoal1-v0" in listed and "SafetyHopperVelocity-v1" in listed


def test_help_names_only_files_inside_the_repository(options):
    """Every path the help names lies in one of the repository's own folders (docs/, fpo_ref/, ...),
    not in a folder beside the checkout."""
    text = " ".join(h for _, h in options.values())
    paths = re.findall(r"[A-Za-z_.][\w.-]*/[\w./-]*\.(?:md|py|yaml|csv|json)\b", text)
    assert "docs/algorithm.md" in paths
    for path in paths:
        top = path.split("/", 1)[0]
        assert top not in ("..", "shared") and (ROOT / top).is_dir(), path

"""Atomic checkpoints: write to a temporary file, fsync, rename over the old one.

A checkpoint holds everything needed to continue a run bit-for-bit at an epoch boundary: the
networks, optimisers, observation normaliser, ``β`` and the Lagrange multiplier (inside the agent's
state), the torch and numpy generator states, and the epoch and step counters. Only the latest
checkpoint is kept.

Snapshots keep the feasibility critic ``F_phi`` and the observation normaliser of chosen epochs, for
plots of the learned feasible region over training (Figure 3): ``snapshots/epoch-<K>.pt`` after
``K`` epochs, for ``K`` in 1, 2, 5, 10, 20, 50, 100, ... (:func:`is_snapshot_epoch`) and after the
last epoch.

Reading a run folder goes through :func:`load_checkpoint`, :func:`load_snapshot` and
:func:`read_config_json`: a file that exists but cannot be read (truncated, not what its name says)
is an :class:`UnreadableRunFile` whose message names the file, so that every command that reads run
folders answers a damaged one with one line. ``.pt`` files are read with ``torch.load(...,
weights_only=True)``, torch's restricted unpickler, which builds tensors, dicts, lists, tuples,
strings and numbers and refuses every other class: a checkpoint holds nothing else (the numpy
generator's state, ``bit_generator.state``, is a dict of Python ints and strings), so no class is
allow-listed (:data:`SAFE_GLOBALS`), and a file that would need one is refused, not executed.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from fpo_ref.deep.config import Config, config_from_dict

__all__ = [
    "CHECKPOINT_NAME",
    "CONFIG_NAME",
    "SAFE_GLOBALS",
    "SNAPSHOT_DIR",
    "UnreadableRunFile",
    "atomic_write_bytes",
    "is_snapshot_epoch",
    "list_snapshots",
    "load_checkpoint",
    "load_snapshot",
    "read_config",
    "read_config_json",
    "save_checkpoint",
    "save_snapshot",
    "upgrade_agent_state",
]

CHECKPOINT_NAME = "checkpoint.pt"
CONFIG_NAME = "config.json"
SNAPSHOT_DIR = "snapshots"
#: The layout of the agent's state that :func:`upgrade_agent_state` produces (``Agent.full_state``).
AGENT_STATE_FORMAT = 2
#: Classes that checkpoints and snapshots may hold beyond what ``torch.load(weights_only=True)``
#: builds by itself. None: every state saved here is tensors, containers, strings and numbers (a
#: test loads every ``.pt`` file under ``results/`` with this loader).
SAFE_GLOBALS: tuple[type, ...] = ()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never a mix.

    The file gets the mode an ordinary ``open(path, "w")`` would give it (``0o666`` less the umask),
    not ``mkstemp``'s private ``0o600``, so that run folders are readable as the user's umask allows.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save_checkpoint(run_dir: Path, state: dict[str, Any]) -> Path:
    import io

    buf = io.BytesIO()
    torch.save(state, buf)
    path = Path(run_dir) / CHECKPOINT_NAME
    atomic_write_bytes(path, buf.getvalue())
    return path


class UnreadableRunFile(ValueError):
    """A run folder's file exists but cannot be read (truncated, not what its name says)."""


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _load_pt(path: Path, what: str) -> Any:
    """``torch.load`` of ``path`` with the restricted unpickler; ``UnreadableRunFile`` naming it."""
    try:
        with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises RuntimeError, EOFError, UnpicklingError, ... for a bad file
        raise UnreadableRunFile(f"{path} cannot be read as a {what} ({_first_line(exc)}); it is truncated "
                                f"or not a {what}") from None


def load_checkpoint(run_dir: Path) -> dict[str, Any]:
    """The checkpoint of ``run_dir``; ``UnreadableRunFile`` (a ``ValueError``) naming the file when it
    is truncated or not a checkpoint, ``FileNotFoundError`` when there is none."""
    path = Path(run_dir) / CHECKPOINT_NAME
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    state = _load_pt(path, "checkpoint")
    if not isinstance(state, dict) or "epoch" not in state or "agent" not in state:
        raise UnreadableRunFile(f"{path} is not a training checkpoint (no epoch counter or agent state)")
    return state


def read_config_json(run_dir: Path) -> dict[str, Any]:
    """The parsed ``config.json`` of ``run_dir``, a JSON object of objects (one per config group).

    ``UnreadableRunFile`` naming the file when it is not UTF-8 JSON (a truncated file) or not an
    object of objects, and when it is missing from a folder that has a checkpoint (the checkpoint
    cannot be used without the config it was trained with); ``FileNotFoundError`` when the folder has
    neither.
    """
    run_dir = Path(run_dir)
    path = run_dir / CONFIG_NAME
    if not path.is_file():
        if (run_dir / CHECKPOINT_NAME).exists():
            raise UnreadableRunFile(f"{run_dir} has a checkpoint but no {CONFIG_NAME}")
        raise FileNotFoundError(f"{run_dir} is not a run folder (no {CONFIG_NAME})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UnreadableRunFile(f"{path} is not valid JSON ({_first_line(exc)}); it is truncated or "
                                "not a run config") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()) \
            or not isinstance(data.get("run"), dict):
        raise UnreadableRunFile(f"{path} is not a run config (expected an object of option groups "
                                "with a 'run' group)")
    return data


def read_config(run_dir: Path) -> Config:
    """The recorded (unresolved) config of ``run_dir``: :func:`read_config_json` read with
    ``config_from_dict(..., saved=True)``; ``UnreadableRunFile`` naming the file when its options are
    not this version's (an unknown option, a value of the wrong kind)."""
    data = read_config_json(run_dir)
    try:
        return config_from_dict(data, saved=True)
    except (TypeError, ValueError) as exc:  # ConfigError is a ValueError
        raise UnreadableRunFile(f"{Path(run_dir) / CONFIG_NAME} is not a config of this version "
                                f"({_first_line(exc)})") from None


def is_snapshot_epoch(epochs_done: int) -> bool:
    """Whether a snapshot is kept after ``epochs_done`` epochs: 1, 2 and 5 times a power of ten.

    >>> [k for k in range(1, 600) if is_snapshot_epoch(k)]
    [1, 2, 5, 10, 20, 50, 100, 200, 500]
    """
    if epochs_done < 1:
        return False
    while epochs_done % 10 == 0:
        epochs_done //= 10
    return epochs_done in (1, 2, 5)


def _snapshot_path(run_dir: Path, epochs_done: int) -> Path:
    return Path(run_dir) / SNAPSHOT_DIR / f"epoch-{epochs_done:05d}.pt"


def save_snapshot(run_dir: Path, epochs_done: int, state: dict[str, Any]) -> Path:
    """Write ``state`` (e.g. ``F_phi`` and the normaliser) as the snapshot after ``epochs_done`` epochs."""
    import io

    path = _snapshot_path(run_dir, epochs_done)
    path.parent.mkdir(exist_ok=True)
    buf = io.BytesIO()
    torch.save(state, buf)
    atomic_write_bytes(path, buf.getvalue())
    return path


def list_snapshots(run_dir: Path) -> list[int]:
    """The epoch counts that ``run_dir`` has snapshots of, ascending."""
    folder = Path(run_dir) / SNAPSHOT_DIR
    if not folder.is_dir():
        return []
    return sorted(int(p.stem.removeprefix("epoch-")) for p in folder.glob("epoch-*.pt"))


def load_snapshot(run_dir: Path, epochs_done: int) -> dict[str, Any]:
    path = _snapshot_path(run_dir, epochs_done)
    if not path.exists():
        have = ", ".join(map(str, list_snapshots(run_dir))) or "none"
        raise FileNotFoundError(f"no snapshot after {epochs_done} epochs in {run_dir} (it has: {have})")
    state = _load_pt(path, "snapshot")
    if not isinstance(state, dict) or not {"f", "norm", "env_steps"} <= state.keys():
        raise UnreadableRunFile(f"{path} is not a snapshot (no f, norm or env_steps)")
    return state


def upgrade_agent_state(state: dict[str, Any], cfg: Config) -> tuple[dict[str, Any], list[str]]:
    """An agent's state (a checkpoint's ``"agent"`` entry) in the current layout, and what was dropped.

    A state of the current layout (``format`` 2) is returned as it is. The layout before the
    algorithms had parts (no ``format``) held the second critic as ``f`` for every algorithm, a
    recovery critic as ``rc``, and ``beta``, its Adam, the multiplier and its Adam and cost window for
    every algorithm; here ``f`` becomes ``feasibility_critic`` (FPO) or ``cost_critic`` (PPO-Lag),
    ``rc`` becomes ``recovery_critic``, the multiplier (PPO-Lag) and ``beta`` (FPO, with its Adam under
    ``--beta-optimizer adam``) move into entries of their own, and what ``cfg``'s algorithm does not
    have (PPO's ``f``, the unused scalars and optimisers) is dropped; its keys are returned, sorted.
    ``cfg`` is the run's resolved config.
    """
    if not isinstance(state, dict) or "model" not in state:
        raise ValueError("state must be an agent's state (a checkpoint's 'agent' entry), a dict with 'model'")
    layout = state.get("format")
    if layout == AGENT_STATE_FORMAT:
        return state, []
    if layout is not None:
        raise ValueError(f"state has format {layout!r}; this code reads format {AGENT_STATE_FORMAT} and "
                         "the earlier layout without one")
    algo, fpo = cfg.run.algo, cfg.fpo
    cdf = algo == "fpo" and fpo.feasibility == "cdf"
    second = {"fpo": "feasibility_critic", "ppo_lag": "cost_critic"}.get(algo)
    recovery = "recovery_critic" if cdf and fpo.recovery_critic else None
    renamed = {"f": second, "rc": recovery}
    model, dropped = {}, set()
    for key, value in state["model"].items():
        head, _, rest = key.partition(".")
        if key == "multiplier":
            (dropped.add("model/multiplier") if algo != "ppo_lag" else None)
        elif head in renamed:
            if renamed[head] is None:
                dropped.add(f"model/{head}.*")
            else:
                model[f"{renamed[head]}.{rest}"] = value
        else:
            model[key] = value
    new: dict[str, Any] = {"format": AGENT_STATE_FORMAT, "model": model, "opt_actor": state["opt_actor"],
                           "opt_v": state["opt_v"]}
    used = {"model", "opt_actor", "opt_v"}
    if second is not None:
        new[f"opt_{second}"] = state["opt_f"]
        used.add("opt_f")
    if recovery is not None:
        new["opt_recovery_critic"] = state["opt_rc"]
        used.add("opt_rc")
    if algo == "ppo_lag":
        new["multiplier"] = {"value": state["model"]["multiplier"], "opt": state["opt_multiplier"],
                             "cost_window": list(state.get("cost_window", []))}  # absent before the window
        used |= {"opt_multiplier", "cost_window"}
    if algo == "fpo":
        beta = {"value": float(state["beta"])}
        used.add("beta")
        if fpo.beta_optimizer == "adam":
            beta["opt"] = state["opt_beta"]
            used.add("opt_beta")
        new["beta"] = beta
        new["lam_out"] = state.get("lam_out") if cdf and fpo.lam_out else None
        used.add("lam_out")
    dropped |= {key for key, value in state.items() if key not in used and value not in (None, [])}
    return new, sorted(dropped)

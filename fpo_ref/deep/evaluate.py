"""Evaluate a trained run: ``python -m fpo_ref.deep.evaluate DIR --episodes N [--video]``.

Loads ``DIR/checkpoint.pt`` and its ``config.json``, runs ``N`` episodes with deterministic
actions (the Gaussian's mean) and ``N`` with stochastic ones (sampled), and prints the mean and
standard deviation of the episode return and cost for each. Observations are normalised with the
checkpoint's frozen statistics. A damaged run folder (a truncated ``checkpoint.pt`` or
``config.json``, a checkpoint without ``config.json``) is one line naming the file and exit code 2.

``--write`` also writes the result to ``DIR/evaluation.json`` (atomically: episodes, seed, the
checkpoint's epoch, the code that evaluated, and per mode the mean and std of return and cost),
which ``python -m fpo_ref.deep.report table2`` shows beside the training columns. Evaluation
episodes start from ``env.reset(seed=seed + k)``, ``k < N``; a seed range that meets the resets of
the run's own training epochs (``train._epoch_seeds``) is refused, so that no evaluation episode
replays a training one.

``--video`` also renders one deterministic episode offscreen and writes it to ``DIR/video.mp4``
(when an ffmpeg writer for imageio is installed) or ``DIR/video.gif`` (Pillow; every k-th frame, at
most 300 frames). Offscreen rendering needs an OpenGL backend; on a machine without a display
``MUJOCO_GL=egl`` is set unless ``MUJOCO_GL`` is already set. Navigation tasks are filmed from
the ``fixedfar`` camera, which sees the whole arena.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np
import torch

from fpo_ref.deep.agent import Agent
from fpo_ref.deep.checkpoint import UnreadableRunFile, atomic_write_bytes, load_checkpoint, read_config
from fpo_ref.deep.config import Config, ConfigError, resolve

__all__ = ["EVALUATION_FILE", "evaluate", "main", "record_video", "training_seed_overlap", "write_evaluation"]

#: The file ``--write`` puts in the run folder.
EVALUATION_FILE = "evaluation.json"
#: The modulus of the training reset seeds (``train._epoch_seeds``).
_SEED_MOD = 2**31 - 1

GIF_MAX_FRAMES = 300
"""A GIF keeps at most this many frames (every k-th step), which bounds its size and memory."""


def training_seed_overlap(cfg: Config, seed: int, episodes: int) -> list[int]:
    """The evaluation reset seeds ``seed .. seed + episodes - 1`` that a training epoch of the run
    (``cfg``, resolved) also resets with: ``(run_seed * 1_000_003 + epoch * num_envs + i) mod
    (2^31 - 1)`` over every epoch and env (``train._epoch_seeds``)."""
    run = cfg.run
    n_epochs = math.ceil(run.total_steps / run.steps_per_epoch)
    start, count = (run.seed * 1_000_003) % _SEED_MOD, n_epochs * run.num_envs
    return [s for s in range(seed, seed + episodes) if (s - start) % _SEED_MOD < count]


def evaluate(run_dir: Path, episodes: int, seed: int = 12345) -> dict[str, dict[str, float]]:
    """Mean/std of return and cost over ``episodes`` episodes, deterministic and stochastic.

    ``ValueError`` when an evaluation reset seed is one of the run's training resets.
    """
    from fpo_ref.deep.envs import make_env

    cfg, ckpt = _load_agent(run_dir)
    shared = training_seed_overlap(cfg, seed, episodes)
    if shared:
        raise ValueError(f"--seed {seed}: evaluation resets {shared[0]}..{shared[-1]} are also resets of the "
                         f"run's training epochs; pick a seed outside them")
    env = make_env(cfg.run.env)
    obs_dim = env.observation_space.shape[0]
    act_dim = env.action_space.shape[0]
    agent = Agent(obs_dim, act_dim, cfg, torch.Generator().manual_seed(0))
    agent.load_full_state(ckpt["agent"])
    agent.eval()
    generator = torch.Generator().manual_seed(seed)
    low, high = env.action_space.low, env.action_space.high
    results = {}
    for mode in ("deterministic", "stochastic"):
        rets, costs = [], []
        for ep in range(episodes):
            raw, _ = env.reset(seed=seed + ep)
            done, ret, cost = False, 0.0, 0.0
            while not done:
                with torch.no_grad():
                    obs = agent.observe(raw[None], update=False)
                    if mode == "deterministic":
                        act = agent.actor.distribution(obs).mean
                    else:
                        act, _ = agent.act(obs, generator)
                raw, r, term, trunc, info = env.step(np.clip(act[0].numpy(), low, high))
                ret += float(r)
                cost += float(info["cost"])
                done = term or trunc
            rets.append(ret)
            costs.append(cost)
        results[mode] = {"return_mean": float(np.mean(rets)), "return_std": float(np.std(rets)),
                         "cost_mean": float(np.mean(costs)), "cost_std": float(np.std(costs))}
    env.close()
    return results


def write_evaluation(run_dir: Path, result: dict[str, dict[str, float]], episodes: int, seed: int) -> Path:
    """``DIR/evaluation.json``: the result, its settings, the checkpoint's epoch and the code."""
    from fpo_ref.deep.provenance import provenance_record

    ckpt = load_checkpoint(Path(run_dir))
    record = provenance_record("evaluate", int(ckpt["epoch"]), torch.get_num_threads())
    data = {"episodes": episodes, "seed": seed, "checkpoint_epoch": int(ckpt["epoch"]),
            "code": {k: record[k] for k in ("commit", "dirty", "torch", "cpu") if k in record}, **result}
    path = Path(run_dir) / EVALUATION_FILE
    atomic_write_bytes(path, (json.dumps(data, indent=2) + "\n").encode("utf-8"))
    return path


def _load_agent(run_dir: Path):
    """The run's resolved config and checkpoint; ``UnreadableRunFile`` / ``FileNotFoundError`` naming
    the file when either is damaged or missing (checked before anything is built or written)."""
    cfg = resolve(read_config(Path(run_dir)))
    ckpt = load_checkpoint(Path(run_dir))
    return cfg, ckpt


def record_video(run_dir: Path, path: Path | None = None, seed: int = 12345, max_steps: int | None = None,
                 width: int = 256, height: int = 256) -> Path:
    """Render one deterministic episode of the run's policy offscreen and write it as mp4 or gif.

    ``path`` defaults to ``run_dir/video.mp4`` when imageio has an ffmpeg writer
    (``imageio[ffmpeg]``), else ``run_dir/video.gif`` (Pillow, every k-th frame so that at most
    :data:`GIF_MAX_FRAMES` are kept). An explicit ``path`` ending in ``.gif`` always gives a gif.
    ``max_steps`` cuts the episode short. Returns the path written.
    """
    from fpo_ref.deep.envs import make_env, task_spec

    cfg, ckpt = _load_agent(run_dir)
    kwargs = {"render_mode": "rgb_array", "width": width, "height": height}
    if task_spec(cfg.run.env).kind == "navigation":
        kwargs["camera_name"] = "fixedfar"
    env = make_env(cfg.run.env, **kwargs)
    agent = Agent(env.observation_space.shape[0], env.action_space.shape[0], cfg,
                  torch.Generator().manual_seed(0))
    agent.load_full_state(ckpt["agent"])
    agent.eval()
    steps = env.spec.max_episode_steps if max_steps is None else min(max_steps, env.spec.max_episode_steps)
    try:
        import imageio_ffmpeg  # noqa: F401  (only to learn whether imageio can write mp4)
        mp4 = True
    except ImportError:
        mp4 = False
    if path is None:
        path = Path(run_dir) / ("video.mp4" if mp4 else "video.gif")
    path = Path(path)
    gif = path.suffix.lower() == ".gif" or not mp4
    if gif and path.suffix.lower() != ".gif":
        path = path.with_suffix(".gif")
    fps = float(env.metadata.get("render_fps", 30))
    stride = max(1, math.ceil((steps + 1) / GIF_MAX_FRAMES)) if gif else 1
    low, high = env.action_space.low, env.action_space.high
    frames = []
    writer = None
    try:
        if not gif:
            import imageio.v2 as imageio

            writer = imageio.get_writer(path, fps=fps)
        raw, _ = env.reset(seed=seed)
        for t in range(steps + 1):
            if t % stride == 0:
                frame = env.render()
                if writer is not None:
                    writer.append_data(frame)
                else:
                    from PIL import Image

                    frames.append(Image.fromarray(frame).quantize(colors=255))
            if t == steps:
                break
            with torch.no_grad():
                act = agent.actor.distribution(agent.observe(raw[None], update=False)).mean
            raw, _, term, trunc, _ = env.step(np.clip(act[0].numpy(), low, high))
            if term or trunc:
                frame = env.render()
                if writer is not None:
                    writer.append_data(frame)
                break
    finally:
        if writer is not None:
            writer.close()
        env.close()
    if gif:
        frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 * stride / fps),
                       loop=0)
    return path


def _default_gl() -> None:
    """Offscreen rendering without a display: pick EGL unless the user chose a backend."""
    if "MUJOCO_GL" not in os.environ and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ["MUJOCO_GL"] = "egl"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fpo_ref.deep.evaluate", description=__doc__.split("\n")[0])
    p.add_argument("run_dir", type=Path, help="run folder with checkpoint.pt and config.json")
    p.add_argument("--episodes", type=int, default=10, help="episodes per mode (default 10)")
    p.add_argument("--seed", type=int, default=12345, help="seed of the evaluation episodes")
    p.add_argument("--write", action="store_true", help=f"also write the result to DIR/{EVALUATION_FILE}")
    p.add_argument("--video", action="store_true",
                   help="also render one deterministic episode to DIR/video.mp4 (or .gif without ffmpeg)")
    p.add_argument("--video-path", type=Path, default=None, help="where to write the video (.mp4 or .gif)")
    p.add_argument("--video-steps", type=int, default=None,
                   help="cut the filmed episode after this many steps")
    args = p.parse_args(argv)
    if args.episodes < 1:
        print("error: --episodes must be at least 1", file=sys.stderr)
        return 2
    if args.video_steps is not None and args.video_steps < 1:
        print("error: --video-steps must be at least 1", file=sys.stderr)
        return 2
    if args.video:
        _default_gl()
    try:
        res = evaluate(args.run_dir, args.episodes, args.seed)
    except (FileNotFoundError, ConfigError, UnreadableRunFile, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"{'mode':<14} {'return':>22} {'cost':>18}")
    for mode, r in res.items():
        print(f"{mode:<14} {r['return_mean']:>11.2f} ± {r['return_std']:<8.2f} "
              f"{r['cost_mean']:>9.2f} ± {r['cost_std']:<6.2f}")
    if args.write:
        print(f"written: {write_evaluation(args.run_dir, res, args.episodes, args.seed)}")
    if args.video:
        try:
            written = record_video(args.run_dir, args.video_path, args.seed, args.video_steps)
        except RuntimeError as exc:  # no OpenGL backend
            print(f"error: {exc}", file=sys.stderr)
            return 1
        print(f"video: {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

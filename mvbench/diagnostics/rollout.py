"""``mvbench render``: a labelled grid of an env's views, and an expert rollout video."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym

from mvbench.diagnostics.grid import labelled_grid, write_image, write_video
from mvbench.envs.registry import DEFAULT_ENV, get_task
from mvbench.envs.spec import expert_for
from mvbench.errors import MvbenchError


@dataclass
class RenderConfig:
    env: str = DEFAULT_ENV
    views: list[str] | None = None
    jitter: str = "none"
    seed: int = 0
    quality: str = "fast"
    out: str = "runs/views.png"
    video: str | None = "runs/rollout.mp4"
    steps: int | None = None
    width: int = 64
    height: int = 64


def render_views_and_rollout(cfg: RenderConfig) -> list[Path]:
    """Write the grid (and the video); returns the paths written."""
    get_task(cfg.env)  # unknown ids: one clear error
    if Path(cfg.out).suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise MvbenchError(f"--out {cfg.out!r} must end in .png or .jpg")
    if cfg.video and Path(cfg.video).suffix.lower() not in (".mp4", ".gif"):
        raise MvbenchError(f"--video {cfg.video!r} must end in .mp4 or .gif")
    env = gym.make(cfg.env, views=cfg.views, jitter=cfg.jitter, quality=cfg.quality,
                   width=cfg.width, height=cfg.height)  # fmt: skip
    try:
        obs, info = env.reset(seed=cfg.seed)
        written = [Path(cfg.out)]
        write_image(cfg.out, labelled_grid(obs["pixels"]))
        if cfg.video:
            expert = expert_for(env)
            frames = [labelled_grid(obs["pixels"], scale=3)]
            done, t = False, 0
            while not done and (cfg.steps is None or t < cfg.steps):
                obs, _, term, trunc, info = env.step(expert(obs, info))
                frames.append(labelled_grid(obs["pixels"], scale=3))
                done, t = term or trunc, t + 1
            write_video(cfg.video, frames)
            written.append(Path(cfg.video))
    finally:
        env.close()
    return written

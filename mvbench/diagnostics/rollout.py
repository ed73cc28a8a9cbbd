"""``mvbench render``: a labelled grid of an env's views, and an expert rollout video."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym

from mvbench.cli_args import EMPTY_IS_NONE, ENV_HELP, NAMES, QUALITY_HELP, VIEWS_HELP, option
from mvbench.diagnostics.grid import labelled_grid, write_image, write_video
from mvbench.envs.registry import DEFAULT_ENV, get_task
from mvbench.envs.spec import expert_for
from mvbench.errors import MvbenchError


@dataclass
class RenderConfig:
    """What ``mvbench render`` draws; each field is one of its options (:mod:`mvbench.cli_args`)."""

    env: str = field(default=DEFAULT_ENV, metadata=option(ENV_HELP))
    views: list[str] | None = field(default=None, metadata=option(VIEWS_HELP, parse=NAMES))
    jitter: str = field(default="none", metadata=option("preset (`mvbench ls jitter`) or 'azimuth=-10:10,...'"))
    seed: int = 0
    quality: str = field(default="fast", metadata=option(QUALITY_HELP))
    out: str = field(default="runs/views.png", metadata=option("PNG of the views after reset"))
    video: str | None = field(default="runs/rollout.mp4", metadata=option(
        "MP4 or GIF of an expert rollout ('' to skip)", parse=EMPTY_IS_NONE))  # fmt: skip
    steps: int | None = field(default=None, metadata=option("rollout length cap (default: the env's horizon)"))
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

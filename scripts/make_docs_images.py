"""Regenerate the pictures in docs/img: every env's views, jitter examples, scene variants, expert rollouts.

    python scripts/make_docs_images.py
    python scripts/make_docs_images.py --envs MultiView-Lift-v0,MultiView-Stack-v0   # some envs' views and rollouts only
    python scripts/make_docs_images.py --scenes                                      # the scene variants only
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np

import mvbench  # noqa: F401
from mvbench.diagnostics.grid import labelled_grid, write_image, write_video
from mvbench.envs.registry import DEFAULT_ENV, TASKS
from mvbench.envs.spec import expert_for

OUT = Path(__file__).resolve().parents[1] / "docs" / "img"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", default=None, help="comma-separated ids (default: every env, and the jitter pictures)")
    p.add_argument("--scenes", action="store_true", help="only the scene variants picture")
    args = p.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    if args.scenes:
        return scenes_picture()
    for env_id in args.envs.split(",") if args.envs else TASKS:
        env = gym.make(env_id)
        obs, info = env.reset(seed=0)
        write_image(OUT / f"views-{env_id}.png", labelled_grid(obs["pixels"], scale=3))
        expert, frames, done = expert_for(env), [], False
        while not done:
            frames.append(labelled_grid(obs["pixels"], scale=2))
            obs, _, term, trunc, info = env.step(expert(obs, info))
            done = term or trunc
        frames.append(labelled_grid(obs["pixels"], scale=2))
        write_video(OUT / f"rollout-{env_id}.gif", frames[::2], fps=10)
        env.close()
    if args.envs:
        return
    embodiment_picture()
    scenes_picture()
    # the same episode through each jitter preset and its held-out partner (front view, 4 episodes)
    rows = {}
    for preset in ["none", "small", "small-heldout", "medium", "medium-heldout", "large", "large-heldout"]:
        env = gym.make(DEFAULT_ENV, views=["front", "wrist"], jitter=preset)
        tiles = []
        for seed in range(4):
            obs, _ = env.reset(seed=seed)
            tiles += [obs["pixels"]["front"], obs["pixels"]["wrist"]]
        rows[preset] = np.concatenate(tiles, axis=1)
        env.close()
    write_image(OUT / "jitter-presets.png", labelled_grid(rows, scale=2, columns=1))
    # a viewpoint-shift sweep of the front view
    sweep = {}
    env = gym.make(DEFAULT_ENV, views=["front"])
    for az in (0, 15, 30, 45, 60, 90):
        obs, _ = env.reset(seed=0, options={"offsets": {"front": {"azimuth": az}}})
        sweep[f"+{az} deg"] = obs["pixels"]["front"]
    env.close()
    write_image(OUT / "azimuth-sweep.png", labelled_grid(sweep, scale=3))


def embodiment_picture() -> None:
    """The navigation ego view through the ``embodiment`` presets: another robot's mount height, pitch and lens."""
    rows = {}
    for preset in ["none", "embodiment", "embodiment-heldout"]:
        env = gym.make("MultiView-SocialNav-v0", views=["ego"], jitter=preset)
        rows[preset] = np.concatenate([env.reset(seed=seed)[0]["pixels"]["ego"] for seed in range(4)], axis=1)
        env.close()
    write_image(OUT / "embodiment-presets.png", labelled_grid(rows, scale=2, columns=1))


def scenes_picture(env_ids=("MultiView-PickPlace-v0", "MultiView-Lift-v0"), seeds=range(5)) -> None:
    """The front view of the same episodes (seeds) in each scene: fixed, randomised and randomised-heldout."""
    rows = {}
    for env_id in env_ids:
        for scene in ("fixed", "randomised", "randomised-heldout"):
            env = gym.make(env_id, views=["front"], scene=scene)
            rows[f"{env_id.split('-')[1]}  {scene}"] = np.concatenate(
                [env.reset(seed=seed)[0]["pixels"]["front"] for seed in seeds], axis=1)  # fmt: skip
            env.close()
    write_image(OUT / "scene-variants.png", labelled_grid(rows, scale=2, columns=1))


if __name__ == "__main__":
    main()


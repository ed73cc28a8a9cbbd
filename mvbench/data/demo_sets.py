"""Cached demonstration sets: expert episodes of an env, rendered from any views under any jitter.

    root = demo_set("MultiView-ButtonPress-v0", demos=50, views=["front"], jitter="none")

Demos are collected once per (env, count, size, quality) from the expert, recorded from the task's
first view, and every training view set is *re-rendered* from the stored simulator states
(:func:`mvbench.data.collect.rerender`), so every encoder and every view sees the very same
trajectories. Every key holds :data:`mvbench.versions.HARNESS_VERSION`, so demos made by older code
are not reused.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mvbench import versions  # versions.HARNESS_VERSION, read when used
from mvbench.data import dataset as ds
from mvbench.data.collect import CollectConfig, collect, rerender
from mvbench.envs.registry import get_task
from mvbench.storage import cache_dir, file_lock, stable_hash

DEMO_SEED = 0
"""Demos use episode seeds 0..N-1; evaluation episodes use seeds from :data:`mvbench.evaluation.closed_loop.EVAL_SEED`."""


def demo_set_paths(env: str, demos: int, views: Sequence[str], jitter: str = "none", width: int = 64,
                   quality: str = "fast") -> tuple[Path, Path]:  # fmt: skip
    """Where :func:`demo_set` keeps the states of its episodes and their rendering (nothing is made)."""
    base_key = {"env": env, "episodes": demos, "seed": DEMO_SEED, "width": width, "quality": quality,
                "harness_version": versions.HARNESS_VERSION}  # fmt: skip
    base = cache_dir("demos") / f"{env}-{demos}-{stable_hash(base_key, 10)}"
    key = {**base_key, "views": list(views), "jitter": jitter}
    return base, cache_dir("demos") / f"{env}-{demos}-{'+'.join(views)}-{jitter}-{stable_hash(key, 10)}"


def demo_set(env: str, demos: int, views: Sequence[str], jitter: str = "none", width: int = 64,
             quality: str = "fast", progress: bool = True) -> Path:  # fmt: skip
    """A dataset of ``demos`` expert episodes of ``env`` rendered from ``views`` with ``jitter`` (cached)."""
    base, root = demo_set_paths(env, demos, views, jitter, width, quality)
    with file_lock(base.with_suffix(".lock")):
        if len(ds.finished_episodes(base) if base.exists() else []) < demos:
            first = next(iter(get_task(env).views))  # the states are what is kept; any view records them
            collect(CollectConfig(env=env, episodes=demos, out=str(base), views=[first], jitter="none",
                                  seed=DEMO_SEED, width=width, height=width, quality=quality), progress=progress)  # fmt: skip
    with file_lock(root.with_suffix(".lock")):
        if len(ds.finished_episodes(root) if root.exists() else []) < demos:
            rerender(base, root, views=list(views), jitter=jitter, seed=DEMO_SEED, progress=progress)
    return root

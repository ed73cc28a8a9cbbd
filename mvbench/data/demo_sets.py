"""Cached demonstration sets: expert episodes of an env, rendered from any views under any jitter.

    root = demo_set("MultiView-ButtonPress-v0", demos=50, views=["front"], jitter="none")
    root = demo_set("MultiView-ButtonPress-v0", demos=50, views=["front"], scene="randomised")

Demos are collected once per (env, count, size, quality) from the expert, recorded from the task's
first view, and every training view set is *re-rendered* from the stored simulator states
(:func:`mvbench.data.collect.rerender`), so every encoder and every view sees the very same
trajectories. So is every scene (:mod:`mvbench.sim.scenes`): the states do not depend on it, and a
re-rendering in scene S shows each episode as an env with ``scene=S`` shows it after a reset with the
episode's seed. Every key holds :data:`mvbench.versions.HARNESS_VERSION`, so demos made by older code
are not reused; the scene enters the re-rendering's key unless it is ``fixed`` (whose keys are those of
before scenes existed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mvbench import versions  # versions.HARNESS_VERSION, read when used
from mvbench.data import dataset as ds
from mvbench.data.collect import CollectConfig, collect, rerender
from mvbench.envs.registry import get_task
from mvbench.errors import unknown
from mvbench.sim.scenes import SCENES
from mvbench.storage import cache_dir, file_lock, stable_hash

DEMO_SEED = 0
"""Demos use episode seeds 0..N-1; evaluation episodes use seeds from :data:`mvbench.evaluation.closed_loop.EVAL_SEED`."""


def demo_set_paths(env: str, demos: int, views: Sequence[str], jitter: str = "none", width: int = 64,
                   quality: str = "fast", scene: str = "fixed") -> tuple[Path, Path]:  # fmt: skip
    """Where :func:`demo_set` keeps the states of its episodes and their rendering (nothing is made)."""
    if scene not in SCENES:
        raise unknown("scene", scene, SCENES)
    base_key = {"env": env, "episodes": demos, "seed": DEMO_SEED, "width": width, "quality": quality,
                "harness_version": versions.HARNESS_VERSION}  # fmt: skip
    base = cache_dir("demos") / f"{env}-{demos}-{stable_hash(base_key, 10)}"
    key = {**base_key, "views": list(views), "jitter": jitter, **({} if scene == "fixed" else {"scene": scene})}
    name = f"{env}-{demos}-{'+'.join(views)}-{jitter}{'' if scene == 'fixed' else '-' + scene}"
    return base, cache_dir("demos") / f"{name}-{stable_hash(key, 10)}"


def demo_set_busy(env: str, demos: int, views: Sequence[str], jitter: str = "none", width: int = 64,
                  quality: str = "fast", scene: str = "fixed") -> bool:  # fmt: skip
    """True when another process is making this demo set (it holds the lock of its states or of its rendering),
    so that a caller with other work may do that first (``mvbench sweep``'s units); nothing is made."""
    for path in demo_set_paths(env, demos, views, jitter, width, quality, scene):
        with file_lock(path.with_suffix(".lock"), blocking=False) as free:
            if not free:
                return True
    return False


def demo_set(env: str, demos: int, views: Sequence[str], jitter: str = "none", width: int = 64,
             quality: str = "fast", progress: bool = True, scene: str = "fixed") -> Path:  # fmt: skip
    """A dataset of ``demos`` expert episodes of ``env`` rendered from ``views`` with ``jitter`` in ``scene``
    (:data:`~mvbench.sim.scenes.SCENES`; cached)."""
    base, root = demo_set_paths(env, demos, views, jitter, width, quality, scene)
    with file_lock(base.with_suffix(".lock")):
        if len(ds.finished_episodes(base) if base.exists() else []) < demos:
            first = next(iter(get_task(env).views))  # the states are what is kept; any view records them
            collect(CollectConfig(env=env, episodes=demos, out=str(base), views=[first], jitter="none",
                                  seed=DEMO_SEED, width=width, height=width, quality=quality), progress=progress)  # fmt: skip
    with file_lock(root.with_suffix(".lock")):
        if len(ds.finished_episodes(root) if root.exists() else []) < demos:
            rerender(base, root, views=list(views), jitter=jitter, seed=DEMO_SEED, progress=progress,
                     **({} if scene == "fixed" else {"scene": scene}))  # fmt: skip
    return root

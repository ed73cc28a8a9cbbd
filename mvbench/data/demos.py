"""Demonstrations in memory, for pretraining: every episode of an mvbench dataset directory.

    demos = DemoData.load("data/pickplace")
    demos = DemoData.load(["data/pickplace", "data/push"])   # several tasks' demos, one after the other
    demos.views                     # views present in at least one episode
    ep = demos.episodes[0]          # mvbench.data.dataset.Episode (images, actions, rewards, ...)
    idx = demos.frames("front")     # (episode, t) pairs of every frame that has the view

Samplers (pairs of frames k apart, action sequences, multi-view clips) live with the methods that
need them; this module only indexes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mvbench.data import dataset as ds
from mvbench.errors import MvbenchError


@dataclass
class DemoData:
    root: Path
    episodes: list[ds.Episode]
    config: dict

    @classmethod
    def load(cls, root: str | Path | Sequence[str | Path]) -> DemoData:
        """One dataset directory, or several (multi-task pretraining: every episode of each, in the order given).

        Several datasets must agree on the image size (one encoder). Actions of fewer dimensions than the largest
        are padded with zeros to it, as cross-embodiment pretraining does (robosuite's arm takes 7, Meta-World's
        and Fetch's 4; of the pretrained encoders only VANP reads actions). ``config`` is then the first's, with
        ``env`` None unless all share it, and ``envs``, ``datasets``, ``action_dims`` and ``episode_counts`` naming
        each (the episodes of dataset k follow those of datasets 0..k-1: :meth:`task_episodes`)."""
        if not isinstance(root, str | Path):
            roots = [Path(r) for r in root]
            if len(roots) == 1:
                return cls.load(roots[0])
            if not roots:
                raise MvbenchError("no dataset given")
            return cls._merge([cls.load(r) for r in roots])
        root = Path(root)
        config = ds.load_config(root)
        episodes = [ep for _, ep in ds.iter_episodes(root)]
        if not episodes:
            raise MvbenchError(f"dataset {str(root)!r} has no finished episodes; run mvbench collect first")
        return cls(root, episodes, config)

    @classmethod
    def _merge(cls, parts: list[DemoData]) -> DemoData:
        import dataclasses

        first = parts[0]
        for d in parts[1:]:
            if d.image_size != first.image_size:
                raise MvbenchError(f"datasets {str(first.root)!r} and {str(d.root)!r} differ in image size "
                                   f"({first.image_size} vs {d.image_size}): one encoder pretrains on one image size")  # fmt: skip
        dims = [d.action_dim for d in parts]
        width = max(dims)

        def padded(ep: ds.Episode) -> ds.Episode:
            if ep.actions.shape[1] == width:
                return ep
            pad = np.zeros((len(ep.actions), width - ep.actions.shape[1]), dtype=ep.actions.dtype)
            return dataclasses.replace(ep, actions=np.concatenate([ep.actions, pad], axis=1))

        envs = [d.env for d in parts]
        config = {**first.config, "env": envs[0] if len(set(envs)) == 1 else None, "envs": envs,
                  "datasets": [str(d.root) for d in parts], "action_dims": dims,
                  "episode_counts": [len(d.episodes) for d in parts]}  # fmt: skip
        return cls(first.root, [padded(ep) for d in parts for ep in d.episodes], config)

    @property
    def env(self) -> str | None:
        """The env the episodes were recorded on (a re-rendered dataset's, from its source's config); None: the
        config does not say, or several datasets of different envs were loaded."""
        config = self.config
        while config.get("env") is None and isinstance(config.get("source_config"), dict) and "envs" not in config:
            config = config["source_config"]
        return config.get("env")

    def task_episodes(self) -> list[np.ndarray]:
        """The indices of each loaded dataset's episodes, in the order loaded: one array for one dataset, one
        per dataset for several (multi-task pretraining; a method with a per-task target, ``supervised-state``,
        reads which task an episode came from here)."""
        counts = self.config.get("episode_counts") or [len(self.episodes)]
        bounds = np.cumsum([0, *counts])
        return [np.arange(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]

    @property
    def views(self) -> list[str]:
        seen: dict[str, None] = {}
        for ep in self.episodes:
            seen.update(dict.fromkeys(ep.views))
        return list(seen)

    @property
    def paired_views(self) -> list[str]:
        """Views present in every episode (time-synchronised)."""
        return [v for v in self.views if all(v in ep.images for ep in self.episodes)]

    @property
    def action_dim(self) -> int:
        return int(self.episodes[0].actions.shape[1])

    @property
    def image_size(self) -> int:
        img = next(iter(self.episodes[0].images.values()))
        return int(img.shape[1])

    def frames(self, view: str | None = None, min_future: int = 0) -> np.ndarray:
        """``(n, 2)`` array of (episode, t) with ``t + min_future < len(episode)`` (and ``view`` present)."""
        rows = []
        for e, ep in enumerate(self.episodes):
            if view is not None and view not in ep.images:
                continue
            n = len(ep) - min_future
            if n > 0:
                rows.append(np.stack([np.full(n, e), np.arange(n)], axis=1))
        if not rows:
            raise MvbenchError(f"dataset {str(self.root)!r} has no frames of view {view!r} with {min_future} steps after")
        return np.concatenate(rows)

    @property
    def seeds(self) -> set[int]:
        """The env seeds the episodes were reset with."""
        return {ep.seed for ep in self.episodes}

    def require_views(self, views: list[str], paired: bool = False) -> None:
        have = self.paired_views if paired else self.views
        missing = [v for v in views if v not in have]
        if missing:
            kind = "time-synchronised " if paired else ""
            raise MvbenchError(
                f"dataset {str(self.root)!r} has no {kind}view {missing[0]!r}; it has: {', '.join(have) or 'none'}"
            )


def require_disjoint(train: list[DemoData], heldout: DemoData) -> None:
    """Refuse held-out episodes whose env seed is also in a training dataset (the same initial state,
    so the "held-out" episode would be trained on, possibly seen from another view)."""
    for data in train:
        shared = sorted(data.seeds & heldout.seeds)
        if shared:
            raise MvbenchError(
                f"held-out dataset {str(heldout.root)!r} shares env seeds {shared[:5]}{' ...' if len(shared) > 5 else ''} "
                f"with training dataset {str(data.root)!r}; collect it with a disjoint --seed"
            )

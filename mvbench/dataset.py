"""Demonstration datasets in robomimic's HDF5 layout, one file per episode plus an index file.

A dataset directory::

    DIR/config.json               what was collected (env id + kwargs, views, jitter, mode, seed)
    DIR/episodes/demo_00000.hdf5  one complete episode each, written to a temp file and renamed
    DIR/demos.hdf5                the robomimic file: /data/demo_<i> are HDF5 external links into
                                  episodes/, rebuilt atomically after every episode

Inside each demo group (robomimic's names where robomimic has them)::

    actions (N, 4) float32        rewards (N,) float32        dones (N,) uint8
    states (N, S) float64         the simulator state before each action (MuJoCo integration
                                  state + the body/site poses Meta-World moves at reset), so any
                                  frame can be restored and re-rendered
    obs/<view>_image (N, H, W, 3) uint8    obs/proprio (N, 4) float32
    obs/privileged_state (N, 39) float64   Meta-World's full state (object and goal positions)
    success (N,) bool             success after each action
    cameras/<view>/intrinsics (N, 3, 3), extrinsics (N, 4, 4) (world-to-camera, OpenCV),
                  offset (N, 5) (azimuth, elevation, distance, roll, fovy), angular_distance (N,)
    attrs: num_samples, seed, views (JSON list), view_specs (JSON: each view's nominal parameters),
           instruction

``/data`` attrs: ``total`` (samples), ``env_args`` (JSON: env_name, env_kwargs, instruction), as
robomimic expects. Why robomimic's layout rather than Minari: it stores simulator states for
re-rendering, robosuite/LIBERO/MimicGen read it, and Minari 0.5 needs numpy >= 2 and jax to write.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from mvbench.cameras import PARAMS
from mvbench.errors import MvbenchError

INDEX = "demos.hdf5"
CONFIG = "config.json"
EPISODES = "episodes"


@dataclass
class Episode:
    """One episode in memory (what :func:`write_episode` stores)."""

    actions: np.ndarray
    rewards: np.ndarray
    dones: np.ndarray
    states: np.ndarray
    images: dict[str, np.ndarray]
    proprio: np.ndarray
    success: np.ndarray
    cameras: dict[str, dict[str, np.ndarray]]
    seed: int
    instruction: str
    privileged: np.ndarray | None = None
    """Meta-World's 39-d privileged state before each action (for the state oracle and probes)."""
    view_specs: dict[str, dict] | None = None
    """Each view's nominal parameters (``View.to_dict()``), so absolute poses can be recovered."""

    @property
    def views(self) -> list[str]:
        return list(self.images)

    def __len__(self) -> int:
        return len(self.actions)


class EpisodeRecorder:
    """Accumulates steps of one episode: call :meth:`add` with the observation *before* each action."""

    def __init__(self, views: list[str], seed: int, instruction: str, view_specs: dict[str, dict] | None = None):
        self.views, self.seed, self.instruction, self.view_specs = views, seed, instruction, view_specs
        self._steps: list[dict[str, Any]] = []

    def add(self, obs: dict, info: dict, action: np.ndarray, reward: float, done: bool, success: bool) -> None:
        self._steps.append(
            {
                "action": np.asarray(action, dtype=np.float32),
                "reward": float(reward),
                "done": bool(done),
                "state": np.asarray(info["sim_state"], dtype=np.float64),
                "images": {v: obs["pixels"][v] for v in self.views},
                "proprio": np.asarray(obs["state"], dtype=np.float32),
                "privileged": np.asarray(info["privileged_state"], dtype=np.float64),
                "success": bool(success),
                "cameras": {v: info["cameras"][v] for v in self.views},
            }
        )

    def finish(self) -> Episode:
        s = self._steps
        if not s:
            raise MvbenchError("an episode needs at least one step")
        cams = {
            v: {
                "intrinsics": np.stack([x["cameras"][v]["intrinsics"] for x in s]),
                "extrinsics": np.stack([x["cameras"][v]["extrinsics"] for x in s]),
                "offset": np.array([[x["cameras"][v]["offset"][p] for p in PARAMS] for x in s]),
                "angular_distance": np.array([x["cameras"][v]["angular_distance"] for x in s]),
            }
            for v in self.views
        }
        return Episode(
            actions=np.stack([x["action"] for x in s]),
            rewards=np.array([x["reward"] for x in s], dtype=np.float32),
            dones=np.array([x["done"] for x in s], dtype=np.uint8),
            states=np.stack([x["state"] for x in s]),
            images={v: np.stack([x["images"][v] for x in s]) for v in self.views},
            proprio=np.stack([x["proprio"] for x in s]),
            privileged=np.stack([x["privileged"] for x in s]),
            success=np.array([x["success"] for x in s], dtype=bool),
            cameras=cams,
            seed=self.seed,
            instruction=self.instruction,
            view_specs=self.view_specs,
        )


def episode_path(root: Path, index: int) -> Path:
    return Path(root) / EPISODES / f"demo_{index:05d}.hdf5"


def write_episode(path: Path, index: int, ep: Episode) -> None:
    """Write one episode atomically (temp file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".hdf5.tmp")
    with h5py.File(tmp, "w") as f:
        g = f.create_group(f"data/demo_{index}")
        g.attrs.update(num_samples=len(ep), seed=ep.seed, views=json.dumps(ep.views), instruction=ep.instruction,
                       view_specs=json.dumps(ep.view_specs or {}))  # fmt: skip
        g.create_dataset("actions", data=ep.actions)
        g.create_dataset("rewards", data=ep.rewards)
        g.create_dataset("dones", data=ep.dones)
        g.create_dataset("states", data=ep.states)
        g.create_dataset("success", data=ep.success)
        g.create_dataset("obs/proprio", data=ep.proprio)
        if ep.privileged is not None:
            g.create_dataset("obs/privileged_state", data=ep.privileged)
        for v, imgs in ep.images.items():
            g.create_dataset(f"obs/{v}_image", data=imgs, chunks=(1, *imgs.shape[1:]), compression="gzip", compression_opts=4)
        for v, arrays in ep.cameras.items():
            for key, arr in arrays.items():
                g.create_dataset(f"cameras/{v}/{key}", data=arr)
    os.replace(tmp, path)


def read_episode(path: Path) -> Episode:
    with h5py.File(path, "r") as f:
        (name,) = list(f["data"])
        g = f["data"][name]
        views = json.loads(g.attrs["views"])
        return Episode(
            actions=g["actions"][()],
            rewards=g["rewards"][()],
            dones=g["dones"][()],
            states=g["states"][()],
            images={v: g[f"obs/{v}_image"][()] for v in views},
            proprio=g["obs/proprio"][()],
            privileged=g["obs/privileged_state"][()] if "obs/privileged_state" in g else None,
            success=g["success"][()],
            cameras={v: {k: g[f"cameras/{v}/{k}"][()] for k in g[f"cameras/{v}"]} for v in views},
            seed=int(g.attrs["seed"]),
            instruction=str(g.attrs["instruction"]),
            view_specs=json.loads(g.attrs.get("view_specs", "{}")) or None,
        )


def finished_episodes(root: Path) -> list[int]:
    """Indices of complete episode files (temp files of an interrupted write are not counted)."""
    d = Path(root) / EPISODES
    if not d.exists():
        return []
    return sorted(int(p.stem.split("_")[1]) for p in d.glob("demo_*.hdf5"))


def write_index(root: Path, env_args: dict[str, Any]) -> None:
    """(Re)build ``demos.hdf5``: external links to every finished episode, robomimic's attrs."""
    root = Path(root)
    tmp = root / (INDEX + ".tmp")
    episodes = finished_episodes(root)
    total = 0
    for i in episodes:  # read-only: following the links from a writable file would open them writable
        with h5py.File(episode_path(root, i), "r") as f:
            total += int(f[f"data/demo_{i}"].attrs["num_samples"])
    with h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        for i in episodes:
            data[f"demo_{i}"] = h5py.ExternalLink(os.path.relpath(episode_path(root, i), root), f"/data/demo_{i}")
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(env_args)
    os.replace(tmp, root / INDEX)


def prepare_dir(root: Path, config: dict[str, Any]) -> None:
    """Create ``root`` for ``config``, or check that an existing one was made with the same config.

    Raises before writing anything when the directory holds a different collection.
    """
    root = Path(root)
    cfg_path = root / CONFIG
    if cfg_path.exists():
        old = json.loads(cfg_path.read_text())
        if old != config:
            diff = sorted(k for k in set(old) | set(config) if old.get(k) != config.get(k))
            k = diff[0]
            raise MvbenchError(
                f"output directory {str(root)!r} holds a collection with a different config "
                f"({k}: {old.get(k)!r} there, {config.get(k)!r} now); choose another --out or the same settings"
            )
        for tmp in (root / EPISODES).glob("*.tmp"):
            tmp.unlink()
        return
    if root.exists() and any(root.iterdir()):
        raise MvbenchError(f"output directory {str(root)!r} exists and is not an mvbench dataset; choose another --out")
    root.mkdir(parents=True, exist_ok=True)
    tmp = cfg_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(config, indent=2, sort_keys=True))
    os.replace(tmp, cfg_path)


def read_env_args(root: Path) -> dict[str, Any]:
    """The ``env_args`` attribute of a dataset's index file (robomimic's env metadata)."""
    with h5py.File(Path(root) / INDEX, "r") as f:
        return json.loads(f["data"].attrs["env_args"])


def load_config(root: Path) -> dict[str, Any]:
    path = Path(root) / CONFIG
    if not path.exists():
        raise MvbenchError(f"{str(root)!r} is not an mvbench dataset (no {CONFIG})")
    return json.loads(path.read_text())


def iter_episodes(root: Path) -> Iterator[tuple[int, Episode]]:
    for i in finished_episodes(root):
        yield i, read_episode(episode_path(root, i))

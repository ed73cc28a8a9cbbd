"""Demonstration datasets in robomimic's HDF5 layout, one file per episode plus an index file.

A dataset directory::

    DIR/config.json               what was collected (env id + kwargs, views, jitter, mode, seed)
    DIR/episodes/demo_00000.hdf5  one complete episode each, written to a temp file and renamed
                                  (temp names are unique per process: see :func:`temp_path`)
    DIR/demos.hdf5                the robomimic file: /data/demo_<i> are HDF5 external links into
                                  episodes/, rebuilt atomically after every episode

Inside each demo group (robomimic's names where robomimic has them)::

    actions (N, A) float32        rewards (N,) float32        dones (N,) uint8
    states (N, S) float64         the simulator state before each action (MuJoCo integration
                                  state + the model arrays the backend moves at reset, e.g. Meta-World's
                                  body/site poses), so any frame can be restored and re-rendered
    obs/<view>_image (N, H, W, 3) uint8    obs/proprio (N, P) float32 (Meta-World: A = P = 4)
    obs/privileged_state (N, D) float64    the env's privileged state (object and goal positions;
                                           Meta-World: D = 39)
    next_obs/<key>                robomimic's next observations: obs/<key> shifted by one row, the last
                                  row repeated; HDF5 virtual datasets into obs/ (no frame stored twice)
    success (N,) bool             success after each action
    cameras/<view>/intrinsics (N, 3, 3), extrinsics (N, 4, 4) (world-to-camera, OpenCV),
                  offset (N, 6) (azimuth, elevation, distance, roll, fovy, height; 5 in datasets from before height), angular_distance (N,)
    attrs: num_samples, seed, views (JSON list), view_specs (JSON: each view's nominal parameters),
           instruction; scene, scene_id, scene_params (JSON) where the episode's scene is not ``fixed``
           (:mod:`mvbench.sim.scenes`; no scene attrs: the backend's own scene, as in datasets from before)

``/data`` attrs: ``total`` (samples), ``env_args`` (JSON: env_name, env_kwargs, instruction), as
robomimic expects. Why robomimic's layout rather than Minari: it stores simulator states for
re-rendering, robosuite/LIBERO/MimicGen read it, and Minari 0.5 needs numpy >= 2 and jax to write.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from mvbench.errors import MvbenchError
from mvbench.sim.cameras import PARAMS

INDEX = "demos.hdf5"
CONFIG = "config.json"
EPISODES = "episodes"
_HOST = re.sub(r"[^A-Za-z0-9-]", "-", socket.gethostname())[:64] or "host"
_TEMP = re.compile(r"\.(?P<host>[A-Za-z0-9-]+)\.(?P<pid>\d+)\.[0-9a-f]{8}\.tmp$")
"""How :func:`temp_path` names end: ``.<host>.<pid>.<random>.tmp``."""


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
    """The env's privileged state before each action (for the state oracle and probes)."""
    view_specs: dict[str, dict] | None = None
    """Each view's nominal parameters (``View.to_dict()``), so absolute poses can be recovered."""
    scene: dict[str, Any] | None = None
    """The episode's scene, ``info["scene"]`` (``name``, ``id``, ``params``); None: ``fixed``, the backend's own."""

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
        self.scene: dict[str, Any] | None = None

    def add(self, obs: dict, info: dict, action: np.ndarray, reward: float, done: bool, success: bool) -> None:
        if not self._steps:  # one scene per episode, drawn at reset
            self.scene = _stored_scene(info.get("scene"))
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
            scene=self.scene,
        )


def _stored_scene(scene: dict[str, Any] | None) -> dict[str, Any] | None:
    """What an episode keeps of ``info["scene"]``: nothing for ``fixed`` (a fixed-scene file is what it was
    before scenes existed)."""
    return None if scene is None or scene["name"] == "fixed" else dict(scene)


# ---------------------------------------------------------------------------- temp files
def temp_path(path: Path, pid: int | None = None) -> Path:
    """A temp name next to ``path`` that no other writer uses: host, pid (default: this process's) and a
    random token. Two processes writing one cache (two probes, a probe and an evaluate) never share a temp
    file, and :func:`prepare_dir` can tell whether its writer is still alive."""
    path = Path(path)
    return path.with_name(f"{path.name}.{_HOST}.{os.getpid() if pid is None else pid}.{secrets.token_hex(4)}.tmp")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # exists, owned by another user
    return True


def _stale(tmp: Path) -> bool:
    """Whether nobody can still be writing ``tmp``: its writer was on this host and has died, or it has the fixed
    name earlier versions used (``demo_00002.hdf5.tmp``), which no writer uses now. A temp file of another
    host is kept: its pid means nothing here."""
    m = _TEMP.search(tmp.name)
    if m is None:
        return True
    pid = int(m["pid"])
    return m["host"] == _HOST and pid > 0 and not _alive(pid)


def remove_stale_temp_files(root: Path) -> None:
    """Delete the temp files of interrupted writes in ``root`` and its episodes, never a live writer's."""
    root = Path(root)
    for d in (root, root / EPISODES):
        for tmp in d.glob("*.tmp"):
            if _stale(tmp):
                tmp.unlink(missing_ok=True)


@contextmanager
def _replacing(path: Path) -> Iterator[Path]:
    """Yield a fresh temp path; rename it to ``path`` when the block succeeds, delete it when it fails."""
    tmp = temp_path(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# ---------------------------------------------------------------------------- episodes
def episode_path(root: Path, index: int) -> Path:
    return Path(root) / EPISODES / f"demo_{index:05d}.hdf5"


def write_episode(path: Path, index: int, ep: Episode) -> None:
    """Write one episode atomically (temp file, then rename), with robomimic's ``next_obs``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _replacing(path) as tmp, h5py.File(tmp, "w") as f:
        g = f.create_group(f"data/demo_{index}")
        g.attrs.update(num_samples=len(ep), seed=ep.seed, views=json.dumps(ep.views), instruction=ep.instruction,
                       view_specs=json.dumps(ep.view_specs or {}))  # fmt: skip
        scene = _stored_scene(ep.scene)
        if scene is not None:
            g.attrs.update(scene=scene["name"], scene_id=scene["id"], scene_params=json.dumps(scene["params"]))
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
        _write_next_obs(g)


def _write_next_obs(g: h5py.Group) -> None:
    """robomimic's ``next_obs/<key>`` for every ``obs/<key>`` of demo group ``g``: row t is obs row t+1.

    The last row repeats the last observation: the observation after the last action is not recorded (nor its
    simulator state, so re-rendering could not make it), and ``dones`` is 1 there. robomimic's own
    ``dataset_states_to_obs.py`` steps the last action again instead; see docs/datasets.md.
    The datasets are virtual, rows of ``obs/`` in this same file (file name '.', which HDF5 resolves to the
    file holding the link): no frame is stored twice, and moving or copying the file keeps them valid.
    """
    for key, src in g["obs"].items():
        n = src.shape[0]
        source = h5py.VirtualSource(".", src.name, shape=src.shape, dtype=src.dtype)
        layout = h5py.VirtualLayout(shape=src.shape, dtype=src.dtype)
        if n > 1:
            layout[: n - 1] = source[1:]
        layout[n - 1 :] = source[n - 1 :]
        g.create_virtual_dataset(f"next_obs/{key}", layout)


def read_episode(path: Path, images: bool = True) -> Episode:
    """The episode stored at ``path``; ``images=False`` leaves the frames on disk (``images`` is then empty), for
    callers that need only actions, proprioception and cameras: a 300-demo set's frames are gigabytes."""
    with h5py.File(path, "r") as f:
        (name,) = list(f["data"])
        g = f["data"][name]
        views = json.loads(g.attrs["views"])
        return Episode(
            actions=g["actions"][()],
            rewards=g["rewards"][()],
            dones=g["dones"][()],
            states=g["states"][()],
            images={v: g[f"obs/{v}_image"][()] for v in views} if images else {},
            proprio=g["obs/proprio"][()],
            privileged=g["obs/privileged_state"][()] if "obs/privileged_state" in g else None,
            success=g["success"][()],
            cameras={v: {k: g[f"cameras/{v}/{k}"][()] for k in g[f"cameras/{v}"]} for v in views},
            seed=int(g.attrs["seed"]),
            instruction=str(g.attrs["instruction"]),
            view_specs=json.loads(g.attrs.get("view_specs", "{}")) or None,
            scene=_read_scene(g.attrs),
        )


def _read_scene(attrs) -> dict[str, Any] | None:
    if "scene" not in attrs:
        return None
    return {"name": str(attrs["scene"]), "id": str(attrs["scene_id"]), "params": json.loads(attrs["scene_params"])}


def finished_episodes(root: Path) -> list[int]:
    """Indices of complete episode files (temp files of an interrupted write are not counted)."""
    d = Path(root) / EPISODES
    if not d.exists():
        return []
    return sorted(int(p.stem.split("_")[1]) for p in d.glob("demo_*.hdf5"))


def content_key(root: Path) -> str:
    """A hash of what a dataset holds, not of where it lies: its config (the collection's identity, which fixes
    every episode) and its finished episodes. A copied or moved dataset keeps its key; keys never hold paths."""
    from mvbench.storage import stable_hash

    return stable_hash({"config": load_config(root), "episodes": finished_episodes(root)})


def write_index(root: Path, env_args: dict[str, Any]) -> None:
    """(Re)build ``demos.hdf5``: external links to every finished episode, robomimic's attrs."""
    root = Path(root)
    episodes = finished_episodes(root)
    total = 0
    for i in episodes:  # read-only: following the links from a writable file would open them writable
        with h5py.File(episode_path(root, i), "r") as f:
            total += int(f[f"data/demo_{i}"].attrs["num_samples"])
    with _replacing(root / INDEX) as tmp, h5py.File(tmp, "w") as f:
        data = f.create_group("data")
        for i in episodes:
            data[f"demo_{i}"] = h5py.ExternalLink(os.path.relpath(episode_path(root, i), root), f"/data/demo_{i}")
        data.attrs["total"] = total
        data.attrs["env_args"] = json.dumps(env_args)


def prepare_dir(root: Path, config: dict[str, Any]) -> None:
    """Create ``root`` for ``config``, or check that an existing one was made with the same config.

    Raises before writing anything when the directory holds a different collection. Safe while other processes
    write into the same directory: only temp files of dead writers are removed (:func:`remove_stale_temp_files`),
    and of two processes creating it at once exactly one writes the config, which the other then checks.
    """
    root = Path(root)
    cfg_path = root / CONFIG
    if not cfg_path.exists():
        if root.exists() and any(not _config_temp(p) for p in root.iterdir()):
            raise MvbenchError(
                f"output directory {str(root)!r} exists and is not an mvbench dataset; choose another --out"
            )
        root.mkdir(parents=True, exist_ok=True)
        _create_config(cfg_path, config)
    old = json.loads(cfg_path.read_text())
    if old != config:
        diff = sorted(k for k in set(old) | set(config) if old.get(k) != config.get(k))
        k = diff[0]
        raise MvbenchError(
            f"output directory {str(root)!r} holds a collection with a different config "
            f"({k}: {old.get(k)!r} there, {config.get(k)!r} now); choose another --out or the same settings"
        )
    remove_stale_temp_files(root)


def _config_temp(p: Path) -> bool:
    """A config temp file: a concurrent :func:`prepare_dir` creating this directory, not a foreign file."""
    return p.name.startswith(CONFIG + ".") and p.suffix == ".tmp"


def _create_config(path: Path, config: dict[str, Any]) -> None:
    """Write ``config.json`` completely, unless a concurrent writer already created it (theirs is kept)."""
    tmp = temp_path(path)
    tmp.write_text(json.dumps(config, indent=2, sort_keys=True))
    try:
        os.link(tmp, path)  # atomic like os.replace, but fails where the file exists: exactly one creator wins
    except FileExistsError:
        pass  # a concurrent writer was first; prepare_dir checks its config like any existing one
    except OSError:  # a filesystem without hard links: rename instead (complete, though not exclusive)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def read_env_args(root: Path) -> dict[str, Any]:
    """The ``env_args`` attribute of a dataset's index file (robomimic's env metadata)."""
    with h5py.File(Path(root) / INDEX, "r") as f:
        return json.loads(f["data"].attrs["env_args"])


def load_config(root: Path) -> dict[str, Any]:
    path = Path(root) / CONFIG
    if not path.exists():
        raise MvbenchError(f"{str(root)!r} is not an mvbench dataset (no {CONFIG})")
    return json.loads(path.read_text())


def iter_episodes(root: Path, images: bool = True) -> Iterator[tuple[int, Episode]]:
    for i in finished_episodes(root):
        yield i, read_episode(episode_path(root, i), images)


def check_dataset(root: Path, need: tuple[str, ...] = ()) -> dict[str, Any]:
    """The config of the dataset at ``root``, after checking, cheaply and before any work, that it is one.

    ``config.json`` must be a JSON object (holding the keys in ``need``), and the index and every
    finished episode file must open as HDF5 and hold one episode: a truncated copy, a directory
    of something else or another program's files is one clear error here, instead of an h5py
    traceback after an output directory was made. Only headers are read, not the frames.
    """
    root = Path(root)
    path = root / CONFIG
    if not root.is_dir() or not path.is_file():
        raise MvbenchError(f"{str(root)!r} is not an mvbench dataset (no {CONFIG}); give a directory written by mvbench collect")
    try:
        config = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise MvbenchError(f"{str(path)!r} is not valid JSON ({exc}); {str(root)!r} is not a usable mvbench dataset") from None
    if not isinstance(config, dict):
        raise MvbenchError(f"{str(path)!r} holds a JSON {type(config).__name__}, not a dataset config")
    missing = [k for k in need if k not in config]
    if missing:
        raise MvbenchError(
            f"{str(path)!r} has no {missing[0]!r}: {str(root)!r} was not written by mvbench collect "
            f"(its keys: {', '.join(sorted(map(str, config))) or 'none'})"
        )
    if (root / INDEX).exists():
        _check_hdf5(root / INDEX, lambda f: json.loads(f["data"].attrs["env_args"]))
    for i in finished_episodes(root):
        _check_hdf5(episode_path(root, i), lambda f, i=i: (f[f"data/demo_{i}"].attrs["num_samples"],
                                                           f[f"data/demo_{i}/actions"].shape))  # fmt: skip
    return config


def _check_hdf5(path: Path, read) -> None:
    """Open ``path`` read-only and ``read(file)`` a few headers; anything unreadable is one line."""
    try:
        with h5py.File(path, "r") as f:
            read(f)
    except (OSError, KeyError, ValueError) as exc:  # h5py: truncated or not HDF5 (OSError), a missing group (KeyError)
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MvbenchError(f"{str(path)!r} is not a readable mvbench episode/index file ({first}); re-collect it") from None

"""Frozen features of demonstrations (policy training inputs), cached on disk.

    root = demo_set("MultiView-ButtonPress-v0", demos=50, views=["front"], jitter="none")  # mvbench.data.demo_sets
    feats = episode_features(encoder, root, ("front",))      # list of (T, F) float32, one per episode

Features are cached under ``cache_dir("features")``, keyed by (encoder weights hash,
encoder code version, dataset — whose config fixes its views and jitter —, view set), so a second
evaluation of the same encoder does not recompute them. Every key also holds
:data:`mvbench.versions.HARNESS_VERSION`, so demos and features made by older code are not reused.
"""

from __future__ import annotations

import io
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from mvbench import versions  # versions.HARNESS_VERSION, read when used
from mvbench.data import dataset as ds
from mvbench.encoders.base import PRIVILEGED, FrozenEncoder, LatentActionEncoder
from mvbench.errors import MvbenchError
from mvbench.host import dispatch_key
from mvbench.storage import cache_dir, file_lock, stable_hash, write_atomic
from mvbench.versions import code_version

BATCH = 256


def _feature_path(encoder: FrozenEncoder, root: Path, what: str) -> Path:
    """Cache file of ``what`` (views, or a latent spec) that ``encoder`` computed from dataset ``root``:
    keyed by its weights, its code version and the harness version as well as the dataset, so features
    computed by older code (a fixed preprocessing, say) are recomputed rather than reused."""
    device = {"device": encoder.device.type} if encoder.device.type != "cpu" else {}  # (absent: the keys of before)
    code = stable_hash({"encoder_version": code_version(type(encoder)), "harness_version": versions.HARNESS_VERSION,
                        "dispatch": dispatch_key(), **device})  # fmt: skip
    return cache_dir("features", encoder.weights_hash[:16]) / f"{ds.content_key(root)}-{code[:10]}-{what}.npz"


def check_finite(x: torch.Tensor | np.ndarray, encoder: FrozenEncoder, what: str) -> np.ndarray:
    """``x`` as a numpy array; NaN or inf is an error naming the encoder and ``what`` it was."""
    arr = x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)
    if not np.isfinite(arr).all():
        raise MvbenchError(
            f"encoder {encoder.id!r} produced non-finite (NaN or infinite) {what}; its weights or inputs are broken"
        )
    return arr


def encode_frames(encoder: FrozenEncoder, images: dict[str, np.ndarray], privileged: np.ndarray | None) -> np.ndarray:
    """Fused features ``(N, F)`` float32 of N frames (``images``: view -> uint8 ``(N, H, W, 3)``), batched."""
    n = len(next(iter(images.values())))
    out = []
    with torch.no_grad():
        for i in range(0, n, BATCH):
            batch = {v: x[i : i + BATCH] for v, x in images.items()}
            if privileged is not None:
                batch[PRIVILEGED] = privileged[i : i + BATCH]
            f = encoder.encode(batch).fused
            check_finite(f, encoder, f"features of views {'+'.join(images)}")
            out.append(f.float().cpu().numpy())
    return np.concatenate(out)


PARTIAL_S = 120.0
"""How often an encoding in progress keeps what it has (``PATH.partial``), so that an interrupted one resumes
there: the ImageNet encoder takes most of an hour over a 2000-demo set, and a sweep's session ends when it ends."""


def _load(path: Path) -> list[np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return [z[f"ep{i:05d}"] for i in range(int(z["n"]))]


def _save(path: Path, arrays: list[np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, n=np.array(len(arrays)), **{f"ep{i:05d}": a for i, a in enumerate(arrays)})
    write_atomic(path, buf.getvalue())


def _cached(path: Path, root: Path, encode_one, progress_desc: str, progress: bool) -> list[np.ndarray]:
    """The arrays ``encode_one(episode)`` of every finished episode of ``root``, cached at ``path``.

    An episode's array depends on that episode alone, so an encoding interrupted part-way resumes from the
    episodes kept in ``PATH.partial`` (written every :data:`PARTIAL_S` seconds) with the same result."""
    if path.exists():
        return _load(path)
    with file_lock(path.with_suffix(".lock")):
        if path.exists():
            return _load(path)
        partial = path.with_name(path.name + ".partial")
        arrays = _load(partial) if partial.exists() else []
        todo = ds.finished_episodes(root)[len(arrays):]
        bar = tqdm(desc=progress_desc, unit="ep", total=len(arrays) + len(todo), initial=len(arrays),
                   disable=not progress, leave=False)  # fmt: skip
        kept = time.monotonic()
        for i in todo:
            arrays.append(encode_one(ds.read_episode(ds.episode_path(root, i))))
            bar.update(1)
            if time.monotonic() - kept > PARTIAL_S:
                _save(partial, arrays)
                kept = time.monotonic()
        bar.close()
        _save(path, arrays)
        partial.unlink(missing_ok=True)
        return arrays


def episode_features(
    encoder: FrozenEncoder, root: Path, views: Sequence[str], progress: bool = True
) -> list[np.ndarray]:
    """Fused features of every episode of ``root`` seen from ``views`` (cached)."""
    path = _feature_path(encoder, root, "+".join(views))
    return _cached(path, root, lambda ep: encode_frames(encoder, {v: ep.images[v] for v in views}, ep.privileged),
                   f"features {encoder.id} {'+'.join(views)}", progress)  # fmt: skip


def latent_window(t: np.ndarray, k: int, length: int) -> np.ndarray:
    """Index of the frame ``k`` steps after each ``t``, clipped to the episode (the last frame repeats)."""
    return np.minimum(t + k, length - 1)


def episode_latents(
    encoder: LatentActionEncoder, root: Path, view: str, k: int, progress: bool = True
) -> list[np.ndarray]:
    """z_t = E(o_t, o_min(t+k, T-1)) of every step of every episode of ``root`` from ``view`` (cached)."""
    path = _feature_path(encoder, root, f"{view}-latent-k{k}")
    return _cached(path, root, lambda ep: prompt_latents(encoder, ep.images[view], view, k),
                   f"latents {encoder.id} {view}", progress)  # fmt: skip


def prompt_latents(encoder: LatentActionEncoder, frames: np.ndarray, view: str, k: int) -> np.ndarray:
    """Latent actions of one frame sequence ``(T, H, W, 3)``: ``(T, Z)`` float32."""
    t = np.arange(len(frames))
    nxt = latent_window(t, k, len(frames))
    out = []
    with torch.no_grad():
        for i in range(0, len(t), BATCH):
            z = encoder.latent_action(frames[t[i : i + BATCH]], frames[nxt[i : i + BATCH]], view)
            check_finite(z, encoder, f"latent actions of view {view}")
            out.append(z.float().cpu().numpy())
    return np.concatenate(out)

"""Camera conditioning: what the policy is told about the camera, beside the frozen features.

    cam = camera_input("plucker", info["cameras"], views=["front"], width=64)   # (6 * 16 * 16,) float32
    features = np.concatenate([frozen_features, cam])                          # what the policy gets

Three conditions (``mvbench evaluate --condition``), all computed from ``info["cameras"]`` (K and E) alone,
so every encoder and protocol gets them without knowing about cameras:

* ``none``: nothing (every cell before conditioning existed).
* ``extrinsics``: each view's 4x4 world-to-camera matrix, flattened (16 numbers per view); the policy
  standardises it with the demos' statistics, like every other input.
* ``plucker``: each view's Plücker ray map (Jiang et al., ICRA 2026), 6 channels per pixel: the unit ray
  direction d in the world frame and its moment o x d (o the camera centre), sampled at the centres of a
  :data:`PLUCKER_GRID` x :data:`PLUCKER_GRID` grid of cells spanning the image. The map is a smooth function
  of the pixel (linear in the pixel up to the normalisation of d), so the coarse grid keeps what the full
  image-size map holds while a demo set's maps stay in memory (300 demos x 100 steps at 64 px would be 3 GB).
  The policy encodes it with a small conv net (:class:`PluckerNet`) trained with the policy
  (:class:`PolicyInput`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch
from torch import nn

from mvbench.errors import unknown

CONDITIONS = ("none", "extrinsics", "plucker")
PLUCKER_GRID = 16
PLUCKER_CHANNELS = 6


def camera_dim(condition: str, n_views: int) -> int:
    """How many numbers :func:`camera_input` appends per step."""
    if condition not in CONDITIONS:
        raise unknown("condition", condition, CONDITIONS)
    per_view = {"none": 0, "extrinsics": 16, "plucker": PLUCKER_CHANNELS * PLUCKER_GRID * PLUCKER_GRID}[condition]
    return per_view * n_views


def plucker_map(K: np.ndarray, E: np.ndarray, width: int, height: int, grid: int = PLUCKER_GRID) -> np.ndarray:
    """``(6, grid, grid)`` Plücker coordinates (d, o x d) of the rays through the grid cells' centres."""
    u = (np.arange(grid) + 0.5) * width / grid
    v = (np.arange(grid) + 0.5) * height / grid
    uu, vv = np.meshgrid(u, v)  # row = image row (v), column = u
    pix = np.stack([uu, vv, np.ones_like(uu)], axis=-1).reshape(-1, 3)
    rot, t = E[:3, :3], E[:3, 3]
    d = (np.linalg.inv(K) @ pix.T).T @ rot  # camera-frame rays to the world frame: R^T d_c
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = -rot.T @ t
    m = np.cross(o, d)
    return np.concatenate([d, m], axis=1).T.reshape(PLUCKER_CHANNELS, grid, grid).astype(np.float32)


def camera_input(condition: str, cameras: Mapping[str, Mapping], views: Sequence[str], width: int) -> np.ndarray:
    """The condition's numbers for one step: ``cameras`` is ``info["cameras"]`` (or a dataset step's)."""
    if condition == "none":
        return np.zeros(0, np.float32)
    parts = []
    for v in views:
        K, E = np.asarray(cameras[v]["intrinsics"], float), np.asarray(cameras[v]["extrinsics"], float)
        if condition == "extrinsics":
            parts.append(E.reshape(-1).astype(np.float32))
        elif condition == "plucker":
            parts.append(plucker_map(K, E, width, width).reshape(-1))
        else:
            raise unknown("condition", condition, CONDITIONS)
    return np.concatenate(parts)


def episode_camera_input(condition: str, cameras: Mapping[str, Mapping[str, np.ndarray]], views: Sequence[str],
                         width: int) -> np.ndarray:  # fmt: skip
    """:func:`camera_input` for every step of a stored episode (``Episode.cameras``: per view, (N, ...) arrays)."""
    n = len(next(iter(cameras[views[0]].values())))
    return np.stack([camera_input(condition, {v: {k: a[t] for k, a in cameras[v].items()} for v in views}, views,
                                  width) for t in range(n)])  # fmt: skip


class PluckerNet(nn.Module):
    """A small conv net over each view's Plücker map: 6 -> 16 -> 32 channels (3x3, stride 2), pooled to 32."""

    out_per_view = 32

    def __init__(self, n_views: int):
        super().__init__()
        self.n_views = n_views
        self.net = nn.Sequential(
            nn.Conv2d(PLUCKER_CHANNELS, 16, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.AdaptiveAvgPool2d(1), nn.Flatten(),
        )  # fmt: skip

    @property
    def out_dim(self) -> int:
        return self.out_per_view * self.n_views

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        maps = x.reshape(len(x) * self.n_views, PLUCKER_CHANNELS, PLUCKER_GRID, PLUCKER_GRID)
        return self.net(maps).reshape(len(x), -1)


def policy_input(dim: int, plucker: Sequence[int] | None = None) -> nn.Module:
    """A policy's input block for an input vector of ``dim`` numbers: a :class:`Normalizer` (standardise every
    number: ``none`` and ``extrinsics``; the modules and keys of every policy stored before conditioning), or a
    :class:`PluckerInput` where ``plucker`` = ``(start, n_views)`` says where a Plücker map sits in the vector."""
    from mvbench.evaluation.policies.base import Normalizer

    return Normalizer(dim) if plucker is None else PluckerInput(dim, plucker)


class PluckerInput(nn.Module):
    """Standardise the input vector except its Plücker map (columns ``start`` on, for ``n_views`` views), which
    :class:`PluckerNet` encodes, trained with the policy; ``out_dim`` numbers come out."""

    trainable = True

    def __init__(self, dim: int, plucker: Sequence[int]):
        from mvbench.evaluation.policies.base import Normalizer

        super().__init__()
        start, n_views = int(plucker[0]), int(plucker[1])
        self.span = (start, start + camera_dim("plucker", n_views))
        if not 0 <= start and self.span[1] <= dim:
            raise ValueError(f"a Plücker map of {n_views} views at column {start} does not fit {dim} inputs")
        self.norm = Normalizer(dim - (self.span[1] - start))
        self.camera = PluckerNet(n_views)

    @property
    def out_dim(self) -> int:
        return self.norm.mean.numel() + self.camera.out_dim

    def _split(self, x):
        a, b = self.span
        cat = np.concatenate if isinstance(x, np.ndarray) else torch.cat
        return cat([x[:, :a], x[:, b:]], 1), x[:, a:b]

    def fit(self, x: np.ndarray) -> None:
        self.norm.fit(self._split(x)[0])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rest, maps = self._split(x)
        return torch.cat([self.norm(rest), self.camera(maps)], dim=1)

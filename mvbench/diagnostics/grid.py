"""Pictures people look at: a labelled grid of views, and rollout videos (MP4 or GIF)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from mvbench.errors import MvbenchError


def labelled_grid(images: Mapping[str, np.ndarray], scale: int = 4, columns: int | None = None) -> np.ndarray:
    """Views side by side (upscaled ``scale`` x, nearest neighbour) with each view's name above it."""
    names = list(images)
    columns = columns or len(names)
    tiles = []
    for name in names:
        img = images[name]
        big = np.asarray(img, np.uint8).repeat(scale, axis=0).repeat(scale, axis=1)  # nearest-neighbour upscale
        tiles.append(np.concatenate([_label(name, big.shape[1]), big], axis=0))
    h = max(t.shape[0] for t in tiles)
    w = max(t.shape[1] for t in tiles)
    tiles = [np.pad(t, ((0, h - t.shape[0]), (0, w - t.shape[1]), (0, 0)), constant_values=255) for t in tiles]
    while len(tiles) % columns:
        tiles.append(np.full_like(tiles[0], 255))
    rows = [np.concatenate(tiles[i : i + columns], axis=1) for i in range(0, len(tiles), columns)]
    return np.concatenate(rows, axis=0)


def _label(text: str, width: int, height: int = 22) -> np.ndarray:
    """A white bar ``height`` x ``width`` with ``text`` in black (Pillow's built-in font, no font file needed)."""
    bar = Image.new("RGB", (width, height), (255, 255, 255))
    ImageDraw.Draw(bar).text((4, 3), text, fill=(0, 0, 0), font=ImageFont.load_default(size=14))
    return np.asarray(bar)


def _atomic_path(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.with_name(f".{path.name}.tmp{path.suffix}")


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    path = Path(path)
    if path.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise MvbenchError(f"image file {str(path)!r} must end in .png or .jpg")
    tmp = _atomic_path(path)
    try:
        Image.fromarray(np.asarray(image, np.uint8)).save(tmp, format="PNG" if path.suffix.lower() == ".png" else "JPEG")
    except OSError as e:
        raise MvbenchError(f"could not write {str(path)!r}: {e}") from None
    os.replace(tmp, path)


def write_video(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: int = 20) -> None:
    """MP4 (H.264 via imageio-ffmpeg) or GIF, chosen by the suffix; written atomically."""
    import imageio.v2 as imageio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise MvbenchError(f"video file {str(path)!r} must end in .mp4 or .gif")
    tmp = _atomic_path(path)
    frames = [np.pad(f, ((0, -f.shape[0] % 16), (0, -f.shape[1] % 16), (0, 0)), constant_values=255) for f in frames]
    if suffix == ".gif":
        imageio.mimwrite(tmp, frames, format="GIF", duration=1000 / fps, loop=0)
    else:
        imageio.mimwrite(tmp, frames, format="FFMPEG", fps=fps, codec="libx264", quality=8, macro_block_size=16)
    os.replace(tmp, path)

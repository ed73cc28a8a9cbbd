"""Encoder checkpoints: ``model.safetensors`` plus ``config.json``. Nothing is ever unpickled.

    save_encoder(encoder, "runs/mae", training={"dataset": "data/pickplace", "steps": 2000})
    encoder = load_encoder("runs/mae")                 # a directory with both files
    encoder = load_encoder("runs/mae", expect_id="mae", expect_views=["front"])

``config.json`` holds the encoder id, its constructor arguments (architecture and
hyperparameters), what it was trained on, the mvbench version, and the weights' SHA-256 (the
``weights_hash`` that result rows cite).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

from mvbench.encoders.base import FrozenEncoder
from mvbench.errors import MvbenchError

WEIGHTS = "model.safetensors"
CONFIG = "config.json"
_PICKLE_SUFFIXES = (".pt", ".pth", ".pkl", ".pickle", ".ckpt", ".bin")


def weights_hash(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_encoder(encoder: FrozenEncoder, directory: str | os.PathLike, training: dict[str, Any] | None = None) -> Path:
    """Write the encoder's weights and config into ``directory`` (atomically, file by file)."""
    from safetensors.torch import save_file

    import mvbench

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    tmp = d / (WEIGHTS + ".tmp")
    state = {k: v.detach().cpu().contiguous() for k, v in encoder.state_dict().items()}
    save_file(state, str(tmp))
    os.replace(tmp, d / WEIGHTS)
    config = {
        "id": encoder.id,
        "config": encoder.config(),
        "feature_dim": encoder.feature_dim,
        "views": list(encoder.views) if encoder.views else None,
        "image_size": encoder.image_size,
        "training": training or {},
        "mvbench_version": mvbench.__version__,
        "weights_hash": weights_hash(d / WEIGHTS),
    }
    tmp = d / (CONFIG + ".tmp")
    tmp.write_text(json.dumps(config, indent=2, sort_keys=True))
    os.replace(tmp, d / CONFIG)
    return d


def read_config(path: str | os.PathLike) -> dict[str, Any]:
    d = _checkpoint_dir(path)
    return json.loads((d / CONFIG).read_text())


def _checkpoint_dir(path: str | os.PathLike) -> Path:
    p = Path(path)
    if p.suffix.lower() in _PICKLE_SUFFIXES:
        raise MvbenchError(
            f"refusing {str(p)!r}: mvbench loads only safetensors checkpoints (a directory with {WEIGHTS} and "
            f"{CONFIG}); pickle files can run code when loaded"
        )
    d = p.parent if p.name in (WEIGHTS, CONFIG) else p
    for name in (WEIGHTS, CONFIG):
        if not (d / name).exists():
            raise MvbenchError(f"{str(d)!r} is not an encoder checkpoint (no {name})")
    return d


def load_encoder(path: str | os.PathLike, expect_id: str | None = None, expect_views=None,
                 expect_image_size: int | None = None) -> FrozenEncoder:  # fmt: skip
    """Rebuild an encoder from a checkpoint; a config that does not match what is expected is an error."""
    from safetensors.torch import load_file

    from mvbench.encoders.registry import build_encoder

    d = _checkpoint_dir(path)
    cfg = json.loads((d / CONFIG).read_text())
    if expect_id is not None and cfg["id"] != expect_id:
        raise MvbenchError(f"checkpoint {str(d)!r} holds encoder {cfg['id']!r}, not {expect_id!r}")
    if expect_image_size is not None and cfg["image_size"] != expect_image_size:
        raise MvbenchError(
            f"checkpoint {str(d)!r} was trained on {cfg['image_size']}px images, not {expect_image_size}px"
        )
    if expect_views is not None and cfg["views"] is not None:
        missing = [v for v in expect_views if v not in cfg["views"]]
        if missing:
            raise MvbenchError(f"checkpoint {str(d)!r} covers views {', '.join(cfg['views'])}, not {missing[0]!r}")
    encoder = build_encoder(cfg["id"], **cfg["config"])
    state = load_file(str(d / WEIGHTS))
    try:
        encoder.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise MvbenchError(f"checkpoint {str(d)!r} does not fit encoder {cfg['id']!r} as configured: {first}") from exc
    encoder.weights_hash = cfg["weights_hash"]
    return encoder

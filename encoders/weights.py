"""Encoder checkpoints: ``model.safetensors`` plus ``config.json``. Nothing is ever unpickled.

    save_encoder(encoder, "runs/mae", training={"dataset": "data/pickplace", "steps": 2000})
    encoder = load_encoder("runs/mae")                 # a directory with both files
    encoder = load_encoder("runs/mae", expect_id="mae", expect_views=["front"])

``config.json`` holds the encoder id, its constructor arguments (architecture and
hyperparameters), what it was trained on, the mvbench version, and the weights' SHA-256. Loading
hashes the bytes it actually loads and refuses a checkpoint whose ``config.json`` records another
hash (weights replaced after the checkpoint was written, or the two files copied from different
checkpoints), so the ``weights_hash`` that result rows and feature caches cite is always that of the
weights used. A broken ``config.json`` or a ``model.safetensors`` that is not one is one clear error.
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
#: The keys of ``config.json`` that loading needs, and their JSON types (``None``: null is allowed).
_REQUIRED = {"id": (str,), "config": (dict,), "views": (list, type(None)), "image_size": (int,),
             "weights_hash": (str,)}  # fmt: skip
_JSON_TYPES = {str: "a string", dict: "an object", list: "a list", int: "an integer", type(None): "null"}


def weights_hash(path: str | os.PathLike) -> str:
    """SHA-256 of a weights file's bytes (what ``config.json`` records and result rows cite)."""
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
    """A checkpoint's ``config.json``, checked (see :func:`_checked_config`)."""
    return _checked_config(_checkpoint_dir(path) / CONFIG)


def _checked_config(path: Path) -> dict[str, Any]:
    """``config.json`` as a dict with every key loading needs, of the right type; anything else (not
    JSON, another program's config, a key missing) is one line naming the file and what is wrong."""
    try:
        cfg = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise MvbenchError(f"{str(path)!r} is not an mvbench encoder checkpoint config: not a text file") from None
    except json.JSONDecodeError as exc:
        raise MvbenchError(f"{str(path)!r} is not valid JSON ({exc}); it should be the checkpoint's config") from None
    if not isinstance(cfg, dict):
        raise MvbenchError(f"{str(path)!r} is not an mvbench encoder checkpoint config: a JSON {type(cfg).__name__}, "
                           "not an object")  # fmt: skip
    if "id" not in cfg and "weights_hash" not in cfg:  # neither mark of save_encoder: someone else's config
        keys = ", ".join(sorted(map(str, cfg))[:5]) or "none"
        raise MvbenchError(f"{str(path)!r} is not an mvbench encoder checkpoint config (no 'id' or 'weights_hash'; "
                           f"its keys: {keys}); write checkpoints with mvbench pretrain or save_encoder")  # fmt: skip
    missing = [k for k in _REQUIRED if k not in cfg]
    if missing:
        raise MvbenchError(f"{str(path)!r} lacks {', '.join(map(repr, missing))}; it is not a complete mvbench "
                           "encoder checkpoint config")  # fmt: skip
    for key, types in _REQUIRED.items():
        if not isinstance(cfg[key], types) or isinstance(cfg[key], bool):  # bool: an int to Python, not to JSON
            want = " or ".join(_JSON_TYPES[t] for t in types)
            raise MvbenchError(f"{str(path)!r}: {key!r} must be {want}, got {cfg[key]!r}")
    return cfg


def _load_weights(path: Path) -> tuple[dict, str]:
    """The tensors of a safetensors file and the SHA-256 of exactly the bytes they were read from."""
    from safetensors import SafetensorError
    from safetensors.torch import load

    data = path.read_bytes()
    try:
        state = load(data)
    except SafetensorError as exc:  # e.g. a pickle saved under the safetensors name
        raise MvbenchError(f"{str(path)!r} is not a safetensors file ({exc}); mvbench never unpickles") from None
    return state, hashlib.sha256(data).hexdigest()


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


def load_encoder(path: str | os.PathLike, expect_id: str | tuple[str, ...] | None = None, expect_views=None,
                 expect_image_size: int | None = None) -> FrozenEncoder:  # fmt: skip
    """Rebuild an encoder from a checkpoint; a config that does not match what is expected is an error
    (``expect_id``: an encoder id, or the ids any of which the checkpoint may hold).

    The encoder's ``weights_hash`` is the SHA-256 of the weights file's bytes as loaded; a checkpoint
    whose ``config.json`` records another hash is refused (see the module docstring).
    """
    from mvbench.encoders.registry import build_encoder

    d = _checkpoint_dir(path)
    cfg_path = d / CONFIG
    cfg = _checked_config(cfg_path)
    expected = (expect_id,) if isinstance(expect_id, str) else expect_id
    if expected is not None and cfg["id"] not in expected:
        raise MvbenchError(f"checkpoint {str(cfg_path)!r} holds encoder {cfg['id']!r}, not {' or '.join(map(repr, expected))}")
    if expect_image_size is not None and cfg["image_size"] != expect_image_size:
        raise MvbenchError(
            f"checkpoint {str(d)!r} was trained on {cfg['image_size']}px images, not {expect_image_size}px"
        )
    if expect_views is not None and cfg["views"] is not None:
        missing = [v for v in expect_views if v not in cfg["views"]]
        if missing:
            raise MvbenchError(f"checkpoint {str(d)!r} covers views {', '.join(cfg['views'])}, not {missing[0]!r}")
    try:
        encoder = build_encoder(cfg["id"], **cfg["config"])
    except MvbenchError as exc:  # an id this registry does not know, or arguments its class does not take
        raise MvbenchError(f"checkpoint {str(cfg_path)!r}: {exc}") from None
    state, actual = _load_weights(d / WEIGHTS)
    if actual != cfg["weights_hash"]:
        raise MvbenchError(
            f"{str(d / WEIGHTS)!r} has SHA-256 {actual[:12]}…, but {str(cfg_path)!r} records "
            f"{cfg['weights_hash'][:12]}… (weights replaced after the checkpoint was written, or the files of two "
            "checkpoints mixed); save the checkpoint again with its weights, or restore the weights it describes"
        )
    try:
        encoder.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[0]
        raise MvbenchError(f"checkpoint {str(d)!r} does not fit encoder {cfg['id']!r} as configured: {first}") from exc
    encoder.weights_hash = actual  # the hash of what was loaded, never only what a file claims
    return encoder

"""Load the encoder an evaluation or probe uses: by id or checkpoint, frozen, with a weights hash.

    enc = load_frozen("random-cnn")                              # a built-in that needs no training
    enc = load_frozen("vipila", checkpoint="runs/vipila")        # a pretrained one
    enc.weights_hash                                             # cited by every result row

Encoders that must be pretrained (``mvbench pretrain``) need a checkpoint; a checkpoint of another
encoder, or for other views or image size, is an error.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence

import numpy as np

from mvbench.encoders.base import FrozenEncoder
from mvbench.encoders.registry import build_encoder, encoder_class
from mvbench.errors import MvbenchError


def state_hash(encoder: FrozenEncoder) -> str:
    """sha256 over the encoder's id, config and every tensor of its state (for encoders without a file)."""
    h = hashlib.sha256(json.dumps({"id": encoder.id, "config": encoder.config()}, sort_keys=True).encode())
    for name, t in sorted(encoder.state_dict().items()):
        h.update(name.encode())
        h.update(np.ascontiguousarray(t.detach().cpu().numpy()).tobytes())
    return h.hexdigest()


def load_frozen(encoder: str, checkpoint: str | None = None, views: Sequence[str] | None = None,
                image_size: int | None = None) -> FrozenEncoder:  # fmt: skip
    """The frozen encoder ``encoder`` (an id, ``module:Class`` or ``file.py:Class``), ready for ``encode``."""
    from mvbench.encoders.weights import load_encoder
    from mvbench.pretrain import Pretrainable

    cls = encoder_class(encoder)  # unknown ids: did-you-mean error
    if checkpoint:
        enc = load_encoder(checkpoint, expect_id=cls.id, expect_views=views, expect_image_size=image_size)
    elif issubclass(cls, Pretrainable):
        raise MvbenchError(
            f"encoder {encoder!r} must be pretrained: pass --checkpoint DIR (made by `mvbench pretrain --encoder "
            f"{encoder} --dataset DATA --out DIR`)"
        )
    else:
        enc = build_encoder(encoder)
        enc.weights_hash = state_hash(enc)
    if views is not None:
        enc.check_views(list(views))
    if image_size is not None and enc.image_size != image_size:
        raise MvbenchError(f"encoder {encoder!r} expects {enc.image_size}px images, not {image_size}px")
    return enc.freeze()

"""Load the encoder an evaluation or probe uses: by id or checkpoint, frozen, with a weights hash.

    enc = load_frozen("random-cnn")                              # a built-in that needs no training
    enc = load_frozen("vipila", checkpoint="runs/vipila")        # a pretrained one
    enc.weights_hash                                             # cited by every result row

Encoders that must be pretrained (``mvbench pretrain``) need a checkpoint; a checkpoint of another
encoder, or for other views or image size, is an error. :func:`check_input` says so from the class
and the checkpoint's ``config.json`` alone, before anything is built, pretrained or collected
(``mvbench evaluate`` and ``probe`` call it first).
"""

from __future__ import annotations

import hashlib
import inspect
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


def declared_input(cls: type[FrozenEncoder], checkpoint: str | None = None) -> tuple[tuple[str, ...] | None, int | None]:
    """(views, image size) that ``cls`` will accept, known without building or pretraining it; None: any, or
    not known before pretraining.

    A checkpoint's ``config.json`` records both. Otherwise they are what the class declares: its
    constructor's defaults for ``views`` and ``image_size`` where it takes them, else its class
    attributes. A default checkpoint (:mod:`mvbench.train.quick`) is pretrained on ``front, wrist`` demos
    rendered at ``--width``: its views are the constructor's default (MV-MAE's is exactly those two),
    and its image size is the constructor's default only when the class builds itself from that
    constructor (``Pretrainable.from_demos``); an encoder with its own ``from_demos`` may size itself
    from the demos (TCN and VANP do), so its size is not known until it is pretrained.
    """
    if checkpoint:
        from mvbench.encoders.weights import read_config

        cfg = read_config(checkpoint)
        views = cfg["views"]
        return (tuple(views) if views is not None else None), int(cfg["image_size"])
    params = inspect.signature(cls.__init__).parameters
    views = params["views"].default if "views" in params else cls.views
    size = params["image_size"].default if "image_size" in params else cls.image_size
    if views is inspect.Parameter.empty:  # a required argument: only a checkpoint can say
        views = None
    if size is inspect.Parameter.empty or (_pretrainable(cls) and _own_from_demos(cls)):
        size = None
    return (tuple(views) if views is not None else None), (None if size is None else int(size))


def _own_from_demos(cls: type) -> bool:
    """Whether ``cls`` builds itself for a dataset with its own ``from_demos`` (it may read the demos' size)."""
    from mvbench.encoders.base import Pretrainable

    return cls.from_demos.__func__ is not Pretrainable.from_demos.__func__


def check_input(encoder: str, checkpoint: str | None, views: Sequence[str], image_size: int | None) -> type[FrozenEncoder]:
    """Refuse, before anything is built, pretrained or collected, views or an image size that the encoder
    (or its checkpoint) cannot encode; returns the encoder class."""
    cls = encoder_class(encoder)  # unknown ids: did-you-mean error
    if checkpoint:
        from mvbench.encoders.weights import read_config

        held = read_config(checkpoint)["id"]
        weights_of = getattr(cls, "weights_of", None)  # supervised-state-head reads supervised-state's checkpoints
        if held not in (cls.id, weights_of):
            wanted = repr(cls.id) + (f" or {weights_of!r}" if weights_of else "")
            raise MvbenchError(f"checkpoint {str(checkpoint)!r} holds encoder {held!r}, not {wanted}")
    have_views, have_size = declared_input(cls, checkpoint)
    source = f"checkpoint {str(checkpoint)!r}" if checkpoint else f"encoder {encoder!r}" + (
        " (its default checkpoint)" if _pretrainable(cls) else "")
    if have_views is not None:
        missing = [v for v in views if v not in have_views]
        if missing:
            hint = "" if checkpoint or not _pretrainable(cls) else " or a --checkpoint pretrained on the views you need"
            raise MvbenchError(f"{source} covers views {', '.join(have_views)} only, not {missing[0]!r}; "
                               f"choose views among them{hint}")  # fmt: skip
    if image_size is not None and have_size is not None and image_size != have_size:
        raise MvbenchError(f"{source} expects {have_size}px images, not {image_size}px; use --width {have_size}"
                           + ("" if checkpoint or not _pretrainable(cls) else
                              f" or a --checkpoint pretrained with --set image_size={image_size}"))  # fmt: skip
    return cls


def identity_id(encoder: str) -> str:
    """The encoder as a cell's identity names it: an adapter id's weights path (``torchvision:resnet18@PATH``) is
    left out, since the weights hash beside it names the file's content (a key never holds a path)."""
    prefix, sep, rest = encoder.partition(":")
    if sep and prefix in ("torchvision", "timm") and "@" in rest:
        return f"{prefix}:{rest.split('@', 1)[0]}"
    return encoder


def check_init_seed(encoder: str, cls: type[FrozenEncoder], checkpoint: str | None, seed: int) -> None:
    """Refuse an ``init_seed`` that would not be used: with a checkpoint (its weights are fixed), or for a class
    whose constructor takes no ``seed``."""
    from mvbench import checks

    checks.seed("--init-seed", seed)
    if checkpoint or _pretrainable(cls):
        raise MvbenchError(f"--init-seed {seed} seeds an encoder built without a checkpoint; {encoder!r} is "
                           "loaded from one: vary its pretraining seed instead")  # fmt: skip
    if "seed" not in inspect.signature(cls.__init__).parameters:
        raise MvbenchError(f"encoder {encoder!r} takes no seed (nothing in it is random): drop --init-seed {seed}")


def _pretrainable(cls: type) -> bool:
    from mvbench.encoders.base import Pretrainable

    return issubclass(cls, Pretrainable)


def load_frozen(encoder: str, checkpoint: str | None = None, views: Sequence[str] | None = None,
                image_size: int | None = None, task=None, init_seed: int | None = None) -> FrozenEncoder:  # fmt: skip
    """The frozen encoder ``encoder`` (an id, ``module:Class`` or ``file.py:Class``), ready for ``encode``;
    one without weights is built for ``task`` (a TaskSpec; :meth:`FrozenEncoder.task_config`) when given, with
    ``seed=init_seed`` when that is given (:func:`check_init_seed`)."""
    from mvbench.encoders.base import Pretrainable
    from mvbench.encoders.weights import load_encoder

    cls = encoder_class(encoder)  # unknown ids: did-you-mean error
    if checkpoint:
        source = getattr(cls, "weights_of", None)  # a view of another encoder's checkpoints
        enc = load_encoder(checkpoint, expect_id=(cls.id, source) if source else cls.id, expect_views=views,
                           expect_image_size=image_size)  # fmt: skip
        if not isinstance(enc, cls):
            enc = cls.from_encoder(enc)
    elif issubclass(cls, Pretrainable):
        raise MvbenchError(
            f"encoder {encoder!r} must be pretrained: pass --checkpoint DIR (made by `mvbench pretrain --encoder "
            f"{encoder} --dataset DATA --out DIR`)"
        )
    else:
        if init_seed is not None:
            check_init_seed(encoder, cls, checkpoint, init_seed)
        kwargs = {**(cls.task_config(task) if task is not None else {}), **({} if init_seed is None else {"seed": init_seed})}
        enc = build_encoder(encoder, **kwargs)
        # an encoder loaded from a weights file of its own (imagenet-effnet-lite0, torchvision:/timm: adapters)
        # names that file's sha256; any other is hashed from its state
        enc.weights_hash = getattr(enc, "weights_hash", None) or state_hash(enc)
    if views is not None:
        enc.check_views(list(views))
    if image_size is not None and enc.image_size != image_size:
        raise MvbenchError(f"encoder {encoder!r} expects {enc.image_size}px images, not {image_size}px")
    return enc.freeze()

"""One registry of encoders: built-in ids, ``module:Class`` targets, and third-party entry points.

    build_encoder("random-cnn")                       # a built-in id
    build_encoder("my_pkg.enc:MyEncoder")             # a user's class, by import path
    build_encoder("path/to/my_encoder.py:MyEncoder")  # a user's file
    build_encoder("torchvision:resnet18@w.pth")       # a model a user has: family, name, local weights
    # third-party packages: [project.entry-points."mvbench.encoders"] my-enc = "my_pkg.enc:MyEncoder"

An adapter id (``torchvision:…``, ``timm:…``) is a model of that family with weights from a local file.
Targets are imported only when asked for. Unknown ids say "did you mean" and list the known ones.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from mvbench.encoders.base import FrozenEncoder
from mvbench.errors import MvbenchError, unknown

ENTRY_POINT_GROUP = "mvbench.encoders"

#: Built-in encoders: id -> "module:Class" (lazy).
BUILTIN: dict[str, str] = {
    "state": "mvbench.encoders.baselines:StateEncoder",
    "pixels": "mvbench.encoders.baselines:PixelsEncoder",
    "random-cnn": "mvbench.encoders.baselines:RandomCNNEncoder",
    "blind": "mvbench.encoders.baselines:BlindEncoder",
    "mae": "mvbench.encoders.mae:MAEEncoder",
    "mv-mae": "mvbench.encoders.mvmae:MVMAEEncoder",
    "mv-mae-front-left-right": "mvbench.encoders.mvmae_variants:MVMAEFrontLeftRightEncoder",
    "mv-mae-mask50": "mvbench.encoders.mvmae_variants:MVMAEMask50Encoder",
    "mv-mae-mask75": "mvbench.encoders.mvmae_variants:MVMAEMask75Encoder",
    "mv-mae-mask95": "mvbench.encoders.mvmae_variants:MVMAEMask95Encoder",
    "tcn": "mvbench.encoders.tcn:TCNEncoder",
    "vanp": "mvbench.encoders.vanp:VANPEncoder",
    "vipila": "mvbench.encoders.vipila:ViPILAEncoder",
    "vipila-self-view": "mvbench.encoders.vipila:ViPILASelfViewEncoder",
    "vipila-pair-only": "mvbench.encoders.vipila:ViPILAPairOnlyEncoder",
    "supervised-state": "mvbench.encoders.supervised_state:SupervisedStateEncoder",
    "supervised-state-head": "mvbench.encoders.supervised_state:SupervisedStateHeadEncoder",
    "imagenet-effnet-lite0": "mvbench.encoders.imagenet:EfficientNetLite0Encoder",
}

#: Model families a user may already have, by id prefix: ``FAMILY:NAME@PATH`` builds the family's model NAME
#: with the state dict in the local file PATH (nothing is downloaded; :mod:`mvbench.encoders.adapters`).
ADAPTERS: dict[str, str] = {
    "torchvision": "mvbench.encoders.adapters:TorchvisionEncoder",
    "timm": "mvbench.encoders.adapters:TimmEncoder",
}


def _plugins() -> dict[str, str]:
    found = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        if ep.name in BUILTIN:
            raise MvbenchError(f"entry point {ep.name!r} ({ep.value}) clashes with a built-in encoder id")
        found[ep.name] = ep.value
    return found


def known_encoders() -> dict[str, str]:
    """Every id the registry can build: built-ins and installed plugins."""
    return {**BUILTIN, **_plugins()}


def _import_target(target: str) -> type:
    module_name, _, attr = target.rpartition(":")
    if not module_name or not attr:
        raise MvbenchError(f"encoder target {target!r} must look like 'module:Class' or 'file.py:Class'")
    if module_name.endswith(".py"):
        path = Path(module_name)
        if not path.exists():
            raise MvbenchError(f"encoder file {module_name!r} does not exist")
        spec = importlib.util.spec_from_file_location(f"mvbench_user_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    else:
        try:
            module = importlib.import_module(module_name)
        except ImportError as exc:
            raise MvbenchError(f"cannot import encoder module {module_name!r}: {exc}") from exc
    cls = getattr(module, attr, None)
    if not (isinstance(cls, type) and issubclass(cls, FrozenEncoder)):
        raise MvbenchError(f"{target!r} is not a FrozenEncoder subclass")
    return cls


def _adapter(name: str) -> tuple[type[FrozenEncoder], dict[str, Any]] | None:
    """For a ``FAMILY:NAME@PATH`` id, its class and the constructor arguments the id gives (checked)."""
    family, sep, _ = name.partition(":")
    if not sep or family not in ADAPTERS:
        return None
    cls = _import_target(ADAPTERS[family])
    return cls, cls.arguments(name)


def encoder_class(name: str) -> type[FrozenEncoder]:
    """The class behind an id, a ``FAMILY:NAME@PATH`` adapter or a ``module:Class`` target."""
    known = known_encoders()
    if name in known:
        return _import_target(known[name])
    adapter = _adapter(name)
    if adapter:
        return adapter[0]
    if ":" in name:
        return _import_target(name)
    raise unknown("encoder", name, known)


def build_encoder(name: str, **config: Any) -> FrozenEncoder:
    """A fresh (untrained) encoder from an id or target and its constructor arguments."""
    adapter = _adapter(name) if name not in known_encoders() else None
    cls, config = (adapter[0], {**adapter[1], **config}) if adapter else (encoder_class(name), config)
    try:
        return cls(**config)
    except TypeError as exc:
        raise MvbenchError(f"bad arguments for encoder {name!r}: {exc}") from exc

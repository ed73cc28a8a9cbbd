"""Encoders a user already has: a torchvision or timm model with weights from a local file, frozen.

    mvbench evaluate --encoder torchvision:resnet50@weights/r3m_resnet50.pth ...
    mvbench evaluate --encoder timm:vit_small_patch14_dinov2.lvd142m@weights/dinov2_vits14.safetensors ...
    build_encoder("torchvision:resnet18@w.pth")        # the same id in Python

The id is ``FAMILY:NAME@PATH``: the family's model ``NAME`` is built with random weights
(``torchvision.models.get_model(NAME, weights=None)``, ``timm.create_model(NAME, pretrained=False)``: nothing is
ever downloaded), then the state dict in ``PATH`` is loaded into it strictly: every key of the file goes into the
model and every tensor of the model comes from the file, or it is one line naming the first keys that do not fit.
``PATH`` is a ``.safetensors`` file or a ``torch.save``'d state dict, read with ``torch.load(weights_only=True)``
(:func:`mvbench.encoders.imagenet.read_state_dict`). A file with the classifier's weights and one without them
both load: the classifier is removed either way, and the features are its input, the penultimate layer
(torchvision: the last ``nn.Linear`` of the model's ``fc``, ``head``, ``heads`` or ``classifier`` becomes an
identity; timm: ``reset_classifier(0)``, as ``num_classes=0`` does). ``weights_hash`` is the file's SHA-256.

Preprocessing is the family's for that model: the input size and mean/std of torchvision's default weights for
``NAME`` (its ``transforms()``: the crop size, ImageNet's statistics), or timm's
``timm.data.resolve_data_config`` for the model. The env's images are resized to that size (bilinear,
antialiased; no resize-then-crop, which would cut the edges off a robot's view).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn

from mvbench.encoders.imagenet import IMAGENET_MEAN, IMAGENET_STD, ResizedImageEncoder, load_strict, read_state_dict
from mvbench.errors import MvbenchError


class ExternalEncoder(ResizedImageEncoder):
    """A model of an installed family (``family``: the package to import) with weights from a local file."""

    family: ClassVar[str] = ""
    install: ClassVar[str] = ""
    """What to install when the family's package is missing (said in the error)."""
    code_version = 1

    def __init__(self, model: str, weights: str, image_size: int = 64):
        super().__init__()
        self.model_name, self.weights = str(model), str(weights)
        self.id = f"{self.family}:{self.model_name}@{self.weights}"
        lib = self.library(self.id)
        net = self.build(lib)
        net.eval()
        state, self.weights_hash = read_state_dict(self.weights)
        head = self.head_keys(net)
        if head and not head & state.keys():  # a backbone saved without its classifier
            self.remove_head(net)
        load_strict(net, state, self.weights, f"{self.family} model {self.model_name!r}")
        self.remove_head(net)
        self.net = net
        input_size, mean, std = self.input_config(lib, net)
        self._set_input(image_size, input_size, mean, std)
        with torch.no_grad():
            out = self.net(torch.zeros(1, 3, self.input_size, self.input_size))
        if not isinstance(out, torch.Tensor) or out.ndim != 2:
            got = tuple(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
            raise MvbenchError(f"{self.family} model {self.model_name!r} without its classifier gives {got}, not "
                               "(batch, features); mvbench cannot use it as an encoder")  # fmt: skip
        self.feature_dim = int(out.shape[1])

    def config(self) -> dict[str, Any]:
        return {"image_size": self.image_size}  # the model and the weights file are in the id

    @classmethod
    def arguments(cls, name: str) -> dict[str, str]:
        """``{"model", "weights"}`` from an id ``FAMILY:NAME@PATH``; a malformed id, a missing file or a missing
        package is one line, before anything is built."""
        rest = name.partition(":")[2]
        model, sep, weights = rest.partition("@")  # model names have no '@'; a path may
        if not model or not sep or not weights:
            raise MvbenchError(f"encoder {name!r} must look like '{cls.family}:MODEL@PATH', e.g. "
                               f"'{cls.family}:resnet18@weights/resnet18.pth' (a local state dict: .pth or "
                               ".safetensors; nothing is downloaded)")  # fmt: skip
        if not Path(weights).is_file():
            raise MvbenchError(f"encoder {name!r}: weights file {weights!r} does not exist")
        cls.library(name)
        return {"model": model, "weights": weights}

    @classmethod
    def library(cls, name: str):
        """The family's package, imported (a missing one is one line saying what to install)."""
        try:
            return importlib.import_module(cls.family)
        except ImportError as exc:
            raise MvbenchError(f"encoder {name!r} needs {cls.family}, which does not import here ({exc}); "
                               f"{cls.install}") from None  # fmt: skip

    def head_keys(self, net: nn.Module) -> set[str]:
        """The state-dict keys of the classifier that :meth:`remove_head` removes."""
        raise NotImplementedError

    def build(self, lib) -> nn.Module:
        """The family's model ``self.model_name`` with random weights and its classifier."""
        raise NotImplementedError

    def remove_head(self, net: nn.Module) -> None:
        """Make the model's output the classifier's input (no-op when already done)."""
        raise NotImplementedError

    def input_config(self, lib, net: nn.Module) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
        """(input size, mean, std) for the model."""
        raise NotImplementedError


def _keys_under(net: nn.Module, prefixes: list[str]) -> set[str]:
    return {k for k in net.state_dict() for p in prefixes if k.startswith(p + ".")}


class TorchvisionEncoder(ExternalEncoder):
    """``torchvision:NAME@PATH``: ``torchvision.models.get_model(NAME, weights=None)`` with PATH's state dict."""

    family = "torchvision"
    install = "pip install torchvision (the build that matches your torch)"
    code_version = 1
    HEADS = ("fc", "head", "heads", "classifier")

    def build(self, lib) -> nn.Module:
        import torchvision.models

        try:
            net = torchvision.models.get_model(self.model_name, weights=None)
        except ValueError as exc:  # "Unknown model ..."
            raise MvbenchError(f"torchvision has no model {self.model_name!r} ({exc}); torchvision.models.list_models()"
                               " lists them") from None  # fmt: skip
        self._head = self._find_head(net)
        return net

    def _find_head(self, net: nn.Module) -> str:
        for attr in self.HEADS:
            module = getattr(net, attr, None)
            if isinstance(module, nn.Module):
                linears = [n for n, m in module.named_modules() if isinstance(m, nn.Linear)]
                if linears:
                    return attr if linears[-1] == "" else f"{attr}.{linears[-1]}"
        raise MvbenchError(f"torchvision model {self.model_name!r} has no nn.Linear classifier under "
                           f"{', '.join(self.HEADS)}; mvbench cannot tell its penultimate layer")  # fmt: skip

    def head_keys(self, net: nn.Module) -> set[str]:
        return _keys_under(net, [self._head])

    def remove_head(self, net: nn.Module) -> None:
        parent, _, name = self._head.rpartition(".")
        setattr(net.get_submodule(parent), name, nn.Identity())

    def input_config(self, lib, net: nn.Module) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
        import torchvision.models

        try:  # the default weights' metadata (no download): e.g. crop 224 for resnet, 299 for inception_v3
            t = torchvision.models.get_model_weights(self.model_name).DEFAULT.transforms()
            return int(t.crop_size[0]), tuple(t.mean), tuple(t.std)
        except (AttributeError, KeyError, TypeError, ValueError):  # no classification weights to read it from
            return 224, IMAGENET_MEAN, IMAGENET_STD


class TimmEncoder(ExternalEncoder):
    """``timm:NAME@PATH``: ``timm.create_model(NAME, pretrained=False)`` with PATH's state dict, then
    ``reset_classifier(0)`` (what ``num_classes=0`` builds)."""

    family = "timm"
    install = "pip install timm (it needs torchvision: the build that matches your torch)"
    code_version = 1

    def build(self, lib) -> nn.Module:
        try:
            return lib.create_model(self.model_name, pretrained=False)
        except RuntimeError as exc:  # "Unknown model (...)"
            raise MvbenchError(
                f"timm has no model {self.model_name!r} ({exc}); timm.list_models() lists them"
            ) from None

    def head_keys(self, net: nn.Module) -> set[str]:
        heads = net.get_classifier()
        heads = heads if isinstance(heads, tuple) else (heads,)  # distilled models have two
        names = [n for n, m in net.named_modules() if any(m is h for h in heads) and n]
        return _keys_under(net, names)

    def remove_head(self, net: nn.Module) -> None:
        net.reset_classifier(0)

    def input_config(self, lib, net: nn.Module) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
        import timm.data

        cfg = timm.data.resolve_data_config({}, model=net)
        _, height, width = cfg["input_size"]
        if height != width:
            raise MvbenchError(
                f"timm model {self.model_name!r} takes {height}x{width} images; mvbench feeds square ones"
            )
        return int(height), tuple(cfg["mean"]), tuple(cfg["std"])

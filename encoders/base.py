"""The frozen-encoder contract every mvbench encoder implements.

An encoder maps a batch of observations to features::

    out = encoder.encode({"front": uint8 (B, H, W, 3), "wrist": ...})
    out.per_view["front"]   # float32 (B, feature_dim)
    out.fused               # float32 (B, fused_dim(views)): the views' features, fused

The harness calls :meth:`FrozenEncoder.freeze` (eval mode, no gradients) and never trains it.
Encoders that need the privileged simulator state (the ``state`` oracle) read
``batch["privileged_state"]`` instead of images. Latent-action encoders (ViPILA) subclass
:class:`LatentActionEncoder` and add ``latent_action(o_t, o_t_plus_k) -> z``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import nn

from mvbench.errors import MvbenchError

if TYPE_CHECKING:
    from mvbench.data.demos import DemoData

PRIVILEGED = "privileged_state"


def to_unit_float(images: torch.Tensor) -> torch.Tensor:
    """uint8 images with channels last ``(..., H, W, 3)`` -> float32 ``(..., 3, H, W)`` in [0, 1]."""
    return images.movedim(-1, -3).float() / 255.0


@dataclass
class EncoderOutput:
    """What :meth:`FrozenEncoder.encode` returns."""

    per_view: dict[str, torch.Tensor]
    """Features of each view, ``(B, feature_dim)``, float32 (empty for image-free encoders)."""
    fused: torch.Tensor
    """All views' features fused into one vector per sample, ``(B, fused_dim)``, float32."""


class FrozenEncoder(nn.Module):
    """Base class: a small, named, frozen feature extractor.

    Subclasses set :attr:`id`, :attr:`feature_dim` and implement :meth:`encode_view` (one view's
    images to features); they may override :meth:`fuse` (default: concatenate the views in the
    order given) and :meth:`encode` (e.g. to see all views at once).
    """

    id: ClassVar[str] = ""
    """Registry id, e.g. ``"random-cnn"``."""
    code_version: ClassVar[int] = 1
    """Version of this class's code. Bump it in the same change whenever an edit can move a number: the
    features it computes from given weights, or the weights ``mvbench pretrain`` trains. Cells, cached
    features and default checkpoints are keyed by it (with the versions of the classes it builds on,
    :func:`mvbench.versions.code_version`), so nothing the old code computed is reused. This one covers the
    shared preprocessing, encoding and fusion below; every registered encoder sets its own."""
    views: tuple[str, ...] | None = None
    """Views it expects (None: any view)."""
    image_size: int = 64
    """Square input resolution it expects."""
    feature_dim: int = 0
    """Length of one view's feature vector."""

    def config(self) -> dict[str, Any]:
        """The constructor arguments that rebuild this encoder (stored next to its weights)."""
        return {}

    @classmethod
    def task_config(cls, task) -> dict[str, Any]:
        """Constructor arguments an encoder without weights takes from the task it is used on (a
        :class:`mvbench.envs.contract.TaskSpec`); e.g. the ``state`` oracle's input size. Default: none."""
        return {}

    # ------------------------------------------------------------------ preprocessing
    def preprocess(self, images: np.ndarray | torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, H, W, 3)`` -> float32 ``(B, 3, H, W)`` in [0, 1] on this encoder's device."""
        x = torch.as_tensor(np.asarray(images) if not isinstance(images, torch.Tensor) else images)
        if x.dtype != torch.uint8 or x.ndim != 4 or x.shape[-1] != 3:
            raise MvbenchError(f"encoder {self.id!r} expects uint8 images (B, H, W, 3), got {x.dtype} {tuple(x.shape)}")
        if x.shape[1] != self.image_size or x.shape[2] != self.image_size:
            raise MvbenchError(
                f"encoder {self.id!r} expects {self.image_size}x{self.image_size} images, got "
                f"{x.shape[1]}x{x.shape[2]}; render the env at that size"
            )
        return to_unit_float(x.to(self.device))

    @property
    def device(self) -> torch.device:
        for p in self.parameters():
            return p.device
        for b in self.buffers():
            return b.device
        return torch.device("cpu")

    # ------------------------------------------------------------------ encoding
    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        """Preprocessed images of one view ``(B, 3, H, W)`` -> ``(B, feature_dim)``."""
        raise NotImplementedError

    def fuse(self, per_view: Mapping[str, torch.Tensor], order: Sequence[str]) -> torch.Tensor:
        return torch.cat([per_view[v] for v in order], dim=-1)

    def fused_dim(self, views: Sequence[str]) -> int:
        return self.feature_dim * len(views)

    def check_views(self, views: Sequence[str]) -> None:
        if self.views is not None:
            missing = [v for v in views if v not in self.views]
            if missing:
                raise MvbenchError(
                    f"encoder {self.id!r} was built for views {', '.join(self.views)}; it cannot encode {missing[0]!r}"
                )

    def encode(self, batch: Mapping[str, Any]) -> EncoderOutput:
        """Features of a batch ``{view: uint8 (B, H, W, 3)}`` (views in the order given)."""
        order = [k for k in batch if k != PRIVILEGED]
        if not order:
            raise MvbenchError(f"encoder {self.id!r} needs at least one view in the batch")
        self.check_views(order)
        per_view = {v: self.encode_view(self.preprocess(batch[v]), v) for v in order}
        return EncoderOutput(per_view, self.fuse(per_view, order))

    # ------------------------------------------------------------------ freezing
    def freeze(self) -> FrozenEncoder:
        """Eval mode and no gradients, for good (what the harness does before using it)."""
        self.eval()
        for p in self.parameters():
            p.requires_grad_(False)
        return self


class LatentActionEncoder(FrozenEncoder):
    """An encoder that also infers a latent action between two frames of one view."""

    latent_dim: int = 0

    def latent_action(self, o_t: np.ndarray, o_t_plus_k: np.ndarray, view: str) -> torch.Tensor:
        """uint8 frames ``(B, H, W, 3)`` at t and t+k of ``view`` -> ``(B, latent_dim)``."""
        raise NotImplementedError


class Pretrainable:
    """Mixin for encoders that ``mvbench pretrain`` (:mod:`mvbench.train.pretrain`) can train: how to build one
    for a dataset, sample a training batch from its demos, and what the loss is."""

    #: Small defaults that train in minutes on a 2-core CPU (override per method).
    defaults: ClassVar[dict[str, Any]] = {"steps": 1000, "batch_size": 32, "lr": 3e-4, "weight_decay": 0.0}
    #: ``--preset gpu``: settings closer to the paper's, for a GPU. Training keys as in ``defaults``
    #: plus ``config``, constructor arguments (e.g. sizes). Empty: no GPU preset.
    gpu_settings: ClassVar[dict[str, Any]] = {}
    #: Whether it can pretrain on several tasks' demos at once (``mvbench pretrain --dataset A,B``; a sweep's
    #: ``pretrain_on: all``); when not, ``multi_task_note`` says why, and a sweep pretrains it per task.
    multi_task: ClassVar[bool] = True
    multi_task_note: ClassVar[str] = ""

    @classmethod
    def from_demos(cls, demos: DemoData, **config: Any):
        """Build the encoder for a dataset (e.g. read its views or action dimension)."""
        return cls(**config)

    def sample_batch(self, demos: DemoData, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def training_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """(scalar loss to minimise, metrics to log)."""
        raise NotImplementedError

    def finish_training(self, demos: DemoData, rng: np.random.Generator, batch_size: int) -> dict[str, Any]:
        """After the last step, before the weights are saved: e.g. recompute normalisation statistics
        with the final weights. Returns what to record in the checkpoint's config (default: nothing)."""
        return {}

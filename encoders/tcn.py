"""``tcn``: a multi-view time-contrastive network (Sermanet et al., 2018), small enough for a CPU.

Triplets from time-synchronised views: the anchor is a frame of one view, the **positive** the
simultaneous frame of another view, the **negative** a frame of the anchor's view at least
``neg_gap`` steps away in the same episode. The loss is the triplet loss on L2-normalised
embeddings, ``max(0, ‖a − p‖² − ‖a − n‖² + margin)`` (margin 0.2)::

    mvbench pretrain --encoder tcn --dataset data/pickplace --out runs/tcn

The paper's network is an ImageNet Inception trunk plus two convs, a spatial softmax and an FC to
32 dimensions; here a from-scratch 4-conv net (32/64/128/128 channels, 4x4 stride 2, BN + ReLU,
64x64 -> 4x4) and a bias-free linear layer to 128 features followed by a BatchNorm: without that
BatchNorm the embedding collapses to one point within a few steps (the loss then sits at the margin,
with no gradient). Training images get a random shift of up to 4 pixels (``shift``); without it a
tiny dataset is memorised and held-out episodes do not improve. It needs at least two paired views
(e.g. ``--views front,wrist`` with ``--mode paired``); the first two paired views are used unless
``pair`` names others.

Frozen features (``encode_view``): the L2-normalised 128-d embedding, for any view.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mvbench.encoders.base import FrozenEncoder, Pretrainable, to_unit_float
from mvbench.errors import MvbenchError


def random_shift(x: torch.Tensor, pad: int) -> torch.Tensor:
    """Replicate-pad ``(B, C, H, W)`` by ``pad`` and crop each image back at a random offset."""
    b, _, h, w = x.shape
    padded = F.pad(x, (pad,) * 4, mode="replicate")
    ox, oy = torch.randint(0, 2 * pad + 1, (2, b)).tolist()
    return torch.stack([padded[i, :, oy[i] : oy[i] + h, ox[i] : ox[i] + w] for i in range(b)])


class TCNEncoder(Pretrainable, FrozenEncoder):
    id = "tcn"
    code_version = 1
    defaults = {"steps": 300, "batch_size": 32, "lr": 1e-3, "weight_decay": 0.0}
    gpu_settings = {"steps": 10000, "batch_size": 128, "lr": 3e-4}  # a longer run (mvbench's choice)

    def __init__(self, dim: int = 128, margin: float = 0.2, neg_gap: int = 10, pair: list[str] | None = None,
                 shift: int = 4, image_size: int = 64):  # fmt: skip
        super().__init__()
        self.dim, self.margin, self.neg_gap, self.image_size = int(dim), float(margin), int(neg_gap), int(image_size)
        self.pair, self.shift = (list(pair) if pair else None), int(shift)
        self.feature_dim = self.dim
        layers, c_in = [], 3
        for c in (32, 64, 128, 128):
            layers += [nn.Conv2d(c_in, c, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)]
            c_in = c
        self.convs = nn.Sequential(*layers)
        self.head = nn.Sequential(
            nn.Linear(c_in * (self.image_size // 16) ** 2, self.dim, bias=False), nn.BatchNorm1d(self.dim)
        )

    def config(self) -> dict[str, Any]:
        return {"dim": self.dim, "margin": self.margin, "neg_gap": self.neg_gap, "pair": self.pair,
                "shift": self.shift, "image_size": self.image_size}  # fmt: skip

    @classmethod
    def from_demos(cls, demos, **config: Any) -> TCNEncoder:
        pair = config.pop("pair", None) or demos.paired_views[:2]
        if len(pair) < 2:
            raise MvbenchError(
                f"tcn needs two time-synchronised views (collect with --views front,wrist --mode paired); dataset "
                f"{str(demos.root)!r} has paired views: {', '.join(demos.paired_views) or 'none'}"
            )
        demos.require_views(list(pair), paired=True)
        return cls(**{"image_size": demos.image_size, **config, "pair": list(pair)})

    # ------------------------------------------------------------------ frozen features
    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return F.normalize(self.head(self.convs(x - 0.5).flatten(1)), dim=-1)

    # ------------------------------------------------------------------ pretraining
    def sample_batch(self, demos, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        pair = self.pair or demos.paired_views[:2]
        long_enough = [e for e, ep in enumerate(demos.episodes) if len(ep) > 2 * self.neg_gap]
        if not long_enough:
            raise MvbenchError(f"tcn needs episodes longer than {2 * self.neg_gap} steps (neg_gap={self.neg_gap})")
        anchors, positives, negatives = [], [], []
        for _ in range(batch_size):
            ep = demos.episodes[long_enough[rng.integers(len(long_enough))]]
            t = int(rng.integers(len(ep)))
            far = np.flatnonzero(np.abs(np.arange(len(ep)) - t) >= self.neg_gap)
            i, j = rng.permutation(len(pair))[:2]
            anchors.append(ep.images[pair[i]][t])
            positives.append(ep.images[pair[j]][t])
            negatives.append(ep.images[pair[i]][far[rng.integers(len(far))]])
        return {k: torch.as_tensor(np.stack(v)) for k, v in
                (("anchor", anchors), ("positive", positives), ("negative", negatives))}  # fmt: skip

    def triplet_distances(self, batch: dict[str, torch.Tensor], shift: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
        """Squared embedding distances anchor-positive and anchor-negative, each ``(B,)``.

        ``shift > 0`` augments every image by a random translation of up to ``shift`` pixels (DrQ's
        pad-and-crop, torch's global RNG), which the tiny datasets need to generalise across episodes.
        """
        x = to_unit_float(torch.cat([batch["anchor"], batch["positive"], batch["negative"]]))
        if shift:
            x = random_shift(x, shift)
        a, p, n = self.encode_view(x, "").chunk(3)
        return (a - p).pow(2).sum(-1), (a - n).pow(2).sum(-1)

    def training_loss(self, batch):
        d_ap, d_an = self.triplet_distances(batch, self.shift)
        loss = torch.relu(d_ap - d_an + self.margin).mean()
        return loss, {"triplet_acc": (d_ap < d_an).float().mean().detach()}

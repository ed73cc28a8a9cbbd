"""``mae``: a single-view masked autoencoder in the MWM style (a baseline for MV-MAE).

Conv stem (32/64/128, stride 8) to an 8x8 token grid, fixed 2-D sin-cos positions, 75% of tokens
masked at random, a ViT encoder over the visible ones and a ViT decoder that reconstructs the
pixels of 8x8 patches; the loss is the MSE on the masked patches. MWM's own sizes (d 256, 4 encoder
and 3 decoder layers) are scaled to d 128, 3 + 2 layers for the CPU defaults.

Frozen features: the encoder on the unmasked image, tokens mean-pooled (``dim`` features per view).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from mvbench.encoders.base import FrozenEncoder, Pretrainable, to_unit_float
from mvbench.encoders.vit import ConvStem, keep_count, patchify, random_keep, sincos_2d, transformer


class MAEEncoder(Pretrainable, FrozenEncoder):
    id = "mae"
    code_version = 1
    defaults = {"steps": 1500, "batch_size": 64, "lr": 5e-4, "weight_decay": 0.05}
    # MWM sizes (d 256, 4 + 3 layers); steps, batch and lr are mvbench's choice
    gpu_settings = {"steps": 20000, "batch_size": 256, "lr": 3e-4,
                    "config": {"dim": 256, "depth": 4, "decoder_depth": 3}}  # fmt: skip

    def __init__(self, dim: int = 128, depth: int = 3, decoder_depth: int = 2, heads: int = 4,
                 mask_ratio: float = 0.75, patch: int = 8, image_size: int = 64):  # fmt: skip
        super().__init__()
        self.dim, self.depth, self.decoder_depth, self.heads = dim, depth, decoder_depth, heads
        self.mask_ratio, self.patch, self.image_size = float(mask_ratio), int(patch), int(image_size)
        self.feature_dim = dim
        self.stem = ConvStem(dim)
        grid = image_size // self.stem.stride
        self.n_tokens = grid * grid
        self.register_buffer("pos", sincos_2d(grid, dim)[None], persistent=False)
        self.encoder = transformer(dim, depth, heads)
        self.norm = nn.LayerNorm(dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, dim))
        self.decoder = transformer(dim, decoder_depth, heads)
        self.head = nn.Linear(dim, patch * patch * 3)
        nn.init.normal_(self.mask_token, std=0.02)

    def config(self) -> dict[str, Any]:
        return {"dim": self.dim, "depth": self.depth, "decoder_depth": self.decoder_depth, "heads": self.heads,
                "mask_ratio": self.mask_ratio, "patch": self.patch, "image_size": self.image_size}  # fmt: skip

    # ------------------------------------------------------------------ frozen features
    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        tokens = self.stem(x) + self.pos
        return self.norm(self.encoder(tokens)).mean(dim=1)

    # ------------------------------------------------------------------ pretraining
    def sample_batch(self, demos, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        views = demos.views
        imgs = []
        for _ in range(batch_size):
            v = views[rng.integers(len(views))]
            idx = demos.frames(v)
            e, t = idx[rng.integers(len(idx))]
            imgs.append(demos.episodes[e].images[v][t])
        return {"images": torch.as_tensor(np.stack(imgs))}

    def reconstruct(self, x: torch.Tensor, keep_idx: torch.Tensor) -> torch.Tensor:
        """Predicted patches ``(B, n_tokens, p*p*3)`` from the tokens at ``keep_idx``."""
        tokens = self.stem(x) + self.pos
        d = tokens.shape[-1]
        visible = torch.gather(tokens, 1, keep_idx[..., None].expand(-1, -1, d))
        latent = self.norm(self.encoder(visible))
        full = self.mask_token.expand(x.shape[0], self.n_tokens, d).clone()
        full.scatter_(1, keep_idx[..., None].expand(-1, -1, d), latent)
        return self.head(self.decoder(full + self.pos))

    def training_loss(self, batch):
        x = to_unit_float(batch["images"])
        keep = random_keep(self.n_tokens, keep_count(self.n_tokens, self.mask_ratio), x.shape[0], x.device)
        pred = self.reconstruct(x, keep)
        target = patchify(x, self.patch)
        masked = torch.ones(x.shape[0], self.n_tokens, device=x.device)
        masked.scatter_(1, keep, 0.0)
        err = ((pred - target) ** 2).mean(dim=-1)
        loss = (err * masked).sum() / masked.sum()
        return loss, {}

"""Small ViT pieces shared by the masked-autoencoder encoders: conv stem, 2-D sin-cos positions, blocks."""

from __future__ import annotations

import math

import torch
from torch import nn


def sincos_2d(grid: int, dim: int) -> torch.Tensor:
    """Fixed 2-D sin-cos position embedding, ``(grid * grid, dim)`` (MAE's construction)."""
    if dim % 4:
        raise ValueError("sin-cos embedding needs dim divisible by 4")
    ys, xs = torch.meshgrid(torch.arange(grid, dtype=torch.float32), torch.arange(grid, dtype=torch.float32), indexing="ij")
    omega = 1.0 / (10000 ** (torch.arange(dim // 4, dtype=torch.float32) / (dim // 4)))
    out = []
    for coord in (ys.flatten(), xs.flatten()):
        angles = coord[:, None] * omega[None]
        out += [torch.sin(angles), torch.cos(angles)]
    return torch.cat(out, dim=1)


class ConvStem(nn.Module):
    """Strided 4x4 convolutions then a 1x1 projection: an image to a grid of ``dim``-d tokens.

    64x64 with three stride-2 convs (32/64/128 channels, MWM's stem) gives an 8x8 grid.
    """

    def __init__(self, dim: int, channels: tuple[int, ...] = (32, 64, 128)):
        super().__init__()
        layers, c_in = [], 3
        for c in channels:
            layers += [nn.Conv2d(c_in, c, 4, stride=2, padding=1), nn.GELU()]
            c_in = c
        layers.append(nn.Conv2d(c_in, dim, 1))
        self.net = nn.Sequential(*layers)
        self.stride = 2 ** len(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x).flatten(2).transpose(1, 2)  # (B, tokens, dim)


def transformer(dim: int, depth: int, heads: int) -> nn.TransformerEncoder:
    """Pre-norm transformer blocks (PyTorch's own layer), MLP ratio 4."""
    layer = nn.TransformerEncoderLayer(dim, heads, 4 * dim, dropout=0.0, activation="gelu", batch_first=True,
                                       norm_first=True)  # fmt: skip
    return nn.TransformerEncoder(layer, depth, enable_nested_tensor=False)


def patchify(images: torch.Tensor, patch: int) -> torch.Tensor:
    """``(B, 3, H, W)`` -> ``(B, (H/p)(W/p), p*p*3)``."""
    b, c, h, w = images.shape
    x = images.reshape(b, c, h // patch, patch, w // patch, patch)
    return x.permute(0, 2, 4, 3, 5, 1).reshape(b, (h // patch) * (w // patch), patch * patch * c)


def unpatchify(patches: torch.Tensor, patch: int) -> torch.Tensor:
    """``(B, (H/p)(W/p), p*p*3)`` -> ``(B, H, W, 3)`` (square images; channel last, ready to look at)."""
    b, n, _ = patches.shape
    g = int(round(n**0.5))
    x = patches.reshape(b, g, g, patch, patch, 3)
    return x.permute(0, 1, 3, 2, 4, 5).reshape(b, g * patch, g * patch, 3)


def random_keep(n_tokens: int, keep: int, batch: int, device) -> torch.Tensor:
    """Indices of ``keep`` random tokens per sample, ``(B, keep)`` (uses torch's global RNG)."""
    noise = torch.rand(batch, n_tokens, device=device)
    return noise.argsort(dim=1)[:, :keep]


def keep_count(n_tokens: int, mask_ratio: float) -> int:
    return max(1, int(math.floor(n_tokens * (1.0 - mask_ratio))))

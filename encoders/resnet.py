"""A compact ResNet-18 (He et al., 2016) for 64x64 images, written from scratch (no torchvision).

The layout is ImageNet ResNet-18's: a 7x7 stride-2 conv stem and a stride-2 max-pool, four stages of
two BasicBlocks each (3x3 conv-BN-ReLU-3x3 conv-BN plus a shortcut, 1x1 conv-BN where the shape
changes), strides 1/2/2/2, global average pooling; a 64x64 image reaches the stages at 16x16 and the
last stage at 2x2. ``width`` sets the first stage's channels and the stages use ``width * (1, 2, 4, 8)``:
ResNet-18 is ``width=64`` (512 features); ``width=32`` halves every layer (256 features, ~2.8 M
parameters instead of ~11 M) for CPU speed. (A stride-1 stem without the pool, CIFAR-style, keeps more
spatial detail but costs ~3x more per image.)
"""

from __future__ import annotations

import torch
from torch import nn


def _conv_bn(c_in: int, c_out: int, kernel: int, stride: int) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=kernel // 2, bias=False), nn.BatchNorm2d(c_out)]


class BasicBlock(nn.Module):
    """Two 3x3 convs with a residual shortcut (ResNet-18/34's block)."""

    def __init__(self, c_in: int, c_out: int, stride: int = 1):
        super().__init__()
        self.body = nn.Sequential(
            *_conv_bn(c_in, c_out, 3, stride), nn.ReLU(inplace=True), *_conv_bn(c_out, c_out, 3, 1)
        )
        self.shortcut = (
            nn.Identity() if stride == 1 and c_in == c_out else nn.Sequential(*_conv_bn(c_in, c_out, 1, stride))
        )
        nn.init.zeros_(self.body[-1].weight)  # zero-init the last BN: each block starts as the identity

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.body(x) + self.shortcut(x))


class ResNet18(nn.Module):
    """``(B, 3, 64, 64)`` float images in [0, 1] -> ``(B, 8 * width)`` pooled features."""

    def __init__(self, width: int = 32, blocks: tuple[int, ...] = (2, 2, 2, 2)):
        super().__init__()
        self.width = int(width)
        self.stem = nn.Sequential(*_conv_bn(3, width, 7, 2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2, padding=1))
        layers, c_in = [], width
        for i, n in enumerate(blocks):
            c_out = width * 2**i
            for j in range(n):
                layers.append(BasicBlock(c_in, c_out, stride=2 if (i > 0 and j == 0) else 1))
                c_in = c_out
        self.stages = nn.Sequential(*layers)
        self.out_dim = c_in
        # ImageNet-style input normalisation, fixed
        self.register_buffer("mean", torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1), persistent=False)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - self.mean) / self.std
        return self.stages(self.stem(x)).mean(dim=(2, 3))

"""Baselines that need no pretraining: the privileged-state oracle, raw pixels, a random CNN, and blind."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from mvbench.encoders.base import PRIVILEGED, EncoderOutput, FrozenEncoder
from mvbench.errors import MvbenchError


class StateEncoder(FrozenEncoder):
    """The upper bound: the env's privileged state (object and goal positions; Meta-World's is 39-d). Sees no pixels."""

    id = "state"
    code_version = 1

    def __init__(self, state_dim: int = 39):
        super().__init__()
        self.state_dim = int(state_dim)
        self.feature_dim = self.state_dim

    def config(self) -> dict[str, Any]:
        return {"state_dim": self.state_dim}

    @classmethod
    def task_config(cls, task) -> dict[str, Any]:
        return {"state_dim": task.privileged_dim}

    def fused_dim(self, views: Sequence[str]) -> int:
        return self.state_dim

    def encode(self, batch: Mapping[str, Any]) -> EncoderOutput:
        if PRIVILEGED not in batch:
            raise MvbenchError(f"encoder 'state' needs batch[{PRIVILEGED!r}] (info['privileged_state'] of the env)")
        s = torch.as_tensor(np.asarray(batch[PRIVILEGED]), dtype=torch.float32)
        if s.ndim != 2 or s.shape[1] != self.state_dim:
            raise MvbenchError(f"encoder 'state' expects privileged states (B, {self.state_dim}), got {tuple(s.shape)}")
        return EncoderOutput({}, s)


class PixelsEncoder(FrozenEncoder):
    """Raw pixels, area-downsampled to ``size`` x ``size`` and flattened (in [0, 1])."""

    id = "pixels"
    code_version = 1

    def __init__(self, size: int = 16):
        super().__init__()
        self.size = int(size)
        self.feature_dim = 3 * self.size * self.size

    def config(self) -> dict[str, Any]:
        return {"size": self.size}

    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return F.adaptive_avg_pool2d(x, self.size).flatten(1)


class RandomCNNEncoder(FrozenEncoder):
    """A frozen, randomly initialised conv net (seeded): what architecture alone gives.

    Three 4x4 stride-2 convolutions (32/64/128 channels, ReLU) from 64x64 to an 8x8 grid, average
    pooled to 2x2: 512 features per view.
    """

    id = "random-cnn"
    code_version = 1

    def __init__(self, seed: int = 0, channels: tuple[int, ...] = (32, 64, 128), pool: int = 2):
        super().__init__()
        self.seed, self.channels, self.pool = int(seed), tuple(int(c) for c in channels), int(pool)
        layers, c_in = [], 3
        for c in self.channels:
            layers += [nn.Conv2d(c_in, c, 4, stride=2, padding=1), nn.ReLU()]
            c_in = c
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(self.pool), nn.Flatten())
        self.feature_dim = c_in * self.pool * self.pool
        gen = torch.Generator().manual_seed(self.seed)
        with torch.no_grad():
            for m in self.net:
                if isinstance(m, nn.Conv2d):
                    bound = (6.0 / (m.in_channels * 16)) ** 0.5  # He-uniform, from the seeded generator
                    m.weight.uniform_(-bound, bound, generator=gen)
                    m.bias.zero_()

    def config(self) -> dict[str, Any]:
        return {"seed": self.seed, "channels": list(self.channels), "pool": self.pool}

    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return self.net(x)


class BlindEncoder(FrozenEncoder):
    """The floor: one constant feature, so the policy acts on proprioception alone (it sees no pixels).

    A pixel encoder whose row is not above ``blind``'s has given the policy nothing it could use.
    """

    id = "blind"
    code_version = 1
    feature_dim = 1

    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return torch.zeros(x.shape[0], 1, device=x.device)

"""An encoder whose features are NaN: the harness must refuse it with one clear line."""

import torch

from mvbench.encoders.base import FrozenEncoder


class NaNEncoder(FrozenEncoder):
    id = "nan-encoder"
    feature_dim = 8

    def encode_view(self, x, view):
        return torch.full((x.shape[0], self.feature_dim), float("nan"))

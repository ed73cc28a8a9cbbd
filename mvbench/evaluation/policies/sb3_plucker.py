"""Camera conditioning by Plücker map for the Stable-Baselines3 protocols (``--condition plucker``).

SB3's ``MlpPolicy`` flattens its observation into the MLP; a Plücker map (6 x 16 x 16 numbers per view,
:mod:`mvbench.evaluation.conditioning`) would then be 1,536 unrelated inputs. :class:`PluckerExtractor` is the
policy's ``features_extractor_class`` instead: it passes the rest of the observation through and encodes the map
with the same :class:`~mvbench.evaluation.conditioning.PluckerNet` the offline protocols use, trained by the
algorithm; the actor and the critic each have one (``share_features_extractor=False``, in
:meth:`~mvbench.evaluation.policies.sb3.SB3Policy._policy_kwargs`).
A module of its own because it imports SB3, which the offline protocols never load.
"""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from mvbench.evaluation.conditioning import PluckerNet, camera_dim


class PluckerExtractor(BaseFeaturesExtractor):
    """``[obs without the map; PluckerNet(map)]`` for an observation whose columns ``start`` on hold the Plücker
    maps of ``n_views`` views."""

    def __init__(self, observation_space: spaces.Box, start: int, n_views: int):
        dim = int(observation_space.shape[0])
        span = (int(start), int(start) + camera_dim("plucker", int(n_views)))
        if span[0] < 0 or span[1] > dim:
            raise ValueError(f"a Plücker map of {n_views} views at column {start} does not fit {dim} inputs")
        camera = PluckerNet(int(n_views))
        super().__init__(observation_space, dim - (span[1] - span[0]) + camera.out_dim)
        self.span, self.camera = span, camera

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        a, b = self.span
        return torch.cat([observations[:, :a], observations[:, b:], self.camera(observations[:, a:b])], dim=1)

"""What every evaluation protocol's policy implements, and the frozen-feature demos it learns from.

A protocol trains a small policy on *frozen* features of expert demonstrations and then acts in
the env, one step at a time::

    policy = BCPolicy(obs_dim=128, proprio_dim=4, action_dim=4)
    history = policy.fit(train_episodes, steps=2000, seed=0)          # list of {"step", "loss"} rows
    policy.reset(batch=1)
    action = policy.act(features[None], proprio[None])                # (1, 4) float32 in [-1, 1]

Policies are ``torch.nn.Module`` s whose whole state (weights *and* normalisation statistics, as
buffers) is in ``state_dict()``, so the harness can store them as safetensors and reload them to
evaluate more views later. ``fit`` must be deterministic given ``seed`` (same rows on a re-run).
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn


@dataclass
class EpisodeFeatures:
    """One demonstration, as the policy sees it."""

    features: np.ndarray
    """``(T, F)`` float32: the frozen encoder's (fused) features of each step's observation."""
    proprio: np.ndarray
    """``(T, P)`` float32: the robot's own state (``obs["state"]``: hand position and gripper)."""
    actions: np.ndarray
    """``(T, A)`` float32 in [-1, 1]: the expert's actions."""
    prompts: np.ndarray | None = None
    """``(T, Z)`` float32 latent-action prompts (``latent-prompt`` protocol only)."""

    def __len__(self) -> int:
        return len(self.actions)


class Normalizer(nn.Module):
    """Per-dimension standardisation, fitted once on the training data; stored with the policy."""

    def __init__(self, dim: int):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def fit(self, x: np.ndarray) -> None:
        x = torch.as_tensor(x, dtype=torch.float32)
        self.mean.copy_(x.mean(0))
        self.std.copy_(x.std(0).clamp(min=1e-6) if len(x) > 1 else torch.ones_like(self.std))

    trainable = False
    """Whether the block has weights the policy trains (:class:`~mvbench.evaluation.conditioning.PluckerInput`)."""

    @property
    def out_dim(self) -> int:
        return self.mean.numel()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class Policy(nn.Module):
    """Base class of a protocol's policy (see the module docstring)."""

    name: ClassVar[str] = ""
    """Protocol id, e.g. ``"bc"``."""
    code_version: ClassVar[int] = 1
    """Version of this class's code. Bump it in the same change whenever an edit can move a number (how it
    trains or acts, or a default of :meth:`default_config`): cells and stored policies are keyed by it (with
    the versions of the classes it builds on, :func:`mvbench.versions.code_version`), so nothing the old code
    computed is reused. This one covers the shared normaliser and demo stacking below."""
    default_steps: ClassVar[int] = 2000
    """Gradient steps of the fixed training budget (the headline result is the policy at the end of it)."""
    needs_prompts: ClassVar[bool] = False
    """True when :meth:`act` needs a latent-action prompt (the ``latent-prompt`` protocol)."""
    online: ClassVar[bool] = False
    """True when the policy learns in the env (``ppo``, ``sac``): the harness then also passes :meth:`fit`
    ``env_fn`` (builds a training env whose observation is [features; proprio]: the train view set with
    the train jitter, :class:`mvbench.wrappers.FrozenFeatures`) and ``workdir`` (where it may save a run
    to resume), and the budget counts env steps; ``fit``'s return is then the learning curve."""

    def __init__(self, obs_dim: int, proprio_dim: int, action_dim: int, prompt_dim: int = 0,
                 plucker: Sequence[int] | None = None, **config: Any):  # fmt: skip
        super().__init__()
        self.obs_dim, self.proprio_dim, self.action_dim, self.prompt_dim = obs_dim, proprio_dim, action_dim, prompt_dim
        self.plucker = None if plucker is None else [int(x) for x in plucker]
        """``(start, n_views)``: the features' columns from ``start`` on hold a Plücker map of ``n_views`` views
        (``--condition plucker``, :mod:`mvbench.evaluation.conditioning`); None: no map."""

    def config(self) -> dict[str, Any]:
        """Hyperparameters (beyond the dimensions) that rebuild this policy."""
        return {}

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """:meth:`config` of a policy built with its dimensions only, as the harness builds it.

        Read from the constructor's signature (building one would draw from torch's global RNG), with
        tuples as lists, the way :meth:`config` reports them; a test checks that the two agree.
        """
        dims = {"self", "obs_dim", "proprio_dim", "action_dim", "prompt_dim", "plucker"}
        params = inspect.signature(cls.__init__).parameters.values()
        defaults = {p.name: p.default for p in params if p.name not in dims and p.default is not p.empty}
        return json.loads(json.dumps(defaults))

    def fit(self, episodes: Sequence[EpisodeFeatures], steps: int, seed: int, progress: bool = False,
            on_checkpoint: Callable[[int], None] | None = None, checkpoint_at: Sequence[int] = ()) -> list[dict]:  # fmt: skip
        """Train on ``episodes`` for ``steps`` gradient steps; call ``on_checkpoint(step)`` after each step
        in ``checkpoint_at`` (the harness snapshots the weights there for the checkpoint-AUC metric).
        Returns the loss history (``[{"step": int, "loss": float}, ...]``)."""
        raise NotImplementedError

    def reset(self, batch: int = 1) -> None:
        """Start new episodes in ``batch`` envs (clears observation history / action queues)."""

    @torch.no_grad()
    def act(self, features: np.ndarray, proprio: np.ndarray, prompts: np.ndarray | None = None) -> np.ndarray:
        """One step: ``(B, F)``, ``(B, P)`` [, ``(B, Z)``] -> actions ``(B, A)`` float32 clipped to [-1, 1]."""
        raise NotImplementedError


def stack_episodes(episodes: Sequence[EpisodeFeatures]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All steps of all episodes: features ``(N, F)``, proprio ``(N, P)``, actions ``(N, A)``."""
    return (np.concatenate([e.features for e in episodes]).astype(np.float32),
            np.concatenate([e.proprio for e in episodes]).astype(np.float32),
            np.concatenate([e.actions for e in episodes]).astype(np.float32))  # fmt: skip

"""``supervised-state``: a pixel positive control, a CNN trained to regress the privileged state from many views.

A small conv net learns to predict the task's privileged state (``obs/privileged_state`` of the demos:
object, goal and hand positions), standardised per dimension on the training data, from single
frames of every view the dataset holds, with an MSE loss::

    mvbench pretrain --encoder supervised-state --dataset data/pickplace-orbit-large --out runs/sup

Its default checkpoint (``mvbench evaluate --encoder supervised-state`` without ``--checkpoint``) is
pretrained on :data:`PRETRAIN_DEMOS` expert episodes seen from **every orbit view** of the task
(Meta-World: front, left, right, top; not the wrist) under ``large`` jitter (±45° azimuth, ±15°
elevation, ±0.25 m, ±20° roll): :meth:`SupervisedStateEncoder.default_pretrain_data`, which
:mod:`mvbench.train.quick` reads. It knows nothing of cameras, but it has been told, from a wide
spread of cameras, what matters in the scene: it is the upper bound of a frozen pixel encoder under
viewpoint shift. If a policy on its features fails off-view, the protocol is at fault, not the encoders.

Network: four 4x4 stride-2 convolutions (32/64/128/128 channels, BN + ReLU, 64x64 -> 4x4, as ``tcn``),
flattened, a linear layer to ``dim`` (256) with a ReLU: the **features**; then a linear regression
head to the state, used only in training (and by :meth:`SupervisedStateEncoder.predict_state`).
Dimensions that are constant in the training data (Meta-World pads its 39-d state with zeros) are
left out of the loss. Training images get a random shift of up to ``shift`` pixels (as ``tcn``).

Multi-task (``mvbench pretrain --dataset A,B,...``, a sweep's ``pretrain_on: all``): one network for several
tasks, whose privileged states differ in size and meaning, so each task has its own slot of the regression head
(``task_dims``), standardised on that task's frames alone; a batch draws its task uniformly (each task an equal
share of every batch, whatever its episode lengths), then a frame of it as above, and a sample's loss is over its
own task's varying dimensions. One dataset gives the single-task network as before.

Frozen features (``encode_view``): the 256-d penultimate layer, for any view.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from mvbench.encoders.base import FrozenEncoder, Pretrainable, to_unit_float
from mvbench.encoders.tcn import random_shift
from mvbench.errors import MvbenchError

PRETRAIN_DEMOS = 50
"""Expert episodes its default checkpoint is pretrained on (the other encoders': 20)."""
PRETRAIN_JITTER = "large"
"""Jitter of the default checkpoint's pretraining views (:mod:`mvbench.sim.jitter`)."""
CONSTANT = 1e-6
"""A state dimension whose standard deviation over the training frames is below this is constant: not a target."""


class SupervisedStateEncoder(Pretrainable, FrozenEncoder):
    """A conv net trained to regress the standardised privileged state; its features are the penultimate layer."""

    id = "supervised-state"
    code_version = 1
    defaults = {"steps": 1500, "batch_size": 64, "lr": 1e-3, "weight_decay": 1e-4}
    multi_task = True  # a head slot per task (task_dims)

    def __init__(self, state_dim: int = 39, dim: int = 256, channels: tuple[int, ...] = (32, 64, 128, 128),
                 shift: int = 4, image_size: int = 64, task_dims: tuple[int, ...] | None = None):  # fmt: skip
        super().__init__()
        self.state_dim, self.dim, self.shift = int(state_dim), int(dim), int(shift)
        # several tasks: the head's outputs are their states one after the other, task k's in slot k
        self.task_dims = None if task_dims is None else tuple(int(d) for d in task_dims)
        if self.task_dims is not None and sum(self.task_dims) != self.state_dim:
            raise ValueError(f"task_dims {list(self.task_dims)} must sum to state_dim {self.state_dim}")
        self.channels, self.image_size = tuple(int(c) for c in channels), int(image_size)
        down = 2 ** len(self.channels)
        if self.image_size % down:
            raise ValueError(
                f"image_size {self.image_size} must be a multiple of {down} ({len(self.channels)} stride-2 convs)"
            )
        self.feature_dim = self.dim
        layers, c_in = [], 3
        for c in self.channels:
            layers += [nn.Conv2d(c_in, c, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)]
            c_in = c
        self.convs = nn.Sequential(*layers)
        self.fc = nn.Sequential(nn.Linear(c_in * (self.image_size // down) ** 2, self.dim), nn.ReLU(inplace=True))
        self.head = nn.Linear(self.dim, self.state_dim)
        # the standardisation of the targets, set from the training data (from_demos) and saved with the weights
        self.register_buffer("state_mean", torch.zeros(self.state_dim))
        self.register_buffer("state_scale", torch.ones(self.state_dim))
        self.register_buffer("target_mask", torch.ones(self.state_dim))
        # (tasks, state_dim): 1 on each task's slot (not saved: task_dims, in the config, fixes it)
        dims = self.task_dims or (self.state_dim,)
        ends = np.cumsum(dims)
        self.slot_ranges = [(int(end - d), int(end)) for d, end in zip(dims, ends, strict=True)]
        slots = torch.zeros(len(dims), self.state_dim)
        for k, (start, end) in enumerate(self.slot_ranges):
            slots[k, start:end] = 1.0
        self.register_buffer("slots", slots, persistent=False)

    def config(self) -> dict[str, Any]:
        config = {"state_dim": self.state_dim, "dim": self.dim, "channels": list(self.channels), "shift": self.shift,
                  "image_size": self.image_size}  # fmt: skip
        if self.task_dims is not None:  # a single-task checkpoint's config stays as it was
            config["task_dims"] = list(self.task_dims)
        return config

    @classmethod
    def default_pretrain_data(cls, task) -> dict[str, Any]:
        """What :mod:`mvbench.train.quick` pretrains the default checkpoint on, for a TaskSpec: every orbit
        view of the task (the task's ``pretrain_views`` if it has none) under large jitter."""
        orbit = [name for name, view in task.views.items() if view.kind == "orbit"]
        return {"demos": PRETRAIN_DEMOS, "views": orbit or list(task.pretrain_views), "jitter": PRETRAIN_JITTER}

    @classmethod
    def from_demos(cls, demos, **config: Any) -> SupervisedStateEncoder:
        missing = [i for i, ep in enumerate(demos.episodes) if ep.privileged is None]
        if missing:
            raise MvbenchError(f"supervised-state regresses obs/privileged_state, which episode {missing[0]} of "
                               f"{str(demos.root)!r} lacks; collect the dataset with mvbench collect")  # fmt: skip
        tasks = demos.task_episodes()
        names = demos.config.get("datasets") or [str(demos.root)]
        parts = [_standardisation(np.concatenate([demos.episodes[i].privileged for i in idx]), name)
                 for idx, name in zip(tasks, names, strict=True)]  # fmt: skip
        mean, scale, varying = (np.concatenate(p) for p in zip(*parts, strict=True))
        dims = {} if len(tasks) == 1 else {"task_dims": [len(p[0]) for p in parts]}
        enc = cls(**{"image_size": demos.image_size, **config, "state_dim": len(mean), **dims})
        with torch.no_grad():
            enc.state_mean.copy_(torch.as_tensor(mean))
            enc.state_scale.copy_(torch.as_tensor(scale))
            enc.target_mask.copy_(torch.as_tensor(varying.astype(np.float64)))
        return enc

    # ------------------------------------------------------------------ frozen features
    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        """Preprocessed images ``(B, 3, H, W)`` -> the penultimate layer ``(B, dim)``, the head's input."""
        return self.fc(self.convs(x - 0.5).flatten(1))

    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return self.trunk(x)

    def predict_state(self, x: torch.Tensor, task: int = 0) -> torch.Tensor:
        """Preprocessed images ``(B, 3, H, W)`` -> the regression head's privileged state of ``task`` (the k-th
        dataset pretrained on; one task: ``(B, state_dim)``), in the env's units (a diagnostic: the harness uses
        the features only)."""
        state = self.head(self.trunk(x)) * self.state_scale + self.state_mean
        start, end = self.slot_ranges[task]
        return state if self.task_dims is None else state[:, start:end]

    # ------------------------------------------------------------------ pretraining
    def sample_batch(self, demos, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        """Frames drawn uniformly over every (episode, step), each from one of its episode's views at random;
        several tasks: each frame's task uniformly first, then one of its frames as above, its state in
        the task's slot (zeros elsewhere) and the task in ``batch["task"]``."""
        idx = demos.frames()
        if self.task_dims is None:
            images, states = [], []
            for e, t in idx[rng.integers(len(idx), size=batch_size)]:
                ep = demos.episodes[e]
                views = ep.views
                images.append(ep.images[views[rng.integers(len(views))]][t])
                states.append(ep.privileged[t])
            return {"images": torch.as_tensor(np.stack(images)),
                    "state": torch.as_tensor(np.stack(states), dtype=torch.float32)}  # fmt: skip
        per_task = [idx[np.isin(idx[:, 0], episodes)] for episodes in demos.task_episodes()]
        if len(per_task) != len(self.task_dims):
            raise MvbenchError(f"this supervised-state network has {len(self.task_dims)} task slots; the data has "
                               f"{len(per_task)} datasets")  # fmt: skip
        tasks = rng.integers(len(per_task), size=batch_size)
        images, states = [], np.zeros((batch_size, self.state_dim), np.float32)
        for i, k in enumerate(tasks):
            e, t = per_task[k][rng.integers(len(per_task[k]))]
            ep = demos.episodes[e]
            images.append(ep.images[ep.views[rng.integers(len(ep.views))]][t])
            start, end = self.slot_ranges[k]
            states[i, start:end] = ep.privileged[t]
        return {"images": torch.as_tensor(np.stack(images)), "state": torch.as_tensor(states),
                "task": torch.as_tensor(tasks)}  # fmt: skip

    def standardised_error(self, batch: dict[str, torch.Tensor], shift: int = 0) -> torch.Tensor:
        """Squared errors of the standardised state predicted from ``batch["images"]``, ``(B, state_dim)``
        (0 on the constant dimensions)."""
        x = to_unit_float(batch["images"])
        if shift:
            x = random_shift(x, shift)
        target = (batch["state"] - self.state_mean) / self.state_scale
        err = (self.head(self.trunk(x)) - target).pow(2) * self.target_mask
        return err if "task" not in batch else err * self.slots[batch["task"]]

    def training_loss(self, batch):
        err = self.standardised_error(batch, self.shift)
        # mean over the varying dimensions: 1 for predicting the mean state, 0 for a perfect prediction
        if "task" not in batch:
            return err.sum(dim=1).mean() / self.target_mask.sum(), {}
        varying = (self.slots * self.target_mask).sum(dim=1)  # each task's varying dimensions
        return (err.sum(dim=1) / varying[batch["task"]]).mean(), {}


class SupervisedStateHeadEncoder(SupervisedStateEncoder):
    """A diagnostic of the positive control: the same network, its features the regression head's standardised
    state prediction (every task slot; the dimensions constant in training at 0) instead of the layer before it.

    It reads the ``supervised-state`` checkpoints (``weights_of``: the same default checkpoints, pretrained once for
    both), so where ``supervised-state`` fails off-view and this succeeds, the network does see the state from the
    turned camera and the policy failed on the other directions of its features; where both fail, the network
    does not see it. mvbench's own construction."""

    id = "supervised-state-head"
    weights_of = "supervised-state"
    code_version = 1

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.feature_dim = self.state_dim

    @classmethod
    def from_encoder(cls, enc: SupervisedStateEncoder) -> SupervisedStateHeadEncoder:
        """This view of a loaded ``supervised-state`` network: the same config, weights and weights hash."""
        out = cls(**enc.config())
        out.load_state_dict(enc.state_dict(), strict=True)
        out.weights_hash = getattr(enc, "weights_hash", None)
        return out

    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return self.head(self.trunk(x)) * self.target_mask


def _standardisation(states: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean, scale, varying) of one task's privileged states ``(frames, dims)``: the scale is the standard
    deviation, 1 on the dimensions constant in the data, which are not targets."""
    mean, std = states.mean(axis=0), states.std(axis=0)
    varying = std > CONSTANT
    if not varying.any():
        raise MvbenchError(f"the privileged state of {name!r} is the same in every frame: nothing to regress")
    return mean, np.where(varying, std, 1.0), varying

"""``vanp``: Visual representation from Action prediction (VANP, Nazeri et al.), scaled to a CPU.

An image encoder sees the current frame and the frames before it (a history transformer over their
features, with a context token), an action encoder sees the next τ_F expert actions, both go through
one shared projector, and a redundancy-reduction loss (Barlow Twins by default) makes the history
embedding carry what the future actions carry::

    mvbench pretrain --encoder vanp --dataset data/pickplace --out runs/vanp
    mvbench pretrain --encoder vanp ... # encoder_config: {"loss": "vicreg", "history": 4, "goal_gap": 16}

| part | official code | here (CPU default) |
|---|---|---|
| image encoder | ResNet-50 (ResNet-18 option), from scratch, 98x126 | ResNet-18 from scratch, channels halved (``width=32``: 256 features), 64x64 |
| history | 6 past frames at 4 Hz, 4-layer transformer d 512 with a context token (and 4 registers) | 6 frames ``stride`` steps apart (``history``; 4 Hz on a mobile robot), 2-layer transformer d 256 with a context token |
| augmentation | random resized crop, flip, autocontrast, colour jitter, greyscale, blur, solarisation, per image | the same, batched (:func:`mvbench.encoders.augment.vanp_augment`; ``augment``) |
| actions | next 20 positions (5 s), Linear(2→128) per step + 4-layer transformer d 128, CLS → 512 | next ``tau=8`` actions (0.1 s at 80 Hz), Linear(action_dim→128) + 2-layer transformer d 128, CLS → 256 |
| projector | shared, 512→1024→1024→1024, BN+ReLU between | shared, 256→512→512→512, BN+ReLU between |
| loss | VICReg 25/25/1 (Barlow Twins option, λ 0.0051) | Barlow Twins λ 0.0051 (the paper's), ``loss="vicreg"`` 25/25/1 |
| goal term | goal = frame +12 (3 s); 0.7·S(history, goal) + 0.3·S(history, actions) | off (``goal_gap=0``); ``goal_gap=G``: same mix, goal = frame +G |
| last frames of an episode | windows with 20 future positions only (its recordings are minutes long) | a mobile robot's episode that reached its goal: every frame, the robot held at its last pose |
| optimiser | AdamW lr 5e-4, wd 0.03, batch 128 | AdamW lr 5e-4, wd 0.03, batch 64, 400 steps |

τ_F = 8: Meta-World's scripted experts are proportional controllers towards the current sub-goal, so
their next few actions already name the direction, the distance and the gripper command, while
episodes can be as short as ~50 steps (Reach): a 20-step horizon would drop 40% of their frames
(frames with fewer than τ_F steps after them are skipped).

Training data: clips of ``history`` frames of any view the dataset has (views need not be paired), each
with the next τ_F actions of its episode. History frames before the episode start repeat the first
frame. Every image of a sample (the history frames and the goal) is augmented on its own, as the
official dataloader does. With future positions as targets (a mobile robot), an episode that ends at its
goal (``success`` at its last step) contributes its last 5 s too: the positions past its end are its
last recorded pose and the goal image past its end its last frame, as a robot stopped at its goal would
see; an episode cut short (a time-out) keeps only the frames with the whole future recorded.

Frozen features (``encode_view``): the image encoder's pooled output for the current frame
(``feature_dim = 8 * width``), without augmentation. The history transformer belongs to the pretraining
objective only: the official downstream policy also re-encodes each past frame with the frozen image
encoder and runs its own transformer over them, which is what the harness's policies do with the
per-frame features (their observation history).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from mvbench.encoders.augment import vanp_augment
from mvbench.encoders.base import FrozenEncoder, Pretrainable, to_unit_float
from mvbench.encoders.resnet import ResNet18
from mvbench.encoders.ssl_losses import barlow_twins, cross_correlation, vicreg
from mvbench.encoders.vit import transformer
from mvbench.errors import MvbenchError

LOSSES = ("barlow", "vicreg")
TARGETS = ("actions", "positions")
FUTURE_HZ = 4.0  # the official code's rate of past frames and future positions
#: The official code's navigation setting, at FUTURE_HZ: 20 future positions (5 s), goal image 12 frames on (3 s).
NAV_POSITIONS, NAV_GOAL_FRAMES = 20, 12
GOAL_WEIGHT = 0.7  # the official code's mix: 0.7 history-goal + 0.3 history-actions


class _TokenSummary(nn.Module):
    """A learned summary token (CLS / context) prepended to a sequence, learned positions, a transformer."""

    def __init__(self, dim: int, length: int, depth: int, heads: int = 4):
        super().__init__()
        self.token = nn.Parameter(torch.zeros(1, 1, dim))
        self.pos = nn.Parameter(torch.zeros(1, length + 1, dim))
        self.encoder = transformer(dim, depth, heads)
        self.norm = nn.LayerNorm(dim)
        nn.init.normal_(self.token, std=0.02)
        nn.init.normal_(self.pos, std=0.02)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, L, dim) -> (B, dim)
        x = torch.cat([self.token.expand(x.shape[0], -1, -1), x], dim=1) + self.pos
        return self.norm(self.encoder(x))[:, 0]


def projector(dim_in: int, dim: int) -> nn.Sequential:
    """Three Linear layers with BatchNorm + ReLU between (VANP's / Barlow Twins' projector)."""
    return nn.Sequential(nn.Linear(dim_in, dim, bias=False), nn.BatchNorm1d(dim), nn.ReLU(inplace=True),
                         nn.Linear(dim, dim, bias=False), nn.BatchNorm1d(dim), nn.ReLU(inplace=True),
                         nn.Linear(dim, dim, bias=False))  # fmt: skip


class VANPEncoder(Pretrainable, FrozenEncoder):
    id = "vanp"
    code_version = 3  # 3: default checkpoints of a mobile robot's env get nav_defaults (see _task_of)
    defaults = {"steps": 400, "batch_size": 64, "lr": 5e-4, "weight_decay": 0.03}
    # official code: VICReg, 6 history frames, goal = frame +12 (0.7 goal / 0.3 action), 4-layer transformers,
    # projector 1024, batch 128, AdamW 5e-4 / 0.03; full-width ResNet-18 (the code's default is ResNet-50)
    gpu_settings = {"steps": 20000, "batch_size": 128, "lr": 5e-4, "weight_decay": 0.03,
                    "config": {"width": 64, "tau": 20, "history": 6, "goal_gap": 12, "loss": "vicreg",
                               "action_depth": 4, "history_depth": 4, "proj_dim": 1024}}  # fmt: skip

    def __init__(self, width: int = 32, action_dim: int = 4, tau: int = 8, history: int = 6, goal_gap: int = 0,
                 loss: str = "barlow", lambd: float = 0.0051, action_width: int = 128, action_depth: int = 2,
                 history_depth: int = 2, proj_dim: int = 512, image_size: int = 64, targets: str = "actions",
                 stride: int = 1, augment: bool = True):  # fmt: skip
        super().__init__()
        if loss not in LOSSES:
            raise MvbenchError(f"unknown VANP loss {loss!r}; valid choices: {', '.join(LOSSES)}")
        if targets not in TARGETS:
            raise MvbenchError(f"unknown VANP targets {targets!r}; valid choices: {', '.join(TARGETS)}")
        if min(width, action_dim, tau, history, action_width, proj_dim, stride) < 1 or goal_gap < 0:
            raise MvbenchError("VANP sizes must be positive (and goal_gap >= 0)")
        if targets == "positions" and action_dim != 2:
            raise MvbenchError(f"VANP targets='positions' are (x, y) in the robot's frame: action_dim must be 2, got {action_dim}")
        self.targets, self.stride, self.augment = targets, int(stride), bool(augment)
        self.width, self.action_dim, self.tau, self.history, self.goal_gap = width, action_dim, tau, history, goal_gap
        self.loss, self.lambd, self.action_width, self.action_depth = loss, float(lambd), action_width, action_depth
        self.history_depth, self.proj_dim, self.image_size = history_depth, proj_dim, int(image_size)
        self.image_encoder = ResNet18(width)
        self.feature_dim = self.image_encoder.out_dim
        self.history_encoder = _TokenSummary(self.feature_dim, history, history_depth) if history > 1 else None
        self.action_in = nn.Linear(action_dim, action_width)
        self.action_encoder = _TokenSummary(action_width, tau, action_depth)
        self.action_out = nn.Linear(action_width, self.feature_dim)
        self.projector = projector(self.feature_dim, proj_dim)

    def config(self) -> dict[str, Any]:
        keys = ("width", "action_dim", "tau", "history", "goal_gap", "loss", "lambd", "action_width", "action_depth",
                "history_depth", "proj_dim", "image_size", "targets", "stride", "augment")  # fmt: skip
        return {k: getattr(self, k) for k in keys}

    @classmethod
    def nav_defaults(cls, control_hz: float) -> dict[str, Any]:
        """The official navigation setting at ``control_hz``: VICReg, future positions and the goal term, 4 Hz."""
        stride = max(1, round(control_hz / FUTURE_HZ))
        return {"targets": "positions", "action_dim": 2, "stride": stride, "tau": NAV_POSITIONS,
                "goal_gap": NAV_GOAL_FRAMES * stride, "loss": "vicreg"}  # fmt: skip

    @classmethod
    def from_demos(cls, demos, **config: Any) -> VANPEncoder:
        task = _task_of(demos)
        if task is not None and task.planar_pose and config.get("targets", "positions") == "positions":
            # a mobile robot: VANP's own setting (the robot's future positions), unless asked otherwise
            config = {**cls.nav_defaults(task.control_hz), **config}
            return cls(**{"image_size": demos.image_size, **config})
        if config.get("targets") == "positions":
            raise MvbenchError("VANP targets='positions' need a dataset of a mobile robot's env (one whose privileged "
                               "state starts with its planar pose, e.g. MultiView-SocialNav-v0)")  # fmt: skip
        if config.get("action_dim", demos.action_dim) != demos.action_dim:
            raise MvbenchError(f"VANP action_dim={config['action_dim']} but the dataset's actions are "
                               f"{demos.action_dim}-d")  # fmt: skip
        return cls(**{"action_dim": demos.action_dim, "image_size": demos.image_size, **config})

    # ------------------------------------------------------------------ frozen features
    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return self.image_encoder(x)

    # ------------------------------------------------------------------ pretraining
    def sample_index(self, demos, view: str) -> np.ndarray:
        """``(n, 2)`` (episode, t) of the frames of ``view`` a sample can be centred on.

        A frame needs its targets and goal inside its episode; with future positions as targets, an
        episode that reached its goal has every frame (what lies past its end is its last pose and frame).
        """
        horizon = self.tau * self.stride if self.targets == "positions" else self.tau
        need = max(horizon, self.goal_gap)
        rows = []
        for e, ep in enumerate(demos.episodes):
            if view not in ep.images:
                continue
            held = self.targets == "positions" and bool(ep.success[-1])  # stopped at its goal
            n = len(ep) if held else len(ep) - need
            rows += [(e, t) for t in range(max(n, 0))]
        if not rows:
            raise MvbenchError(f"dataset {str(demos.root)!r} has no frames of view {view!r} with {need} steps after")
        return np.array(rows, dtype=np.int64)

    def sample_batch(self, demos, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        views = demos.views
        index = {v: self.sample_index(demos, v) for v in views}
        images, actions, goals = [], [], []
        for _ in range(batch_size):
            v = views[rng.integers(len(views))]
            e, t = index[v][rng.integers(len(index[v]))]
            ep = demos.episodes[e]
            past = np.clip(t - self.stride * np.arange(self.history - 1, -1, -1), 0, None)
            images.append(ep.images[v][past])
            if self.targets == "positions":
                actions.append(future_positions(ep.privileged, t, self.tau, self.stride))
            else:
                actions.append(ep.actions[t : t + self.tau])
            if self.goal_gap:
                goals.append(ep.images[v][min(t + self.goal_gap, len(ep) - 1)])
        batch = {"images": torch.as_tensor(np.stack(images)),
                 "actions": torch.as_tensor(np.stack(actions), dtype=torch.float32)}  # fmt: skip
        if self.goal_gap:
            batch["goal"] = torch.as_tensor(np.stack(goals))
        return batch

    def _frames(self, images: torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, ..., H, W, 3)`` -> image features ``(B, ..., feature_dim)``; in training (with ``augment``)
        every image augmented on its own, from torch's generator."""
        lead = images.shape[:-3]
        x = to_unit_float(images.reshape(-1, *images.shape[-3:]))
        if self.training and self.augment:
            x = vanp_augment(x)
        return self.image_encoder(x).reshape(*lead, -1)

    def embed_history(self, images: torch.Tensor) -> torch.Tensor:
        """uint8 ``(B, history, H, W, 3)`` -> ``(B, feature_dim)`` (the context token, or the single frame)."""
        f = self._frames(images)
        return self.history_encoder(f) if self.history_encoder is not None else f[:, -1]

    def embed_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """``(B, tau, action_dim)`` -> ``(B, feature_dim)`` (the CLS token, projected)."""
        return self.action_out(self.action_encoder(self.action_in(actions)))

    def _criterion(self, z1: torch.Tensor, z2: torch.Tensor) -> torch.Tensor:
        return barlow_twins(z1, z2, self.lambd) if self.loss == "barlow" else vicreg(z1, z2)

    def training_loss(self, batch):
        zi = self.projector(self.embed_history(batch["images"]))
        za = self.projector(self.embed_actions(batch["actions"]))
        loss_actions = self._criterion(zi, za)
        with torch.no_grad():
            corr_diag = torch.diagonal(cross_correlation(zi, za)).mean()
        metrics = {"loss_actions": loss_actions.detach(), "corr_diag": corr_diag}
        if not self.goal_gap:
            return loss_actions, metrics
        zg = self.projector(self._frames(batch["goal"]))
        loss_goal = self._criterion(zi, zg)
        metrics["loss_goal"] = loss_goal.detach()
        return GOAL_WEIGHT * loss_goal + (1 - GOAL_WEIGHT) * loss_actions, metrics


def future_positions(privileged: np.ndarray, t: int, count: int, stride: int) -> np.ndarray:
    """``(count, 2)`` positions at steps ``t + stride, ..., t + count * stride`` in the robot's frame at
    ``t`` (x forward, y to the left, metres), from privileged states that start with (x, y, heading);
    a step past the last state is the last state (the robot stays where the episode left it)."""
    pose = privileged[:, :3]
    x, y, heading = pose[t]
    steps = np.minimum(t + stride * np.arange(1, count + 1), len(pose) - 1)
    ahead = pose[steps, :2] - (x, y)
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * ahead[:, 0] + s * ahead[:, 1], -s * ahead[:, 0] + c * ahead[:, 1]], axis=1).astype(np.float32)


def _task_of(demos):
    """The registered task a dataset was collected on (None when the dataset does not say or it is not registered)."""
    from mvbench.envs.registry import TASKS

    return TASKS.get(str(demos.env or ""))  # a re-rendered dataset (every default demo set) names it in its source

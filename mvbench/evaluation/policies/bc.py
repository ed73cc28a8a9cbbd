"""``bc``: behaviour cloning with an MLP on [frozen features; proprioception].

The default protocol. Inputs are standardised with statistics of the training demos (stored with
the policy); the MLP (two hidden layers of 256, ReLU) regresses the expert action with
an MSE loss, AdamW, minibatches of 256, for a fixed number of steps. Actions are squashed with tanh
into the env's [-1, 1] box.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from mvbench.evaluation.conditioning import policy_input
from mvbench.evaluation.policies.base import EpisodeFeatures, Policy, stack_episodes


def mlp(d_in: int, hidden: Sequence[int], d_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(d_in, h), nn.ReLU()]
        d_in = h
    return nn.Sequential(*layers, nn.Linear(d_in, d_out))


class BCPolicy(Policy):
    name = "bc"
    code_version = 1
    default_steps = 3000

    def __init__(self, obs_dim: int, proprio_dim: int, action_dim: int, prompt_dim: int = 0,
                 hidden: Sequence[int] = (256, 256), lr: float = 1e-3, weight_decay: float = 1e-4,
                 batch_size: int = 256, plucker: Sequence[int] | None = None):  # fmt: skip
        super().__init__(obs_dim, proprio_dim, action_dim, prompt_dim, plucker)
        self.hidden, self.lr, self.weight_decay, self.batch_size = tuple(hidden), lr, weight_decay, batch_size
        self.norm = policy_input(obs_dim + proprio_dim + prompt_dim, self.plucker)
        self.net = mlp(self.norm.out_dim, self.hidden, action_dim)

    def config(self) -> dict[str, Any]:
        return {"hidden": list(self.hidden), "lr": self.lr, "weight_decay": self.weight_decay,
                "batch_size": self.batch_size}  # fmt: skip

    def _inputs(self, episodes: Sequence[EpisodeFeatures]) -> tuple[np.ndarray, np.ndarray]:
        feats, proprio, actions = stack_episodes(episodes)
        parts = [feats, proprio]
        if self.prompt_dim:
            parts.append(np.concatenate([e.prompts for e in episodes]).astype(np.float32))
        return np.concatenate(parts, axis=1), actions

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(self.norm(x)))

    def fit(self, episodes, steps, seed, progress=False, on_checkpoint: Callable[[int], None] | None = None,
            checkpoint_at=()):  # fmt: skip
        x_np, y_np = self._inputs(episodes)
        self.norm.fit(x_np)
        gen = torch.Generator().manual_seed(seed)
        torch.manual_seed(seed)
        for m in self.modules():
            if isinstance(m, (nn.Linear, nn.Conv2d)):
                m.reset_parameters()
        x, y = torch.as_tensor(x_np), torch.as_tensor(y_np)
        # the net, and the input block's Plücker encoder where it has one (the same parameters as before otherwise)
        params = [*self.net.parameters(), *(self.norm.parameters() if self.norm.trainable else [])]
        opt = torch.optim.AdamW(params, lr=self.lr, weight_decay=self.weight_decay)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(steps, 1))
        at, history = set(checkpoint_at), []
        self.train()
        for step in tqdm(range(1, steps + 1), desc="bc", unit="step", disable=not progress, leave=False):
            idx = torch.randint(0, len(x), (min(self.batch_size, len(x)),), generator=gen)
            loss = nn.functional.mse_loss(self(x[idx]), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            if step % 100 == 0 or step == steps:
                history.append({"step": step, "loss": loss.item()})
            if on_checkpoint is not None and step in at:
                self.eval()
                on_checkpoint(step)
                self.train()
        self.eval()
        return history

    @torch.no_grad()
    def act(self, features, proprio, prompts=None):
        parts = [np.asarray(features, np.float32), np.asarray(proprio, np.float32)]
        if self.prompt_dim:
            parts.append(np.asarray(prompts, np.float32))
        return self(torch.as_tensor(np.concatenate(parts, axis=1))).numpy()

"""``diffusion``: a Diffusion Policy (Chi et al., RSS 2023) on frozen features.

The policy denoises a whole *sequence* of future actions, conditioned on the last few observations:

* **Condition**: the last ``obs_horizon`` (2) steps of [standardised features; standardised proprio]
  (and the prompt, when ``prompt_dim`` > 0; statistics of the training demos, stored with the policy),
  flattened; at an episode's start the first observation is repeated.
* **Prediction**: ``pred_horizon`` (16) actions starting at the current step, normalised per dimension
  to [-1, 1] with the min/max of the training actions (buffers). Demo windows that run past the end
  of an episode repeat its last action. (Chi et al. start the predicted window ``obs_horizon - 1``
  steps in the past; here it starts at the current step, so nothing is predicted that is not executed.)
* **Execution**: the first ``action_horizon`` (8) actions of a plan are executed one per :meth:`act`
  call, then the policy re-plans from the newest observations (receding horizon).
* **Denoiser**: a 1-D temporal convolutional U-Net over the action sequence, with FiLM conditioning
  (a per-channel scale and bias computed from [sinusoidal diffusion-step embedding; condition], applied
  as ``h * (1 + scale) + bias``) in every residual block. It is written here (:class:`ConditionalUnet1D`) because diffusers'
  ``UNet1DModel`` has no conditioning input besides the timestep (no FiLM from a global vector, no
  way to pass the observations), so it cannot be a conditional action denoiser; the blocks follow
  Chi et al.'s ``ConditionalUnet1D`` (Conv1d-GroupNorm-Mish residual blocks, stride-2 down path and
  transposed-conv up path with skip connections). The sinusoidal step embedding is diffusers'.
* **Noise schedule**: diffusers' ``DDPMScheduler`` for training (100 train timesteps,
  ``squaredcos_cap_v2``, epsilon prediction, ``clip_sample``); sampling uses a ``DDIMScheduler`` built
  from the same config with ``num_inference_steps`` (10) deterministic (eta = 0) steps.
* **EMA**: ``diffusers.training_utils.EMAModel`` (warm-up, power 3/4, decay capped at ``ema_decay``)
  averages the weights during :meth:`DiffusionPolicy.fit`. The EMA object itself is training-only
  state: at each ``checkpoint_at`` step the EMA weights are swapped into the network for
  ``on_checkpoint(step)`` and swapped back afterwards, and at the end of ``fit`` they are copied in for
  good, so ``state_dict()`` (network + normalisers) is exactly the policy that acts; the raw
  (non-averaged) weights are discarded.

Determinism: ``fit`` draws the initial weights inside ``torch.random.fork_rng`` seeded with ``seed``
(the process-global RNG is left as it was), and minibatches, noise and diffusion timesteps from a
``torch.Generator`` seeded with ``seed``. ``seed`` is also stored as the ``sample_seed`` buffer;
:meth:`DiffusionPolicy.reset` re-seeds the sampling generator with it, so the actions of a rollout
depend only on the state dict and the observations since the last ``reset`` (a reloaded policy acts
identically).

Sizes: the defaults (U-Net ``down_dims`` (64, 128), step embedding 64, ~1.4M parameters, batch 128,
lr 1e-3 with cosine decay, ``default_steps`` 1500) are a CPU setting: on 50 demos x 100 steps
(features 128, proprio 4) one gradient step costs ~0.16 s of one core, so the fit takes ~4 min of one
core (242 s CPU time for 1500 steps, one torch thread, on a shared 2-core machine:
docs/evidence/timing-diffusion-fit.json, ``scripts/measure_timings.py diffusion-fit``). The paper's setting, for a GPU, is
``down_dims=(256, 512, 1024)``, ``step_embed_dim=256`` (~69M parameters here), 100 DDPM steps, batch 256,
lr 1e-4 with warm-up, ``ema_decay`` 0.9999, and far longer training.

    policy = DiffusionPolicy(obs_dim=128, proprio_dim=4, action_dim=4)
    history = policy.fit(train_episodes, steps=policy.default_steps, seed=0)
    policy.reset(batch=8)
    action = policy.act(features, proprio)       # (8, 4) float32 in [-1, 1]; re-plans every 8 calls
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
from diffusers import DDIMScheduler, DDPMScheduler
from diffusers.models.embeddings import Timesteps
from diffusers.training_utils import EMAModel
from torch import nn
from tqdm import tqdm

from mvbench.evaluation.conditioning import policy_input
from mvbench.evaluation.policies.base import EpisodeFeatures, Policy


class Conv1dBlock(nn.Sequential):
    """Conv1d (same length) -> GroupNorm -> Mish."""

    def __init__(self, c_in: int, c_out: int, kernel_size: int, n_groups: int):
        super().__init__(nn.Conv1d(c_in, c_out, kernel_size, padding=kernel_size // 2),
                         nn.GroupNorm(n_groups, c_out), nn.Mish())  # fmt: skip


class FiLMResBlock1D(nn.Module):
    """Two conv blocks; between them the conditioning vector scales and shifts every channel (FiLM).

    The scale is applied as ``1 + scale`` (as diffusers' ``scale_shift`` resnets do), so that a block starts
    near the identity modulation; Chi et al. multiply by ``scale`` itself.
    """

    def __init__(self, c_in: int, c_out: int, cond_dim: int, kernel_size: int, n_groups: int):
        super().__init__()
        self.block1 = Conv1dBlock(c_in, c_out, kernel_size, n_groups)
        self.block2 = Conv1dBlock(c_out, c_out, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * c_out))
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)  # (B, C, 1) each
        h = self.block1(x) * (1 + scale) + bias
        return self.block2(h) + self.skip(x)


class ConditionalUnet1D(nn.Module):
    """Noise predictor eps(x_k, k | cond) over an action sequence ``(B, T, A)``, FiLM-conditioned.

    Each level of the down path is two FiLM residual blocks and (except the last) a stride-2 conv;
    the up path mirrors it on [upsampled; skip] channels, so ``T`` must be divisible by
    ``2 ** (len(down_dims) - 1)``.
    """

    def __init__(self, action_dim: int, cond_dim: int, down_dims: Sequence[int] = (64, 128),
                 step_embed_dim: int = 64, kernel_size: int = 5, n_groups: int = 8):  # fmt: skip
        super().__init__()
        self.step_embed = nn.Sequential(Timesteps(step_embed_dim, flip_sin_to_cos=True, downscale_freq_shift=0),
                                        nn.Linear(step_embed_dim, 4 * step_embed_dim), nn.Mish(),
                                        nn.Linear(4 * step_embed_dim, step_embed_dim))  # fmt: skip
        c = step_embed_dim + cond_dim
        dims = [action_dim, *down_dims]
        n = len(down_dims)

        def res(c_in: int, c_out: int) -> FiLMResBlock1D:
            return FiLMResBlock1D(c_in, c_out, c, kernel_size, n_groups)

        self.down = nn.ModuleList(
            nn.ModuleList([res(d_in, d_out), res(d_out, d_out),
                           nn.Conv1d(d_out, d_out, 3, stride=2, padding=1) if i < n - 1 else nn.Identity()])
            for i, (d_in, d_out) in enumerate(zip(dims[:-1], dims[1:]))
        )  # fmt: skip
        self.mid = nn.ModuleList([res(dims[-1], dims[-1]), res(dims[-1], dims[-1])])
        # Up level i undoes down level i+1: [x; output of down level i+1] -> down_dims[i] channels, 2x length.
        self.up = nn.ModuleList(
            nn.ModuleList([res(2 * down_dims[i + 1], down_dims[i]), res(down_dims[i], down_dims[i]),
                           nn.ConvTranspose1d(down_dims[i], down_dims[i], 4, stride=2, padding=1)])
            for i in reversed(range(n - 1))
        )  # fmt: skip
        self.final = nn.Sequential(Conv1dBlock(down_dims[0], down_dims[0], kernel_size, n_groups),
                                   nn.Conv1d(down_dims[0], action_dim, 1))  # fmt: skip

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """``sample`` ``(B, T, A)``, ``timestep`` ``(B,)`` ints, ``cond`` ``(B, C)`` -> eps ``(B, T, A)``."""
        c = torch.cat([self.step_embed(timestep.to(sample.device)), cond], dim=-1)
        x, skips = sample.transpose(1, 2), []
        for res1, res2, down in self.down:
            x = res2(res1(x, c), c)
            skips.append(x)
            x = down(x)
        for block in self.mid:
            x = block(x, c)
        # One up level fewer than down levels: as in Chi et al., the first level's output is not used.
        for res1, res2, up in self.up:
            x = up(res2(res1(torch.cat([x, skips.pop()], dim=1), c), c))
        return self.final(x).transpose(1, 2)


class DiffusionPolicy(Policy):
    name = "diffusion"
    code_version = 1
    default_steps = 1500

    def __init__(self, obs_dim: int, proprio_dim: int, action_dim: int, prompt_dim: int = 0,
                 obs_horizon: int = 2, pred_horizon: int = 16, action_horizon: int = 8,
                 down_dims: Sequence[int] = (64, 128), step_embed_dim: int = 64, kernel_size: int = 5,
                 n_groups: int = 8, num_train_timesteps: int = 100, num_inference_steps: int = 10,
                 lr: float = 1e-3, weight_decay: float = 1e-6, batch_size: int = 128, ema_decay: float = 0.999,
                 plucker: Sequence[int] | None = None):  # fmt: skip
        super().__init__(obs_dim, proprio_dim, action_dim, prompt_dim, plucker)
        if not 1 <= action_horizon <= pred_horizon:
            raise ValueError(f"action_horizon must be in [1, pred_horizon={pred_horizon}], got {action_horizon}")
        if pred_horizon % 2 ** (len(down_dims) - 1):
            raise ValueError(f"pred_horizon={pred_horizon} must be divisible by 2**(len(down_dims)-1) "
                             f"for down_dims={tuple(down_dims)}")  # fmt: skip
        self.obs_horizon, self.pred_horizon, self.action_horizon = obs_horizon, pred_horizon, action_horizon
        self.down_dims, self.step_embed_dim = tuple(down_dims), step_embed_dim
        self.kernel_size, self.n_groups = kernel_size, n_groups
        self.num_train_timesteps, self.num_inference_steps = num_train_timesteps, num_inference_steps
        self.lr, self.weight_decay, self.batch_size, self.ema_decay = lr, weight_decay, batch_size, ema_decay
        self.norm = policy_input(obs_dim + proprio_dim + prompt_dim, self.plucker)
        d_obs = self.norm.out_dim
        self.register_buffer("action_min", -torch.ones(action_dim))
        self.register_buffer("action_max", torch.ones(action_dim))
        self.register_buffer("sample_seed", torch.zeros((), dtype=torch.int64))
        self.net = ConditionalUnet1D(action_dim, obs_horizon * d_obs, self.down_dims, step_embed_dim,
                                     kernel_size, n_groups)  # fmt: skip
        self.noise_scheduler = DDPMScheduler(num_train_timesteps=num_train_timesteps,
                                             beta_schedule="squaredcos_cap_v2", clip_sample=True,
                                             prediction_type="epsilon")  # fmt: skip
        self.sampler = DDIMScheduler.from_config(self.noise_scheduler.config)
        self._history: torch.Tensor | None = None  # (B, obs_horizon, d_obs) normalised observations
        self._plan: torch.Tensor | None = None  # (B, action_horizon, A) actions still to execute
        self._plan_step = 0
        self._batch: int | None = None  # set by reset(); act() before any reset() resets to its batch
        self._gen = torch.Generator()

    def config(self) -> dict[str, Any]:
        return {"obs_horizon": self.obs_horizon, "pred_horizon": self.pred_horizon,
                "action_horizon": self.action_horizon, "down_dims": list(self.down_dims),
                "step_embed_dim": self.step_embed_dim, "kernel_size": self.kernel_size, "n_groups": self.n_groups,
                "num_train_timesteps": self.num_train_timesteps, "num_inference_steps": self.num_inference_steps,
                "lr": self.lr, "weight_decay": self.weight_decay, "batch_size": self.batch_size,
                "ema_decay": self.ema_decay}  # fmt: skip

    # -- normalisation -----------------------------------------------------------------------------

    def _action_range(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Centre and half-range of the training actions (a constant dimension maps to 0)."""
        return (self.action_max + self.action_min) / 2, ((self.action_max - self.action_min) / 2).clamp(min=1e-4)

    def normalize_actions(self, a: torch.Tensor) -> torch.Tensor:
        centre, half = self._action_range()
        return (a - centre) / half

    def unnormalize_actions(self, a: torch.Tensor) -> torch.Tensor:
        centre, half = self._action_range()
        return a * half + centre

    def _obs(self, features, proprio, prompts=None) -> np.ndarray:
        parts = [np.asarray(features, np.float32), np.asarray(proprio, np.float32)]
        if self.prompt_dim:
            parts.append(np.asarray(prompts, np.float32))
        return np.concatenate(parts, axis=1)

    # -- training ----------------------------------------------------------------------------------

    def _windows(self, episodes: Sequence[EpisodeFeatures]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stacked observations ``(N, D)`` and actions ``(N, A)``, and for every step of every demo the rows
        of its observation window ``(N, obs_horizon)`` (clamped to the episode's first step) and of its
        action window ``(N, pred_horizon)`` (clamped to the episode's last step)."""
        obs = np.concatenate([self._obs(e.features, e.proprio, e.prompts) for e in episodes])
        actions = np.concatenate([e.actions for e in episodes]).astype(np.float32)
        obs_idx, act_idx, start = [], [], 0
        for e in episodes:
            t = np.arange(len(e))[:, None]
            obs_idx.append(start + np.clip(t + np.arange(1 - self.obs_horizon, 1), 0, None))
            act_idx.append(start + np.clip(t + np.arange(self.pred_horizon), None, len(e) - 1))
            start += len(e)
        return obs, actions, np.concatenate(obs_idx), np.concatenate(act_idx)

    def fit(self, episodes, steps, seed, progress=False, on_checkpoint: Callable[[int], None] | None = None,
            checkpoint_at=()):  # fmt: skip
        obs_np, act_np, obs_idx, act_idx = self._windows(episodes)
        self.norm.fit(obs_np)
        self.action_min.copy_(torch.as_tensor(act_np.min(0)))
        self.action_max.copy_(torch.as_tensor(act_np.max(0)))
        self.sample_seed.fill_(int(seed))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            for m in self.net.modules():
                if m is not self.net and hasattr(m, "reset_parameters"):
                    m.reset_parameters()
            if self.norm.trainable:  # the Plücker encoder, after the net (whose draws stay as they were)
                for m in self.norm.modules():
                    if isinstance(m, nn.Conv2d):
                        m.reset_parameters()
        dev = self.action_min.device
        gen = torch.Generator().manual_seed(seed)
        with torch.no_grad():
            # a trainable input block (a Plücker encoder) runs on every batch; a normaliser once, here
            obs = torch.as_tensor(obs_np, device=dev) if self.norm.trainable else self.norm(torch.as_tensor(obs_np, device=dev))
            actions = self.normalize_actions(torch.as_tensor(act_np, device=dev))
        obs_idx, act_idx = torch.as_tensor(obs_idx, device=dev), torch.as_tensor(act_idx, device=dev)
        params = list(self.net.parameters()) + (list(self.norm.parameters()) if self.norm.trainable else [])
        opt = torch.optim.AdamW(params, lr=self.lr, weight_decay=self.weight_decay, foreach=True)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(steps, 1))
        ema = EMAModel(params, decay=self.ema_decay, use_ema_warmup=True, power=0.75, foreach=True)
        at, history, n = set(checkpoint_at), [], len(obs_idx)
        b = min(self.batch_size, n)
        self.train()
        for step in tqdm(range(1, steps + 1), desc="diffusion", unit="step", disable=not progress, leave=False):
            idx = torch.randint(0, n, (b,), generator=gen).to(dev)
            window = obs[obs_idx[idx]]  # (b, obs_horizon, D)
            if self.norm.trainable:
                window = self.norm(window.flatten(0, 1)).reshape(b, self.obs_horizon, -1)
            cond = window.flatten(1)
            x0 = actions[act_idx[idx]]
            noise = torch.randn(x0.shape, generator=gen).to(dev)
            t = torch.randint(0, self.num_train_timesteps, (b,), generator=gen).to(dev)
            loss = nn.functional.mse_loss(self.net(self.noise_scheduler.add_noise(x0, noise, t), t, cond), noise)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            ema.step(params)
            if step % 100 == 0 or step == steps:
                history.append({"step": step, "loss": float(loss.detach())})
            if on_checkpoint is not None and step in at:
                ema.store(params)
                ema.copy_to(params)
                self.eval()
                on_checkpoint(step)
                ema.restore(params)
                self.train()
        if steps > 0:
            ema.copy_to(params)
        self.eval()
        return history

    # -- acting ------------------------------------------------------------------------------------

    def reset(self, batch: int = 1) -> None:
        """Forget the observation history and the action plan of all ``batch`` envs, and re-seed the
        sampling noise with ``sample_seed`` (the ``seed`` of :meth:`fit`). All envs act on every call."""
        self._batch = batch
        self._history, self._plan, self._plan_step = None, None, 0
        self._gen.manual_seed(int(self.sample_seed))

    @torch.no_grad()
    def sample(self, cond: torch.Tensor) -> torch.Tensor:
        """DDIM sample of a normalised action sequence ``(B, pred_horizon, A)`` given flattened conditions
        ``(B, C)``; the initial noise comes from the policy's sampling generator."""
        self.sampler.set_timesteps(self.num_inference_steps, device=cond.device)
        x = torch.randn((len(cond), self.pred_horizon, self.action_dim), generator=self._gen).to(cond.device)
        for t in self.sampler.timesteps:
            eps = self.net(x, t.expand(len(cond)), cond)
            x = self.sampler.step(eps, t, x).prev_sample
        return x

    @torch.no_grad()
    def act(self, features, proprio, prompts=None):
        o = self.norm(torch.as_tensor(self._obs(features, proprio, prompts), device=self.action_min.device))
        if self._batch is None:
            self.reset(len(o))
        if len(o) != self._batch:
            raise ValueError(f"act() got a batch of {len(o)} observations after reset(batch={self._batch})")
        if self._history is None:
            self._history = o[:, None].repeat(1, self.obs_horizon, 1)
        else:
            self._history = torch.cat([self._history[:, 1:], o[:, None]], dim=1)
        if self._plan is None or self._plan_step >= self.action_horizon:
            plan = self.sample(self._history.flatten(1))[:, : self.action_horizon]
            self._plan, self._plan_step = self.unnormalize_actions(plan).clamp(-1, 1), 0
        action = self._plan[:, self._plan_step]
        self._plan_step += 1
        return action.cpu().numpy().astype(np.float32)

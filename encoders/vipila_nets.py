"""ViPILA's two networks, scaled down from UniSkill's ISD/FSD (see ../shared/METHODS.md).

* :class:`InverseDynamics` E(o_t, o_t+k) -> z: a conv stem per frame (8x8 tokens, d 128), learned
  spatial and temporal position embeddings, blocks of [spatial self-attention within a frame,
  *causal* temporal attention across the two frames per patch, MLP], the last frame's tokens
  mean-pooled, then Linear, LayerNorm, Linear -> z. Because the temporal attention is causal, the
  first frame's tokens never see the second frame: run on one frame (T = 1) the same network gives
  that frame's own features, which is what the frozen encoder exposes.
* :class:`ForwardDynamics` D(o_t, z) -> o_t+k: a small pixel-space diffusers ``UNet2DModel``
  (channels 32/64/128) on [noisy x; o_t] (6 input channels), with z projected onto the time
  embedding (added, then FiLM scale/shift in every ResNet block). x is the next frame, or with
  ``residual`` (the default) the change (o_t+k - o_t) / 2; the U-Net predicts what the scheduler's
  ``prediction`` type says (noise, the clean x, or velocity). DDPM training, DDIM sampling; z is
  dropped to a learned null latent for classifier-free guidance. The IDM's z is optionally
  standardised by a non-affine BatchNorm (running statistics once frozen): over the whole batch
  (``z_norm="batch"``) or per camera (``"view"``, the default, :class:`ViewNorm`).

Images enter both networks in [-1, 1], ``(B, 3, H, W)``.
"""

from __future__ import annotations

import torch
from diffusers import DDIMScheduler, DDPMScheduler, UNet2DModel
from torch import nn

from mvbench.encoders.vit import ConvStem


class STBlock(nn.Module):
    """Spatial attention within each frame, causal temporal attention per patch, MLP (all pre-norm)."""

    def __init__(self, dim: int, heads: int):
        super().__init__()
        self.n1, self.n2, self.n3 = nn.LayerNorm(dim), nn.LayerNorm(dim), nn.LayerNorm(dim)
        self.spatial = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.temporal = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # (B, T, N, d)
        b, t, n, d = x.shape
        h = x.reshape(b * t, n, d)
        hn = self.n1(h)
        h = h + self.spatial(hn, hn, hn, need_weights=False)[0]
        h = h.reshape(b, t, n, d).transpose(1, 2).reshape(b * n, t, d)
        hn = self.n2(h)
        causal = torch.ones(t, t, dtype=torch.bool, device=x.device).triu(1)  # True = may not attend
        h = h + self.temporal(hn, hn, hn, attn_mask=causal, need_weights=False)[0]
        h = h.reshape(b, n, t, d).transpose(1, 2)
        return h + self.mlp(self.n3(h))


class ViewNorm(nn.Module):
    """One non-affine BatchNorm per view group (0 = the ego camera, 1 = the exo camera).

    A BatchNorm shared by both views only makes the mean over *both* views zero, so each view's mean
    latent can sit on the opposite side of 0 and every ego/exo pair then has a lower cosine for it
    (measured in docs/vipila-shared-batchnorm.md). Standardising each view's latents separately takes that
    offset out.
    """

    def __init__(self, dim: int, groups: int = 2):
        super().__init__()
        self.norms = nn.ModuleList(nn.BatchNorm1d(dim, affine=False, eps=1e-8) for _ in range(groups))

    def forward(self, z: torch.Tensor, group: torch.Tensor) -> torch.Tensor:
        out = torch.empty_like(z)
        for g, bn in enumerate(self.norms):
            rows = group == g
            if rows.any():
                out[rows] = bn(z[rows])
        return out


class InverseDynamics(nn.Module):
    def __init__(self, dim: int = 128, depth: int = 2, heads: int = 4, latent_dim: int = 32, image_size: int = 64,
                 z_norm: str = "view"):  # fmt: skip
        super().__init__()
        self.stem = ConvStem(dim)
        n = (image_size // self.stem.stride) ** 2
        self.spatial_pos = nn.Parameter(torch.randn(1, 1, n, dim) * 0.02)
        self.temporal_pos = nn.Parameter(torch.randn(1, 2, 1, dim) * 0.02)
        self.blocks = nn.ModuleList(STBlock(dim, heads) for _ in range(depth))
        self.norm = nn.LayerNorm(dim)
        self.head = nn.Sequential(nn.Linear(dim, dim), nn.LayerNorm(dim), nn.Linear(dim, latent_dim))
        # z standardised over the batch or per view (running statistics when frozen), see the module docstring
        self.z_norm = {"batch": nn.BatchNorm1d(latent_dim, affine=False, eps=1e-8), "view": ViewNorm(latent_dim),
                       "none": None}[z_norm]  # fmt: skip

    def tokens(self, frames: list[torch.Tensor]) -> torch.Tensor:
        """Frames (each ``(B, 3, H, W)`` in [-1, 1]) -> normalised tokens ``(B, T, N, d)``."""
        x = torch.stack([self.stem(f) for f in frames], dim=1)
        x = x + self.spatial_pos + self.temporal_pos[:, : len(frames)]
        for blk in self.blocks:
            x = blk(x)
        return self.norm(x)

    def frame_features(self, x: torch.Tensor) -> torch.Tensor:
        """One frame's features ``(B, d)``: its tokens (T = 1, identical to o_t's inside a pair), mean-pooled."""
        return self.tokens([x])[:, 0].mean(dim=1)

    def forward(self, o_t: torch.Tensor, o_tk: torch.Tensor, group: torch.Tensor | None = None) -> torch.Tensor:
        """z ``(B, latent)``; ``group`` ``(B,)`` (0 = ego, 1 = exo) picks each row's statistics under ``ViewNorm``."""
        z = self.head(self.tokens([o_t, o_tk])[:, -1].mean(dim=1))
        if isinstance(self.z_norm, ViewNorm):
            if group is None:
                raise ValueError("z_norm='view' needs each row's view group (0 = ego, 1 = exo)")
            return self.z_norm(z, group.to(z.device))
        return z if self.z_norm is None else self.z_norm(z)


class ForwardDynamics(nn.Module):
    def __init__(self, latent_dim: int = 32, channels: tuple[int, ...] = (32, 64, 128), image_size: int = 64,
                 train_timesteps: int = 100, mid_attention: bool = True, prediction: str = "sample",
                 residual: bool = True):  # fmt: skip
        super().__init__()
        emb = channels[0] * 4
        self.residual, self.prediction = bool(residual), prediction
        self.unet = UNet2DModel(
            sample_size=image_size, in_channels=6, out_channels=3, block_out_channels=tuple(channels),
            down_block_types=("DownBlock2D",) * len(channels), up_block_types=("UpBlock2D",) * len(channels),
            layers_per_block=1, norm_num_groups=8, attention_head_dim=32, add_attention=mid_attention,
            class_embed_type="identity", resnet_time_scale_shift="scale_shift",
        )  # fmt: skip
        self.z_proj = nn.Sequential(nn.Linear(latent_dim, emb), nn.SiLU(), nn.Linear(emb, emb))
        self.null_z = nn.Parameter(torch.zeros(latent_dim))
        self.train_timesteps = int(train_timesteps)
        self.scheduler = DDPMScheduler(num_train_timesteps=self.train_timesteps, beta_schedule="squaredcos_cap_v2",
                                       clip_sample=True, prediction_type=prediction)  # fmt: skip

    def target(self, o_t: torch.Tensor, o_tk: torch.Tensor) -> torch.Tensor:
        """What is diffused: the next frame, or (``residual``) the change (o_t+k - o_t) / 2, both in [-1, 1]."""
        return (o_tk - o_t) / 2 if self.residual else o_tk

    def frame(self, o_t: torch.Tensor, x0: torch.Tensor) -> torch.Tensor:
        return (o_t + 2 * x0).clamp(-1, 1) if self.residual else x0

    def net(self, noisy: torch.Tensor, t: torch.Tensor, o_t: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The U-Net's output (noise, x0 or velocity, as ``prediction`` says) for [noisy; o_t] given z."""
        return self.unet(torch.cat([noisy, o_t], dim=1), t, class_labels=self.z_proj(z)).sample

    def loss(self, o_t: torch.Tensor, o_tk: torch.Tensor, z: torch.Tensor, z_dropout: float = 0.1,
             z_other: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor | None]:  # fmt: skip
        """Per-sample diffusion MSE ``(B,)``; noise, timesteps and z-dropout from torch's global RNG.

        With ``z_other`` (``(M, latent)``, M <= B: e.g. the latents of other transitions) also the loss of
        the first M samples, same noise, timesteps and dropout, given ``z_other`` instead of z (no
        gradient): how much z tells the forward model.
        """
        b, dev = o_t.shape[0], o_t.device  # drawn on the CPU generator (the one the trainer saves), on any device
        x0 = self.target(o_t, o_tk)
        noise = torch.randn(x0.shape).to(dev)
        t = torch.randint(0, self.train_timesteps, (b,)).to(dev)
        drop = (torch.rand(b) < z_dropout).to(dev)
        null = self.null_z.expand_as(z)
        noisy = self.scheduler.add_noise(x0, noise, t)
        if self.prediction == "epsilon":
            want = noise
        elif self.prediction == "sample":
            want = x0
        else:
            want = self.scheduler.get_velocity(x0, noise, t)
        d = ((self.net(noisy, t, o_t, torch.where(drop[:, None], null, z)) - want) ** 2).mean(dim=(1, 2, 3))
        if z_other is None:
            return d, None
        m = z_other.shape[0]
        with torch.no_grad():
            zo = torch.where(drop[:m, None], null[:m], z_other.detach())
            d_other = ((self.net(noisy[:m], t[:m], o_t[:m], zo) - want[:m]) ** 2).mean(dim=(1, 2, 3))
        return d, d_other

    @torch.no_grad()
    def sample(self, o_t: torch.Tensor, z: torch.Tensor, steps: int = 10, guidance: float = 1.0,
               generator: torch.Generator | None = None) -> torch.Tensor:  # fmt: skip
        """DDIM sample of o_t+k given o_t and z, in [-1, 1] (guidance > 1: classifier-free guidance)."""
        ddim = DDIMScheduler.from_config(self.scheduler.config)
        ddim.set_timesteps(steps, device=o_t.device)
        x = torch.randn(o_t.shape, generator=generator, device="cpu").to(o_t.device)
        null = self.null_z.expand_as(z)
        for t in ddim.timesteps:
            tt = t.expand(o_t.shape[0])
            e = self.net(x, tt, o_t, z)
            if guidance != 1.0:
                e = self.net(x, tt, o_t, null) + guidance * (e - self.net(x, tt, o_t, null))
            x = ddim.step(e, t, x).prev_sample
        return self.frame(o_t, x.clamp(-1, 1))

"""``mv-mae``: the Multi-View Masked Autoencoder (Seo et al., 2023), scaled to a 2-core CPU.

A training sample is a clip of ``frames`` time steps (``frame_gap`` apart) of every view of the
dataset's time-synchronised views. Each 64x64 image goes through one conv stem **shared by all
views** (the paper: "convolutional layers that share parameters"; the views are told apart by a
learnable view embedding) to an 8x8 token grid; to each token we add a fixed 2-D sin-cos position,
a learnable view embedding and a learnable time embedding. *View masking*: in every frame one whole
view, drawn at random, is masked, and random tokens of the other views are masked too, so that
``mask_ratio`` of all tokens are hidden (0.9: with two views 12 of 128 tokens per frame stay
visible). A ViT encoder runs over the visible tokens of all frames and views; a ViT decoder gets
them back with mask tokens (plus its own position/view/time embeddings) and one reward token per
frame, and predicts the 8x8-pixel patches of **all** views (MSE over all patches, as the public
code does) and the frame's reward (MSE in symlog space, weight ``reward_weight``).

Frozen features (the agent's view of it): one frame, no mask. ``per_view[v]`` is the encoder run
on view ``v``'s tokens alone, mean-pooled, so a single-view agent gets the same features whichever
other cameras are present; ``fused`` is the encoder run jointly over the tokens of all the views
given, mean-pooled (``fused_dim`` = ``dim`` for any number of views). Any subset of the pretraining
views can be encoded; another view is an error.

Paper (MV-MWM code) vs these CPU defaults (``--preset gpu`` has the paper's, at d 256 and 8 + 6 blocks):

============================  ============================  ====================
setting                       paper                         here
============================  ============================  ====================
image / token grid / patch    96x96 / 6x6 / 16x16           64x64 / 8x8 / 8x8
conv stem                     4 convs 16-128 ch, shared     3 convs 32-128 (MWM), shared
encoder                       d 256, 8 blocks, 4 heads      d 128, 3 blocks, 4 heads
decoder                       d 256, 6 blocks               d 128, 2 blocks
frames per clip               4 consecutive                 2 consecutive (``frames``, ``frame_gap``)
mask ratio                    0.95 (multi-view)             0.9 (``mask_ratio``)
optimiser                     Adam 3e-4, wd 1e-6            AdamW 1e-3, wd 0.05
learning-rate warm-up         2500 of 10k offline steps     none (``warmup_steps`` in the training settings)
batch / steps                 1024 frames / 10k, then RL    16 clips / 1500 (``defaults``)
input and target pixels       ImageNet mean/std             the same (as the code)
proprio into encoder          yes (for the agent)           no (images only)
view/time embedding init      not stated (MAE: 0.02)        0.5 (``EMBED_STD``), to learn in CPU budgets
reward loss weight            1                             0.1 (``reward_weight``)
stem tokens                   added to the embeddings       LayerNorm first (``stem_norm``)
pixel output bias             zero                          starts at the mean image (``bias_init``)
============================  ============================  ====================

Unnormalised, the stem's tokens (norm ~0.6) are a 5% perturbation of the embeddings (~11), hence
``stem_norm``. Each of the paper's settings in the rows from frames to bias was measured against these at
the 1500-step budget on the same data (docs/encoders.md, "MV-MAE at the paper's settings"): every one of
them, alone or together, left the hidden views' reconstructions nearer the mean image than these, so
they stay the CPU defaults and the paper's are ``--preset gpu``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import torch
from torch import nn

from mvbench.data.demos import DemoData
from mvbench.encoders.base import PRIVILEGED, EncoderOutput, FrozenEncoder, Pretrainable, to_unit_float
from mvbench.encoders.vit import ConvStem, keep_count, patchify, sincos_2d, transformer
from mvbench.errors import MvbenchError, unknown

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
EMBED_STD = 0.5  # initial scale of the learnable view and time embeddings
BIAS_INITS = ("zero", "mean")  # where the per-patch output bias starts: zero (the paper) or the mean image


def symlog(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.log1p(x.abs())


class MVMAEEncoder(Pretrainable, FrozenEncoder):
    id = "mv-mae"
    code_version = 3
    # the CPU budget's settings: the paper's optimiser, warm-up, clip length, mask ratio, reward weight and zero
    # output bias each learnt less in 1500 steps (docs/encoders.md, "MV-MAE at the paper's settings")
    defaults = {"steps": 1500, "batch_size": 16, "lr": 1e-3, "weight_decay": 0.05}
    # MV-MWM code: d 256, 8 + 6 layers, T 4 consecutive, ~5% of tokens kept, reward weight 1, output bias from zero,
    # Adam 3e-4 with weight decay 1e-6 and a linear warm-up over the first 2500 of its 10k offline steps
    gpu_settings = {"steps": 10000, "batch_size": 32, "lr": 3e-4, "weight_decay": 1e-6, "warmup_steps": 2500,
                    "config": {"dim": 256, "depth": 8, "decoder_depth": 6, "frames": 4, "mask_ratio": 0.95,
                               "reward_weight": 1.0, "bias_init": "zero"}}  # fmt: skip

    def __init__(self, views: Sequence[str] = ("front", "wrist"), dim: int = 128, depth: int = 3,
                 decoder_depth: int = 2, heads: int = 4, mask_ratio: float = 0.9, frames: int = 2,
                 frame_gap: int = 1, reward_weight: float = 0.1, image_size: int = 64,
                 bias_init: str = "mean"):  # fmt: skip
        super().__init__()
        if bias_init not in BIAS_INITS:
            raise unknown("bias_init", bias_init, BIAS_INITS)
        self.views = tuple(views)
        if len(self.views) < 2 or len(set(self.views)) != len(self.views):
            raise MvbenchError(f"MV-MAE needs at least two distinct views, got {list(self.views)}")
        if frames < 1 or frame_gap < 1:
            raise MvbenchError(f"MV-MAE needs frames >= 1 and frame_gap >= 1, got {frames} and {frame_gap}")
        self.dim, self.depth, self.decoder_depth, self.heads = dim, depth, decoder_depth, heads
        self.mask_ratio, self.frames, self.frame_gap = float(mask_ratio), int(frames), int(frame_gap)
        self.reward_weight, self.image_size, self.feature_dim = float(reward_weight), int(image_size), dim
        self.bias_init = bias_init
        self.stem = ConvStem(dim)
        # The conv stem's tokens start at norm ~0.6, the position + view + time embeddings at ~11: without a
        # norm the images start as a ~5% perturbation of what the encoder sees.
        self.stem_norm = nn.LayerNorm(dim)
        self.patch = self.stem.stride  # one pixel patch per token
        grid = image_size // self.patch
        self.n_tokens = grid * grid
        n_views = len(self.views)
        # Visible tokens per frame: never more than the views that are not view-masked hold.
        self.keep_per_frame = min(keep_count(n_views * self.n_tokens, self.mask_ratio), (n_views - 1) * self.n_tokens)
        self.register_buffer("pos", sincos_2d(grid, dim), persistent=False)
        self.register_buffer("pix_mean", torch.tensor(IMAGENET_MEAN)[:, None, None], persistent=False)
        self.register_buffer("pix_std", torch.tensor(IMAGENET_STD)[:, None, None], persistent=False)
        # View and time embeddings start at the sin-cos positions' scale (not MAE's 0.02 for tokens): with
        # 0.02 the decoder cannot tell a front mask token from a wrist one for hundreds of CPU steps.
        std = EMBED_STD
        self.view_embed = nn.Parameter(torch.randn(n_views, dim) * std)
        self.time_embed = nn.Parameter(torch.randn(frames, dim) * std)
        self.encoder = transformer(dim, depth, heads)
        self.norm = nn.LayerNorm(dim)
        self.dec_in = nn.Linear(dim, dim)
        self.dec_view_embed = nn.Parameter(torch.randn(n_views, dim) * std)
        self.dec_time_embed = nn.Parameter(torch.randn(frames, dim) * std)
        self.mask_token = nn.Parameter(torch.randn(1, 1, dim) * 0.02)
        self.reward_token = nn.Parameter(torch.randn(1, 1, dim) * 0.02)
        self.decoder = transformer(dim, decoder_depth, heads)
        self.dec_norm = nn.LayerNorm(dim)
        self.pixel_head = nn.Linear(dim, self.patch * self.patch * 3)
        # A learnable output bias per view and patch; with bias_init="mean" from_demos starts it at the training
        # frames' mean image (standardised), so the decoder learns what the other views tell beyond that mean;
        # "zero": the paper's start. Built directly (as a checkpoint is loaded) it is zero.
        self.pixel_bias = nn.Parameter(torch.zeros(n_views, self.n_tokens, self.patch * self.patch * 3))
        self.reward_head = nn.Linear(dim, 1)

    def config(self) -> dict[str, Any]:
        return {"views": list(self.views), "dim": self.dim, "depth": self.depth, "decoder_depth": self.decoder_depth,
                "heads": self.heads, "mask_ratio": self.mask_ratio, "frames": self.frames,
                "frame_gap": self.frame_gap, "reward_weight": self.reward_weight,
                "image_size": self.image_size, "bias_init": self.bias_init}  # fmt: skip

    @classmethod
    def from_demos(cls, demos: DemoData, **config: Any) -> MVMAEEncoder:
        views = config.pop("views", None)
        if views is None:
            views = demos.paired_views
            if len(views) < 2:
                raise MvbenchError(
                    f"MV-MAE needs at least two time-synchronised views; dataset {str(demos.root)!r} has "
                    f"{', '.join(views) or 'none'} in every episode (views seen: {', '.join(demos.views)})"
                )
        demos.require_views(list(views), paired=True)
        model = cls(views=views, **config)
        if model.bias_init == "mean":
            with torch.no_grad():
                for j, view in enumerate(model.views):
                    mean = model.standardize(torch.as_tensor(mean_image(demos, view)).permute(2, 0, 1))
                    model.pixel_bias[j] = patchify(mean[None], model.patch)[0]
        return model

    def fused_dim(self, views: Sequence[str]) -> int:
        return self.dim

    # ------------------------------------------------------------------ frozen features
    def _frame_tokens(self, x: torch.Tensor, view: str) -> torch.Tensor:
        """One view's standardised images ``(B, 3, H, W)`` -> encoder input tokens at time 0, ``(B, N, d)``."""
        return self.stem_norm(self.stem(x)) + self.pos + self.view_embed[self.views.index(view)] + self.time_embed[0]

    def _pool(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.norm(self.encoder(tokens)).mean(dim=1)

    def standardize(self, x: torch.Tensor) -> torch.Tensor:
        """``(..., 3, H, W)`` in [0, 1] -> ImageNet-standardised (the public code's input and target space)."""
        return (x - self.pix_mean) / self.pix_std

    def unstandardize_patches(self, patches: torch.Tensor) -> torch.Tensor:
        """Standardised patches ``(..., p*p*3)`` (channel last) -> [0, 1] pixel units."""
        shape = patches.shape
        x = patches.reshape(*shape[:-1], -1, 3) * self.pix_std.flatten() + self.pix_mean.flatten()
        return x.reshape(shape)

    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return self._pool(self._frame_tokens(self.standardize(x), view))

    def encode(self, batch: Mapping[str, Any]) -> EncoderOutput:
        order = [k for k in batch if k != PRIVILEGED]
        if not order:
            raise MvbenchError(f"encoder {self.id!r} needs at least one view in the batch")
        self.check_views(order)
        tokens = {v: self._frame_tokens(self.standardize(self.preprocess(batch[v])), v) for v in order}
        per_view = {v: self._pool(t) for v, t in tokens.items()}
        fused = per_view[order[0]] if len(order) == 1 else self._pool(torch.cat([tokens[v] for v in order], dim=1))
        return EncoderOutput(per_view, fused)

    # ------------------------------------------------------------------ pretraining
    def sample_batch(self, demos: DemoData, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        """``images`` uint8 ``(B, T, V, H, W, 3)`` and ``rewards`` ``(B, T)`` of random clips (uses only ``rng``)."""
        span = (self.frames - 1) * self.frame_gap
        idx = demos.frames(self.views[0], min_future=span)
        offsets = np.arange(self.frames) * self.frame_gap
        imgs, rews = [], []
        for e, t in idx[rng.integers(len(idx), size=batch_size)]:
            ep, ts = demos.episodes[e], t + offsets
            imgs.append(np.stack([ep.images[v][ts] for v in self.views], axis=1))
            rews.append(ep.rewards[ts])
        return {
            "images": torch.as_tensor(np.stack(imgs)),
            "rewards": torch.as_tensor(np.stack(rews), dtype=torch.float32),
        }

    def view_mask(self, batch: int, device, hidden: torch.Tensor | None = None,
                  generator: torch.Generator | None = None) -> torch.Tensor:  # fmt: skip
        """Indices of the visible tokens ``(B, T * keep_per_frame)`` into the flat ``(T, V, N)`` token sequence.

        Per frame one view (``hidden[b, t]``, a view index, else drawn at random) is hidden entirely and
        ``keep_per_frame`` random tokens of the other views stay visible. Drawn on the CPU, from torch's
        global RNG (the one the trainer saves) unless a ``generator`` is given, on any device.
        """
        t, v, n = self.frames, len(self.views), self.n_tokens
        noise = torch.rand(batch, t, v, n, generator=generator)
        if hidden is None:
            hidden = torch.randint(v, (batch, t), generator=generator)
        noise = noise + 2.0 * (torch.arange(v) == hidden.cpu()[..., None]).float()[..., None]
        keep = noise.flatten(2).argsort(dim=2)[:, :, : self.keep_per_frame]  # the hidden view sorts last
        return (keep + torch.arange(t)[:, None] * v * n).flatten(1).to(device)

    def reconstruct(self, x: torch.Tensor, keep: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Standardised clips ``(B, T, V, 3, H, W)`` and visible indices -> patches ``(B, T, V, N, p*p*3)``, rewards ``(B, T)``."""
        b, t, v = x.shape[:3]
        n, d = self.n_tokens, self.dim
        tokens = self.stem_norm(self.stem(x.flatten(0, 2))).reshape(b, t, v, n, d) + self.pos
        tokens = (tokens + self.view_embed[:, None] + self.time_embed[:, None, None]).flatten(1, 3)
        index = keep[..., None].expand(-1, -1, d)
        latent = self.dec_in(self.norm(self.encoder(torch.gather(tokens, 1, index))))
        full = self.mask_token.expand(b, t * v * n, d).scatter(1, index, latent).reshape(b, t, v, n, d)
        full = full + self.pos + self.dec_view_embed[:, None] + self.dec_time_embed[:, None, None]
        rewards = self.reward_token + self.dec_time_embed[None]
        out = self.dec_norm(self.decoder(torch.cat([full.flatten(1, 3), rewards.expand(b, -1, -1)], dim=1)))
        patches = self.pixel_head(out[:, : t * v * n]).reshape(b, t, v, n, -1) + self.pixel_bias
        return patches, self.reward_head(out[:, t * v * n :]).squeeze(-1)

    def _targets(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """uint8 ``(B, T, V, H, W, 3)`` -> standardised inputs ``(B, T, V, 3, H, W)`` and their patches."""
        x = self.standardize(to_unit_float(images))
        b, t, v = x.shape[:3]
        return x, patchify(x.flatten(0, 2), self.patch).reshape(b, t, v, self.n_tokens, -1)

    def training_loss(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        x, target = self._targets(batch["images"])
        pred, reward = self.reconstruct(x, self.view_mask(x.shape[0], x.device))
        pixel_loss = ((pred - target) ** 2).mean()
        reward_loss = ((reward - symlog(batch["rewards"])) ** 2).mean()
        loss = pixel_loss + self.reward_weight * reward_loss
        return loss, {"pixel": float(pixel_loss.detach()), "reward": float(reward_loss.detach())}


# ---------------------------------------------------------------------------- evidence
def mean_image(demos: DemoData, view: str) -> np.ndarray:
    """Per-pixel mean of every frame of ``view``, float ``(H, W, 3)`` in [0, 1]."""
    total, count = None, 0
    for ep in demos.episodes:
        s = ep.images[view].astype(np.float64).sum(axis=0)
        total, count = (s if total is None else total + s), count + len(ep.images[view])
    return (total / count / 255.0).astype(np.float32)


def paired_ci95(diff: np.ndarray, seed: int = 0) -> list[float]:
    """95% bootstrap interval (BCa, scipy) of the mean of per-clip differences model - mean image:
    an interval below 0 says the model beats the mean image beyond the clip-to-clip noise."""
    from scipy.stats import bootstrap

    if len(diff) < 2 or np.ptp(diff) == 0:
        return [float(diff.mean()), float(diff.mean())]
    ci = bootstrap((diff,), np.mean, n_resamples=2000, random_state=seed).confidence_interval
    return [float(ci.low), float(ci.high)]


MASKINGS = ("clip", "frame")


def held_out_hiding(masking: str, view: int, n_views: int, clips: int, frames: int,
                    generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Which view each frame hides ``(clips, frames)`` and which frames are scored ``(frames,)`` bool.

    ``clip``: ``view`` is hidden in every frame and every frame is scored — the hidden camera is
    never seen, so only the other views can tell what it shows. ``frame``: ``view`` is hidden in the
    last frame only (the scored one); each earlier frame hides one of the *other* views at random, as
    training's view masking may, so the model can also use the hidden camera's earlier frames.
    """
    if masking not in MASKINGS:
        raise unknown("masking", masking, MASKINGS)
    hidden = torch.full((clips, frames), view)
    scored = torch.ones(frames, dtype=torch.bool)
    if masking == "frame":
        others = torch.tensor([i for i in range(n_views) if i != view])
        hidden[:, :-1] = others[torch.randint(len(others), (clips, frames - 1), generator=generator)]
        scored[:-1] = False
    return hidden, scored


class HiddenView(NamedTuple):
    """One view's patches where it was hidden, ``(clips, scored frames, N, p*p*3)`` in [0, 1] pixel units."""

    pred: torch.Tensor
    """The model's reconstruction."""
    truth: torch.Tensor
    """What the camera showed."""
    last_seen: torch.Tensor
    """Each patch as it was the last time the model saw it in the clip (zeros where it never did)."""
    seen: torch.Tensor
    """``(clips, scored frames, N)`` bool: whether the model saw that patch in an earlier frame of the clip."""


@torch.no_grad()
def hidden_view_reconstructions(model: MVMAEEncoder, held_out: DemoData, clips: int = 64, seed: int = 0,
                                masking: str = "clip") -> dict[str, HiddenView]:  # fmt: skip
    """Per view: that view's reconstruction where it is hidden, in ``clips`` held-out clips (:class:`HiddenView`).

    ``masking`` says where the view is hidden (see :func:`held_out_hiding`); the other views are
    masked as in training (``keep_per_frame`` random visible tokens per frame). The patches are in
    [0, 1] pixel units (:func:`mvbench.encoders.vit.unpatchify` makes images of them).
    """
    was_training = model.training
    model.eval()
    device = model.device
    batch = model.sample_batch(held_out, np.random.default_rng(seed), clips)
    x, _ = model._targets(batch["images"].to(device))
    images = to_unit_float(batch["images"].to(device))
    t, v, n = images.shape[1], images.shape[2], model.n_tokens
    target = patchify(images.flatten(0, 2), model.patch).reshape(clips, t, v, n, -1)
    gen = torch.Generator().manual_seed(seed)
    out = {}
    for j, view in enumerate(model.views):
        hidden, scored = held_out_hiding(masking, j, len(model.views), clips, model.frames, gen)
        keep = model.view_mask(clips, device, hidden=hidden.to(device), generator=gen)
        pred, _ = model.reconstruct(x, keep)
        visible = torch.zeros(clips, t * v * n, dtype=torch.bool, device=device).scatter_(1, keep, True)
        visible = visible.reshape(clips, t, v, n)[:, :, j]  # (clips, frames, N) for this view
        last_seen, seen = torch.zeros_like(target[:, :, j]), torch.zeros_like(visible)
        for f in range(1, t):  # what the clip showed of each patch before frame f, the latest first
            last_seen[:, f] = torch.where(visible[:, f - 1, :, None], target[:, f - 1, j], last_seen[:, f - 1])
            seen[:, f] = visible[:, f - 1] | seen[:, f - 1]
        scored = scored.to(device)
        out[view] = HiddenView(model.unstandardize_patches(pred)[:, scored, j], target[:, scored, j],
                               last_seen[:, scored], seen[:, scored])  # fmt: skip
    model.train(was_training)
    return out


def masked_view_errors(model: MVMAEEncoder, held_out: DemoData, train: DemoData, clips: int = 64,
                       seed: int = 0, masking: str = "clip") -> dict[str, dict[str, Any]]:  # fmt: skip
    """Per view: MSE of reconstructing that view where it is hidden, in held-out clips, against two baselines.

    The reconstructions are :func:`hidden_view_reconstructions`'. ``mean`` is the MSE of predicting
    the per-pixel mean image of ``train``'s frames; ``copy`` of copying each patch from the last
    earlier frame of the clip in which the model saw it, the mean image where it never did (with
    ``clip`` masking that is the mean image itself). All are over all pixels of the hidden view in
    the scored frames, in [0, 1] units; ``diff_ci95`` is the 95% interval of the difference model −
    mean over clips and ``diff_copy_ci95`` of model − copy (:func:`paired_ci95`); ``seen`` is the
    fraction of the hidden view's patches the copy takes from an earlier frame.
    """
    out = {}
    for view, h in hidden_view_reconstructions(model, held_out, clips, seed, masking).items():
        mean = torch.as_tensor(mean_image(train, view), device=h.truth.device).permute(2, 0, 1)[None]
        mean = patchify(mean, model.patch)
        copy = torch.where(h.seen[..., None], h.last_seen, mean)

        def per_clip(pred, truth=h.truth):
            return ((pred - truth) ** 2).flatten(1).mean(1)

        m, b, c = per_clip(h.pred), per_clip(mean.expand_as(h.truth)), per_clip(copy)
        out[view] = {"model": float(m.mean()), "mean": float(b.mean()), "copy": float(c.mean()),
                     "seen": float(h.seen.float().mean()), "diff_ci95": paired_ci95((m - b).cpu().numpy(), seed),
                     "diff_copy_ci95": paired_ci95((m - c).cpu().numpy(), seed)}  # fmt: skip
    return out

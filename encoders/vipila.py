"""``vipila``: viewpoint-invariant latent actions (ViPILA), UniSkill's IDM/FDM scaled to this CPU.

* Inverse dynamics E(o_t, o_t+k) -> z and a pixel-space diffusion forward model D(o_t, z) -> o_t+k
  (:mod:`mvbench.encoders.vipila_nets`), trained jointly with the DDPM loss; the frame
  gap k is drawn per sample from ``[k_min, k_max]`` (default 4-12 control steps, 50-150 ms at
  Meta-World's 80 Hz: a few pixels of motion, while Reach's ~50-step episodes keep most frames as
  starting points; UniSkill's 5-10 frames on Bridge or 20-40 on LIBERO are 1-2 s, longer than a
  whole expert reach here).
* Loss per time-synchronised (ego, exo) sample, the paper's L_paired:
  1/2 [d_ego<-ego + d_exo<-exo] (self-view) + 1/2 [d_ego<-exo + d_exo<-ego] (cross-view), where
  d_v<-u is the noise-prediction MSE of view v's future given view v's current frame and the
  latent from view u; times the pair's language similarity (L_w-vi; 1 for true pairs).
  ``terms="all"`` evaluates all four terms of every sample (the GPU setting); the CPU default
  ``terms="sampled"`` draws one term per sample uniformly (torch's RNG) and scales it by n/2, an
  unbiased estimate of the same loss at a quarter of the forward-model cost, and the same cost for
  the self-view ablation (which draws from its two terms).
* Data: the dataset's paired episodes plus pseudo-pairs of its ego-only and exo-only episodes
  (:mod:`mvbench.encoders.pseudo_pairs`).
* Frozen features (``encode_view``): the IDM run on the single current frame (conv stem, spatial
  position, the ST blocks with their causal temporal attention seeing only that frame, final
  LayerNorm), its 8x8 tokens mean-pooled: ``dim`` (128) features. ``latent_action`` gives z.

Ablations: ``vipila-self-view`` (self-view terms only) and ``vipila-pair-only`` (no pseudo-pairs).

Departures from UniSkill's FDM, for CPU budgets (measured in docs/encoders.md): by default the
forward model diffuses the *change* (o_t+k - o_t) / 2 (``residual``) and its U-Net predicts that
clean change (``prediction="sample"``, the x0 parameterisation of the same DDPM objective), and z
is standardised per camera (``z_norm="view"``: a non-affine BatchNorm for the ego view's latents and
one for the exo view's, which every other camera also uses once frozen; the training batch is half
ego, half exo latents; the statistics are recomputed with the final weights when training ends:
:meth:`ViPILAEncoder.finish_training`). ``z_norm="batch"`` is one BatchNorm over both views' latents
(the default before; it puts the two views' mean latents on opposite sides of 0), ``"none"``
UniSkill's head. With UniSkill's setting (``prediction="epsilon", residual=False, z_norm="none"``)
or with epsilon prediction of the change, 300 CPU steps give a forward model that ignores z and
predicts worse than copying o_t. The training metric ``z_gain`` (1 - loss with the sample's own z /
loss with another sample's z, the same noise) says whether z is used at all.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from mvbench.encoders.base import LatentActionEncoder, Pretrainable
from mvbench.encoders.pseudo_pairs import PairSource, align, pair_sources, split_episodes
from mvbench.encoders.vipila_nets import ForwardDynamics, InverseDynamics
from mvbench.errors import MvbenchError


def to_unit(images: torch.Tensor) -> torch.Tensor:
    """uint8 ``(B, H, W, 3)`` -> float ``(B, 3, H, W)`` in [-1, 1]."""
    return images.permute(0, 3, 1, 2).float() / 127.5 - 1.0


class ViPILAEncoder(Pretrainable, LatentActionEncoder):
    id = "vipila"
    code_version = 2  # 2: the frozen z statistics are recomputed on true pairs (finish_training)
    defaults = {"steps": 300, "batch_size": 8, "lr": 3e-4, "weight_decay": 1e-2, "ema_decay": 0.9999}
    # UniSkill sizes (d 256, 8 ST blocks, z 64), every loss term, DDPM 1000 steps, AdamW 1e-4 / 1e-2
    gpu_settings = {"steps": 20000, "batch_size": 64, "lr": 1e-4, "weight_decay": 1e-2, "ema_decay": 0.9999,
                    "config": {"dim": 256, "depth": 8, "latent_dim": 64, "channels": [64, 128, 256],
                               "train_timesteps": 1000, "sample_steps": 20, "terms": "all"}}  # fmt: skip
    cross_view_default = True
    unpaired_default = True

    def __init__(self, dim: int = 128, depth: int = 2, heads: int = 4, latent_dim: int = 32,
                 channels: tuple[int, ...] = (32, 64, 128), train_timesteps: int = 100, sample_steps: int = 10,
                 k_min: int = 4, k_max: int = 12, z_dropout: float = 0.1, ego: str = "wrist", exo: str = "front",
                 cross_view: bool | None = None, use_unpaired: bool | None = None, terms: str = "sampled",
                 prediction: str = "sample", residual: bool = True, z_norm: bool | str = "view",
                 image_size: int = 64):  # fmt: skip
        super().__init__()
        if not 1 <= k_min <= k_max:
            raise MvbenchError(f"ViPILA needs 1 <= k_min <= k_max, got {k_min} and {k_max}")
        if terms not in ("all", "sampled"):
            raise MvbenchError(f"ViPILA terms must be 'all' or 'sampled', got {terms!r}")
        if prediction not in ("epsilon", "sample", "v_prediction"):
            raise MvbenchError(f"ViPILA prediction must be 'epsilon', 'sample' or 'v_prediction', got {prediction!r}")
        z_norm = {True: "batch", False: "none"}.get(z_norm, z_norm)  # the booleans of older checkpoints
        if z_norm not in ("batch", "view", "none"):
            raise MvbenchError(f"ViPILA z_norm must be 'batch', 'view' or 'none', got {z_norm!r}")
        if ego == exo:
            raise MvbenchError(f"ViPILA needs two different views, got ego = exo = {ego!r}")
        self.dim, self.depth, self.heads, self.latent_dim = int(dim), int(depth), int(heads), int(latent_dim)
        self.channels = tuple(int(c) for c in channels)
        self.train_timesteps, self.sample_steps = int(train_timesteps), int(sample_steps)
        self.k_min, self.k_max, self.z_dropout, self.ego, self.exo = int(k_min), int(k_max), float(z_dropout), ego, exo
        self.cross_view = self.cross_view_default if cross_view is None else bool(cross_view)
        self.use_unpaired = self.unpaired_default if use_unpaired is None else bool(use_unpaired)
        self.terms, self.image_size, self.feature_dim = terms, int(image_size), self.dim
        self.prediction, self.residual, self.z_norm = prediction, bool(residual), z_norm
        self.idm = InverseDynamics(self.dim, self.depth, self.heads, self.latent_dim, self.image_size, self.z_norm)
        self.fdm = ForwardDynamics(self.latent_dim, self.channels, self.image_size, train_timesteps,
                                   prediction=prediction, residual=self.residual)  # fmt: skip
        self._sources: tuple[int, list[PairSource], np.ndarray] | None = None

    def config(self) -> dict[str, Any]:
        return {"dim": self.dim, "depth": self.depth, "heads": self.heads, "latent_dim": self.latent_dim,
                "channels": list(self.channels), "train_timesteps": self.train_timesteps,
                "sample_steps": self.sample_steps, "k_min": self.k_min, "k_max": self.k_max,
                "z_dropout": self.z_dropout, "ego": self.ego, "exo": self.exo, "cross_view": self.cross_view,
                "use_unpaired": self.use_unpaired, "terms": self.terms, "prediction": self.prediction,
                "residual": self.residual, "z_norm": self.z_norm, "image_size": self.image_size}  # fmt: skip

    # ------------------------------------------------------------------ frozen use
    def encode_view(self, x: torch.Tensor, view: str) -> torch.Tensor:
        return self.idm.frame_features(x * 2.0 - 1.0)

    @torch.no_grad()
    def latent_action(self, o_t: np.ndarray, o_t_plus_k: np.ndarray, view: str) -> torch.Tensor:
        group = torch.full((len(o_t),), 0 if view == self.ego else 1)  # z_norm="view": ego, or every other camera
        return self.idm(self.preprocess(o_t) * 2.0 - 1.0, self.preprocess(o_t_plus_k) * 2.0 - 1.0, group)

    @torch.no_grad()
    def predict(self, o_t: np.ndarray, z: torch.Tensor, steps: int | None = None, guidance: float = 1.0,
                generator: torch.Generator | None = None) -> torch.Tensor:  # fmt: skip
        """DDIM prediction of the frame k steps after uint8 ``o_t`` given latent z: float ``(B, 3, H, W)`` in [0, 1]."""
        x = self.preprocess(o_t) * 2.0 - 1.0
        out = self.fdm.sample(x, z.to(x.device), steps or self.sample_steps, guidance, generator)
        return (out + 1.0) / 2.0

    # ------------------------------------------------------------------ pretraining data
    @classmethod
    def from_demos(cls, demos, **config: Any):
        model = cls(**config)
        demos.require_views([model.ego, model.exo])
        model.sources(demos)
        return model

    def sources(self, demos) -> list[PairSource]:
        """The (pseudo-)paired episode sources this model trains on (computed once per dataset)."""
        if self._sources is None or self._sources[0] != id(demos):
            srcs = pair_sources(demos, self.ego, self.exo, unpaired=self.use_unpaired)
            paired, ego_only, exo_only = split_episodes(demos, self.ego, self.exo)
            if not srcs:
                need = "time-synchronised" if not self.use_unpaired else "time-synchronised or ego-only + exo-only"
                raise MvbenchError(
                    f"{self.id}: dataset {str(demos.root)!r} has no {need} episodes of views {self.ego!r} (ego) and "
                    f"{self.exo!r} (exo): {len(paired)} paired, {len(ego_only)} ego-only, {len(exo_only)} exo-only"
                )
            n = np.array([max(len(demos.episodes[s.exo]) - 1, 0) for s in srcs], dtype=float)
            self._sources = (id(demos), srcs, n / n.sum())
        return self._sources[1]

    def sample_batch(self, demos, rng: np.random.Generator, batch_size: int) -> dict[str, torch.Tensor]:
        srcs = self.sources(demos)
        probs = self._sources[2]
        keys = ("ego_t", "ego_tk", "exo_t", "exo_tk")
        out: dict[str, list] = {k: [] for k in keys}
        weights, gaps = [], []
        for _ in range(batch_size):
            s = srcs[rng.choice(len(srcs), p=probs)]
            e_ep, x_ep = demos.episodes[s.ego], demos.episodes[s.exo]
            nx, ne = len(x_ep), len(e_ep)
            k = min(int(rng.integers(self.k_min, self.k_max + 1)), nx - 1)
            t = int(rng.integers(0, nx - k))
            te, tek = (t, t + k) if s.paired else (int(align(t, nx, ne)), int(align(t + k, nx, ne)))
            out["ego_t"].append(e_ep.images[self.ego][te])
            out["ego_tk"].append(e_ep.images[self.ego][tek])
            out["exo_t"].append(x_ep.images[self.exo][t])
            out["exo_tk"].append(x_ep.images[self.exo][t + k])
            weights.append(s.weight)
            gaps.append(k)
        batch = {k: torch.as_tensor(np.stack(v)) for k, v in out.items()}
        batch["weight"] = torch.tensor(weights, dtype=torch.float32)
        batch["k"] = torch.tensor(gaps, dtype=torch.float32)
        return batch

    # ------------------------------------------------------------------ the loss
    @property
    def n_terms(self) -> int:
        return 4 if self.cross_view else 2

    def _terms(self, batch):
        """The loss terms of a batch: (current frames, future frames, target view, latent view, sample rows)."""
        et, ek, xt, xk = (to_unit(batch[k]) for k in ("ego_t", "ego_tk", "exo_t", "exo_tk"))
        b = et.shape[0]
        # (target view, latent view): 0 = ego, 1 = exo; self-view terms first, then cross-view
        pairs = [(0, 0), (1, 1)] + ([(0, 1), (1, 0)] if self.cross_view else [])
        if self.terms == "all":
            tgt = torch.tensor([p[0] for p in pairs]).repeat_interleave(b)
            src = torch.tensor([p[1] for p in pairs]).repeat_interleave(b)
            rows = torch.arange(b).repeat(len(pairs))
        elif self.z_norm == "view":  # one term per sample, half of them with the ego latent: per-view statistics
            if b < 4:
                raise MvbenchError(f"ViPILA z_norm='view' with terms='sampled' needs batch_size >= 4, got {b}")
            src = torch.arange(b) % 2  # the samples are i.i.d.: still an unbiased estimate of the same sum
            tgt = torch.randint(0, 2, (b,)) if self.cross_view else src
            rows = torch.arange(b)
        else:  # one term per sample, uniformly: an unbiased estimate of the same sum
            pick = torch.randint(0, len(pairs), (b,))
            tgt, src = torch.tensor(pairs)[pick].T
            rows = torch.arange(b)
        return torch.stack([et, xt]), torch.stack([ek, xk]), tgt, src, rows  # frames (2, B, 3, H, W)

    def training_loss(self, batch):
        cur, fut, tgt, src, rows = self._terms(batch)
        b = cur.shape[1]
        z = self.idm(cur[src, rows], fut[src, rows], src)
        # z_gain: the first quarter of the samples again with another sample's latent (another transition)
        m = max(1, len(z) // 4)
        d, d_other = self.fdm.loss(cur[tgt, rows], fut[tgt, rows], z, self.z_dropout, z_other=z.roll(1, dims=0)[:m])
        w = batch["weight"].to(d)[rows]
        # L_paired = 1/2 sum over the terms; sampling one of n terms per sample estimates it as n/2 * that term
        loss = (w * d).sum() / (2 * b) * (self.n_terms if self.terms == "sampled" else 1)
        d, is_cross = d.detach(), (tgt != src).to(d)
        metrics = {"self": float((d * (1 - is_cross)).sum() / (1 - is_cross).sum().clamp(min=1)),
                   "cross": float((d * is_cross).sum() / is_cross.sum().clamp(min=1)), "weight": float(w.mean()),
                   "z_gain": float(1 - d[:m].sum() / d_other.sum().clamp(min=1e-12))}  # fmt: skip
        return loss, metrics

    @torch.no_grad()
    def finish_training(self, demos, rng: np.random.Generator, batch_size: int, batches: int = 32) -> dict[str, Any]:
        """Recompute z's BatchNorm statistics (per view too) with the final weights, over ``batches`` training batches.

        The running statistics are an average over the last few dozen steps, while the weights still
        moved. z's spread within a batch is small next to that drift, so frozen latents carried an
        offset of several standard deviations (the self-view ablation's held-out latents: cosine 0.92
        between unrelated transitions). Measured in docs/encoders.md. Hand-written rather than
        ``torch.optim.swa_utils.update_bn``, which calls a module on one input; the IDM takes two frames.
        """
        norms = [m for m in self.idm.modules() if isinstance(m, torch.nn.BatchNorm1d)]
        if not norms:
            return {}
        momenta = [bn.momentum for bn in norms]
        for bn in norms:
            bn.reset_running_stats()
            bn.momentum = None  # None: a plain average over the batches
        # The statistics describe the true views' latents: drawn from the time-synchronised pairs when the data has
        # any (code version 2). Training batches of the unpaired multi-task setting are 82% pseudo-pairs, whose exo
        # latents come from other episodes; their statistics left the frozen latents of true pairs pointing apart
        # (issue "Each paper's headline claim"; docs/encoders.md, "ViPILA's frozen statistics").
        sources, probs = self.sources(demos), self._sources[2]
        paired = np.array([s.paired for s in sources])
        if paired.any() and not paired.all():
            self._sources = (self._sources[0], [s for s in sources if s.paired], probs[paired] / probs[paired].sum())
        try:
            for _ in range(batches):
                batch = {k: v.to(self.device) for k, v in self.sample_batch(demos, rng, batch_size).items()}
                cur, fut, _, src, rows = self._terms(batch)
                self.idm(cur[src, rows], fut[src, rows], src)
        finally:
            self._sources = (self._sources[0], sources, probs)
        for bn, m in zip(norms, momenta):
            bn.momentum = m
        return {"z_norm_recalibrated_batches": batches, "z_norm_recalibrated_on": "pairs" if paired.any() else "all"}


class ViPILASelfViewEncoder(ViPILAEncoder):
    """Ablation: only the self-view terms (the latent from view v reconstructs view v)."""

    id = "vipila-self-view"
    code_version = 1
    cross_view_default = False


class ViPILAPairOnlyEncoder(ViPILAEncoder):
    """Ablation: the true time-synchronised pairs only, no pseudo-paired unpaired episodes."""

    id = "vipila-pair-only"
    code_version = 1
    unpaired_default = False

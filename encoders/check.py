"""``check_encoder``: the conformance test every registered encoder must pass (shape, dtype, determinism, frozen)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from mvbench.encoders.base import PRIVILEGED, FrozenEncoder


class EncoderContractError(AssertionError):
    """An encoder breaks the frozen-encoder contract. Raised explicitly, never by a bare ``assert``,
    so that the check still runs under ``python -O``."""


def _require(ok, message: str) -> None:
    if not ok:
        raise EncoderContractError(message)


def sample_batch(views: Sequence[str], batch: int = 4, size: int = 64, seed: int = 0,
                 privileged_dim: int = 39) -> dict[str, np.ndarray]:  # fmt: skip
    rng = np.random.default_rng(seed)
    out = {v: rng.integers(0, 256, size=(batch, size, size, 3), dtype=np.uint8) for v in views}
    out[PRIVILEGED] = rng.normal(size=(batch, privileged_dim))
    return out


def check_encoder(encoder: FrozenEncoder, views: Sequence[str] = ("front", "wrist"), batch: int = 4,
                  privileged_dim: int | None = None) -> None:  # fmt: skip
    """Raise :class:`EncoderContractError` (an AssertionError) with a clear message if ``encoder`` breaks the contract.

    ``privileged_dim``: the size of the privileged state in the fake batch (default: the default env's,
    :data:`mvbench.envs.registry.DEFAULT_ENV`; pass a task's ``privileged_dim`` to check for another)."""
    if privileged_dim is None:
        from mvbench.envs.registry import DEFAULT_ENV, get_task

        privileged_dim = get_task(DEFAULT_ENV).privileged_dim
    name = encoder.id or type(encoder).__name__
    views = [v for v in views if encoder.views is None or v in encoder.views] or list(encoder.views or [])
    _require(encoder.feature_dim > 0, f"{name}: feature_dim must be positive")
    encoder.freeze()
    _require(not encoder.training, f"{name}: freeze() must leave eval mode on")
    _require(all(not p.requires_grad for p in encoder.parameters()), f"{name}: frozen encoder has trainable parameters")
    data = sample_batch(views, batch, encoder.image_size, privileged_dim=privileged_dim)
    with torch.no_grad():
        a, b = encoder.encode(data), encoder.encode(data)
    for out in (a.fused, *a.per_view.values()):
        _require(out.dtype == torch.float32, f"{name}: features must be float32, got {out.dtype}")
        _require(out.shape[0] == batch, f"{name}: batch dimension {out.shape[0]} != {batch}")
        _require(torch.isfinite(out).all(), f"{name}: features contain NaN or inf")
    _require(
        a.fused.shape == (batch, encoder.fused_dim(views)),
        f"{name}: fused shape {tuple(a.fused.shape)} != {(batch, encoder.fused_dim(views))}",
    )
    for v, f in a.per_view.items():
        _require(f.shape == (batch, encoder.feature_dim), f"{name}: view {v} features {tuple(f.shape)}")
    _require(torch.equal(a.fused, b.fused), f"{name}: the same input gave different features")
    with torch.no_grad():
        one = encoder.encode({k: x[:1] for k, x in data.items()})
    _require(torch.allclose(one.fused, a.fused[:1], atol=1e-5), f"{name}: features depend on the rest of the batch")

"""Redundancy-reduction losses between two batches of embeddings ``(B, D)``: Barlow Twins and VICReg.

Both are pure functions of the two batches; neither uses randomness.
"""

from __future__ import annotations

import torch


def _standardise(z: torch.Tensor, eps: float = 1e-5) -> torch.Tensor:
    """Per-dimension batch standardisation (a non-affine BatchNorm in training mode: biased variance)."""
    return (z - z.mean(dim=0)) / torch.sqrt(z.var(dim=0, unbiased=False) + eps)


def _off_diagonal(m: torch.Tensor) -> torch.Tensor:
    return m[~torch.eye(m.shape[0], dtype=torch.bool, device=m.device)]


def cross_correlation(z1: torch.Tensor, z2: torch.Tensor) -> torch.Tensor:
    """Barlow Twins' ``C = BN(z1)ᵀ BN(z2) / B``, ``(D, D)``; ``C_ii`` is the batch correlation of dimension i."""
    return _standardise(z1).T @ _standardise(z2) / z1.shape[0]


def barlow_twins(z1: torch.Tensor, z2: torch.Tensor, lambd: float = 0.0051) -> torch.Tensor:
    """Barlow Twins (Zbontar et al., 2021, eq. 1): ``Σ_i (1 − C_ii)² + λ Σ_i Σ_{j≠i} C_ij²``.

    ``C`` is :func:`cross_correlation`; the invariance term pulls every dimension's correlation
    across the two branches to 1, the redundancy term decorrelates different dimensions.
    λ = 0.0051 is the paper's (and VANP's) value.
    """
    c = cross_correlation(z1, z2)
    return (1.0 - torch.diagonal(c)).pow(2).sum() + lambd * _off_diagonal(c).pow(2).sum()


def vicreg(z1: torch.Tensor, z2: torch.Tensor, sim: float = 25.0, var: float = 25.0, cov: float = 1.0,
           gamma: float = 1.0, eps: float = 1e-4) -> torch.Tensor:  # fmt: skip
    """VICReg (Bardes et al., 2022, eq. 6) with its reference code's normalisations:

    ``sim · MSE(z1, z2) + var · ½ Σ_b mean_d max(0, γ − sqrt(Var(z_b,d) + ε)) + cov · Σ_b Σ_{i≠j} C(z_b)_ij² / D``

    where ``C(z)`` is the (unbiased) covariance matrix of the batch. 25 / 25 / 1 are VICReg's and the
    VANP code's default weights on invariance / variance / covariance.
    """
    b, d = z1.shape
    inv = torch.nn.functional.mse_loss(z1, z2)
    var_term = z1.new_zeros(())
    cov_term = z1.new_zeros(())
    for z in (z1, z2):
        z = z - z.mean(dim=0)
        var_term = var_term + torch.relu(gamma - torch.sqrt(z.var(dim=0) + eps)).mean() / 2
        cov_term = cov_term + _off_diagonal(z.T @ z / (b - 1)).pow(2).sum() / d
    return sim * inv + var * var_term + cov * cov_term

"""ViPILA's pseudo-pairing of unpaired ego-only and exo-only episodes (paper eq. 12-14).

Each exo-only episode is matched to the ego-only episode that maximises the cosine similarity of
``[video embedding; language embedding]`` (both unit norm, so the score is the mean of the two
cosines); the pair's loss is weighted by the cosine similarity of the two instructions. True
(time-synchronised) pairs get weight 1.

Video embedding (fixed, parameter-free, comparable across viewpoints): the episode's *motion
profile*, the mean absolute grey-level difference between consecutive frames, resampled to
``bins`` points of relative progress, centred and unit-normalised. Time alignment within a
pseudo-pair: exo frame t is paired with the ego frame at the same relative progress
(:func:`align`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from mvbench.data.demos import DemoData


@dataclass(frozen=True)
class PairSource:
    """One (ego episode, exo episode) source of training pairs."""

    ego: int
    exo: int
    weight: float
    """Language similarity of the two instructions (1.0 for a true pair)."""
    paired: bool


def motion_profile(images: np.ndarray, bins: int = 16) -> np.ndarray:
    """uint8 ``(N, H, W, 3)`` -> unit-norm, zero-mean ``(bins,)`` float32 (zeros if nothing moves)."""
    grey = images.astype(np.float32).mean(axis=-1)
    if len(grey) < 2:
        return np.zeros(bins, np.float32)
    energy = np.abs(np.diff(grey, axis=0)).mean(axis=(1, 2))
    prof = np.interp(np.linspace(0, 1, bins), np.linspace(0, 1, len(energy)), energy) - energy.mean()
    norm = np.linalg.norm(prof)
    return (prof / norm if norm > 1e-8 else np.zeros(bins)).astype(np.float32)


def align(t: np.ndarray | int, n_from: int, n_to: int) -> np.ndarray:
    """Frame of an ``n_to``-frame episode at the same relative progress as frame ``t`` of an ``n_from``-frame one."""
    return np.rint(np.asarray(t) * (n_to - 1) / max(n_from - 1, 1)).astype(int)


def split_episodes(demos: DemoData, ego: str, exo: str) -> tuple[list[int], list[int], list[int]]:
    """(paired, ego-only, exo-only) episode indices."""
    paired, ego_only, exo_only = [], [], []
    for i, ep in enumerate(demos.episodes):
        has_ego, has_exo = ego in ep.images, exo in ep.images
        (paired if has_ego and has_exo else ego_only if has_ego else exo_only if has_exo else []).append(i)
    return paired, ego_only, exo_only


def pseudo_pair(demos: DemoData, ego: str, exo: str, bins: int = 16) -> list[PairSource]:
    """Match every exo-only episode to its most similar ego-only episode (none if either set is empty)."""
    from mvbench.encoders.language import embed

    _, ego_only, exo_only = split_episodes(demos, ego, exo)
    if not ego_only or not exo_only:
        return []

    def keys(idx, view):
        vid = torch.as_tensor(np.stack([motion_profile(demos.episodes[i].images[view], bins) for i in idx]))
        lang = embed([demos.episodes[i].instruction for i in idx])
        return torch.cat([vid, lang], dim=1), lang

    k_exo, l_exo = keys(exo_only, exo)
    k_ego, l_ego = keys(ego_only, ego)
    score = torch.nn.functional.normalize(k_exo, dim=1) @ torch.nn.functional.normalize(k_ego, dim=1).T
    best = score.argmax(dim=1)
    return [PairSource(ego_only[int(j)], x, float((l_exo[a] @ l_ego[int(j)]).clamp(0.0, 1.0)), False)
            for a, (x, j) in enumerate(zip(exo_only, best))]  # fmt: skip


def pair_sources(demos: DemoData, ego: str, exo: str, unpaired: bool = True) -> list[PairSource]:
    """True pairs (weight 1) plus, if ``unpaired``, the pseudo-pairs."""
    paired, _, _ = split_episodes(demos, ego, exo)
    out = [PairSource(i, i, 1.0, True) for i in paired]
    return out + (pseudo_pair(demos, ego, exo) if unpaired else [])

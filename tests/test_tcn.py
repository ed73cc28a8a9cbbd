"""TCN: the contract, the paired-views requirement, and that training separates views-in-time (tiny budget)."""

import dataclasses

import numpy as np
import pytest
import torch

from mvbench.data.demos import DemoData
from mvbench.encoders.check import check_encoder
from mvbench.encoders.registry import build_encoder
from mvbench.encoders.tcn import TCNEncoder
from mvbench.errors import MvbenchError


def test_contract():
    check_encoder(build_encoder("mvbench.encoders.tcn:TCNEncoder"))


def test_needs_two_paired_views(tiny_demos):
    demos = DemoData.load(tiny_demos)
    assert TCNEncoder.from_demos(demos).pair == ["front", "wrist"]
    one_view = [dataclasses.replace(ep, images={"front": ep.images["front"]}) for ep in demos.episodes]
    with pytest.raises(MvbenchError, match="two time-synchronised views"):
        TCNEncoder.from_demos(DemoData(demos.root, one_view, demos.config))
    with pytest.raises(MvbenchError, match="no time-synchronised view 'side'"):
        TCNEncoder.from_demos(demos, pair=["front", "side"])


def _accuracy(model, demos, seed=123, n=64):
    """Fraction of held-out triplets with d(anchor, positive) < d(anchor, negative), in eval mode."""
    model.eval()
    with torch.no_grad():
        d_ap, d_an = model.triplet_distances(model.sample_batch(demos, np.random.default_rng(seed), n))
    model.train()
    return float((d_ap < d_an).float().mean())


def test_loss_falls_and_held_out_triplets_separate(tiny_demos):
    demos = DemoData.load(tiny_demos)
    train = DemoData(demos.root, demos.episodes[:3], demos.config)
    held_out = DemoData(demos.root, demos.episodes[3:], demos.config)
    torch.manual_seed(0)
    model = TCNEncoder.from_demos(train)
    before = _accuracy(model, held_out)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    rng, losses = np.random.default_rng(0), []
    for _ in range(80):
        loss, _ = model.training_loss(model.sample_batch(train, rng, 16))
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    after = _accuracy(model, held_out)
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:5]), losses
    assert after > before + 0.2, (before, after)  # before: ~0 (the two views differ more than two times)

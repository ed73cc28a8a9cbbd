"""VANP: the contract, any action dimension, the losses, the official sampling (history, augmentation, the
last frames of an episode), and that it learns on real demos (tiny budgets)."""

import csv
import dataclasses

import numpy as np
import pytest
import torch

from mvbench.data.demos import DemoData
from mvbench.encoders.augment import vanp_augment
from mvbench.encoders.check import check_encoder
from mvbench.encoders.registry import build_encoder
from mvbench.encoders.ssl_losses import barlow_twins, cross_correlation, vicreg
from mvbench.encoders.vanp import VANPEncoder, future_positions
from mvbench.errors import MvbenchError
from mvbench.train.pretrain import PretrainConfig, pretrain

TARGET = "mvbench.encoders.vanp:VANPEncoder"
SMALL = {"width": 8, "proj_dim": 64, "action_width": 32, "action_depth": 1}


def test_contract_default_and_variants():
    check_encoder(build_encoder(TARGET))
    check_encoder(build_encoder(TARGET, loss="vicreg", history=3, goal_gap=4, **SMALL))
    with pytest.raises(MvbenchError, match="valid choices"):
        build_encoder(TARGET, loss="simclr")


def test_losses_match_their_formulas():
    torch.manual_seed(0)
    z = torch.randn(256, 8)
    c = cross_correlation(z, z)
    assert torch.allclose(torch.diagonal(c), torch.ones(8), atol=1e-3)
    off = c - torch.diag(torch.diagonal(c))
    assert torch.isclose(barlow_twins(z, z), 0.0051 * off.pow(2).sum(), rtol=1e-3)
    assert barlow_twins(z, torch.randn(256, 8)) > 7.0  # uncorrelated: every c_ii ~ 0
    # VICReg: identical, unit-variance, decorrelated batches leave only the tiny covariance term
    white = torch.linalg.qr(torch.randn(256, 8))[0] * 256**0.5
    assert vicreg(white, white) < 0.05
    assert vicreg(torch.zeros(16, 8), torch.zeros(16, 8)) > 24.0  # collapsed: the variance hinge (25 x ~1)


def test_any_action_dimension_and_short_episodes(tiny_demos):
    demos = DemoData.load(tiny_demos)
    enc = build_encoder(TARGET, action_dim=7, tau=5, **SMALL)
    z = enc.embed_actions(torch.randn(3, 5, 7))
    assert z.shape == (3, enc.feature_dim)
    m = type(enc).from_demos(demos, **SMALL)
    assert m.action_dim == demos.action_dim
    batch = m.sample_batch(demos, np.random.default_rng(0), 4)
    assert batch["images"].shape == (4, 6, 64, 64, 3) and batch["actions"].shape == (4, m.tau, demos.action_dim)
    with pytest.raises(MvbenchError, match="action_dim"):
        type(enc).from_demos(demos, action_dim=7)
    too_long = type(enc).from_demos(demos, tau=max(len(ep) for ep in demos.episodes), **SMALL)
    with pytest.raises(MvbenchError, match="steps after"):
        too_long.sample_batch(demos, np.random.default_rng(0), 4)
    goal = type(enc).from_demos(demos, loss="vicreg", history=2, goal_gap=6, **SMALL)
    batch = goal.sample_batch(demos, np.random.default_rng(0), 8)
    loss, metrics = goal.training_loss(batch)
    assert torch.isfinite(loss) and {"loss_goal", "loss_actions", "corr_diag"} <= set(metrics)


def test_loss_falls_and_image_action_correlation_rises(tiny_demos, tmp_path):
    """The loss can be learnt: 20 steps on the current frame alone, unaugmented (with the default history and
    augmentation 20 steps move neither number; docs/encoders.md has what the defaults do at their budget)."""
    cfg = PretrainConfig(TARGET, str(tiny_demos), str(tmp_path / "vanp"), steps=20, batch_size=32, lr=1e-3,
                         encoder_config={"width": 16, "proj_dim": 128, "history": 1, "augment": False})  # fmt: skip
    rows = list(csv.DictReader(open(pretrain(cfg, progress=False) / "loss.csv")))
    assert len(rows) == 20

    def mean(key, part):
        return sum(float(r[key]) for r in part) / len(part)

    assert mean("loss", rows[-5:]) < 0.7 * mean("loss", rows[:5])
    first, last = mean("corr_diag", rows[:5]), mean("corr_diag", rows[-5:])
    assert last > first + 0.2 and last > 0.5, (first, last)


def test_the_official_history_and_augmentation_are_the_defaults():
    enc = build_encoder(TARGET)
    assert enc.history == 6 and enc.augment and enc.history_encoder is not None
    assert VANPEncoder.nav_defaults(8.0)["stride"] == 2  # 6 frames at 4 Hz on the 8 Hz navigation env


def test_history_frames_are_stride_steps_apart(tiny_demos):
    demos = DemoData.load(tiny_demos)
    enc = VANPEncoder.from_demos(demos, stride=2, **SMALL)
    batch = enc.sample_batch(demos, np.random.default_rng(0), 8)
    for clip in batch["images"].numpy():
        found = [(ep, v, t) for ep in demos.episodes for v in ep.images for t in range(len(ep))
                 if np.array_equal(ep.images[v][t], clip[-1])]  # fmt: skip
        assert any(np.array_equal(ep.images[v][np.clip(t - 2 * np.arange(5, -1, -1), 0, None)], clip)
                   for ep, v, t in found)  # fmt: skip


def test_training_augments_every_image_on_its_own_and_encoding_does_not(tiny_demos):
    demos = DemoData.load(tiny_demos)
    torch.manual_seed(0)
    enc = VANPEncoder.from_demos(demos, **SMALL)
    frame = torch.as_tensor(demos.episodes[0].images["front"][:1]).expand(4, -1, -1, -1)  # one image, four times
    train = enc.train()._frames(frame)
    assert not torch.allclose(train[0], train[1])  # each copy its own draw
    with torch.no_grad():
        assert torch.equal(enc.eval()._frames(frame)[0], enc.encode_view(enc.preprocess(frame[:1]), "front")[0])
        assert torch.equal(enc._frames(frame)[0], enc._frames(frame)[1])
    unaugmented = VANPEncoder.from_demos(demos, augment=False, **SMALL).train()
    assert torch.allclose(*unaugmented._frames(frame)[:2])


def test_augmentation_keeps_images_in_range_and_follows_the_generator():
    x = torch.rand(16, 3, 64, 64)
    a = vanp_augment(x, torch.Generator().manual_seed(3))
    assert a.shape == x.shape and a.min() >= -1e-6 and a.max() <= 1 + 1e-6
    assert torch.equal(a, vanp_augment(x, torch.Generator().manual_seed(3)))
    assert not torch.equal(a, vanp_augment(x, torch.Generator().manual_seed(4)))


def _nav_like(demos, succeeded):
    """The tiny demos with a planar pose as privileged state (x moving forward) and a chosen last-step success."""
    eps = []
    for ep in demos.episodes:
        pose = np.stack([np.arange(len(ep), dtype=float) * 0.1, np.zeros(len(ep)), np.zeros(len(ep))], axis=1)
        success = np.zeros(len(ep), dtype=bool)
        success[-1] = succeeded
        eps.append(dataclasses.replace(ep, privileged=pose, success=success))
    return DemoData(demos.root, eps, demos.config)


def test_episodes_that_reached_their_goal_give_their_last_frames_too(tiny_demos):
    demos = DemoData.load(tiny_demos)
    enc = VANPEncoder(targets="positions", action_dim=2, tau=5, stride=2, goal_gap=6, **SMALL)
    held, cut = _nav_like(demos, True), _nav_like(demos, False)
    n = {e: len(ep) for e, ep in enumerate(demos.episodes)}
    assert {tuple(r) for r in enc.sample_index(held, "front")} == {(e, t) for e in n for t in range(n[e])}
    assert {tuple(r) for r in enc.sample_index(cut, "front")} == {(e, t) for e in n for t in range(n[e] - 10)}
    last = len(held.episodes[0]) - 1
    ahead = future_positions(held.episodes[0].privileged, last - 3, 5, 2)  # 3 steps of the episode left
    assert np.allclose(ahead[:, 0], [0.2, 0.3, 0.3, 0.3, 0.3])  # the robot stays at its last pose

"""VANP: the contract, any action dimension, the losses, and that it learns on real demos (tiny budgets)."""

import csv

import numpy as np
import pytest
import torch

from mvbench.data.demos import DemoData
from mvbench.encoders.check import check_encoder
from mvbench.encoders.registry import build_encoder
from mvbench.encoders.ssl_losses import barlow_twins, cross_correlation, vicreg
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
    assert batch["images"].shape == (4, 1, 64, 64, 3) and batch["actions"].shape == (4, m.tau, demos.action_dim)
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
    cfg = PretrainConfig(TARGET, str(tiny_demos), str(tmp_path / "vanp"), steps=20, batch_size=32, lr=1e-3,
                         encoder_config={"width": 16, "proj_dim": 128})  # fmt: skip
    rows = list(csv.DictReader(open(pretrain(cfg, progress=False) / "loss.csv")))
    assert len(rows) == 20

    def mean(key, part):
        return sum(float(r[key]) for r in part) / len(part)

    assert mean("loss", rows[-5:]) < 0.7 * mean("loss", rows[:5])
    first, last = mean("corr_diag", rows[:5]), mean("corr_diag", rows[-5:])
    assert last > first + 0.2 and last > 0.5, (first, last)

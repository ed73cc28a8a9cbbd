"""MV-MAE: the contract, view masking, clip sampling, and evidence that it learns (issue 3, sections 3 and 5)."""

import csv
import dataclasses

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from mvbench.data.demos import DemoData
from mvbench.encoders.check import check_encoder, sample_batch
from mvbench.encoders.mvmae import (
    MASKINGS,
    MVMAEEncoder,
    held_out_hiding,
    hidden_view_reconstructions,
    masked_view_errors,  # fmt: skip
    paired_ci95,
)
from mvbench.encoders.registry import build_encoder
from mvbench.errors import MvbenchError
from mvbench.train.pretrain import PretrainConfig, learning_rate, preset_settings, pretrain

TARGET = "mvbench.encoders.mvmae:MVMAEEncoder"


def vit_patches(image):
    """uint8 (H, W, 3) -> the model's [0, 1] patches (N, p*p*3)."""
    from mvbench.encoders.base import to_unit_float
    from mvbench.encoders.vit import patchify

    return patchify(to_unit_float(torch.as_tensor(image))[None], 8)[0].numpy()


def _train(demos, steps, batch_size, seed=0, **config):
    """The trainer's loop (AdamW and warm-up at the class defaults) on an in-memory split; returns (model, losses)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = MVMAEEncoder.from_demos(demos, **config).train()
    hp = MVMAEEncoder.defaults
    opt = torch.optim.AdamW(model.parameters(), lr=hp["lr"], weight_decay=hp["weight_decay"])
    losses = []
    for step in range(steps):
        loss, _ = model.training_loss(model.sample_batch(demos, rng, batch_size))
        opt.zero_grad()
        loss.backward()
        for group in opt.param_groups:
            group["lr"] = learning_rate(hp, step)
        opt.step()
        losses.append(loss.item())
    return model, losses


def _split(demos):
    d = DemoData.load(demos)
    return DemoData(d.root, d.episodes[:-1], d.config), DemoData(d.root, d.episodes[-1:], d.config)


def test_check_encoder_and_any_subset_of_views():
    enc = build_encoder(TARGET)
    check_encoder(enc)
    assert enc.views == ("front", "wrist") and enc.fused_dim(["front", "wrist"]) == enc.feature_dim == 128
    data = sample_batch(["front", "wrist"], batch=2)
    with torch.no_grad():
        both, front = enc.encode(data), enc.encode({"front": data["front"]})
    assert torch.equal(both.per_view["front"], front.per_view["front"])  # single-view control: same features
    assert both.fused.shape == front.fused.shape == (2, 128)
    assert not torch.allclose(both.fused, front.fused)
    with pytest.raises(MvbenchError, match="cannot encode 'left'"):
        enc.encode({"left": data["front"]})


def test_the_paper_settings_are_the_gpu_preset():
    """MV-MWM's code and paper: 4 consecutive frames, 95% of the tokens masked (multi-view), reward weight 1, the
    output bias from zero, Adam 3e-4 with weight decay 1e-6 and a 2500-step warm-up; they build and train."""
    hp, config = preset_settings(MVMAEEncoder, "gpu", {})
    enc = MVMAEEncoder(views=("front", "left", "wrist"), **{**config, "dim": 128, "depth": 1, "decoder_depth": 1})
    assert (enc.frames, enc.frame_gap, enc.mask_ratio, enc.reward_weight, enc.bias_init) == (4, 1, 0.95, 1.0, "zero")
    assert enc.keep_per_frame == 9  # of 3 x 64 tokens per frame
    assert (hp["lr"], hp["weight_decay"], hp["warmup_steps"]) == (3e-4, 1e-6, 2500)


def test_the_cpu_defaults_are_the_measured_ones():
    """At 1500 CPU steps each of the paper's settings learnt less than these (docs/encoders.md, "MV-MAE at the
    paper's settings"), so they stay: 2 frames, 90% masked, reward weight 0.1, the mean image as the output's
    start, AdamW 1e-3 with weight decay 0.05 and no warm-up, 16 clips a step."""
    enc = MVMAEEncoder()
    assert (enc.frames, enc.mask_ratio, enc.reward_weight, enc.bias_init) == (2, 0.9, 0.1, "mean")
    assert MVMAEEncoder.defaults == {"steps": 1500, "batch_size": 16, "lr": 1e-3, "weight_decay": 0.05}


def test_warm_up_ramps_the_learning_rate_then_holds_it():
    hp = {"lr": 3e-4, "warmup_steps": 4}
    assert [learning_rate(hp, s) for s in range(6)] == pytest.approx([7.5e-5, 1.5e-4, 2.25e-4, 3e-4, 3e-4, 3e-4])
    assert learning_rate({"lr": 1e-3}, 0) == learning_rate({"lr": 1e-3, "warmup_steps": 0}, 7) == 1e-3


def test_view_mask_hides_one_whole_view_per_frame():
    enc = MVMAEEncoder(views=("front", "left", "wrist"), frames=3)
    t, v, n = enc.frames, len(enc.views), enc.n_tokens
    keep = enc.view_mask(5, "cpu")
    visible = torch.zeros(5, t * v * n, dtype=torch.bool)
    visible.scatter_(1, keep, True)
    visible = visible.reshape(5, t, v, n)
    assert 0.9 <= 1 - visible.float().mean() <= 0.95
    assert (visible.sum(dim=(2, 3)) == enc.keep_per_frame).all()
    assert ((~visible.any(dim=3)).sum(dim=2) >= 1).all()  # at least one whole view hidden in every frame
    forced = enc.view_mask(5, "cpu", hidden=torch.ones(5, t, dtype=torch.long), generator=torch.Generator().manual_seed(0))
    assert not ((forced % (v * n)) // n == 1).any()


@pytest.mark.parametrize("masking", MASKINGS)
def test_held_out_hiding_hides_the_scored_view_where_it_is_scored(masking):
    enc = MVMAEEncoder(views=("front", "left", "wrist"), frames=3)
    t, v, n = enc.frames, len(enc.views), enc.n_tokens
    hidden, scored = held_out_hiding(masking, 2, v, 8, t, torch.Generator().manual_seed(0))
    visible = torch.zeros(8, t * v * n, dtype=torch.bool)
    visible.scatter_(1, enc.view_mask(8, "cpu", hidden=hidden), True)
    seen = visible.reshape(8, t, v, n)[:, :, 2].any(dim=2)  # (clip, frame): any token of view 2 visible
    assert scored[-1] and not seen[:, scored].any()
    if masking == "frame":
        assert scored.sum() == 1 and seen[:, :-1].any()  # the earlier frames show it somewhere
    else:
        assert scored.all()


def test_from_demos_takes_the_paired_views(tiny_demos):
    demos = DemoData.load(tiny_demos)
    assert MVMAEEncoder.from_demos(demos).views == ("front", "wrist")
    with pytest.raises(MvbenchError, match="no time-synchronised view 'left'"):
        MVMAEEncoder.from_demos(demos, views=["front", "left"])
    front_only = [dataclasses.replace(ep, images={"front": ep.images["front"]}) for ep in demos.episodes]
    with pytest.raises(MvbenchError, match="at least two time-synchronised views"):
        MVMAEEncoder.from_demos(DemoData(demos.root, front_only, demos.config))


def test_sample_batch_clips(tiny_demos):
    demos = DemoData.load(tiny_demos)
    enc = MVMAEEncoder.from_demos(demos, frames=3, frame_gap=2)
    a = enc.sample_batch(demos, np.random.default_rng(1), 6)
    b = enc.sample_batch(demos, np.random.default_rng(1), 6)
    assert a["images"].shape == (6, 3, 2, 64, 64, 3) and a["images"].dtype == torch.uint8
    assert a["rewards"].shape == (6, 3) and torch.equal(a["images"], b["images"])
    # every clip is frames 2 apart of one episode, all views at the same times
    ep_rewards = {float(r) for ep in demos.episodes for r in ep.rewards}
    assert all(float(r) in ep_rewards for r in a["rewards"].flatten())


def test_the_gpu_presets_clips_are_four_consecutive_frames(tiny_demos):
    demos = DemoData.load(tiny_demos)
    _, config = preset_settings(MVMAEEncoder, "gpu", {})
    enc = MVMAEEncoder.from_demos(demos, frames=config["frames"], frame_gap=config.get("frame_gap", 1))
    clips = enc.sample_batch(demos, np.random.default_rng(0), 8)["images"]
    assert clips.shape[1:3] == (4, 2)
    for clip in clips.numpy():
        starts = [(e, t) for e, ep in enumerate(demos.episodes) for t in range(len(ep) - 3)
                  if np.array_equal(ep.images["front"][t], clip[0, 0])]  # fmt: skip
        assert any(np.array_equal(np.stack([demos.episodes[e].images[v][t : t + 4] for v in enc.views], axis=1), clip)
                   for e, t in starts)  # fmt: skip


def test_copy_baseline_copies_what_the_model_saw(tiny_demos):
    """``last_seen`` is each hidden patch as the clip last showed it to the model; under ``clip`` masking it saw none."""
    demos = DemoData.load(tiny_demos)
    torch.manual_seed(0)
    model = MVMAEEncoder.from_demos(demos)
    frame = hidden_view_reconstructions(model, demos, clips=4, masking="frame")["front"]
    assert frame.truth.shape == frame.pred.shape == frame.last_seen.shape and frame.truth.shape[1] == 1
    assert 0 < frame.seen.float().mean() < 0.5  # the other view hidden in the earlier frame: 12 of its 64 tokens
    seen = frame.seen[..., None].expand_as(frame.truth)
    assert (frame.last_seen[~seen] == 0).all()
    batch = model.sample_batch(demos, np.random.default_rng(0), 4)["images"]  # the clips it drew
    earlier = torch.stack([torch.as_tensor(np.stack([vit_patches(f) for f in clip[:-1, 0]])) for clip in batch])
    # every copied patch is that position's patch in one of the clip's earlier frames
    match = (earlier == frame.last_seen[:, :1]).all(-1).any(1)  # (clips, N)
    assert match[frame.seen[:, 0]].all()
    clip = hidden_view_reconstructions(model, demos, clips=4, masking="clip")["front"]
    assert not clip.seen.any()


def test_pretrain_cli_path_writes_a_loadable_checkpoint(tiny_demos, tmp_path):
    out = pretrain(PretrainConfig(TARGET, str(tiny_demos), str(tmp_path / "mv"), steps=3, batch_size=2), progress=False)
    rows = list(csv.DictReader(open(out / "loss.csv")))
    assert len(rows) == 3 and {"pixel", "reward"} <= set(rows[0])
    import json

    cfg = json.loads((out / "config.json").read_text())
    assert cfg["id"] == "mv-mae" and cfg["views"] == ["front", "wrist"] and cfg["config"]["frames"] == 2
    enc = build_encoder(TARGET, **cfg["config"])
    enc.load_state_dict(load_file(str(out / "model.safetensors")), strict=True)
    check_encoder(enc)


def test_decoder_can_start_from_zero(tiny_demos):
    """``bias_init="zero"`` (the paper's, in the GPU preset): a decoder that outputs nothing predicts the ImageNet
    mean colour (0 in standardised units), not the training frames' mean image."""
    from mvbench.encoders.mvmae import IMAGENET_MEAN

    train, held_out = _split(tiny_demos)
    torch.manual_seed(0)
    model = MVMAEEncoder.from_demos(train, bias_init="zero")
    assert model.pixel_bias.abs().max() == 0
    torch.nn.init.zeros_(model.pixel_head.weight)
    torch.nn.init.zeros_(model.pixel_head.bias)
    for view, h in hidden_view_reconstructions(model, held_out, clips=4).items():
        grey = torch.tensor(IMAGENET_MEAN).repeat(model.patch * model.patch)
        assert torch.allclose(h.pred, grey.expand_as(h.pred), atol=1e-6), view
    for view, e in masked_view_errors(model, held_out, train, clips=4).items():
        assert e["copy"] == e["mean"] and e["seen"] == 0, view  # clip masking: nothing to copy


def test_decoder_starts_at_the_training_mean_image(tiny_demos):
    """from_demos starts the output bias at the mean image: a decoder that outputs nothing predicts exactly it."""
    train, held_out = _split(tiny_demos)
    torch.manual_seed(0)
    model = MVMAEEncoder.from_demos(train)
    assert MVMAEEncoder().pixel_bias.abs().max() == 0  # built directly (as a checkpoint is loaded): zeros
    torch.nn.init.zeros_(model.pixel_head.weight)
    torch.nn.init.zeros_(model.pixel_head.bias)
    for view, e in masked_view_errors(model, held_out, train, clips=8).items():
        assert e["model"] == pytest.approx(e["mean"], rel=1e-5), view
    with pytest.raises(MvbenchError, match="unknown bias_init 'means'"):
        MVMAEEncoder(bias_init="means")


def test_unpatchify_inverts_patchify():
    from mvbench.encoders.vit import patchify, unpatchify

    x = torch.rand(2, 3, 64, 64)
    assert torch.equal(unpatchify(patchify(x, 8), 8), x.permute(0, 2, 3, 1))


def test_image_tokens_are_not_swamped_by_the_embeddings():
    """The stem's tokens are layer-normalised to the embeddings' scale (unnormalised they are ~1/20 of it)."""
    enc = MVMAEEncoder()
    x = enc.standardize(torch.rand(2, 3, 64, 64))
    tokens = enc.stem_norm(enc.stem(x))
    assert tokens.norm(dim=-1).mean() > 0.5 * (enc.pos + enc.view_embed[0]).norm(dim=-1).mean()


def test_loss_goes_down(tiny_demos):
    train, _ = _split(tiny_demos)
    _, losses = _train(train, steps=40, batch_size=8)
    first, last = np.mean(losses[:10]), np.mean(losses[-10:])
    assert last < 0.8 * first, (first, last)


@pytest.fixture(scope="module")
def fixed_camera_demos(tmp_path_factory):
    """20 paired PickPlace episodes (front, left, wrist) from cameras without jitter: docs/encoders.md's data."""
    from mvbench.data.collect import CollectConfig, collect

    root = tmp_path_factory.mktemp("demos") / "pickplace-fixed"
    collect(CollectConfig(env="MultiView-PickPlace-v0", episodes=20, out=str(root), views=["front", "left", "wrist"],
                          jitter="none"), progress=False)  # fmt: skip
    return root


@pytest.mark.slow
@pytest.mark.timeout(2400)
def test_masked_view_reconstruction_beats_the_mean_image(fixed_camera_demos):
    """At the defaults every hidden view is reconstructed better than the mean image, beyond the noise.

    Fixed cameras: with per-episode jitter most of a static view's variance is its own camera's
    pose, which no other camera shows, and the mean image is then as good as any guess of it
    (docs/encoders.md, Evidence). 13 min on one core; the numbers are the evidence run's at 1500 steps."""
    d = DemoData.load(fixed_camera_demos)
    train, held_out = DemoData(d.root, d.episodes[:-4], d.config), DemoData(d.root, d.episodes[-4:], d.config)
    hp = MVMAEEncoder.defaults
    model, _ = _train(train, steps=hp["steps"], batch_size=hp["batch_size"])
    for masking in MASKINGS:
        errors = masked_view_errors(model, held_out, train, clips=128, masking=masking)
        print(masking, errors)  # shown by pytest -rP
        for view, e in errors.items():
            assert e["diff_ci95"][1] < 0, (masking, view, errors)


def test_paired_interval_separates_a_real_gain_from_noise():
    noise = np.random.default_rng(0).normal(0.0, 1.0, 128)
    lo, hi = paired_ci95(noise - 0.5)
    assert hi < 0 and lo < -0.5 < hi
    lo, hi = paired_ci95(noise - noise.mean())
    assert lo < 0 < hi


def test_unknown_masking_is_refused():
    with pytest.raises(MvbenchError, match="unknown masking 'clips' \\(did you mean 'clip'\\?\\); valid choices: clip, frame"):
        held_out_hiding("clips", 0, 2, 1, 2, torch.Generator())


def test_the_paper_ablations_each_change_one_setting(tiny_demos):
    """mv-mae-mask50/75/95 (Figure 7b) mask that share of tokens, at the CPU budget and in the GPU preset alike;
    mv-mae-front-left-right (Figure 6) pretrains on the three orbit cameras; neither changes mv-mae's own."""
    from mvbench.encoders.registry import encoder_class
    from mvbench.train.quick import pretrain_data

    demos = DemoData.load(tiny_demos)
    for ratio in (50, 75, 95):
        cls = encoder_class(f"mv-mae-mask{ratio}")
        enc = cls.from_demos(demos)
        assert enc.mask_ratio == ratio / 100 and enc.config()["mask_ratio"] == ratio / 100
        assert cls.gpu_settings["config"]["mask_ratio"] == ratio / 100 and cls.defaults == MVMAEEncoder.defaults
        assert cls.from_demos(demos, mask_ratio=0.6).mask_ratio == 0.6  # an explicit setting still wins
    assert MVMAEEncoder.from_demos(demos).mask_ratio == 0.9 and MVMAEEncoder.gpu_settings["config"]["mask_ratio"] == 0.95
    env = "MultiView-PickPlace-v0"
    assert pretrain_data("mv-mae-front-left-right", env) == (20, ["front", "left", "right"], "small")
    assert pretrain_data("mv-mae", env) == (20, ["front", "wrist"], "small")

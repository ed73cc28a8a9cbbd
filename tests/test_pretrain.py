"""mvbench pretrain: the loss goes down, the same seed gives the same weights, interruption resumes exactly."""

import csv

import pytest
import torch
from safetensors.torch import load_file

from mvbench.errors import MvbenchError
from mvbench.pretrain import PretrainConfig, pretrain


def _weights(path):
    return load_file(str(path / "model.safetensors"))


def test_mae_loss_goes_down_and_outputs_are_written(tiny_demos, tmp_path):
    out = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "mae"), steps=60, batch_size=16),
                   progress=False)  # fmt: skip
    rows = list(csv.DictReader(open(out / "loss.csv")))
    assert len(rows) == 60
    first = sum(float(r["loss"]) for r in rows[:10]) / 10
    last = sum(float(r["loss"]) for r in rows[-10:]) / 10
    assert last < 0.7 * first, (first, last)
    assert (out / "loss.png").stat().st_size > 1000 and (out / "config.json").exists()
    assert not (out / "train_state").exists()


def test_same_seed_same_weights(tiny_demos, tmp_path):
    a = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "a"), steps=8, batch_size=8), progress=False)
    b = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "b"), steps=8, batch_size=8), progress=False)
    c = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "c"), steps=8, batch_size=8, seed=1),
                 progress=False)  # fmt: skip
    wa, wb, wc = _weights(a), _weights(b), _weights(c)
    assert all(torch.equal(wa[k], wb[k]) for k in wa)
    assert not all(torch.equal(wa[k], wc[k]) for k in wa)


@pytest.mark.parametrize("ema", [None, 0.9999])
def test_interrupted_run_resumes_to_the_same_weights(tiny_demos, tmp_path, monkeypatch, ema):
    from mvbench.encoders.mae import MAEEncoder

    monkeypatch.setattr(MAEEncoder, "defaults", {**MAEEncoder.defaults, "ema_decay": ema})
    full = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "full"), steps=12, batch_size=8,
                                   checkpoint_every=5), progress=False)  # fmt: skip
    real = MAEEncoder.training_loss
    calls = {"n": 0}

    def dying(self, batch):
        calls["n"] += 1
        if calls["n"] == 8:  # after the checkpoint at step 5
            raise KeyboardInterrupt
        return real(self, batch)

    cfg = PretrainConfig("mae", str(tiny_demos), str(tmp_path / "cut"), steps=12, batch_size=8, checkpoint_every=5)
    monkeypatch.setattr(MAEEncoder, "training_loss", dying)
    with pytest.raises(KeyboardInterrupt):
        pretrain(cfg, progress=False)
    assert (tmp_path / "cut" / "train_state" / "state.json").exists()
    monkeypatch.setattr(MAEEncoder, "training_loss", real)
    resumed = pretrain(cfg, progress=False)
    wf, wr = _weights(full), _weights(resumed)
    assert all(torch.equal(wf[k], wr[k]) for k in wf)
    rows = list(csv.DictReader(open(resumed / "loss.csv")))
    assert [int(r["step"]) for r in rows] == list(range(1, 13))  # nothing lost, nothing twice


def test_ema_weights_are_the_ones_saved(tiny_demos, tmp_path, monkeypatch):
    """The EMA leaves training alone and replaces the saved parameters: with its decay capped at 0 the
    average is the last iterate (the plain run's weights); at 0.9999 the weights differ, the loss curve does not."""
    from mvbench.encoders.mae import MAEEncoder

    runs = {}
    for ema in (None, 0.0, 0.9999):
        monkeypatch.setattr(MAEEncoder, "defaults", {**MAEEncoder.defaults, "ema_decay": ema})
        out = pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / str(ema)), steps=6, batch_size=8),
                       progress=False)  # fmt: skip
        runs[ema] = (_weights(out), [r["loss"] for r in csv.DictReader(open(out / "loss.csv"))])
    plain, capped, averaged = runs[None], runs[0.0], runs[0.9999]
    assert plain[1] == capped[1] == averaged[1]
    # s - (s - p) is p up to rounding
    assert all(torch.allclose(plain[0][k], capped[0][k], rtol=0, atol=1e-6) for k in plain[0])
    assert max((plain[0][k] - averaged[0][k]).abs().max() for k in plain[0]) > 1e-4  # 6 steps of lr 3e-4 move ~1e-3


def test_bad_pretrain_inputs(tiny_demos, tmp_path):
    with pytest.raises(MvbenchError, match="nothing to pretrain"):
        pretrain(PretrainConfig("pixels", str(tiny_demos), str(tmp_path / "p")), progress=False)
    with pytest.raises(MvbenchError, match="not an mvbench dataset"):
        pretrain(PretrainConfig("mae", str(tmp_path / "nope"), str(tmp_path / "p")), progress=False)
    with pytest.raises(MvbenchError, match="device"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), device="tpu"), progress=False)
    with pytest.raises(MvbenchError, match="unknown preset 'tpu' \\(did you mean 'gpu'\\?\\); valid choices: cpu, gpu"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), preset="tpu"), progress=False)
    with pytest.raises(MvbenchError, match="unknown mae setting 'dpeth' \\(did you mean 'depth'\\?\\); valid choices: decoder_depth, depth, dim"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), encoder_config={"dpeth": 2}),
                 progress=False)  # fmt: skip
    assert not (tmp_path / "p").exists()  # nothing half written


GPU_PRESETS = ["mae", "mv-mae", "tcn", "vanp", "vipila", "vipila-self-view", "vipila-pair-only"]


@pytest.mark.parametrize("encoder", GPU_PRESETS)
def test_gpu_preset_builds_and_takes_a_training_step(encoder, tiny_demos):
    """The documented GPU settings are valid: each builds on real demos and takes one step (batch 2, CPU)."""
    import numpy as np

    from mvbench.demos import DemoData
    from mvbench.encoders.registry import encoder_class
    from mvbench.pretrain import preset_settings

    cls = encoder_class(encoder)
    train, config = preset_settings(cls, "gpu", {})
    assert train["steps"] > cls.defaults["steps"] and config == cls.gpu_settings.get("config", {})
    torch.manual_seed(0)
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        demos = DemoData.load(tiny_demos)
        model = cls.from_demos(demos, **config).train()
        loss, _ = model.training_loss(model.sample_batch(demos, np.random.default_rng(0), 2))
        loss.backward()
    finally:
        torch.set_num_threads(n)
    assert torch.isfinite(loss)


def test_cli_set_parses_json_values_and_refuses_a_bad_item():
    from mvbench.cli import parse_settings

    assert parse_settings(["depth=8", "terms=all", "channels=[64,128]", "residual=false"]) == {
        "depth": 8, "terms": "all", "channels": [64, 128], "residual": False}  # fmt: skip
    with pytest.raises(MvbenchError, match="--set takes KEY=VALUE, got 'depth'"):
        parse_settings(["depth"])

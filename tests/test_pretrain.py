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


def test_interrupted_run_resumes_to_the_same_weights(tiny_demos, tmp_path, monkeypatch):
    from mvbench.encoders.mae import MAEEncoder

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


def test_bad_pretrain_inputs(tiny_demos, tmp_path):
    with pytest.raises(MvbenchError, match="nothing to pretrain"):
        pretrain(PretrainConfig("pixels", str(tiny_demos), str(tmp_path / "p")), progress=False)
    with pytest.raises(MvbenchError, match="not an mvbench dataset"):
        pretrain(PretrainConfig("mae", str(tmp_path / "nope"), str(tmp_path / "p")), progress=False)
    with pytest.raises(MvbenchError, match="device"):
        pretrain(PretrainConfig("mae", str(tiny_demos), str(tmp_path / "p"), device="tpu"), progress=False)

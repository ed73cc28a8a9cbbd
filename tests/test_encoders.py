"""The encoder contract over the whole registry, plugins, and safetensors checkpoints."""

import json
import sys
import textwrap

import numpy as np
import pytest
import torch

from mvbench.encoders.check import check_encoder, sample_batch
from mvbench.encoders.registry import build_encoder, known_encoders
from mvbench.encoders.weights import load_encoder, read_config, save_encoder
from mvbench.errors import MvbenchError


@pytest.mark.parametrize("name", list(known_encoders()))
def test_check_encoder_over_the_registry(name):
    check_encoder(build_encoder(name))


def test_unknown_encoder_says_did_you_mean():
    with pytest.raises(MvbenchError, match=r"unknown encoder 'random_cnn' \(did you mean 'random-cnn'\?\).*pixels"):
        build_encoder("random_cnn")


def test_user_file_target(tmp_path):
    f = tmp_path / "my_encoder.py"
    f.write_text(textwrap.dedent("""
        import torch
        from mvbench.encoders.base import FrozenEncoder

        class Mean(FrozenEncoder):
            id = "mean"
            feature_dim = 3
            def encode_view(self, x, view):
                return x.mean(dim=(2, 3))
    """))
    enc = build_encoder(f"{f}:Mean")
    check_encoder(enc)


def test_entry_point_plugin(tmp_path, monkeypatch):
    pkg = tmp_path / "thirdparty_enc"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(textwrap.dedent("""
        from mvbench.encoders.baselines import PixelsEncoder

        class Tiny(PixelsEncoder):
            id = "tiny-pixels"
            def __init__(self):
                super().__init__(size=4)
            def config(self):
                return {}
    """))
    dist = tmp_path / "thirdparty_enc-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-enc\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text("[mvbench.encoders]\ntiny-pixels = thirdparty_enc:Tiny\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert known_encoders()["tiny-pixels"] == "thirdparty_enc:Tiny"
    enc = build_encoder("tiny-pixels")
    assert enc.feature_dim == 48
    check_encoder(enc)
    sys.modules.pop("thirdparty_enc", None)


def test_checkpoint_roundtrip(tmp_path):
    enc = build_encoder("random-cnn", seed=3)
    save_encoder(enc, tmp_path / "ckpt", training={"dataset": "none"})
    cfg = read_config(tmp_path / "ckpt")
    assert cfg["id"] == "random-cnn" and cfg["config"]["seed"] == 3 and len(cfg["weights_hash"]) == 64
    loaded = load_encoder(tmp_path / "ckpt", expect_id="random-cnn").freeze()
    batch = sample_batch(["front"])
    with torch.no_grad():
        assert torch.equal(loaded.encode(batch).fused, enc.freeze().encode(batch).fused)


def test_pickle_checkpoints_are_refused(tmp_path):
    bad = tmp_path / "model.pt"
    torch.save({"x": torch.zeros(1)}, bad)
    with pytest.raises(MvbenchError, match="refusing .*model.pt.*safetensors"):
        load_encoder(bad)


def test_mismatched_checkpoints_are_errors(tmp_path):
    save_encoder(build_encoder("random-cnn"), tmp_path / "ckpt")
    with pytest.raises(MvbenchError, match="holds encoder 'random-cnn', not 'pixels'"):
        load_encoder(tmp_path / "ckpt", expect_id="pixels")
    with pytest.raises(MvbenchError, match="128px"):
        load_encoder(tmp_path / "ckpt", expect_image_size=128)
    cfg = json.loads((tmp_path / "ckpt" / "config.json").read_text())
    cfg["config"]["channels"] = [16, 32, 64]  # weights no longer fit: no silent reshape
    (tmp_path / "ckpt" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(MvbenchError, match="does not fit"):
        load_encoder(tmp_path / "ckpt")


def test_wrong_image_size_is_an_error():
    enc = build_encoder("pixels").freeze()
    with pytest.raises(MvbenchError, match="64x64"):
        enc.encode({"front": np.zeros((2, 32, 32, 3), np.uint8)})

"""Golden outputs: fixed input images -> stored features (regenerate with scripts/make_golden.py)."""

from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from mvbench.encoders.registry import build_encoder

GOLDEN = Path(__file__).parent / "golden"
IDS = sorted(p.stem for p in GOLDEN.glob("*.safetensors"))


def test_every_builtin_encoder_has_a_golden_file():
    from mvbench.encoders.registry import BUILTIN

    assert set(BUILTIN) <= set(IDS), sorted(set(BUILTIN) - set(IDS))


@pytest.mark.parametrize("name", IDS)
def test_golden_features(name):
    batch = dict(np.load(GOLDEN / "inputs.npz"))
    expected = load_file(str(GOLDEN / f"{name}.safetensors"))
    torch.manual_seed(0)  # as scripts/make_golden.py: seeded initial weights for trainable encoders
    with torch.no_grad():
        out = build_encoder(name).freeze().encode(batch)
    torch.testing.assert_close(out.fused, expected["fused"], atol=1e-4, rtol=1e-4)
    for v, f in out.per_view.items():
        torch.testing.assert_close(f, expected[f"view.{v}"], atol=1e-4, rtol=1e-4)

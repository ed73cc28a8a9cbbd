"""check_encoder raises on a broken encoder even under ``python -O`` (which strips bare ``assert``)."""

import subprocess
import sys
import textwrap

import pytest

BROKEN = textwrap.dedent("""
    import torch
    from mvbench.encoders.base import FrozenEncoder
    from mvbench.encoders.check import EncoderContractError, check_encoder

    class Float64(FrozenEncoder):
        id = "float64"
        feature_dim = 3
        def encode_view(self, x, view):
            return x.mean(dim=(2, 3)).double()   # breaks the contract: features must be float32

    try:
        check_encoder(Float64())
    except EncoderContractError as e:
        print("refused:", e)
    else:
        print("accepted")
""")


@pytest.mark.integration  # a python -O process
def test_check_encoder_refuses_a_broken_encoder_under_python_O():
    for flags in ([], ["-O"]):
        out = subprocess.run([sys.executable, *flags, "-c", BROKEN], capture_output=True, text=True, check=True)
        assert "refused: float64: features must be float32" in out.stdout, (flags, out.stdout, out.stderr)

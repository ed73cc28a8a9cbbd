"""Frozen visual encoders (installed as ``mvbench.encoders``).

``base`` holds the contract, ``registry`` finds encoders by id, ``weights`` saves and loads them
(safetensors + JSON), ``check`` is the conformance test, and one module per method holds the
encoders themselves (``baselines``: state, pixels, random-cnn).
"""

from mvbench.encoders.base import EncoderOutput, FrozenEncoder, LatentActionEncoder
from mvbench.encoders.registry import build_encoder, known_encoders

__all__ = ["EncoderOutput", "FrozenEncoder", "LatentActionEncoder", "build_encoder", "known_encoders"]

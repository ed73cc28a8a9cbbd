"""``mvbench bench-encoders``: frozen feature-extraction throughput of every registered encoder.

Frames per second for batches of 64x64 uint8 images of one view (batch 256 by default), after a
warm-up batch, with ``torch.no_grad`` and the encoder frozen, on the chosen device.
"""

from __future__ import annotations

import time

import torch

from mvbench import checks
from mvbench.encoders.check import sample_batch
from mvbench.encoders.registry import build_encoder, known_encoders
from mvbench.errors import unknown
from mvbench.host import host_info


def run(encoders: list[str] | None = None, batch: int = 256, repeats: int = 5, device: str = "cpu") -> list[dict]:
    """Frames per second of each encoder (default: every registered one), checked before any is timed."""
    from mvbench.train.pretrain import resolve_device

    names = encoders or list(known_encoders())
    for n in names:
        if n not in known_encoders() and ":" not in n:
            raise unknown("encoder", n, known_encoders())
    checks.positive_int("--batch", batch, 1 << 16)  # a batch of 64x64x3 images: 2^16 of them is 800 MB
    checks.positive_int("--repeats", repeats)
    device = str(resolve_device(device))  # unknown, or cuda without a GPU: one line, not a torch error
    rows = []
    data = sample_batch(["front"], batch=batch)
    for name in names:
        enc = build_encoder(name).to(device).freeze()
        with torch.no_grad():
            enc.encode(data)  # warm-up
            t0 = time.perf_counter()
            for _ in range(repeats):
                enc.encode(data)
            dt = time.perf_counter() - t0
        rows.append({"encoder": name, "batch": batch, "frames_per_s": batch * repeats / dt, "device": device,
                     "torch_threads": torch.get_num_threads(), "host": host_info()})  # fmt: skip
    return rows

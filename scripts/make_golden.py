"""Regenerate the golden encoder outputs in tests/golden (fixed input images -> stored features).

    python scripts/make_golden.py            # inputs too, only if tests/golden/inputs.npz is missing
    python scripts/make_golden.py --inputs   # re-render the input images as well
    python scripts/make_golden.py --only blind,vipila   # just these encoders

Encoders whose golden features exist must reproduce them within tests/test_golden.py's tolerance;
run this after a deliberate change to an encoder and say why in the commit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from safetensors.torch import save_file

import mvbench  # noqa: F401
from mvbench.encoders.registry import BUILTIN, build_encoder

GOLDEN = Path(__file__).resolve().parents[1] / "tests" / "golden"
#: Every built-in encoder, built with torch's RNG seeded to 0 (trained weights would need shipped
#: checkpoints; seeded initial weights still pin down each architecture's numerics).
GOLDEN_IDS = tuple(BUILTIN)
SEED = 0


def render_inputs() -> dict[str, np.ndarray]:
    env = gym.make("MultiView-PickPlace-v0", views=["front", "wrist"], jitter="small")
    frames = {"front": [], "wrist": [], "privileged_state": []}
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        for v in ("front", "wrist"):
            frames[v].append(obs["pixels"][v])
        frames["privileged_state"].append(info["privileged_state"])
    env.close()
    return {k: np.stack(v) for k, v in frames.items()}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--inputs", action="store_true", help="re-render the input images")
    p.add_argument("--only", default=None, help="comma-separated encoder ids (default: every built-in)")
    args = p.parse_args(argv)
    ids = args.only.split(",") if args.only else GOLDEN_IDS
    unknown_ids = [i for i in ids if i not in GOLDEN_IDS]
    if unknown_ids:
        p.error(f"not built-in encoders: {', '.join(unknown_ids)}; valid: {', '.join(GOLDEN_IDS)}")
    GOLDEN.mkdir(parents=True, exist_ok=True)
    path = GOLDEN / "inputs.npz"
    if args.inputs or not path.exists():
        np.savez_compressed(path, **render_inputs())
    batch = dict(np.load(path))
    for name in ids:
        torch.manual_seed(SEED)
        enc = build_encoder(name).freeze()
        with torch.no_grad():
            out = enc.encode(batch)
        tensors = {"fused": out.fused.contiguous(), **{f"view.{v}": f.contiguous() for v, f in out.per_view.items()}}
        save_file(tensors, str(GOLDEN / f"{name}.safetensors"))
        print(f"wrote {name}: fused {tuple(out.fused.shape)}")


if __name__ == "__main__":
    main()

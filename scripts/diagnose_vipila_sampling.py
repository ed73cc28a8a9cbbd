"""Is a ViPILA forward model bad, or is its DDIM sampling? Ego->Ego next-frame PSNR of trained checkpoints.

    python scripts/diagnose_vipila_sampling.py --heldout-dataset data/vp-heldout CKPT [CKPT ...]

For each checkpoint (a ``vipila*`` training output, e.g. ``runs/evidence_vipila/vipila``), on the same
held-out transitions as ``scripts/evidence_vipila.py`` draws (the paired episodes of ``--heldout-dataset``;
``--n-eval`` 64 here, 128 there): PSNR of
DDIM sampling with 10 and 50 steps, and of the U-Net's single clean-change prediction at the last
diffusion timestep, from pure noise and from zero noise (``prediction="sample"`` models predict the
clean change directly), against copying o_t. Prints one JSON line per checkpoint.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from evidence_vipila import TARGETS, load_trained

from mvbench.data.demos import DemoData
from mvbench.encoders.vipila_eval import _psnr_mse, heldout_transitions, latents


@torch.no_grad()
def diagnose(model, trans: dict, seed: int = 0) -> dict[str, float]:
    z = latents(model, trans)["ego"]
    truth = model.preprocess(trans["ego_tk"])
    out = {}
    for steps in (10, 50):
        pred = model.predict(trans["ego_t"], z, steps=steps, generator=torch.Generator().manual_seed(seed))
        out[f"ddim_{steps}"] = _psnr_mse(pred, truth)["psnr"]
    x = model.preprocess(trans["ego_t"]) * 2 - 1
    last = torch.full((len(x),), model.fdm.train_timesteps - 1)
    noise = torch.randn(x.shape, generator=torch.Generator().manual_seed(seed))
    for name, start in (("one_step_from_noise", noise), ("one_step_from_zero", torch.zeros_like(noise))):
        change = model.fdm.net(start, last, x, z).clamp(-1, 1)
        out[name] = _psnr_mse((model.fdm.frame(x, change) + 1) / 2, truth)["psnr"]
    out["copy_o_t"] = _psnr_mse(model.preprocess(trans["ego_t"]), truth)["psnr"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--heldout-dataset", required=True, help="the evidence run's --heldout-dataset")
    ap.add_argument("--n-eval", type=int, default=64)
    ap.add_argument("--k", type=int, default=8)
    args = ap.parse_args()
    heldout = DemoData.load(args.heldout_dataset)
    for ckpt in args.checkpoints:
        cfg = json.loads((Path(ckpt) / "config.json").read_text())
        model = load_trained(TARGETS[cfg["id"]], Path(ckpt))
        if model.fdm.prediction != "sample":
            raise SystemExit(f"{ckpt}: the one-step columns need prediction='sample', not {model.fdm.prediction!r}")
        trans = heldout_transitions(heldout, model.ego, model.exo, args.n_eval, args.k, 0)
        print(json.dumps({"checkpoint": ckpt, **{k: round(v, 2) for k, v in diagnose(model, trans).items()}}))


if __name__ == "__main__":
    main()

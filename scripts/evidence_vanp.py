"""Evidence that VANP learns: pretrain it and report the loss and the image-action correlation.

    mvbench collect --env MultiView-PickPlace-v0 --episodes 20 --views front,wrist --jitter small --out /tmp/vanp_data
    python scripts/evidence_vanp.py --dataset /tmp/vanp_data --out /tmp/vanp_run            # the default budget
    python scripts/evidence_vanp.py --dataset /tmp/vanp_data --out /tmp/vanp_run --steps 100  # a reduced one

Writes ``OUT/evidence.json`` (and prints it): first/final loss and ``corr_diag`` (the mean diagonal
of the batch-standardised image-action cross-correlation; each is the mean over the first/last
``--window`` steps), the budget, and the training wall time. The checkpoint is ``OUT/checkpoint``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import torch

from mvbench.encoders.vanp import VANPEncoder
from mvbench.host import host_info
from mvbench.train.pretrain import PretrainConfig, pretrain

TARGET = "mvbench.encoders.vanp:VANPEncoder"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--steps", type=int, default=None, help=f"default: {VANPEncoder.defaults['steps']}")
    ap.add_argument("--batch-size", type=int, default=None, help=f"default: {VANPEncoder.defaults['batch_size']}")
    ap.add_argument("--loss", default=None, choices=["barlow", "vicreg"],
                    help="default: the method's for the dataset (Barlow Twins; VICReg on a mobile robot's data)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--window", type=int, default=10)
    args = ap.parse_args(argv)
    out = Path(args.out)
    cfg = PretrainConfig(TARGET, args.dataset, str(out / "checkpoint"), steps=args.steps, seed=args.seed,
                         batch_size=args.batch_size, device="cpu",
                         encoder_config={"loss": args.loss} if args.loss else {})  # fmt: skip
    start = time.perf_counter()
    ckpt = pretrain(cfg, progress=True)
    seconds = time.perf_counter() - start
    rows = list(csv.DictReader(open(ckpt / "loss.csv")))
    w = max(1, min(args.window, len(rows) // 2))

    def mean(key: str, part: list[dict]) -> float:
        return sum(float(r[key]) for r in part) / len(part)

    report = {
        "dataset": str(Path(args.dataset).resolve()),
        "loss_fn": json.loads((ckpt / "config.json").read_text())["config"]["loss"],
        "steps": len(rows),
        "batch_size": args.batch_size or VANPEncoder.defaults["batch_size"],
        "loss_first": mean("loss", rows[:w]),
        "loss_final": mean("loss", rows[-w:]),
        "corr_diag_first": mean("corr_diag", rows[:w]),
        "corr_diag_final": mean("corr_diag", rows[-w:]),
        "window": w,
        "train_seconds": seconds,
        "seconds_per_step": seconds / max(1, len(rows)),
        "torch_threads": torch.get_num_threads(),
        "checkpoint": str(ckpt),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "evidence.json").write_text(json.dumps({**report, "host": host_info()}, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()

"""Time ``mvbench pretrain`` at each method's CPU defaults, one method after the other.

    mvbench collect --env MultiView-PickPlace-v0 --episodes 20 --views front,wrist --jitter small --out data/vp
    python scripts/time_pretrain.py --dataset data/vp --out runs/timing

Each method runs as its own ``mvbench pretrain`` process (the command a user types, default steps
and batch size, default torch threads) into ``OUT/<id>``; the wall time of the whole command,
start-up and checkpointing included, goes to ``OUT/timings.json`` with the machine it ran on.
An existing ``OUT/<id>`` is refused rather than resumed, so every time is a run from scratch.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

from mvbench.host import host_info

METHODS = ("mae", "tcn", "vanp", "mv-mae", "vipila", "vipila-self-view", "vipila-pair-only")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True, help="a directory written by mvbench collect")
    ap.add_argument("--out", required=True)
    ap.add_argument("--encoders", default=",".join(METHODS), help="comma-separated ids (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    out = Path(args.out)
    ids = [e for e in args.encoders.split(",") if e]
    for enc in ids:
        if (out / enc).exists():
            raise SystemExit(f"error: {out / enc} exists; time into a fresh --out")
    out.mkdir(parents=True, exist_ok=True)
    report = {"dataset": str(Path(args.dataset).resolve()), "machine": platform.processor() or platform.machine(),
              "cpus": os.cpu_count(), "python": sys.version.split()[0], "host": host_info(), "runs": {}}  # fmt: skip
    for enc in ids:
        cmd = ["mvbench", "pretrain", "--encoder", enc, "--dataset", args.dataset, "--out", str(out / enc),
               "--seed", str(args.seed)]  # fmt: skip
        start = time.perf_counter()
        subprocess.run(cmd, check=True)
        seconds = time.perf_counter() - start
        training = json.loads((out / enc / "config.json").read_text())["training"]
        report["runs"][enc] = {"command": " ".join(cmd), "seconds": round(seconds, 1), "steps": training["steps"],
                               "batch_size": training["batch_size"]}  # fmt: skip
        (out / "timings.json").write_text(json.dumps(report, indent=2))
        print(f"{enc:18s} {training['steps']:6d} steps  {seconds / 60:5.1f} min", flush=True)
    return report


if __name__ == "__main__":
    main()

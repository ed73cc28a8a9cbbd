"""Seconds per pretraining step of encoder configurations, side by side on one dataset, in one process.

    python scripts/time_steps.py --dataset data/nav --encoder vanp --config '{"history": 1, "augment": false}' --config '{}'
    python scripts/time_steps.py --dataset data/mvmae --encoder mv-mae --config '{"frames": 2, "batch_size": 16}' --config '{}'

Each ``--config`` (JSON constructor arguments, on top of what ``from_demos`` chooses for the dataset; a
``batch_size`` key sets that configuration's batch size instead of ``--batch-size``) is built
with torch's generator seeded to 0 and trained with AdamW for ``--warmup`` untimed and ``--steps`` timed steps
(sampling, loss, backward, update: the loop of ``mvbench pretrain`` without its checkpoints). The configurations
take turns step by step, so a change in the machine's load falls on all of them alike. Writes ``--out`` (JSON:
the median and mean seconds per step of each, their ratio to the first, git commit and host) and prints it.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from mvbench.data.demos import DemoData
from mvbench.encoders.registry import encoder_class
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--encoder", required=True)
    ap.add_argument("--config", action="append", required=True, help="JSON constructor arguments (repeatable)")
    ap.add_argument("--batch-size", type=int, default=None, help="default: the method's")
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    torch.set_num_threads(args.threads)
    cls = encoder_class(args.encoder)
    demos = DemoData.load(args.dataset)
    batch_size = args.batch_size or cls.defaults["batch_size"]
    runs = []
    for text in args.config:
        config = json.loads(text)
        batch = int(config.pop("batch_size", batch_size))
        torch.manual_seed(0)
        model = cls.from_demos(demos, **config).train()
        opt = torch.optim.AdamW(model.parameters(), lr=cls.defaults["lr"])
        runs.append({"config": json.loads(text), "batch": batch, "model": model, "opt": opt,
                     "rng": np.random.default_rng(0), "s": []})  # fmt: skip
    for step in range(args.warmup + args.steps):
        for run in runs:
            start = time.perf_counter()
            loss, _ = run["model"].training_loss(run["model"].sample_batch(demos, run["rng"], run["batch"]))
            run["opt"].zero_grad(set_to_none=True)
            loss.backward()
            run["opt"].step()
            if step >= args.warmup:
                run["s"].append(time.perf_counter() - start)
    first = float(np.median(runs[0]["s"]))
    report = {
        "encoder": args.encoder, "dataset": str(Path(args.dataset).resolve()), "steps": args.steps,
        "threads": args.threads, "git_sha": git_sha(),
        "runs": [{"config": r["config"], "batch_size": r["batch"], "built": r["model"].config(),
                  "median_s": float(np.median(r["s"])),
                  "mean_s": float(np.mean(r["s"])), "ratio_to_first": float(np.median(r["s"])) / first} for r in runs],
    }  # fmt: skip
    Path(args.out).write_text(json.dumps({**report, "host": host_info()}, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()

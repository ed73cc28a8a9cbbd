"""Measure the speedup of ``mvbench sweep --backend local`` from 1 to 2 workers on one config.

    python scripts/sweep_speedup.py leaderboard/sweeps/speedup.yaml --json docs/evidence/sweep-speedup.json

Runs the config twice, with ``--workers 1`` and ``--workers 2``, each into its own output folder and from
an empty cache (so both pay for demos and everything else), and writes the wall times, their ratio, the
machine's load before and after, and whether both runs wrote the same cells with the same successes.
Run it on an otherwise idle machine: other jobs take cores from the two-worker run first.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from mvbench.evaluation.results import read_rows
from mvbench.host import host_info


def run(config: Path, workers: int, root: Path) -> tuple[float, list[dict]]:
    cfg = yaml.safe_load(config.read_text())
    cfg["out"] = str(root / f"out-w{workers}")
    path = root / f"config-w{workers}.yaml"
    path.write_text(yaml.safe_dump(cfg))
    env = {**os.environ, "MVBENCH_CACHE": str(root / f"cache-w{workers}")}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "mvbench.cli", "sweep", str(path), "--workers", str(workers)],
                   env=env, check=True, stdout=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t0, read_rows([cfg["out"]])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", type=Path)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        walls, cells = {}, {}
        for workers in (1, 2):
            walls[workers], rows = run(args.config, workers, Path(tmp))
            cells[workers] = sorted((r["cell_hash"], r["successes"]) for r in rows)
            print(f"--workers {workers}: {walls[workers]:.1f} s, {len(rows)} cells", flush=True)
    git = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    out = {
        "config": str(args.config), "git_sha": git, "host": host_info(), "cpu_count": os.cpu_count(), "machine": platform.machine(),
        "wall_s_1_worker": walls[1], "wall_s_2_workers": walls[2], "speedup": walls[1] / walls[2],
        "same_cells_and_successes": cells[1] == cells[2], "cells": len(cells[1]),
        "loadavg_before": load_before, "loadavg_after": os.getloadavg(),
    }  # fmt: skip
    print(f"speedup 1 -> 2 workers: {out['speedup']:.2f}x; same cells and successes: {out['same_cells_and_successes']}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The closed loop with its envs kept across a config's cells (mvbench/evaluation/env_pool.py) against envs made
for every cell, side by side in one run, on the same cells::

    MUJOCO_GL=egl python scripts/bench_env_pool.py --env MultiView-LiftWide-v0 --demos 600 \\
        --out docs/evidence/bench-env-pool.json

Each arm runs ``mvbench evaluate`` on one config (v2's five view conditions of ``--eval-views``, ``--episodes``
validation episodes each, one policy seed) into its own results directory; the demos, features and policy are
cached by the first arm, so both arms time the same work: the cells. Reported per arm: the sum of the cells'
``wall_s`` (env making, episodes, the view shift) and the envs made; the arms alternate ``--repeats`` times, and
the rows of both arms must be identical but for their times. As in a sweep unit, the envs are stepped on the
calling thread (``MVBENCH_EPISODE_THREADS=1``) and torch has one thread. The per-cell arm returns freed memory to
the system after each cell's envs are closed (:func:`mvbench.host.release_memory`): without it, ten LiftWide envs
made and closed per cell grew this process past 10 GB.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from mvbench.evaluation import env_pool
from mvbench.evaluation.evaluate import EvalConfig, evaluate
from mvbench.evaluation.results import provenance
from mvbench.host import release_memory
from mvbench.storage import write_atomic

VOLATILE = ("date", "wall_s", "git_sha")


def run(cfg: EvalConfig, per_cell: bool) -> dict:
    pools = []
    real_init, real_envs = env_pool.EnvPool.__init__, env_pool.EnvPool.envs

    def init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        pools.append(self)

    def fresh(self, vs):  # the closed loop before the pool: a new group of envs for every cell
        self.close()
        release_memory()
        return real_envs(self, vs)

    env_pool.EnvPool.__init__ = init
    if per_cell:
        env_pool.EnvPool.envs = fresh
    try:
        t = time.perf_counter()
        rows = evaluate(cfg, progress=False)
        wall = time.perf_counter() - t
    finally:
        env_pool.EnvPool.__init__, env_pool.EnvPool.envs = real_init, real_envs
    return {"cells_s": sum(r["wall_s"] for r in rows), "evaluate_s": wall, "envs_made": sum(p.made for p in pools),
            "rows": [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]}  # fmt: skip


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="MultiView-LiftWide-v0")
    p.add_argument("--encoder", default="state")
    p.add_argument("--demos", type=int, default=600)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--eval-views", default="front,front@+10,front@+20,front@+30,left")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    os.environ.setdefault("MVBENCH_EPISODE_THREADS", "1")  # a sweep unit's setting (mvbench.evaluation.sweep)
    import torch

    torch.set_num_threads(1)
    arms: dict[str, list[dict]] = {"per cell": [], "pooled": []}
    with tempfile.TemporaryDirectory() as tmp:
        base = dict(encoder=args.encoder, env=args.env, train_views="front", eval_views=args.eval_views,
                    demos=args.demos, episodes=args.episodes, split="validation", seeds=[100])  # fmt: skip
        evaluate(EvalConfig(**base, out=str(Path(tmp) / "warm")), progress=False)  # demos, features, policy cached
        for i in range(args.repeats):
            for arm in ("per cell", "pooled"):
                arms[arm].append(run(EvalConfig(**base, out=str(Path(tmp) / f"{arm}-{i}")), arm == "per cell"))
    rows = [r["rows"] for runs in arms.values() for r in runs]
    assert all(r == rows[0] for r in rows), "the arms' cells differ"
    summary = {arm: {"cells_s": [round(r["cells_s"], 1) for r in runs], "evaluate_s": [round(r["evaluate_s"], 1)
                                                                                         for r in runs],
                     "envs_made": runs[0]["envs_made"]} for arm, runs in arms.items()}  # fmt: skip
    ratio = sum(summary["per cell"]["cells_s"]) / sum(summary["pooled"]["cells_s"])
    result = {"env": args.env, "encoder": args.encoder, "demos": args.demos, "episodes": args.episodes,
              "eval_views": args.eval_views, "cells": len(rows[0]), "repeats": args.repeats, "arms": summary,
              "speedup_cells": round(ratio, 3), "identical_rows": True, "provenance": provenance()}  # fmt: skip
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        write_atomic(args.out, text)


if __name__ == "__main__":
    main()

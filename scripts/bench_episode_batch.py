"""Closed-loop episodes one at a time against EPISODE_BATCH side by side, in one run.

    python scripts/bench_episode_batch.py --encoder vipila --episodes 20 --json docs/evidence/bench-episode-batch.json

Runs the same evaluation episodes (seeds of run seed 0) with one env and with ``--batch`` envs in
lockstep, both with the same untrained encoder and an untrained BC policy (its actions are arbitrary, so
most episodes run to the horizon: the cost of a failing cell), alternating the two settings ``--repeats``
times, and prints the wall time of each with mvbench's stage split (render, physics, encode, act).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import torch

import mvbench  # noqa: F401 - registers the envs
from mvbench import timing
from mvbench.encoders.registry import build_encoder
from mvbench.evaluation.closed_loop import EPISODE_BATCH, eval_seeds, make_eval_env, parse_view_set, run_episodes
from mvbench.evaluation.features import encode_frames
from mvbench.evaluation.policies.bc import BCPolicy
from mvbench.evaluation.results import git_sha


def run(env_id: str, encoder_id: str, view: str, episodes: int, batch: int) -> dict:
    vs = parse_view_set(view)
    encoder = build_encoder(encoder_id)
    envs = [make_eval_env(env_id, vs, "none") for _ in range(batch)]
    obs, info = envs[0].reset(seed=0)
    dim = encode_frames(encoder, {v: obs["pixels"][v][None] for v in vs.views}, info["privileged_state"][None]).shape[1]
    torch.manual_seed(0)
    policy = BCPolicy(dim, obs["state"].shape[0], envs[0].action_space.shape[0])
    timing.reset()
    t0 = time.perf_counter()
    out = run_episodes(envs, vs, encoder, policy, eval_seeds(0, episodes))
    wall = time.perf_counter() - t0
    snap = timing.snapshot()
    for env in envs:
        env.close()
    return {"batch": batch, "wall_s": round(wall, 2), "steps": int(sum(o["length"] for o in out)),
            "stages_s": {k: round(v["s"], 2) for k, v in snap.items()}}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="MultiView-ButtonPress-v0")
    ap.add_argument("--encoder", default="vipila")
    ap.add_argument("--view", default="front")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--batch", type=int, default=EPISODE_BATCH)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    runs = []
    for _ in range(args.repeats):
        for batch in (1, args.batch):
            runs.append(run(args.env, args.encoder, args.view, args.episodes, batch))
            print(runs[-1], flush=True)
    one = np.median([r["wall_s"] for r in runs if r["batch"] == 1])
    many = np.median([r["wall_s"] for r in runs if r["batch"] == args.batch])
    print(f"{args.episodes} episodes of {args.encoder} on {args.env}: {one:.1f} s one at a time, {many:.1f} s "
          f"{args.batch} side by side: {one / many:.2f}x")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": "python scripts/bench_episode_batch.py " + " ".join(
                f"--{k} {v}" for k, v in vars(args).items() if k != "json" and v is not None),
                "git_sha": git_sha(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "cpus": os.cpu_count(),
                "machine": platform.machine(), "loadavg": os.getloadavg(), "runs": runs,
                "median_wall_s": {"1": one, str(args.batch): many}, "ratio": round(one / many, 3)}, f, indent=2)  # fmt: skip


if __name__ == "__main__":
    main()

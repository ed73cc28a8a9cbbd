"""Closed-loop episodes one at a time, side by side, and side by side on threads, in one run.

    python scripts/bench_episode_batch.py --encoder vipila --episodes 20 --json docs/evidence/bench-episode-batch.json
    python scripts/bench_episode_batch.py --settings 10x1,10x2,10x1/lp0,10x2/lp0 --json docs/evidence/bench-episode-threads.json

Runs the same evaluation episodes (seeds of run seed 0) in each setting ``BxT`` of ``--settings``: B envs
in lockstep stepped on T threads (``1x1``: one env; ``10x1``: EPISODE_BATCH envs on the calling thread;
``10x2``: the same on two :class:`~mvbench.evaluation.env_threads.EnvThreads` workers), all with the same
untrained encoder and an untrained BC policy (its actions are arbitrary, so most episodes run to the
horizon: the cost of a failing cell), alternating the settings ``--repeats`` times, each run in a process
of its own (``/lp0``: with ``LP_NUM_THREADS=0``, llvmpipe drawing on the rendering thread, as mvbench's
commands set it; without, the driver's default), and prints the wall time of each with mvbench's stage split (render, physics, encode, act; a stage timed on several threads
adds up their time). The first setting is the baseline of the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np
import torch

import mvbench  # noqa: F401 - registers the envs
from mvbench import timing
from mvbench.encoders.registry import build_encoder
from mvbench.evaluation.closed_loop import EPISODE_BATCH, eval_seeds, make_eval_env, parse_view_set, run_episodes
from mvbench.evaluation.env_threads import EnvThreads
from mvbench.evaluation.features import encode_frames
from mvbench.evaluation.policies.bc import BCPolicy
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info


def run(env_id: str, encoder_id: str, view: str, episodes: int, batch: int, threads: int) -> dict:
    vs = parse_view_set(view)
    encoder = build_encoder(encoder_id)
    t0 = time.perf_counter()  # the envs are made inside the timed run, as a cell makes them
    group = EnvThreads(lambda: make_eval_env(env_id, vs, "none"), batch, threads)  # 1: on this thread
    obs, info = group.call(lambda env, seed: env.reset(seed=seed), [(0, 0)])[0]
    dim = encode_frames(encoder, {v: obs["pixels"][v][None] for v in vs.views}, info["privileged_state"][None]).shape[1]
    torch.manual_seed(0)
    policy = BCPolicy(dim, obs["state"].shape[0], group.envs[0].action_space.shape[0])
    timing.reset()
    out = run_episodes(group, vs, encoder, policy, eval_seeds(0, episodes))
    snap = timing.snapshot()
    group.close()
    wall = time.perf_counter() - t0
    return {"batch": batch, "threads": threads, "wall_s": round(wall, 2), "steps": int(sum(o["length"] for o in out)),
            "successes": int(sum(o["success"] for o in out)), "stages_s": {k: round(v["s"], 2) for k, v in snap.items()}}  # fmt: skip


def _in_process(args, setting: str) -> dict:
    """One run of ``setting`` (``BxT`` or ``BxT/lp0``) in a fresh process: llvmpipe reads LP_NUM_THREADS once."""
    shape, _, lp = setting.partition("/")
    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    if lp:
        if lp != "lp0":
            raise SystemExit(f"bad setting {setting!r}: BxT or BxT/lp0")
        env["LP_NUM_THREADS"] = "0"
    cmd = [sys.executable, __file__, "--one", shape, "--env", args.env, "--encoder", args.encoder, "--view", args.view,
           "--episodes", str(args.episodes)]  # fmt: skip
    res = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return {"setting": setting, **json.loads(res.stdout.strip().splitlines()[-1])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="MultiView-ButtonPress-v0")
    ap.add_argument("--encoder", default="vipila")
    ap.add_argument("--view", default="front")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--settings", default=f"1x1,{EPISODE_BATCH}x1",
                    help="comma-separated BxT (B envs side by side on T threads) or BxT/lp0 (the same with "
                    "LP_NUM_THREADS=0); the first is the baseline")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--json", default=None)
    ap.add_argument("--one", help=argparse.SUPPRESS)  # internal: one run of BxT in this process, as JSON
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.one:
        batch, threads = (int(x) for x in args.one.split("x"))
        print(json.dumps(run(args.env, args.encoder, args.view, args.episodes, batch, threads)))
        return
    settings = args.settings.split(",")
    runs = []
    for _ in range(args.repeats):
        for setting in settings:
            runs.append(_in_process(args, setting))
            print(runs[-1], flush=True)
    median = {s: float(np.median([r["wall_s"] for r in runs if r["setting"] == s])) for s in settings}
    ratios = {k: round(median[settings[0]] / v, 3) for k, v in median.items()}
    print(f"{args.episodes} episodes of {args.encoder} on {args.env}, median wall s: {median}; "
          f"speed-up over {settings[0]}: {ratios}")  # fmt: skip
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"command": "python scripts/bench_episode_batch.py " + " ".join(
                f"--{k} {v}" for k, v in vars(args).items() if k not in ("json", "one") and v is not None),
                "git_sha": git_sha(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "cpus": os.cpu_count(),
                "machine": platform.machine(), "host": host_info(), "loadavg": os.getloadavg(), "runs": runs,
                "median_wall_s": median, "ratio_over_first": ratios}, f, indent=2)  # fmt: skip


if __name__ == "__main__":
    main()

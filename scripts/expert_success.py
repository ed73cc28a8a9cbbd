"""Measure scripted-expert success per env and jitter preset.

    python scripts/expert_success.py --episodes 50 --out docs/evidence/expert_success.csv

The experts read the privileged state, so cameras only cost time here: two views are rendered
(front and wrist) to keep the run short; the jitter preset is still sampled every episode.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time

import gymnasium as gym
import numpy as np

import mvbench  # noqa: F401 - registers the envs
from mvbench.envs.registry import TASKS
from mvbench.envs.spec import expert_for
from mvbench.sim.jitter import TRAIN_PRESETS


def run(env_id: str, jitter: str, episodes: int, views: list[str]) -> tuple[float, float]:
    env = gym.make(env_id, views=views, jitter=jitter)
    successes, lengths = [], []
    for ep in range(episodes):
        obs, info = env.reset(seed=ep)
        expert, done, t = expert_for(env), False, 0  # an expert is made for one episode
        while not done:
            obs, _, term, trunc, info = env.step(expert(obs, info))
            done, t = term or trunc, t + 1
        successes.append(info["success"])
        lengths.append(t)
    env.close()
    return float(np.mean(successes)), float(np.mean(lengths))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", default=",".join(TASKS))
    p.add_argument("--jitters", default=",".join(TRAIN_PRESETS))
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--views", default="front,wrist")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    rows = []
    for env_id in args.envs.split(","):
        for jitter in args.jitters.split(","):
            t0 = time.time()
            rate, length = run(env_id, jitter, args.episodes, args.views.split(","))
            rows.append({"env": env_id, "jitter": jitter, "episodes": args.episodes, "success": rate,
                         "mean_length": round(length, 1), "seconds": round(time.time() - t0, 1)})
            print(rows[-1], flush=True)
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0 if all(r["success"] >= 0.9 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

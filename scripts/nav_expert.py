"""Measure the navigation expert: success, collisions and the social metrics over seeded episodes.

    python scripts/nav_expert.py --episodes 100 --out docs/evidence/expert-socialnav

writes ``OUT.csv`` (one row per setting: layout, people, success, collision, timeout, SPL, personal space,
minimum distance to people, time to goal, steps/s) and ``OUT.json`` (every episode). The default setting
(``open``, 6 people) is the one docs/experts.md holds to >= 90% success; the others show how it degrades.
Episode seeds are 0..N-1; the expert reads the privileged state, so only the small top view is rendered.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time

import gymnasium as gym
import numpy as np

import mvbench  # noqa: F401 - registers the envs
from mvbench.envs.spec import expert_for
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info

ENV = "MultiView-SocialNav-v0"
SETTINGS = [("open", 6), ("open", 3), ("open", 10), ("corridor", 6), ("rooms", 6)]


def run(layout: str, people: int, episodes: int) -> tuple[dict, list[dict]]:
    env = gym.make(ENV, views=["top"], width=32, height=32, layout=layout, people=people)
    out, steps, t0 = [], 0, time.perf_counter()
    for seed in range(episodes):
        obs, info = env.reset(seed=seed)
        expert, done = expert_for(env), False  # an expert is made for one episode
        while not done:
            obs, _, term, trunc, info = env.step(expert(obs, info))
            done, steps = term or trunc, steps + 1
        out.append({"seed": seed, **info["navigation"]})
    wall = time.perf_counter() - t0
    env.close()

    def mean(key):
        vals = [e[key] for e in out if e[key] is not None]
        return round(float(np.mean(vals)), 4) if vals else None

    row = {"layout": layout, "people": people, "episodes": episodes, "success": mean("success"),
           "collision": mean("collision"), "timeout": mean("timeout"), "spl": mean("spl"),
           "personal_space": mean("personal_space"), "min_person_distance": mean("min_person_distance"),
           "time_to_goal": mean("time_to_goal"), "steps_per_s": round(steps / wall, 1), "seconds": round(wall, 1)}  # fmt: skip
    return row, out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--settings", default=",".join(f"{lay}:{n}" for lay, n in SETTINGS),
                   help="layout:people pairs, comma-separated")  # fmt: skip
    p.add_argument("--out", default=None, help="write OUT.csv and OUT.json")
    args = p.parse_args(argv)
    rows, episodes = [], {}
    for item in args.settings.split(","):
        layout, _, people = item.partition(":")
        row, eps = run(layout, int(people), args.episodes)
        rows.append(row)
        episodes[item] = eps
        print(row, flush=True)
    if args.out:
        with open(f"{args.out}.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        with open(f"{args.out}.json", "w") as f:
            json.dump({"env": ENV, "git_sha": git_sha(), "host": host_info(), "settings": rows, "episodes": episodes}, f, indent=1)
    default = next((r for r in rows if (r["layout"], r["people"]) == ("open", 6)), None)
    return 0 if default is None or default["success"] >= 0.9 else 1


if __name__ == "__main__":
    sys.exit(main())

"""Env steps/s during PPO on frozen features, with 1, 2 and 4 vector envs, measured side by side.

    python scripts/bench_ppo_envs.py --env MultiView-FetchReach-v0 --encoder random-cnn --steps 2048 \\
        --json docs/evidence/bench-ppo-envs.json

Each setting trains ``PPO("MlpPolicy")`` for ``--steps`` env steps (rollouts and updates both count, as a
user's run pays both) on ``FrozenFeatures(env, encoder)`` with one view rendered at 64x64: one env in
process (``DummyVecEnv``), more in SB3's ``SubprocVecEnv`` (one process each, ``forkserver``). The rollout
length is 512 / n steps per env so every setting updates on the same 512-step batches. Torch uses one
thread per process.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import torch

from mvbench.host import host_info


def _make(env_id: str, encoder_id: str):
    def make():
        import mvbench  # noqa: F401  (registers the ids in a worker process)
        from mvbench.envs.registry import get_task
        from mvbench.evaluation.frozen import load_frozen
        from mvbench.wrappers import FrozenFeatures

        torch.set_num_threads(1)
        enc = load_frozen(encoder_id, task=get_task(env_id))
        return FrozenFeatures(gym.make(env_id, views=["front"], render_threads=1), enc)

    return make


def run(env_id: str, encoder_id: str, n: int, steps: int) -> dict:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [_make(env_id, encoder_id)] * n
    venv = DummyVecEnv(fns) if n == 1 else SubprocVecEnv(fns)
    try:
        model = PPO("MlpPolicy", venv, n_steps=512 // n, batch_size=64, n_epochs=4, seed=0, device="cpu", verbose=0)
        model.learn(512)  # warm-up: worker start, first renders, first update
        t0 = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        wall = time.perf_counter() - t0
    finally:
        venv.close()
    return {"n_envs": n, "steps": steps, "wall_s": wall, "steps_per_s": steps / wall}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="MultiView-FetchReach-v0")
    p.add_argument("--encoder", default="random-cnn")
    p.add_argument("--steps", type=int, default=2048)
    p.add_argument("--envs", default="1,2,4")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    rows = [run(args.env, args.encoder, int(n), args.steps) for n in args.envs.split(",")]
    for r in rows:
        print(f"{r['n_envs']} env(s): {r['steps_per_s']:.1f} env steps/s ({r['steps']} steps in {r['wall_s']:.1f} s)")
    if args.json:
        import os

        doc = {"env": args.env, "encoder": args.encoder, "views": "front", "resolution": "64x64",
               "cpu_count": os.cpu_count(), "host": host_info(), "rows": rows}  # fmt: skip
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

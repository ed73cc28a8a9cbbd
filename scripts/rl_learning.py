"""Does an SB3 protocol learn? One cell set of ``mvbench evaluate --protocol ppo|sac``, its learning curve
against env steps, the wall time, and a uniform-random policy on the same evaluation episodes.

    python scripts/rl_learning.py --env MultiView-FetchReach-v0 --encoder state --protocol sac --budget 20000 \\
        --out runs/rl --json docs/evidence/rl-fetchreach-state-sac.json --plot docs/evidence/rl-fetchreach-state-sac.png

Resumable (the harness's cells and saved runs). One policy seed of one encoder draw: one draw.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from mvbench.evaluation.closed_loop import eval_seeds, make_eval_env, parse_view_set
from mvbench.evaluation.evaluate import EvalConfig, evaluate
from mvbench.train.quick import default_checkpoint, needs_checkpoint

KEEP = ("encoder", "env", "protocol", "train_views", "eval_view", "shift_deg", "n", "successes", "success", "ci_low",
        "ci_high", "budget", "env_steps", "pretrain_seed", "git_sha", "cpu_model", "cpu_capability", "wall_s")  # fmt: skip


def random_success(env_id: str, episodes: int, seed: int = 0) -> float:
    """Success of uniform-random actions on the harness's evaluation episodes of policy seed ``seed``."""
    env = make_eval_env(env_id, parse_view_set("front"), "none")
    rng = np.random.default_rng(seed)
    wins = 0
    for s in eval_seeds(seed, episodes):
        _, info = env.reset(seed=s)
        ok, done = bool(info["success"]), False
        while not done:
            _, _, term, trunc, info = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
            ok, done = ok or bool(info["success"]), term or trunc
        wins += ok
    env.close()
    return wins / episodes


def binned(curve: list[dict], width: int) -> list[dict]:
    """Training episodes grouped by the env-step bin they ended in: mean success and return per bin."""
    bins: dict[int, list[dict]] = {}
    for c in curve:
        bins.setdefault((c["env_steps"] - 1) // width, []).append(c)
    return [{"env_steps": (b + 1) * width, "episodes": len(cs), "success": float(np.mean([c["success"] for c in cs])),
             "return": float(np.mean([c["return"] for c in cs]))} for b, cs in sorted(bins.items())]  # fmt: skip


def plot(path: str, title: str, bins: list[dict], rows: list[dict], random: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.plot([b["env_steps"] for b in bins], [b["success"] for b in bins], "o-", ms=3, label="training episodes")
    ax.axhline(random, color="grey", ls=":", label=f"uniform random ({random:.2f})")
    for r, m in zip(rows, "s^vDP", strict=False):
        ax.errorbar([r["budget"]], [r["success"]], yerr=[[r["success"] - r["ci_low"]], [r["ci_high"] - r["success"]]],
                    fmt=m, capsize=3, label=f"eval {r['eval_view']} ({r['shift_deg']:.0f}°)")  # fmt: skip
    ax.set(xlabel="env steps", ylabel="success", ylim=(-0.03, 1.03), title=title)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="MultiView-FetchReach-v0")
    p.add_argument("--encoder", default="state")
    p.add_argument("--checkpoint", default=None)
    p.add_argument("--protocol", default="sac", choices=("ppo", "sac"))
    p.add_argument("--budget", type=int, default=20_000, help="env steps")
    p.add_argument("--eval-views", default="front,front@+30")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--bin", type=int, default=1000, help="env steps per point of the curve")
    p.add_argument("--out", required=True)
    p.add_argument("--json", default=None)
    p.add_argument("--plot", default=None)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    checkpoint = args.checkpoint
    if checkpoint is None and needs_checkpoint(args.encoder):  # the default checkpoint (pretraining seed 0), cached
        checkpoint = str(default_checkpoint(args.encoder, args.env))
    cfg = EvalConfig(encoder=args.encoder, checkpoint=checkpoint, env=args.env, protocol=args.protocol,
                     budget=args.budget, eval_views=args.eval_views, episodes=args.episodes, out=args.out)  # fmt: skip
    rows = evaluate(cfg)
    wall = time.perf_counter() - t0
    rnd = random_success(args.env, args.episodes)
    meta = sorted(Path(args.out, "policies").glob("*.json"))
    fit_s = [json.loads(m.read_text()).get("fit_s") for m in meta]
    bins = binned(rows[0]["learning_curve"], args.bin)
    for r in rows:
        print(f"{r['encoder']} [{r['protocol']}, {r['budget']} env steps] {r['eval_view']}: {r['success']:.2f} "
              f"[{r['ci_low']:.2f}, {r['ci_high']:.2f}]")  # fmt: skip
    print(f"uniform random at front: {rnd:.2f}; wall {wall:.0f} s (policy fits: {fit_s})")
    doc = {"env": args.env, "encoder": args.encoder, "protocol": args.protocol, "budget": args.budget,
           "rows": [{k: r.get(k) for k in KEEP} for r in rows], "random_success": rnd, "wall_s_this_run": wall,
           "fit_s": fit_s, "curve": bins, "note": "one policy seed of one encoder draw; wall_s_this_run is 0-ish "
           "when the cells were already computed (fit_s is the training time recorded with the policy)"}  # fmt: skip
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    if args.plot:
        plot(args.plot, f"{args.encoder} · {args.protocol} · {args.env.removeprefix('MultiView-')}", bins, rows, rnd)
    return 0


if __name__ == "__main__":
    sys.exit(main())

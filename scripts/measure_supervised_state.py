"""The positive control's cross-view check: pretrain ``supervised-state``'s default checkpoint, then the
held-out R² of the privileged state from ``front``, ``front`` turned +30° and ``left`` (and ``wrist``,
a view it never saw), against ``random-cnn`` on the same frames::

    MUJOCO_GL=egl python scripts/measure_supervised_state.py --env MultiView-PickPlace-v0 \\
        --out docs/evidence/supervised-state-probe.json
    # the multi-task checkpoint (one network, a head slot per task) of v2's five tasks, read on one of them
    MUJOCO_GL=egl python scripts/measure_supervised_state.py --env MultiView-PickPlace-v0 \\
        --pretrain-envs MultiView-PickPlace-v0,MultiView-Push-v1,MultiView-LiftWide-v0,MultiView-FetchReach-v0,MultiView-FetchPush-v0 \\
        --seed 100 --out docs/evidence/supervised-state-probe-multitask.json   # seed 100: none of v2's checkpoints

The frames, split and ridge probe are ``mvbench probe``'s (:mod:`mvbench.diagnostics.probe`, its cached
probe episodes, none of them a demo); ``front@+30`` is each probe episode re-rendered from its stored
states with the front camera turned by a fixed +30° of azimuth (as ``make_eval_env`` builds ``front@+30``).
Two R² per view: ``probe`` (ridge fit on ``front`` features of the train episodes, tested on each view's
features of the held-out episodes; ``probe[v][v]`` fits on v itself) and ``head`` (the encoder's own
regression head, no fitting). Both are over the dimensions that vary, weighted by their variance
(Meta-World's gripper opening and its previous-frame copy hold most of it); ``head_per_dim`` has each
dimension's own R².
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch

from mvbench.data.collect import rerender_episode
from mvbench.data.demo_sets import demo_set
from mvbench.diagnostics import probe as P
from mvbench.encoders.base import to_unit_float
from mvbench.encoders.weights import read_config
from mvbench.evaluation.frozen import load_frozen
from mvbench.evaluation.results import provenance
from mvbench.sim.cameras import ViewOffset
from mvbench.storage import write_atomic
from mvbench.train.quick import default_checkpoint, pretrain_data

TURNED = "front@+30"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="MultiView-PickPlace-v0")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--frames", type=int, default=400)
    p.add_argument("--out", default=None)
    p.add_argument("--checkpoint", default=None,
                   help="a supervised-state checkpoint (default: pretrain the default one)")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="the default checkpoint's pretraining seed (default 0)")
    p.add_argument("--pretrain-envs", default=None,
                   help="comma-separated envs whose default demos the default checkpoint pretrains on (multi-task: "
                        "one head slot each; default: --env alone)")  # fmt: skip
    args = p.parse_args(argv)
    timings = {}
    envs = args.pretrain_envs.split(",") if args.pretrain_envs else [args.env]
    if args.env not in envs:
        raise SystemExit(f"--env {args.env} is not among --pretrain-envs {','.join(envs)}")

    demos, views, jitter = pretrain_data("supervised-state", args.env)
    ckpt = args.checkpoint
    if ckpt is None:
        t = time.perf_counter()
        for env_id in envs:
            demo_set(env_id, demos, views, jitter, progress=False)
        timings["demos_s"] = round(time.perf_counter() - t, 1)
        t = time.perf_counter()
        ckpt = default_checkpoint("supervised-state", envs if len(envs) > 1 else args.env, progress=False,
                                  seed=args.seed)  # fmt: skip
        timings["pretrain_s"] = round(time.perf_counter() - t, 1)
    trained_on = read_config(ckpt)["training"].get("envs") or [args.env]
    task = trained_on.index(args.env) if args.env in trained_on else 0  # its head slot

    probed = ["front", "left", "wrist"]
    cfg = P.ProbeConfig(encoder="supervised-state", checkpoint=str(ckpt), env=args.env, views=probed,
                        episodes=args.episodes, frames=args.frames)  # fmt: skip
    t = time.perf_counter()
    episodes = P._collect(cfg, probed, 64, progress=False)
    env = gym.make(args.env, views=["front"], width=64, height=64, quality="fast")
    for ep in episodes:
        same = rerender_episode(env, ep, offsets={"front": ViewOffset()})
        assert np.array_equal(same.images["front"], ep.images["front"]), "re-rendering does not reproduce the frames"
        ep.images[TURNED] = rerender_episode(env, ep, offsets={"front": ViewOffset(azimuth=30.0)}).images["front"]
    env.close()
    timings["probe_episodes_s"] = round(time.perf_counter() - t, 1)

    # the probe's frames and split (run_probe's draws, in its order)
    rng = np.random.default_rng(cfg.seed)
    test_eps, _ = P._split(len(episodes), rng)
    pool = np.concatenate(
        [np.stack([np.full(len(ep), e), np.arange(len(ep))], axis=1) for e, ep in enumerate(episodes)]
    )
    idx = pool[np.sort(rng.choice(len(pool), size=min(cfg.frames, len(pool)), replace=False))]
    is_test = np.isin(idx[:, 0], test_eps)
    y_all = np.stack([episodes[e].privileged[t] for e, t in idx])
    dims = np.flatnonzero(y_all.std(axis=0) > 1e-9)
    views_all = ["front", TURNED, "left", "wrist"]

    result = {"env": args.env, "checkpoint": str(ckpt), "pretrain_envs": trained_on, "seed": args.seed,
              "pretrain_data": {"demos": demos, "views": views, "jitter": jitter},
              "n_frames": len(idx), "n_test_frames": int(is_test.sum()), "target_dims": dims.tolist(),
              "provenance": provenance(), "timings": timings, "encoders": {}}  # fmt: skip
    for name, checkpoint in (("supervised-state", str(ckpt)), ("random-cnn", None)):
        enc = load_frozen(name, checkpoint, views=views_all)
        feats, _ = P._encode(enc, episodes, idx, views_all, progress=False)
        with P._one_blas_thread():
            probe = P.linear_probe(feats, y_all[:, dims], idx[:, 0], ~is_test, is_test)
        row = {"probe_from_front": probe["r2"]["front"], "probe_in_view": {v: probe["r2"][v][v] for v in views_all}}
        if hasattr(enc, "predict_state"):
            head, per_dim = {}, {}
            y = y_all[is_test][:, dims]
            ss_tot = ((y - y.mean(axis=0)) ** 2).sum(axis=0)
            for v in views_all:
                rows = idx[is_test]
                x = to_unit_float(torch.as_tensor(np.stack([episodes[e].images[v][t] for e, t in rows])))
                with torch.no_grad():
                    pred = enc.predict_state(x, task).numpy().astype(np.float64)[:, dims]
                head[v] = P.r2_score(y, pred)
                per_dim[v] = (1 - ((y - pred) ** 2).sum(axis=0) / np.maximum(ss_tot, 1e-300)).round(3).tolist()
            row["head"] = head
            # each target dimension's own R² and its share of the held-out variance (the weight it has above)
            row["head_per_dim"] = {"dims": dims.tolist(), "variance_share": (ss_tot / ss_tot.sum()).round(4).tolist(),
                                   "r2": per_dim}  # fmt: skip
        result["encoders"][name] = row
    result["wall_s"] = round(sum(timings.values()), 1)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        write_atomic(args.out, text)


if __name__ == "__main__":
    main()

"""Measure the fast preset's fidelity to the full-mesh reference on every env and view.

    python scripts/render_fidelity.py --out docs/evidence/fidelity.csv
    python scripts/render_fidelity.py --envs MultiView-PickPlace-v0 --mesh-fraction 0.2   # explore a budget
    python scripts/render_fidelity.py --envs MultiView-Lift-v0 --reflection on             # or reflections

Writes one row per (env, view): worst and mean MAD (/255) and fraction of pixels within 16/255
over the sampled states, plus renders/s of fast and reference measured interleaved in one run.
Exits 1 if any row fails (MAD <= 2/255 and >= 99% within 16/255 on every frame).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import sys

import mvbench  # noqa: F401
from mvbench.diagnostics.fidelity import REFERENCE, REFERENCE_MSAA, measure
from mvbench.envs.registry import TASKS
from mvbench.envs.spec import resolve
from mvbench.sim import render


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--envs", default=",".join(TASKS))
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--every", type=int, default=10, help="compare every k-th step of each expert rollout")
    p.add_argument("--jitter", default="small")
    p.add_argument("--mesh-fraction", type=float, default=None, help="try another triangle budget for 'fast'")
    p.add_argument("--reflection", choices=["on", "off"], default=None, help="try 'fast' with or without reflections")
    p.add_argument("--quality", default="fast", help="preset to test (default fast)")
    p.add_argument("--reference", default="no-msaa", choices=["no-msaa", "msaa"],
                   help="full meshes without shadows, with 1 sample (default) or the backend's 4x MSAA")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    changes = {} if args.mesh_fraction is None else {"mesh_fraction": args.mesh_fraction}
    if args.reflection is not None:
        changes["reflection"] = args.reflection == "on"
    if changes:  # for every env explored, over any change its backend makes
        render.QUALITIES["fast"] = dataclasses.replace(render.QUALITIES["fast"], **changes)
        for env_id in args.envs.split(","):
            cls = resolve(TASKS[env_id].entry_point)
            cls.FAST_QUALITY = {**cls.FAST_QUALITY, **changes}
    rows, ok = [], True
    print(f"{'env':26s} {'view':6s} {'frames':>6s} {'MAD worst':>9s} {'within16 worst':>14s} "
          f"{'fast r/s':>8s} {'ref r/s':>8s}  result")  # fmt: skip
    for env_id in args.envs.split(","):
        ref = REFERENCE if args.reference == "no-msaa" else REFERENCE_MSAA
        fid, speed = measure(env_id, episodes=args.episodes, every=args.every, jitter=args.jitter,
                             quality=args.quality, reference=ref)  # fmt: skip
        quality = render.get_quality(args.quality)
        if args.quality == "fast":  # with the backend's own changes, where it makes some
            quality = dataclasses.replace(quality, **resolve(TASKS[env_id].entry_point).FAST_QUALITY)
        for r in fid:
            ok &= r.passed
            rows.append({**dataclasses.asdict(r), **speed, "jitter": args.jitter, "passed": r.passed,
                         "mesh_fraction": quality.mesh_fraction,
                         "reflection": quality.reflection})  # fmt: skip
            print(f"{r.env:26s} {r.view:6s} {r.frames:6d} {r.mad_worst:9.3f} {r.within16_worst:14.4f} "
                  f"{speed['fast_renders_per_s']:8.1f} {speed['reference_renders_per_s']:8.1f}  "
                  f"{'pass' if r.passed else 'FAIL'}", flush=True)  # fmt: skip
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

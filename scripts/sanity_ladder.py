"""The sanity ladder (mvbench/diagnostics/ladder.py) on any env, with the quick preset's protocol.

    python scripts/sanity_ladder.py --env MultiView-Lift-v0 --out runs/ladder-lift --json docs/evidence/ladder-lift.json

Prints each encoder's cells and whether each rung holds; exits 1 if one fails. Resumable: finished cells
are kept under --out. One policy seed and one demo set: one draw.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mvbench.diagnostics.ladder import run_ladder

KEEP = ("encoder", "env", "train_views", "eval_view", "shift_deg", "n", "successes", "success", "ci_low", "ci_high",
        "git_sha", "cpu_model", "cpu_capability", "wall_s")  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--demos", type=int, default=50, help="expert demos the policies are cloned from (default: 50)")
    p.add_argument("--json", default=None, help="also write the rows and the rungs here")
    args = p.parse_args(argv)
    rows, result = run_ladder(args.env, args.out, demos=args.demos)
    for enc, rs in rows.items():
        print(enc, " ".join(f"{r['eval_view']}={r['success']:.2f}" for r in rs))
    for rung, ok in result.items():
        print(f"{'pass' if ok else 'FAIL'}  {rung}")
    if args.json:
        table = {enc: [{k: r.get(k) for k in KEEP} for r in rs] for enc, rs in rows.items()}
        doc = {"env": args.env, "demos": args.demos, "rungs": result, "rows": table}
        Path(args.json).write_text(json.dumps(doc, indent=1) + "\n")
    return 0 if all(result.values()) else 1


if __name__ == "__main__":
    sys.exit(main())

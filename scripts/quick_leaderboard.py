"""Run the quick preset for several encoders and publish the cross-view tables in leaderboard/.

    python scripts/quick_leaderboard.py --encoders state,pixels,random-cnn,vipila --out runs/quick
    # then: mvbench leaderboard runs/quick --out leaderboard --name quick

Each encoder is exactly ``mvbench evaluate --encoder ID --out OUT`` (pretrainable encoders get their
cached default checkpoint, as on the command line). Resumable: finished cells are skipped.
"""

from __future__ import annotations

import argparse
import time

from mvbench.cli import _checkpoint
from mvbench.evaluation.evaluate import EvalConfig, evaluate
from mvbench.evaluation.results import read_rows
from mvbench.reports.leaderboard import format_table, write_leaderboard


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--encoders", default="state,pixels,random-cnn,vipila")
    ap.add_argument("--out", default="runs/quick")
    ap.add_argument("--leaderboard", default="leaderboard")
    ap.add_argument("--name", default="quick")
    args = ap.parse_args()
    for enc in args.encoders.split(","):
        t0 = time.perf_counter()
        cfg = EvalConfig(encoder=enc, out=args.out)
        cfg.checkpoint = _checkpoint(enc, None, cfg.env, cfg.width, cfg.quality)
        rows = evaluate(cfg)
        print(f"{enc}: {len(rows)} cells in {time.perf_counter() - t0:.0f} s")
    rows = read_rows([args.out])
    print(format_table(rows))
    for path in write_leaderboard([args.out], args.leaderboard, name=args.name):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()

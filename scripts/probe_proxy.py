"""Does ``mvbench probe`` predict the closed-loop table? (issue "Each paper's headline claim", point 2)

    python scripts/probe_proxy.py runs/v2 --probes docs/evidence/probe-proxy --json docs/evidence/probe-proxy.json \
        --md docs/evidence/probe-proxy.md

For every run of the sweep in ``runs/v2`` (an image encoder's checkpoint on one task; mvbench.reports.proxy), runs
``mvbench probe`` on that task from ``front`` and ``left`` with the run's checkpoint (kept per run under
``--probes``: a re-run probes only what is missing), then writes Spearman's rho between each probe metric and the
run's off-view success (at ``left``, and the mean over every off-view cell), with bootstrap intervals. Runs of an
encoder built without a checkpoint from a seed (random-cnn's init seeds) are probed at that initialisation
(``--init-seed``), so each is its own run, as in the table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mvbench.diagnostics.probe import ProbeConfig, run_probe
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info
from mvbench.reports.leaderboard import load_rows
from mvbench.reports.proxy import METRICS, predicts, probe_metrics, run_table, spearman_interval
from mvbench.storage import stable_hash, write_atomic


def probe_run(run: dict, probes: Path, episodes: int, frames: int) -> dict:
    # an encoder built without a checkpoint from a seed (random-cnn) is probed at the run's initialisation
    seed = run["pretrain_seed"]
    init_seed = int(seed) if run["checkpoint"] is None and seed is not None else None
    path = probes / f"{run['encoder']}-{run['env']}-{stable_hash([run['weights_hash'], episodes, frames], 12)}.json"
    if not path.exists():
        run_probe(ProbeConfig(encoder=run["encoder"], checkpoint=run["checkpoint"], env=run["env"],
                              views=["front", "left"], episodes=episodes, frames=frames, init_seed=init_seed,
                              out=str(path)), progress=False)  # fmt: skip
    result = json.loads(path.read_text())
    if result["weights_hash"] != run["weights_hash"]:
        raise SystemExit(f"the probe of {run['encoder']} on {run['env']} loaded weights {result['weights_hash']}, "
                         f"not the run's {run['weights_hash']}")  # fmt: skip
    return probe_metrics(result)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="a sweep's out (or its kept cells archive)")
    ap.add_argument("--probes", required=True, help="directory of the per-run probe results (kept)")
    ap.add_argument("--json", required=True)
    ap.add_argument("--md", required=True)
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--frames", type=int, default=400)
    args = ap.parse_args()
    runs = run_table(load_rows([args.runs]).to_dict("records"))
    probed = [{**run, **probe_run(run, Path(args.probes), args.episodes, args.frames)} for run in runs]
    table = []
    for target in ("at_off_view", "off_view_mean"):
        for metric in METRICS:
            pairs = [(r[metric], r[target]) for r in probed if r[target] is not None]
            rho, lo, hi = spearman_interval([p[0] for p in pairs], [p[1] for p in pairs])
            table.append({"metric": metric, "target": target, "runs": len(pairs), "rho": rho, "low": lo, "high": hi,
                          "predicts": predicts(rho, lo)})  # fmt: skip
    result = {"source": args.runs, "git_sha": git_sha(), "host": host_info(), "runs": probed, "table": table}
    write_atomic(Path(args.json), json.dumps(result, indent=2, default=str))
    lines = ["# Does the probe predict the table?", "",
             f"Written by `python scripts/probe_proxy.py` at {result['git_sha'][:12]} from `{args.runs}`: {len(probed)} "
             f"runs probed from `front` and `left`; do not edit by hand.", "",
             "| probe metric (front <-> left) | closed-loop target | runs | Spearman rho [95% bootstrap] | predicts |",
             "|---|---|---:|---|---|"]  # fmt: skip
    for t in table:
        lines.append(f"| {t['metric']} | {t['target']} | {t['runs']} | {t['rho']:.2f} [{t['low']:.2f}, {t['high']:.2f}] | "
                     f"{'yes' if t['predicts'] else 'no'} |")  # fmt: skip
    write_atomic(Path(args.md), "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()

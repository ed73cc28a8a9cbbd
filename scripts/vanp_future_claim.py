"""VANP's offline metric as claim rows: the future-position error of frozen VANP, ImageNet and random-cnn features.

    python scripts/vanp_future_claim.py --probes docs/evidence/claims/vanp-future \
        --json docs/evidence/claims/vanp-future.json

Run i (0-4) probes, with ``mvbench probe`` on MultiView-SocialNav-v0 from the ``ego`` view:

* ``vanp`` pretrained with seed i: the cached default checkpoint that ``mvbench sweep
  leaderboard/sweeps/claims-vanp.yaml`` evaluates (:func:`mvbench.train.quick.default_checkpoint`; pretrained here
  when missing);
* ``random-cnn`` at init seed i (``--init-seed``), as a table's run i of it;
* ``imagenet-effnet-lite0``, whose weights are fixed: its runs differ only in their data.

Every encoder of run i is probed on the same held-out expert episodes: ``EPISODES`` of them from probe seed
``EPISODES * i``, so the five runs share no episode (episode e of probe seed s is env seed PROBE_SEED + s + e).
The metric is VANP's (docs/probe.md, *Future positions*): a ridge regression from the features and the goal and
velocity to the positions 3 s and 5 s ahead, fitted and tested on ``ego`` frames. ``measures.mse_3s.ENCODER`` (and
``mse_5s``, ``goal_only_3s``, ``goal_only_5s``) is the list over runs; leaderboard/claims.yaml compares them. Each
probe's JSON is kept under ``--probes`` (a re-run probes only what is missing).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mvbench.diagnostics.probe import ProbeConfig, run_probe
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info
from mvbench.storage import write_atomic

ENV = "MultiView-SocialNav-v0"
VIEW = "ego"
EPISODES = 40
FRAMES = 2000
RUNS = 5
ENCODERS = ("vanp", "imagenet-effnet-lite0", "random-cnn")


def probe(encoder: str, run: int, probes: Path) -> dict:
    """The kept probe of ``encoder``'s run ``run`` (probed now if missing)."""
    path = probes / f"{encoder}-run{run}.json"
    if not path.exists():
        checkpoint, init_seed = None, None
        if encoder == "vanp":
            from mvbench.train.quick import default_checkpoint

            checkpoint = str(default_checkpoint("vanp", ENV, seed=run))
        elif encoder == "random-cnn":
            init_seed = run
        print(f"probing {encoder}, run {run}", flush=True)
        run_probe(ProbeConfig(encoder=encoder, checkpoint=checkpoint, env=ENV, views=[VIEW], episodes=EPISODES,
                              frames=FRAMES, seed=EPISODES * run, init_seed=init_seed, out=str(path)),
                  progress=False)  # fmt: skip
    return json.loads(path.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--probes", required=True, help="directory of the per-run probe results (kept)")
    ap.add_argument("--json", required=True, help="the claims' evidence file")
    args = ap.parse_args()
    probes = Path(args.probes)
    probes.mkdir(parents=True, exist_ok=True)
    measures: dict[str, dict[str, list[float]]] = {}
    runs = []
    for run in range(RUNS):
        for encoder in ENCODERS:
            r = probe(encoder, run, probes)
            fp = r["future_positions"]
            for horizon in ("3s", "5s"):
                measures.setdefault(f"mse_{horizon}", {}).setdefault(encoder, []).append(fp["mse"][horizon][VIEW][VIEW])
                if encoder == ENCODERS[0]:  # the same episodes for every encoder of a run
                    measures.setdefault(f"goal_only_{horizon}", {}).setdefault("all", []).append(fp["goal_only"][horizon])
            runs.append({"run": run, "encoder": encoder, "weights_hash": r["weights_hash"], "probe_seed": EPISODES * run,
                         "file": (probes / f"{encoder}-run{run}.json").as_posix(), "git_sha": r["provenance"]["git_sha"]})  # fmt: skip
    result = {"env": ENV, "view": VIEW, "episodes": EPISODES, "frames": FRAMES, "measures": measures, "runs": runs,
              "git_sha": git_sha(), "host": host_info()}  # fmt: skip
    write_atomic(Path(args.json), json.dumps(result, indent=2))
    for name, sides in measures.items():
        print(name, {k: [round(v, 3) for v in vs] for k, vs in sides.items()})


if __name__ == "__main__":
    main()

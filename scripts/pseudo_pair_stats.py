"""How ViPILA's pseudo-pairing matched a dataset's unpaired episodes: same task or not, by which key.

    python scripts/pseudo_pair_stats.py --dataset ../mvbench-evidence-mt/vipila-s0/train_data \
        --json docs/evidence/vipila-multitask-pseudo-pairs.json

For every exo-only episode, the ego-only episode that ViPILA pairs it with (``encoders.pseudo_pairs``: the
mean of the motion-profile cosine and the instruction cosine), and, for comparison, the match by either key
alone; it counts the matches within the same task (same instruction) and reports the mean cosines of
same-task and cross-task candidates.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np
import torch

from mvbench.data.demos import DemoData
from mvbench.encoders.language import embed
from mvbench.encoders.pseudo_pairs import motion_profile, pseudo_pair, split_episodes
from mvbench.evaluation.results import git_sha
from mvbench.host import host_info


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, help="a ViPILA training dataset (paired and unpaired episodes)")
    ap.add_argument("--ego", default="wrist")
    ap.add_argument("--exo", default="front")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    demos = DemoData.load(args.dataset)
    task = [ep.instruction for ep in demos.episodes]
    pairs = pseudo_pair(demos, args.ego, args.exo)
    _, ego_only, exo_only = split_episodes(demos, args.ego, args.exo)

    def video(idx, view):
        profiles = np.stack([motion_profile(demos.episodes[i].images[view]) for i in idx])
        return torch.nn.functional.normalize(torch.as_tensor(profiles), dim=1)

    v = video(exo_only, args.exo) @ video(ego_only, args.ego).T
    lang = embed([task[i] for i in exo_only]) @ embed([task[i] for i in ego_only]).T
    same = torch.as_tensor(np.array([[task[x] == task[g] for g in ego_only] for x in exo_only]))
    # ViPILA's own matches are pseudo_pair's; the single keys are the comparison it does not make
    by_key = {"video and language (ViPILA's)": sum(task[p.exo] == task[p.ego] for p in pairs)}
    for name, score in (("video only", v), ("language only", lang)):
        best = score.argmax(dim=1)
        by_key[name] = int(sum(bool(same[a, int(j)]) for a, j in enumerate(best)))
    out = {"command": "python scripts/pseudo_pair_stats.py " + " ".join(f"--{k} {w}" for k, w in vars(args).items()
                                                                       if k != "json"),  # fmt: skip
           "git_sha": git_sha(), "host": host_info(), "date": time.strftime("%Y-%m-%d %H:%M:%S"), "ego": args.ego, "exo": args.exo,
           "exo_only_episodes": len(exo_only), "ego_only_episodes": len(ego_only),
           "pseudo_pairs": len(pairs), "same_task_matches": by_key,
           "cross_task_pairs": [{"exo": task[p.exo], "ego": task[p.ego], "weight": round(p.weight, 3)}
                                for p in pairs if task[p.exo] != task[p.ego]],
           "pairs_per_exo_task": dict(Counter(task[p.exo] for p in pairs)),
           "mean_cosine": {"video, same task": float(v[same].mean()), "video, other tasks": float(v[~same].mean()),
                           "language, other tasks": float(lang[~same].mean())}}  # fmt: skip
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()

"""The power analysis behind v2's runs x episodes (issue "Leaderboard v2", docs/evaluation.md).

    python scripts/power_analysis.py --json docs/evidence/power-analysis.json --md docs/evidence/power-analysis.md

From the published (v1) sweep's kept cells and cost lines (docs/evidence/published-sweep/), it measures:

* the variance components of a run's success in one (encoder, task, condition): the between-run variance
  (pretraining and policy seed together: v1 varied only the pretraining seed, with policy seed 0) above the
  binomial variance of its episodes;
* what an episode and a pretraining run cost (worker-seconds), from the sweep's stage timings;

and, for each design (runs R, episodes n per cell) that fits the 12-hour budget on 2 workers, the smallest
difference in pooled success it detects at 80% power with a two-sided test at Holm's first threshold
(0.05 / m: the Bonferroni bound, where the most significant pair is judged) for three family sizes m. The test
statistic is the pooled mean difference over T tasks of two encoders' run means; its variance is
2 (s_run^2 + p(1-p)/n) / (R T) at p = 0.5, the worst case. A normal approximation: the exact permutation test
is a little less powerful at small R. With ``--components`` (the nested study of
leaderboard/sweeps/v2-budgets.yaml, scripts/v2_budgets.py), designs of P checkpoints x S policy seeds are added:
the variance is then s_pretrain^2 / P + (s_policy^2 + p(1-p)/n) / (P S), and a policy seed costs no pretraining.
The cost per episode and per pretraining run stays v1's measured one until v2's own is measured.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.stats import norm

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/v2_cost_model.py
ARCHIVE = REPO / "docs" / "evidence" / "published-sweep"
BUDGET_S = 12 * 3600
WORKERS = 2
POWER = 0.8
ALPHA = 0.05


def variance_components(cells: list[dict]) -> dict:
    """Median over (encoder, env, eval view, eval jitter) groups of >= 3 runs with mean success in [0.1, 0.9]."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for c in cells:
        if c.get("pretrain_seed") is None:
            continue
        groups[(c["encoder"], c["env"], c["eval_view"], c["eval_jitter"])].append(c)
    between, binomial, totals = [], [], []
    for cs in groups.values():
        if len(cs) < 3:
            continue
        rates = np.array([c["successes"] / c["n"] for c in cs])
        if not 0.1 <= rates.mean() <= 0.9:
            continue
        total = rates.var(ddof=1)
        expected = float(np.mean([r * (1 - r) / c["n"] for r, c in zip(rates, cs)]))
        totals.append(total)
        binomial.append(expected)
        between.append(max(total - expected, 0.0))
    return {"groups": len(totals), "sd_total": float(np.sqrt(np.median(totals))),
            "sd_binomial": float(np.sqrt(np.median(binomial))), "sd_run": float(np.sqrt(np.median(between)))}  # fmt: skip


def costs(cost_lines: list[dict], cells: list[dict]) -> dict:
    """Worker-seconds per evaluation episode (policy training included) and per pretraining run, from v1."""
    stage = defaultdict(float)
    for line in cost_lines:
        for name, v in line["stages"].items():
            if "/" not in name:
                stage[name] += v["s"]
    episodes = sum(c["n"] for c in cells)
    checkpoints = len({c["weights_hash"] for c in cells if c.get("pretrain_seed") is not None})
    per_episode = (stage["episodes"] + stage.get("policy training", 0.0) + stage.get("encoding", 0.0)
                   + stage.get("demos", 0.0)) / episodes  # fmt: skip
    return {"episodes": episodes, "checkpoints": checkpoints, "s_per_episode": per_episode,
            "s_per_pretraining": stage.get("pretraining", 0.0) / max(checkpoints, 1),
            "stages_s": {k: round(v, 1) for k, v in sorted(stage.items())}}  # fmt: skip


def detectable(sd_run: float, n: int, runs: int, tasks: int, m: int) -> float:
    var = 2 * (sd_run**2 + 0.25 / n) / (runs * tasks)
    return (norm.isf(ALPHA / m / 2) + norm.isf(1 - POWER)) * math.sqrt(var)


def detectable_nested(sd_pretrain: float, sd_policy: float, n: int, checkpoints: int, seeds: int, tasks: int,
                      m: int) -> float:  # fmt: skip
    """:func:`detectable` for ``checkpoints`` pretraining seeds, each with ``seeds`` policy seeds: an encoder's mean
    over them has variance s_pretrain^2 / P + (s_policy^2 + p(1-p)/n) / (P S) per task, at p = 0.5."""
    var = 2 * (sd_pretrain**2 / checkpoints + (sd_policy**2 + 0.25 / n) / (checkpoints * seeds)) / tasks
    return (norm.isf(ALPHA / m / 2) + norm.isf(1 - POWER)) * math.sqrt(var)


def v1_wall(cost: dict, encoders: int, pretrained: int, tasks: int, conditions: int):
    """Wall seconds of a design at v1's cost per episode and per pretraining (every encoder alike)."""

    def wall(checkpoints: int, seeds: int, n: int) -> float:
        episode_s = encoders * tasks * conditions * checkpoints * seeds * n * cost["s_per_episode"]
        return (episode_s + pretrained * checkpoints * cost["s_per_pretraining"]) / WORKERS

    return wall


def nested_designs(nc: dict, wall_of, encoders: int, tasks: int) -> list[dict]:
    """Designs of P checkpoints x S policy seeds x n episodes, from the nested components ``nc``
    (:func:`mvbench.reports.variance.nested_components`): more policy seeds cost no pretraining."""
    pairs = encoders * (encoders - 1) // 2
    m = pairs * (1 + tasks)  # pooled and per task, per condition
    out = []
    for checkpoints in (3, 4, 5, 6, 8):
        for seeds in (1, 2, 3):
            for n in (10, 20, 30):
                wall = wall_of(checkpoints, seeds, n)
                d = detectable_nested(nc["sd_pretrain"], nc["sd_policy"], n, checkpoints, seeds, tasks, m)
                out.append({"checkpoints": checkpoints, "policy_seeds": seeds, "episodes": n,
                            "wall_h": round(wall / 3600, 2), "fits": wall <= BUDGET_S, "detectable": round(d, 3)})  # fmt: skip
    return out


def designs(vc: dict, wall_of, encoders: int, tasks: int, conditions: int) -> list[dict]:
    pairs = encoders * (encoders - 1) // 2
    families = {"pooled, per condition": pairs, "pooled and per task, per condition": pairs * (1 + tasks),
                "every condition, pooled and per task": pairs * (1 + tasks) * conditions}  # fmt: skip
    out = []
    for runs in (5, 6, 8, 10, 12, 16):
        for n in (10, 15, 20, 30, 50):
            wall = wall_of(runs, 1, n)  # pretrained once per (encoder, seed): multi-task
            out.append({"runs": runs, "episodes": n, "wall_h": round(wall / 3600, 2), "fits": wall <= BUDGET_S,
                        "detectable": {k: round(detectable(vc["sd_run"], n, runs, tasks, m), 3)
                                       for k, m in families.items()}})  # fmt: skip
    return out


def _fits(fits: bool | None) -> str:
    return "?" if fits is None else "yes" if fits else "no"


def _v2_cost_lines(model: dict) -> str:
    """The md lines of v2's cost model: per encoder, where its figures come from."""
    rows = [f"v2's cost per encoder (`scripts/v2_cost_model.py`, from `{model['sources']['v2']}` and "
            f"`{model['sources']['budget']}`; worker-seconds):", "",
            "| encoder | from | per episode | per task and run | pretraining per run |", "|---|---|---:|---:|---:|"]  # fmt: skip
    for enc, m in model["per_encoder"].items():
        rows.append(f"| {enc} | {m['source']} ({m['units']} units) | {m['episode_s']:.2f} | {m['fixed_s']:.0f} | "
                    f"{m['pretrain_s']:.0f} |")  # fmt: skip
    if model["missing"]:
        rows += ["", f"Not yet measured, so left out of every wall time below: {', '.join(model['missing'])}. Each "
                 "wall time is a lower bound, and whether a design fits is not known yet (`fits`: ?)."]  # fmt: skip
    scaled = {e: m["length_ratio"] for e, m in model["per_encoder"].items() if m.get("length_ratio")}
    if scaled:
        rows += ["", "The budget sweep's episodes were in view only; each encoder's are scaled to v2's conditions "
                 "as if every off-view episode failed and ran to the time limit (an upper bound): "
                 + ", ".join(f"{e} x{r:.2f}" for e, r in scaled.items()) + "."]  # fmt: skip
    return "\n".join(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", required=True)
    ap.add_argument("--md", required=True)
    ap.add_argument("--tasks", type=int, default=5)
    ap.add_argument("--conditions", type=int, default=6)
    ap.add_argument("--encoders", type=int, default=11, help="v1's 9, supervised-state and imagenet-effnet-lite0")
    ap.add_argument("--pretrained", type=int, default=6, help="tcn, vanp, mae, vipila, mv-mae, supervised-state")
    ap.add_argument("--v2-costs", action="store_true", help="price the designs with v2's own measured costs per "
                    "encoder (scripts/v2_cost_model.py: v2's cost lines and the budget sweep's) instead of v1's")
    ap.add_argument("--components", help="scripts/v2_budgets.py's JSON: its nested variance components (pretraining "
                    "and policy seed apart) add designs with several policy seeds per checkpoint")  # fmt: skip
    args = ap.parse_args()
    from mvbench.evaluation.results import git_sha
    from mvbench.host import host_info
    from mvbench.reports.archive import iter_cells

    cells = list(iter_cells(ARCHIVE / "cells.jsonl.gz"))
    lines = [json.loads(x) for x in (ARCHIVE / "sweep-cost.jsonl").read_text().splitlines() if x.strip()]
    vc, cost = variance_components(cells), costs(lines, cells)
    wall_of = v1_wall(cost, args.encoders, args.pretrained, args.tasks, args.conditions)
    model = None
    if args.v2_costs:
        import v2_cost_model

        model = v2_cost_model.load_model()
        wall_of = lambda p, s, n: v2_cost_model.wall_s(model, p, s, n)  # noqa: E731
    table = designs(vc, wall_of, args.encoders, args.tasks, args.conditions)
    if model and model["missing"]:  # a lower bound: fitting is not known
        for d in table:
            d["fits"] = None if d["fits"] else False
    fitting = [d for d in table if d["fits"]]
    best = min(fitting, key=lambda d: d["detectable"]["pooled and per task, per condition"]) if fitting else None
    record = {"git_sha": git_sha(), "host": host_info(), "source": str(ARCHIVE.relative_to(REPO)),
              "variance": vc, "cost": cost, "encoders": args.encoders, "pretrained": args.pretrained,
              "tasks": args.tasks, "conditions": args.conditions, "budget_h": BUDGET_S / 3600, "workers": WORKERS,
              "power": POWER, "alpha": ALPHA, "designs": table, "best": best, "v2_cost_model": model}  # fmt: skip
    Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    fams = list(table[0]["detectable"])
    md = ["# Power analysis for v2", "",
          f"Written by `python scripts/power_analysis.py` at {record['git_sha'][:12]} from "
          f"`{record['source']}` ({len(cells)} cells); do not edit by hand.", "",
          f"- Variance of a run's success (median over {vc['groups']} groups of >= 3 runs, mean in [0.1, 0.9]): "
          f"between runs SD {vc['sd_run']:.3f}, binomial SD {vc['sd_binomial']:.3f} (total {vc['sd_total']:.3f}).",
          (f"- Cost: {cost['s_per_episode']:.2f} worker-s per evaluation episode (demos, encoding and policy training "
           f"included), {cost['s_per_pretraining']:.0f} worker-s per pretraining run (v1's, on its Meta-World tasks)."
           if model is None else "- Cost: v2's own, per encoder (below)."),
          f"- Design: {args.encoders} encoders ({args.pretrained} pretrained once per seed on all tasks), {args.tasks}"
          f" tasks, {args.conditions} conditions, {WORKERS} workers, {BUDGET_S // 3600} h.", "",
          *([] if model is None else [_v2_cost_lines(model), ""]),
          "Smallest difference in pooled success detected at 80% power (two-sided, Holm's first threshold):", "",
          "| runs | episodes | wall h | fits | " + " | ".join(fams) + " |",
          "|---:|---:|---:|---|" + "---:|" * len(fams)]  # fmt: skip
    for d in table:
        md.append(f"| {d['runs']} | {d['episodes']} | {d['wall_h']} | {_fits(d['fits'])} | "
                  + " | ".join(f"{d['detectable'][f]:.2f}" for f in fams) + " |")  # fmt: skip
    if best:
        md += ["", f"Best design within the budget (family: pooled and per task, per condition): {best['runs']} runs x "
               f"{best['episodes']} episodes, {best['wall_h']} h, detects "
               f"{best['detectable']['pooled and per task, per condition']:.2f}."]  # fmt: skip
    if args.components:
        nc = json.loads(Path(args.components).read_text())["variance"]
        nested = nested_designs(nc, wall_of, args.encoders, args.tasks)
        if model and model["missing"]:
            for d in nested:
                d["fits"] = None if d["fits"] else False
        fit = [d for d in nested if d["fits"]]
        nbest = min(fit, key=lambda d: d["detectable"]) if fit else None
        record.update(components=args.components, nested=nested, nested_best=nbest)
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
        md += ["", f"With the pretraining and policy seeds apart (`{args.components}`, {nc['groups']} groups): SD "
               f"pretraining {nc['sd_pretrain']:.3f}, policy {nc['sd_policy']:.3f}, binomial {nc['sd_binomial']:.3f}; "
               f"the policy seed's share of the seeds' variance "
               + ("n/a" if nc["policy_share"] is None else f"{nc['policy_share']:.2f}") + ". Smallest difference "
               "detected (pooled and per task, per condition) by P checkpoints x S policy seeds x n episodes:", "",
               "| checkpoints | policy seeds | episodes | wall h | fits | detects |", "|---:|---:|---:|---:|---|---:|"]  # fmt: skip
        md += [f"| {d['checkpoints']} | {d['policy_seeds']} | {d['episodes']} | {d['wall_h']} | "
               f"{_fits(d['fits'])} | {d['detectable']:.2f} |" for d in nested]  # fmt: skip
        if nbest:
            md += ["", f"Best nested design within the budget: {nbest['checkpoints']} checkpoints x "
                   f"{nbest['policy_seeds']} policy seeds x {nbest['episodes']} episodes, {nbest['wall_h']} h, detects "
                   f"{nbest['detectable']:.2f}."]  # fmt: skip
    Path(args.md).write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()

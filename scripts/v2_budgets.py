"""v2's pretraining budgets, chosen on validation episodes, and the policy seed's share of the variance.

    python scripts/v2_budgets.py runs/v2-budgets --json docs/evidence/v2-budgets.json --md docs/evidence/v2-budgets.md

Reads the cells of ``leaderboard/sweeps/v2-budgets.yaml`` (validation split; multi-task checkpoints of two
pretraining seeds, each crossed with two policy seeds, at two budgets per encoder) and writes:

* per (encoder, budget): the mean in-view validation success over tasks and runs, with the SD over runs of the
  per-run task means; the **rule**: the budget with the higher mean, the cheaper one when the two are within
  ``TIE`` (the same rule v1's budget study used);
* the nested variance components (:mod:`mvbench.reports.variance`): pretraining seed, policy seed and
  binomial, and the policy seed's share.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from mvbench.evaluation.results import git_sha
from mvbench.host import host_info
from mvbench.reports.leaderboard import load_rows
from mvbench.reports.variance import nested_components
from mvbench.storage import write_atomic

TIE = 0.02


def _in_view_validation(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r["split"] == "validation" and r["eval_view"] == r["train_views"]]


def choose(rows: list[dict]) -> dict:
    """encoder -> {budgets: {steps: {mean, sd_runs, runs, cells}}, chosen: steps}."""
    per: dict[str, dict[int, dict[tuple, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for r in _in_view_validation(rows):
        per[r["encoder"]][int(r["pretrain_steps"])][(r["pretrain_seed"], r["seed"])].append(r["success"])
    out = {}
    for enc, budgets in sorted(per.items()):
        stats = {}
        for steps, runs in sorted(budgets.items()):
            means = [float(np.mean(v)) for v in runs.values()]  # a run's mean over tasks
            stats[steps] = {"mean": float(np.mean(means)), "sd_runs": float(np.std(means, ddof=1)) if len(means) > 1
                            else None, "runs": len(means), "cells": sum(len(v) for v in runs.values())}  # fmt: skip
        best = max(stats, key=lambda s: stats[s]["mean"])
        chosen = min(s for s in stats if stats[s]["mean"] >= stats[best]["mean"] - TIE)
        out[enc] = {"budgets": stats, "chosen": chosen}
    return out


def per_task(rows: list[dict]) -> dict:
    """encoder -> steps -> task -> the mean in-view validation success over that task's runs (read, not a rule)."""
    per: dict[str, dict[int, dict[str, list[float]]]] = defaultdict(lambda: defaultdict(lambda: defaultdict(list)))
    for r in _in_view_validation(rows):
        per[r["encoder"]][int(r["pretrain_steps"])][r["env"]].append(r["success"])
    return {enc: {steps: {env: float(np.mean(v)) for env, v in sorted(tasks.items())}
                  for steps, tasks in sorted(budgets.items())} for enc, budgets in sorted(per.items())}  # fmt: skip


def _task_lines(tasks: dict) -> list[str]:
    envs = sorted({env for budgets in tasks.values() for t in budgets.values() for env in t})
    lines = ["", "## Per task", "", "Mean in-view validation success over each task's runs (to read; the rule "
             "above uses the mean over the tasks).", "",
             "| encoder | budget (steps) | " + " | ".join(envs) + " |", "|---|---:|" + "---:|" * len(envs)]  # fmt: skip
    for enc, budgets in tasks.items():
        for steps, t in budgets.items():
            lines.append(f"| {enc} | {steps} | " + " | ".join(f"{t[e]:.2f}" if e in t else "" for e in envs) + " |")
    return lines


def to_markdown(result: dict) -> str:
    lines = ["# v2's pretraining budgets and the policy seed's share", "",
             f"Written by `python scripts/v2_budgets.py` at {result['git_sha'][:12]} from `{result['source']}` "
             f"({result['cells']} cells, validation episodes only); do not edit by hand.", "",
             f"Rule: the budget with the higher mean in-view validation success over the tasks and runs, the cheaper "
             f"one when they are within {TIE}.", "",
             "| encoder | budget (steps) | runs | mean success | SD over runs | chosen |", "|---|---:|---:|---:|---:|---|"]  # fmt: skip
    for enc, e in result["budgets"].items():
        for steps, s in e["budgets"].items():
            sd = "" if s["sd_runs"] is None else f"{s['sd_runs']:.3f}"
            lines.append(f"| {enc} | {steps} | {s['runs']} | {s['mean']:.3f} | {sd} | "
                         f"{'**yes**' if int(steps) == e['chosen'] else ''} |")  # fmt: skip
    if result.get("per_task"):
        lines += _task_lines(result["per_task"])
    v = result["variance"]
    lines += ["", "## Variance of a run's success", ""]
    if not v.get("groups"):
        lines.append("No group had a full cross of checkpoints and policy seeds with mean success in [0.1, 0.9].")
    else:
        lines += [f"Over {v['groups']} groups (encoder, budget, task, condition; {v['skipped']} left out at 0 or 1 "
                  "or incomplete), method of moments on the nested cross (mvbench/reports/variance.py):", "",
                  f"- pretraining seed SD {v['sd_pretrain']:.3f}, policy seed SD {v['sd_policy']:.3f}, binomial SD "
                  f"{v['sd_binomial']:.3f};",
                  "- the policy seed's share of the seeds' variance: " + (
                      f"{v['policy_share']:.2f}." if v["policy_share"] is not None else
                      "undefined: both seed components are estimated at or below 0 (the episodes' binomial noise "
                      "is all the spread these cells resolve).")]  # fmt: skip
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", help="the budget sweep's out (or a kept cells archive)")
    ap.add_argument("--json", required=True)
    ap.add_argument("--md", required=True)
    args = ap.parse_args()
    rows = load_rows([args.runs]).to_dict("records")
    variance = nested_components([r for r in rows if r["eval_view"] == r["train_views"]])
    result = {"source": args.runs, "cells": len(rows), "git_sha": git_sha(), "host": host_info(),
              "budgets": choose(rows), "per_task": per_task(rows), "variance": variance}  # fmt: skip
    write_atomic(Path(args.json), json.dumps(result, indent=2, default=str))
    write_atomic(Path(args.md), to_markdown(result))
    print(Path(args.md).read_text())


if __name__ == "__main__":
    main()

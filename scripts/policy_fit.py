"""How well each encoder's features let behaviour cloning fit its own demos, beside its in-view success.

    python scripts/policy_fit.py runs/v2 --cells docs/evidence/v2-supervised-1500/cells.jsonl.gz \
        --json docs/evidence/v2-policy-fit.json --md docs/evidence/v2-policy-fit.md

Reads a sweep's stored policies (``OUT/policies/*.json``: the training identity and the loss history of every
``bc`` policy) and its cells, and writes per task and encoder: the number of policies, the median over them of
the **fit loss** (the mean of the last five logged minibatch losses, steps 2600 to 3000 of v2's 3000: the MSE of
the tanh-squashed action on the policy's own training demos) and the mean in-view test success of the same
policies (``eval_view`` = the train view, no eval jitter). A policy cannot act well on features from which it
cannot even fit its demos: a fit loss near ``blind``'s (proprioception alone) says the features lost what the
expert's actions depend on, whatever the cause (the encoder, its budget). A low fit loss with a low success says
the opposite failure: the policy fits its demos and does not carry over to its own closed loop.

The policies are not kept in docs/evidence (only the cells are), so this reads a sweep's own ``out``; ``--cells``
adds cells kept elsewhere (an archive set apart from the sweep's). A policy is counted under its cells' pretraining
budget, so an encoder evaluated at two budgets gets a row per budget; a policy none of whose cells is found has no
budget and is left out.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from mvbench.evaluation.results import git_sha
from mvbench.host import host_info
from mvbench.reports.aggregate import _none
from mvbench.reports.leaderboard import load_rows
from mvbench.storage import write_atomic

LAST = 5  # logged losses averaged: one every 100 steps


def _views(value) -> str:
    return value if isinstance(value, str) else ",".join(value)


def _key(d: dict) -> tuple:
    return (d["env"], d["encoder"], d["weights_hash"], int(d["seed"]), d["protocol"], _views(d["train_views"]),
            d["train_jitter"], int(d["demos"]), int(d["budget"]))  # fmt: skip


def fit_loss(history: list[dict]) -> float | None:
    """The mean of the last ``LAST`` logged losses (None for a policy with no history: an online one)."""
    losses = [h["loss"] for h in history if "loss" in h]
    return float(np.mean(losses[-LAST:])) if losses else None


def _steps(value) -> int | None:
    value = _none(value)  # NaN in a frame's records: a row without a budget
    return None if value is None else int(value)


def fit_table(policies: list[dict], rows: list[dict]) -> list[dict]:
    """One row per (env, encoder): policies, median fit loss, mean in-view test success of those policies."""
    success: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        if r["split"] == "test" and r["eval_view"] == _views(r["train_views"]) and r["eval_jitter"] == "none":
            success[_key(r)].append(float(r["success"]))
    steps = {_key(r): r.get("pretrain_steps") for r in rows}
    per: dict[tuple, list[tuple[float, list[float]]]] = defaultdict(list)
    for p in policies:
        loss, key = fit_loss(p.get("history") or []), _key(p["identity"])
        if loss is not None and key in steps:
            per[(key[0], key[1], _steps(steps[key]))].append((loss, success.get(key, [])))
    budgets = defaultdict(set)
    for _env, enc, n in per:
        budgets[enc].add(n)
    out = []
    for (env, enc, n), items in sorted(per.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0)):
        evaluated = [s for _, ss in items for s in ss]
        label = enc if len(budgets[enc]) == 1 else f"{enc} ({n} steps)"
        out.append({"env": env, "encoder": label, "pretrain_steps": n, "policies": len(items),
                    "fit_loss_median": float(np.median([loss for loss, _ in items])),
                    "in_view_success": float(np.mean(evaluated)) if evaluated else None,
                    "in_view_cells": len(evaluated)})  # fmt: skip
    return out


def to_markdown(result: dict) -> str:
    lines = ["# How well behaviour cloning fits its demos on each encoder's features", "",
             f"Written by `python scripts/policy_fit.py` at {result['git_sha'][:12]} from `{result['source']}` "
             f"({result['policies']} policies); do not edit by hand. Fit loss: the median over the policies of the "
             f"mean of their last {LAST} logged minibatch losses (MSE of the squashed action on their own training "
             "demos). Success: the mean in-view test success of the same policies.", ""]  # fmt: skip
    for env in sorted({r["env"] for r in result["table"]}):
        lines += [f"## {env}", "", "| encoder | policies | fit loss | in-view success |", "|---|---:|---:|---:|"]
        for r in sorted((r for r in result["table"] if r["env"] == env), key=lambda r: r["fit_loss_median"]):
            n = r["in_view_cells"]
            s = "" if r["in_view_success"] is None else f"{r['in_view_success']:.2f} ({n} cell{'s' if n != 1 else ''})"
            lines.append(f"| {r['encoder']} | {r['policies']} | {r['fit_loss_median']:.1e} | {s} |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="a sweep's results directory (its policies/ and cells/)")
    ap.add_argument("--cells", nargs="*", default=[], help="more results directories or cells archives to join")
    ap.add_argument("--json", required=True)
    ap.add_argument("--md", required=True)
    args = ap.parse_args()
    out = Path(args.out)
    files = sorted((out / "policies").glob("*.json"))
    if not files:
        raise SystemExit(f"no stored policies under {out / 'policies'}")
    policies = [json.loads(f.read_text()) for f in files]
    table = fit_table(policies, load_rows([out, *args.cells]).to_dict("records"))
    result = {"source": " + ".join([str(out), *args.cells]), "policies": len(policies), "git_sha": git_sha(), "host": host_info(),
              "last": LAST, "table": table}  # fmt: skip
    write_atomic(Path(args.json), json.dumps(result, indent=2))
    write_atomic(Path(args.md), to_markdown(result))
    print(Path(args.md).read_text())


if __name__ == "__main__":
    main()

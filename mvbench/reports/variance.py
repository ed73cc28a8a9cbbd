"""How much of a run's spread is the pretraining seed and how much the policy seed: a nested variance study.

    from mvbench.reports.variance import nested_components
    nested_components(rows)        # rows of a sweep that crosses pretraining seeds with policy seeds

A run is a (pretraining seed, policy seed) pair; v1 varied only the pretraining seed, so its between-run spread
mixed the two (issue "Leaderboard v2"). Given cells that *cross* them (every checkpoint with every policy seed,
``pair_seeds: false``), each group (encoder, budget, env, condition) is a balanced two-level nested design, and
the method of moments gives, with ``y_ps`` a run's success over ``n`` episodes, P checkpoints and S policy seeds:

* binomial variance ``b``: the mean of ``y (1 - y) / (n - 1)`` over the cells (unbiased for ``p (1 - p) / n``);
* within a checkpoint ``W``: the mean over checkpoints of the variance of ``y`` over policy seeds, whose
  expectation is ``s_policy^2 + b``;
* between checkpoints ``B``: the variance of the checkpoint means, expected ``s_pretrain^2 + W / S``.

So ``s_policy^2 = W - b`` and ``s_pretrain^2 = B - W / S``. Each is unbiased per group and noisy (two checkpoints
give one degree of freedom), so the study reports their **mean over groups** (untruncated: truncating each at 0
would bias it upward) and the policy seed's share of their sum. Groups whose mean success lies outside
[``low``, ``high``] are left out: at 0 or 1 every component is 0 whatever the seeds do.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

GROUP_KEYS = ("encoder", "pretrain_steps", "env", "eval_view", "eval_jitter", "conditioning", "train_jitter")


def _key(r: Mapping[str, Any]) -> tuple:
    return tuple(r.get(k) for k in GROUP_KEYS)


def group_components(rows: list[Mapping[str, Any]]) -> dict[str, float] | None:
    """One group's components, or None when its cells are not a full checkpoints x policy seeds cross of >= 2 x 2
    with one episode count."""
    runs = {(r["pretrain_seed"], r["seed"]): r for r in rows}
    checkpoints, seeds = sorted({p for p, _ in runs}), sorted({s for _, s in runs})
    ns = {int(r["n"]) for r in rows}
    if len(checkpoints) < 2 or len(seeds) < 2 or len(runs) != len(checkpoints) * len(seeds) or len(ns) != 1:
        return None
    (n,) = ns
    y = np.array([[runs[(p, s)]["successes"] / n for s in seeds] for p in checkpoints])
    binomial = float(np.mean(y * (1 - y) / (n - 1)))
    within = float(np.mean(y.var(axis=1, ddof=1)))
    between = float(y.mean(axis=1).var(ddof=1))
    return {"mean": float(y.mean()), "checkpoints": len(checkpoints), "policy_seeds": len(seeds), "episodes": n,
            "binomial": binomial, "policy": within - binomial, "pretrain": between - within / len(seeds)}  # fmt: skip


def nested_components(rows: Iterable[Mapping[str, Any]], low: float = 0.1, high: float = 0.9) -> dict[str, Any]:
    """The variance components of a run's success, averaged over the groups of ``rows`` (module docstring)."""
    groups: dict[tuple, list] = defaultdict(list)
    for r in rows:
        if r.get("pretrain_seed") is not None:
            groups[_key(r)].append(r)
    used, skipped = [], 0
    for key, rs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        c = group_components(rs)
        if c is None or not low <= c["mean"] <= high:
            skipped += 1
            continue
        used.append({**dict(zip(GROUP_KEYS, key, strict=True)), **c})
    if not used:
        return {"groups": 0, "skipped": skipped}
    mean = {k: float(np.mean([g[k] for g in used])) for k in ("binomial", "policy", "pretrain")}
    seeds = max(0.0, mean["policy"]) + max(0.0, mean["pretrain"])
    return {"groups": len(used), "skipped": skipped, "var_binomial": mean["binomial"], "var_policy": mean["policy"],
            "var_pretrain": mean["pretrain"], "sd_binomial": float(np.sqrt(max(mean["binomial"], 0.0))),
            "sd_policy": float(np.sqrt(max(mean["policy"], 0.0))),
            "sd_pretrain": float(np.sqrt(max(mean["pretrain"], 0.0))),
            "policy_share": max(0.0, mean["policy"]) / seeds if seeds > 0 else None, "per_group": used}  # fmt: skip

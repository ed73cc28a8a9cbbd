"""Does a cheap probe predict the closed-loop table? Rank correlation of probe metrics with off-view success.

    from mvbench.reports.proxy import run_table, spearman_interval
    runs = run_table(rows)                       # one record per (encoder, checkpoint, env) run of a sweep
    spearman_interval(x, y, seed=0)              # (rho, low, high): bootstrap over runs

``mvbench probe`` takes seconds; a closed-loop table takes hours (issue "Each paper's headline claim"). Over
every run of a leaderboard (an encoder's checkpoint, or its initialisation, on one task), this module pairs the
run's probe metrics (cross-view centred cosine, cross-view linear-probe R² of the privileged state, cross-view
retrieval; :mod:`mvbench.diagnostics.probe`) with its closed-loop success off-view, and measures Spearman's
rank correlation with a percentile bootstrap interval over runs. ``scripts/probe_proxy.py`` runs the probes
and writes docs/evidence/probe-proxy.*; docs/probe.md publishes the table.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from mvbench.reports.aggregate import _none

#: Probe metrics correlated with the table: (name, where in the probe's result, from view, to view).
METRICS = ("centred_cosine", "probe_r2", "retrieval_top1")
NO_IMAGE = ("state", "blind")


def run_table(rows: Iterable[Mapping[str, Any]], off_view: str = "left", train_view: str = "front") -> list[dict]:
    """One record per run (encoder, weights, pretraining seed, env): its checkpoint, its success in view and at
    ``off_view``, and its mean success over every off-view cell of the plain protocol (no conditioning, fixed
    scene, test episodes). Encoders without an image (``NO_IMAGE``) are left out: a probe compares views."""
    runs: dict[tuple, dict] = {}
    for r in rows:
        if r["encoder"] in NO_IMAGE or r.get("split", "test") != "test" or r.get("conditioning", "none") != "none":
            continue
        if r.get("train_scene", "fixed") != "fixed" or r.get("eval_scene", "fixed") != "fixed":
            continue
        # missing values are None, never pandas' NaN (a frame's records): NaN keys and `is None` tests misbehave
        pseed, checkpoint = _none(r.get("pretrain_seed")), _none(r.get("checkpoint")) or None
        key = (r["encoder"], r["weights_hash"], pseed, r["env"], r["seed"])
        run = runs.setdefault(key, {"encoder": r["encoder"], "weights_hash": r["weights_hash"], "pretrain_seed": pseed,
                                    "env": r["env"], "seed": r["seed"], "checkpoint": checkpoint,
                                    "cells": defaultdict(list)})  # fmt: skip
        run["cells"][r["eval_view"] if r.get("eval_jitter", "none") == "none" else f"{r['eval_view']}~{r['eval_jitter']}"].append(r["success"])
    out = []
    for run in runs.values():
        cells = {k: float(np.mean(v)) for k, v in run.pop("cells").items()}
        off = [v for k, v in cells.items() if k != train_view]
        out.append({**run, "in_view": cells.get(train_view), "at_off_view": cells.get(off_view),
                    "off_view_mean": float(np.mean(off)) if off else None})  # fmt: skip
    return sorted(out, key=lambda r: (r["env"], r["encoder"], str(r["pretrain_seed"]), r["seed"]))


def probe_metrics(result: Mapping[str, Any], a: str = "front", b: str = "left") -> dict[str, float]:
    """The probe's cross-view metrics from view ``a`` to view ``b`` (mean of both directions where it has two)."""
    cos = result["cosine"]["centred"]
    r2 = result["linear_probe"]["r2"]
    top1 = result["retrieval"]["top1"]
    return {"centred_cosine": float(np.mean([cos[a][b], cos[b][a]])), "probe_r2": float(np.mean([r2[a][b], r2[b][a]])),
            "retrieval_top1": float(np.mean([top1[a][b], top1[b][a]]))}  # fmt: skip


def spearman_interval(x: Iterable[float], y: Iterable[float], seed: int = 0, resamples: int = 2000,
                      level: float = 0.95) -> tuple[float, float, float]:  # fmt: skip
    """Spearman's rho of ``x`` and ``y`` with a percentile bootstrap interval over the pairs (resampled with
    replacement; a resample whose ranks are all tied is skipped)."""
    x, y = np.asarray(list(x), float), np.asarray(list(y), float)
    if len(x) != len(y) or len(x) < 3:
        raise ValueError(f"need >= 3 pairs of equal length, got {len(x)} and {len(y)}")
    rho = float(spearmanr(x, y).statistic)
    rng = np.random.default_rng(seed)
    boots = []
    for _ in range(resamples):
        i = rng.integers(0, len(x), len(x))
        if np.ptp(x[i]) == 0 or np.ptp(y[i]) == 0:
            continue
        boots.append(spearmanr(x[i], y[i]).statistic)
    lo, hi = np.quantile(boots, [(1 - level) / 2, (1 + level) / 2])
    return rho, float(lo), float(hi)


def predicts(rho: float, low: float) -> bool:
    """The issue's bar for telling users to screen encoders with the probe: rho >= 0.7, interval above 0.5."""
    return rho >= 0.7 and low > 0.5

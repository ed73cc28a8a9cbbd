"""Which differences between encoders hold: a permutation test per pair, Holm-corrected per family.

One row per unordered pair of encoders compared in the same (setting, score, condition), pooled over the
condition's tasks (``task`` = :data:`POOLED`) and in each task alone::

    from mvbench.reports import aggregate, verdicts
    matrices = aggregate.score_matrices(aggregate.run_scores(cells))
    per_task = aggregate.aggregate(verdicts.task_matrices(matrices))
    table = verdicts.verdicts(matrices, pd.concat([aggregate.aggregate(matrices), per_task]))  # {name}-verdicts.csv

The rule (:data:`RULE`): the p-value of a pair is the stratified permutation test of the difference in mean
score of the two encoders' runs (:func:`mvbench.reports.permutation.permutation_p`: pooled, the runs are
relabelled within each task); the p-values of a family (:data:`FAMILY`) are Holm-corrected together, and X
is better than Y where the corrected p is below :data:`ALPHA`. Holm's correction (:func:`holm`) keeps the
chance that any verdict of the family is wrong, when no pair truly differs, at or below 5%, whatever the
dependence between the tests; ``tests/test_verdicts_null.py`` measures that on simulated tables of identical encoders.

A pair where either encoder has one run gets no verdict (:data:`ONE_RUN`) and no p: one draw has no
spread to test against (the interval rule this replaced gave such pairs verdicts). An encoder
skipped in a condition (a task without cells, or no run with a score in every task: see ``note`` in
``{name}-aggregate.csv``) is in none of that condition's comparisons. P(X > Y) (rliable's probability of
improvement) and both means, with their stratified-bootstrap intervals, are the effect sizes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from mvbench.reports import aggregate
from mvbench.reports.aggregate import _CONDITION, SETTING_KEYS, ScoreMatrix, _rows
from mvbench.reports.permutation import stratified_p

ALPHA = 0.05
RULE = ("X is better than Y when the Holm-corrected p-value of a stratified permutation test of the difference "
        f"in mean score of their runs is below {ALPHA}")  # fmt: skip
FAMILY = ("a family is one (setting, score): every pair compared in each of its conditions, pooled over the "
          "tasks and in each task, is corrected together")  # fmt: skip
#: ``task`` of a row pooled over the condition's tasks (a condition of one task has only that task's rows).
POOLED = "all"
BETTER = "better"
NOT_SIGNIFICANT = "not significant"
ONE_RUN = "no verdict: one run"
"""X or Y has one run: no p-value, no verdict."""
#: Columns of ``{name}-verdicts.csv``: one row per (setting, score, condition, task, unordered encoder pair),
#: ``x`` the encoder with the higher mean (ties: the first in alphabetical order).
VERDICT_FIELDS = (*SETTING_KEYS, "score", *_CONDITION, "task", "x", "y", "n_runs_x", "n_runs_y", "n_tasks",
                  "mean_x", "mean_x_low", "mean_x_high", "mean_y", "mean_y_low", "mean_y_high", "difference",
                  "p_improvement", "p_improvement_low", "p_improvement_high", "p", "p_adjusted", "family_size",
                  "verdict")  # fmt: skip


def task_matrices(matrices: Sequence[ScoreMatrix]) -> list[ScoreMatrix]:
    """Each matrix with a value and several tasks, restricted to each of its tasks in turn (``task`` set)."""
    return [dataclasses.replace(m, tasks=(t,), values=m.values[:, [j]], task=t)
            for m in matrices if m.values is not None and len(m.tasks) > 1 for j, t in enumerate(m.tasks)]  # fmt: skip


def _blocks(matrices: Sequence[ScoreMatrix]) -> list[list[ScoreMatrix]]:
    """The matrices with a value of each (setting, score, condition), in table order. The balance rule gives
    every matrix of a block the same tasks."""
    blocks: dict[tuple, list[ScoreMatrix]] = {}
    for m in matrices:
        if m.values is not None:
            blocks.setdefault((tuple(m.setting.values()), m.score, m.condition["condition"]), []).append(m)
    return list(blocks.values())


def _task(ms: Sequence[ScoreMatrix]) -> str:
    """The ``task`` of a block's pooled rows: :data:`POOLED`, or the one task a block of one task has."""
    return POOLED if len(ms[0].tasks) > 1 else ms[0].tasks[0]


def _groups(matrices: Sequence[ScoreMatrix]) -> Iterator[tuple[str, list[ScoreMatrix]]]:
    """(task, the matrices compared there) of every block: pooled, then task by task."""
    for ms in _blocks(matrices):
        yield _task(ms), ms
        if len(ms[0].tasks) > 1:
            by_task = task_matrices(ms)
            for t in ms[0].tasks:
                yield t, [m for m in by_task if m.task == t]


def _family(r: Mapping[str, Any]) -> tuple:
    return (*(r.get(k) for k in SETTING_KEYS), r["score"])


def comparisons(matrices: Sequence[ScoreMatrix]) -> list[dict[str, Any]]:
    """One row per pair compared (pooled and per task): the keys, ``task`` (and ``tasks``, those compared),
    ``x``, ``y`` (X the higher mean), run counts, ``difference`` and ``p`` (None where X or Y has one run);
    no correction yet (:func:`correct`). The pooled and per-task p of a pair come from one count
    (:func:`~mvbench.reports.permutation.stratified_p`)."""
    out = []
    for ms in _blocks(matrices):
        keys, tasks, task = aggregate._keys(ms[0]), ms[0].tasks, _task(ms)
        per_task: list[list[dict[str, Any]]] = [[] for _ in tasks] if task == POOLED else []
        means = [m.values.mean(axis=0) for m in ms]  # each task's mean over runs
        for i, a in enumerate(ms):
            for j in range(i + 1, len(ms)):
                b, ma, mb = ms[j], means[i], means[j]
                testable = min(len(a.runs), len(b.runs)) >= 2
                p, ps = stratified_p(a.values, b.values) if testable else (None, [None] * len(tasks))
                out.append(_pair(keys, task, tasks, a, b, float(ma.mean()), float(mb.mean()), p))
                for t, rows in enumerate(per_task):
                    rows.append(_pair(keys, tasks[t], tasks[t : t + 1], a, b, float(ma[t]), float(mb[t]), ps[t]))
        out += [r for rows in per_task for r in rows]
    return out


def _pair(keys: dict, task: str, tasks: Sequence[str], a: ScoreMatrix, b: ScoreMatrix, ma: float, mb: float,
          p: float | None) -> dict[str, Any]:  # fmt: skip
    """A row of :func:`comparisons`: ``a`` and ``b`` (means ``ma``, ``mb``) ordered by mean, then by label."""
    (x, mx), (y, my) = ((a, ma), (b, mb)) if (ma, b.label) >= (mb, a.label) else ((b, mb), (a, ma))
    return {**keys, "task": task, "tasks": ";".join(tasks), "x": x.label, "y": y.label, "n_runs_x": len(x.runs),
            "n_runs_y": len(y.runs), "n_tasks": len(tasks), "difference": mx - my, "p": p}  # fmt: skip


def holm(p: Sequence[float]) -> np.ndarray:
    """Holm-adjusted p-values, in the order given: the i-th smallest of m becomes the running maximum of
    (m − j) · p₍ⱼ₎ over j <= i (0-based), capped at 1 (Holm 1979; equal to statsmodels'
    ``multipletests(method="holm")[1]``, which tests/test_verdicts.py checks, but that calls ``gc.collect()``
    on every call, a tenth of a second each, and statsmodels is not a declared dependency: it comes with rliable's
    ``arch``)."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p, kind="stable")
    out = np.empty_like(p)
    out[order] = np.minimum(1.0, np.maximum.accumulate((len(p) - np.arange(len(p))) * p[order]))
    return out


def correct(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``rows`` of :func:`comparisons` with ``p_adjusted`` (Holm over each :data:`FAMILY`), ``family_size``
    (the pairs with a p in the family) and ``verdict``."""
    out = [dict(r) for r in rows]
    families: dict[tuple, list[int]] = {}
    for i, r in enumerate(out):
        families.setdefault(_family(r), [])
        if r["p"] is not None:
            families[_family(r)].append(i)
    for idx in families.values():
        for i, q in zip(idx, holm([out[i]["p"] for i in idx])):
            out[i]["p_adjusted"] = float(q)
    for r in out:
        r["family_size"] = len(families[_family(r)])
        if r["p"] is None:
            r["p_adjusted"], r["verdict"] = None, ONE_RUN
        else:
            r["verdict"] = BETTER if r["p_adjusted"] < ALPHA else NOT_SIGNIFICANT
    return out


def verdicts(matrices: Sequence[ScoreMatrix], aggregates: pd.DataFrame | None = None, reps: int = aggregate.REPS,
             seed: int = aggregate.SEED) -> pd.DataFrame:  # fmt: skip
    """The :data:`VERDICT_FIELDS` table of :func:`correct` (:func:`comparisons`), with the effect sizes.

    Args:
        matrices: :func:`~mvbench.reports.aggregate.score_matrices`.
        aggregates: :func:`~mvbench.reports.aggregate.aggregate` of ``matrices`` and of their
            :func:`task_matrices` (the means and intervals shown; computed here when not given).
        reps, seed: the bootstrap of P(X > Y)'s interval, as :func:`~mvbench.reports.aggregate.improvement`'s.
    """
    if aggregates is None:
        aggregates = aggregate.aggregate([*matrices, *task_matrices(matrices)], reps, seed)
    means = {(*_family(a), a["condition"], a["tasks"], a["label"]): a for a in _rows(aggregates)}
    improvement = {}
    for task, ms in _groups(matrices):
        for r in _rows(aggregate.improvement(ms, reps, seed)):
            improvement[(*_family(r), r["condition"], task, r["x"], r["y"])] = r
    out = []
    for r in correct(comparisons(matrices)):
        key = (*_family(r), r["condition"])
        pi = improvement[(*key, r["task"], r["x"], r["y"])]
        row = {**r, "p_improvement": pi["p"], "p_improvement_low": pi["p_low"], "p_improvement_high": pi["p_high"]}
        for side in ("x", "y"):
            a = means[(*key, r["tasks"], r[side])]
            row |= {f"mean_{side}": a["mean"], f"mean_{side}_low": a["mean_low"], f"mean_{side}_high": a["mean_high"]}
        out.append(row)
    return aggregate._frame(out, VERDICT_FIELDS, ("n_runs_x", "n_runs_y", "n_tasks", "family_size"))

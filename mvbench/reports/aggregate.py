"""Aggregates over runs × tasks: IQM, mean, probability of improvement and performance profiles.

The unit of replication is the *run*: one pretraining draw of an encoder (its ``pretrain_seed``, or its
``weights_hash`` where no seed is recorded) with one policy ``seed``. A *task* is an env. An *encoder* is
its id, code version and pretraining budget (``pretrain_steps``). For each setting (:data:`SETTING_KEYS`),
evaluation condition (eval view + eval jitter) and encoder, the scores
form a runs × tasks matrix of per-run success rates; aggregates are taken over that matrix with the
stratified bootstrap of rliable (Agarwal et al., 2021), never over episodes pooled across runs::

    from mvbench.reports.aggregate import aggregate, improvement, profiles, run_scores, score_matrices
    from mvbench.reports.leaderboard import load_rows
    runs = run_scores(load_rows(["runs/eval"]))   # one row per (run, env, condition): {name}-runs.csv
    matrices = score_matrices(runs)                # the runs × tasks matrices, after the balance rule
    aggregate(matrices)                            # IQM and mean with 95% intervals: {name}-aggregate.csv
    improvement(matrices)                          # P(X > Y) per ordered encoder pair: {name}-improvement.csv
    profiles(matrices)                             # performance profiles: {name}-profiles.csv

Two scores per run: ``success`` (absolute) and ``relative``, the run's success divided by the same
run's in-view success in the same env (:func:`in_view`), so that an encoder that fails in view cannot
look robust. leaderboard/README.md (*Aggregates over runs*) defines every column and rule.

The point estimates are rliable's own (``rliable.metrics``). The bootstrap is rliable's stratified
bootstrap (runs resampled with replacement within each task, percentile interval) written out here
with numpy: ``rliable.library`` imports ``arch``, which does not import with pandas 3, it draws from
numpy's global random state whatever ``random_state`` it is given, and its per-resample Python loop
(one scipy Mann-Whitney call per task per resample) would take about an hour for the pairwise
probabilities of a ten-encoder table. The vectorised statistics equal rliable's (tests/test_aggregate.py
checks them against ``rliable.metrics``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from mvbench.storage import stable_hash

#: Bootstrap resamples per interval.
REPS = 2000
#: Seed of the bootstrap; each interval draws from its own generator, seeded by this and its key, so an
#: interval does not move when another encoder or condition joins the table.
SEED = 0
#: Coverage of every interval.
CONFIDENCE = 0.95
#: Thresholds of the performance profiles (k/20 exactly, so that a success of k/n compares exactly).
TAUS = tuple(k / 20 for k in range(21))
#: What one aggregate may pool over: runs of cells equal in all of these. Two settings never share a table.
SETTING_KEYS = ("protocol", "policy_version", "train_views", "train_jitter", "demos", "budget", "width", "quality",
                "harness_version", "split", "conditioning", "train_scene")  # fmt: skip
#: A setting's ``demos`` where each of its tasks has one demo count of its own and they differ (v2 sets each
#: task's count by its admission): the demo count is then a property of the task, so the tasks pool.
PER_TASK = "per task"
#: What a row older than these columns (result-row schema 6) was: every such cell ran on the test episodes, with
#: no camera conditioning, in the backend's fixed scene. Read so, such cells pool with new cells of those settings.
UNRECORDED = {"split": "test", "conditioning": "none", "train_scene": "fixed", "eval_scene": "fixed"}
#: The scores aggregated: absolute success, and success relative to the same run's in-view success.
SCORES = ("success", "relative")
#: The scores' titles in the Markdown.
SCORE_TITLES = {"success": "Success", "relative": "Success relative to the same run's in-view success"}
#: Said wherever an aggregate rests on one run.
ONE_DRAW = "one draw: intervals over one run are not a verdict"

_CONDITION = ("condition", "eval_view", "eval_jitter", "shift_deg", "in_distribution", "heldout")
#: Columns of ``{name}-runs.csv``: one row per (setting, encoder, run, env, condition).
RUN_FIELDS = (*SETTING_KEYS, "encoder", "encoder_version", "pretrain_steps", "label", "run", "pretrain_seed",
              "weights_hash", "seed", "env", *_CONDITION, "reference", "cells", "n", "successes", "success",
              "in_view_success", "relative")  # fmt: skip
#: Columns of ``{name}-aggregate.csv``: one row per (setting, score, condition, encoder).
AGGREGATE_FIELDS = (*SETTING_KEYS, "score", *_CONDITION, "label", "encoder", "encoder_version", "pretrain_steps",
                    "n_runs", "n_tasks", "tasks", "runs", "runs_dropped", "excluded_zero_in_view", "missing_in_view",
                    "iqm", "iqm_low", "iqm_high", "mean", "mean_low", "mean_high", "note")  # fmt: skip
#: Columns of ``{name}-improvement.csv``: one row per (setting, score, condition, ordered encoder pair).
IMPROVEMENT_FIELDS = (*SETTING_KEYS, "score", *_CONDITION, "x", "y", "n_runs_x", "n_runs_y", "n_tasks", "p", "p_low",
                      "p_high", "note")  # fmt: skip
#: Columns of ``{name}-profiles.csv``: one row per (setting, condition, encoder, threshold), success only.
PROFILE_FIELDS = (*SETTING_KEYS, *_CONDITION, "label", "n_runs", "n_tasks", "tau", "fraction", "fraction_low",
                  "fraction_high")  # fmt: skip


# ------------------------------------------------------------------------------------------ helpers


def _none(v: Any) -> Any:
    """None for every kind of missing value (None, NaN, pandas NA)."""
    if isinstance(v, np.generic):
        v = v.item()  # a plain number, so that keys and hashes do not depend on where a row came from
    if v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v)):
        return None
    return v


def _rows(cells: pd.DataFrame | Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    recs = cells.to_dict("records") if isinstance(cells, pd.DataFrame) else [dict(r) for r in cells]
    out = [{k: _none(v) for k, v in r.items()} for r in recs]
    for r in out:
        for k, default in UNRECORDED.items():
            if r.get(k) is None:
                r[k] = default
    return out


def task_demos(rows: list[dict[str, Any]]) -> None:
    """Make the demo count a task property where it is one: in rows equal in every setting key but ``demos``,
    when each env has exactly one demo count and the envs' counts differ, every row's ``demos`` becomes
    :data:`PER_TASK`, so that those tasks share a setting (and a pooled aggregate). Where an env has several
    counts (a demo ladder), the counts stay settings of their own. In place."""
    others = [k for k in SETTING_KEYS if k != "demos"]
    per_env: dict[tuple, dict[Any, set]] = {}
    for r in rows:
        per_env.setdefault(tuple(r.get(k) for k in others), {}).setdefault(r.get("env"), set()).add(r.get("demos"))
    pooled = {key for key, envs in per_env.items()
              if all(len(v) == 1 for v in envs.values()) and len(set().union(*envs.values())) > 1}  # fmt: skip
    for r in rows:
        if tuple(r.get(k) for k in others) in pooled:
            r["demos"] = PER_TASK


def _order(v: Any) -> tuple:
    """A sort key for a value that may be a number, a string or missing."""
    v = _none(v)
    if v is None:
        return (0, 0.0, "")
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
        return (1, float(v), "")
    return (2, 0.0, str(v))


def train_sets(train_views: Any) -> list[str]:
    """The view sets of a ``train_views`` value (``"front,left"`` -> ``["front", "left"]``)."""
    return [s for s in str(train_views or "").split(",") if s]


def in_view(train_views: Any, eval_view: Any, azimuth_offset: Any, eval_jitter: Any) -> bool:
    """Whether a cell is its run's in-view reference: the eval view is one of the train view sets, at
    azimuth offset 0, with eval jitter ``none`` (the nominal camera the policy was trained around)."""
    offset = _none(azimuth_offset)
    return (str(eval_view or "") in train_sets(train_views) and (offset is None or float(offset) == 0.0)
            and str(eval_jitter or "none") == "none")  # fmt: skip


def heldout(eval_jitter: Any) -> bool:
    """Whether an eval jitter preset is a held-out one (``small-heldout``: disjoint from training's range)."""
    return "heldout" in str(eval_jitter or "")


def shared(values: Iterable[Any]) -> Any:
    """The one value all of ``values`` share, or None when they differ or none is recorded."""
    seen = {_none(v) for v in values}
    return seen.pop() if len(seen) == 1 else None


def setting_text(setting: Mapping[str, Any]) -> str:
    """A setting in words, for titles: ``bc · train front · jitter small · 50 demos · 3000 steps · 64 px fast``."""
    s = {k: "?" if _none(setting.get(k)) is None else setting[k] for k in SETTING_KEYS}
    demos = "demos per task" if s["demos"] == PER_TASK else f"{s['demos']} demos"
    return (f"{s['protocol']} · train {s['train_views']} · train jitter {s['train_jitter']} · {demos} · "
            f"{s['budget']} steps · {s['width']} px {s['quality']} · policy {s['policy_version']} · "
            f"harness {s['harness_version']}"
            + "".join(f" · {k.replace('_', ' ')} {s[k]}" for k in ("split", "conditioning", "train_scene")
                      if s[k] not in ("?", UNRECORDED[k])))  # fmt: skip


# ---------------------------------------------------------------------------------------- run scores


def _run_label(r: Mapping[str, Any], pretrain_seed: Any) -> str:
    """``p1/s0``: pretraining seed 1, policy seed 0. ``fixed/s0``: an encoder with no checkpoint (``state``,
    ``pixels``, ``random-cnn``), whose weights follow from its config and the env alone, so that it has one draw
    across envs (its weights hash differs between envs whose state sizes differ). ``w3fa9c2e1d0b7/s0``: a
    checkpoint that records no pretraining seed."""
    if pretrain_seed is not None:
        draw = f"p{pretrain_seed}"
    elif "checkpoint" in r and r["checkpoint"] is None:
        draw = "fixed"
    else:
        draw = f"w{str(r.get('weights_hash') or '')[:12]}"
    return f"{draw}/s{r.get('seed')}"


def _of_weights(rows: Sequence[Mapping[str, Any]], field: str) -> dict[Any, int]:
    """The ``field`` (``pretrain_seed``, ``pretrain_steps``) of each weights hash that some row records one
    for (and only one), so that an older row of the same checkpoint, which lacks the column, joins it."""
    values: dict[Any, set] = {}
    for r in rows:
        if r.get(field) is not None:
            values.setdefault(r.get("weights_hash"), set()).add(int(r[field]))
    return {w: v.pop() for w, v in values.items() if len(v) == 1}


def _recorded(r: Mapping[str, Any], field: str, of_weights: Mapping[Any, int]) -> int | None:
    """The row's ``field``, or else the one its weights hash has in other rows (None: unknown)."""
    v = r.get(field)
    return int(v) if v is not None else of_weights.get(r.get("weights_hash"))


def run_scores(cells: pd.DataFrame | Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per (setting, encoder, run, env, condition), :data:`RUN_FIELDS`, sorted.

    Cells of the same run, env and condition (the same cell evaluated with another episode count) are one
    score: their episodes are pooled, and ``cells`` says how many. ``in_view_success`` is the run's success
    in its in-view reference cell(s) of the same env (:func:`in_view`; episodes pooled where training had
    several view sets); ``relative`` is ``success / in_view_success``, empty where the run has no in-view
    cell or its in-view success is 0. Two pretraining budgets (``pretrain_steps``) of one encoder are two
    encoders, never runs of one. ``label`` is the encoder id, with its code version and its budget where
    the setting holds several of them for one encoder.

    Args:
        cells: result rows (:func:`mvbench.reports.leaderboard.load_rows`, or dicts with the result-row columns).
    """
    rows = _rows(cells)
    task_demos(rows)
    seed_of, steps_of = _of_weights(rows, "pretrain_seed"), _of_weights(rows, "pretrain_steps")
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        pseed, steps = _recorded(r, "pretrain_seed", seed_of), _recorded(r, "pretrain_steps", steps_of)
        key = (*(r.get(k) for k in SETTING_KEYS), r.get("encoder"), r.get("encoder_version"), steps,
               _run_label(r, pseed), r.get("env"), r.get("eval_view"),
               r.get("eval_jitter") or "none", r.get("eval_scene"))  # fmt: skip
        groups.setdefault(key, []).append({**r, "pretrain_seed": pseed})
    out = []
    for key, cs in groups.items():
        setting = dict(zip(SETTING_KEYS, key))
        encoder, version, steps, run, env, eval_view, eval_jitter, eval_scene = key[len(SETTING_KEYS) :]
        scene = "" if eval_scene == "fixed" else f" / {eval_scene}"  # cells in other scenes: conditions apart
        n = sum(int(c.get("n") or 0) for c in cs)
        k = sum(int(c.get("successes") or 0) for c in cs)
        shifts = [float(c["shift_deg"]) for c in cs if c.get("shift_deg") is not None]
        out.append({**setting, "encoder": encoder, "encoder_version": version, "pretrain_steps": steps, "run": run,
                    "pretrain_seed": cs[0]["pretrain_seed"], "seed": cs[0].get("seed"),
                    "weights_hash": ",".join(sorted({str(c.get("weights_hash")) for c in cs})), "env": env,
                    "condition": f"{eval_view} / {eval_jitter}{scene}", "eval_view": eval_view, "eval_jitter": eval_jitter,
                    "shift_deg": math.fsum(shifts) / len(shifts) if shifts else None,
                    "in_distribution": shared(c.get("in_distribution") for c in cs), "heldout": heldout(eval_jitter),
                    "reference": all(in_view(c.get("train_views"), eval_view, c.get("azimuth_offset"), eval_jitter)
                                     for c in cs),
                    "cells": len(cs), "n": n, "successes": k, "success": k / n if n else None})  # fmt: skip
    _add_relative(out)
    _add_labels(out)
    out.sort(key=_run_key(out))
    frame = pd.DataFrame.from_records(out, columns=list(RUN_FIELDS))
    for c in ("pretrain_steps", "pretrain_seed", "seed", "demos", "budget", "width", "harness_version", "cells", "n",
              "successes"):
        _as_int(frame, c)
    for c in ("shift_deg", "success", "in_view_success", "relative"):
        frame[c] = frame[c].astype("float64")
    return frame


def _run_id(r: Mapping[str, Any]) -> tuple:
    return (*(r.get(k) for k in SETTING_KEYS), r["encoder"], r["encoder_version"], r["pretrain_steps"], r["run"],
            r["env"])  # fmt: skip


def _add_relative(recs: list[dict[str, Any]]) -> None:
    """Each run's in-view success (pooled over its reference cells in the env) and its relative score."""
    ref: dict[tuple, list[int]] = {}
    for r in recs:
        if r["reference"] and r["n"]:
            acc = ref.setdefault(_run_id(r), [0, 0])
            acc[0] += r["successes"]
            acc[1] += r["n"]
    for r in recs:
        k, n = ref.get(_run_id(r), (0, 0))
        r["in_view_success"] = k / n if n else None
        ok = r["in_view_success"] and r["success"] is not None
        r["relative"] = r["success"] / r["in_view_success"] if ok else None


def _add_labels(recs: list[dict[str, Any]]) -> None:
    """Each row's ``label``: the encoder id, plus its code version and its pretraining budget where its
    setting holds several of them for that encoder (``vipila (600 steps)``; ``? steps``: not recorded)."""
    seen: dict[tuple, tuple[set, set]] = {}
    for r in recs:
        versions, budgets = seen.setdefault((*(r.get(k) for k in SETTING_KEYS), r["encoder"]), (set(), set()))
        versions.add(r["encoder_version"])
        budgets.add(r["pretrain_steps"])
    for r in recs:
        versions, budgets = seen[(*(r.get(k) for k in SETTING_KEYS), r["encoder"])]
        parts = [str(r["encoder_version"])] if len(versions) > 1 else []
        if len(budgets) > 1:
            parts.append(f"{'?' if r['pretrain_steps'] is None else r['pretrain_steps']} steps")
        r["label"] = f"{r['encoder']} ({', '.join(parts)})" if parts else str(r["encoder"])


def _condition_shift(recs: Sequence[Mapping[str, Any]]) -> dict[tuple, float]:
    """The mean ``shift_deg`` of each (setting, condition), over all its rows."""
    acc: dict[tuple, list[float]] = {}
    for r in recs:
        key = (*(r.get(k) for k in SETTING_KEYS), r["condition"])
        acc.setdefault(key, [])
        if _none(r.get("shift_deg")) is not None:
            acc[key].append(float(r["shift_deg"]))
    return {k: (math.fsum(v) / len(v) if v else math.inf) for k, v in acc.items()}


def _run_key(recs: Sequence[Mapping[str, Any]]):
    """Rows in setting order, then encoder label, then condition by shift (held-out jitter after the
    nominal one at the same shift), then env and run."""
    shift = _condition_shift(recs)

    def key(r: Mapping[str, Any]) -> tuple:
        setting = tuple(r.get(k) for k in SETTING_KEYS)
        return (tuple(map(_order, setting)), str(r["label"]), shift[(*setting, r["condition"])],
                bool(r["heldout"]), str(r["condition"]), str(r["env"]), _order(r["pretrain_seed"]), str(r["run"]))

    return key


# ------------------------------------------------------------------------------------ score matrices


@dataclass(frozen=True, eq=False)
class ScoreMatrix:
    """The runs × tasks scores of one encoder in one (setting, condition), after the balance rule.

    ``values`` is None when the encoder is skipped there; ``note`` says why, and what was left out.
    """

    setting: dict[str, Any]
    """The :data:`SETTING_KEYS` values."""
    score: str
    """``success`` or ``relative``."""
    condition: dict[str, Any]
    """``condition``, ``eval_view``, ``eval_jitter``, ``shift_deg`` (mean over the condition's cells),
    ``in_distribution`` (True or False when all its cells say so, else None) and ``heldout``."""
    label: str
    encoder: str
    encoder_version: str
    pretrain_steps: int | None
    """The pretraining budget (None: not recorded, or nothing pretrained)."""
    tasks: tuple[str, ...]
    """The condition's envs in this setting (every encoder's matrix has all of them, or is skipped)."""
    runs: tuple[str, ...]
    """The runs kept (rows of ``values``)."""
    values: np.ndarray | None
    """Shape ``(len(runs), len(tasks))``."""
    runs_dropped: tuple[str, ...]
    """Runs with a score in some of the tasks but not all (dropped by the balance rule)."""
    excluded_zero_in_view: int
    """(relative) run-task scores left out because the run's in-view success there is 0."""
    missing_in_view: int
    """(relative) run-task scores left out because the run has no in-view cell there."""
    note: str
    task: str | None = None
    """The one task of a matrix restricted to it (:func:`mvbench.reports.verdicts.task_matrices`; ``tasks`` is
    then that task alone); None for the matrix of all the condition's tasks."""


def score_matrices(runs: pd.DataFrame) -> list[ScoreMatrix]:
    """The runs × tasks matrices of every (setting, condition, encoder, score), in table order.

    The balance rule (rliable needs the same runs in every task): the tasks of a (setting, condition) are
    the envs any encoder was evaluated on there; an encoder without cells in one of them is skipped; of
    the rest, only runs with a score in every task are kept (*common runs*), and the dropped ones are
    named; no run left means skipped. Nothing is truncated silently: every skip and drop is in ``note``.
    ``relative`` matrices are made for conditions other than the in-view reference itself.

    Args:
        runs: the :func:`run_scores` table.
    """
    recs = _rows(runs)
    shift = _condition_shift(recs)
    blocks: dict[tuple, list[dict[str, Any]]] = {}
    for r in recs:  # already in table order
        blocks.setdefault((*(r.get(k) for k in SETTING_KEYS), r["condition"]), []).append(r)
    order = sorted(blocks, key=lambda b: (tuple(map(_order, b[:-1])), shift[b], bool(blocks[b][0]["heldout"]), b[-1]))
    out = []
    for block in order:
        rs = blocks[block]
        setting = dict(zip(SETTING_KEYS, block[:-1]))
        tasks = tuple(sorted({str(r["env"]) for r in rs}))
        cond = {"condition": block[-1], "eval_view": rs[0]["eval_view"], "eval_jitter": rs[0]["eval_jitter"],
                "shift_deg": None if math.isinf(shift[block]) else shift[block],
                "in_distribution": shared(r["in_distribution"] for r in rs), "heldout": bool(rs[0]["heldout"])}
        scores = SCORES[:1] if all(r["reference"] for r in rs) else SCORES
        for label in sorted({str(r["label"]) for r in rs}):
            mine = [r for r in rs if r["label"] == label]
            for score in scores:
                out.append(_matrix(setting, score, cond, label, mine, tasks))
    return out


def _matrix(setting: dict, score: str, cond: dict, label: str, rs: list[dict], tasks: tuple[str, ...]) -> ScoreMatrix:
    zero = sum(1 for r in rs if r["in_view_success"] == 0) if score == "relative" else 0
    missing = sum(1 for r in rs if r["in_view_success"] is None) if score == "relative" else 0
    by_task: dict[str, dict[str, float]] = {t: {} for t in tasks}
    for r in rs:
        if r[score] is not None:
            by_task[str(r["env"])][str(r["run"])] = float(r[score])
    seen = {run for t in tasks for run in by_task[t]}
    kept = tuple(sorted(set.intersection(*(set(by_task[t]) for t in tasks)), key=_run_order(rs)))
    dropped = tuple(sorted(seen - set(kept), key=_run_order(rs)))
    notes = []
    absent = [t for t in tasks if t not in {str(r["env"]) for r in rs}]
    if absent:
        notes.append(f"skipped: no cells in task(s) {', '.join(absent)}")
        kept, dropped = (), ()
    elif not kept:
        notes.append("skipped: no run has a score in every task" if seen else "skipped: no run has a score")
    if dropped:
        notes.append(f"dropped {len(dropped)} run(s) without a score in every task: {', '.join(dropped)}")
    if zero:
        notes.append(f"excluded {zero} run-task score(s) with in-view success 0 (relative undefined)")
    if missing:
        notes.append(f"excluded {missing} run-task score(s) without an in-view cell")
    if len(kept) == 1:
        notes.append(ONE_DRAW)
    values = np.array([[by_task[t][run] for t in tasks] for run in kept], dtype=float) if kept else None
    return ScoreMatrix(setting=setting, score=score, condition=cond, label=label, encoder=str(rs[0]["encoder"]),
                       encoder_version=str(rs[0]["encoder_version"]), pretrain_steps=rs[0]["pretrain_steps"],
                       tasks=tasks, runs=kept, values=values,
                       runs_dropped=dropped, excluded_zero_in_view=zero, missing_in_view=missing,
                       note="; ".join(notes))  # fmt: skip


def _run_order(rs: Sequence[Mapping[str, Any]]):
    seed_of = {str(r["run"]): (_order(r["pretrain_seed"]), _order(r["seed"])) for r in rs}
    return lambda run: (*seed_of.get(run, ((0, 0.0, ""), (0, 0.0, ""))), run)


# ------------------------------------------------------------------------------------------ bootstrap


def _rng(seed: int, *key: Any) -> np.random.Generator:
    """A generator of its own for one interval, from the bootstrap seed and what the interval is of."""
    return np.random.default_rng([int(seed), int(stable_hash([str(k) for k in key]), 16)])


def _resample(values: np.ndarray, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``reps`` stratified resamples ``(reps, runs, tasks)``: runs drawn with replacement within each task."""
    runs, tasks = values.shape
    idx = rng.integers(0, runs, size=(reps, runs, tasks))
    return values[idx, np.arange(tasks)]


def _interval(stats: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval of bootstrap statistics (along axis 0), as rliable's ``method='percentile'``."""
    lo, hi = np.percentile(stats, [50 * (1 - CONFIDENCE), 50 * (1 + CONFIDENCE)], axis=0)
    return lo, hi


def _iqm(x: np.ndarray) -> np.ndarray:
    """IQM of each resample ``(reps, runs, tasks)``: the 25% trimmed mean of its runs × tasks scores."""
    import scipy.stats

    return scipy.stats.trim_mean(x.reshape(len(x), -1), 0.25, axis=1)


def _mean(x: np.ndarray) -> np.ndarray:
    """Mean over tasks of the mean over runs, of each resample (rliable's ``aggregate_mean``)."""
    return x.mean(axis=1).mean(axis=1)


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of each pair of resamples ``(reps, runs_x, tasks)``, ``(reps, runs_y, tasks)``: per task the
    mean over run pairs of [x > y] + ½[x = y] (the Mann-Whitney U over nx·ny), averaged over tasks."""
    # [x > y] + ½[x = y] is (1 + sign(x − y)) / 2; every task has nx·ny pairs, so one mean covers both averages.
    return 0.5 + 0.5 * np.sign(x[:, :, None, :] - y[:, None, :, :]).mean(axis=(1, 2, 3))


def _profile(x: np.ndarray) -> np.ndarray:
    """Fraction of runs × tasks scores above each of :data:`TAUS`, per resample: ``(reps, len(TAUS))``."""
    return (x[..., None] > np.asarray(TAUS)).mean(axis=(1, 2))


def _keys(m: ScoreMatrix) -> dict[str, Any]:
    return {**m.setting, "score": m.score, **m.condition}


def _stream(m: ScoreMatrix) -> tuple:
    """What a matrix's bootstrap generators are keyed by (a task's matrix has its own)."""
    return (m.setting, m.score, m.condition["condition"], *(() if m.task is None else (m.task,)))


def aggregate(matrices: Sequence[ScoreMatrix], reps: int = REPS, seed: int = SEED) -> pd.DataFrame:
    """IQM and mean of each matrix with stratified-bootstrap :data:`CONFIDENCE` intervals, :data:`AGGREGATE_FIELDS`.

    The point estimates are ``rliable.metrics.aggregate_iqm`` and ``aggregate_mean``; a skipped matrix
    has a row with empty numbers and its ``note``.
    """
    from rliable import metrics

    out = []
    for m in matrices:
        row = {**_keys(m), "label": m.label, "encoder": m.encoder, "encoder_version": m.encoder_version,
               "pretrain_steps": m.pretrain_steps, "n_runs": len(m.runs), "n_tasks": len(m.tasks),
               "tasks": ";".join(m.tasks), "runs": ";".join(m.runs),
               "runs_dropped": len(m.runs_dropped), "excluded_zero_in_view": m.excluded_zero_in_view,
               "missing_in_view": m.missing_in_view, "note": m.note}  # fmt: skip
        if m.values is not None:
            boot = _resample(m.values, reps, _rng(seed, *_stream(m), m.label))
            for name, point, stat in (("iqm", metrics.aggregate_iqm, _iqm), ("mean", metrics.aggregate_mean, _mean)):
                lo, hi = _interval(stat(boot))
                row |= {name: float(point(m.values)), f"{name}_low": float(lo), f"{name}_high": float(hi)}
        out.append(row)
    return _frame(out, AGGREGATE_FIELDS, ("pretrain_steps", "n_runs", "n_tasks", "runs_dropped",
                                          "excluded_zero_in_view", "missing_in_view"))  # fmt: skip


def improvement(matrices: Sequence[ScoreMatrix], reps: int = REPS, seed: int = SEED) -> pd.DataFrame:
    """Probability of improvement P(X > Y) for each ordered pair of encoders aggregated in the same
    (setting, score, condition) (and task, for matrices restricted to one), with its stratified-bootstrap
    interval, :data:`IMPROVEMENT_FIELDS`.

    P(X > Y) is rliable's ``metrics.probability_of_improvement``: per task, the probability that a random
    run of X scores above a random run of Y (ties count half), averaged over tasks. X and Y are resampled
    independently within each task; P(Y > X) is 1 − P(X > Y) on the same resamples, so the two rows'
    intervals mirror each other.
    """
    from rliable import metrics

    groups: dict[tuple, list[ScoreMatrix]] = {}
    for m in matrices:
        if m.values is not None:
            groups.setdefault((tuple(_keys(m).items()), m.task), []).append(m)
    out = []
    for ms in groups.values():
        for i, x in enumerate(ms):
            for y in ms[i + 1 :]:
                rng = _rng(seed, *_stream(x), x.label, y.label)
                bx, by = _resample(x.values, reps, rng), _resample(y.values, reps, rng)
                p = float(metrics.probability_of_improvement(x.values, y.values))
                lo, hi = _interval(_improvement(bx, by))
                note = ONE_DRAW if min(len(x.runs), len(y.runs)) == 1 else ""
                common = {**_keys(x), "n_tasks": len(x.tasks), "note": note}
                out.append({**common, "x": x.label, "y": y.label, "n_runs_x": len(x.runs), "n_runs_y": len(y.runs),
                            "p": p, "p_low": float(lo), "p_high": float(hi)})  # fmt: skip
                out.append({**common, "x": y.label, "y": x.label, "n_runs_x": len(y.runs), "n_runs_y": len(x.runs),
                            "p": 1.0 - p, "p_low": float(1.0 - hi), "p_high": float(1.0 - lo)})  # fmt: skip
    return _frame(out, IMPROVEMENT_FIELDS, ("n_runs_x", "n_runs_y", "n_tasks"))


def profiles(matrices: Sequence[ScoreMatrix], reps: int = REPS, seed: int = SEED) -> pd.DataFrame:
    """Performance profiles of success: for each threshold τ in :data:`TAUS`, the fraction of an encoder's
    runs × tasks scores above τ (rliable's score distribution), with its stratified-bootstrap interval,
    :data:`PROFILE_FIELDS`."""
    out = []
    for m in matrices:
        if m.score != "success" or m.values is None:
            continue
        point = _profile(m.values[None])[0]
        lo, hi = _interval(_profile(_resample(m.values, reps, _rng(seed, m.setting, "profile", m.condition["condition"],
                                                                      m.label))))  # fmt: skip
        for tau, f, a, b in zip(TAUS, point, lo, hi):
            out.append({**m.setting, **m.condition, "label": m.label, "n_runs": len(m.runs), "n_tasks": len(m.tasks),
                        "tau": tau, "fraction": float(f), "fraction_low": float(a), "fraction_high": float(b)})  # fmt: skip
    return _frame(out, PROFILE_FIELDS, ("n_runs", "n_tasks"))


def _frame(rows: list[dict[str, Any]], fields: Sequence[str], ints: Iterable[str]) -> pd.DataFrame:
    frame = pd.DataFrame.from_records(rows, columns=list(fields))
    for c in (*ints, "demos", "budget", "width", "harness_version"):
        _as_int(frame, c)
    return frame


def _as_int(frame: pd.DataFrame, column: str) -> None:
    """Integers as pandas' nullable Int64, in place; a ``demos`` column that holds :data:`PER_TASK` stays text."""
    if not (frame[column] == PER_TASK).any():
        frame[column] = frame[column].astype("Int64")


# ------------------------------------------------------------------------------------------- Markdown


def _fmt(v: Any) -> str:
    return "—" if _none(v) is None else f"{float(v):.2f}"


def to_markdown(aggregates: pd.DataFrame, name: str = "results") -> str:
    """The ``## Aggregates over runs`` section of ``{name}.md``: per setting, a table of IQM [95% interval]
    per encoder and condition, for success and for relative success, with every note below it. A table whose
    matrices differ in shape (5 runs × 3 tasks beside 1 × 3) shows means instead, and says why."""
    recs = _rows(aggregates)
    out = ["## Aggregates over runs", "",
           "A *run* is one pretraining draw of an encoder (its pretraining seed; `fixed` for an encoder with no "
           "checkpoint; else its weights hash) with one policy seed; a *task* is an env. Each entry is the IQM "
           "(interquartile mean; the mean where the encoders' matrices differ in shape) of an encoder's runs × tasks "
           "matrix of per-run success rates in one condition (eval view / eval jitter), with "
           f"its stratified-bootstrap {CONFIDENCE:.0%} interval ({REPS} resamples of the runs within each task, seed "
           f"{SEED}); episodes of different runs are never pooled. *Relative* divides each run's success by the same "
           "run's in-view success in the same env. Means, probabilities of improvement and performance profiles: "
           f"`{name}-aggregate.csv`, `{name}-improvement.csv`, `{name}-profiles.csv`; per-run scores: `{name}-runs.csv`; "
           "definitions: leaderboard/README.md, *Aggregates over runs*."]  # fmt: skip
    settings: dict[tuple, list[dict[str, Any]]] = {}
    for r in recs:
        settings.setdefault(tuple(r.get(k) for k in SETTING_KEYS), []).append(r)
    for key, rs in settings.items():
        out += ["", f"### {setting_text(dict(zip(SETTING_KEYS, key)))}"]
        one = sorted({r["label"] for r in rs if r["n_runs"] == 1})
        if one:
            labels = sorted({r["label"] for r in rs})
            who = "every encoder here has one run" if one == labels else f"one run: {', '.join(one)}"
            out += ["", f"**{ONE_DRAW}** ({who})."]
        for score, title in SCORE_TITLES.items():
            part = [r for r in rs if r["score"] == score]
            if part:
                metric, why = ("iqm", "IQM") if len(shapes(part)) <= 1 else ("mean", f"mean ({_not_iqm(part)})")
                out += ["", f"{title}, {why} [{CONFIDENCE:.0%} interval]:", "", *_table(part, metric)]
        notes = [f"- {r['label']}, `{r['condition']}`, {r['score']}: {r['note']}" for r in rs
                 if r["note"] and r["note"] != ONE_DRAW]  # fmt: skip
        if notes:
            out += ["", "Notes:", "", *(n.replace(f"; {ONE_DRAW}", "") for n in notes)]
        if any(r["in_distribution"] for r in rs):
            out += ["", "† in distribution: the condition's viewpoints can be ones the policy was trained on."]
    return "\n".join(out) + "\n"


def shapes(rs: Iterable[Mapping[str, Any]]) -> list[tuple[int, int]]:
    """The (runs, tasks) shapes of the aggregate rows with a value, largest first."""
    return sorted({(int(r["n_runs"]), int(r["n_tasks"])) for r in rs if _none(r["mean"]) is not None}, reverse=True)


def _not_iqm(rs: Iterable[Mapping[str, Any]]) -> str:
    """Why a table of aggregate rows shows means: their matrices differ in shape."""
    sizes = " and ".join(f"{a} × {b}" for a, b in shapes(rs))
    return (f"not IQM: the matrices differ in shape, {sizes} runs × tasks, and an IQM trims a quarter of each end "
            "of however many scores its matrix has, so IQMs of different shapes do not compare")  # fmt: skip


def condition_head(r: Mapping[str, Any]) -> str:
    """A condition as a Markdown column header: ``front@+30 † (30°)`` (``†``: in distribution)."""
    mark = " †" if r["in_distribution"] else ""
    shift = "?" if _none(r["shift_deg"]) is None else f"{float(r['shift_deg']):.0f}°"
    return f"{r['condition']}{mark} ({shift})".replace("|", "\\|")


def _table(rs: list[dict[str, Any]], metric: str = "iqm") -> list[str]:
    conds: dict[str, dict[str, Any]] = {}
    for r in rs:
        conds.setdefault(r["condition"], r)
    heads = [condition_head(r) for r in conds.values()]
    lines = ["| encoder | runs × tasks | " + " | ".join(heads) + " |", "|---|---:|" + "---:|" * len(conds)]
    for label in dict.fromkeys(r["label"] for r in rs):
        mine = {r["condition"]: r for r in rs if r["label"] == label}
        size = max((int(r["n_runs"]), int(r["n_tasks"])) for r in mine.values())
        vals = []
        for c in conds:
            r = mine.get(c)
            if r is None:
                vals.append("—")
            elif r[metric] is None:
                vals.append("skipped")
            else:
                runs = "" if (int(r["n_runs"]), int(r["n_tasks"])) == size else f" ({r['n_runs']} runs)"
                vals.append(f"{_fmt(r[metric])} [{_fmt(r[f'{metric}_low'])}, {_fmt(r[f'{metric}_high'])}]{runs}")
        lines.append(f"| {label} | {size[0]} × {size[1]} | " + " | ".join(vals) + " |")
    return lines

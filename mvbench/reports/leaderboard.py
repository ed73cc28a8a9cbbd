"""The leaderboard: CSV, Markdown and plots derived from per-cell result files, never edited by hand.

Every evaluation cell leaves one row in ``DIR/cells/<cell_hash>.json`` (:mod:`mvbench.evaluation.results`).
This module reads those rows, pools the seeds of each configuration, adds the aggregates over runs
of :mod:`mvbench.reports.aggregate` (IQM, mean, probability of improvement, performance profiles; runs are
never pooled as episodes), and writes the tables, and the plots of :mod:`mvbench.reports.leaderboard_plots`, that
``leaderboard/README.md`` documents column by column::

    from mvbench.reports.leaderboard import write_leaderboard, format_table, load_rows
    write_leaderboard(["runs/eval"], "leaderboard/")   # results.csv, results-summary.csv, results.md, PNGs
    print(format_table(load_rows(["runs/eval"])))      # the cross-view table ``mvbench evaluate`` prints

The headline number of a cell is the success of the policy's final checkpoint at the cell's fixed
budget, as the harness wrote it; nothing here picks a best checkpoint or a best seed.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from mvbench import checks
from mvbench.errors import MvbenchError

#: The configuration a summary row pools seeds over: everything but the seed (and the episode count)
from mvbench.evaluation.results import CELLS, ROW_FIELDS, read_rows, wilson
from mvbench.reports import aggregate, archive, off_view, task_metrics, verdicts, verdicts_text
from mvbench.reports.aggregate import shared as _shared
from mvbench.reports.leaderboard_plots import _heatmap, _interval_plot, _profile_plot, _shift_plot
from mvbench.reports.leaderboard_rows import (
    _PER_ENCODER,
    _TABLE_EXTRAS,
    _checkpoint_fields,
    _columns,
    _isna,
    _n,
    _records,
    _row_key,
    _s,
    _short,
    _varying,
)
from mvbench.storage import stable_hash, write_atomic

#: that the cell hash covers, so cells of another image size, render quality or code version never pool.
GROUP_KEYS = ("env", "encoder", "weights_hash", "encoder_version", "protocol", "policy_version", "train_views",
              "train_jitter", "eval_view", "eval_jitter", "width", "quality", "azimuth_offset", "demos", "budget",
              "harness_version")  # fmt: skip

#: The columns of ``<name>-summary.csv``, in order.
SUMMARY_FIELDS = ("env", "encoder", "weights_hash", "encoder_version", "protocol", "policy_version", "train_views",
                  "train_jitter", "eval_view", "eval_jitter", "width", "quality", "azimuth_offset", "shift_deg",
                  "demos", "budget", "harness_version", "seeds", "n_seeds", "cells", "n", "successes", "success",
                  "ci_low", "ci_high", "success_seed_std", "in_distribution", "pretrain_seed")  # fmt: skip

_FLOAT_FIELDS = ("azimuth_offset", "shift_deg", "success", "ci_low", "ci_high", "auc", "max", "last4",
                 "mean_length", "wall_s")  # fmt: skip
_INT_FIELDS = ("seed", "pretrain_seed", "pretrain_steps", "demos", "budget", "width", "n", "successes", "harness_version", "schema")
_BOOL_FIELDS = ("in_distribution",)
_STR_FIELDS = ("env", "env_version", "encoder", "weights_hash", "encoder_version", "protocol", "policy_version",
               "train_views", "eval_view", "train_jitter", "eval_jitter", "quality", "mvbench_version", "git_sha",
               "cpu_model", "cpu_capability", "config_hash", "cell_hash", "date")  # fmt: skip
_MISSING = "—"


# --------------------------------------------------------------------------------------------- reading


def _as_dirs(dirs: str | os.PathLike | Iterable[str | os.PathLike]) -> list[Path]:
    if isinstance(dirs, (str, os.PathLike)):
        dirs = [dirs]
    return [Path(d) for d in dirs]


def _clean(row: Mapping[str, Any]) -> dict[str, Any]:
    """One row with its numbers as numbers (30 and 30.0 are one offset) and null as None."""
    out = dict(row)
    for fields, cast in ((_FLOAT_FIELDS, float), (_INT_FIELDS, int), (_STR_FIELDS, str), (_BOOL_FIELDS, bool)):
        for k in fields:
            v = out.get(k)
            out[k] = None if v is None else cast(v)
    return out


def _check_cell_files(paths: Sequence[Path]) -> None:
    """Refuse a cell file that is not a JSON object. Cells are written atomically, so such a file was
    damaged or put there by hand; skipping it would silently drop a cell from the tables."""
    for root in paths:
        if archive.is_archive(root):
            continue  # archive.iter_cells refuses such a line itself
        for path in sorted((root / CELLS).glob("*.json")):
            try:
                row = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise MvbenchError(f"result cell {str(path)!r} is not readable JSON ({exc}); delete it and re-run "
                                   "mvbench evaluate to recompute it") from None  # fmt: skip
            if not isinstance(row, dict):
                raise MvbenchError(f"result cell {str(path)!r} holds a JSON {type(row).__name__}, not a result row; "
                                   "delete it and re-run mvbench evaluate")  # fmt: skip


def _read(paths: Sequence[Path]) -> list[dict[str, Any]]:
    """The finished cells of results directories and cells archives, each cell once (the first path wins)."""
    rows: dict[str, dict[str, Any]] = {}
    for path in paths:
        for row in archive.finished_rows(path) if archive.is_archive(path) else read_rows([path]):
            rows.setdefault(row["cell_hash"], row)
    return list(rows.values())


def load_rows(dirs: str | os.PathLike | Iterable[str | os.PathLike]) -> pd.DataFrame:
    """Every finished cell under the results directories, one row per cell (by hash), sorted.

    Each of ``dirs`` is a results directory (``DIR/cells/*.json``) or a cells archive (``*.jsonl.gz``,
    :mod:`mvbench.reports.archive`), which reads as the directory it was packed from. The columns are
    :data:`~mvbench.evaluation.results.ROW_FIELDS` in order, then any extra keys the rows carry (a nested
    ``config``, a ``curve``), sorted by name. A cell found in several directories counts once (the first
    directory given wins).

    Raises:
        MvbenchError: a directory does not exist, or none holds a finished result cell.
    """
    paths = _as_dirs(dirs)
    if not paths:
        raise MvbenchError("no results directories given")
    missing = [str(p) for p in paths if not p.is_dir() and not archive.is_archive(p)]
    if missing:
        raise MvbenchError(f"results directory (or cells archive, *{archive.SUFFIX}) does not exist: "
                           f"{', '.join(missing)}")
    _check_cell_files(paths)
    rows = [_clean(r) for r in _read(paths)]
    if not rows:
        raise MvbenchError(
            f"no finished result cells under {', '.join(str(p) for p in paths)} (looked for DIR/cells/*.json "
            f"and cells archives *{archive.SUFFIX})"
        )
    rows.sort(key=_row_key)
    extras = sorted({k for r in rows for k in r} - set(ROW_FIELDS))
    df = pd.DataFrame.from_records(rows, columns=[*ROW_FIELDS, *extras])
    return _typed(df, ROW_FIELDS)


def _typed(df: pd.DataFrame, fields: Sequence[str]) -> pd.DataFrame:
    for k in fields:
        if k in _INT_FIELDS and k in df:
            df[k] = df[k].astype("Int64")
        elif k in _FLOAT_FIELDS and k in df:
            df[k] = df[k].astype("float64")
    return df.reset_index(drop=True)


# ------------------------------------------------------------------------------------------- summary


def summarise(df: pd.DataFrame | Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """Pool the seeds of each configuration (:data:`GROUP_KEYS`) into one row (:data:`SUMMARY_FIELDS`).

    ``n`` and ``successes`` are summed over the seeds' cells and the Wilson interval is taken of the
    pooled counts, which treats all episodes as one binomial sample (an approximation: it ignores
    seed-to-seed variation of the policy; ``success_seed_std`` shows that spread, NaN for one seed).
    ``shift_deg`` is the mean over the cells (the same for every seed in practice); ``in_distribution``
    and ``pretrain_seed`` are the value the cells share (empty where they differ or none is recorded).
    """
    rows = [_clean(r) for r in _records(df)]
    metrics = task_metrics.metric_names(rows)
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in GROUP_KEYS), []).append(r)
    out = []
    for key, cells in groups.items():
        n = sum(c["n"] or 0 for c in cells)
        k = sum(c["successes"] or 0 for c in cells)
        per_seed: dict[Any, list[int]] = {}
        for c in cells:
            acc = per_seed.setdefault(c["seed"], [0, 0])
            acc[0] += c["successes"] or 0
            acc[1] += c["n"] or 0
        seeds = sorted(per_seed, key=_n)
        rates = [per_seed[s][0] / per_seed[s][1] for s in seeds if per_seed[s][1] > 0]
        std = pd.Series(rates, dtype="float64").std(ddof=1) if len(rates) > 1 else math.nan
        shifts = [c["shift_deg"] for c in cells if c["shift_deg"] is not None]
        lo, hi = wilson(k, n)
        out.append({**dict(zip(GROUP_KEYS, key)), "shift_deg": math.fsum(shifts) / len(shifts) if shifts else None,
                    "seeds": ",".join(_s(s) for s in seeds), "n_seeds": len(seeds), "cells": len(cells), "n": n,
                    "successes": k, "success": k / n if n else math.nan, "ci_low": lo, "ci_high": hi,
                    "success_seed_std": std, "in_distribution": _shared(c["in_distribution"] for c in cells),
                    "pretrain_seed": _shared(c["pretrain_seed"] for c in cells),
                    **{m: task_metrics.pooled(cells, m) for m in metrics}})  # fmt: skip
    out.sort(key=_row_key)
    frame = pd.DataFrame.from_records(out, columns=[*SUMMARY_FIELDS, *metrics])
    frame = _typed(frame, SUMMARY_FIELDS)
    for c in ("n_seeds", "cells", "pretrain_seed"):
        frame[c] = frame[c].astype("Int64")
    frame["success_seed_std"] = frame["success_seed_std"].astype("float64")
    return frame


def _summary_records(data: pd.DataFrame | Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Summary rows from cell rows or from an existing summary."""
    if isinstance(data, pd.DataFrame):
        is_summary = "n_seeds" in data.columns
    else:
        data = list(data)
        is_summary = bool(data) and "n_seeds" in data[0]
    return _records(data if is_summary else summarise(data))


# -------------------------------------------------------------------------------------- text helpers


def _fmt(v: Any) -> str:
    return _MISSING if _isna(v) else f"{float(v):.2f}"


def _deg(values: Iterable[Any]) -> str:
    vals = sorted({round(float(v), 1) for v in values if not _isna(v)})
    if not vals:
        return "?"
    if len(vals) == 1:
        return f"{vals[0]:g}°"
    return f"{vals[0]:g}–{vals[-1]:g}°"


def _labels(recs: Sequence[Mapping[str, Any]]) -> list[str]:
    """The row label of each row of one table: the encoder id, with what tells its rows apart where that
    encoder has several: its pretraining seed (in place of the weights hash where each seed has one
    checkpoint), its weights hash, its code version."""
    mine: dict[str, list[Mapping[str, Any]]] = {}
    for r in recs:
        mine.setdefault(_s(r["encoder"]), []).append(r)
    fields = {enc: _checkpoint_fields(rs) for enc, rs in mine.items()}

    def part(r: Mapping[str, Any], f: str) -> str:
        return f"pretrain seed {_s(r.get(f)) or '?'}" if f == "pretrain_seed" else _short(f, r.get(f))

    out = []
    for r in recs:
        own = [part(r, f) for f in fields[_s(r["encoder"])]]
        out.append(f"{_s(r['encoder'])} ({', '.join(own)})" if own else _s(r["encoder"]))
    return out


def _extras_text(r: Mapping[str, Any]) -> str:
    return (f"train jitter `{_s(r['train_jitter'])}`, eval jitter `{_s(r['eval_jitter'])}`, "
            f"{_s(r['demos'])} demos, budget {_s(r['budget'])} steps, {_s(r.get('width'))} px "
            f"`{_s(r.get('quality'))}` quality; code: policy `{_s(r.get('policy_version'))}`, "
            f"harness {_s(r.get('harness_version'))}")  # fmt: skip


# ------------------------------------------------------------------------------------- format_table


def format_table(data: pd.DataFrame | Iterable[Mapping[str, Any]], width: int = 100) -> str:
    """A plain-text cross-view table, one block per env, for printing after ``mvbench evaluate``.

    Rows are ``encoder [protocol, train views]`` (plus any of weights hash, jitters, demos and budget
    that differ between rows); columns are eval views with the train-to-eval camera shift under the
    name. A cell is the seed-pooled success with its Wilson 95% interval, ``0.85 [0.64,0.95]``, or
    ``0.85 ±0.15`` (the interval's half-width) when the bounds do not fit in ``width`` characters;
    columns that still do not fit go on to a further block.

    Args:
        data: cell rows (:func:`load_rows`, or a list of row dicts) or a :func:`summarise` frame.
        width: the terminal width to fit.
    """
    recs = _summary_records(data)
    if not recs:
        return "no finished result cells"
    blocks = []
    for env in sorted({_s(r["env"]) for r in recs}):
        blocks.append(_env_block(env, [r for r in recs if _s(r["env"]) == env], width))
    return "\n\n".join(blocks)


def _env_block(env: str, recs: list[dict[str, Any]], width: int) -> str:
    extras = _varying(recs, (*_PER_ENCODER, *_TABLE_EXTRAS))
    cols = _columns(recs)
    rows: dict[str, dict[str, dict[str, Any]]] = {}
    for r in sorted(recs, key=_row_key):
        label = f"{_s(r['encoder'])} [{_s(r['protocol'])}, {_s(r['train_views'])}]"
        if extras:
            label += " " + " ".join(f"{f}={_short(f, r.get(f))}" for f in extras)
        rows.setdefault(label, {})[r["eval_view"]] = r
    shifts = {c: _deg(r["shift_deg"] for rr in rows.values() for v, r in rr.items() if v == c) for c in cols}

    def cell(r: Mapping[str, Any] | None, bounds: bool) -> str:
        if r is None or _isna(r["success"]):
            return _MISSING
        if bounds:
            return f"{_fmt(r['success'])} [{_fmt(r['ci_low'])},{_fmt(r['ci_high'])}]"
        return f"{_fmt(r['success'])} ±{(float(r['ci_high']) - float(r['ci_low'])) / 2:.2f}"

    def render(bounds: bool, chunk: Sequence[str]) -> list[str]:
        lw = max([len("encoder [protocol, train views]"), *map(len, rows)])
        body = [[cell(rr.get(c), bounds) for c in chunk] for rr in rows.values()]
        ws = [max(len(c), len(f"shift {shifts[c]}"), *(len(b[i]) for b in body)) for i, c in enumerate(chunk)]
        lines = ["  ".join(["encoder [protocol, train views]".ljust(lw), *(c.rjust(w) for c, w in zip(chunk, ws))]),
                 "  ".join(["".ljust(lw), *(f"shift {shifts[c]}".rjust(w) for c, w in zip(chunk, ws))])]  # fmt: skip
        lines.append("-" * len(lines[0]))
        lines += ["  ".join([lab.ljust(lw), *(v.rjust(w) for v, w in zip(b, ws))]) for lab, b in zip(rows, body)]
        return [ln.rstrip() for ln in lines]

    bounds = max(map(len, render(True, cols))) <= width
    chunks: list[list[str]] = [[]]
    for c in cols:
        if chunks[-1] and max(map(len, render(bounds, [*chunks[-1], c]))) > width:
            chunks.append([])
        chunks[-1].append(c)
    out = [f"{env}: success pooled over seeds"]
    for chunk in chunks:
        out += ["", *render(bounds, chunk)]
    out += ["", "[low,high]: Wilson 95% interval" if bounds else "±: half-width of the Wilson 95% interval"]
    return "\n".join(out)


# ------------------------------------------------------------------------------------------ Markdown


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def _tables(recs: Sequence[dict[str, Any]]) -> dict[tuple, list[dict[str, Any]]]:
    """Summary rows by (env, protocol, train views, and every :data:`_TABLE_EXTRAS` field)."""
    out: dict[tuple, list[dict[str, Any]]] = {}
    for r in sorted(recs, key=_row_key):
        key = (_s(r["env"]), _s(r["protocol"]), _s(r["train_views"]), *(_s(r.get(k)) for k in _TABLE_EXTRAS))
        out.setdefault(key, []).append(r)
    return out


def to_markdown(summary: pd.DataFrame, n_cells: int, head: str = "") -> str:
    """The top of ``<name>.md``: its title, ``head`` (the verdicts' summary and compact table), then
    ``## Success per checkpoint``: one table per (env, protocol, train views) (and per jitter, demos, budget,
    image size, quality and policy or harness code version where those differ): rows are encoders (one per
    checkpoint: an encoder with several pretraining seeds has a row per seed), columns eval views,
    cells ``0.85 [0.64, 0.95]``, with a trailing ``†`` where the cell is in distribution."""
    recs = _records(summary)
    out = ["# Cross-view success", "",
           f"Derived by `mvbench leaderboard` from {n_cells} result cells; do not edit by hand. See "
           "leaderboard/README.md for the columns of the CSV files."]  # fmt: skip
    if head:
        out += ["", head.rstrip("\n")]
    out += ["", "## Success per checkpoint", "",
            "Each cell is the success rate of the final policy checkpoint at a fixed budget, episodes pooled over "
            "seeds, with its Wilson 95% interval in brackets; the column header gives the eval view and its angular "
            "shift from the train camera."]  # fmt: skip
    for (env, protocol, train_views, *_), rs in _tables(recs).items():
        cols = _columns(rs)
        ns = sorted({int(r["n"]) for r in rs})
        seeds = sorted({_s(r["seeds"]) for r in rs})
        out += ["", f"### {_md_escape(env)} · {_md_escape(protocol)} · train `{_md_escape(train_views)}`", "",
                f"{_extras_text(rs[0])}; seeds {' / '.join(seeds)}; "
                f"{ns[0] if len(ns) == 1 else f'{ns[0]}–{ns[-1]}'} episodes per cell.", ""]  # fmt: skip
        if all(r["n_seeds"] == 1 for r in rs):
            out += ["One draw: each cell is one policy seed of one checkpoint, and its interval covers only the "
                    "episodes, not another seed or checkpoint; the aggregates over runs are below.", ""]  # fmt: skip
        heads = [f"{c} ({_deg(r['shift_deg'] for r in rs if r['eval_view'] == c)})" for c in cols]
        out.append("| encoder | " + " | ".join(_md_escape(h) for h in heads) + " |")
        out.append("|---|" + "---:|" * len(cols))
        table: dict[str, dict[str, dict[str, Any]]] = {}
        for r, label in zip(rs, _labels(rs)):
            table.setdefault(label, {})[r["eval_view"]] = r
        for label, cells in table.items():
            vals = []
            for c in cols:
                r = cells.get(c)
                vals.append(_MISSING if r is None or _isna(r["success"]) else
                            f"{_fmt(r['success'])} [{_fmt(r['ci_low'])}, {_fmt(r['ci_high'])}]"
                            + (" †" if r.get("in_distribution") is True else ""))  # fmt: skip
            out.append(f"| {_md_escape(label)} | " + " | ".join(vals) + " |")
        out += task_metrics.to_markdown(rs, [_md_escape(x) for x in _labels(rs)], cols, [_md_escape(h) for h in heads])
        if any(r.get("in_distribution") is True for r in rs):
            out += ["", "† in distribution: the cell's viewpoints can be ones the policy was trained on "
                    "(`in_distribution`)."]  # fmt: skip
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------------ write_leaderboard


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("_") or "encoder"


def write_leaderboard(dirs: str | os.PathLike | Iterable[str | os.PathLike], out_dir: str | os.PathLike,
                      name: str = "results", plots: bool = True) -> list[Path]:  # fmt: skip
    """Write the leaderboard files derived from the result cells under ``dirs`` into ``out_dir``.

    Files: ``{name}.csv`` (every cell, :data:`~mvbench.evaluation.results.ROW_FIELDS` columns),
    ``{name}-summary.csv`` (seeds pooled, :data:`SUMMARY_FIELDS`), ``{name}.md`` (the verdicts'
    summary and compact table of :mod:`mvbench.reports.verdicts_text`, the cross-view tables per checkpoint,
    then the aggregates over runs), the aggregates of :mod:`mvbench.reports.aggregate`: ``{name}-runs.csv``
    (:data:`~mvbench.reports.aggregate.RUN_FIELDS`), ``{name}-aggregate.csv``, ``{name}-improvement.csv``,
    ``{name}-profiles.csv``, and :mod:`mvbench.reports.verdicts`' ``{name}-verdicts.csv`` and
    ``{name}-verdicts.md`` (which differences hold, Holm-corrected); the page lists the cells whose off-view
    success lies above their in-view one beyond the intervals (:mod:`mvbench.reports.off_view`), with the
    explanations of ``{name}-explanations.yaml`` in ``out_dir`` where it exists; then the plots:
    ``{name}-heatmap-<encoder>.png`` per encoder,
    ``{name}-shift.png`` when a setting has two or more conditions, ``{name}-intervals.png`` when some
    aggregate has a value, and ``{name}-profiles.png`` when some encoder has a success profile (``plots=False``:
    the tables alone, which is what the byte-for-byte checks compare; the plots took 10 of v1's 17 s). Every
    file is written atomically; the CSV and Markdown files are byte-identical for the same input (the
    bootstrap is seeded, :data:`~mvbench.reports.aggregate.SEED`). Plots of ``name`` left by an earlier run
    that this input no longer produces are removed.

    Returns:
        The paths written, in the order above.

    Raises:
        MvbenchError: a directory does not exist, none holds a finished cell, or ``name`` is not a plain name.
    """
    if not name or not re.fullmatch(r"[A-Za-z0-9._-]+", name) or name.startswith("."):
        raise MvbenchError(f"leaderboard name {name!r} must be a plain file name (letters, digits, '.', '_', '-')")
    out = checks.out_dir("--out", out_dir)  # before reading: a file there must not cost a full read
    cells = load_rows(dirs)
    summary = summarise(cells)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def text(path: Path, content: str) -> None:
        write_atomic(path, content)
        written.append(path)

    row_fields = [*ROW_FIELDS, *task_metrics.metric_names(_records(cells))]  # + a task's own metrics
    text(out / f"{name}.csv", cells[row_fields].to_csv(index=False, lineterminator="\n"))
    text(out / f"{name}-summary.csv", summary.to_csv(index=False, lineterminator="\n"))
    runs = aggregate.run_scores(cells)
    matrices = aggregate.score_matrices(runs)
    aggs = aggregate.aggregate(matrices)
    task_aggs = aggregate.aggregate(verdicts.task_matrices(matrices))
    profs = aggregate.profiles(matrices)
    judged = verdicts.verdicts(matrices, pd.concat([aggs, task_aggs], ignore_index=True))
    head = verdicts_text.summary(judged) + "\n" + verdicts_text.compact_table(aggs, task_aggs, judged, name)
    explained = off_view.load_explanations(out / f"{name}-explanations.yaml")
    head += "\n" + off_view.to_markdown(off_view.off_view_above(runs), explained, name)
    text(out / f"{name}.md", to_markdown(summary, len(cells), head) + "\n" + aggregate.to_markdown(aggs, name))
    improvement = aggregate.improvement(matrices)
    for suffix, frame in (("runs", runs), ("aggregate", aggs), ("improvement", improvement), ("profiles", profs),
                          ("verdicts", judged)):  # fmt: skip
        text(out / f"{name}-{suffix}.csv", frame.to_csv(index=False, lineterminator="\n"))
    text(out / f"{name}-verdicts.md", verdicts_text.to_markdown(judged, name))
    if not plots:
        return written

    recs = _records(summary)
    encoders = sorted({_s(r["encoder"]) for r in recs})
    slugs = {e: _slug(e) for e in encoders}
    for e in encoders:
        if list(slugs.values()).count(slugs[e]) > 1:
            slugs[e] = f"{slugs[e]}-{stable_hash(e, 6)}"
    pngs = []
    for e in encoders:
        pngs.append(_heatmap(e, [r for r in recs if _s(r["encoder"]) == e], out / f"{name}-heatmap-{slugs[e]}.png"))
    plots = [_shift_plot(aggs, task_aggs, out / f"{name}-shift.png"),
             _interval_plot(aggs, out / f"{name}-intervals.png"),
             _profile_plot(profs, out / f"{name}-profiles.png")]  # fmt: skip
    pngs += [p for p in plots if p is not None]
    keep = set(pngs)
    ours = [*out.glob(f"{name}-heatmap-*.png"), *(out / f"{name}-{k}.png" for k in ("shift", "intervals", "profiles"))]
    for stale in ours:
        if stale not in keep and stale.is_file():
            stale.unlink()
    return written + pngs

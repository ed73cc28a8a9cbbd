"""The leaderboard's plots, drawn from the summary rows and the aggregates over runs.

:func:`~mvbench.reports.leaderboard.write_leaderboard` calls these; each writes one PNG atomically and returns
its path, or writes nothing and returns None where it has nothing to draw. The *Files* tables of
leaderboard/README.md say what each shows:

- :func:`_heatmap`: one per encoder, pooled success of each (env, train view set, checkpoint) in each
  condition, one matrix per protocol and whatever else splits a setting;
- :func:`_shift_plot`: mean success against viewpoint shift (degrees), one axis pooled over the tasks and
  one per task, each encoder a line with its 95% band;
- :func:`_interval_plot`: rliable's interval estimates, IQM and mean of success and relative success;
- :func:`_profile_plot`: rliable's performance profiles of success with their 95% bands.

Figures are drawn on matplotlib's Agg canvas, without pyplot or a global backend switch; matplotlib and
rliable are imported only when a plot is drawn.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mvbench.reports import aggregate
from mvbench.reports.leaderboard_rows import (
    _TABLE_EXTRAS,
    _checkpoint_fields,
    _columns,
    _isna,
    _records,
    _row_key,
    _s,
    _short,
    _varying,
)
from mvbench.storage import write_atomic


def _figure(w: float, h: float):
    """A matplotlib figure on the Agg canvas (no pyplot, no global backend switch)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save_png(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    write_atomic(path, buf.getvalue())
    return path


def _heatmap(encoder: str, recs: list[dict[str, Any]], path: Path) -> Path:
    """Pooled success of one encoder as one matrix per setting (protocol, train jitter, demos, budget, image,
    code versions): a row per (env, train view set, checkpoint), a column per condition (eval view in order
    of shift, then its eval jitters, `none` first), each cell annotated with its value."""
    recs = [{**r, "task_demos": r.get("demos")} for r in recs]
    aggregate.task_demos(recs)  # tasks with demo counts of their own share a panel; each row names its count
    panels: dict[tuple, list[dict[str, Any]]] = {}
    for r in sorted(recs, key=_row_key):
        panels.setdefault(tuple(_s(r.get(k)) for k in _HEATMAP_PANEL), []).append(r)
    grids = [_heatmap_grid(rs) for rs in panels.values()]
    w = max(5.0, 2.4 + 0.9 * max(len(cols) for _, cols, _ in grids))
    heights = [1.5 + 0.32 * len(rows) for rows, _, _ in grids]
    fig = _figure(w, sum(heights) + 0.4)
    axes = fig.subplots(len(panels), 1, squeeze=False, height_ratios=heights)[:, 0]
    varying = _varying([dict(zip(_HEATMAP_PANEL, k)) for k in panels], _HEATMAP_PANEL)
    image = None
    for ax, rs, (rows, cols, grid) in zip(axes, panels.values(), grids):
        image = ax.imshow(grid, vmin=0.0, vmax=1.0, cmap="viridis", aspect="auto")
        for i, row in enumerate(grid):
            for j, v in enumerate(row):
                if not math.isnan(v):
                    ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=7,
                            color="black" if v > 0.6 else "white")  # fmt: skip
        ax.set_xticks(range(len(cols)), cols, fontsize=7)
        ax.set_yticks(range(len(rows)), rows, fontsize=7)
        ax.tick_params(length=0)
        r = rs[0]
        demos = "demos per task" if r["demos"] == aggregate.PER_TASK else f"{_s(r['demos'])} demos"
        title = (f"{_s(r['protocol'])} · train jitter {_s(r['train_jitter'])} · {demos} · "
                 f"{_s(r['budget'])} steps")  # fmt: skip
        ax.set_title(title + "".join(f" · {f} {_s(r.get(f))}" for f in varying if f not in _IN_TITLE), fontsize=8)
    fig.suptitle(f"{encoder}: success per cell, episodes pooled over policy seeds († in distribution)", fontsize=9)
    fig.colorbar(image, ax=list(axes), shrink=min(0.8, 4.0 / sum(heights) + 0.3), label="success")
    return _save_png(fig, path)


# What splits an encoder's heatmap into several matrices; the eval jitter is a column, the env and the
# checkpoint are rows.
_HEATMAP_PANEL = ("protocol", *(k for k in _TABLE_EXTRAS if k != "eval_jitter"))
_IN_TITLE = ("protocol", "train_jitter", "demos", "budget")


def _heatmap_grid(rs: list[dict[str, Any]]) -> tuple[list[str], list[str], list[list[float]]]:
    """Row labels, column labels and values of one heatmap matrix (NaN where a cell is missing)."""
    conds: list[tuple[str, str]] = []
    for view in _columns(rs):
        jitters = {_s(r["eval_jitter"]) for r in rs if r["eval_view"] == view}
        conds += [(view, j) for j in sorted(jitters, key=lambda j: (j not in ("", "none"), j))]
    first = {(r["eval_view"], _s(r["eval_jitter"])): r for r in reversed(rs)}
    cols = [_tick(first[c]) for c in conds]
    several_train_sets = len({_s(r["train_views"]) for r in rs}) > 1
    shown = (["train_views"] if several_train_sets else []) + _checkpoint_fields(rs)

    def label(r: Mapping[str, Any]) -> str:
        parts = [_s(r["env"]).removeprefix("MultiView-").removesuffix("-v0")]
        parts += [f"{_s(r['task_demos'])} demos"] if r.get("demos") == aggregate.PER_TASK else []
        parts += [f"seed {_s(r.get(f)) or '?'}" if f == "pretrain_seed" else _short(f, r.get(f)) for f in shown]
        return " · ".join(parts)

    rows = list(dict.fromkeys(label(r) for r in rs))
    grid = [[math.nan] * len(conds) for _ in rows]
    for r in rs:
        if not _isna(r["success"]):
            grid[rows.index(label(r))][conds.index((r["eval_view"], _s(r["eval_jitter"])))] = float(r["success"])
    return rows, cols, grid


def _colours(labels: Sequence[str]) -> dict[str, Any]:
    """One colour per encoder label, the same in every plot of one leaderboard."""
    from matplotlib import colormaps

    cmap = colormaps["tab10" if len(labels) <= 10 else "tab20"]
    return {label: cmap(i % cmap.N) for i, label in enumerate(labels)}


def _by_setting(recs: Iterable[Mapping[str, Any]]) -> dict[tuple, list[Mapping[str, Any]]]:
    out: dict[tuple, list[Mapping[str, Any]]] = {}
    for r in recs:
        out.setdefault(tuple(r.get(k) for k in aggregate.SETTING_KEYS), []).append(r)
    return out


def _setting_title(key: tuple) -> str:
    return aggregate.setting_text(dict(zip(aggregate.SETTING_KEYS, key)))


def _tick(r: Mapping[str, Any]) -> str:
    """A condition as an axis label: eval view (``†`` when in distribution), its jitter unless none, its shift."""
    text = _s(r["eval_view"]) + (" †" if r.get("in_distribution") is True else "")
    if _s(r["eval_jitter"]) not in ("", "none"):
        text += f"\n{_s(r['eval_jitter'])}"
    return text + ("\n?°" if _isna(r.get("shift_deg")) else f"\n{float(r['shift_deg']):.0f}°")


def _shift_plot(aggregates: pd.DataFrame, per_task: pd.DataFrame, path: Path) -> Path | None:
    """Success against viewpoint shift: per setting with two or more conditions, one axis pooled over the tasks
    and one per task, sharing the y axis 0..1. Each encoder is a line of its mean success over runs against the
    angular shift (degrees), with its stratified-bootstrap 95% band, through the conditions with eval jitter
    ``none``; a condition with another eval jitter is a marker with its interval at its shift (hollow:
    held-out). An encoder with one run is dashed, without a band (one draw)."""
    from matplotlib.lines import Line2D

    pooled = [r for r in _records(aggregates) if r["score"] == "success"]
    blocks = {k: rs for k, rs in _by_setting(pooled).items() if len({r["condition"] for r in rs}) > 1}
    if not blocks:
        return None
    tasks = _by_setting(r for r in _records(per_task) if r["score"] == "success")
    labels_all = sorted({_s(r["label"]) for r in pooled})
    colour = _colours(labels_all)
    panels = {}  # per setting: (title, aggregate rows) of the pooled axis, then of each task's
    for k, rs in blocks.items():
        mine = tasks.get(k, [])
        panels[k] = [(f"all {max(int(r['n_tasks']) for r in rs)} tasks (mean)", rs)]
        panels[k] += [(t, [r for r in mine if r["tasks"] == t]) for t in sorted({r["tasks"] for r in mine})]
    ncols = min(4, max(len(p) for p in panels.values()))
    heights = [3.0 * math.ceil(len(p) / ncols) + 0.7 for p in panels.values()]
    fig = _figure(3.4 * ncols + 0.6, sum(heights) + 0.9)
    subs = fig.subfigures(len(blocks), 1, squeeze=False, height_ratios=heights)[:, 0]
    jitters: dict[str, str] = {}  # eval jitter other than none -> marker
    for sf, (key, ps) in zip(subs, panels.items()):
        axes = sf.subplots(math.ceil(len(ps) / ncols), ncols, squeeze=False, sharey=True).ravel()
        shifts = sorted({float(r["shift_deg"]) for r in blocks[key] if r["shift_deg"] is not None})
        span = (shifts[-1] - shifts[0]) if len(shifts) > 1 else 10.0
        for ax, (title, rs) in zip(axes, ps):
            labels = sorted({_s(r["label"]) for r in rs})
            for i, label in enumerate(labels):
                mine = [r for r in rs if _s(r["label"]) == label and r["mean"] is not None
                        and r["shift_deg"] is not None]  # fmt: skip
                dx = span * 0.008 * (i - (len(labels) - 1) / 2)  # spread the encoders' intervals apart
                one = max((int(r["n_runs"]) for r in mine), default=0) == 1
                line = sorted((r for r in mine if _s(r["eval_jitter"]) in ("", "none")), key=lambda r: r["shift_deg"])
                xs = [float(r["shift_deg"]) + dx for r in line]
                ax.plot(xs, [r["mean"] for r in line], color=colour[label], linewidth=1.6, marker="o", markersize=3.5,
                        linestyle="--" if one else "-")  # fmt: skip
                if not one:
                    ax.fill_between(xs, [r["mean_low"] for r in line], [r["mean_high"] for r in line],
                                    color=colour[label], alpha=0.15, linewidth=0)  # fmt: skip
                for r in mine:
                    if r in line:
                        continue
                    marker = jitters.setdefault(_s(r["eval_jitter"]), "osD^vP"[len(jitters) % 6])
                    x, y = float(r["shift_deg"]) + dx + span * 0.03, float(r["mean"])
                    # clipped at 0: a percentile interval need not contain its point estimate
                    ax.errorbar(x, y, yerr=[[max(0.0, y - r["mean_low"])], [max(0.0, r["mean_high"] - y)]], fmt="none",
                                ecolor=colour[label], capsize=2, linewidth=0.9)  # fmt: skip
                    ax.plot(x, y, marker=marker, markersize=5, color=colour[label],
                            markerfacecolor="white" if r["heldout"] else colour[label], linestyle="none")  # fmt: skip
            ax.set_title(title.removeprefix("MultiView-"), fontsize=8)
            ax.set_xticks(shifts, [_shift_tick(blocks[key], v) for v in shifts], fontsize=7)
            ax.set_xlim(shifts[0] - 0.08 * span, shifts[-1] + 0.12 * span)
            ax.set_ylim(-0.03, 1.03)
            ax.tick_params(axis="y", labelsize=7)
            ax.grid(alpha=0.3)
            ax.set_xlabel("viewpoint shift", fontsize=7)
        for ax in axes[::ncols]:
            ax.set_ylabel("mean success", fontsize=8)
        for ax in axes[len(ps) :]:
            ax.set_visible(False)
        one = any(int(r["n_runs"]) == 1 for r in blocks[key])
        sf.suptitle(_setting_title(key) + (f"\n{aggregate.ONE_DRAW}" if one else ""), fontsize=8)
    runs = {label: max(int(r["n_runs"]) for r in pooled if _s(r["label"]) == label) for label in labels_all}
    handles = [Line2D([], [], color=colour[lab], linewidth=1.6, linestyle="--" if runs[lab] == 1 else "-",
                      label=f"{lab} ({runs[lab]} run{'s' * (runs[lab] > 1)})") for lab in labels_all]  # fmt: skip
    handles += [Line2D([], [], color="0.3", marker=m, linestyle="none", label=f"eval jitter {j}",
                       markerfacecolor="white" if "heldout" in j else "0.3") for j, m in jitters.items()]  # fmt: skip
    fig.legend(handles=handles, loc="outside lower center", ncols=min(5, len(handles)), fontsize=7, frameon=False)
    fig.suptitle("Viewpoint shift: mean success over runs with stratified-bootstrap 95% bands, pooled and per task",
                 fontsize=9)  # fmt: skip
    return _save_png(fig, path)


def _shift_tick(rs: Iterable[Mapping[str, Any]], shift: float) -> str:
    """An x tick of the shift plot: the shift, and the named views there (``left``; not ``front@+30``)."""
    at = [r for r in rs if r["shift_deg"] is not None and float(r["shift_deg"]) == shift]
    views = dict.fromkeys(_s(r["eval_view"]) for r in at)
    named = [v for v in views if "@" not in v]
    return f"{shift:.0f}°" + (f"\n{' / '.join(named)}" if named else "")


_INTERVAL_ROWS = (("success", "iqm", "IQM success"), ("success", "mean", "mean success"),
                  ("relative", "iqm", "IQM relative"), ("relative", "mean", "mean relative"))  # fmt: skip


def _interval_plot(aggregates: pd.DataFrame, path: Path) -> Path | None:
    """rliable's interval-estimate plot: per setting, a row per metric (IQM and mean of success and of
    relative success) and a column per condition; each bar is an encoder's 95% interval, the black tick
    its point estimate. Drawn here on one Agg figure: ``rliable.plot_utils.plot_interval_estimates``
    opens a pyplot figure per call and holds one condition."""
    recs = _records(aggregates)
    blocks = _by_setting(recs)
    if not any(r["iqm"] is not None for r in recs):
        return None
    colour = _colours(sorted({_s(r["label"]) for r in recs}))
    layout = []
    for key, rs in blocks.items():
        conds = list(dict.fromkeys(r["condition"] for r in rs if r["score"] == "success"))
        specs = [s for s in _INTERVAL_ROWS if any(r["score"] == s[0] for r in rs)]
        labels = sorted({_s(r["label"]) for r in rs})
        layout.append((key, rs, conds, specs, labels))
    width = 1.8 + 2.1 * max(len(conds) for _, _, conds, _, _ in layout)
    heights = [len(specs) * (0.55 + 0.2 * len(labels)) + 0.6 for _, _, _, specs, labels in layout]
    fig = _figure(width, sum(heights))
    subs = fig.subfigures(len(layout), 1, squeeze=False, height_ratios=heights)[:, 0]
    for sf, (key, rs, conds, specs, labels) in zip(subs, layout):
        axes = sf.subplots(len(specs), len(conds), squeeze=False)
        at = {(r["score"], r["condition"], _s(r["label"])): r for r in rs}
        meta = {r["condition"]: r for r in rs if r["score"] == "success"}
        for i, (score, metric, name) in enumerate(specs):
            highs = [float(r[f"{metric}_high"]) for r in rs if r["score"] == score and r[metric] is not None]
            right = 1.0 if score == "success" else max([1.0, *highs]) * 1.05
            for j, cond in enumerate(conds):
                ax = axes[i, j]
                for y, label in enumerate(labels):
                    r = at.get((score, cond, label))
                    if r is None:
                        continue
                    if r[metric] is None:
                        ax.text(0.01 * right, y, "skipped", fontsize=6, va="center", color="0.4")
                        continue
                    lo, hi = float(r[f"{metric}_low"]), float(r[f"{metric}_high"])
                    ax.barh(y, hi - lo, left=lo, height=0.6, color=colour[label], alpha=0.75)
                    ax.vlines(float(r[metric]), y - 0.3, y + 0.3, color="k", alpha=0.6)
                if score == "relative" and not any((score, cond, label) in at for label in labels):
                    ax.text(0.5, 0.5, "in-view reference", transform=ax.transAxes, ha="center", fontsize=7,
                            color="0.4")  # fmt: skip
                if score == "relative":
                    ax.axvline(1.0, color="0.6", linewidth=0.8, linestyle=":")  # as good as in view
                ax.set_xlim(0.0, right)
                ax.set_ylim(len(labels) - 0.5, -0.5)
                ax.set_yticks(range(len(labels)), labels if j == 0 else [], fontsize=7)
                ax.tick_params(axis="x", labelsize=6)
                ax.grid(True, axis="x", alpha=0.25)
                if i == 0:
                    ax.set_title(_tick(meta[cond]).replace("\n", " · "), fontsize=7)
                if j == 0:
                    ax.set_ylabel(name, fontsize=8)
        one = any(int(r["n_runs"]) == 1 for r in rs)
        sf.suptitle(_setting_title(key) + (f"\n{aggregate.ONE_DRAW}" if one else ""), fontsize=8)
    fig.suptitle("Aggregates over runs × tasks with stratified-bootstrap 95% intervals (rliable)", fontsize=9)
    return _save_png(fig, path)


def _profile_plot(profiles: pd.DataFrame, path: Path) -> Path | None:
    """Performance profiles (``rliable.plot_utils.plot_performance_profiles``): per setting, one panel per
    condition, the fraction of each encoder's runs × tasks with success above τ, with its 95% band."""
    from matplotlib.lines import Line2D
    from rliable import plot_utils

    recs = _records(profiles)
    if not recs:
        return None
    blocks = _by_setting(recs)
    colour = _colours(sorted({_s(r["label"]) for r in recs}))
    most = min(3, max(len({r["condition"] for r in rs}) for rs in blocks.values()))
    shapes = {k: (math.ceil(len({r["condition"] for r in rs}) / most), most) for k, rs in blocks.items()}
    width = 3.6 * max(c for _, c in shapes.values()) + 0.4
    heights = [3.0 * rows + 0.6 for rows, _ in shapes.values()]
    fig = _figure(width, sum(heights) + 0.6)
    subs = fig.subfigures(len(blocks), 1, squeeze=False, height_ratios=heights)[:, 0]
    for sf, (key, rs) in zip(subs, blocks.items()):
        conds = list(dict.fromkeys(r["condition"] for r in rs))
        nrows, ncols = shapes[key]
        axes = sf.subplots(nrows, ncols, squeeze=False).ravel()
        for ax, cond in zip(axes, conds):
            mine = [r for r in rs if r["condition"] == cond]
            labels = list(dict.fromkeys(_s(r["label"]) for r in mine))
            curve = {lab: [r for r in mine if _s(r["label"]) == lab] for lab in labels}
            plot_utils.plot_performance_profiles(
                {lab: np.array([r["fraction"] for r in c]) for lab, c in curve.items()}, np.array(aggregate.TAUS),
                performance_profile_cis={lab: np.array([[r["fraction_low"] for r in c], [r["fraction_high"] for r in c]])
                                         for lab, c in curve.items()},
                ax=ax, colors={lab: colour[lab] for lab in labels}, xlabel="success τ",
                ylabel="fraction of runs × tasks > τ", labelsize=7, ticklabelsize=6, wrect=4, hrect=4)  # fmt: skip
            ax.set_title(_tick(mine[0]).replace("\n", " · "), fontsize=7)
        for ax in axes[len(conds) :]:
            ax.set_visible(False)
        one = any(int(r["n_runs"]) == 1 for r in rs)
        sf.suptitle(_setting_title(key) + (f"\n{aggregate.ONE_DRAW}" if one else ""), fontsize=8)
    handles = [Line2D([], [], color=colour[lab], linewidth=2, label=lab) for lab in colour]
    fig.legend(handles=handles, loc="outside lower center", ncols=min(5, len(handles)), fontsize=7, frameon=False)
    fig.suptitle("Performance profiles of success, stratified-bootstrap 95% bands (rliable)", fontsize=9)
    return _save_png(fig, path)

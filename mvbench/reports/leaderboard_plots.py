"""The leaderboard's plots, drawn from the summary rows and the aggregates over runs.

:func:`~mvbench.reports.leaderboard.write_leaderboard` calls these; each writes one PNG atomically and returns
its path, or writes nothing and returns None where it has nothing to draw. The *Files* tables of
leaderboard/README.md say what each shows:

- :func:`_heatmap`: one per encoder, pooled success of each (env, train view set, checkpoint) in each
  condition, one matrix per protocol and whatever else splits a setting;
- :func:`_shift_plot`: success against viewpoint shift, one panel per encoder, every condition of a
  setting in order of ``shift_deg``;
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

from mvbench.evaluation.results import wilson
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
        title = (f"{_s(r['protocol'])} · train jitter {_s(r['train_jitter'])} · {_s(r['demos'])} demos · "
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


def _shift_plot(runs: pd.DataFrame, aggregates: pd.DataFrame, path: Path) -> Path | None:
    """Success against viewpoint shift: one block per setting with two or more conditions, one panel per
    encoder sharing the y axis 0..1, every condition on the x axis in order of ``shift_deg``. The bold line
    is the mean over the encoder's runs × tasks with its stratified-bootstrap 95% interval; each faint line
    is one pretraining draw (mean over its policy seeds and tasks); hollow markers are held-out eval
    jitter. An encoder with one run also shows the Wilson 95% interval of that run's episodes."""
    from matplotlib.lines import Line2D

    aggs = [r for r in _records(aggregates) if r["score"] == "success"]
    blocks = {k: rs for k, rs in _by_setting(aggs).items() if len({r["condition"] for r in rs}) > 1}
    if not blocks:
        return None
    run_blocks = _by_setting(_records(runs))
    labels_all = sorted({_s(r["label"]) for r in aggs})
    colour = _colours(labels_all)
    most = min(5, max(len({r["label"] for r in rs}) for rs in blocks.values()))  # panels of one size in every block
    shapes = {k: (math.ceil(len({r["label"] for r in rs}) / most), most) for k, rs in blocks.items()}
    ncond = max(len({r["condition"] for r in rs}) for rs in blocks.values())
    width = max(c for _, c in shapes.values()) * max(3.0, 0.45 * ncond + 1.0) + 0.5
    heights = [3.0 * rows + 0.7 for rows, _ in shapes.values()]
    fig = _figure(width, sum(heights) + 0.8)
    subs = fig.subfigures(len(blocks), 1, squeeze=False, height_ratios=heights)[:, 0]
    for sf, (key, rs) in zip(subs, blocks.items()):
        conds = list(dict.fromkeys(r["condition"] for r in rs))  # aggregate rows are in order of shift
        meta = {r["condition"]: r for r in rs}
        labels = sorted({_s(r["label"]) for r in rs})
        nrows, ncols = shapes[key]
        axes = sf.subplots(nrows, ncols, squeeze=False, sharey=True).ravel()
        for ax, label in zip(axes, labels):
            c = colour[label]
            mine = {r["condition"]: r for r in rs if r["label"] == label}
            cells = [r for r in run_blocks.get(key, []) if r["label"] == label and r["success"] is not None]
            draws: dict[str, dict[str, list[float]]] = {}
            for r in cells:
                draws.setdefault(_s(r["run"]).split("/")[0], {}).setdefault(r["condition"], []).append(r["success"])
            for draw in sorted(draws):
                xs = [i for i, cond in enumerate(conds) if cond in draws[draw]]
                ys = [sum(draws[draw][conds[i]]) / len(draws[draw][conds[i]]) for i in xs]
                ax.plot(xs, ys, color=c, alpha=0.3, linewidth=1, marker=".", markersize=3)
            xs = [i for i, cond in enumerate(conds) if cond in mine and mine[cond]["mean"] is not None]
            y = [float(mine[conds[i]]["mean"]) for i in xs]
            lo = [float(mine[conds[i]]["mean_low"]) for i in xs]
            hi = [float(mine[conds[i]]["mean_high"]) for i in xs]
            ax.plot(xs, y, color=c, linewidth=2)
            # clipped at 0: a percentile interval need not contain its point estimate, and float rounding
            # can put a bound a hair on the wrong side of it (matplotlib refuses negative error bars)
            ax.errorbar(xs, y, yerr=[[max(0.0, a - b) for a, b in zip(y, lo)], [max(0.0, b - a) for a, b in zip(y, hi)]],
                        fmt="none", ecolor=c, capsize=3, linewidth=1.2)  # fmt: skip
            for i, v in zip(xs, y):
                face = "white" if meta[conds[i]]["heldout"] else c  # hollow: held-out eval jitter
                ax.plot(i, v, marker="o", markersize=6, color=c, markerfacecolor=face)
            n_runs = max((int(r["n_runs"]) for r in mine.values()), default=0)
            n_tasks = max((int(r["n_tasks"]) for r in mine.values()), default=0)
            if n_runs == 1:
                for i in xs:
                    here = [r for r in cells if r["condition"] == conds[i]]
                    k, n = sum(int(r["successes"]) for r in here), sum(int(r["n"]) for r in here)
                    a, b = wilson(k, n)
                    # wilson(0, 50)'s lower bound is 1.7e-18, not 0: clip, as above
                    ax.errorbar(i + 0.15, k / n, yerr=[[max(0.0, k / n - a)], [max(0.0, b - k / n)]], fmt="none",
                                ecolor="0.45", capsize=2, linewidth=0.8)  # fmt: skip
            draw_note = " · one draw" if n_runs == 1 else ""
            ax.set_title(f"{label}\n{n_runs} run(s) × {n_tasks} task(s){draw_note}", fontsize=8)
            ticks = [_tick(meta[cond]).replace("\n", " · ") for cond in conds]
            ax.set_xticks(range(len(conds)), ticks, rotation=40, ha="right", rotation_mode="anchor", fontsize=6)
            ax.set_xlim(-0.5, len(conds) - 0.5)
            ax.set_ylim(-0.03, 1.03)
            ax.tick_params(axis="y", labelsize=7)
            ax.grid(alpha=0.3)
        for ax in axes[::ncols]:
            ax.set_ylabel("success", fontsize=8)
        for ax in axes[len(labels) :]:
            ax.set_visible(False)
        one = any(int(r["n_runs"]) == 1 for r in rs)
        sf.suptitle(_setting_title(key) + (f"\n{aggregate.ONE_DRAW}" if one else ""), fontsize=8)
    handles = [Line2D([], [], color="0.2", linewidth=2, marker="o", label="mean over runs × tasks, bootstrap 95%"),
               Line2D([], [], color="0.2", alpha=0.3, linewidth=1, marker=".", label="one pretraining draw"),
               Line2D([], [], color="0.2", linewidth=0, marker="o", markerfacecolor="white",
                      label="held-out eval jitter"),
               Line2D([], [], color="0.45", linewidth=0.8, label="Wilson 95%, episodes of a single run")]  # fmt: skip
    fig.legend(handles=handles, loc="outside lower center", ncols=4 if width > 9 else 2, fontsize=7, frameon=False)
    fig.suptitle("Viewpoint shift: success per condition, ordered by shift († in distribution)", fontsize=9)
    return _save_png(fig, path)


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

"""Which differences between encoders are significant, read off the aggregates' intervals.

One verdict per unordered pair of encoders aggregated in the same (setting, score, condition), from
:func:`mvbench.reports.aggregate.improvement` and :func:`~mvbench.reports.aggregate.aggregate`::

    from mvbench.reports import aggregate, verdicts
    matrices = aggregate.score_matrices(aggregate.run_scores(cells))
    table = verdicts.verdicts(aggregate.improvement(matrices), aggregate.aggregate(matrices))
    verdicts.to_markdown(table)                     # {name}-verdicts.md; the table is {name}-verdicts.csv

The rule (:data:`RULE`): X is *significantly better* than Y when the 95% interval of P(X > Y) lies above
one half. Each pair also says whether the IQM intervals are disjoint (``iqm_disjoint``), the stricter
reading. A pair where either side rests on one run (``one_draw``: an encoder with nothing to pretrain, or
one pretraining seed) compares the other side's runs with that one draw only: its interval has none of
the one-run side's spread, so such a verdict is listed apart and is not a ranking of the two encoders.
Where both sides rest on one run the interval has no spread at all, and the pair gets no verdict
(:data:`NO_VERDICT`).

No correction for multiplicity is made: of the pairs that truly do not differ, about one in twenty
is expected to look significant at 95% by chance, and the Markdown says how many pairs were compared.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from mvbench.reports.aggregate import _CONDITION, CONFIDENCE, SETTING_KEYS, _none, _rows, setting_text

RULE = (f"X is significantly better than Y when the {CONFIDENCE:.0%} stratified-bootstrap interval of P(X > Y) "
        "lies above 0.5")  # fmt: skip
#: Columns of ``{name}-verdicts.csv``: one row per (setting, score, condition, unordered encoder pair),
#: ``x`` the encoder with P(X > Y) >= 0.5 (ties: the first in alphabetical order).
VERDICT_FIELDS = (*SETTING_KEYS, "score", *_CONDITION, "x", "y", "n_runs_x", "n_runs_y", "n_tasks", "p", "p_low",
                  "p_high", "iqm_x", "iqm_x_low", "iqm_x_high", "iqm_y", "iqm_y_low", "iqm_y_high", "iqm_disjoint",
                  "one_draw", "verdict")  # fmt: skip
BETTER = "better"
NOT_SIGNIFICANT = "not significant"
NO_VERDICT = "one draw each"
"""Both sides rest on one run: the interval has no spread at all, so there is nothing to judge."""


def _block(r: Mapping[str, Any]) -> tuple:
    return (*(r.get(k) for k in SETTING_KEYS), r["score"], r["condition"])


def verdicts(improvement: pd.DataFrame, aggregates: pd.DataFrame) -> pd.DataFrame:
    """The :data:`VERDICT_FIELDS` table: each unordered pair of ``improvement`` once, oriented so that
    P(X > Y) >= 0.5, with both encoders' IQM intervals from ``aggregates`` and the verdict of :data:`RULE`."""
    iqm = {(*_block(a), a["label"]): a for a in _rows(aggregates)}
    out, seen = [], set()
    for r in _rows(improvement):
        pair = (*_block(r), frozenset((r["x"], r["y"])))
        if pair in seen or r["p"] < 0.5 or (r["p"] == 0.5 and r["x"] > r["y"]):
            continue  # the mirrored row holds this pair
        seen.add(pair)
        ax, ay = iqm[(*_block(r), r["x"])], iqm[(*_block(r), r["y"])]
        disjoint = (_none(ax["iqm_low"]) is not None and _none(ay["iqm_high"]) is not None
                    and float(ax["iqm_low"]) > float(ay["iqm_high"]))  # fmt: skip
        out.append({**{k: r[k] for k in (*SETTING_KEYS, "score", *_CONDITION)},
                    "x": r["x"], "y": r["y"], "n_runs_x": r["n_runs_x"], "n_runs_y": r["n_runs_y"],
                    "n_tasks": r["n_tasks"], "p": r["p"], "p_low": r["p_low"], "p_high": r["p_high"],
                    **{f"iqm_{s}{e}": a[f"iqm{e}"] for s, a in (("x", ax), ("y", ay)) for e in ("", "_low", "_high")},
                    "iqm_disjoint": disjoint, "one_draw": min(int(r["n_runs_x"]), int(r["n_runs_y"])) == 1,
                    "verdict": _verdict(r)})  # fmt: skip
    frame = pd.DataFrame.from_records(out, columns=list(VERDICT_FIELDS))
    for c in ("n_runs_x", "n_runs_y", "n_tasks", "demos", "budget", "width", "harness_version"):
        frame[c] = frame[c].astype("Int64")
    return frame


def _verdict(r: Mapping[str, Any]) -> str:
    if int(r["n_runs_x"]) == 1 and int(r["n_runs_y"]) == 1:
        return NO_VERDICT
    return BETTER if float(r["p_low"]) > 0.5 else NOT_SIGNIFICANT


def _pair(r: Mapping[str, Any]) -> str:
    strict = ", IQM intervals disjoint" if r["iqm_disjoint"] else ""
    return f"`{r['x']}` > `{r['y']}` (P {r['p']:.2f} [{r['p_low']:.2f}, {r['p_high']:.2f}]{strict})"


def to_markdown(table: pd.DataFrame, name: str = "results") -> str:
    """``{name}-verdicts.md``: per setting, score and condition, the significant pairs (those between
    encoders with several runs first, then those against one draw) and the pairs that are not."""
    recs = _rows(table)
    n_multi = sum(1 for r in recs if not r["one_draw"])
    out = ["# Which differences are significant", "",
           f"{RULE}; *IQM intervals disjoint* is the stricter reading. Derived from `{name}-improvement.csv` and "
           f"`{name}-aggregate.csv` (`mvbench/reports/verdicts.py`); every pair is in `{name}-verdicts.csv`.", "",
           f"{len(recs)} pairs were compared ({n_multi} between encoders with several runs each), with no correction "
           "for multiplicity: of the pairs that truly do not differ, about one in twenty is expected to look "
           "significant by chance. A pair *against one draw* compares one encoder's runs with another's single "
           "run (nothing to pretrain, or one pretraining seed): it has none of that run's spread and does not rank "
           "the two encoders; two single draws get no verdict."]  # fmt: skip
    settings: dict[tuple, list[dict[str, Any]]] = {}
    for r in recs:
        settings.setdefault(tuple(r.get(k) for k in SETTING_KEYS), []).append(r)
    titles = {"success": "Success", "relative": "Success relative to the same run's in-view success"}
    for key, rs in settings.items():
        out += ["", f"## {setting_text(dict(zip(SETTING_KEYS, key)))}"]
        for score, title in titles.items():
            conds: dict[str, list[dict[str, Any]]] = {}
            for r in rs:
                if r["score"] == score:
                    conds.setdefault(r["condition"], []).append(r)
            if not conds:
                continue
            out += ["", f"### {title}", ""]
            for cond, cs in conds.items():
                shift = "" if _none(cs[0]["shift_deg"]) is None else f" ({float(cs[0]['shift_deg']):.0f}°)"
                sig = [r for r in cs if r["verdict"] == BETTER]
                parts = []
                for group, title_ in (([r for r in sig if not r["one_draw"]], "significant"),
                                      ([r for r in sig if r["one_draw"]], "significant against one draw")):  # fmt: skip
                    if group:
                        parts.append(f"{title_}: " + "; ".join(_pair(r) for r in group))
                rest = [f"`{r['x']}`–`{r['y']}`" for r in cs if r["verdict"] == NOT_SIGNIFICANT]
                if rest:
                    parts.append(f"not significant ({len(rest)}): " + ", ".join(rest))
                single = [f"`{r['x']}`–`{r['y']}`" for r in cs if r["verdict"] == NO_VERDICT]
                if single:
                    parts.append(f"no verdict, one draw each ({len(single)}): " + ", ".join(single))
                out.append(f"- `{cond}`{shift}: " + ". ".join(parts) + ".")
    return "\n".join(out) + "\n"

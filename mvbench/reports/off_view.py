"""Cells a reviewer must have explained: off-view success above in-view success, beyond the intervals.

A policy trained from one camera should not do better from another. Where it does by more than chance allows,
something else is at work (the train camera cannot see what matters, the task is solved open loop, a bug), and
the table must say what before it is published (issue "Leaderboard v2"). :func:`off_view_above` finds them per
task: for each (setting, encoder, task, off-view condition), the encoder's episodes pooled over its runs, where
the Wilson 95% interval of the off-view success lies entirely above that of the same runs' in-view success.
The explanation of each is written by hand, once it is found, in ``{name}-explanations.yaml`` beside the page::

    - {env: MultiView-ButtonPress-v0, encoder: mv-mae, condition: front@+30 / none, explanation: "..."}

and the page shows it beside the cell; a cell without one reads **unexplained**.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import yaml

from mvbench.errors import MvbenchError
from mvbench.evaluation.results import wilson
from mvbench.reports.aggregate import SETTING_KEYS, setting_text

#: The keys of an explanation entry, every one required.
EXPLANATION_KEYS = ("env", "encoder", "condition", "explanation")


def off_view_above(runs: pd.DataFrame) -> list[dict[str, Any]]:
    """Every (setting, encoder label, env, off-view condition) whose pooled off-view Wilson interval lies above
    the pooled in-view one of the same runs, sorted; ``runs`` is :func:`mvbench.reports.aggregate.run_scores`'."""
    if runs.empty:
        return []
    keys = [*SETTING_KEYS, "label", "env"]
    recs = runs.astype(object).where(runs.notna(), None).to_dict("records")
    in_view: dict[tuple, list[int]] = {}
    for r in recs:
        if r["reference"] and r["n"]:
            k_n = in_view.setdefault((*(r[k] for k in keys), r["run"]), [0, 0])
            k_n[0], k_n[1] = k_n[0] + int(r["successes"]), k_n[1] + int(r["n"])
    pooled: dict[tuple, dict[str, Any]] = {}
    for r in recs:
        ref = in_view.get((*(r[k] for k in keys), r["run"]))
        if r["reference"] or not r["n"] or ref is None:
            continue
        p = pooled.setdefault((*(r[k] for k in keys), r["condition"]),
                              {**{k: r[k] for k in keys}, "encoder": r["encoder"], "condition": r["condition"],
                               "shift_deg": r["shift_deg"], "runs": 0, "k_off": 0, "n_off": 0, "k_in": 0, "n_in": 0})  # fmt: skip
        p["runs"] += 1
        p["k_off"], p["n_off"] = p["k_off"] + int(r["successes"]), p["n_off"] + int(r["n"])
        p["k_in"], p["n_in"] = p["k_in"] + ref[0], p["n_in"] + ref[1]
    out = []
    for p in pooled.values():
        off_low, off_high = wilson(p["k_off"], p["n_off"])
        in_low, in_high = wilson(p["k_in"], p["n_in"])
        if off_low > in_high:
            out.append({**p, "off": p["k_off"] / p["n_off"], "off_low": off_low, "off_high": off_high,
                        "in_view": p["k_in"] / p["n_in"], "in_low": in_low, "in_high": in_high})  # fmt: skip
    out.sort(key=lambda r: (setting_text({k: r[k] for k in SETTING_KEYS}), r["env"], r["label"], r["condition"]))
    return out


def load_explanations(path: str | os.PathLike) -> list[dict[str, str]]:
    """The hand-written explanations (a YAML list of :data:`EXPLANATION_KEYS` mappings); none if no file."""
    path = Path(path)
    if not path.exists():
        return []
    try:
        data = yaml.safe_load(path.read_text()) or []
    except yaml.YAMLError as exc:
        raise MvbenchError(f"explanations file {str(path)!r} is not valid YAML ({exc})") from None
    if not isinstance(data, list):
        raise MvbenchError(f"explanations file {str(path)!r} must be a list of {', '.join(EXPLANATION_KEYS)} entries")
    for i, e in enumerate(data):
        if not isinstance(e, dict) or sorted(e) != sorted(EXPLANATION_KEYS):
            raise MvbenchError(f"explanations file {str(path)!r}: entry {i} must have exactly the keys "
                               f"{', '.join(EXPLANATION_KEYS)}")  # fmt: skip
    return [{k: str(e[k]) for k in EXPLANATION_KEYS} for e in data]


def _explanation(r: Mapping[str, Any], explanations: Sequence[Mapping[str, str]]) -> str:
    for e in explanations:
        if (e["env"], e["encoder"], e["condition"]) == (r["env"], str(r["encoder"]), r["condition"]):
            return e["explanation"]
    return "**unexplained**"


def to_markdown(found: Sequence[Mapping[str, Any]], explanations: Sequence[Mapping[str, str]], name: str) -> str:
    """The page's section on these cells (always present, so that "none" is said too)."""
    lines = ["## Off-view above in view", "",
             "Where an encoder's off-view success, episodes pooled over its runs, has a Wilson 95% interval entirely "
             "above that of the same runs' in-view success in the same task (`mvbench/reports/off_view.py`). A policy "
             "should not do better from a camera it was not trained on; each such cell is explained by hand in "
             f"`{name}-explanations.yaml` beside this page before the table is published.", ""]  # fmt: skip
    if not found:
        return "\n".join(lines + ["None.", ""])
    lines += ["| setting | task | encoder | condition | runs | in view | off view | explanation |",
              "|---|---|---|---|---:|---:|---:|---|"]  # fmt: skip
    for r in found:
        lines.append(f"| {setting_text({k: r[k] for k in SETTING_KEYS})} | {r['env']} | {r['label']} | {r['condition']} "
                     f"| {r['runs']} | {r['in_view']:.2f} [{r['in_low']:.2f}, {r['in_high']:.2f}] "
                     f"| {r['off']:.2f} [{r['off_low']:.2f}, {r['off_high']:.2f}] | {_explanation(r, explanations)} |")  # fmt: skip
    return "\n".join(lines) + "\n"

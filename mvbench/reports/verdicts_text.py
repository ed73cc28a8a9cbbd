"""The verdicts in words: the summary and the compact table that open ``{name}.md``, and ``{name}-verdicts.md``.

Everything here reads the table of :func:`mvbench.reports.verdicts.verdicts` (and, for the compact table, the
aggregates of the pooled and per-task matrices); nothing is computed again::

    from mvbench.reports import verdicts_text
    verdicts_text.summary(table)                               # "## Summary": the verdicts that hold, as x > y (+diff)
    verdicts_text.compact_table(pooled, per_task, table)       # "## Success by condition"
    verdicts_text.to_markdown(table, name)                     # {name}-verdicts.md
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import pandas as pd

from mvbench.reports.aggregate import CONFIDENCE, SCORE_TITLES, SETTING_KEYS, _rows, condition_head, setting_text
from mvbench.reports.permutation import smallest_p
from mvbench.reports.verdicts import ALPHA, BETTER, FAMILY, NOT_SIGNIFICANT, ONE_RUN, POOLED, RULE

#: What ``x > y`` says, per score.
_MEANS = {"success": "x's mean success is higher", "relative": "x keeps more of its in-view success"}


def _p(v: Any) -> str:
    return f"{float(v):.1e}" if float(v) < 1e-4 else f"{float(v):.2g}"


def _where(r: Mapping[str, Any]) -> str:
    """A condition in words: ``front@+20`` (20°), with its eval jitter unless that is ``none``."""
    jitter = "" if str(r["eval_jitter"]) == "none" else f" with eval jitter `{r['eval_jitter']}`"
    shift = "" if r["shift_deg"] is None else f" ({float(r['shift_deg']):.0f}°)"
    return f"`{r['eval_view']}`{jitter}{shift}"


def _and(words: Sequence[str], conjunction: str = "and") -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + f" {conjunction} " + words[-1]


def _group(rows: Iterable[Mapping[str, Any]], *keys: str) -> dict[tuple, list[dict[str, Any]]]:
    out: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(tuple(r.get(k) for k in keys), []).append(dict(r))
    return out


def _families(table: pd.DataFrame) -> dict[tuple, list[dict[str, Any]]]:
    """The table's rows by setting, then score (the order of :data:`~mvbench.reports.aggregate.SCORE_TITLES`)."""
    fams = _group(_rows(table), *SETTING_KEYS, "score")
    settings = list(dict.fromkeys(k[:-1] for k in fams))
    return dict(sorted(fams.items(), key=lambda kv: (settings.index(kv[0][:-1]), list(SCORE_TITLES).index(kv[0][-1]))))


def _title(key: tuple, several: bool) -> str:
    score = SCORE_TITLES[key[-1]] if key[-1] == "success" else "Relative success"
    return f"{setting_text(dict(zip(SETTING_KEYS, key[:-1])))}, {score.lower()}" if several else score


def _caveat(r: Mapping[str, Any], rows: Sequence[Mapping[str, Any]]) -> str:
    """For a pooled verdict: the tasks where the other encoder is ahead (the pooled mean hides them)."""
    other = [t for t in rows if t["task"] != POOLED and t["condition"] == r["condition"]
             and (t["x"], t["y"]) == (r["y"], r["x"]) and float(t["difference"]) > 0]  # fmt: skip
    if not other:
        return ""
    how = {BETTER: "", NOT_SIGNIFICANT: ", not significantly"}
    ahead = _and([f"{t['task']} by {float(t['difference']):.2f}{how.get(t['verdict'], '')}" for t in other])
    return f"; {r['y']} ahead on {ahead}"


def _losers(rs: Sequence[Mapping[str, Any]], rows: Sequence[Mapping[str, Any]]) -> str:
    """``x > a (+0.28), b (+0.41)``: one winner's verdicts in a condition, closest first."""
    beaten = sorted(rs, key=lambda r: (float(r["difference"]), str(r["y"])))
    caveat = (lambda r: _caveat(r, rows)) if rs[0]["task"] == POOLED else (lambda r: "")
    return f"{rs[0]['x']} > " + ", ".join(f"{r['y']} ({float(r['difference']):+.2f}{caveat(r)})" for r in beaten)


def _condition_line(rs: Sequence[Mapping[str, Any]], rows: Sequence[Mapping[str, Any]]) -> str:
    """The verdicts that hold in one condition (and task), winners with the most wins first."""
    wins = _group(rs, "x")
    order = sorted(wins, key=lambda k: (-len(wins[k]), str(k[0])))
    return "; ".join(_losers(wins[k], rows) for k in order)


def _floor_note(rows: Sequence[Mapping[str, Any]], m: int) -> str:
    """Where no per-task p can pass Holm's first threshold: say so, with the smallest p a task's test can give."""
    tested = [r for r in rows if r["task"] != POOLED and r["p"] is not None]
    if not tested or not m:
        return ""
    r = min(tested, key=lambda r: smallest_p(int(r["n_runs_x"]), int(r["n_runs_y"])))
    floor = smallest_p(int(r["n_runs_x"]), int(r["n_runs_y"]))
    if floor <= ALPHA / m:
        return ""
    what = "per-task difference" if any(t["task"] == POOLED for t in rows) else "difference"
    return (f" No {what} can hold here: with {r['n_runs_x']} runs against {r['n_runs_y']}, a task's "
            f"permutation test cannot give p below {_p(floor)}, and Holm's first threshold is "
            f"{ALPHA}/{m} = {_p(ALPHA / m)}; more runs per encoder would be needed.")  # fmt: skip


def _paragraph(rows: list[dict[str, Any]]) -> str:
    m = int(rows[0]["family_size"])
    holds = [r for r in rows if r["verdict"] == BETTER]
    parts = []
    if holds:
        parts.append(f"`x > y`: {_MEANS[rows[0]['score']]}, after Holm correction; in brackets the difference in mean.")
    for (_, task), rs in _group(holds, "condition", "task").items():
        where = f"Pooled over the {rs[0]['n_tasks']} tasks at {_where(rs[0])}" if task == POOLED else (
            f"On {task} at {_where(rs[0])}")  # fmt: skip
        parts.append(f"{where}: {_condition_line(rs, rows)}.")
    if not m:
        parts.append("No pair has two or more runs on both sides, so nothing is tested.")
    elif holds:
        parts.append(f"Nothing else differs after Holm correction across {m} pairs.")
    else:
        parts.append(f"No difference holds after Holm correction across {m} pairs.")
    one = sorted({r[s] for r in rows for s in ("x", "y") if int(r[f"n_runs_{s}"]) < 2})
    if one:
        each = "it has one run" if len(one) == 1 else "they have one run each"
        parts.append(f"No verdict involves {_and(one, 'or')}: {each}.")
    return " ".join(parts) + _floor_note(rows, m)


def summary(table: pd.DataFrame) -> str:
    """``## Summary``: per setting and score, the verdicts that hold after Holm correction, pooled over tasks and
    per task, one sentence per condition (``state > pixels (+0.28), blind (+0.93); pixels > blind (+0.65)``: each
    winner with the encoders it beats and the difference in mean, closest first; a pooled verdict names the tasks
    where the other encoder is ahead); then how many pairs were compared, and who has one run."""
    fams = _families(table)
    several = len({k[:-1] for k in fams}) > 1
    out = ["## Summary", "", f"{RULE}; {FAMILY} (`mvbench/reports/verdicts.py`, docs/evaluation.md, *Verdicts*)."]
    if not fams:
        out += ["", "No two encoders were compared."]
    for key, rows in fams.items():
        out += ["", f"**{_title(key, several)}.** {_paragraph(rows)}"]
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------------------------- the compact table


def compact_table(pooled: pd.DataFrame, per_task: pd.DataFrame, table: pd.DataFrame, name: str = "results") -> str:
    """``## Success by condition``: per setting one table, a row per (task, encoder), pooled first, a column per
    condition; each cell the mean success [95% interval], and **> a, b** where the encoder is better than a and
    b after Holm correction.

    Args:
        pooled: :func:`~mvbench.reports.aggregate.aggregate` of the score matrices.
        per_task: the same of their :func:`~mvbench.reports.verdicts.task_matrices`.
        table: :func:`~mvbench.reports.verdicts.verdicts`.
    """
    aggs = [
        {**r, "task": POOLED if int(r["n_tasks"]) > 1 else r["tasks"]} for r in _rows(pooled) if r["score"] == "success"
    ]
    aggs += [{**r, "task": r["tasks"]} for r in _rows(per_task) if r["score"] == "success"]
    beaten: dict[tuple, list[str]] = {}
    tested: dict[tuple, set[str]] = {}  # the encoders with a verdict row in each (setting, condition, task)
    for r in _rows(table):
        if r["score"] != "success":
            continue
        where = (*(r.get(k) for k in SETTING_KEYS), r["condition"], r["task"])
        if r["p"] is not None:
            tested.setdefault(where, set()).update((r["x"], r["y"]))
        if r["verdict"] == BETTER:
            beaten.setdefault((*where, r["x"]), []).append(r["y"])
    out = ["## Success by condition", "",
           f"Mean success over runs (`{POOLED}`: the mean over tasks of each task's mean over runs) with its "
           f"stratified-bootstrap {CONFIDENCE:.0%} interval; **> a, b**: better than a and b in that task and "
           f"condition after Holm correction (`{name}-verdicts.csv`, p_adjusted < {ALPHA}); **> all others**: than "
           "every other encoder tested there, **> all but a**: than all of them but a. Means, because the "
           "verdicts test the difference in mean; an encoder with one run has no verdict. Per checkpoint below; "
           "IQMs under *Aggregates over runs*."]  # fmt: skip
    settings = _group(aggs, *SETTING_KEYS)
    for key, rs in settings.items():
        if len(settings) > 1:
            out += ["", f"### {setting_text(dict(zip(SETTING_KEYS, key)))}"]
        conds = {r["condition"]: r for r in reversed(rs)}
        conds = {c: conds[c] for c in dict.fromkeys(r["condition"] for r in rs)}  # in order of shift
        out += ["", "| task | encoder | runs | " + " | ".join(condition_head(r) for r in conds.values()) + " |",
                "|---|---|---:|" + "---:|" * len(conds)]  # fmt: skip
        at = {(r["task"], r["label"], r["condition"]): r for r in rs}
        tasks = list(dict.fromkeys(r["task"] for r in rs))
        labels = sorted({r["label"] for r in rs})
        for task in tasks:
            n_tasks = max(int(r["n_tasks"]) for r in rs if r["task"] == task)
            first = f"{POOLED} ({n_tasks} tasks)" if task == POOLED else task
            for label in labels:
                mine = [at.get((task, label, c)) for c in conds]
                if not any(mine):
                    continue
                runs = max(int(r["n_runs"]) for r in mine if r)
                cells = [_cell(r, beaten.get((*key, c, task, label), []), tested.get((*key, c, task), set()) - {label})
                         for c, r in zip(conds, mine)]  # fmt: skip
                out.append(
                    f"| {first} | {label} | {runs}{', no verdict' if runs < 2 else ''} | " + " | ".join(cells) + " |"
                )
                first = ""
        if any(r["in_distribution"] for r in conds.values()):
            out += ["", "† in distribution: the condition's viewpoints can be ones the policy was trained on."]
    return "\n".join(out) + "\n"


def _beaten_text(beaten: Sequence[str], others: set[str]) -> str:
    """``a, b``; ``all others`` where an encoder beats every other one tested there (three or more), ``all but a``
    where it beats all but one or two of four or more."""
    missed = sorted(others - set(beaten))
    if len(others) >= 3 and not missed:
        return "all others"
    if len(others) >= 4 and len(missed) <= 2 and len(beaten) >= 2:
        return f"all but {', '.join(missed)}"
    return ", ".join(beaten)


def _cell(r: Mapping[str, Any] | None, beaten: Sequence[str], others: set[str] = frozenset()) -> str:
    if r is None:
        return "—"
    if r["mean"] is None:
        return "skipped"
    text = f"{float(r['mean']):.2f}"
    if int(r["n_runs"]) > 1:  # one run's interval has no width
        text += f" [{float(r['mean_low']):.2f}, {float(r['mean_high']):.2f}]"
    return text + (f" **> {_beaten_text(beaten, others)}**" if beaten else "")


# ----------------------------------------------------------------------------------------- verdicts.md


def _line(rs: Sequence[Mapping[str, Any]]) -> str:
    r0 = rs[0]
    where = f"pooled over {r0['n_tasks']} tasks" if r0["task"] == POOLED else r0["task"]
    parts = [f"**`{r['x']}` > `{r['y']}`** (difference {float(r['difference']):.2f}, p {_p(r['p'])}, p_adj "
             f"{_p(r['p_adjusted'])}; P(X > Y) {float(r['p_improvement']):.2f} [{float(r['p_improvement_low']):.2f}, "
             f"{float(r['p_improvement_high']):.2f}])" for r in rs if r["verdict"] == BETTER]  # fmt: skip
    for verdict, words in ((NOT_SIGNIFICANT, "not significant"), (ONE_RUN, "no verdict, one run")):
        n = sum(1 for r in rs if r["verdict"] == verdict)
        if n:
            parts.append(f"{words}: {n}")
    return f"- {_where(r0)}, {where}: " + "; ".join(parts) + "."


def to_markdown(table: pd.DataFrame, name: str = "results") -> str:
    """``{name}-verdicts.md``: per setting and score, the family's size, then per condition and task (pooled
    first) the verdicts that hold, with their effect sizes, and how many pairs do not differ or have one run."""
    fams = _families(table)
    out = ["# Which differences hold", "",
           f"{RULE}; {FAMILY}. Every pair is in `{name}-verdicts.csv`, with its p, its Holm-corrected p and, as "
           "effect sizes, both means and P(X > Y) with their stratified-bootstrap intervals "
           "(`mvbench/reports/verdicts.py`; docs/evaluation.md, *Verdicts*)."]  # fmt: skip
    setting = None
    for key, rows in fams.items():
        if key[:-1] != setting:
            setting = key[:-1]
            out += ["", f"## {setting_text(dict(zip(SETTING_KEYS, setting)))}"]
        m, held = int(rows[0]["family_size"]), sum(r["verdict"] == BETTER for r in rows)
        out += ["", f"### {SCORE_TITLES[key[-1]]}", "",
                f"{m} pairs corrected together; {held} hold.{_floor_note(rows, m)}", "",
                *(_line(rs) for rs in _group(rows, "condition", "task").values())]  # fmt: skip
    return "\n".join(out) + "\n"

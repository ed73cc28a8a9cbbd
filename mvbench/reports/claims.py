"""Each paper's headline claim, tested here: ``leaderboard/claims.md`` and ``claims.csv`` from kept result files.

    mvbench claims leaderboard/claims.yaml --out leaderboard

A claim (one entry of the YAML's ``claims``) compares two sides, ``x`` and ``y``, over runs:

* ``kind: cells``: closed-loop result cells (a sweep's ``cells.jsonl.gz`` or results directory), filtered by
  ``where`` (cell fields) and each side's own fields (``x: {encoder: vanp}``); a run is one (pretraining
  seed, policy seed), its score the mean ``score`` (default ``success``) of its cells in each task the claim
  selects, so several tasks make a runs x tasks matrix, compared stratified by task;
* ``kind: values``: one number per pretraining seed from an evidence JSON (``x: measures.raw.vipila``, a dotted
  path to a list), e.g. a probe's cross-view cosine; ``paired: true`` when value i of both sides comes from
  seed i (then the test flips the signs of the per-seed differences).

A score where lower is better (an error, e.g. VANP's future-position MSE) says ``better: lower``: the verdict
then reads "x ahead" as x *below* y, and the difference is y - x (so a positive difference is x ahead either way).

The claim says what the paper found (``expect``): ``better`` (x above y) or ``not-worse`` (x no more than
``margin`` below y: "matches"). The verdict (:func:`verdict`):

* ``better`` *holds* when the Holm-corrected p-value of the two-sided permutation test (the claims of one
  paper are one family) is below ``alpha`` and x is ahead; it *does not hold* when the difference's interval
  lies at or below ``min_effect`` (default 0: x is not ahead) or x is significantly behind;
* ``not-worse`` *holds* when the interval's lower end is above ``-margin``, and *does not hold* when its upper
  end is below ``-margin``;
* otherwise *inconclusive*. The interval is the stratified bootstrap of the difference in mean over runs, at
  the Bonferroni level 1 - alpha / (the paper's number of claims), so the intervals of a paper's claims hold
  together. An inconclusive ``better`` says so where no p-value could pass with its runs.

A claim with fewer than ``min_runs`` runs on a side, or whose source is missing, gets no verdict and says what
to run. Everything is deterministic: the same files give the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from mvbench.errors import MvbenchError, unknown
from mvbench.reports.permutation import permutation_p, smallest_p
from mvbench.reports.verdicts import holm
from mvbench.storage import write_atomic

KINDS = ("cells", "values")
EXPECT = ("better", "not-worse")
HOLDS, DOES_NOT_HOLD, INCONCLUSIVE, NOT_MEASURED = "holds", "does not hold", "inconclusive", "not measured"
REPS = 10_000
REQUIRED = ("id", "paper", "figure", "claim", "paper_result", "kind", "source", "x", "y", "expect", "differences")
OPTIONAL = ("where", "score", "margin", "min_effect", "paired", "better", "sweep", "command", "note")
#: ``better``: which way a score is better.
BETTER = ("higher", "lower")
FIELDS = ("id", "paper", "figure", "claim", "paper_result", "x", "y", "score", "better", "expect", "n_x", "n_y",
          "n_tasks",
          "mean_x", "mean_y", "difference", "difference_low", "difference_high", "level", "p", "p_adjusted",
          "verdict", "reason", "source", "differences")  # fmt: skip


# ------------------------------------------------------------------------------------ the config
def load_config(path: str | os.PathLike) -> dict[str, Any]:
    """The claims file, checked: every claim has the required fields, known kinds and expectations."""
    try:
        cfg = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MvbenchError(f"claims file {str(path)!r} is not readable YAML ({exc})") from None
    if not isinstance(cfg, dict) or not isinstance(cfg.get("claims"), list) or not cfg["claims"]:
        raise MvbenchError(f"claims file {str(path)!r} needs a non-empty list under `claims`")
    seen = set()
    for c in cfg["claims"]:
        name = c.get("id", "?") if isinstance(c, dict) else "?"
        if not isinstance(c, dict):
            raise MvbenchError(f"claim {name!r} in {str(path)!r} must be a mapping")
        missing = [k for k in REQUIRED if k not in c]
        if missing:
            raise MvbenchError(f"claim {name!r} in {str(path)!r} lacks {', '.join(missing)}")
        extra = sorted(set(c) - set(REQUIRED) - set(OPTIONAL))
        if extra:
            raise unknown(f"field of claim {name!r}", extra[0], REQUIRED + OPTIONAL)
        if c["kind"] not in KINDS:
            raise unknown(f"kind of claim {name!r}", c["kind"], KINDS)
        if c["expect"] not in EXPECT:
            raise unknown(f"expect of claim {name!r}", c["expect"], EXPECT)
        if c.get("better", "higher") not in BETTER:
            raise unknown(f"better of claim {name!r}", c["better"], BETTER)
        if name in seen:
            raise MvbenchError(f"claim id {name!r} appears twice in {str(path)!r}")
        seen.add(name)
    return {"alpha": 0.05, "min_runs": 5, **cfg}


# ------------------------------------------------------------------------------------ the runs of each side
def _side_text(side: Any) -> str:
    if isinstance(side, Mapping):
        return ", ".join(f"{k}={v}" for k, v in side.items())
    return str(side)


def _matches(df: pd.DataFrame, fields: Mapping[str, Any]) -> pd.Series:
    keep = pd.Series(True, index=df.index)
    for k, v in fields.items():
        if k not in df.columns:
            raise MvbenchError(f"cells have no field {k!r} (a claim's `where`, `x` or `y`)")
        keep &= df[k].astype(str) == str(v)
    return keep


def cell_runs(cells: pd.DataFrame, where: Mapping[str, Any], side: Mapping[str, Any],
              score: str = "success") -> tuple[np.ndarray, list[str]]:  # fmt: skip
    """Runs x tasks scores of one side: each (pretraining seed, policy seed)'s mean ``score`` per task; runs
    missing a task are left out. Returns the matrix and the tasks, sorted."""
    sel = cells[_matches(cells, where) & _matches(cells, side)]
    if score not in cells.columns:
        raise MvbenchError(f"cells have no score {score!r}")
    sel = sel[sel[score].notna()]
    if sel.empty:
        return np.zeros((0, 0)), []
    pre = sel["pretrain_seed"].astype(str) if "pretrain_seed" in sel else ""
    sel = sel.assign(_run=pre + "/" + sel["seed"].astype(str))
    table = sel.groupby(["_run", "env"])[score].mean().unstack("env").dropna()
    return table[sorted(table.columns)].to_numpy(float), sorted(table.columns)


def _dotted(data: Any, path: str) -> Any:
    for part in path.split("."):
        if not isinstance(data, Mapping) or part not in data:
            raise MvbenchError(f"evidence has no {path!r} (stopped at {part!r})")
        data = data[part]
    return data


def value_runs(source: str | os.PathLike, path: str) -> np.ndarray:
    """One side of a ``values`` claim: the list at dotted ``path`` of the JSON file, one number per seed."""
    values = _dotted(json.loads(Path(source).read_text()), path)
    if not isinstance(values, list) or not all(isinstance(v, (int, float)) for v in values):
        raise MvbenchError(f"{path!r} in {str(source)!r} must be a list of numbers, one per seed")
    return np.asarray(values, float).reshape(-1, 1)


# ------------------------------------------------------------------------------------ the statistics
def _rng(claim_id: str) -> np.random.Generator:
    return np.random.default_rng(int.from_bytes(hashlib.sha256(claim_id.encode()).digest()[:8], "little"))


def difference_interval(x: np.ndarray, y: np.ndarray, level: float, rng: np.random.Generator,
                        paired: bool = False, reps: int = REPS) -> tuple[float, float]:  # fmt: skip
    """Bootstrap interval of mean(x) - mean(y) (runs x tasks, the mean over tasks of each task's mean over runs),
    resampling runs within each side, or the seeds of a paired claim together."""
    if paired:
        d = (x - y).mean(axis=1)
        stats = d[rng.integers(0, len(d), (reps, len(d)))].mean(axis=1)
    else:
        bx = x[rng.integers(0, len(x), (reps, len(x)))].mean(axis=1).mean(axis=1)
        by = y[rng.integers(0, len(y), (reps, len(y)))].mean(axis=1).mean(axis=1)
        stats = bx - by
    tail = (1 - level) / 2 * 100
    low, high = np.percentile(stats, [tail, 100 - tail])
    return float(low), float(high)


def sign_flip_p(d: np.ndarray) -> float:
    """Exact two-sided sign-flip p-value of the mean of paired differences ``d`` (every one of 2^n signs)."""
    d = np.asarray(d, float)
    if len(d) > 20:
        raise ValueError("sign_flip_p enumerates 2^n signs: n <= 20")
    signs = 1 - 2 * ((np.arange(2 ** len(d))[:, None] >> np.arange(len(d))) & 1)
    stats = np.abs((signs * d).mean(axis=1))
    return float(np.mean(stats >= abs(d.mean()) - 1e-12))


def verdict(expect: str, difference: float, low: float, high: float, p_adjusted: float, alpha: float,
            margin: float = 0.0, min_effect: float = 0.0) -> tuple[str, str]:  # fmt: skip
    """The claim's verdict and the reason, from the difference x - y, its interval and the corrected p."""
    if expect == "better":
        if p_adjusted < alpha and difference > 0:
            return HOLDS, f"x ahead, Holm-corrected p {p_adjusted:.3g} < {alpha}"
        if p_adjusted < alpha and difference < 0:
            return DOES_NOT_HOLD, f"x significantly behind (Holm-corrected p {p_adjusted:.3g})"
        if high <= min_effect:
            return DOES_NOT_HOLD, f"the interval's upper end {high:+.3f} is at or below {min_effect:+.3f}"
        return INCONCLUSIVE, f"Holm-corrected p {p_adjusted:.3g}; the interval reaches above {min_effect:+.3f}"
    if low > -margin:
        return HOLDS, f"the interval's lower end {low:+.3f} is above -{margin:g}"
    if high < -margin:
        return DOES_NOT_HOLD, f"the interval's upper end {high:+.3f} is below -{margin:g}"
    return INCONCLUSIVE, f"the interval [{low:+.3f}, {high:+.3f}] contains -{margin:g}"


def _sides(c: Mapping[str, Any], root: Path) -> tuple[np.ndarray, np.ndarray, list[str]] | str:
    """Both sides' runs x tasks, or why there are none (the reason of a claim not measured)."""
    source = root / c["source"]
    how = c.get("command") or (f"mvbench sweep {c['sweep']}" if c.get("sweep") else None)
    if not source.exists():
        return f"no {c['source']} yet" + (f": run `{how}`" if how else "") + (f" ({c['note']})" if c.get("note") else "")
    if c["kind"] == "values":
        return value_runs(source, c["x"]), value_runs(source, c["y"]), ["-"]
    from mvbench.reports.leaderboard import load_rows

    cells = load_rows([source])
    where, score = c.get("where") or {}, c.get("score", "success")
    x, tx = cell_runs(cells, where, c["x"], score)
    y, ty = cell_runs(cells, where, c["y"], score)
    tasks = sorted(set(tx) & set(ty))
    if not tasks:
        return f"no task has runs of both sides in {c['source']}"
    return x[:, [tx.index(t) for t in tasks]], y[:, [ty.index(t) for t in tasks]], tasks


def evaluate_claims(cfg: Mapping[str, Any], root: str | os.PathLike = ".") -> pd.DataFrame:
    """One row per claim (:data:`FIELDS`), with its verdict. The claims of one paper are one family: Holm's
    correction and the Bonferroni level of the intervals count that paper's claims."""
    alpha, min_runs, claims = float(cfg["alpha"]), int(cfg["min_runs"]), cfg["claims"]
    family = {p: sum(c["paper"] == p for c in claims) for p in {c["paper"] for c in claims}}
    rows = []
    for c in claims:
        level = 1 - alpha / family[c["paper"]]
        row = {k: c.get(k) for k in ("id", "paper", "figure", "claim", "paper_result", "expect", "differences")}
        default_score = "success" if c["kind"] == "cells" else "value"
        better = c.get("better", "higher")
        row.update(x=_side_text(c["x"]), y=_side_text(c["y"]), score=c.get("score", default_score), better=better,
                   source=c["source"], level=level)  # fmt: skip
        sides = _sides(c, Path(root))
        if isinstance(sides, str):
            rows.append({**row, "verdict": NOT_MEASURED, "reason": sides})
            continue
        x, y, tasks = sides
        row.update(n_x=len(x), n_y=len(y), n_tasks=len(tasks))
        if len(x) < min_runs or len(y) < min_runs:
            rows.append({**row, "verdict": NOT_MEASURED, "reason": f"{len(x)} and {len(y)} runs; needs {min_runs} each"})
            continue
        paired = bool(c.get("paired", False))
        if paired and len(x) != len(y):
            raise MvbenchError(f"claim {c['id']!r} is paired but has {len(x)} and {len(y)} values")
        mx, my = float(x.mean(axis=0).mean()), float(y.mean(axis=0).mean())
        if better == "lower":  # every statistic on the negated scores: x ahead means x below y
            x, y = -x, -y
        low, high = difference_interval(x, y, level, _rng(c["id"]), paired)
        p = sign_flip_p((x - y).mean(axis=1)) if paired else permutation_p(x, y)
        floor = 2.0 ** (1 - len(x)) if paired else smallest_p(len(x), len(y), len(tasks))
        row.update(mean_x=mx, mean_y=my, difference=(mx - my) * (-1 if better == "lower" else 1), difference_low=low,
                   difference_high=high, p=p,
                   margin=float(c.get("margin", 0.0)), min_effect=float(c.get("min_effect", 0.0)), floor=floor)  # fmt: skip
        rows.append(row)
    for paper in sorted(family):
        tested = [i for i, r in enumerate(rows) if r["paper"] == paper and r.get("p") is not None]
        for i, q in zip(tested, holm([rows[i]["p"] for i in tested])):
            r = rows[i]
            r["p_adjusted"] = float(q)
            r["verdict"], r["reason"] = verdict(r["expect"], r["difference"], r["difference_low"], r["difference_high"],
                                                r["p_adjusted"], alpha, r.pop("margin"), r.pop("min_effect"))  # fmt: skip
            floor = r.pop("floor")
            if r["expect"] == "better" and r["verdict"] == INCONCLUSIVE and floor * len(tested) >= alpha:
                r["reason"] += (f"; no p can pass here: the smallest this test gives with these runs is {floor:.3g}, "
                                f"and Holm's first threshold is {alpha}/{len(tested)}")  # fmt: skip
    return pd.DataFrame(rows).reindex(columns=list(FIELDS))


# ------------------------------------------------------------------------------------ the page
def _num(v: Any, fmt: str = ".3f") -> str:
    return "" if v is None or (isinstance(v, float) and np.isnan(v)) else format(v, fmt)


def to_markdown(table: pd.DataFrame, cfg: Mapping[str, Any], config_path: str) -> str:
    alpha = float(cfg["alpha"])
    lines = [
        "# Each paper's headline claim, tested here",
        "",
        f"Written by `mvbench claims {config_path}` from the result files each row names; do not edit by hand. "
        "The rule (`mvbench/reports/claims.py`): a claim that x is *better* than y holds when the Holm-corrected "
        f"p-value of a two-sided permutation test (the claims of one paper are one family) is below {alpha} with x ahead, "
        "and does not hold when x is significantly behind or the interval of the difference lies at or below the "
        "claim's smallest effect; a claim that x is *not worse* (matches) holds when the interval's lower end is "
        "above minus its margin, and does not hold when its upper end is below it. Intervals: stratified bootstrap "
        "of the difference in mean over runs, at the Bonferroni level of the paper's family (1 − alpha / its claims; "
        f"the `level` column of claims.csv). A row with fewer than {cfg['min_runs']} runs a side is not measured. "
        "*x ahead by* is x − y, or y − x where the score is an error (lower is better: the `better` column).",
        "",
        "| claim | paper | paper's result | x vs y (score) | runs | x | y | x ahead by [interval] | p (Holm) | verdict |",
        "|---|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in table.to_dict("records"):
        runs = "" if pd.isna(r["n_x"]) else f"{int(r['n_x'])} / {int(r['n_y'])}"
        diff = ("" if pd.isna(r["difference"]) else
                f"{r['difference']:+.3f} [{r['difference_low']:+.3f}, {r['difference_high']:+.3f}]")  # fmt: skip
        p = "" if pd.isna(r["p"]) else f"{r['p']:.3g} ({r['p_adjusted']:.3g})"
        score = r["score"] + (", lower is better" if r["better"] == "lower" else "")
        lines.append(f"| {r['claim']} | {r['paper']}, {r['figure']} | {r['paper_result']} | {r['x']} vs {r['y']} "
                     f"({score}) | {runs} | {_num(r['mean_x'])} | {_num(r['mean_y'])} | {diff} | {p} | "
                     f"**{r['verdict']}**: {r['reason']} |")  # fmt: skip
    lines += ["", "## What differs from each paper", ""]
    lines += [f"- **{r['id']}** ({r['paper']}, {r['figure']}): {r['differences']} Source: `{r['source']}`."
              for r in table.to_dict("records")]  # fmt: skip
    return "\n".join(lines) + "\n"


def write_claims(config_path: str | os.PathLike, out_dir: str | os.PathLike, root: str | os.PathLike = ".",
                 name: str = "claims") -> tuple[pd.DataFrame, list[Path]]:  # fmt: skip
    """Evaluate the claims file and write ``{name}.csv`` and ``{name}.md`` under ``out_dir``."""
    cfg = load_config(config_path)
    table = evaluate_claims(cfg, root)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv, md = out / f"{name}.csv", out / f"{name}.md"
    write_atomic(csv, table.to_csv(index=False, lineterminator="\n", float_format="%.6g"))
    write_atomic(md, to_markdown(table, cfg, Path(config_path).as_posix()))
    return table, [csv, md]

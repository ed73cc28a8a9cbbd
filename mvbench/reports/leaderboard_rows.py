"""How the leaderboard orders, groups and labels its rows: the helpers its tables and its plots share.

:mod:`mvbench.reports.leaderboard` writes the tables and :mod:`mvbench.reports.leaderboard_plots` draws the plots from
the same summary rows, so both take from here the order of rows (:func:`_row_key`, total: the cell hash
breaks every tie), the order of eval-view columns (:func:`_columns`: by angular shift from the train
cameras, ties by :func:`_view_key`), the fields that tell rows of one table or panel apart
(:func:`_varying`) and one reading of a missing value (None, NaN and ``pd.NA`` alike, :func:`_isna`).
Nothing here reads or writes a file.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import pandas as pd

from mvbench.reports.aggregate import train_sets as _train_sets

# Keys of one encoder: where one encoder has several in a table, they go into its row label.
_PER_ENCODER = ("weights_hash", "encoder_version")
# Keys that split one (env, protocol, train views) table into several when they vary.
_TABLE_EXTRAS = ("train_jitter", "eval_jitter", "demos", "budget", "width", "quality", "policy_version",
                 "harness_version")  # fmt: skip


# ----------------------------------------------------------------------------------------- view order


def _base(eval_view: Any) -> str:
    return str(eval_view or "").split("@", 1)[0]


def _offset(v: Any) -> float:
    return 0.0 if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def _shifted(eval_view: Any, azimuth_offset: Any) -> bool:
    return "@" in str(eval_view or "") or _offset(azimuth_offset) != 0.0


def _view_key(train_sets: Sequence[str], eval_view: Any, azimuth_offset: Any) -> tuple:
    """Column order: the train view(s) first, then the other named views (by name), then the
    azimuth-shifted ones (those of a train view first), each base view by offset."""
    base = _base(eval_view)
    own = base in train_sets
    rank = train_sets.index(base) if own else 0
    return (int(_shifted(eval_view, azimuth_offset)), int(not own), rank, base, _offset(azimuth_offset),
            str(eval_view))  # fmt: skip


def _s(v: Any) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v)


def _n(v: Any) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return -math.inf
    return -math.inf if math.isnan(f) else f


def _row_key(r: Mapping[str, Any]) -> tuple:
    """A total, deterministic order of cell rows (the cell hash breaks every tie); an encoder's checkpoints
    in the order of their pretraining seeds."""
    return (_s(r.get("env")), _s(r.get("protocol")), _s(r.get("train_views")), _s(r.get("encoder")),
            _n(r.get("pretrain_seed")), _s(r.get("weights_hash")), _s(r.get("encoder_version")), _s(r.get("train_jitter")),
            _s(r.get("eval_jitter")), _n(r.get("demos")), _n(r.get("budget")), _n(r.get("width")),
            _s(r.get("quality")), _s(r.get("policy_version")), _n(r.get("harness_version")),
            _view_key(_train_sets(r.get("train_views")), r.get("eval_view"), r.get("azimuth_offset")),
            _n(r.get("seed")), _s(r.get("cell_hash")))  # fmt: skip


# -------------------------------------------------------------------------------------------- values


def _records(data: pd.DataFrame | Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    if isinstance(data, pd.DataFrame):
        recs = data.to_dict("records")
    else:
        recs = [dict(r) for r in data]
    return [{k: (None if _isna(v) else v) for k, v in r.items()} for r in recs]


def _isna(v: Any) -> bool:
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


# ---------------------------------------------------------------------------------- columns and labels


def _columns(recs: Sequence[Mapping[str, Any]]) -> list[str]:
    """The eval views of some summary rows by angular shift from the train cameras (their rows' mean
    ``shift_deg``; views without one last), ties in :func:`_view_key` order."""
    train: list[str] = []
    for r in recs:
        for s in _train_sets(r["train_views"]):
            if s not in train:
                train.append(s)
    keys, shifts = {}, {}
    for r in recs:
        keys.setdefault(r["eval_view"], _view_key(train, r["eval_view"], r["azimuth_offset"]))
        if not _isna(r.get("shift_deg")):
            shifts.setdefault(r["eval_view"], []).append(float(r["shift_deg"]))
    shift = {v: math.fsum(s) / len(s) for v, s in shifts.items()}
    return sorted(keys, key=lambda v: (v not in shift, round(shift.get(v, 0.0), 6), keys[v]))


def _varying(recs: Sequence[Mapping[str, Any]], fields: Iterable[str]) -> list[str]:
    """The fields that differ between rows; a per-encoder field (weights hash, encoder code version) only
    where one encoder has several."""
    out = []
    for f in fields:
        if f in _PER_ENCODER:
            seen: dict[str, set[str]] = {}
            for r in recs:
                seen.setdefault(_s(r.get("encoder")), set()).add(_s(r.get(f)))
            if any(len(v) > 1 for v in seen.values()):
                out.append(f)
        elif len({_s(r.get(f)) for r in recs}) > 1:
            out.append(f)
    return out


def _checkpoint_fields(recs: Sequence[Mapping[str, Any]]) -> list[str]:
    """Which of pretraining seed, weights hash and encoder code version tell one encoder's rows apart: those
    that differ, the weights hash left out where each pretraining seed names one checkpoint (per env, train
    view set and code version)."""
    fs = [f for f in ("pretrain_seed", *_PER_ENCODER) if len({_s(r.get(f)) for r in recs}) > 1]
    if "pretrain_seed" in fs and "weights_hash" in fs:
        hashes: dict[tuple, set[str]] = {}
        for r in recs:
            key = tuple(_s(r.get(k)) for k in ("env", "train_views", "pretrain_seed", "encoder_version"))
            hashes.setdefault(key, set()).add(_s(r.get("weights_hash")))
        if all(len(h) == 1 for h in hashes.values()):
            fs.remove("weights_hash")
    return fs


def _short(field: str, value: Any) -> str:
    """A value as a label shows it (a weights hash by its first 8 digits)."""
    return _s(value)[:8] if field == "weights_hash" else _s(value)

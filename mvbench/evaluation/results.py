"""Result files: one JSON file per evaluation cell, written atomically, with provenance.

A *cell* is (env id + version, encoder id + weights hash, protocol, train views, eval view, seed)
plus the rest of the evaluation config (jitters, demos, episodes, budget, image size, quality, the
policy's settings) and the versions of the code that computes it (:data:`HARNESS_VERSION` and the
encoder's and policy's :func:`code_version`). Its file is ``DIR/cells/<cell_hash>.json``; the hash
covers every field that changes the number, so a re-run finds finished cells by name and skips
them, a code change that bumps a version gets new cells, and two processes that compute the same
cell write the same file. Each file holds one flat row (:data:`ROW_FIELDS`; leaderboard/README.md
documents them); the leaderboard is derived from these files only.
"""

from __future__ import annotations

import datetime as _dt
import functools
import json
import math
import os
import subprocess
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from mvbench.storage import write_atomic

SCHEMA = 7
"""Version of the row format (2: ``width``, ``quality`` and the code versions became columns;
3: ``pretrain_seed`` and ``in_distribution``; 4: ``pretrain_steps``; 5: ``cpu_model`` and ``cpu_capability``,
with the whole :func:`mvbench.host.host_info` under ``host``; 6: ``split`` (the episode seeds' range),
``conditioning`` (``--condition``), ``train_scene`` and ``eval_scene``, and ``shift_range`` (in view,
interpolation or extrapolation); earlier rows were all ``test``, ``none`` and ``fixed``; 7: ``pretrain_envs``, the
envs whose demos the checkpoint was pretrained on, ``+``-joined: one, or several for multi-task pretraining)."""
CELLS = "cells"

#: The columns of a result row, in leaderboard order.
ROW_FIELDS = (
    "env", "env_version", "encoder", "weights_hash", "encoder_version", "protocol", "policy_version",
    "train_views", "eval_view", "train_jitter", "eval_jitter", "width", "quality", "azimuth_offset", "shift_deg",
    "in_distribution", "shift_range", "pretrain_seed", "pretrain_steps", "pretrain_envs", "seed", "split", "conditioning",
    "train_scene", "eval_scene", "demos", "budget", "n", "successes", "success",
    "ci_low", "ci_high", "auc", "max", "last4", "mean_length", "harness_version", "mvbench_version", "git_sha",
    "cpu_model", "cpu_capability", "config_hash", "cell_hash", "date", "wall_s", "schema",
)  # fmt: skip

#: Columns a row of an older schema may lack; read as None ("not recorded"), so that upgrading mvbench
#: does not recompute finished cells (their hash, which covers what changes the number, is unchanged).
LATER_FIELDS = {"in_distribution": 3, "pretrain_seed": 3, "pretrain_steps": 4, "cpu_model": 5, "cpu_capability": 5,
                "split": 6, "conditioning": 6, "shift_range": 6, "train_scene": 6, "eval_scene": 6, "pretrain_envs": 7}


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score 95% interval of a success rate (well behaved at 0/n and n/n, unlike the normal one)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


@functools.lru_cache(maxsize=1)
def git_sha() -> str:
    """The commit of the mvbench checkout (with ``+dirty`` for uncommitted changes), or ``unknown``."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        if sha.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10)  # fmt: skip
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance() -> dict[str, Any]:
    """Who computed a number, where and when: mvbench's version and commit, the host (numbers are bit-identical
    on one host, not across hosts: :mod:`mvbench.host`), the row schema and the date."""
    import mvbench
    from mvbench.host import host_info

    host = host_info()
    return {"mvbench_version": mvbench.__version__, "git_sha": git_sha(), "cpu_model": host["cpu_model"],
            "cpu_capability": host["cpu_capability"], "host": host, "schema": SCHEMA,
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}  # fmt: skip


def cell_path(root: str | os.PathLike, cell_hash: str) -> Path:
    return Path(root) / CELLS / f"{cell_hash}.json"


def _unrecorded(row: Mapping[str, Any], field: str) -> bool:
    """Whether ``row`` lacks ``field`` because its schema predates the column (:data:`LATER_FIELDS`)."""
    return field not in row and row.get("schema", SCHEMA) < LATER_FIELDS.get(field, 0)


def write_row(root: str | os.PathLike, row: Mapping[str, Any]) -> Path:
    missing = [k for k in ROW_FIELDS if k not in row]
    if missing:
        raise ValueError(f"result row lacks {missing}")
    path = cell_path(root, row["cell_hash"])
    write_atomic(path, json.dumps({k: row[k] for k in ROW_FIELDS} | dict(row), indent=2, default=float))
    return path


def read_row(path: str | os.PathLike) -> dict[str, Any] | None:
    """A finished cell's row, or None when the file is missing or not a complete row."""
    try:
        row = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict):
        return None
    for k in LATER_FIELDS:
        if _unrecorded(row, k):
            row[k] = None
    return row if all(k in row for k in ROW_FIELDS) else None


def read_rows(roots: Iterable[str | os.PathLike]) -> list[dict[str, Any]]:
    """Every finished cell under the given results directories (each cell once, by its hash)."""
    rows: dict[str, dict[str, Any]] = {}
    for root in roots:
        for path in sorted((Path(root) / CELLS).glob("*.json")):
            row = read_row(path)
            if row is not None:
                rows.setdefault(row["cell_hash"], row)
    return list(rows.values())

"""Result files: one JSON file per evaluation cell, written atomically, with provenance.

A *cell* is (env id + version, encoder id + weights hash, protocol, train views, eval view, seed)
plus the rest of the evaluation config (jitters, demos, episodes, budget). Its file is
``DIR/cells/<cell_hash>.json``; the hash covers every field that changes the number, so a re-run
finds finished cells by name and skips them, and two processes that compute the same cell write
the same file. Each file holds one flat row (:data:`ROW_FIELDS`; leaderboard/README.md documents
them); the leaderboard is derived from these files only.
"""

from __future__ import annotations

import datetime as _dt
import functools
import hashlib
import json
import math
import os
import subprocess
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

SCHEMA = 1
CELLS = "cells"

#: The columns of a result row, in leaderboard order.
ROW_FIELDS = (
    "env", "env_version", "encoder", "weights_hash", "protocol", "train_views", "eval_view",
    "train_jitter", "eval_jitter", "azimuth_offset", "shift_deg", "seed", "demos", "budget", "n", "successes",
    "success", "ci_low", "ci_high", "auc", "max", "last4", "mean_length", "mvbench_version", "git_sha",
    "config_hash", "cell_hash", "date", "wall_s", "schema",
)  # fmt: skip


def wilson(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score 95% interval of a success rate (well behaved at 0/n and n/n, unlike the normal one)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def stable_hash(obj: Any, length: int = 16) -> str:
    """sha256 of the canonical JSON of ``obj`` (sorted keys), first ``length`` hex digits."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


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
    import mvbench

    return {"mvbench_version": mvbench.__version__, "git_sha": git_sha(), "schema": SCHEMA,
            "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}  # fmt: skip


def write_atomic(path: str | os.PathLike, text: str | bytes) -> None:
    """Write a file so that readers see either nothing or all of it (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(text.encode() if isinstance(text, str) else text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cell_path(root: str | os.PathLike, cell_hash: str) -> Path:
    return Path(root) / CELLS / f"{cell_hash}.json"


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
    return row if isinstance(row, dict) and all(k in row for k in ROW_FIELDS) else None


def read_rows(roots: Iterable[str | os.PathLike]) -> list[dict[str, Any]]:
    """Every finished cell under the given results directories (each cell once, by its hash)."""
    rows: dict[str, dict[str, Any]] = {}
    for root in roots:
        for path in sorted((Path(root) / CELLS).glob("*.json")):
            row = read_row(path)
            if row is not None:
                rows.setdefault(row["cell_hash"], row)
    return list(rows.values())

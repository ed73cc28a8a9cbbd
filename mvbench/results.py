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
import hashlib
import json
import math
import os
import subprocess
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

SCHEMA = 4
"""Version of the row format (2: ``width``, ``quality`` and the code versions became columns;
3: ``pretrain_seed`` and ``in_distribution``; 4: ``pretrain_steps``)."""
CELLS = "cells"

HARNESS_VERSION = 1
"""Version of the code between an env id and a number, outside the encoder and policy classes:
collecting and re-rendering demos, rendering, cameras and jitter, the experts, feature extraction,
pretraining, policy training and closed-loop evaluation (the guarded list is in tests/test_identity.py).
Bump it when a change there can move a number: demos, features, default checkpoints and cells are all
keyed by it, so nothing computed by the old code is reused. leaderboard/README.md has the rule."""

#: The columns of a result row, in leaderboard order.
ROW_FIELDS = (
    "env", "env_version", "encoder", "weights_hash", "encoder_version", "protocol", "policy_version",
    "train_views", "eval_view", "train_jitter", "eval_jitter", "width", "quality", "azimuth_offset", "shift_deg",
    "in_distribution", "pretrain_seed", "pretrain_steps", "seed", "demos", "budget", "n", "successes", "success",
    "ci_low", "ci_high", "auc", "max", "last4", "mean_length", "harness_version", "mvbench_version", "git_sha",
    "config_hash", "cell_hash", "date", "wall_s", "schema",
)  # fmt: skip

#: Columns a row of an older schema may lack; read as None ("not recorded"), so that upgrading mvbench
#: does not recompute finished cells (their hash, which covers what changes the number, is unchanged).
LATER_FIELDS = {"in_distribution": 3, "pretrain_seed": 3, "pretrain_steps": 4}


def code_version(cls: type) -> str:
    """The code version of an encoder or policy class: the ``code_version`` of every class in its MRO
    that sets one itself, most derived first, e.g. ``"MAEEncoder=1,FrozenEncoder=1"``.

    Each class owns its number, so bumping a base class (shared preprocessing, say) changes the
    version of every class built on it, and a subclass's own bump changes only its own.
    """
    return ",".join(f"{c.__name__}={vars(c)['code_version']}" for c in cls.__mro__ if "code_version" in vars(c))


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


def _umask() -> int:
    """The process's umask, read without changing it where Linux reports it (``os.umask`` sets it,
    briefly, for every thread)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_atomic(path: str | os.PathLike, text: str | bytes) -> None:
    """Write a file so that readers see either nothing or all of it (temp file + rename).

    The file gets the permissions of an ordinary new file (0666 less the umask), not the 0600 that
    ``mkstemp`` gives its temp file: results, tables and plots are meant to be shared.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            f.write(text.encode() if isinstance(text, str) else text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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

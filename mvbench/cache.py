"""Where mvbench keeps what it can recompute: demo datasets, frozen features, default checkpoints.

``$MVBENCH_CACHE`` if set, else ``~/.cache/mvbench``. Everything under it is keyed by a hash of
what produced it, written atomically, and safe to delete.
"""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    return Path(os.environ.get("MVBENCH_CACHE") or Path.home() / ".cache" / "mvbench")


def cache_dir(*parts: str) -> Path:
    """``cache_root()/part/part/...`` (created)."""
    d = cache_root().joinpath(*parts)
    d.mkdir(parents=True, exist_ok=True)
    return d

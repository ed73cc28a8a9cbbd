"""Storage helpers every layer uses: where recomputable things live, locks, stable hashes, atomic writes.

* The cache: ``$MVBENCH_CACHE`` if set, else ``~/.cache/mvbench``, holds what mvbench can recompute
  (demo datasets, frozen features, default checkpoints). Everything under it is keyed by a hash of
  what produced it, written atomically, and safe to delete.
* Advisory file locks (``fcntl.flock``) so several processes can share a results or cache directory.
  The kernel drops a lock when its process dies, so a run killed with ``kill -9`` never leaves a
  stale lock behind: the next run simply takes it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def cache_root() -> Path:
    return Path(os.environ.get("MVBENCH_CACHE") or Path.home() / ".cache" / "mvbench")


def cache_dir(*parts: str) -> Path:
    """``cache_root()/part/part/...`` (created)."""
    d = cache_root().joinpath(*parts)
    d.mkdir(parents=True, exist_ok=True)
    return d


@contextlib.contextmanager
def file_lock(path: str | os.PathLike, blocking: bool = True) -> Iterator[bool]:
    """Hold an exclusive lock on ``path`` (created). Yields False when ``blocking=False`` and another
    process holds it (the body should then skip the work)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | (0 if blocking else fcntl.LOCK_NB))
        except BlockingIOError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def stable_hash(obj: Any, length: int = 16) -> str:
    """sha256 of the canonical JSON of ``obj`` (sorted keys), first ``length`` hex digits."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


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

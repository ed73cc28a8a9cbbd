"""Checks of user-given numbers and paths, shared by every config that validates before it works.

Each raises :class:`~mvbench.errors.MvbenchError` with one line that names the option and the bad
value and says what is valid, so that a bad option fails in milliseconds rather than after minutes
of collection or training, and before anything is written::

    positive_int("--episodes", cfg.episodes)
    seed("--seed", cfg.seed)
    out_dir("--out", cfg.out)           # absent or a directory, never an existing file
"""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path

from mvbench.errors import MvbenchError


def is_int(value: object) -> bool:
    """An integer, and not a bool."""
    # bool is an int subclass, but True steps or episodes are a mistake, not a count
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def positive_int(name: str, value: object, maximum: int | None = None) -> int:
    """``value`` as an int in ``[1, maximum]``."""
    if not is_int(value) or value < 1 or (maximum is not None and value > maximum):
        bound = f"positive (an integer in 1..{maximum})" if maximum is not None else "positive (an integer >= 1)"
        raise MvbenchError(f"{name} must be {bound}, got {value!r}")
    return int(value)


def non_negative_int(name: str, value: object) -> int:
    """``value`` as an int >= 0."""
    if not is_int(value) or value < 0:
        raise MvbenchError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


def seed(name: str, value: object) -> int:
    """A seed: numpy and gymnasium take only integers >= 0 (gymnasium fails after files exist)."""
    return non_negative_int(name, value)


def seed_list(name: str, seeds: list[int]) -> list[int]:
    """A non-empty list of distinct seeds (the same seed twice is the same run, counted twice: it would
    narrow an interval for nothing)."""
    if not seeds:
        raise MvbenchError(f"{name} needs at least one seed")
    for s in seeds:
        seed(name, s)
    repeated = sorted({s for s in seeds if seeds.count(s) > 1})
    if repeated:
        raise MvbenchError(f"{name} repeats seed {repeated[0]} in {','.join(map(str, seeds))}; give each seed once")
    return seeds


def positive_float(name: str, value: object) -> float:
    """``value`` as a finite float > 0 (NaN and inf are refused: they train nothing)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0:
        raise MvbenchError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _file_ancestor(path: Path) -> Path | None:
    """The first existing ancestor of ``path`` that is not a directory (mkdir would fail there)."""
    for parent in reversed(path.parents):
        if parent.exists() and not parent.is_dir():
            return parent
    return None


def out_dir(name: str, path: str | os.PathLike) -> Path:
    """An output directory: absent (it will be created) or a directory, and creatable."""
    p = Path(path)
    blocker = p if p.exists() and not p.is_dir() else _file_ancestor(p)
    if blocker is not None:
        raise MvbenchError(f"{name} {str(p)!r} cannot be a directory: {str(blocker)!r} is a file; choose another {name}")
    return p


def out_file(name: str, path: str | os.PathLike) -> Path:
    """An output file: not an existing directory, and its parent creatable."""
    p = Path(path)
    if p.is_dir():
        raise MvbenchError(f"{name} {str(p)!r} is a directory; give a file name")
    blocker = _file_ancestor(p)
    if blocker is not None:
        raise MvbenchError(f"{name} {str(p)!r} cannot be written: {str(blocker)!r} is a file, not a directory")
    return p

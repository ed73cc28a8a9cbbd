"""Where a run's time goes: wall-clock totals per named stage, per process.

The harness wraps each costly step in :func:`timed`; nested stages are named by their path, so
the render calls of a closed-loop episode (``episodes/render``) and of demo collection
(``demos/render``) are counted apart, and a parent's total includes its children's::

    from mvbench import timing
    timing.reset()
    ...                                   # pretrain, evaluate, ...
    print(timing.format_report(timing.snapshot()))

The stages the harness records: ``pretraining``, ``demos`` (collecting and re-rendering expert
demos; ``demos/render``, ``demos/physics`` inside), ``encoding`` (frozen features of the demos),
``policy training``, and ``episodes`` (closed loop; ``episodes/render``, ``episodes/physics``,
``episodes/encode``, ``episodes/act`` inside). What a stage's total leaves over its children (env
bookkeeping, resets, the expert) is reported as ``(other)``.

The totals are wall time of this process: with several worker processes, :func:`merge` adds
their snapshots (so the sum can exceed the sweep's wall time).
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager

_local = threading.local()
_lock = threading.Lock()
_totals: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])  # path -> [seconds, calls]


def _stack() -> list[str]:
    if not hasattr(_local, "stack"):
        _local.stack = []
    return _local.stack


@contextmanager
def timed(name: str) -> Iterator[None]:
    """Add the wall time of the block to stage ``name`` (under the stages that enclose it)."""
    stack = _stack()
    stack.append(name)
    path = "/".join(stack)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        dt = time.perf_counter() - t0
        stack.pop()
        with _lock:
            entry = _totals[path]
            entry[0] += dt
            entry[1] += 1


def path() -> tuple[str, ...]:
    """The stages enclosing the caller, outermost first (hand them to a worker thread with :func:`under`)."""
    return tuple(_stack())


@contextmanager
def under(stages: Iterable[str]) -> Iterator[None]:
    """Time this thread's blocks as nested in ``stages`` (another thread's :func:`path`): a worker thread's
    ``render`` then counts as ``episodes/render``, as on the thread that asked for it. Stages timed on
    several threads at once add up each thread's time, so children can sum to more than their parent."""
    stack = _stack()
    saved = stack[:]
    stack[:] = list(stages)
    try:
        yield
    finally:
        stack[:] = saved


def reset() -> None:
    with _lock:
        _totals.clear()


def snapshot() -> dict[str, dict[str, float]]:
    """``{path: {"s": seconds, "calls": n}}`` of everything timed in this process since :func:`reset`."""
    with _lock:
        return {k: {"s": v[0], "calls": int(v[1])} for k, v in sorted(_totals.items())}


def merge(snapshots: Iterable[Mapping[str, Mapping[str, float]]]) -> dict[str, dict[str, float]]:
    """The sum of several processes' snapshots."""
    out: dict[str, dict[str, float]] = {}
    for snap in snapshots:
        for k, v in snap.items():
            e = out.setdefault(k, {"s": 0.0, "calls": 0})
            e["s"] += float(v["s"])
            e["calls"] += int(v["calls"])
    return dict(sorted(out.items()))


def format_report(snap: Mapping[str, Mapping[str, float]], wall: float | None = None) -> str:
    """A table of stages, children indented under their parent, with each top stage's share of the total."""
    if not snap:
        return "no timed stages"
    tops = {k: v["s"] for k, v in snap.items() if "/" not in k}
    total = sum(tops.values())
    lines = [f"{'stage':<28}{'seconds':>10}{'share':>8}{'calls':>10}"]

    def row(label: str, s: float, calls: int | str) -> None:
        lines.append(f"{label:<28}{s:>10.1f}{(s / total if total else 0):>8.0%}{calls:>10}")

    for top in sorted(tops, key=lambda k: -tops[k]):
        row(top, snap[top]["s"], snap[top]["calls"])
        kids = {k: v for k, v in snap.items() if k.startswith(top + "/") and k.count("/") == 1}
        for k in sorted(kids, key=lambda k: -kids[k]["s"]):
            row("  " + k.split("/", 1)[1], kids[k]["s"], kids[k]["calls"])
        if kids:
            row("  (other)", max(0.0, snap[top]["s"] - sum(v["s"] for v in kids.values())), "")
    lines.append(f"{'timed total':<28}{total:>10.1f}")
    if wall is not None:
        lines.append(f"{'wall time':<28}{wall:>10.1f}")
    return "\n".join(lines)

"""The stratified permutation test behind the verdicts, computed exactly by counting, not by sampling.

Two encoders' runs in the same tasks, ``x`` (runs × tasks) and ``y``: the statistic is the difference in
mean score, D = the mean over tasks of (mean of x's runs − mean of y's runs), as
:func:`mvbench.reports.aggregate.aggregate`'s ``mean``. Under the null hypothesis that in each task the
two encoders' runs are exchangeable, each of the ∏ C(nx + ny, nx) relabellings of the runs, within each
task independently, is equally likely (a task's runs are independent of another task's: every task
pretrains and trains its own checkpoints). The two-sided p-value is the fraction of relabellings with
|D| ≥ |D observed|; the observed labelling is one of them, so p > 0::

    from mvbench.reports.permutation import permutation_p
    permutation_p([[0.9, 0.4], [0.8, 0.5]], [[0.2, 0.1], [0.3, 0.2]])   # 2 runs each in 2 tasks

No relabelling is drawn: D depends on a relabelling only through U, the sum over tasks of the scores
labelled x. The distribution of a task's part of U over its C(n, nx) subsets is a subset-sum count
(dynamic programming over the runs), and U's is the convolution of the tasks'. That is exact when the
scores lie on a common grid (a success rate is k/n: the grid is 1/lcm of the episode counts), and
otherwise floors every score to a grid of :data:`GRID_BINS` steps, which can only raise p (an upper
bound, so the test stays valid). Why not 10,000 random relabellings: their p cannot go below 1/10,001,
while Holm's first threshold over m pairs is 0.05/m, so in a family of more than 500 pairs no verdict
could hold at all; and counting needs no random seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

import numpy as np

#: The most grid steps of one task's subset sums (beyond it, the scores are floored to a coarser grid).
GRID_BINS = 1 << 16
_TOL = 1e-6  # in grid steps: where float rounding would otherwise split a tie


def permutation_p(x: Sequence[Sequence[float]] | np.ndarray, y: Sequence[Sequence[float]] | np.ndarray) -> float:
    """The two-sided stratified permutation p-value of the difference in mean score of ``x`` and ``y``.

    Args:
        x, y: scores, runs × tasks (the same tasks, in the same order); a 1-d array is one task.
    """
    return stratified_p(x, y)[0]


def stratified_p(x: Sequence[Sequence[float]] | np.ndarray,
                 y: Sequence[Sequence[float]] | np.ndarray) -> tuple[float, list[float]]:  # fmt: skip
    """:func:`permutation_p` pooled over the tasks, and that of each task alone, from one count per task."""
    x, y = (np.asarray(a, dtype=float).reshape(len(a), -1) for a in (x, y))
    if x.shape[1] != y.shape[1] or not len(x) or not len(y):
        raise ValueError(f"x and y must be runs × tasks of the same tasks, got {x.shape} and {y.shape}")
    nx, n = len(x), len(x) + len(y)
    w = np.vstack([x, y])
    w = w - w.min(axis=0)  # a task's shift moves every subset sum alike: D does not change
    step, exact = _grid(w, nx)
    q = np.round(w / step).astype(np.int64) if exact else np.floor(w / step).astype(np.int64)
    u_obs, centre = w[:nx].sum(axis=0) / step, nx / n * w.sum(axis=0) / step  # centre: U where D = 0
    pmfs = [_subset_sums(q[:, t], nx) for t in range(w.shape[1])]
    pooled = pmfs[0]
    for pmf in pmfs[1:]:
        pooled = _convolve(pooled, pmf)
    # Exact: U is the grid's sum Q. Floored: Q <= U < Q + nx per task, so every relabelling that might reach
    # |D observed| is counted.
    slack = 0 if exact else nx
    per_task = [_tail(pmf, u, c, slack) for pmf, u, c in zip(pmfs, u_obs, centre)]
    return _tail(pooled, u_obs.sum(), centre.sum(), slack * w.shape[1]), per_task


def _tail(pmf: np.ndarray, u_obs: float, centre: float, slack: int) -> float:
    """P(|U − centre| >= |u_obs − centre|) of the grid sum's distribution ``pmf``, ``slack`` steps generous."""
    r = abs(u_obs - centre)
    if r <= _TOL:
        return 1.0
    k = np.arange(len(pmf))
    extreme = (k > centre + r - slack - _TOL) | (k <= centre - r + _TOL)
    return float(min(1.0, pmf[extreme].sum()))


def smallest_p(nx: int, ny: int, tasks: int = 1) -> float:
    """The smallest p :func:`permutation_p` can give for ``nx`` against ``ny`` runs in ``tasks`` tasks: the two
    most extreme relabellings (one when nx ≠ ny) of all ∏ C(nx + ny, nx)."""
    return (2 if nx == ny else 1) / math.comb(nx + ny, nx) ** tasks


def _grid(w: np.ndarray, k: int) -> tuple[float, bool]:
    """The step of the integer grid for scores ``w`` (>= 0) and whether it is exact: 1/L for the least L
    that makes every score an integer multiple, if its subset sums of ``k`` fit :data:`GRID_BINS` steps;
    else the largest task's sum of its ``k`` highest scores over :data:`GRID_BINS`, floored."""
    top = float(np.sort(w, axis=0)[-k:].sum(axis=0).max())
    if top == 0.0:
        return 1.0, True
    scale = 1
    for _ in range(8):  # a few rounds: each multiplies L by one offending value's denominator
        v = w.ravel() * scale
        off = np.abs(v - np.round(v)) > 1e-9 * np.maximum(1.0, v)
        if not off.any():
            if top * scale <= GRID_BINS:
                return 1.0 / scale, True
            break
        d = _denominator(float(v[off][0]))
        if d is None or top * scale * d > GRID_BINS:
            break
        scale *= d
    return top / GRID_BINS, False


def _denominator(v: float, most: int = 1000) -> int | None:
    """The least d <= ``most`` that makes ``v`` · d an integer (to rounding), or None."""
    f = Fraction(v).limit_denominator(most)
    return f.denominator if abs(v - f.numerator / f.denominator) <= 1e-9 * max(1.0, abs(v)) else None


def _subset_sums(q: np.ndarray, k: int) -> np.ndarray:
    """The distribution of the sum of a uniformly random ``k``-subset of the integers ``q``: ``out[s]``."""
    total = int(np.sort(q)[len(q) - k :].sum())
    count = np.zeros((k + 1, total + 1))
    count[0, 0] = 1.0
    for v in q:  # numpy reads the right side before it writes the left (overlap), so this is one item added
        count[1:, v:] += count[:-1, : total + 1 - v]
    return count[k] / count[k].sum()


def _convolve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if min(len(a), len(b)) <= 512:
        return np.convolve(a, b)
    import scipy.signal

    return np.clip(scipy.signal.fftconvolve(a, b), 0.0, None)  # FFT rounding can leave -1e-18

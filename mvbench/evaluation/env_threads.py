"""A cell's envs stepped side by side on a few threads: the closed loop's rendering on every core.

    group = EnvThreads(lambda: make_eval_env(env_id, vs, "none"), n=10)   # 10 envs on default_threads(10)
    obs_info = group.call(lambda env, seed: env.reset(seed=seed), [(0, 7), (1, 8)])
    group.close()

A closed-loop step renders each live env's views, and software GL renders on the calling thread, so
one thread leaves every other core idle. :class:`EnvThreads` gives each env to one of a few worker
threads, which makes it, steps it and closes it: a GL context belongs to the thread that made it.
MuJoCo releases the GIL while it renders, so the envs' frames render in parallel. Each env's calls
run in the order they were made and results come back in the order asked, so episodes are the same
whatever the number of threads (tests/test_episode_batch.py). :class:`EnvGroup` is the same interface
on the calling thread, for envs made elsewhere.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor, wait
from typing import Any

import gymnasium as gym

from mvbench import timing
from mvbench.errors import MvbenchError

MAX_THREADS = 4
"""Most worker threads :func:`default_threads` gives (beyond a few, the GIL-held Python of a step dominates)."""


THREADS_VARIABLE = "MVBENCH_EPISODE_THREADS"
"""Caps :func:`default_threads` (``mvbench sweep`` sets it to 1 in its units, which get one core each)."""


def default_threads(n_envs: int) -> int:
    """Worker threads for ``n_envs`` envs: one per usable core, at most one per env, :data:`MAX_THREADS` and
    ``$MVBENCH_EPISODE_THREADS``."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    cap = os.environ.get(THREADS_VARIABLE, "")
    if cap:
        if not cap.isdigit() or int(cap) < 1:
            raise MvbenchError(f"{THREADS_VARIABLE}={cap!r} must be a positive whole number of threads")
        cores = min(cores, int(cap))
    return max(1, min(n_envs, cores, MAX_THREADS))


class EnvGroup:
    """Envs called on the calling thread (the caller made them and closes them)."""

    def __init__(self, envs: Sequence[gym.Env]):
        self.envs = list(envs)

    def __len__(self) -> int:
        return len(self.envs)

    def call(self, fn: Callable[[gym.Env, Any], Any], items: Sequence[tuple[int, Any]]) -> list[Any]:
        """``[fn(envs[i], arg) for i, arg in items]``."""
        return [fn(self.envs[i], arg) for i, arg in items]

    def close(self) -> None:
        """Nothing: the caller owns these envs."""


class EnvThreads(EnvGroup):
    """``n`` envs from ``make()``, env ``i`` made, called and closed on worker thread ``i % threads`` (with
    one thread, on the calling thread: the same envs and calls, without a hand-off per step).

    Args:
        make: builds one env (called on the worker thread that will own it).
        n: number of envs.
        threads: worker threads (default :func:`default_threads`).
    """

    def __init__(self, make: Callable[[], gym.Env], n: int, threads: int | None = None):
        threads = default_threads(n) if threads is None else max(1, min(int(threads), n))
        # one thread: the calling thread is it (every call comes from there), so no hand-off per step
        self._pools = [] if threads == 1 else [ThreadPoolExecutor(max_workers=1, thread_name_prefix="mvbench-env")
                                               for _ in range(threads)]  # fmt: skip
        self._owner = [i % threads for i in range(n)]
        self.envs = []
        error: BaseException | None = None
        made: list[Future] = [self._submit(i, make) for i in range(n)]
        for f in made:  # every env that was made is kept, so that close() frees it even when another failed
            try:
                self.envs.append(f.result())
            except BaseException as exc:  # noqa: BLE001 - re-raised once the others are closed
                error = error or exc
        if error is not None:
            self._owner = [self._owner[i] for i, f in enumerate(made) if f.exception() is None]
            self.close()
            raise error

    def _submit(self, i: int, fn: Callable, *args) -> Future:
        """``fn(*args)`` on env ``i``'s thread (now, on this thread, when there is only one)."""
        if self._pools:
            return self._pools[self._owner[i]].submit(fn, *args)
        f: Future = Future()
        try:
            f.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - kept in the future, as a worker thread would
            f.set_exception(exc)
        return f

    def call(self, fn: Callable[[gym.Env, Any], Any], items: Sequence[tuple[int, Any]]) -> list[Any]:
        if not self._pools:
            return super().call(fn, items)
        stages = timing.path()

        def run(env: gym.Env, arg: Any) -> Any:
            with timing.under(stages):
                return fn(env, arg)

        futures = [self._submit(i, run, self.envs[i], arg) for i, arg in items]
        wait(futures)  # every call has ended before an error is raised
        return [f.result() for f in futures]

    def close(self) -> None:
        """Close every env on its own thread, end the threads, and collect the envs' reference cycles.

        A closed robosuite env is held by cycles among its own objects, which reference counting never frees:
        ten LiftWide envs made and closed three times grew a process from 1.7 to 3.6 GB until ``gc.collect``
        ran (0.6 GB after it), and a closed loop that made ten per cell grew past 12 GB over five cells."""
        import gc

        try:
            for f in [self._submit(i, env.close) for i, env in enumerate(self.envs)]:
                f.exception()
        finally:
            self.envs = []
            for pool in self._pools:
                pool.shutdown(wait=True)
            gc.collect()

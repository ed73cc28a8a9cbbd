"""The closed loop's envs, kept for every cell of one ``evaluate`` call instead of made for each.

    pool = EnvPool(env_id, eval_jitter, width, quality, scene, n=10)
    envs = pool.envs(vs)        # an EnvThreads group of n envs with vs's views and vs's shifted jitter
    ...                         # run_episodes(envs, vs, ...)
    pool.close()

Making an env costs more than a short episode (a robosuite env about 2 s, a Meta-World or Fetch one about 0.3 s,
plus its first reset's renderer, on this 2-core machine), and a config's cells (its conditions and policy seeds)
each made :data:`~mvbench.evaluation.closed_loop.EPISODE_BATCH` of them. The conditions of one view, such as
``front``, ``front@+10`` and ``front@+30`` or held-out jitter, differ only in the jitter their episodes draw the
camera from (a turned view is a shifted jitter), so one group per set of view names serves them all, its jitter
set before each cell (:meth:`~mvbench.envs.contract.MultiViewEnv.set_jitter`). The episodes are unchanged: a
reset leaves nothing of earlier episodes behind, and episode i of a cell still runs in env i of its group
(tests/test_env_reuse.py).

One group is alive at a time (asking for another closes it), so no more envs are held than when each cell made
its own: ten robosuite envs hold about 4 GB here (LiftWide; Meta-World's about 1.6 GB), and two groups of them per
worker ran a 2-worker sweep's machine out of memory. A config's cells come view by view (``front``, its turned
and jittered conditions, then ``left``), so this keeps nearly all of the saving.
"""

from __future__ import annotations

from mvbench.evaluation.closed_loop import ViewSet, make_eval_env
from mvbench.evaluation.env_threads import EnvThreads
from mvbench.sim.jitter import parse_jitter
from mvbench.timing import timed


def _set_jitter(env, jitter) -> None:
    env.unwrapped.set_jitter(jitter)


class EnvPool:
    """An :class:`EnvThreads` group of ``n`` envs for one set of view names at a time, made when first asked for
    and kept until another set is asked for."""

    def __init__(self, env_id: str, jitter: str, width: int, quality: str, scene: str, n: int):
        self.env_id, self.jitter, self.width, self.quality, self.scene, self.n = env_id, jitter, width, quality, scene, n
        self._groups: dict[tuple[str, ...], EnvThreads] = {}
        self.made = 0
        """Envs made so far (a test counts them)."""

    def envs(self, vs: ViewSet) -> EnvThreads:
        """The group for ``vs``'s views, its envs' jitter set to ``vs``'s (the pool's jitter shifted by its
        azimuth), ready for a reset."""
        key = tuple(vs.views)
        group = self._groups.get(key)
        if group is None:
            self.close()  # one group alive at a time: envs are large (robosuite's about 400 MB each)
            with timed("envs"):
                group = EnvThreads(lambda: make_eval_env(self.env_id, vs, self.jitter, self.width, self.quality,
                                                         self.scene), self.n)  # fmt: skip
            self._groups[key] = group
            self.made += self.n
        shifted = parse_jitter(self.jitter).shifted(vs.azimuth)
        group.call(_set_jitter, [(i, {v: shifted for v in vs.views}) for i in range(len(group))])
        return group

    def close(self) -> None:
        groups, self._groups = list(self._groups.values()), {}
        for group in groups:
            group.close()

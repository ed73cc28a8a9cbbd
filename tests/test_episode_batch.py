"""Closed-loop episodes side by side (``run_episodes`` with several envs) are the same episodes as one at a time."""

import gymnasium as gym
import numpy as np
import pytest

from mvbench.encoders.registry import build_encoder
from mvbench.evaluation.closed_loop import eval_seeds, parse_view_set, run_episodes
from mvbench.evaluation.features import encode_frames
from mvbench.evaluation.policies.base import Policy

ENV = "MultiView-Reach-v0"


class Recorder(Policy):
    """Acts from the proprioception alone (a fixed linear map, so a row's action never depends on another
    row), and records the feature rows it was given."""

    def __init__(self, action_dim):
        super().__init__(obs_dim=1, proprio_dim=1, action_dim=action_dim)
        self.calls = []

    def reset(self, batch=1):
        self.batch = batch

    def act(self, features, proprio, prompts=None):
        assert len(features) == len(proprio) == self.batch  # every env acts on every call
        self.calls.append(np.array(features))
        return np.tanh(proprio[:, : self.action_dim] * 3.0 - 0.2).astype(np.float32)


@pytest.fixture(scope="module")
def setup():
    vs = parse_view_set("front")
    # horizons of 12, 17 and 22 steps: the episodes of a wave end at different steps
    envs = [gym.make(ENV, views=["front"], render_threads=1, max_episode_steps=12 + 5 * i) for i in range(3)]
    yield vs, envs, build_encoder("random-cnn")
    for e in envs:
        e.close()


def test_side_by_side_gives_the_episodes_of_one_at_a_time(setup):
    vs, envs, encoder = setup
    seeds = eval_seeds(0, 5)  # two waves: 3 side by side, then 2
    a = envs[0].action_space.shape[0]
    ended = []
    # episode i runs in env i % 3 side by side (waves of 3), so one at a time it gets that env too
    one = [run_episodes(envs[i % 3], vs, encoder, Recorder(a), [s])[0] for i, s in enumerate(seeds)]
    many = run_episodes(envs, vs, encoder, Recorder(a), seeds, on_episode=ended.append)
    assert [o["seed"] for o in many] == [int(s) for s in seeds]  # in the order of the seeds
    assert many == one
    assert len({o["length"] for o in many}) > 1
    assert sorted(o["seed"] for o in ended) == sorted(int(s) for s in seeds)  # each reported once


def test_each_row_gets_its_own_env_frames(setup):
    vs, envs, encoder = setup
    seeds = eval_seeds(1, 3)
    pol = Recorder(envs[0].action_space.shape[0])
    run_episodes(envs, vs, encoder, pol, seeds)
    for i, (env, seed) in enumerate(zip(envs, seeds)):  # the first step's features of row i: env i's reset frame
        obs, info = env.reset(seed=int(seed))
        want = encode_frames(encoder, {"front": obs["pixels"]["front"][None]}, info["privileged_state"][None])[0]
        np.testing.assert_allclose(pol.calls[0][i], want, rtol=1e-5, atol=1e-6)
    assert len({tuple(np.round(r, 5)) for r in pol.calls[0]}) == 3  # three different episodes


def test_threaded_envs_give_the_same_episodes_and_frames(setup):
    """EnvThreads steps the envs on two worker threads (each env made, stepped and closed on its own): the
    episodes and every feature row the policy saw equal those of the same envs on the calling thread."""
    from mvbench import timing
    from mvbench.evaluation.env_threads import EnvThreads

    vs, envs, encoder = setup
    seeds = eval_seeds(2, 5)
    a = envs[0].action_space.shape[0]
    serial, threaded = Recorder(a), Recorder(a)
    want = run_episodes(envs, vs, encoder, serial, seeds)
    horizons = iter([12, 17, 22])
    group = EnvThreads(lambda: gym.make(ENV, views=["front"], render_threads=1, max_episode_steps=next(horizons)), 3,
                       threads=2)  # fmt: skip
    try:
        assert [e.spec.max_episode_steps for e in group.envs] == [12, 17, 22]  # made in order: env i is envs[i]
        timing.reset()
        with timing.timed("episodes"):
            got = run_episodes(group, vs, encoder, threaded, seeds)
        snap = timing.snapshot()
    finally:
        group.close()
    assert got == want
    assert len(threaded.calls) == len(serial.calls)
    for x, y in zip(threaded.calls, serial.calls):
        np.testing.assert_array_equal(x, y)
    assert snap["episodes/render"]["calls"] > 0 and "render" not in snap  # worker threads' stages nest


def test_threaded_envs_close_the_made_envs_when_one_fails():
    from mvbench.evaluation.env_threads import EnvThreads

    made, closed = [], []

    class Env(gym.Env):
        def close(self):
            closed.append(self)

    def make():
        if len(made) == 2:
            made.append(None)
            raise ValueError("bad env")
        made.append(Env())
        return made[-1]

    with pytest.raises(ValueError, match="bad env"):
        EnvThreads(make, 4, threads=1)
    assert len(closed) == 3 and None not in closed  # the three that were made, none twice


def test_default_threads_follow_cores_envs_and_the_cap(monkeypatch):
    from mvbench.errors import MvbenchError
    from mvbench.evaluation import env_threads

    monkeypatch.setattr(env_threads.os, "sched_getaffinity", lambda pid: set(range(8)), raising=False)
    monkeypatch.delenv(env_threads.THREADS_VARIABLE, raising=False)
    assert env_threads.default_threads(10) == env_threads.MAX_THREADS and env_threads.default_threads(2) == 2
    monkeypatch.setenv(env_threads.THREADS_VARIABLE, "1")  # what a sweep unit sets
    assert env_threads.default_threads(10) == 1
    monkeypatch.setenv(env_threads.THREADS_VARIABLE, "two")
    with pytest.raises(MvbenchError, match="MVBENCH_EPISODE_THREADS='two'"):
        env_threads.default_threads(10)


def test_one_env_thread_is_the_calling_thread():
    """With one thread (what a sweep unit gets) there is no worker: envs are made and stepped right here."""
    import threading

    from mvbench.evaluation.env_threads import EnvThreads

    where = []

    class Env(gym.Env):
        def __init__(self):
            where.append(threading.get_ident())

        def step(self, action):
            where.append(threading.get_ident())
            return action

    group = EnvThreads(Env, 3, threads=1)
    assert group.call(lambda env, a: env.step(a), [(2, "a"), (0, "b")]) == ["a", "b"]
    group.close()
    assert set(where) == {threading.get_ident()} and len(where) == 5


@pytest.mark.parametrize("threads", [1, 2])
def test_closing_a_group_frees_envs_held_by_reference_cycles(threads):
    """robosuite's envs hold themselves in cycles, which reference counting never frees: closing the group
    collects them, or a closed loop that makes envs per cell grows by gigabytes."""
    import gc
    import weakref

    from mvbench.evaluation.env_threads import EnvThreads

    class Env(gym.Env):
        def __init__(self):
            self.me = self  # a cycle, as robosuite's objects make

    gc.disable()  # no automatic collection may free them meanwhile
    try:
        group = EnvThreads(Env, 3, threads=threads)
        refs = [weakref.ref(env) for env in group.envs]
        group.close()
        assert all(r() is None for r in refs)
    finally:
        gc.enable()

"""Forked processes render: an async vector env made after the parent has rendered resets and steps
(it used to hang in reset: Mesa's render threads do not survive a fork, see mvbench/sim/gl.py).

Every wait is bounded, so a regression fails here instead of blocking the run.
"""

import multiprocessing
import os
import signal
import time

import gymnasium as gym
import numpy as np
import pytest

ENV = "MultiView-Reach-v0"
KW = {"views": ["front", "wrist"], "jitter": "small"}
WAIT_S = 60


def _rendered_in_parent(make_env):
    env = make_env(ENV, **KW)
    obs, _ = env.reset(seed=0)
    return env, obs["pixels"]


@pytest.mark.timeout(180)
def test_async_vector_env_resets_and_steps_after_the_parent_rendered(make_env):
    env, pixels = _rendered_in_parent(make_env)
    venv = gym.make_vec(ENV, num_envs=2, vectorization_mode="async", vector_kwargs={"context": "fork"}, **KW)
    try:
        venv.reset_async(seed=0)
        obs, _ = venv.reset_wait(timeout=WAIT_S)  # multiprocessing.TimeoutError rather than a hang
        venv.step_async(np.zeros((2, 4), dtype=np.float32))
        venv.step_wait(timeout=WAIT_S)
    except multiprocessing.TimeoutError:
        pytest.fail(f"the async vector env did not answer within {WAIT_S} s (hung after the parent rendered)")
    finally:
        venv.close(terminate=True)
    for view, img in pixels.items():  # the workers render exactly what the parent does
        assert np.array_equal(obs["pixels"][view][0], img), view
    again, _ = env.reset(seed=0)  # and the parent renders on, with fresh contexts
    assert all(np.array_equal(again["pixels"][v], pixels[v]) for v in pixels)


def _in_child(work) -> int:
    """Fork; the child runs ``work`` (returns an exit code) under an alarm; the parent waits a bounded
    time and returns the child's exit code (-1: it hung and was killed)."""
    pid = os.fork()
    if pid == 0:  # never return into pytest from the child
        code = 3
        try:
            signal.signal(signal.SIGALRM, signal.SIG_DFL)  # pytest-timeout's handler could not run in a hung child
            signal.alarm(WAIT_S)  # the default action ends it, even inside C
            code = work()
        except BaseException:  # noqa: BLE001
            code = 2
        finally:
            os._exit(code)
    deadline = time.monotonic() + WAIT_S + 10
    while time.monotonic() < deadline:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        time.sleep(0.2)
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return -1


@pytest.mark.timeout(180)
def test_an_env_inherited_through_fork_renders_in_the_child(make_env):
    """The child's copy of an env that has rendered makes its own contexts (per process) and renders the same."""
    env, pixels = _rendered_in_parent(make_env)

    def work():
        obs, _ = env.reset(seed=0)
        return 0 if all(np.array_equal(obs["pixels"][v], pixels[v]) for v in pixels) else 1

    assert _in_child(work) == 0
    assert np.array_equal(env.reset(seed=0)[0]["pixels"]["front"], pixels["front"])


@pytest.mark.timeout(180)
def test_a_child_whose_parent_could_not_release_gl_refuses_to_render_instead_of_hanging(make_env):
    """Where the parent's GL state cannot be freed before the fork (here: another library's EGL context
    is live, which terminating the display would break), the child says so in one line."""
    import mujoco

    from mvbench.errors import MvbenchError

    if os.environ.get("MUJOCO_GL") != "egl":
        pytest.skip("the release before a fork is EGL's; with other backends the child always refuses")
    env, pixels = _rendered_in_parent(make_env)
    other = mujoco.GLContext(64, 64)  # not mvbench's

    def work():
        try:
            env.reset(seed=0)
        except MvbenchError as exc:
            return 0 if "forkserver" in str(exc) and "\n" not in str(exc) else 4
        return 1

    try:
        assert _in_child(work) == 0
    finally:
        other.free()
    assert np.array_equal(env.reset(seed=0)[0]["pixels"]["front"], pixels["front"])  # the parent's were left alone

"""The renderer: threads do not change pixels, the fast preset stays faithful, qualities are valid."""

import os

import numpy as np
import pytest

from mvbench.diagnostics.fidelity import MAX_MAD, MIN_WITHIN_16, measure
from mvbench.errors import MvbenchError
from mvbench.sim.render import MultiViewRenderer, get_quality


def test_threads_do_not_change_pixels(make_env):
    env = make_env(jitter="medium", render_threads=1)
    env.reset(seed=2)
    base = env.unwrapped
    poses = base.camera_poses()
    one = base.render_views(poses)
    r = MultiViewRenderer(base.model, [(v.width, v.height) for v in base.views], "fast", threads=3)
    try:
        assert r.threads == 3
        three = r.render(base.model, base.data, [poses[v.name] for v in base.views])
    finally:
        r.close()
    for v, img in zip(one, three):
        assert np.array_equal(one[v], img)


_FRAMES = """
import sys, numpy as np, gymnasium as gym, mvbench
env = gym.make("MultiView-PickPlace-v0", views=["front", "wrist"], jitter="small", render_threads=2)
obs, _ = env.reset(seed=4)
frames = [np.stack(list(obs["pixels"].values()))]
for a in np.random.default_rng(0).uniform(-1, 1, (5, 4)).astype(np.float32):
    frames.append(np.stack(list(env.step(a)[0]["pixels"].values())))
np.save(sys.argv[1], np.stack(frames))
"""


@pytest.mark.integration  # two renderer processes per case
@pytest.mark.parametrize("threads", ["0", "1"])
def test_llvmpipe_thread_count_does_not_change_pixels(tmp_path, threads):
    """mvbench's commands set LP_NUM_THREADS=0 (mvbench.sim.gl.rasterize_inline): their pixels must be the
    driver default's. Each setting renders in a process of its own (llvmpipe reads it once)."""
    import subprocess
    import sys

    out = {}
    for lp in (None, threads):
        env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"} | (
            {} if lp is None else {"LP_NUM_THREADS": lp}
        )
        subprocess.run([sys.executable, "-c", _FRAMES, str(tmp_path / f"{lp}.npy")], env=env, check=True)
        out[lp] = np.load(tmp_path / f"{lp}.npy")
    assert out[None].shape == (6, 2, 64, 64, 3) and out[None].std() > 10
    assert np.array_equal(out[None], out[threads])


def test_small_render_commands_rasterize_inline_and_bench_does_not(monkeypatch, tmp_path):
    from mvbench import cli

    out = ["--out", str(tmp_path / "x")]
    for argv, expected in ((["bench"], None), (["collect", *out], "0")):
        monkeypatch.delenv("LP_NUM_THREADS", raising=False)
        assert cli.main([*argv, "--env", "Nope-v0"]) == 2  # the unknown env fails inside the command
        assert os.environ.get("LP_NUM_THREADS") == expected, argv
    monkeypatch.setenv("LP_NUM_THREADS", "3")  # the user's own value wins
    assert cli.main(["collect", *out, "--env", "Nope-v0"]) == 2 and os.environ["LP_NUM_THREADS"] == "3"


def test_fast_preset_is_faithful_to_the_full_mesh_render():
    rows, speed = measure("MultiView-PickPlace-v0", episodes=1, every=25, jitter="small", timing_renders=3)
    assert {r.view for r in rows} == {"front", "left", "right", "top", "wrist"}
    for r in rows:
        assert r.mad_worst <= MAX_MAD and r.within16_worst >= MIN_WITHIN_16, r


def test_full_quality_matches_backend_defaults():
    q = get_quality("full")
    assert q.shadows and q.multisamples is None and q.mesh_fraction is None


def test_bad_quality_and_threads(make_env):
    with pytest.raises(MvbenchError, match="'ultra'.*fast"):
        make_env(quality="ultra")
    with pytest.raises(MvbenchError, match="render_threads"):
        make_env(render_threads=0)


@pytest.mark.parametrize("failing", ["calling thread", "first worker"])
def test_a_failed_render_leaves_no_stale_images_for_the_next_call(make_env, monkeypatch, failing):
    """One group raising must not leave the other groups' results queued: the next call returns the
    current frame, not pieces of the failed one."""
    import threading

    import mvbench.sim.render as render

    env = make_env(views=["front", "left", "wrist"], jitter="medium", render_threads=1)
    base = env.unwrapped
    env.reset(seed=0)
    first = base.camera_poses()
    env.reset(seed=1)  # another layout and other camera offsets: every view's image changes
    second = base.camera_poses()
    want = base.render_views(second)
    r = MultiViewRenderer(base.model, [(v.width, v.height) for v in base.views], "fast", threads=3)
    target = threading.get_ident() if failing == "calling thread" else r._workers[0].ident
    real, fail = render._ViewGroup.render, threading.Event()

    def flaky(self, model, data, poses):
        if threading.get_ident() == target and fail.is_set():
            fail.clear()
            raise RuntimeError("injected render failure")
        return real(self, model, data, poses)

    monkeypatch.setattr(render._ViewGroup, "render", flaky)
    try:
        fail.set()
        with pytest.raises(RuntimeError, match="injected"):
            r.render(base.model, base.data, [first[v.name] for v in base.views])
        got = r.render(base.model, base.data, [second[v.name] for v in base.views])
    finally:
        r.close()
    for v, img in zip(base.views, got):
        assert np.array_equal(img, want[v.name]), v.name

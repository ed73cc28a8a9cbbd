"""The mvbench command: listings, pictures, and one clear line for bad input."""

import subprocess
import sys

import pytest

from mvbench.cli import main


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mvbench.cli", *args], capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize("what, needle", [("envs", "MultiView-PickPlace-v0"), ("views", "wrist"),
                                          ("jitter", "small-heldout"), ("quality", "fast")])
def test_ls(what, needle, capsys):
    assert main(["ls", what]) == 0
    assert needle in capsys.readouterr().out


def test_render_writes_grid_and_video(tmp_path):
    png, gif = tmp_path / "v.png", tmp_path / "r.gif"
    assert main(["render", "--env", "MultiView-Reach-v0", "--views", "front,wrist", "--jitter", "small",
                 "--out", str(png), "--video", str(gif), "--steps", "5"]) == 0
    assert png.stat().st_size > 1000 and gif.stat().st_size > 1000


# The same cases run in-process in tests/test_bad_inputs.py; here a real `python -m mvbench.cli` process shows
# that nothing else reaches stderr (an import's warning, a traceback). One case by default, the rest in the
# integration lane: each process imports torch and mujoco (seconds).
@pytest.mark.parametrize(
    "args, words",
    [
        (["render", "--env", "MultiView-Nope-v0"], ["MultiView-Nope-v0", "MultiView-PickPlace-v0"]),
        *(pytest.param(*case, marks=pytest.mark.integration) for case in [
            (["render", "--views", "front,back"], ["'back'", "wrist"]),
            (["render", "--jitter", "huge"], ["'huge'", "small"]),
            (["render", "--jitter", "azimuth=5:-5"], ["azimuth", "min > max"]),
            (["render", "--width", "0"], ["width", "positive"]),
            (["render", "--quality", "ultra"], ["'ultra'", "fast"]),
            (["render", "--out", "x.bmp"], ["x.bmp", ".png"]),
            (["collect", "--mode", "mixed", "--out", "OUT"], ["'mixed'", "paired"]),
            (["collect", "--jitter", "distance=-3:0", "--out", "OUT"], ["distance", "<= 0"]),
            (["collect", "--jitter", "fovy=150", "--out", "OUT"], ["fovy", "(0, 180)"]),
        ]),
    ],
)
def test_bad_input_is_one_line_nonzero_and_writes_nothing(tmp_path, args, words):
    args = [str(tmp_path / "OUT") if a == "OUT" else a for a in args]
    if args[0] == "render" and "--out" not in args:
        args += ["--out", str(tmp_path / "v.png"), "--video", str(tmp_path / "r.mp4")]
    res = _run(*args)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("mvbench: error:"), res.stderr
    for w in words:
        assert w in lines[0]
    assert list(tmp_path.iterdir()) == []


def test_fov_out_of_range_in_custom_view(tmp_path):
    import gymnasium as gym

    from mvbench.errors import MvbenchError

    with pytest.raises(MvbenchError, match="fovy must be in"):
        gym.make("MultiView-Reach-v0", views=[{"name": "side", "kind": "orbit", "fovy": 190}])


def test_broken_gl_backend_is_one_actionable_line(tmp_path):
    import os

    env = {**os.environ, "MUJOCO_GL": "bogus"}
    res = subprocess.run([sys.executable, "-m", "mvbench.cli", "render", "--out", str(tmp_path / "v.png")],
                         capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert lines == ["mvbench: error: MUJOCO_GL='bogus' is not a rendering backend; valid choices: egl, osmesa, glfw"]
    assert list(tmp_path.iterdir()) == []


@pytest.mark.integration  # two renderer processes
def test_osmesa_fallback_renders_like_egl(tmp_path):
    import ctypes.util
    import os

    if not ctypes.util.find_library("OSMesa"):
        pytest.skip("libosmesa6 is not installed")
    code = ("import gymnasium as g, numpy as np, mvbench; e = g.make('MultiView-Reach-v0', views=['front']); "
            "o, _ = e.reset(seed=0); np.save({!r}, o['pixels']['front'])")
    for backend in ("egl", "osmesa"):
        out = tmp_path / f"{backend}.npy"
        res = subprocess.run([sys.executable, "-c", code.format(str(out))], capture_output=True, text=True,
                             timeout=120, env={**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend})
        assert res.returncode == 0, res.stderr
    import numpy as np

    a, b = np.load(tmp_path / "egl.npy"), np.load(tmp_path / "osmesa.npy")
    assert np.abs(a.astype(int) - b.astype(int)).mean() < 2.0

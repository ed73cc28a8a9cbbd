"""Install as a user of one backend does: the built wheel into a fresh venv, with no extras, then ``[robosuite]``.

``pip install mvbench`` alone must give the Meta-World, Fetch and navigation envs and every command, without
the packages only robosuite, Ray or the sentence-embedding model need; ``[robosuite]`` plus robosuite itself
(``--no-deps``: docs/environments.md) must make the robosuite envs work. Everything comes from the package
index as a user's install would, pinned by constraints.txt (torch: the CPU build on this machine's disk).
Minutes: the integration lane (``-m integration``), which .ci/run runs after the default one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.integration, pytest.mark.timeout(1800)]

#: Imported only by robosuite, robomimic, Ray or the language model: a plain install must not bring them.
NOT_IN_A_PLAIN_INSTALL = ("numba", "ray", "sentence_transformers", "transformers", "cv2", "fast_simplification")


def _run(cmd: list[str], cwd: Path, env: dict) -> subprocess.CompletedProcess:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=1200)
    assert res.returncode == 0, f"{' '.join(cmd)} failed:\n{res.stdout[-2000:]}\n{res.stderr[-4000:]}"
    return res


def test_plain_install_runs_metaworld_and_robosuite_extra_adds_robosuite(tmp_path):
    wheels = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(wheels),
                    str(ROOT)], check=True)  # fmt: skip
    (wheel,) = wheels.glob("mvbench-*.whl")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py, bin_ = str(env_dir / "bin" / "python"), env_dir / "bin"
    work = tmp_path / "elsewhere"  # not the checkout: mvbench can only come from the wheel
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "MVBENCH_CACHE")}
    env |= {"MVBENCH_CACHE": str(tmp_path / "cache"), "PATH": f"{bin_}:{env['PATH']}"}
    constraints = ["-c", str(ROOT / "constraints.txt")]

    _run([py, "-m", "pip", "install", "-q", *constraints, str(wheel)], work, env)
    absent = _run([py, "-c", "import importlib.util as u; print(' '.join(m for m in "
                   f"{NOT_IN_A_PLAIN_INSTALL!r} if u.find_spec(m)))"], work, env).stdout.split()  # fmt: skip
    assert absent == [], f"a plain install brought {absent}"
    listing = _run([str(bin_ / "mvbench"), "ls", "envs"], work, env).stdout
    assert "MultiView-PickPlace-v0" in listing and "MultiView-Lift-v0" in listing
    _run([str(bin_ / "mvbench"), "evaluate", "--encoder", "state", "--env", "MultiView-Reach-v0", "--train-views",
          "front", "--eval-views", "front", "--demos", "2", "--episodes", "2", "--budget", "50", "--out",
          str(tmp_path / "eval")], work, env)  # fmt: skip
    assert (tmp_path / "eval" / "results.csv").exists()
    make_lift = "import gymnasium as g, mvbench; e = g.make('MultiView-Lift-v0', views=['front']); e.reset(seed=0)"
    res = subprocess.run([py, "-c", make_lift], cwd=work, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode != 0 and "mvbench[robosuite]" in res.stderr, res.stderr[-2000:]

    _run([py, "-m", "pip", "install", "-q", *constraints, f"mvbench[robosuite] @ {wheel.as_uri()}"], work, env)
    _run([py, "-m", "pip", "install", "-q", *constraints, "--no-deps", "robosuite==1.5.2"], work, env)
    _run([py, "-c", make_lift + "; o, *_ = e.step(e.action_space.sample()); assert o['pixels']['front'].shape[2] == 3"],
         work, env)  # fmt: skip

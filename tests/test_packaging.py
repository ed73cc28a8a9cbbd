"""Install as users do: a built wheel, installed non-editable into a fresh venv, holds every subpackage.

The wheel is built from this checkout and installed with ``--no-deps`` into a new venv whose only other
path is this environment's site-packages (for the dependencies: torch, mujoco, ...). That path is added
as a plain ``sys.path`` entry, so the checkout's editable-install hook (a ``.pth`` file there) never runs:
``mvbench`` can only come from the wheel.
"""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCE_FOLDERS = {"mvbench": "mvbench", "envs": "mvbench/envs", "encoders": "mvbench/encoders"}


def source_packages() -> set[str]:
    """Every package of the source tree, as its path inside the wheel (``mvbench/policies``)."""
    out = set()
    for folder, installed in SOURCE_FOLDERS.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder).as_posix()
            out.add(installed if rel == "." else f"{installed}/{rel}")
    return out


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(out),
                    str(ROOT)], check=True, cwd=out)  # fmt: skip
    (whl,) = out.glob("mvbench-*.whl")
    return whl


def test_wheel_holds_every_package(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    in_wheel = {n.rsplit("/", 1)[0] for n in names if n.endswith("/__init__.py")}
    assert source_packages() - in_wheel == set(), "packages missing from the wheel"
    assert not any(n.startswith(("envs/", "encoders/", "tests/")) for n in names), "generic top-level names installed"


@pytest.mark.integration
@pytest.mark.timeout(300)
def test_wheel_installs_and_runs_outside_the_checkout(wheel, tmp_path):
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(subprocess.check_output([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                        text=True).strip())  # fmt: skip
    (site / "_mvbench_test_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps", str(wheel)],
                   check=True)  # fmt: skip
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    where = subprocess.check_output([str(py), "-c", "import mvbench, mvbench.evaluation.policies; print(mvbench.__file__)"],
                                    cwd=work, env=env, text=True).strip()  # fmt: skip
    assert Path(where).is_relative_to(env_dir), f"mvbench imported from {where}, not from the installed wheel"
    for what, expect in (("envs", "MultiView-PickPlace-v0"), ("encoders", "vipila")):
        res = subprocess.run([str(env_dir / "bin" / "mvbench"), "ls", what], cwd=work, env=env, text=True,
                             capture_output=True, timeout=120)  # fmt: skip
        assert res.returncode == 0, res.stderr
        assert expect in res.stdout

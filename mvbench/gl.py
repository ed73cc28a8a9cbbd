"""Headless OpenGL: pick the backend before MuJoCo is imported, and fail with one actionable line.

MuJoCo and PyOpenGL read ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` once, when first imported, so
:func:`choose_backend` runs on ``import mvbench``. The default is EGL (Mesa's software EGL works
on CPU-only machines); OSMesa is the fallback when no EGL library is found. A user's own
``MUJOCO_GL`` always wins.
"""

from __future__ import annotations

import ctypes.util
import os

from mvbench.errors import MvbenchError

INSTALL_HINT = (
    "install Mesa's EGL (apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6), "
    "or set MUJOCO_GL=egl|osmesa"
)


def choose_backend() -> str | None:
    """Set MUJOCO_GL (and the matching PYOPENGL_PLATFORM) if the user has not; return it."""
    backend = os.environ.get("MUJOCO_GL")
    if backend is None:
        if ctypes.util.find_library("EGL"):
            backend = "egl"
        elif ctypes.util.find_library("OSMesa"):
            backend = "osmesa"
        else:
            return None
        os.environ["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}


def check_backend() -> None:
    """Raise one actionable error if MuJoCo's GL backend cannot load (call before ``import mujoco``).

    Without this, a missing library surfaces as a PyOpenGL traceback from inside ``import mujoco``.
    """
    backend = os.environ.get("MUJOCO_GL")
    if backend is None:
        return  # nothing found at import: make_context reports it when rendering is first needed
    if backend not in (*_LIBRARIES, "glfw"):
        raise MvbenchError(f"MUJOCO_GL={backend!r} is not a rendering backend; valid choices: egl, osmesa, glfw")
    lib = _LIBRARIES.get(backend)
    if lib and not ctypes.util.find_library(lib):
        raise MvbenchError(f"MUJOCO_GL={backend} but lib{lib} is not installed: {INSTALL_HINT}")


def make_context(width: int, height: int):
    """A current offscreen GL context of at least ``width`` x ``height`` pixels."""
    backend = os.environ.get("MUJOCO_GL")
    if backend not in ("egl", "osmesa", "glfw"):
        raise MvbenchError(f"no headless OpenGL found (MUJOCO_GL={backend!r}): {INSTALL_HINT}")
    try:
        import mujoco

        ctx = mujoco.GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # noqa: BLE001 - every failure here has the same remedy
        raise MvbenchError(
            f"could not create a {backend} OpenGL context ({type(exc).__name__}: {exc}): {INSTALL_HINT}"
        ) from exc
    return ctx

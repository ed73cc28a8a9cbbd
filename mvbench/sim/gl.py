"""Headless OpenGL: pick the backend before MuJoCo is imported, and fail with one actionable line.

MuJoCo and PyOpenGL read ``MUJOCO_GL`` / ``PYOPENGL_PLATFORM`` once, when first imported, so
:func:`choose_backend` runs on ``import mvbench``. The default is EGL (Mesa's software EGL works
on CPU-only machines); OSMesa is the fallback when no EGL library is found. A user's own
``MUJOCO_GL`` always wins.

Fork safety: Mesa's software renderer (llvmpipe, behind both EGL and OSMesa) draws with a pool of
threads that belongs to the EGL display (with OSMesa, to the process). A forked child inherits the
pool's state but none of its threads, so its first draw waits for them forever (seen in gdb:
``mjr_makeContext`` in a ``pthread_cond_wait`` of swrast_dri.so): ``gymnasium.make_vec(...,
vectorization_mode="async")`` hung in ``reset`` once the parent had rendered. So just before a
fork, a process that renders frees all of its GL state (:func:`on_release` hooks close every
renderer, which reopen on their next use, and the EGL display is terminated); the parent and the
child then each initialise a fresh display when they next render. Where that cannot be done (OSMesa has no display to
terminate; a GL context of another library, or one owned by another thread, is live), the child is
marked and :func:`make_context` refuses there with one clear line rather than hanging.
"""

from __future__ import annotations

import atexit
import ctypes.util
import gc
import os
import weakref
from collections.abc import Callable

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


def rasterize_inline() -> None:
    """Have Mesa's software rasterizer (llvmpipe) draw on the thread that renders (``LP_NUM_THREADS=0``),
    unless the user set ``LP_NUM_THREADS``. Call before the process's first GL context.

    llvmpipe hands every frame to a pool of rasterizer threads and waits for them; a 64x64 view is one of
    its 64x64 tiles, so the hand-off is pure cost. On this 2-core machine a one-thread closed loop ran 1.31x
    faster with it (docs/evidence/bench-episode-threads.json), and the pixels are identical (llvmpipe's
    output does not depend on its thread count: tests/test_render.py). mvbench's commands that render
    many small frames call it (``collect``, ``rerender``, ``pretrain``, ``evaluate``, ``probe``,
    ``sweep``); ``bench`` and ``render`` do not, so the bench's baseline draws as the backend does by
    default. Other GL drivers ignore the variable."""
    os.environ.setdefault("LP_NUM_THREADS", "0")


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
    global _live_pid
    backend = os.environ.get("MUJOCO_GL")
    if backend not in ("egl", "osmesa", "glfw"):
        raise MvbenchError(f"no headless OpenGL found (MUJOCO_GL={backend!r}): {INSTALL_HINT}")
    if _inherited:
        raise MvbenchError(
            f"this process was forked from one that was rendering with MUJOCO_GL={backend}, whose GL state "
            "could not be released, and cannot render: start it with the 'spawn' or 'forkserver' method "
            "(e.g. gymnasium.make_vec(..., vector_kwargs={'context': 'forkserver'}))"
        )
    new_display = backend == "egl" and _egl_display() is None
    try:
        import mujoco

        ctx = mujoco.GLContext(width, height)
        ctx.make_current()
    except Exception as exc:  # noqa: BLE001 - every failure here has the same remedy
        raise MvbenchError(
            f"could not create a {backend} OpenGL context ({type(exc).__name__}: {exc}): {INSTALL_HINT}"
        ) from exc
    _ours.add(ctx)
    if new_display or not _exit_hooked:
        _hook_exit()
    _hook_fork()
    _live_pid = os.getpid()
    return ctx


# ---------------------------------------------------------------------------- fork safety
_release_hooks: list[Callable[[], bool]] = []
_ours: weakref.WeakSet = weakref.WeakSet()
"""GL contexts made by :func:`make_context` (any other live one is another library's)."""
_live_pid: int | None = None
"""The process whose GL state is live (None: none yet, or released before a fork)."""
_inherited = False
"""True in a child forked while its parent's GL state was live and could not be released."""
_exit_hooked = False
_fork_hooked = False


def on_release(hook: Callable[[], bool]) -> None:
    """Call ``hook`` before this process forks and at exit: it frees the GL contexts it knows of in
    this process (to be made again when next needed) and returns False where it cannot."""
    _release_hooks.append(hook)


def _release_all() -> bool:
    results = [hook() for hook in _release_hooks]  # every hook runs, even after one has failed
    return all(results)


def _hook_exit() -> None:
    # MuJoCo registers eglTerminate at exit when it initialises a display; registering ours after it
    # (again, for every new display) makes ours run first (atexit is LIFO), while the display lives
    global _exit_hooked
    atexit.unregister(_release_all)
    atexit.register(_release_all)
    _exit_hooked = True


def _hook_fork() -> None:
    # Registered at the first context rather than at import: fork hooks run last-registered first, and
    # ours must run before logging's, which holds logging's lock through the fork, while the render
    # threads that our hook stops still call PyOpenGL, which logs (a deadlock when the order was reversed).
    global _fork_hooked
    if not _fork_hooked and hasattr(os, "register_at_fork"):
        os.register_at_fork(before=_before_fork, after_in_child=_after_fork_in_child)
        _fork_hooked = True


def _egl_display():
    """MuJoCo's EGL display (None until its first context, or after :func:`_terminate_egl_display`)."""
    import mujoco.egl

    return mujoco.egl.EGL_DISPLAY


def _foreign_egl_contexts() -> bool:
    """Whether a live EGL context not made by mvbench exists (terminating the display would break it).
    A scan of the heap (about 0.1 s), done only before a fork while contexts are live."""
    import mujoco.egl

    cls = mujoco.egl.GLContext  # type(), not isinstance: that reads __class__, which some proxies warn about
    return any(type(o) is cls and o._context and o not in _ours for o in gc.get_objects())


def _terminate_egl_display() -> None:
    """Terminate MuJoCo's EGL display, which stops llvmpipe's threads; MuJoCo initialises a new one
    with the next context, in the parent and in each child."""
    import mujoco.egl

    egl, display = mujoco.egl.EGL, mujoco.egl.EGL_DISPLAY
    if display is None:
        return
    egl.eglMakeCurrent(display, egl.EGL_NO_SURFACE, egl.EGL_NO_SURFACE, egl.EGL_NO_CONTEXT)
    egl.eglReleaseThread()
    egl.eglTerminate(display)
    mujoco.egl.EGL_DISPLAY = None


def _before_fork() -> None:
    """Free this process's GL state so that the child can start its own (see the module docstring)."""
    global _live_pid
    if _live_pid != os.getpid() or os.environ.get("MUJOCO_GL") != "egl":
        return  # nothing live here, or no display that could be terminated: the child is marked
    try:
        if _foreign_egl_contexts() or not _release_all():
            return
        _terminate_egl_display()
    except Exception:  # noqa: BLE001 - a fork must not fail because of GL; the child is marked instead
        return
    _live_pid = None


def _after_fork_in_child() -> None:
    global _inherited, _live_pid
    if _live_pid is not None:
        _inherited = True
    _live_pid = None

"""Render all views of a step: one scene update and one read-back per GL context, views in parallel.

``MultiViewRenderer`` lays views side by side in an offscreen buffer, updates the MuJoCo scene once
per context and step, renders each view into its own viewport with a camera pose computed by
mvbench (so the reported extrinsics are the ones used) and reads the buffer back once. Views are
split over a few threads, each with its own GL context, so they render in parallel on several
cores; the images do not depend on the split. Images come out upright (row 0 at the top).

Quality presets (:data:`QUALITIES`):

* ``fast`` (the benchmark default): no shadows, no multisampling, and a low-triangle render model
  (:mod:`mvbench.sim.render_model`, a quarter of the robot's triangles) uploaded to the GL context.
  Its fidelity to the full-mesh render is measured by ``scripts/render_fidelity.py``
  (docs/rendering.md).
* ``full``: what the backend does by default (Meta-World: 4096 shadow maps, 4x multisampling,
  full meshes).

GL contexts and render threads belong to the process and thread that made them. Before a fork
every renderer of the process closes them (:mod:`mvbench.sim.gl` says why) and makes them again when
it next renders; a renderer inherited through a fork never touches its parent's contexts.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import queue
import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvbench.errors import MvbenchError, unknown
from mvbench.sim._mujoco import mujoco
from mvbench.sim.cameras import CameraPose
from mvbench.sim.gl import make_context, on_release
from mvbench.sim.render_model import decimated_copy


@dataclass(frozen=True)
class RenderQuality:
    """What the renderer turns on or off."""

    name: str
    shadows: bool
    """Shadow maps (the dominant cost of software GL)."""
    multisamples: int | None
    """MSAA samples of the offscreen buffer; None keeps the model's own setting."""
    mesh_fraction: float | None
    """Decimate meshes with >= 1000 triangles to this fraction for rendering; None keeps them."""
    reflection: bool = True
    skybox: bool = True


@dataclass(frozen=True)
class Primitive:
    """A geom drawn into every view that is not in the simulation (a scene's distractor, :mod:`mvbench.sim.scenes`):
    no contacts, no state, added to the scene after MuJoCo's own geoms."""

    type: int
    """``mujoco.mjtGeom`` (box, sphere, cylinder, capsule, ...)."""
    size: np.ndarray
    """MuJoCo's geom size (3,) (half-sizes; radius and half-length)."""
    pos: np.ndarray
    """World position (3,)."""
    mat: np.ndarray
    """World orientation, a row-major 3x3 rotation (9,)."""
    rgba: np.ndarray
    """Colour (4,), float32."""


QUALITIES: dict[str, RenderQuality] = {
    "fast": RenderQuality("fast", shadows=False, multisamples=0, mesh_fraction=0.25),
    "full": RenderQuality("full", shadows=True, multisamples=None, mesh_fraction=None),
}


_LIVE: weakref.WeakSet = weakref.WeakSet()
_ABANDONED: list = []
"""View groups inherited through a fork: their contexts are the parent's; kept, never freed here."""
RELEASE_TIMEOUT = 30.0
"""Seconds :meth:`MultiViewRenderer.release` waits for a render thread to free its context (before a
fork, something holding a lock that thread needs must not turn into a hang)."""


def _release_renderers() -> bool:
    """Free the contexts and threads of every renderer in this process (before a fork, at exit);
    False if one of them belongs to another thread and could not be freed from this one."""
    results = [renderer.release() for renderer in list(_LIVE)]
    return all(results)


on_release(_release_renderers)


def get_quality(quality: str | RenderQuality) -> RenderQuality:
    if isinstance(quality, RenderQuality):
        return quality
    if quality not in QUALITIES:
        raise unknown("render quality", quality, QUALITIES)
    return QUALITIES[quality]


class _ViewGroup:
    """Some views drawn with one GL context, one scene update and one read-back.

    Must be created, used and closed on one thread (GL contexts belong to a thread).
    """

    def __init__(self, model: mujoco.MjModel, upload: mujoco.MjModel, sizes: list[tuple[int, int]], q: RenderQuality):
        self.sizes = sizes
        self.buf_w = sum(w for w, _ in sizes)
        self.buf_h = max(h for _, h in sizes)
        self._gl = make_context(upload.vis.global_.offwidth, upload.vis.global_.offheight)
        self._con = mujoco.MjrContext(upload, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scn = mujoco.MjvScene(model, maxgeom=10_000)
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = q.shadows
        self._scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = q.reflection
        self._scn.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = q.skybox
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._rgb = np.empty((self.buf_h, self.buf_w, 3), dtype=np.uint8)
        self._near = model.vis.map.znear * model.stat.extent
        self._far = model.vis.map.zfar * model.stat.extent
        self._headlight = bool(model.vis.headlight.active)

    def render(self, model: mujoco.MjModel, data: mujoco.MjData, poses: Sequence[CameraPose],
               extras: Sequence[Primitive] = ()) -> list[np.ndarray]:  # fmt: skip
        self._gl.make_current()
        mujoco.mjv_updateScene(model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        free = self._scn.maxgeom - self._scn.ngeom
        if len(extras) > free:
            raise MvbenchError(f"{len(extras)} extra geoms do not fit the scene's {free} free slots")
        for p in extras:
            mujoco.mjv_initGeom(self._scn.geoms[self._scn.ngeom], p.type, p.size, p.pos, p.mat, p.rgba)
            self._scn.ngeom += 1
        x = 0
        for (w, h), pose in zip(self.sizes, poses):
            self._set_camera(pose)
            mujoco.mjr_render(mujoco.MjrRect(x, 0, w, h), self._scn, self._con)
            x += w
        mujoco.mjr_readPixels(self._rgb, None, mujoco.MjrRect(0, 0, self.buf_w, self.buf_h), self._con)
        # GL rows run bottom-up; view k occupies columns [x_k, x_k + w_k) and rows [0, h_k) from the bottom
        images, x = [], 0
        for w, h in self.sizes:
            images.append(np.ascontiguousarray(self._rgb[h - 1 :: -1, x : x + w]))
            x += w
        return images

    def _set_camera(self, pose: CameraPose) -> None:
        half_h = self._near * np.tan(np.radians(pose.fovy) / 2)
        for cam in self._scn.camera:  # both stereo eyes; mjr_render averages them
            cam.pos[:] = pose.pos
            cam.forward[:] = pose.forward
            cam.up[:] = pose.up
            cam.frustum_near = self._near
            cam.frustum_far = self._far
            cam.frustum_center = 0.0
            cam.frustum_bottom = -half_h
            cam.frustum_top = half_h
            cam.frustum_width = 0.0
            cam.orthographic = 0
        if self._headlight:  # mjv_updateScene put the headlight at its own camera: move it to ours
            light = self._scn.lights[0]
            light.pos[:] = pose.pos
            light.dir[:] = pose.forward

    def close(self) -> None:
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
            self._gl.free()
            self._gl = None


class _Worker(threading.Thread):
    """A thread that owns one :class:`_ViewGroup` and renders it on request."""

    def __init__(self, make_group):
        super().__init__(daemon=True, name="mvbench-render")
        self._make_group = make_group
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._results: queue.SimpleQueue = queue.SimpleQueue()
        self.start()
        ok, err = self._results.get()  # wait for the context, so creation errors surface here
        if not ok:
            raise err

    def run(self) -> None:
        try:
            group = self._make_group()
        except BaseException as exc:  # noqa: BLE001 - handed to the creating thread
            self._results.put((False, exc))
            return
        self._results.put((True, None))
        while True:
            job = self._requests.get()
            if job is None:
                group.close()
                return
            job_id, args = job
            try:
                self._results.put((job_id, True, group.render(*args)))
            except BaseException as exc:  # noqa: BLE001 - handed to the caller of result()
                self._results.put((job_id, False, exc))

    def submit(self, job_id: int, model, data, poses, *extras) -> None:
        self._requests.put((job_id, (model, data, poses, *extras)))

    def result(self, job_id: int) -> list[np.ndarray]:
        """The images of job ``job_id``; results of earlier jobs still queued (a call interrupted
        before it collected them) are dropped, so they can never pass for this frame."""
        while True:
            got, ok, value = self._results.get()
            if got == job_id:
                break
        if not ok:
            raise value
        return value

    def stop(self, timeout: float | None = None) -> bool:
        """Close the group and end the thread; False if it has not ended within ``timeout`` seconds."""
        self._requests.put(None)
        self.join(timeout)
        return not self.is_alive()


def default_threads(n_views: int) -> int:
    """Render threads used when not given: one per view, at most one per CPU core and at most 4."""
    return max(1, min(n_views, os.cpu_count() or 1, 4))


class MultiViewRenderer:
    """Renders N views of one ``(model, data)`` per call.

    Views are split into ``threads`` contiguous groups; each group has its own GL context, scene
    and read-back and runs on its own thread (MuJoCo releases the GIL while rendering), so a step's
    views render in parallel on several cores. Group 0 runs on the calling thread. With
    ``threads=1`` everything happens on the calling thread in one context. The contexts are made at
    construction and again, lazily, after :meth:`release` or in a forked child.

    Args:
        model: the simulation model (used for scene updates every frame).
        sizes: ``(width, height)`` of each view, in render order.
        quality: a preset name or a :class:`RenderQuality`.
        threads: number of render threads (default :func:`default_threads`).
    """

    def __init__(self, model: mujoco.MjModel, sizes: Sequence[tuple[int, int]], quality: str | RenderQuality = "fast",
                 threads: int | None = None):  # fmt: skip
        self.quality = q = get_quality(quality)
        self.sizes = [(int(w), int(h)) for w, h in sizes]
        n = default_threads(len(self.sizes)) if threads is None else int(threads)
        if n < 1:
            raise MvbenchError(f"render threads must be >= 1, got {threads!r}")
        n = min(n, len(self.sizes))
        bounds = np.linspace(0, len(self.sizes), n + 1).round().astype(int)
        self._slices = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        groups = [self.sizes[s] for s in self._slices]
        upload = decimated_copy(model, q.mesh_fraction) if q.mesh_fraction else _copy_model(model)
        upload.vis.global_.offwidth = max(sum(w for w, _ in g) for g in groups)
        upload.vis.global_.offheight = max(h for _, h in self.sizes)
        if q.multisamples is not None:
            upload.vis.quality.offsamples = q.multisamples
        self._model, self._upload, self._groups = model, upload, groups
        self._local: _ViewGroup | None = None
        self._workers: list[_Worker] = []
        self._owner: tuple[int, int] | None = None  # (process, thread) that made the contexts
        self._job = 0
        self._closed = False
        _LIVE.add(self)
        self._open()  # now, so that a GL problem surfaces at construction

    @property
    def threads(self) -> int:
        return len(self._groups)

    def render(self, model: mujoco.MjModel, data: mujoco.MjData, poses: Sequence[CameraPose],
               extras: Sequence[Primitive] = ()) -> list[np.ndarray]:  # fmt: skip
        """Upright ``uint8`` HxWx3 images, one per pose (fresh arrays, safe to keep); ``extras`` are drawn too."""
        if len(poses) != len(self.sizes):
            raise ValueError(f"expected {len(self.sizes)} poses, got {len(poses)}")
        self._ensure_open()
        poses = list(poses)
        tail = (tuple(extras),) if len(extras) else ()  # none: the groups are called as they always were
        self._job += 1
        for worker, s in zip(self._workers, self._slices[1:]):
            worker.submit(self._job, model, data, poses[s], *tail)
        # every group's result is collected even after one has failed, so none is left queued to be
        # returned by the next call as that frame's images
        error: BaseException | None = None
        try:
            images = self._local.render(model, data, poses[self._slices[0]], *tail)
        except BaseException as exc:  # noqa: BLE001 - re-raised below
            error, images = exc, []
        for worker in self._workers:
            try:
                images += worker.result(self._job)
            except BaseException as exc:  # noqa: BLE001 - re-raised below
                error = error or exc
        if error is not None:
            raise error
        return images

    def release(self) -> bool:
        """Free the GL contexts and stop the render threads; the next :meth:`render` makes them again.

        Returns False, doing nothing, when called from another thread than the one that made them
        (a context belongs to its thread). In a forked child it only forgets the parent's.
        """
        if self._owner is None:
            return True
        pid, thread = self._owner
        if pid != os.getpid():
            self._abandon()
            return True
        if thread != threading.get_ident():
            return False
        return self._free(RELEASE_TIMEOUT)

    def close(self) -> None:
        """Free the contexts and threads for good (from any thread of the process that made them)."""
        self._closed = True
        if getattr(self, "_owner", None) is None:
            return
        if self._owner[0] != os.getpid():
            self._abandon()
        else:
            self._free()

    def _open(self) -> None:
        """Make this process's contexts and threads: group 0 on this thread, one worker per other group."""
        self._owner = (os.getpid(), threading.get_ident())
        try:
            self._local = _ViewGroup(self._model, self._upload, self._groups[0], self.quality)
            for g in self._groups[1:]:
                self._workers.append(_Worker(functools.partial(_ViewGroup, self._model, self._upload, g, self.quality)))
        except BaseException:
            self._free()
            raise

    def _ensure_open(self) -> None:
        if self._closed:
            raise RuntimeError("render() on a closed MultiViewRenderer")
        if self._owner is not None and self._owner[0] != os.getpid():
            self._abandon()  # inherited through a fork: the contexts and threads are the parent's
        if self._owner is None:
            self._open()

    def _free(self, timeout: float | None = None) -> bool:
        """Free the contexts and stop the threads; False if a thread did not stop within ``timeout``
        (it frees its context when it gets to it; the next render makes new ones either way)."""
        stopped = [worker.stop(timeout) for worker in self._workers]
        self._workers = []
        if self._local is not None:
            self._local.close()
            self._local = None
        self._owner = None
        return all(stopped)

    def _abandon(self) -> None:
        """Forget contexts and threads inherited through a fork without touching them: they belong to
        the parent's GL state, and freeing them here could wait forever on its threads. The worker
        threads do not exist in this process (their groups went with them)."""
        if self._local is not None:
            _ABANDONED.append(self._local)
        self._local, self._workers, self._owner = None, [], None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    import copy

    return copy.deepcopy(model)


def with_quality(base: str | RenderQuality, **changes) -> RenderQuality:
    """A preset with some fields changed (e.g. the no-shadow full-mesh fidelity reference)."""
    return dataclasses.replace(get_quality(base), **changes)

"""Render all views of a step together: one GL context, one scene update, one read-back.

``MultiViewRenderer`` lays the views side by side in one offscreen buffer, updates the MuJoCo
scene once per step, renders each view into its own viewport with a camera pose computed by
mvbench (so the reported extrinsics are the ones used), and reads the whole buffer back once.
Images come out upright (row 0 at the top).

Quality presets (:data:`QUALITIES`):

* ``fast`` (the benchmark default): no shadows, no multisampling, robot meshes decimated to a
  tenth of their triangles for the GL upload only. Faithfulness to the full-mesh render is
  measured by ``scripts/render_fidelity.py`` and documented in docs/rendering.md.
* ``full``: what the backend does by default (Meta-World: 4096 shadow maps, 4x multisampling,
  full meshes).
"""

from __future__ import annotations

import atexit
import dataclasses
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mvbench._mujoco import mujoco
from mvbench.cameras import CameraPose
from mvbench.errors import unknown
from mvbench.gl import make_context
from mvbench.render_model import decimated_copy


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


QUALITIES: dict[str, RenderQuality] = {
    "fast": RenderQuality("fast", shadows=False, multisamples=0, mesh_fraction=0.1),
    "full": RenderQuality("full", shadows=True, multisamples=None, mesh_fraction=None),
}


_LIVE: weakref.WeakSet = weakref.WeakSet()
_HOOKED = False


def _close_all() -> None:
    for renderer in list(_LIVE):
        renderer.close()


def _track(renderer: MultiViewRenderer) -> None:
    # Registered after the first GL context exists, i.e. after MuJoCo's own EGL atexit hook, so
    # it runs first (atexit is LIFO) and contexts are freed while the display is still alive.
    global _HOOKED
    if not _HOOKED:
        atexit.register(_close_all)
        _HOOKED = True
    _LIVE.add(renderer)


def get_quality(quality: str | RenderQuality) -> RenderQuality:
    if isinstance(quality, RenderQuality):
        return quality
    if quality not in QUALITIES:
        raise unknown("render quality", quality, QUALITIES)
    return QUALITIES[quality]


class MultiViewRenderer:
    """Renders N views of one ``(model, data)`` per call.

    Args:
        model: the simulation model (used for scene updates every frame).
        sizes: ``(width, height)`` of each view, in render order.
        quality: a preset name or a :class:`RenderQuality`.
    """

    def __init__(self, model: mujoco.MjModel, sizes: Sequence[tuple[int, int]], quality: str | RenderQuality = "fast"):
        self.quality = get_quality(quality)
        self.sizes = [(int(w), int(h)) for w, h in sizes]
        self.buf_w = sum(w for w, _ in self.sizes)
        self.buf_h = max(h for _, h in self.sizes)
        q = self.quality
        upload = decimated_copy(model, q.mesh_fraction) if q.mesh_fraction else _copy_model(model)
        upload.vis.global_.offwidth = max(self.buf_w, 1)
        upload.vis.global_.offheight = max(self.buf_h, 1)
        if q.multisamples is not None:
            upload.vis.quality.offsamples = q.multisamples
        self._gl = make_context(self.buf_w, self.buf_h)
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
        _track(self)
        self._headlight = bool(model.vis.headlight.active)

    def render(self, model: mujoco.MjModel, data: mujoco.MjData, poses: Sequence[CameraPose]) -> list[np.ndarray]:
        """Upright ``uint8`` HxWx3 images, one per pose (fresh arrays, safe to keep)."""
        if len(poses) != len(self.sizes):
            raise ValueError(f"expected {len(self.sizes)} poses, got {len(poses)}")
        self._gl.make_current()
        mujoco.mjv_updateScene(model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        x = 0
        for (w, h), pose in zip(self.sizes, poses, strict=False):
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
        if getattr(self, "_con", None) is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
            self._gl.free()
            self._gl = None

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

"""Rendering mvbench's orbit views with gymnasium's ``MujocoRenderer`` (its free camera, one call per view).

The bench baselines of backends built on gymnasium's MuJoCo envs (Meta-World, gymnasium-robotics) render
the *same* cameras as mvbench this way: the backend's own renderer at its own quality settings. A free
camera has no roll and no body mount, so only orbit views without roll can be drawn.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mvbench.errors import MvbenchError
from mvbench.sim.cameras import MountView, View


def check_orbit_views(views: Sequence[View]) -> None:
    """Refuse views a free camera cannot take, naming them."""
    mounted = [v.name for v in views if isinstance(v, MountView) or v.roll != 0]
    if mounted:
        raise MvbenchError(f"the baseline can only render orbit views without roll; drop {', '.join(mounted)}")


def render_free_camera(viewer, model, views: Sequence[View]) -> list[np.ndarray]:
    """One image per view from gymnasium's offscreen ``viewer`` (``env.mujoco_renderer._get_viewer``)."""
    viewer.make_context_current()  # several GL contexts live in this process
    images = []
    for v in views:
        cam = viewer.cam
        cam.lookat[:] = v.lookat
        cam.azimuth, cam.elevation, cam.distance = v.azimuth, v.elevation, v.distance
        model.vis.global_.fovy = v.fovy
        images.append(viewer.render(render_mode="rgb_array", camera_id=-1))
    return images

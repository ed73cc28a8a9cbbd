"""Can the train camera see what the task is about? Key points projected into a view, checked against depth.

    seen = visibility("MultiView-ButtonPress-v0", "front", seeds=range(20_000_000, 20_000_020))
    seen["object"]          # share of episodes whose button projects inside the image, unoccluded

A task's *key points* are the privileged positions its expert acts on (:data:`KEY_POINTS`): the object
moved, its target, the button or the handle, read from ``info["privileged_state"]`` at the start of an
episode. It counts as seen in an episode when it is seen in at least one of the frames of the expert's first
:data:`EARLY_STEPS` steps (the start included): the robot's own arm stands between the camera and the target
at the start of some episodes and moves aside within a few steps (FetchPush: the gripper hides the target in 16%
of the episodes at reset), while a static occluder (a table's wall, the button's own box) hides it throughout.
A key point is *seen* in a frame from a view when it projects inside the image (a margin of
:data:`MARGIN_PX` pixels) and nothing stands in front of it: the depth rendered at its pixel (the farthest
of a 3x3 window) is at most :data:`DEPTH_TOLERANCE_M` nearer than the point itself. The tolerance is a
little more than the half-size of the small objects (a 2 cm puck or cube: the rendered surface of an
object is nearer than its centre by that much), so an object is seen when its own surface is what the
camera shows, and occluded when another body (the button's box, the robot) is in front of it.

Depth comes from the same MuJoCo scene and camera pose as the env's images (the env's renderer's view
group, read back with its depth buffer), at the nominal pose of the view (no jitter).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import gymnasium as gym
import numpy as np

from mvbench.envs.registry import get_task
from mvbench.envs.spec import expert_for
from mvbench.errors import MvbenchError
from mvbench.sim._mujoco import mujoco
from mvbench.sim.cameras import project
from mvbench.sim.render import _ViewGroup, get_quality

MARGIN_PX = 1
DEPTH_TOLERANCE_M = 0.03
EARLY_STEPS = 10
"""Expert steps after the reset within which a key point must be seen once (at 80 Hz Meta-World: 0.125 s)."""

#: Key points by backend task name: name -> slice of ``info["privileged_state"]`` holding its world position.
#: Meta-World's state is (hand 3, gripper 1, object 3 + 4, second object 7, the same of the previous step,
#: goal 3): ``object`` is what the hand must reach or move (puck, button, handle), ``goal`` where it goes,
#: kept only where the goal is a marker in the scene (reach, push, pick-place). robosuite's ``object-state``
#: follows the robot's proprioception (cube at 9:12; Stack's second cube at 16:19; PickPlaceCan's can at 16:19),
#: Fetch's observation starts with the grip point and the block, and the goal is appended last.
KEY_POINTS: dict[str, dict[str, slice]] = {
    "pick-place-v3": {"object": slice(4, 7), "goal": slice(36, 39)},
    "push-v3": {"object": slice(4, 7), "goal": slice(36, 39)},
    "reach-v3": {"goal": slice(36, 39)},
    "drawer-open-v3": {"object": slice(4, 7)},
    "button-press-v3": {"object": slice(4, 7)},
    "door-open-v3": {"object": slice(4, 7)},
    "Lift": {"object": slice(9, 12)},
    "Stack": {"object": slice(9, 12), "target": slice(16, 19)},
    "PickPlaceCan": {"object": slice(16, 19)},  # the can (after can-to-hand); its bin quarter is fixed, no marker
    "Reach": {"goal": slice(10, 13)},
    "Push": {"object": slice(3, 6), "goal": slice(25, 28)},
    "PickAndPlace": {"object": slice(3, 6), "goal": slice(25, 28)},
}


def key_points(task: str, privileged: np.ndarray) -> dict[str, np.ndarray]:
    """World positions of the task's key points in a privileged state."""
    if task not in KEY_POINTS:
        raise MvbenchError(f"no key points are declared for task {task!r}; add them to KEY_POINTS "
                           f"({', '.join(KEY_POINTS)})")  # fmt: skip
    return {name: np.asarray(privileged[sl], dtype=float) for name, sl in KEY_POINTS[task].items()}


class _DepthGroup(_ViewGroup):
    """The env renderer's view group, also read back with its depth buffer (metres along the optical axis)."""

    def depth(self, model, data, poses) -> list[np.ndarray]:
        self.render(model, data, poses)
        buf = np.empty((self.buf_h, self.buf_w), dtype=np.float32)
        mujoco.mjr_readPixels(None, buf, mujoco.MjrRect(0, 0, self.buf_w, self.buf_h), self._con)
        z = self._near / (1.0 - buf.astype(np.float64) * (1.0 - self._near / self._far))
        out, x = [], 0
        for w, h in self.sizes:
            out.append(np.ascontiguousarray(z[h - 1 :: -1, x : x + w]))
            x += w
        return out


def seen(point: np.ndarray, camera: Mapping, depth: np.ndarray) -> bool:
    """Whether ``point`` (world) projects inside the image with nothing in front of it (module docstring)."""
    E, K = np.asarray(camera["extrinsics"]), np.asarray(camera["intrinsics"])
    z = float((E[:3, :3] @ point + E[:3, 3])[2])
    if z <= 0:
        return False  # behind the camera
    u, v = project(point[None], K, E)[0]
    h, w = depth.shape
    if not (MARGIN_PX <= u < w - MARGIN_PX and MARGIN_PX <= v < h - MARGIN_PX):
        return False
    col, row = int(u), int(v)
    window = depth[max(row - 1, 0) : row + 2, max(col - 1, 0) : col + 2]
    return bool(window.max() >= z - DEPTH_TOLERANCE_M)


def visibility(env_id: str, view: str, seeds: Iterable[int], width: int = 64,
               steps: int = EARLY_STEPS) -> dict[str, float]:  # fmt: skip
    """Share of the episodes (one per seed) in which each key point is seen from ``view`` in a frame of the
    expert's first ``steps`` steps (0: at reset only)."""
    spec = get_task(env_id)
    env = gym.make(env_id, views=[view], jitter="none", width=width, height=width, render_threads=1)
    base = env.unwrapped
    group = None
    hits: dict[str, list[bool]] = {}
    try:
        for seed in seeds:
            obs, info = env.reset(seed=int(seed))
            if group is None:  # the full model (no decimated meshes): depth of what the scene really holds
                group = _DepthGroup(base.model, base.model, [(width, width)], get_quality("fast"))
            expert, found = expert_for(env), dict.fromkeys(key_points(spec.task, info["privileged_state"]), False)
            for t in range(steps + 1):
                (depth,) = group.depth(base.model, base.data, [base.camera_poses()[view]])
                now = key_points(spec.task, info["privileged_state"])
                for name in found:
                    found[name] |= seen(now[name], info["cameras"][view], depth)
                if all(found.values()) or t == steps:
                    break
                obs, _, term, trunc, info = env.step(expert(obs, info))
                if term or trunc:
                    break
            for name, ok in found.items():
                hits.setdefault(name, []).append(ok)
    finally:
        if group is not None:
            group.close()
        env.close()
    return {name: float(np.mean(h)) for name, h in hits.items()}


def task_visibility(env_id: str, seeds: Sequence[int], width: int = 64) -> dict[str, dict[str, float]]:
    """:func:`visibility` from each of the task's train views (``TaskSpec.train_views``): view -> point -> share."""
    from mvbench.evaluation.closed_loop import parse_view_sets

    views = [v for vs in parse_view_sets(get_task(env_id).train_views) for v in vs.views]
    return {v: visibility(env_id, v, seeds, width) for v in dict.fromkeys(views)}

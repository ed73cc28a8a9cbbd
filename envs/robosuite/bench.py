"""robosuite's own observation path, the baseline of ``mvbench bench`` on robosuite ids.

The same robosuite task (Panda, the same controller, ``hard_reset=False``) made with robosuite's camera
observations on: ``use_camera_obs=True``, ``camera_names=[...]`` at the bench resolution, rendered by
robosuite's offscreen render context (the model's own visual settings: 4x multisampling, full meshes,
the floor's reflection; robosuite's lights cast no shadows), one render and one pixel read per camera per step. robosuite's four world-fixed model
cameras (``frontview``, ``birdview``, ``agentview``, ``sideview``) are moved to the poses of mvbench's
views, so both paths draw the *same* cameras. Only orbit views can be given to it.
"""

from __future__ import annotations

import warnings

import numpy as np

from mvbench.envs.contract import get_sim_state, set_sim_state
from mvbench.envs.robosuite.env import MultiViewRobosuiteEnv, import_robosuite
from mvbench.errors import MvbenchError
from mvbench.sim._mujoco import mujoco
from mvbench.sim.cameras import MountView

#: robosuite's cameras fixed in the world frame, in every manipulation task's arena
MODEL_CAMERAS = ("frontview", "birdview", "agentview", "sideview")


class RobosuiteBaseline:
    """robosuite's camera observations of the views of ``ours`` (an unwrapped MultiView robosuite env)."""

    description = "robosuite's camera observations (use_camera_obs, camera_names, its offscreen renderer: 4x MSAA, full meshes)"

    def __init__(self, ours: MultiViewRobosuiteEnv, seed: int):
        mounted = [v.name for v in ours.views if isinstance(v, MountView)]
        if mounted:
            raise MvbenchError(f"the baseline renders world-fixed cameras only; drop {', '.join(mounted)}")
        if len(ours.views) > len(MODEL_CAMERAS):
            raise MvbenchError(f"the baseline has {len(MODEL_CAMERAS)} cameras; got {len(ours.views)} views")
        suite = import_robosuite()
        self.cameras = list(MODEL_CAMERAS[: len(ours.views)])
        width, height = ours.views[0].width, ours.views[0].height
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env = suite.make(
                ours.task, robots="Panda", has_renderer=False, has_offscreen_renderer=True, use_camera_obs=True,
                camera_names=self.cameras, camera_widths=width, camera_heights=height, use_object_obs=True,
                hard_reset=False, ignore_done=True, reward_shaping=True, seed=seed,
            )  # fmt: skip
        from robosuite import macros

        self._flip = macros.IMAGE_CONVENTION == "opengl"  # robosuite's images are bottom-up by default
        self.model, self.data = self.env.sim.model._model, self.env.sim.data._data
        self._context = self.env.sim._render_context_offscreen.gl_ctx
        self.reset()
        self.point_cameras(ours)

    def point_cameras(self, ours: MultiViewRobosuiteEnv) -> None:
        """Move the model cameras to the current poses of ``ours``'s views."""
        poses = ours.camera_poses()
        for cam, view in zip(self.cameras, ours.views):
            pose, cid = poses[view.name], self.model.camera(cam).id
            if self.model.cam_bodyid[cid] != 0:
                raise MvbenchError(f"robosuite camera {cam!r} is not fixed in the world frame")
            # a MuJoCo camera looks down its -z axis with +y up
            frame = np.stack([np.cross(pose.forward, pose.up), pose.up, -pose.forward], axis=1)
            mujoco.mju_mat2Quat(self.model.cam_quat[cid], frame.flatten())
            self.model.cam_pos[cid] = pose.pos
            self.model.cam_fovy[cid] = pose.fovy
        mujoco.mj_kinematics(self.model, self.data)

    def reset(self) -> None:
        self._context.make_current()  # several GL contexts live in this process
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env.reset()

    def step(self, action) -> list[np.ndarray]:
        self._context.make_current()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obs, _, _, _ = self.env.step(np.clip(action, -1.0, 1.0))
        return self._images(obs)

    def render(self) -> list[np.ndarray]:
        self._context.make_current()
        return self._images(self.env._get_observations(force_update=True))

    def _images(self, obs) -> list[np.ndarray]:
        return [obs[f"{cam}_image"][::-1] if self._flip else obs[f"{cam}_image"] for cam in self.cameras]

    def load_state(self, ours: MultiViewRobosuiteEnv) -> None:
        """Put the baseline's simulator in the state of ``ours`` (same model, so the same state vector)."""
        set_sim_state(self.model, self.data, get_sim_state(ours.model, ours.data, ()), ())
        self.point_cameras(ours)

    def close(self) -> None:
        self.env.close()

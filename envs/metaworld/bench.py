"""Meta-World's own observation path, the baseline of ``mvbench bench`` on Meta-World ids.

The same Meta-World task stepped by Meta-World and rendered by Gymnasium's MuJoCo renderer
(``env.mujoco_renderer``, the backend's default quality: shadow maps and 4x multisampling) from the
*same* cameras, one ``render`` call per view. Only orbit views without roll can be given to it (its
free camera has no roll and no body mount).
"""

from __future__ import annotations

import warnings

import numpy as np

from mvbench.envs.metaworld.env import MODEL_FIELDS
from mvbench.errors import MvbenchError
from mvbench.sim.cameras import MountView


class MetaWorldBaseline:
    """Meta-World + gymnasium's MujocoRenderer rendering the views of ``ours`` (an unwrapped MultiView env)."""

    description = "Meta-World stepped and rendered by gymnasium's MujocoRenderer (shadows, 4x MSAA), one call per view"

    def __init__(self, ours, seed: int):
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        mounted = [v.name for v in ours.views if isinstance(v, MountView) or v.roll != 0]
        if mounted:
            raise MvbenchError(f"the baseline can only render orbit views without roll; drop {', '.join(mounted)}")
        width, height = ours.views[0].width, ours.views[0].height
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            env = ALL_V3_ENVIRONMENTS[ours.task](render_mode="rgb_array", width=width, height=height)
        env._set_task_called = True
        env._freeze_rand_vec = False
        env.seeded_rand_vec = True
        env.max_path_length = 10**9
        env.np_random = np.random.default_rng(seed)
        self.env, self.views = env, ours.views
        self.viewer = env.mujoco_renderer._get_viewer("rgb_array")
        self.reset()

    def reset(self) -> None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env.reset()

    def step(self, action) -> list[np.ndarray]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env.step(action)
        return self.render()

    def render(self) -> list[np.ndarray]:
        self.viewer.make_context_current()  # several GL contexts live in this process
        images = []
        for v in self.views:
            cam = self.viewer.cam
            cam.lookat[:] = v.lookat
            cam.azimuth, cam.elevation, cam.distance = v.azimuth, v.elevation, v.distance
            self.env.model.vis.global_.fovy = v.fovy
            images.append(self.viewer.render(render_mode="rgb_array", camera_id=-1))
        return images

    def load_state(self, ours) -> None:
        """Put the baseline's simulator in the state of ``ours`` (same model, so the same state vector)."""
        from mvbench.envs.contract import get_sim_state, set_sim_state

        set_sim_state(self.env.model, self.env.data, get_sim_state(ours.model, ours.data, MODEL_FIELDS), MODEL_FIELDS)

    def close(self) -> None:
        self.env.close()

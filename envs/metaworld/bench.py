"""Meta-World's own observation path, the baseline of ``mvbench bench`` on Meta-World ids.

The same Meta-World task stepped by Meta-World and rendered by Gymnasium's MuJoCo renderer
(``env.mujoco_renderer``, the backend's default quality: shadow maps and 4x multisampling) from the
*same* cameras, one ``render`` call per view (:mod:`mvbench.sim.free_camera`).
"""

from __future__ import annotations

import warnings

import numpy as np

from mvbench.envs.metaworld.env import MODEL_FIELDS
from mvbench.sim.free_camera import check_orbit_views, render_free_camera


class MetaWorldBaseline:
    """Meta-World + gymnasium's MujocoRenderer rendering the views of ``ours`` (an unwrapped MultiView env)."""

    description = "Meta-World stepped and rendered by gymnasium's MujocoRenderer (shadows, 4x MSAA), one call per view"

    def __init__(self, ours, seed: int):
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        check_orbit_views(ours.views)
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
        return render_free_camera(self.viewer, self.env.model, self.views)

    def load_state(self, ours) -> None:
        """Put the baseline's simulator in the state of ``ours`` (same model, so the same state vector)."""
        from mvbench.envs.contract import get_sim_state, set_sim_state

        set_sim_state(self.env.model, self.env.data, get_sim_state(ours.model, ours.data, MODEL_FIELDS), MODEL_FIELDS)

    def close(self) -> None:
        self.env.close()

"""gymnasium-robotics' own observation path, the baseline of ``mvbench bench`` on Fetch ids.

The same Fetch task made by gymnasium-robotics with ``render_mode="rgb_array"`` at the bench resolution,
stepped by its own ``step`` and rendered as its own ``render`` does (the goal marker moved, then
gymnasium's ``MujocoRenderer`` at the model's settings), once per view from the *same* cameras as
mvbench's (:mod:`mvbench.sim.free_camera`).
"""

from __future__ import annotations

import numpy as np

from mvbench.envs.fetch.env import fetch_class
from mvbench.sim.free_camera import check_orbit_views, render_free_camera


class FetchBaseline:
    """gymnasium-robotics + gymnasium's MujocoRenderer rendering the views of ``ours`` (an unwrapped MultiView Fetch env)."""

    description = "gymnasium-robotics stepped and rendered by gymnasium's MujocoRenderer, one call per view"

    def __init__(self, ours, seed: int):
        check_orbit_views(ours.views)
        width, height = ours.views[0].width, ours.views[0].height
        self.env = fetch_class(ours.task)(reward_type="dense", render_mode="rgb_array", width=width, height=height)
        self.views, self.seed = ours.views, seed
        self.viewer = self.env.mujoco_renderer._get_viewer("rgb_array")
        # the same scene: mvbench draws the goal marker larger and half transparent (envs/fetch/env.py)
        self.env.model.site_size[:], self.env.model.site_rgba[:] = ours.model.site_size, ours.model.site_rgba
        self.reset()

    def reset(self) -> None:
        self.env.reset(seed=self.seed)

    def step(self, action) -> list[np.ndarray]:
        self.env.step(np.asarray(action, dtype=np.float64))
        return self.render()

    def render(self) -> list[np.ndarray]:
        self.env._render_callback()  # what the env's own render() does first: move the goal marker
        return render_free_camera(self.viewer, self.env.model, self.views)

    def load_state(self, ours) -> None:
        """Put the baseline's simulator in the state of ``ours`` (same model, so the same state vector)."""
        from mvbench.envs.contract import get_sim_state, set_sim_state

        fields = type(ours).SIM_MODEL_FIELDS
        set_sim_state(self.env.model, self.env.data, get_sim_state(ours.model, ours.data, fields), fields)
        self.env.goal = ours._fetch.goal.copy()

    def close(self) -> None:
        self.env.close()

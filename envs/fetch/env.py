"""MultiView Fetch environments: one gymnasium-robotics Fetch task, several jittered cameras per step."""

from __future__ import annotations

import contextlib
import io
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces

from mvbench.envs.contract import MultiViewEnv
from mvbench.envs.fetch.tasks import BY_TASK
from mvbench.errors import MvbenchError, unknown
from mvbench.sim._mujoco import mujoco
from mvbench.sim.scenes import SceneParts, geoms_of

#: gymnasium-robotics' class for each task (module, class name)
FETCH_CLASSES = {
    "PickAndPlace": ("gymnasium_robotics.envs.fetch.pick_and_place", "MujocoFetchPickAndPlaceEnv"),
    "Push": ("gymnasium_robotics.envs.fetch.push", "MujocoFetchPushEnv"),
    "Reach": ("gymnasium_robotics.envs.fetch.reach", "MujocoFetchReachEnv"),
}
FINGER_JOINTS = ("robot0:r_gripper_finger_joint", "robot0:l_gripper_finger_joint")


def fetch_class(task: str):
    """gymnasium-robotics' env class for ``task``, imported quietly (the package prints a notice about
    its Adroit envs to stderr at import)."""
    import importlib

    module, name = FETCH_CLASSES[task]
    try:
        with contextlib.redirect_stderr(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return getattr(importlib.import_module(module), name)
    except ImportError as exc:
        raise MvbenchError(
            f"the Fetch envs need gymnasium-robotics 1.4.2 ({exc}); install it with `pip install gymnasium-robotics==1.4.2`"
        ) from None


class MultiViewFetchEnv(MultiViewEnv):
    """A gymnasium-robotics Fetch task (v4 tasks, MuJoCo bindings) seen through several cameras at once.

    **Views**
        ``front``, ``left``, ``right`` and ``top`` orbit the table (nominal poses in
        :data:`mvbench.envs.fetch.tasks.FETCH_VIEWS`; front faces the robot across the table, left and
        right are 60 degrees of azimuth to either side, top looks almost straight down), ``wrist`` is
        mounted on the gripper. The model's own cameras are not used.

    **Observation**
        ``{"pixels": {view: uint8 (H, W, 3)}, "state": float32 (5,)}``; ``state`` is proprioception only:
        the grip point's position (x, y, z, metres) and the two finger joints (metres). The privileged
        state (``info["privileged_state"]``) is gymnasium-robotics' ``observation`` (25-d: grip, block
        position and rotation, velocities; Reach, without a block: 10-d) followed by the 3-d ``desired_goal``.

    **Action**
        ``Box(-1, 1, (4,), float32)``, gymnasium-robotics' own: grip-point displacement through the mocap
        weld (x, y, z; 1 = 5 cm) and the gripper (-1 closes, 1 opens; Push keeps it closed), at 25 Hz.

    **Reward** gymnasium-robotics' dense reward: minus that distance to the goal (metres).

    **Success**
        gymnasium-robotics' criterion: the block (Reach: the grip point) within 5 cm of the goal,
        ``info["success"]`` (bool).

    **Episode end**
        ``terminated`` when the task succeeds (if ``terminate_on_success``), ``truncated`` after
        ``max_episode_steps`` steps (default 50, gymnasium-robotics' horizon).

    **Arguments**
        task: ``"PickAndPlace"``, ``"Push"`` or ``"Reach"`` (the registered ids fix it); every other argument is the
        contract's, :class:`~mvbench.envs.contract.MultiViewEnv`.

    **Version history**
        v0: first release (gymnasium-robotics 1.4.2, MuJoCo 3.3.0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}
    STATE_DIM = 5
    #: the goal marker (site ``target0``) is moved to each episode's goal through ``site_pos``
    SIM_MODEL_FIELDS = ("site_pos",)

    def __init__(self, task: str = "PickAndPlace", **kwargs: Any) -> None:
        if task not in BY_TASK:
            raise unknown("task", task, BY_TASK)
        self.task = task
        self._stale: tuple[np.ndarray, np.ndarray] | None = None
        super().__init__(BY_TASK[task], **kwargs)

    # ------------------------------------------------------------------ the contract's hooks
    def _make_sim(self):
        self._fetch = fetch_class(self.task)(reward_type="dense")
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        model, data = self._fetch.model, self._fetch.data
        self._target = model.site("target0").id
        # the goal marker is drawn at the success radius, half transparent: the image shows where the
        # task succeeds (gymnasium-robotics draws a 2 cm opaque sphere, a pixel or two at 64x64)
        model.site_size[self._target] = self._fetch.distance_threshold
        model.site_rgba[self._target] = (1.0, 0.0, 0.0, 0.5)
        self._achieved = "object0" if self._fetch.has_object else "robot0:grip"  # what must reach the goal
        self._fingers = [model.joint(j).qposadr[0] for j in FINGER_JOINTS]
        return model, data

    def _reset_sim(self, seed: int) -> None:
        self._fetch.reset(seed=seed)
        self._place_goal_marker()
        self._stale = None

    def _place_goal_marker(self) -> None:
        """Put the goal marker at the goal (gymnasium-robotics does it only when it renders)."""
        body = self.model.site_bodyid[self._target]
        self.model.site_pos[self._target] = self._fetch.goal - self.data.xpos[body]
        self._forward()

    def _forward(self) -> None:
        """Bring every derived quantity up to the state, leaving the solver's warm start as it was
        (mj_forward overwrites it, and the next step's solution starts from it)."""
        warm = self.data.qacc_warmstart.copy()
        mujoco.mj_forward(self.model, self.data)
        self.data.qacc_warmstart[:] = warm

    def _step_sim(self, action: np.ndarray):
        fetch = self._fetch
        action = np.clip(action, -1.0, 1.0).astype(np.float64)
        if self._stale is not None:  # the body poses gymnasium-robotics' own step would see (below)
            self.data.xpos[:], self.data.xquat[:] = self._stale
        fetch._set_action(action)
        fetch._mujoco_step(action)
        fetch._step_callback()
        # mj_step leaves body poses one physics substep behind the state it ends in, and gymnasium-
        # robotics' next action starts the mocap from those stale poses (reset_mocap2body_xpos). Keep
        # them for that, so the trajectory is gymnasium-robotics' own, then bring every derived
        # quantity up to the state (no state or warm start changes), so that what is observed and rendered
        # is the stored simulator state, which re-renders exactly.
        self._stale = (self.data.xpos.copy(), self.data.xquat.copy())
        # reward and success as gymnasium-robotics computes them: from its (stale) achieved goal
        achieved = self.data.site(self._achieved).xpos.copy()
        self._forward()
        return float(fetch.compute_reward(achieved, fetch.goal, {})), bool(fetch._is_success(achieved, fetch.goal)), {}

    def _scene_parts(self) -> SceneParts:
        """The table, the floor and the model's light; distractors stand on the table's two side strips, outside
        the block's and the goal's ranges (15 cm around the gripper's start; table top at z = 0.4)."""
        return SceneParts(
            table=geoms_of(self.model, bodies=["table0"]), floor=geoms_of(self.model, names=["floor0"]),
            free_areas=((1.1, 1.5, 0.42, 0.52, 0.4), (1.1, 1.5, 0.98, 1.08, 0.4)),
        )  # fmt: skip

    def _proprio(self) -> np.ndarray:
        grip = self.data.site("robot0:grip").xpos
        return np.concatenate([grip, self.data.qpos[self._fingers]]).astype(np.float32)

    def _privileged(self) -> np.ndarray:
        obs = self._fetch._get_obs()
        return np.concatenate([obs["observation"], obs["desired_goal"]]).astype(np.float64)

    # ------------------------------------------------------------------ pickling
    def _init_kwargs(self) -> dict[str, Any]:
        return {"task": self.task, **super()._init_kwargs()}

    def _backend_state(self) -> dict[str, Any]:
        return {"goal": self._fetch.goal.copy(), "stale": self._stale}

    def _restore_backend_state(self, state: dict[str, Any]) -> None:
        self._fetch.goal = state["goal"].copy()
        self._stale = state["stale"]

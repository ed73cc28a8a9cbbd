"""MultiView Meta-World environments: one Meta-World v3 task, several jittered cameras per step."""

from __future__ import annotations

import pickle
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces

from mvbench.envs.contract import MultiViewEnv, get_sim_state, set_sim_state
from mvbench.envs.metaworld.tasks import BY_METAWORLD_NAME, TASKS
from mvbench.errors import unknown
from mvbench.sim._mujoco import mujoco
from mvbench.sim.scenes import SceneParts, geoms_of

# Meta-World mutates these model arrays at every reset to place objects and goals; a stored
# simulator state must carry them to be restored (and re-rendered) exactly.
MODEL_FIELDS = ("body_pos", "body_quat", "site_pos", "site_quat")


class MultiViewMetaWorldEnv(MultiViewEnv):
    """A Meta-World v3 task seen through several cameras at once.

    **Views**
        ``front``, ``left``, ``right`` and ``top`` orbit the table (nominal poses in
        :data:`mvbench.envs.metaworld.tasks.METAWORLD_VIEWS`; front faces the robot across the table, left and
        right are 60 degrees of azimuth to either side, top looks almost straight down), ``wrist``
        is mounted on the gripper. Each view's offset is drawn once per episode from its jitter.

    **Observation**
        ``{"pixels": {view: uint8 (H, W, 3)}, "state": float32 (4,)}``; ``state`` is the robot's
        proprioception only: end-effector position (x, y, z, metres) and gripper opening in [0, 1].
        Objects and goals (drawn as small coloured markers) must be read from the pixels. The
        privileged 39-d Meta-World observation (goal visible) is ``info["privileged_state"]``.

    **Action**
        ``Box(-1, 1, (4,), float32)``: end-effector displacement (x, y, z; 1 = 1 cm per step) and
        gripper effort (1 closes).

    **Success**
        Meta-World's own criterion, ``info["success"]`` (bool).

    **Episode end**
        ``terminated`` when the task succeeds (if ``terminate_on_success``), ``truncated`` after
        ``max_episode_steps`` steps.

    **Arguments**
        task: Meta-World v3 task name (the registered ids fix it); every other argument (views,
        width, height, jitter, shake, quality, max_episode_steps, terminate_on_success, render_mode,
        render_threads) is the contract's, :class:`~mvbench.envs.contract.MultiViewEnv`.

    **Info**
        ``success``, ``privileged_state``, ``cameras[view]`` (``intrinsics`` 3x3, ``extrinsics``
        4x4 world-to-camera in the OpenCV convention, ``params`` the parameters used, ``offset`` the
        sampled offset, ``angular_distance`` degrees from the nominal pose), ``sim_state`` (see
        :meth:`get_sim_state`), and Meta-World's reward terms under ``metaworld``.

    **Version history**
        v0: first release (Meta-World 3.1.1, MuJoCo 3.3.0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 80}
    STATE_DIM = 4
    SIM_MODEL_FIELDS = MODEL_FIELDS

    def __init__(self, task: str = "pick-place-v3", env_id: str | None = None,
                 object_low: tuple[float, ...] | None = None, object_high: tuple[float, ...] | None = None,
                 **kwargs: Any) -> None:  # fmt: skip
        if task not in BY_METAWORLD_NAME:
            raise unknown("task", task, BY_METAWORLD_NAME)
        if env_id is not None and (env_id not in TASKS or TASKS[env_id].task != task):
            raise unknown(f"env id for task {task!r}", env_id, [k for k, t in TASKS.items() if t.task == task])
        if (object_low is None) != (object_high is None):
            raise ValueError("give both object_low and object_high, or neither")
        self.task, self.env_id = task, env_id
        self.object_box = None if object_low is None else (tuple(map(float, object_low)), tuple(map(float, object_high)))
        self._mw_obs: np.ndarray | None = None
        super().__init__(TASKS[env_id] if env_id else BY_METAWORLD_NAME[task], **kwargs)

    # ------------------------------------------------------------------ the contract's hooks
    def _make_sim(self):
        self._mw = _make_metaworld(self.task)
        if self.object_box is not None:  # a wide variant (tasks.WIDE_ROWS): the object drawn from a wider box
            self._mw._random_reset_space = spaces.Box(np.array(self.object_box[0]), np.array(self.object_box[1]),
                                                      dtype=np.float64)  # fmt: skip
        self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        return self._mw.model, self._mw.data

    def _reset_sim(self, seed: int) -> None:
        self._mw.np_random = np.random.default_rng(seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._mw_obs, _ = self._mw.reset()
        self._sync_target_sites()
        mujoco.mj_kinematics(self.model, self.data)

    def _step_sim(self, action: np.ndarray):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._mw_obs, reward, _, _, mw_info = self._mw.step(action)
        extra = {k: float(v) for k, v in mw_info.items() if k != "success"}
        return reward, bool(mw_info.get("success", 0.0)), extra

    def _proprio(self) -> np.ndarray:
        return np.concatenate([self._mw_obs[:3], self._mw_obs[3:4]]).astype(np.float32)

    def _privileged(self) -> np.ndarray:
        return np.asarray(self._mw_obs, dtype=np.float64)

    def _scene_parts(self) -> SceneParts:
        """The wooden table (its top and frame), the floor, the table's metal retaining walls and Meta-World's three
        lights; distractors stand on the table's right-hand strip and the far left corner, where none of the six
        tasks puts an object, a goal or the door's sweep (table top at z = 0)."""
        return SceneParts(
            table=geoms_of(self.model, bodies=["tablelink"]), floor=geoms_of(self.model, names=["floor"]),
            walls=geoms_of(self.model, bodies=["RetainingWall"]),
            free_areas=((0.38, 0.6, 0.5, 0.9, 0.0), (-0.6, -0.38, 0.7, 0.9, 0.0)),
        )  # fmt: skip

    def _sync_target_sites(self) -> None:
        """Meta-World writes goal markers straight into ``data.site_xpos``; put world-attached ones
        into the model too, so that the simulator state alone reproduces them."""
        for name, pos in self._mw._target_site_config:
            site = self.model.site(name)
            if self.model.site_bodyid[site.id] == 0:
                site.pos[:] = pos

    # ------------------------------------------------------------------ pickling
    def _init_kwargs(self) -> dict[str, Any]:
        variant = {} if self.env_id is None else {"env_id": self.env_id}
        if self.object_box is not None:
            variant.update(object_low=self.object_box[0], object_high=self.object_box[1])
        return {"task": self.task, **variant, **super()._init_kwargs()}

    def _backend_state(self) -> dict[str, Any]:
        mw_attrs, mw_views = {}, {}
        for key, value in self._mw.__dict__.items():
            if key in ("model", "data", "mujoco_renderer", "_ezpickle_args", "_ezpickle_kwargs"):
                continue
            view = _data_view(self.data, value)
            if view is not None:  # Meta-World keeps some live views into MjData (e.g. init_left_pad)
                mw_views[key] = view
                continue
            try:
                pickle.dumps(value)
            except Exception:  # noqa: BLE001 - skip whatever cannot travel (GL handles, ...)
                continue
            mw_attrs[key] = value
        return {"mw_obs": self._mw_obs, "mw_attrs": mw_attrs, "mw_views": mw_views}

    def _restore_backend_state(self, state: dict[str, Any]) -> None:
        self._mw_obs = state["mw_obs"]
        self._mw.__dict__.update(state["mw_attrs"])
        for key, (field_name, row) in state["mw_views"].items():
            setattr(self._mw, key, getattr(self.data, field_name)[row])


def get_metaworld_state(model, data) -> np.ndarray:
    """:func:`~mvbench.envs.contract.get_sim_state` with Meta-World's model fields (any Meta-World env's model)."""
    return get_sim_state(model, data, MODEL_FIELDS)


def set_metaworld_state(model, data, flat: np.ndarray) -> None:
    set_sim_state(model, data, flat, MODEL_FIELDS)


_VIEW_FIELDS = ("xipos", "xpos", "site_xpos", "geom_xpos")


def _data_view(data: mujoco.MjData, value: Any) -> tuple[str, int] | None:
    """``(field, row)`` if ``value`` is a row view into one of MjData's position arrays."""
    if not isinstance(value, np.ndarray) or value.base is None:
        return None
    for name in _VIEW_FIELDS:
        arr = getattr(data, name)
        if np.shares_memory(value, arr):
            offset = value.__array_interface__["data"][0] - arr.__array_interface__["data"][0]
            return name, offset // arr.strides[0]
    return None


def _make_metaworld(task: str):
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mw = ALL_V3_ENVIRONMENTS[task]()
    mw._partially_observable = False  # goal position in the privileged state, as the experts need
    mw.__dict__.pop("sawyer_observation_space", None)  # cached property: recompute with the goal
    mw._set_task_called = True
    mw._freeze_rand_vec = False  # a fresh object/goal layout every episode ...
    mw.seeded_rand_vec = True  # ... drawn from the env's own seeded RNG
    mw.max_path_length = 10**9  # mvbench truncates; Meta-World must never raise
    return mw

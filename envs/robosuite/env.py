"""MultiView robosuite environments: one robosuite manipulation task (Panda, OSC), several jittered cameras per step."""

from __future__ import annotations

import copy
import sys
import types
import warnings
from typing import Any

import numpy as np
from gymnasium import spaces

from mvbench.envs.contract import MultiViewEnv
from mvbench.envs.robosuite.tasks import BY_TASK, TASKS
from mvbench.errors import MvbenchError, unknown
from mvbench.sim._mujoco import mujoco
from mvbench.sim.scenes import SceneParts, geoms_of

#: robosuite's observation keys that make up ``obs["state"]`` (proprioception) and ``info["privileged_state"]``
PROPRIO_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


def import_robosuite():
    """robosuite, imported quietly: without a private macro file it warns three times at import, and its
    console logger says at INFO what its defaults are. A stand-in ``robosuite.macros_private`` sets the
    console level to ERROR (robosuite star-imports it into ``robosuite.macros``)."""
    if "robosuite" not in sys.modules and "robosuite.macros_private" not in sys.modules:
        quiet = types.ModuleType("robosuite.macros_private")
        quiet.CONSOLE_LOGGING_LEVEL = "ERROR"
        sys.modules["robosuite.macros_private"] = quiet
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import robosuite
    except ImportError as exc:
        raise MvbenchError(
            f"the robosuite envs need robosuite 1.5.2 ({exc}); install them with "
            '`pip install "mvbench[robosuite]" && pip install --no-deps robosuite==1.5.2`'
        ) from None
    return robosuite


class MultiViewRobosuiteEnv(MultiViewEnv):
    """A robosuite v1.5 task seen through several cameras at once.

    **Views**
        ``front``, ``left``, ``right`` and ``top`` orbit the table (nominal poses in
        :data:`mvbench.envs.robosuite.tasks.ROBOSUITE_VIEWS`; front faces the robot across the table,
        left and right are 60 degrees of azimuth to either side, top looks almost straight down),
        ``wrist`` is mounted on the Panda's hand. robosuite's own model cameras are not used.

    **Observation**
        ``{"pixels": {view: uint8 (H, W, 3)}, "state": float32 (9,)}``; ``state`` is proprioception only:
        end-effector position (x, y, z, metres), orientation (quaternion x, y, z, w) and the two finger
        joints. The privileged state (``info["privileged_state"]``) adds robosuite's ``object-state``.

    **Action**
        ``Box(-1, 1, (7,), float32)``, robosuite's default Panda controller (OSC_POSE + gripper): end-
        effector displacement (x, y, z; 1 = 5 cm), rotation (axis-angle; 1 = 0.5 rad) and gripper
        (-1 opens, 1 closes), at 20 Hz.

    **Success**
        robosuite's own criterion (``env._check_success()``), ``info["success"]`` (bool).

    **Episode end**
        ``terminated`` when the task succeeds (if ``terminate_on_success``), ``truncated`` after
        ``max_episode_steps`` steps.

    **Arguments**
        task: robosuite task name (the registered ids fix it); every other argument is the contract's,
        :class:`~mvbench.envs.contract.MultiViewEnv`.

    **Version history**
        v0: first release (robosuite 1.5.2, MuJoCo 3.3.0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    STATE_DIM = 9
    #: the model is built once per env (``hard_reset=False``) and objects are placed through qpos alone
    SIM_MODEL_FIELDS = ()
    #: 40% of the meshes' triangles: at the preset's 25% the front and right views fail the fidelity check
    #: (docs/evidence/fidelity-robosuite.csv has the numbers at 40%). No planar reflection: the only
    #: reflective plane is the floor, at reflectance 0.01, and its mirror pass costs a third of a render.
    FAST_QUALITY = {"mesh_fraction": 0.4, "reflection": False}

    def __init__(self, task: str = "Lift", env_id: str | None = None,
                 placement_range: tuple[float, float] | None = None, **kwargs: Any) -> None:  # fmt: skip
        if task not in BY_TASK:
            raise unknown("task", task, BY_TASK)
        if env_id is not None and (env_id not in TASKS or TASKS[env_id].task != task):
            raise unknown(f"env id for task {task!r}", env_id, [k for k, t in TASKS.items() if t.task == task])
        self.task, self.env_id = task, env_id
        self.placement_range = None if placement_range is None else tuple(map(float, placement_range))
        self._obs: dict[str, np.ndarray] | None = None
        super().__init__(TASKS[env_id] if env_id else BY_TASK[task], **kwargs)

    # ------------------------------------------------------------------ the contract's hooks
    def _make_sim(self):
        suite = import_robosuite()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._rs = suite.make(
                self.task, robots="Panda", has_renderer=False, has_offscreen_renderer=False, use_camera_obs=False,
                use_object_obs=True, hard_reset=False, ignore_done=True, reward_shaping=True, seed=0,
            )  # fmt: skip
        if self.placement_range is not None:  # a wide variant (tasks.WIDE_ROWS): the cube placed over a wider square
            self._rs.placement_initializer.x_range = list(self.placement_range)
            self._rs.placement_initializer.y_range = list(self.placement_range)
        self.action_space = spaces.Box(-1.0, 1.0, (self._rs.action_dim,), dtype=np.float32)
        model, data = self._rs.sim.model._model, self._rs.sim.data._data
        # robosuite draws collision geoms (group 0) over the visual meshes unless a renderer hides them, and
        # its sites are visual aids (the gripper's target marker, recoloured as it nears the cube) that its
        # own reset hides: transparent geoms and sites are not drawn at all, so the images show the scene
        model.geom_rgba[model.geom_group == 0, 3] = 0.0
        model.site_rgba[:, 3] = 0.0
        return model, data

    def _reset_sim(self, seed: int) -> None:
        # every random draw of a reset (object placement, joint noise) comes from env.rng, a Generator
        # the placement sampler holds too: reseed it in place
        self._rs.rng.bit_generator.state = np.random.default_rng(seed).bit_generator.state
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self._obs = self._rs.reset()

    def _step_sim(self, action: np.ndarray):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, reward, _, _ = self._rs.step(np.clip(action, -1.0, 1.0))
        # mj_step leaves positions one physics substep behind the state it ends in; bring them up to it
        # (no dynamics, so the trajectory is robosuite's own) so that what is observed and rendered is
        # the stored simulator state, which re-renders exactly
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)
        self._obs = self._rs._get_observations(force_update=True)
        return float(reward), bool(self._rs._check_success()), {}

    def _proprio(self) -> np.ndarray:
        return np.concatenate([self._obs[k] for k in PROPRIO_KEYS]).astype(np.float32)

    def _scene_parts(self) -> SceneParts:
        """The table (top and legs), the floor, the room's six walls and robosuite's light; distractors stand in
        the two table corners on the camera's side, outside every task's placement range (Lift: 3 cm, Stack:
        8 cm around the centre; table top at z = 0.8)."""
        m = self.model
        walls = [m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.startswith("wall_")]
        if self.task == "PickPlaceCan":  # two bins and no table; no distractors (no free surface beside the bins)
            return SceneParts(table=geoms_of(m, bodies=["bin1", "bin2"]), floor=geoms_of(m, names=["floor"]),
                              walls=geoms_of(m, names=walls))  # fmt: skip
        return SceneParts(
            table=geoms_of(m, bodies=["table"]), floor=geoms_of(m, names=["floor"]), walls=geoms_of(m, names=walls),
            free_areas=((0.18, 0.34, 0.18, 0.34, 0.8), (0.18, 0.34, -0.34, -0.18, 0.8)),
        )  # fmt: skip

    def _privileged(self) -> np.ndarray:
        return np.concatenate([self._obs[k] for k in PROPRIO_KEYS] + [self._obs["object-state"]]).astype(np.float64)

    # ------------------------------------------------------------------ pickling
    def _init_kwargs(self) -> dict[str, Any]:
        variant = {} if self.env_id is None else {"env_id": self.env_id}
        if self.placement_range is not None:
            variant["placement_range"] = self.placement_range
        return {"task": self.task, **variant, **super()._init_kwargs()}

    def _stateful(self) -> dict[str, Any]:
        """The Python objects whose attributes carry over from one step to the next: the controllers (goals,
        references) and the grippers (a Panda gripper ramps its command at a set speed)."""
        out = {}
        for i, robot in enumerate(self._rs.robots):
            out.update({f"robot{i}.controller.{k}": c for k, c in robot.composite_controller.part_controllers.items()})
            out.update({f"robot{i}.gripper.{k}": g for k, g in robot.gripper.items()})
        return out

    def _backend_state(self) -> dict[str, Any]:
        plain = (np.ndarray, np.generic, float, int, bool, str, type(None))
        attrs = {name: {k: copy.deepcopy(v) for k, v in vars(obj).items() if isinstance(v, plain)}
                 for name, obj in self._stateful().items()}  # fmt: skip
        return {"obs": self._obs, "rng": self._rs.rng.bit_generator.state, "timestep": self._rs.timestep,
                "cur_time": self._rs.cur_time, "attrs": attrs}  # fmt: skip

    def _restore_backend_state(self, state: dict[str, Any]) -> None:
        self._obs = state["obs"]
        self._rs.rng.bit_generator.state = state["rng"]
        self._rs.timestep, self._rs.cur_time = state["timestep"], state["cur_time"]
        objects = self._stateful()
        for name, attrs in state["attrs"].items():
            vars(objects[name]).update(copy.deepcopy(attrs))

"""The smallest backend: a point "finger" on a table that must reach a goal disc, one camera.

It exists to show (and test, tests/test_env_contract.py) that a backend needs the env contract and
nothing else: nothing in mvbench names it. Importing this module registers ``Toy-Reach-v0``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from mvbench.envs.contract import MultiViewEnv
from mvbench.envs.registry import register_task
from mvbench.envs.spec import TaskSpec
from mvbench.sim._mujoco import mujoco
from mvbench.sim.cameras import OrbitView
from mvbench.sim.scenes import SceneParts, geoms_of

XML = """
<mujoco model="toy-reach">
  <option timestep="0.01"/>
  <visual><global offwidth="256" offheight="256"/></visual>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" castshadow="false"/>
    <geom name="table" type="box" size="0.5 0.5 0.02" pos="0 0 -0.02" rgba="0.6 0.5 0.4 1"/>
    <body name="goal" pos="0.2 0.2 0.001">
      <geom name="goal" type="cylinder" size="0.06 0.001" rgba="0.1 0.3 0.9 1" contype="0" conaffinity="0"/>
    </body>
    <body name="finger" pos="0 0 0.04">
      <joint name="x" type="slide" axis="1 0 0" damping="4" range="-0.45 0.45"/>
      <joint name="y" type="slide" axis="0 1 0" damping="4" range="-0.45 0.45"/>
      <geom name="finger" type="sphere" size="0.04" rgba="0.9 0.1 0.1 1" mass="0.2" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="2" ctrlrange="-1 1"/>
    <motor joint="y" gear="2" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""

VIEWS = {"cam": OrbitView("cam", lookat=(0.0, 0.0, 0.0), azimuth=90.0, elevation=-60.0, distance=1.4, fovy=45.0)}
SPEC = TaskSpec(env_id="Toy-Reach-v0", backend="toy", instruction="move the red ball onto the blue disc",
                views=VIEWS, entry_point="toy_backend:ToyReachEnv", expert="toy_backend:expert",
                privileged_dim=4, max_episode_steps=60, task="reach")  # fmt: skip


class ToyReachEnv(MultiViewEnv):
    """A ball on a table, driven by two motors, must stop on a disc drawn at a random place per seed."""

    STATE_DIM = 2
    SIM_MODEL_FIELDS = ("body_pos",)  # the goal disc moves at reset

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(SPEC, **kwargs)

    def _make_sim(self):
        model = mujoco.MjModel.from_xml_string(XML)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        return model, mujoco.MjData(model)

    def _reset_sim(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        mujoco.mj_resetData(self.model, self.data)
        self.model.body("goal").pos[:2] = rng.uniform(-0.3, 0.3, size=2)
        self.data.qpos[:] = rng.uniform(-0.3, 0.3, size=2)
        mujoco.mj_forward(self.model, self.data)

    def _step_sim(self, action: np.ndarray):
        self.data.ctrl[:] = np.clip(action, -1.0, 1.0)
        mujoco.mj_step(self.model, self.data, nstep=5)
        # mj_step leaves positions one substep behind the state it ends in: bring them up to it (no dynamics),
        # so that what is rendered is the stored simulator state, which a dataset re-renders exactly
        mujoco.mj_kinematics(self.model, self.data)
        s = self._privileged()
        dist = float(np.linalg.norm(s[:2] - s[2:]))
        return -dist, dist < 0.04, {"distance": dist}

    def _scene_parts(self) -> SceneParts:
        """What ``scene="randomised"`` varies: the table's colour and the one light (there is no floor or wall);
        distractors stand in the table's four corners, beyond where the finger starts and the goal lies (0.36 m)."""
        corners = tuple((x, x + 0.1, y, y + 0.1, 0.0) for x in (-0.46, 0.36) for y in (-0.46, 0.36))
        return SceneParts(table=geoms_of(self.model, names=["table"]), free_areas=corners)

    def _proprio(self) -> np.ndarray:
        return self.data.qpos[:2].astype(np.float32)

    def _privileged(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[:2], self.model.body("goal").pos[:2]])


def expert(env):
    """A PD controller on the privileged state: push towards the goal, brake on the way in."""

    def act(obs, info) -> np.ndarray:
        s = info["privileged_state"]
        return np.clip(10.0 * (s[2:] - s[:2]) - 1.0 * env.data.qvel[:2], -1.0, 1.0).astype(np.float32)

    return act


register_task(SPEC)

"""Scripted experts for the robosuite tasks: grasp planners on the privileged state, through the OSC controller.

An expert reads ``info["privileged_state"]`` (end-effector pose, fingers, and robosuite's ``object-state``),
never pixels, and is made for one episode. Lift's (:class:`LiftExpert`) is Markovian: its action is a
function of the current state alone (held: lift; at the cube: close; above it: down, open; else: over
it, open). Stack's (:class:`GraspExpert`) keeps the phase of its grasp: move above the cube with the
gripper open and turned to the cube's yaw, descend, close, lift, carry the cube over the other one,
lower it until it nearly touches, open and back away. Positions are P-controlled through the
controller's displacement actions (1 = 5 cm), orientation through its axis-angle ones (1 = 0.5 rad).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

POS_SCALE, ROT_SCALE = 0.05, 0.5  # OSC_POSE: metres and radians per unit action
HALF_A, HALF_B = 0.02, 0.025  # Stack's cube half-sizes (cubeA on cubeB)


def _wrap(angle: float, period: float) -> float:
    return (angle + period / 2) % period - period / 2


class GraspExpert:
    """``expert(obs, info) -> action`` for MultiView-Lift-v0 (``stack=False``) and MultiView-Stack-v0."""

    def __init__(self, stack: bool):
        self.stack = stack
        self.phase, self.t = 0, 0
        self.down: np.ndarray | None = None  # the gripper's orientation at reset (pointing down)
        self.yaw = 0.0
        self.lift_to: np.ndarray | None = None

    def _act(self, eef: np.ndarray, eef_rot: np.ndarray, target: np.ndarray, grip: float) -> np.ndarray:
        goal = Rotation.from_rotvec([0.0, 0.0, self.yaw]).as_matrix() @ self.down
        turn = Rotation.from_matrix(goal @ eef_rot.T).as_rotvec()
        action = np.concatenate([(target - eef) / POS_SCALE, turn / ROT_SCALE, [grip]])
        return np.clip(action, -1.0, 1.0).astype(np.float32)

    def _next(self) -> None:
        self.phase, self.t = self.phase + 1, 0

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        s = np.asarray(info["privileged_state"], dtype=np.float64)
        eef, eef_rot = s[0:3], Rotation.from_quat(s[3:7]).as_matrix()
        cube, cube_quat = s[9:12], s[12:16]
        if self.down is None:
            self.down = eef_rot
            grip_yaw = np.arctan2(eef_rot[1, 0], eef_rot[0, 0])
            cube_yaw = Rotation.from_quat(cube_quat).as_euler("xyz")[2]
            self.yaw = _wrap(cube_yaw - grip_yaw, np.pi / 2)  # a cube looks the same every 90 degrees
        self.t += 1
        if self.phase == 0:  # above the cube, open
            target = cube + [0.0, 0.0, 0.08]
            if np.linalg.norm((target - eef)[:2]) < 0.01 and abs(target[2] - eef[2]) < 0.02 and self.t > 5:
                self._next()
            return self._act(eef, eef_rot, target, -1.0)
        if self.phase == 1:  # down onto it
            target = cube + [0.0, 0.0, -0.005]
            if np.linalg.norm(target - eef) < 0.01 or self.t > 40:
                self._next()
            return self._act(eef, eef_rot, target, -1.0)
        if self.phase == 2:  # close
            if self.t > 10:
                self._next()
            return self._act(eef, eef_rot, cube, 1.0)
        if self.phase == 3:  # lift
            if self.lift_to is None:
                self.lift_to = eef + [0.0, 0.0, 0.15]
            if self.stack and eef[2] > self.lift_to[2] - 0.02:
                self._next()
            return self._act(eef, eef_rot, self.lift_to, 1.0)
        other = s[16:19]  # Stack: cubeB's position
        if self.phase == 4:  # carry over the other cube
            target = np.array([other[0], other[1], self.lift_to[2]])
            if np.linalg.norm((target - eef)[:2]) < 0.008 and self.t > 5:
                self._next()
            return self._act(eef, eef_rot, target, 1.0)
        if self.phase == 5:  # lower until the held cube is 1 cm above the other's top
            target = np.array([other[0], other[1], other[2] + HALF_B + HALF_A + 0.01 + (eef[2] - cube[2])])
            if abs(target[2] - eef[2]) < 0.008 or self.t > 60:
                self._next()
            return self._act(eef, eef_rot, target, 1.0)
        if self.phase == 6:  # open
            if self.t > 10:
                self._next()
            return self._act(eef, eef_rot, eef, -1.0)
        return self._act(eef, eef_rot, eef + [0.0, 0.0, 0.05], -1.0)  # back away


#: the gripper pointing straight down, fingers opening along world y (the Panda hand's frame: z from the
#: wrist to the fingertips, x away from the robot)
DOWN = np.diag([1.0, -1.0, -1.0])
HELD_GAP = 0.046  # finger opening (metres) below which fingers at the cube hold it (the cube is 4-4.4 cm)
LIFT_Z = 1.0  # where Lift carries the cube's grip point (the table top is at 0.8 m)


class LiftExpert(GraspExpert):
    """``expert(obs, info) -> action`` for MultiView-Lift-v0, Markovian: the action is a function of the
    current privileged state alone (no phase kept between steps), so a policy cloned from it has nothing
    hidden to guess. Held (fingers closed at the cube): lift; at the cube: close; above it: down, open;
    else: 8 cm over it, open; always turned to the cube's yaw (modulo 90 degrees) about straight down."""

    def __init__(self) -> None:
        super().__init__(stack=False)
        self.down = DOWN

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        s = np.asarray(info["privileged_state"], dtype=np.float64)
        eef, eef_rot, fingers = s[0:3], Rotation.from_quat(s[3:7]).as_matrix(), s[7] - s[8]
        cube = s[9:12]
        self.yaw = _wrap(Rotation.from_quat(s[12:16]).as_euler("xyz")[2], np.pi / 2)
        off_xy, off_z = np.linalg.norm((cube - eef)[:2]), abs(cube[2] - eef[2])
        if off_xy < 0.012 and off_z < 0.012 and fingers < HELD_GAP:
            return self._act(eef, eef_rot, np.array([cube[0], cube[1], LIFT_Z]), 1.0)
        if off_xy < 0.012 and off_z < 0.01:
            return self._act(eef, eef_rot, cube, 1.0)
        if off_xy < 0.01:
            return self._act(eef, eef_rot, cube + [0.0, 0.0, -0.005], -1.0)
        return self._act(eef, eef_rot, cube + [0.0, 0.0, 0.08], -1.0)


CAN_CARRY_Z = 1.05  # how high PickPlaceCan's expert carries the can's centre over the bins' walls (floor z 0.8)
CAN_RELEASE_Z = 0.90  # where it lets go: the can's centre 10 cm above the target bin's floor


class CanExpert(GraspExpert):
    """``expert(obs, info) -> action`` for MultiView-PickPlaceCan-v0: over the can, open; down to its centre;
    close; lift it above the bins' walls; carry it over its target (``target``, the centre of the can's quarter of
    the goal bin); lower it; open; rise clear of it (robosuite counts the can placed only once the hand has left
    it). A can looks the same at every yaw, so the hand stays as it started, pointing down."""

    def __init__(self, target: np.ndarray):
        super().__init__(stack=False)
        self.target = np.asarray(target, dtype=np.float64)

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        s = np.asarray(info["privileged_state"], dtype=np.float64)
        eef, eef_rot = s[0:3], Rotation.from_quat(s[3:7]).as_matrix()
        can = s[16:19]
        if self.down is None:
            self.down = eef_rot
        self.t += 1
        over = np.array([self.target[0], self.target[1], CAN_CARRY_Z])
        steps = [
            (lambda: can + [0.0, 0.0, 0.10], -1.0, lambda e: np.linalg.norm((can - e)[:2]) < 0.01 and self.t > 5),
            (lambda: can + [0.0, 0.0, 0.0], -1.0, lambda e: abs(can[2] - e[2]) < 0.01 or self.t > 40),
            (lambda: can, 1.0, lambda e: self.t > 10),
            (lambda: np.array([eef[0], eef[1], CAN_CARRY_Z]), 1.0, lambda e: e[2] > CAN_CARRY_Z - 0.02 or self.t > 60),
            (lambda: over, 1.0, lambda e: np.linalg.norm((over - e)[:2]) < 0.01 or self.t > 80),
            (lambda: over - [0.0, 0.0, CAN_CARRY_Z - CAN_RELEASE_Z], 1.0, lambda e: e[2] < CAN_RELEASE_Z + 0.01 or self.t > 40),
            (lambda: eef, -1.0, lambda e: self.t > 10),
        ]  # fmt: skip
        if self.phase < len(steps):
            target, grip, done = steps[self.phase]
            action = self._act(eef, eef_rot, target(), grip)
            if done(eef):
                self._next()
            return action
        return self._act(eef, eef_rot, eef + [0.0, 0.0, 0.05], -1.0)  # rise clear of the can


def expert_for_env(env) -> GraspExpert:
    """The expert of an unwrapped MultiView robosuite env, for its current episode (the spec's ``expert``)."""
    if env.task == "PickPlaceCan":
        rs = env._rs
        return CanExpert(rs.target_bin_placements[rs.object_id])
    return GraspExpert(stack=True) if env.task == "Stack" else LiftExpert()

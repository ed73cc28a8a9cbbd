"""Scripted experts for the Fetch tasks: P-controllers on the privileged state, through the mocap action.

An expert reads ``info["privileged_state"]`` (gymnasium-robotics' 25-d observation, then the goal), never
pixels, and is made for one episode (it keeps the phase of its plan). Actions move the grip point by
up to 5 cm per step; the gripper opens at +1 and closes at -1.

* PickAndPlace: above the block with the gripper open, down onto it, close, carry it to the goal
  (in the air or on the table); if the block slips out, start again.
* Push (gripper held closed by the task): go behind the block on the line from the goal through it,
  lifting over it when on the wrong side, lower to the block's height and push along the line, steering
  back onto it; re-approach when the block drifts off the line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

GAIN = 10.0  # action per metre of error (1 = 5 cm per step, so 10 closes half the error each step)


def _move(grip: np.ndarray, target: np.ndarray, gain: float = GAIN) -> np.ndarray:
    return np.clip((target - grip) * gain, -1.0, 1.0)


def _parse(info: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = np.asarray(info["privileged_state"], dtype=np.float64)
    return s[0:3], s[3:6], s[25:28]  # grip point, block, goal


class PickAndPlaceExpert:
    """``expert(obs, info) -> action`` for MultiView-FetchPickAndPlace-v0."""

    def __init__(self) -> None:
        self.phase, self.closing = 0, 0

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        grip, block, goal = _parse(info)
        off_xy = np.linalg.norm(block[:2] - grip[:2])
        action = np.zeros(4)
        if self.phase == 0:  # above the block, open
            target = block + [0.0, 0.0, 0.06]
            action[:3], action[3] = _move(grip, target), 1.0
            if off_xy < 0.01 and abs(grip[2] - target[2]) < 0.02:
                self.phase = 1
        if self.phase == 1:  # down onto it
            action[:3], action[3] = _move(grip, block), 1.0
            if off_xy > 0.02:
                self.phase = 0
            elif abs(grip[2] - block[2]) < 0.01:
                self.phase = 2
        if self.phase == 2:  # close for three steps
            action[:3], action[3] = _move(grip, block), -1.0
            self.closing += 1
            if self.closing >= 3:
                self.phase = 3
        if self.phase == 3:  # carry: put the grip point where it is when the block is at the goal
            action[:3], action[3] = _move(grip, goal + (grip - block)), -1.0
            if np.linalg.norm(block - grip) > 0.04:  # it slipped out
                self.phase, self.closing = 0, 0
        return action.astype(np.float32)


class PushExpert:
    """``expert(obs, info) -> action`` for MultiView-FetchPush-v0."""

    BEHIND = 0.055  # grip point to block centre, behind the block, while pushing (metres)

    def __init__(self) -> None:
        self.pushing = False

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        grip, block, goal = _parse(info)
        to_goal = goal[:2] - block[:2]
        dist = np.linalg.norm(to_goal)
        action = np.zeros(4, dtype=np.float32)
        if dist < 0.015:
            return action
        u = to_goal / dist
        rel = grip[:2] - block[:2]
        along = rel @ u  # < 0: behind the block
        lateral = np.linalg.norm(rel - along * u)
        behind = block[:2] - u * self.BEHIND
        low = block[2] - 0.005
        if not self.pushing:  # up, over, down behind the block
            if np.linalg.norm(grip[:2] - behind) > 0.015:
                z = block[2] + 0.07 if (along > -0.04 or lateral > 0.03) else grip[2]
                if grip[2] < z - 0.02:
                    target = np.array([grip[0], grip[1], z])  # lift first
                else:
                    target = np.array([behind[0], behind[1], z])
            else:
                target = np.array([behind[0], behind[1], low])
                self.pushing = abs(grip[2] - low) < 0.01
            action[:3] = _move(grip, target)
        if self.pushing:  # aim the grip point where it is when the block is at the goal, steering onto the line
            aim = goal[:2] - u * (self.BEHIND - 0.01)
            steer = behind - grip[:2]
            steer -= (steer @ u) * u
            action[:3] = _move(grip, np.array([*(aim + 2.0 * steer), low]), gain=6.0)
            if lateral > 0.025 or along > -0.02:
                self.pushing = False
        return action


def expert_for_env(env) -> PickAndPlaceExpert | PushExpert:
    """The expert of an unwrapped MultiView Fetch env, for its current episode (the spec's ``expert``)."""
    return PushExpert() if env.task == "Push" else PickAndPlaceExpert()

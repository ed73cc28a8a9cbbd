"""Scripted experts for the Fetch tasks: P-controllers on the privileged state, through the mocap action.

An expert reads ``info["privileged_state"]`` (gymnasium-robotics' observation, then the goal), never
pixels. Each is Markovian: its action is a function of the current state alone, with no phase kept
from step to step, so that a policy cloned from it has nothing hidden to guess. Actions move the grip
point by up to 5 cm per step; the gripper opens at +1 and closes at -1.

* PickAndPlace: held (the block between closed fingers): carry it to the goal (in the air or on the
  table); at it: close; above it: down, open; else: over it, open.
* Push (gripper held closed by the task): on the line from the goal through the block, behind it, at
  its height: push along the line, steering back onto it; else go behind it, lifting over it when on
  the wrong side, and down.
* Reach: straight to the goal.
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
    """``expert(obs, info) -> action`` for MultiView-FetchPickAndPlace-v0.

    Markovian: the action is a function of the current privileged state alone (what the block is doing
    relative to the fingers says which step of the plan it is), so a policy cloned from it has no hidden
    phase to guess.
    """

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        grip, block, goal = _parse(info)
        fingers = float(np.sum(np.asarray(info["privileged_state"])[9:11]))  # finger opening, metres
        off_xy, off_z = np.linalg.norm(block[:2] - grip[:2]), abs(block[2] - grip[2])
        action = np.zeros(4)
        if off_xy < 0.02 and off_z < 0.02 and fingers < 0.06:  # held: carry it to the goal
            action[:3], action[3] = _move(grip, goal + (grip - block)), -1.0
        elif off_xy < 0.02 and off_z < 0.01:  # at it: close
            action[:3], action[3] = _move(grip, block), -1.0
        elif off_xy < 0.01:  # above it: down, open
            action[:3], action[3] = _move(grip, block), 1.0
        else:  # over it, 6 cm up, open
            action[:3], action[3] = _move(grip, block + [0.0, 0.0, 0.06]), 1.0
        return action.astype(np.float32)


class PushExpert:
    """``expert(obs, info) -> action`` for MultiView-FetchPush-v0 (Markovian, as PickAndPlace's)."""

    BEHIND = 0.055  # grip point to block centre, behind the block, while pushing (metres)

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
        if lateral < 0.025 and along < -0.02 and abs(grip[2] - low) < 0.015:
            # pushing: aim the grip point where it is when the block is at the goal, steering onto the line
            aim = goal[:2] - u * (self.BEHIND - 0.01)
            steer = behind - grip[:2]
            steer -= (steer @ u) * u
            action[:3] = _move(grip, np.array([*(aim + 2.0 * steer), low]), gain=6.0)
        elif np.linalg.norm(grip[:2] - behind) > 0.015:  # up, over, down behind the block
            z = block[2] + 0.07 if (along > -0.04 or lateral > 0.03) else grip[2]
            if grip[2] < z - 0.02:
                action[:3] = _move(grip, np.array([grip[0], grip[1], z]))  # lift first
            else:
                action[:3] = _move(grip, np.array([behind[0], behind[1], z]))
        else:
            action[:3] = _move(grip, np.array([behind[0], behind[1], low]))
        return action


class ReachExpert:
    """``expert(obs, info) -> action`` for MultiView-FetchReach-v0: straight to the goal, slowing down
    over its last 25 cm (a gentler gain than the others', so that an episode is several steps long)."""

    GAIN = 4.0

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        s = np.asarray(info["privileged_state"], dtype=np.float64)
        return np.concatenate([_move(s[0:3], s[10:13], self.GAIN), [0.0]]).astype(np.float32)


EXPERTS = {"PickAndPlace": PickAndPlaceExpert, "Push": PushExpert, "Reach": ReachExpert}


def expert_for_env(env) -> PickAndPlaceExpert | PushExpert | ReachExpert:
    """The expert of an unwrapped MultiView Fetch env, for its current episode (the spec's ``expert``)."""
    return EXPERTS[env.task]()

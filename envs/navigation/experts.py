"""The scripted expert of the navigation env: a reactive planner that reads the privileged state alone.

Each step it scores :data:`HEADINGS` candidate headings in the robot's frame by how well they point at the
goal, how little they turn, and how far the robot's disc could drive along them before touching an
obstacle point (:func:`clearance`): the boxes as the 16-ray range scan sees them, and the people where
they are now and where they will be in 0.5 s and 1 s if they keep their velocity. The heading it steers
to is the circular mean of the candidates under a softmax of their scores (:data:`TEMPERATURE`); it
drives slower the less room there is along it, and stops turning in place once it faces it.

It is a smooth function of ``info["privileged_state"]`` (Markovian, no global path, no memory): the
input the ``state`` oracle's policy gets. An earlier expert (a dynamic-window planner on the global
path, with a progress index and a back-off phase; in git history up to b9c51af) reached the goal as
often but could not be cloned: a policy trained on its demos collided in 60-86% of episodes even from
the full state (docs/experts.md, "Why BC failed on the first expert").
"""

from __future__ import annotations

import math

import numpy as np

from mvbench.envs.navigation.tasks import OBSERVED_PEOPLE, SCAN_RANGE, SCAN_RAYS

HEADINGS = np.linspace(-np.pi, np.pi, 72, endpoint=False)
"""Candidate headings in the robot's frame (every 5 degrees; 0 = straight ahead)."""
_UNIT = np.stack([np.cos(HEADINGS), np.sin(HEADINGS)], axis=1)
_RAYS = 2 * np.pi * np.arange(SCAN_RAYS) / SCAN_RAYS
_RAY_UNIT = np.stack([np.cos(_RAYS), np.sin(_RAYS)], axis=1)

REACH = 2.0
"""Metres of free driving beyond which a heading counts as fully clear."""
BOX_POINT_RADIUS = 0.12
"""Each scan hit is treated as a disc of this radius (fills the gaps between rays near the robot)."""
PERSON_MARGIN = 0.25
"""Metres added to a person's radius: the expert keeps the robot's disc this far from people's."""
PREDICT = (0.0, 0.5, 1.0)
"""Seconds ahead at which people (constant velocity) block headings."""
TEMPERATURE = 1.5
"""Softmax temperature over heading scores: higher is smoother (easier to clone), lower is greedier."""
W_GOAL, W_STRAIGHT, W_CLEAR, W_BLOCKED = 2.0, 0.6, 3.0, 4.0
"""Score weights: cos(angle to the goal), cos(turn), clearance / REACH, and a penalty below 0.3 m of room."""
TURN_GAIN = 1.2
"""omega (action units) per radian of heading error."""
SLOW_DISTANCE = 0.8
"""Metres of room over which the speed ramps from 0 (0.1 m of room) to full."""


def clearance(points: np.ndarray, radii: np.ndarray, robot_radius: float) -> np.ndarray:
    """(len(HEADINGS),) metres the robot's disc (at the origin) can drive along each heading before it touches
    one of the discs at ``points`` (P, 2) in the robot's frame with ``radii`` (P,), capped at REACH."""
    if not len(points):
        return np.full(len(HEADINGS), REACH)
    ahead = _UNIT @ points.T  # (H, P) how far along each heading each point is
    side = np.abs(_UNIT[:, :1] * points[None, :, 1] - _UNIT[:, 1:] * points[None, :, 0])
    reach = radii[None] + robot_radius
    in_path = (side < reach) & (ahead > -0.1)
    free = ahead - np.sqrt(np.clip(reach**2 - side**2, 0.0, None))
    return np.clip(np.where(in_path, free, REACH), 0.0, REACH).min(axis=1)


def expert_action(privileged: np.ndarray, robot_radius: float, person_radius: float) -> np.ndarray:
    """The (v, omega) action in [-1, 1] for one privileged state (95,) of the navigation env."""
    s = np.asarray(privileged, dtype=float)
    pose, goal = s[:3], s[5:7]
    to_goal = goal - pose[:2]
    distance = float(np.hypot(*to_goal))
    bearing = math.remainder(math.atan2(to_goal[1], to_goal[0]) - pose[2], 2 * math.pi)
    scan = s[-SCAN_RAYS:]
    hit = scan < SCAN_RANGE - 1e-6
    boxes = (scan[hit] + robot_radius)[:, None] * _RAY_UNIT[hit]
    room = clearance(boxes, np.full(len(boxes), BOX_POINT_RADIUS), robot_radius)
    present = s[7 : 7 + 5 * OBSERVED_PEOPLE].reshape(OBSERVED_PEOPLE, 5)[:, 4] > 0
    mine = s[7 + 5 * OBSERVED_PEOPLE : 7 + 9 * OBSERVED_PEOPLE].reshape(OBSERVED_PEOPLE, 4)[present]
    if len(mine):
        people = np.concatenate([mine[:, :2] + t * mine[:, 2:] for t in PREDICT])
        room = np.minimum(room, clearance(people, np.full(len(people), person_radius + PERSON_MARGIN), robot_radius))
    score = (W_GOAL * np.cos(HEADINGS - bearing) + W_STRAIGHT * np.cos(HEADINGS)
             + W_CLEAR * np.minimum(room, min(distance, REACH)) / REACH - W_BLOCKED * (room < 0.3))  # fmt: skip
    weight = np.exp((score - score.max()) / TEMPERATURE)
    heading = math.atan2(weight @ np.sin(HEADINGS), weight @ np.cos(HEADINGS))
    room_ahead = float(np.interp(heading, HEADINGS, room, period=2 * np.pi))
    v = max(math.cos(heading), 0.0) ** 2 * min(1.0, max(room_ahead - 0.1, 0.0) / SLOW_DISTANCE)
    v = min(v, 0.3 + distance)  # slow down on the last metre
    return np.array([np.clip(v, 0.0, 1.0), np.clip(TURN_GAIN * heading, -1.0, 1.0)], dtype=np.float32)


class SocialNavExpert:
    """``expert(obs, info) -> action`` for one episode of a :class:`~mvbench.envs.navigation.env.MultiViewSocialNavEnv`."""

    def __init__(self, env) -> None:
        self.robot_radius, self.person_radius = float(env.robot_radius), float(env.person_radius)

    def __call__(self, obs, info) -> np.ndarray:
        return expert_action(info["privileged_state"], self.robot_radius, self.person_radius)


def expert_for_env(env) -> SocialNavExpert:
    """The expert for the episode ``env`` (unwrapped) has just been reset to."""
    return SocialNavExpert(env)

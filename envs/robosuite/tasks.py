"""The robosuite task table: which robosuite task each MultiView id wraps, its language, views and horizon.

The robot is always a Panda with robosuite's default operational-space controller (``BASIC``: OSC_POSE
arm + gripper). Adding a task is one row of :data:`ROWS` plus an expert in :mod:`mvbench.envs.robosuite.experts`.
"""

from __future__ import annotations

import dataclasses

from mvbench.envs.spec import TaskSpec
from mvbench.sim.cameras import MountView, OrbitView, View

BACKEND = "robosuite"

#: Nominal views of the table tasks (Lift, Stack and their variants). The table top is centred on the world origin at
#: z = 0.8 (robosuite's ``table_offset``); the robot's base is at x = -0.56 and it reaches along +x.
#: Azimuth 180 puts the camera across the table, facing the robot.
_LOOKAT = (-0.05, 0.0, 0.9)
ROBOSUITE_VIEWS: dict[str, View] = {
    "front": OrbitView("front", lookat=_LOOKAT, azimuth=180.0, elevation=-25.0, distance=1.05, fovy=45.0),
    "left": OrbitView("left", lookat=_LOOKAT, azimuth=120.0, elevation=-25.0, distance=1.05, fovy=45.0),
    "right": OrbitView("right", lookat=_LOOKAT, azimuth=-120.0, elevation=-25.0, distance=1.05, fovy=45.0),
    "top": OrbitView("top", lookat=(0.0, 0.0, 0.8), azimuth=180.0, elevation=-85.0, distance=1.4, fovy=45.0),
    # Behind and above the hand, looking down past both fingers. The Panda hand's frame: z points from
    # the wrist to the fingertips, the fingers open along y, x points away from the robot at reset.
    "wrist": MountView(
        "wrist",
        body="robot0_right_hand",
        offset=(-0.10, 0.0, 0.0),
        forward=(0.55, 0.0, 1.0),
        up=(1.0, 0.0, 0.0),
        fovy=75.0,
    ),  # fmt: skip
}

#: PickPlaceCan has no table but two bins, side by side across the robot's reach: the can starts in the bin at
#: y = -0.25 and goes to one quarter of the bin at y = +0.28 (both at x = 0.1, floor z = 0.8). The orbit views
#: look at the middle of the two from further back, so that both bins are in every one of them.
_BINS = (0.1, 0.0, 0.85)
PICK_PLACE_VIEWS: dict[str, View] = {
    "front": OrbitView("front", lookat=_BINS, azimuth=180.0, elevation=-35.0, distance=1.45, fovy=45.0),
    "left": OrbitView("left", lookat=_BINS, azimuth=120.0, elevation=-35.0, distance=1.45, fovy=45.0),
    "right": OrbitView("right", lookat=_BINS, azimuth=-120.0, elevation=-35.0, distance=1.45, fovy=45.0),
    "top": OrbitView("top", lookat=(0.1, 0.0, 0.8), azimuth=180.0, elevation=-85.0, distance=1.7, fovy=45.0),
    "wrist": ROBOSUITE_VIEWS["wrist"],
}

#: (id, robosuite task, instruction, privileged_dim: eef pos 3 + eef quat 4 + finger qpos 2 + object-state, views)
ROWS = [
    ("MultiView-Lift-v0", "Lift", "lift the red cube off the table", 9 + 10, ROBOSUITE_VIEWS),
    ("MultiView-Stack-v0", "Stack", "stack the red cube on the green cube", 9 + 23, ROBOSUITE_VIEWS),
    # object-state: the can's position and quaternion relative to the hand (3 + 4), then in the world (3 + 4)
    ("MultiView-PickPlaceCan-v0", "PickPlaceCan", "pick up the can and put it in its bin", 9 + 14, PICK_PLACE_VIEWS),
]

TASKS: dict[str, TaskSpec] = {
    env_id: TaskSpec(
        env_id=env_id,
        backend=BACKEND,
        instruction=instruction,
        views=views,
        entry_point="mvbench.envs.robosuite.env:MultiViewRobosuiteEnv",
        kwargs={"task": task},
        expert="mvbench.envs.robosuite.experts:expert_for_env",
        privileged_dim=dim,
        max_episode_steps=200,
        task=task,
        bench_baseline="mvbench.envs.robosuite.bench:RobosuiteBaseline",
    )  # fmt: skip
    for env_id, task, instruction, dim, views in ROWS
}
BY_TASK: dict[str, TaskSpec] = {spec.task: spec for spec in TASKS.values()}

#: Wider-layout variants (issue "Leaderboard v2"): robosuite places Lift's cube within 3 cm of the table's centre,
#: so a policy that sees no image lifts it in 35-45% of the episodes by replaying the demos open loop
#: (leaderboard/tasks.md); this id places it within 12 cm (robosuite's own placement sampler, its ranges
#: replaced). (id, base id, x and y range in metres around the table's centre.)
WIDE_ROWS = [("MultiView-LiftWide-v0", "MultiView-Lift-v0", (-0.12, 0.12))]
for _id, _base, _range in WIDE_ROWS:
    _spec = TASKS[_base]
    TASKS[_id] = dataclasses.replace(_spec, env_id=_id, kwargs={**_spec.kwargs, "env_id": _id, "placement_range": _range})

"""The Fetch task table: which gymnasium-robotics Fetch task each MultiView id wraps, its language, views and horizon.

Adding a task is one row of :data:`ROWS` (and a class in :data:`mvbench.envs.fetch.env.FETCH_CLASSES`) plus
an expert in :mod:`mvbench.envs.fetch.experts`.
"""

from __future__ import annotations

from mvbench.envs.spec import TaskSpec
from mvbench.sim.cameras import MountView, OrbitView, View

BACKEND = "fetch"

#: Nominal views shared by the Fetch tasks. The table top (0.5 x 0.7 m) is centred at (1.3, 0.75) at
#: z = 0.4; the robot stands at x ~ 0.3 and reaches along +x. Azimuth 180 puts the camera across the
#: table, facing the robot. The look-at is above the table so that goals in the air (up to 0.45 m
#: above it for PickAndPlace) stay in view.
_LOOKAT = (1.3, 0.75, 0.58)
FETCH_VIEWS: dict[str, View] = {
    "front": OrbitView("front", lookat=_LOOKAT, azimuth=180.0, elevation=-30.0, distance=1.0, fovy=45.0),
    "left": OrbitView("left", lookat=_LOOKAT, azimuth=120.0, elevation=-30.0, distance=1.0, fovy=45.0),
    "right": OrbitView("right", lookat=_LOOKAT, azimuth=-120.0, elevation=-30.0, distance=1.0, fovy=45.0),
    "top": OrbitView("top", lookat=(1.3, 0.75, 0.42), azimuth=180.0, elevation=-85.0, distance=1.1, fovy=45.0),
    # Behind and above the gripper, looking down past both fingers. The gripper link's frame: +x points
    # from the wrist to the fingertips (down: the gripper never turns), the fingers open along y, +z
    # points away from the robot.
    "wrist": MountView(
        "wrist",
        body="robot0:gripper_link",
        offset=(-0.05, 0.0, -0.13),
        forward=(1.0, 0.0, 0.55),
        up=(0.0, 0.0, 1.0),
        fovy=75.0,
    ),  # fmt: skip
}

#: (id, gymnasium-robotics task, instruction, privileged_dim: Fetch's observation (25-d with a block,
#: 10-d without) + the 3-d goal)
ROWS = [
    ("MultiView-FetchPickAndPlace-v0", "PickAndPlace", "pick up the black block and move it to the red target", 28),
    ("MultiView-FetchPush-v0", "Push", "push the black block to the red target", 28),
    ("MultiView-FetchReach-v0", "Reach", "move the gripper to the red target", 13),
]

TASKS: dict[str, TaskSpec] = {
    env_id: TaskSpec(
        env_id=env_id,
        backend=BACKEND,
        instruction=instruction,
        views=FETCH_VIEWS,
        entry_point="mvbench.envs.fetch.env:MultiViewFetchEnv",
        kwargs={"task": task},
        expert="mvbench.envs.fetch.experts:expert_for_env",
        privileged_dim=dim,
        max_episode_steps=50,
        task=task,
        bench_baseline="mvbench.envs.fetch.bench:FetchBaseline",
    )  # fmt: skip
    for env_id, task, instruction, dim in ROWS
}
BY_TASK: dict[str, TaskSpec] = {spec.task: spec for spec in TASKS.values()}

"""The Meta-World task table: which Meta-World v3 task each MultiView id wraps, its language, views and expert.

Adding a task is one row of :data:`ROWS` (the expert is Meta-World's own scripted policy for it).
"""

from __future__ import annotations

import dataclasses

from mvbench.envs.spec import TaskSpec
from mvbench.sim.cameras import MountView, OrbitView, View

BACKEND = "metaworld"

#: Nominal views shared by every Meta-World task (the table's centre is at (0, 0.6, 0); the robot's
#: base is at the origin and it reaches along +y). Azimuths follow MuJoCo's free camera: -90 puts
#: the camera across the table facing the robot.
METAWORLD_VIEWS: dict[str, View] = {
    "front": OrbitView("front", lookat=(0.0, 0.6, 0.15), azimuth=-90.0, elevation=-30.0, distance=1.35, fovy=45.0),
    "left": OrbitView("left", lookat=(0.0, 0.6, 0.15), azimuth=-30.0, elevation=-30.0, distance=1.35, fovy=45.0),
    "right": OrbitView("right", lookat=(0.0, 0.6, 0.15), azimuth=-150.0, elevation=-30.0, distance=1.35, fovy=45.0),
    "top": OrbitView("top", lookat=(0.0, 0.65, 0.0), azimuth=-90.0, elevation=-85.0, distance=1.3, fovy=45.0),
    # Above, behind and to the side of the gripper, looking down at both fingers and what lies
    # between them. Meta-World's hand frame: x points down (towards the fingers), y forward
    # (world +y), z sideways.
    "wrist": MountView(
        "wrist", body="hand", offset=(-0.05, -0.10, 0.08), forward=(0.6092, 0.6092, -0.5077),
        up=(-0.793, 0.468, -0.39), fovy=75.0,
    ),  # fmt: skip
}

#: (id, Meta-World v3 task, instruction, class name in ``metaworld.policies`` of the scripted expert)
ROWS = [
    ("MultiView-PickPlace-v0", "pick-place-v3", "pick up the red puck and place it at the blue goal",
     "SawyerPickPlaceV3Policy"),
    ("MultiView-Reach-v0", "reach-v3", "move the gripper to the red goal", "SawyerReachV3Policy"),
    ("MultiView-Push-v0", "push-v3", "push the red puck to the green goal", "SawyerPushV3Policy"),
    ("MultiView-DrawerOpen-v0", "drawer-open-v3", "pull the drawer open", "SawyerDrawerOpenV3Policy"),
    ("MultiView-ButtonPress-v0", "button-press-v3", "press the button", "SawyerButtonPressV3Policy"),
    ("MultiView-DoorOpen-v0", "door-open-v3", "pull the door open", "SawyerDoorOpenV3Policy"),
]  # fmt: skip

#: Meta-World's full observation: hand, gripper, two objects (position + quaternion), previous frame, goal.
PRIVILEGED_DIM = 39

TASKS: dict[str, TaskSpec] = {
    env_id: TaskSpec(
        env_id=env_id, backend=BACKEND, instruction=instruction, views=METAWORLD_VIEWS,
        entry_point="mvbench.envs.metaworld.env:MultiViewMetaWorldEnv", kwargs={"task": task},
        expert="mvbench.envs.metaworld.experts:expert_for_env", privileged_dim=PRIVILEGED_DIM,
        # Meta-World's own horizon is 500; the scripted experts finish in well under 200
        max_episode_steps=200, task=task, bench_baseline="mvbench.envs.metaworld.bench:MetaWorldBaseline",
    )  # fmt: skip
    for env_id, task, instruction, _ in ROWS
}
BY_METAWORLD_NAME: dict[str, TaskSpec] = {spec.task: spec for spec in TASKS.values()}

#: Wider-layout variants (issue "Leaderboard v2"): Meta-World draws the button and the drawer from a 20 cm strip,
#: so a policy that sees no image replays the demos open loop and presses the button or pulls the drawer in
#: 22-65% of the episodes (leaderboard/tasks.md); these ids draw the object from a wider box (Meta-World's own
#: ``_random_reset_space``, replaced), and are trained from ``right``, which sees the object (from ``front`` it is
#: behind its box). (id, base id, object box low, high). The experts are Meta-World's own, which read the layout.
WIDE_ROWS = [
    ("MultiView-ButtonPressWide-v0", "MultiView-ButtonPress-v0", (-0.25, 0.75, 0.115), (0.25, 0.9, 0.115)),
    ("MultiView-DrawerOpenWide-v0", "MultiView-DrawerOpen-v0", (-0.25, 0.85, 0.0), (0.25, 0.95, 0.0)),
]  # fmt: skip
#: Version 1 of Push: its green goal lies on the table just inside the front retaining wall, and from v0's `front`
#: (30 deg elevation) the wall hides the goal's centre in 14% of the episodes (leaderboard/tasks.md); v1's orbit
#: views look down from 40 deg, which clears it in every episode measured, with the same task and expert.
HIGH_VIEWS: dict[str, View] = {
    name: dataclasses.replace(v, elevation=-40.0) if isinstance(v, OrbitView) and name != "top" else v
    for name, v in METAWORLD_VIEWS.items()
}
TASKS["MultiView-Push-v1"] = dataclasses.replace(
    TASKS["MultiView-Push-v0"], env_id="MultiView-Push-v1", views=HIGH_VIEWS,
    kwargs={**TASKS["MultiView-Push-v0"].kwargs, "env_id": "MultiView-Push-v1"},
)  # fmt: skip
for _id, _base, _low, _high in WIDE_ROWS:
    _spec = TASKS[_base]
    TASKS[_id] = dataclasses.replace(
        _spec, env_id=_id, kwargs={**_spec.kwargs, "env_id": _id, "object_low": _low, "object_high": _high},
        train_views="right", eval_views="right,right@-10,right@-20,right@-30,left",
    )  # fmt: skip
EXPERT_POLICIES: dict[str, str] = {task: policy for _, task, _, policy in ROWS}

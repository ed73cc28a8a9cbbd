"""The task table: which Meta-World task each MultiView id wraps, its language, views and horizon.

Adding a task is one :class:`TaskSpec` row here (plus an expert in :mod:`mvbench.envs.experts`);
registration, tests and docs iterate over :data:`TASKS`.
"""

from __future__ import annotations

from dataclasses import dataclass

from mvbench.cameras import MountView, OrbitView, View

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


@dataclass(frozen=True)
class TaskSpec:
    """One registered MultiView environment."""

    env_id: str
    """Gymnasium id, e.g. ``MultiView-PickPlace-v0``."""
    metaworld_name: str
    """Meta-World v3 task it wraps."""
    instruction: str
    """The task in words (``env.metadata["instruction"]``)."""
    max_episode_steps: int = 200
    """Truncation horizon (Meta-World's own is 500; the scripted experts finish in well under 200)."""
    expert: str = ""
    """Class name in ``metaworld.policies`` of the scripted expert."""


TASKS: dict[str, TaskSpec] = {
    spec.env_id: spec
    for spec in [
        TaskSpec(
            "MultiView-PickPlace-v0",
            "pick-place-v3",
            "pick up the red puck and place it at the blue goal",
            expert="SawyerPickPlaceV3Policy",
        ),
        TaskSpec("MultiView-Reach-v0", "reach-v3", "move the gripper to the red goal", expert="SawyerReachV3Policy"),
        TaskSpec("MultiView-Push-v0", "push-v3", "push the red puck to the green goal", expert="SawyerPushV3Policy"),
        TaskSpec("MultiView-DrawerOpen-v0", "drawer-open-v3", "pull the drawer open", expert="SawyerDrawerOpenV3Policy"),
        TaskSpec("MultiView-ButtonPress-v0", "button-press-v3", "press the button", expert="SawyerButtonPressV3Policy"),
        TaskSpec("MultiView-DoorOpen-v0", "door-open-v3", "pull the door open", expert="SawyerDoorOpenV3Policy"),
    ]
}

BY_METAWORLD_NAME = {spec.metaworld_name: spec for spec in TASKS.values()}
DEFAULT_ENV = "MultiView-PickPlace-v0"

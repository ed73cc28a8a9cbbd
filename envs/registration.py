"""Register every MultiView-* id with Gymnasium (lazily: nothing heavy is imported here)."""

from __future__ import annotations

import gymnasium

from mvbench.envs.tasks import TASKS

ENTRY_POINT = "mvbench.envs.metaworld_env:MultiViewMetaWorldEnv"


def register_all() -> None:
    for spec in TASKS.values():
        if spec.env_id in gymnasium.registry:
            continue
        # the env truncates itself at its own horizon, so no TimeLimit wrapper (max_episode_steps=None)
        gymnasium.register(
            id=spec.env_id,
            entry_point=ENTRY_POINT,
            kwargs={"task": spec.metaworld_name},
            disable_env_checker=False,
        )

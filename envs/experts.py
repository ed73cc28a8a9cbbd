"""Scripted experts: Meta-World's own hand-written policies, fed the privileged state.

An expert sees ``info["privileged_state"]`` (object and goal positions), never pixels, so its
success does not depend on the cameras; ``scripts/expert_success.py`` measures it per jitter preset.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from mvbench.envs.tasks import BY_METAWORLD_NAME
from mvbench.errors import unknown


class ScriptedExpert:
    """``expert(obs, info) -> action`` for one MultiView Meta-World task."""

    def __init__(self, task: str):
        import metaworld.policies as policies

        if task not in BY_METAWORLD_NAME:
            raise unknown("task", task, BY_METAWORLD_NAME)
        self.task = task
        self._policy = getattr(policies, BY_METAWORLD_NAME[task].expert)()

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Constant(s) may be too high": the env clips actions
            action = self._policy.get_action(info["privileged_state"])
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)


def expert_for(env) -> ScriptedExpert:
    """The expert of a (possibly wrapped) MultiView env."""
    return ScriptedExpert(env.unwrapped.metadata["task"])

"""Scripted experts: Meta-World's own hand-written policies, fed the privileged state.

An expert sees ``info["privileged_state"]`` (object and goal positions), never pixels, so its
success does not depend on the cameras; ``scripts/expert_success.py`` measures it per jitter preset.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from mvbench.envs.metaworld.tasks import EXPERT_POLICIES
from mvbench.errors import unknown


class ScriptedExpert:
    """``expert(obs, info) -> action`` for one MultiView Meta-World task."""

    def __init__(self, task: str):
        import metaworld.policies as policies

        if task not in EXPERT_POLICIES:
            raise unknown("task", task, EXPERT_POLICIES)
        self.task = task
        self._policy = getattr(policies, EXPERT_POLICIES[task])()

    def __call__(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Constant(s) may be too high": the env clips actions
            action = self._policy.get_action(info["privileged_state"])
        return np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)


def expert_for_env(env) -> ScriptedExpert:
    """The expert of an unwrapped MultiView Meta-World env (the task spec's ``expert`` entry point)."""
    return ScriptedExpert(env.task_spec.task)

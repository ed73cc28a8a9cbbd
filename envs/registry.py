"""Every registered MultiView task, from every backend: what the harness validates ids and views against.

    from mvbench.envs.registry import TASKS, get_task
    get_task("MultiView-PickPlace-v0").views        # nominal views, without building an env

A backend is a subpackage of ``mvbench.envs`` (a folder under ``envs/``) whose import calls
:func:`register_task` for each of its :class:`~mvbench.envs.contract.TaskSpec` rows; a backend
outside this repository is a module named in the ``mvbench.envs`` entry-point group, or any module
that calls :func:`register_task` before the harness runs. Registering a task also registers its id
with Gymnasium, so ``gymnasium.make(env_id)`` builds it.
"""

from __future__ import annotations

import importlib
import pkgutil
from importlib.metadata import entry_points

import gymnasium

from mvbench.envs.spec import TaskSpec
from mvbench.errors import MvbenchError, unknown

#: Every registered task by id, in registration order (backends in folder order).
TASKS: dict[str, TaskSpec] = {}
DEFAULT_ENV = "MultiView-PickPlace-v0"
ENTRY_POINT_GROUP = "mvbench.envs"


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add ``spec`` to :data:`TASKS` and to Gymnasium's registry (again with the same spec: nothing)."""
    old = TASKS.get(spec.env_id)
    if old is not None and old != spec:
        raise MvbenchError(f"env id {spec.env_id!r} is registered twice, by {old.backend!r} and {spec.backend!r}")
    TASKS[spec.env_id] = spec
    if spec.env_id not in gymnasium.registry:
        # the env truncates itself at its own horizon, so no TimeLimit wrapper (max_episode_steps=None)
        gymnasium.register(id=spec.env_id, entry_point=spec.entry_point, kwargs=dict(spec.kwargs),
                           disable_env_checker=False)  # fmt: skip
    return spec


def get_task(env_id: str) -> TaskSpec:
    """The spec of ``env_id``; an unknown id is one clear error with the valid choices."""
    if env_id not in TASKS:
        raise unknown("env id", env_id, TASKS)
    return TASKS[env_id]


def check_views(env_id: str, views, what: str = "view") -> None:
    """Refuse a view name that ``env_id`` does not have (before any work)."""
    table = get_task(env_id).views
    for v in views:
        if v not in table:
            raise unknown(f"{what}", v, table)


def load_backends() -> None:
    """Import every backend folder under ``envs/`` and every ``mvbench.envs`` entry point (each registers its tasks)."""
    import mvbench.envs as pkg

    for info in pkgutil.iter_modules(pkg.__path__):
        if info.ispkg:
            importlib.import_module(f"{pkg.__name__}.{info.name}")
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        ep.load()

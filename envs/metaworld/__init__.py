"""The Meta-World backend: six Meta-World v3 tasks (``MultiView-PickPlace-v0``, ...), Sawyer arm."""

from mvbench.envs.metaworld.tasks import TASKS as _TASKS
from mvbench.envs.registry import register_task as _register

for _spec in _TASKS.values():
    _register(_spec)

"""The gymnasium-robotics backend: the Fetch arm's PickAndPlace and Push tasks (``MultiView-FetchPickAndPlace-v0``,
``MultiView-FetchPush-v0``).

Registering needs no gymnasium-robotics; building an env does (``pip install gymnasium-robotics==1.4.2``).
"""

from mvbench.envs.fetch.tasks import TASKS as _TASKS
from mvbench.envs.registry import register_task as _register

for _spec in _TASKS.values():
    _register(_spec)

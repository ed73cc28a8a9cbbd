"""The robosuite backend: robosuite 1.5 tasks (``MultiView-Lift-v0``, ``MultiView-Stack-v0``), Panda with OSC.

Registering needs no robosuite; building an env does: ``pip install "mvbench[robosuite]"`` (what robosuite
imports) and ``pip install --no-deps robosuite==1.5.2`` (docs/environments.md says why ``--no-deps``).
"""

from mvbench.envs.registry import register_task as _register
from mvbench.envs.robosuite.tasks import TASKS as _TASKS

for _spec in _TASKS.values():
    _register(_spec)

"""mvbench: does your visual encoder still work when the camera moves?

Importing the package picks a headless GL backend (before MuJoCo is imported) and registers the
``MultiView-*`` environments with Gymnasium, so ``gymnasium.make("MultiView-PickPlace-v0")`` works
after ``import mvbench`` and ``gymnasium.make("mvbench:MultiView-PickPlace-v0")`` works without it.
"""

from mvbench.sim.gl import choose_backend as _choose_backend

_choose_backend()

__version__ = "0.1.0"

from mvbench.envs.registry import load_backends as _load_backends  # noqa: E402

_load_backends()  # every backend folder under envs/ registers its ids

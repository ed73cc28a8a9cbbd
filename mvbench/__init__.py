"""mvbench: does your visual encoder still work when the camera moves?

Importing the package picks a headless GL backend (before MuJoCo is imported), makes OpenMP's idle
threads sleep rather than spin (before torch is imported; see below), and registers the
``MultiView-*`` environments with Gymnasium, so ``gymnasium.make("MultiView-PickPlace-v0")`` works
after ``import mvbench`` and ``gymnasium.make("mvbench:MultiView-PickPlace-v0")`` works without it.
"""

import os as _os

# Default checkpoints pretrain on two torch threads (mvbench/train/quick.py). With OpenMP's default
# (spinning) wait policy, two threads on a machine whose cores are all busy ran ViPILA's 20 steps in
# 176 s against 27 s on one thread; sleeping idle threads gave 31 s there, at 27 s against 23 s (with
# start-up) on the idle machine, and the same weights. OpenMP reads this when torch is first imported,
# so it has no effect if torch came first; a value the user set wins.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from mvbench.sim.gl import choose_backend as _choose_backend  # noqa: E402

_choose_backend()

__version__ = "0.1.0"

from mvbench.envs.registry import load_backends as _load_backends  # noqa: E402

_load_backends()  # every backend folder under envs/ registers its ids

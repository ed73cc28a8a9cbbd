"""``mujoco``, imported only after checking that its GL backend can load.

Modules that render do ``from mvbench.sim._mujoco import mujoco`` so that a missing GL library is one
actionable error (:func:`mvbench.sim.gl.check_backend`) instead of a PyOpenGL traceback.
"""

from mvbench.sim.gl import check_backend

check_backend()

import mujoco  # noqa: E402

__all__ = ["mujoco"]

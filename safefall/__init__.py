"""safefall: learning safe-fall controllers for lower-limb exoskeletons (see README.md).

The public API (``safefall.api``): ``make_env``, ``test_cases``, ``load_controller``,
``evaluate``; and the Gymnasium env ``gymnasium.make("safefall/ExoFall-v0")``, registered here.
"""

import os

# MuJoCo picks its OpenGL backend when it is first imported; off-screen EGL works without a
# display (CPU machines, clusters). Set MUJOCO_GL yourself to choose another.
os.environ.setdefault("MUJOCO_GL", "egl")

from safefall import _compat  # noqa: E402,F401  (dependency work-arounds, applied once)

from safefall.api import evaluate, load_controller, make_env, test_cases  # noqa: E402
from safefall.gym_env import register as _register_gym  # noqa: E402

_register_gym()

__all__ = ["evaluate", "load_controller", "make_env", "test_cases"]

"""safefall: learning safe-fall controllers for lower-limb exoskeletons (see README.md)."""

import os

# MuJoCo picks its OpenGL backend when it is first imported; off-screen EGL works without a
# display (CPU machines, clusters). Set MUJOCO_GL yourself to choose another.
os.environ.setdefault("MUJOCO_GL", "egl")

from safefall import _compat  # noqa: E402,F401  (dependency work-arounds, applied once)

from safefall.api import make_env  # noqa: E402

__all__ = ["make_env"]

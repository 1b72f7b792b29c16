"""safefall: learning safe-fall controllers for lower-limb exoskeletons (see README.md)."""

from safefall import _compat  # noqa: F401  (dependency work-arounds, applied once)

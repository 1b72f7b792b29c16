"""Impact measurement (section 4.2, quantitative evaluation).

Per Table 2 part and per fall: whether it touched the floor, the largest normal contact force
with the floor over the episode, and the impact velocity, i.e. the speed of the contact point
toward the floor just before its first contact (read after ``mj_step1``, before the contact
force of that step acts). The same per impact category (section 5.1) takes the maximum over its
parts and the impact velocity of its first part to touch.

The recorder also keeps each fall's head acceleration trace (g, one sample per physics step),
from which ``safefall.simulation.injury`` computes HIC15 and the peak head acceleration.

As the thesis warns, with MuJoCo's soft contacts the forces (and the head accelerations) are
indications for comparing controllers, not physical impact forces.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safefall.simulation.injury import head_injury
from safefall.simulation.model import BODY_PARTS, IMPACT_CATEGORIES, PART_NAMES


class ImpactRecorder:
    """Batched per-part impact records of N falls, reset per fall; ``physics_steps`` is the
    length of an episode in physics steps (the head acceleration trace) and ``dt`` their length."""

    def __init__(self, num_envs: int, force_threshold_n: float = 1.0, physics_steps: int = 0, dt: float = 1e-3):
        p = len(BODY_PARTS)
        self.force_threshold_n = force_threshold_n
        self.dt = dt
        self.max_force = np.zeros((num_envs, p))
        self.impact_velocity = np.zeros((num_envs, p))
        self.first_contact_s = np.full((num_envs, p), np.nan)
        self.hit = np.zeros((num_envs, p), dtype=bool)
        self.head_accel_g = np.zeros((num_envs, physics_steps))
        self._samples = np.zeros(num_envs, dtype=np.int64)

    def reset(self, envs: np.ndarray) -> None:
        self.max_force[envs] = 0.0
        self.impact_velocity[envs] = 0.0
        self.first_contact_s[envs] = np.nan
        self.hit[envs] = False
        self.head_accel_g[envs] = 0.0
        self._samples[envs] = 0

    def record_head(self, env: int, accel_g: float) -> None:
        """One physics step's head acceleration (g) of fall ``env``."""
        k = self._samples[env]
        if k < self.head_accel_g.shape[1]:
            self.head_accel_g[env, k] = accel_g
            self._samples[env] = k + 1

    def head_injury(self, env: int) -> dict[str, float]:
        """HIC15 and peak head acceleration of fall ``env`` so far (``safefall.simulation.injury``)."""
        return head_injury(self.head_accel_g[env, :self._samples[env]], self.dt)

    def record(self, env: int, part: int, force_n: float, velocity_mps: float, time_s: float) -> None:
        """One floor contact of ``part`` in fall ``env`` with its normal force and approach speed."""
        if force_n > self.max_force[env, part]:
            self.max_force[env, part] = force_n
        if force_n >= self.force_threshold_n and not self.hit[env, part]:
            self.hit[env, part] = True
            self.impact_velocity[env, part] = velocity_mps
            self.first_contact_s[env, part] = time_s


def summarise(max_force: np.ndarray, impact_velocity: np.ndarray, hit: np.ndarray,
              first_contact_s: np.ndarray | None = None, head: dict[str, float] | None = None) -> dict[str, Any]:
    """One fall's impacts as the ``results.json`` case entry: ``head_hit``, ``bodies`` and ``categories``.

    Arrays are per Table 2 part (``PART_NAMES`` order). An impact velocity is ``None`` when the
    part never touched the floor. ``head`` (``ImpactRecorder.head_injury``) adds ``hic15`` and
    ``peak_acceleration_g`` to ``bodies.head``.
    """
    def entry(idx: list[int]) -> dict[str, Any]:
        touched = [i for i in idx if hit[i]]
        first = None
        if touched:
            first = min(touched, key=lambda i: first_contact_s[i] if first_contact_s is not None else 0.0)
        out = {"hit": bool(touched), "max_force_N": float(max(max_force[i] for i in idx)),
               "impact_velocity_mps": float(impact_velocity[first]) if first is not None else None}
        if first_contact_s is not None:
            out["first_contact_s"] = float(first_contact_s[first]) if first is not None else None
        return out

    bodies = {name: entry([i]) for i, name in enumerate(PART_NAMES)}
    if head is not None:
        bodies["head"].update(head)
    categories = {cat: entry([PART_NAMES.index(p) for p in parts]) for cat, parts in IMPACT_CATEGORIES.items()}
    return {"head_hit": bodies["head"]["hit"], "bodies": bodies, "categories": categories}

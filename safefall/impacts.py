"""Impact measurement (section 4.2, quantitative evaluation).

Per Table 2 part and per fall: whether it touched the floor, the largest normal contact force
with the floor over the episode, and the impact velocity, i.e. the speed of the contact point
toward the floor just before its first contact (read after ``mj_step1``, before the contact
force of that step acts). The same per impact category (section 5.1) takes the maximum over its
parts and the impact velocity of its first part to touch.

As the thesis warns, with MuJoCo's soft contacts the forces are indications for comparing
controllers, not physical impact forces.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safefall.model import BODY_PARTS, IMPACT_CATEGORIES, PART_NAMES


class ImpactRecorder:
    """Batched per-part impact records of N falls, reset per fall."""

    def __init__(self, num_envs: int, force_threshold_n: float = 1.0):
        p = len(BODY_PARTS)
        self.force_threshold_n = force_threshold_n
        self.max_force = np.zeros((num_envs, p))
        self.impact_velocity = np.zeros((num_envs, p))
        self.first_contact_s = np.full((num_envs, p), np.nan)
        self.hit = np.zeros((num_envs, p), dtype=bool)

    def reset(self, envs: np.ndarray) -> None:
        self.max_force[envs] = 0.0
        self.impact_velocity[envs] = 0.0
        self.first_contact_s[envs] = np.nan
        self.hit[envs] = False

    def record(self, env: int, part: int, force_n: float, velocity_mps: float, time_s: float) -> None:
        """One floor contact of ``part`` in fall ``env`` with its normal force and approach speed."""
        if force_n > self.max_force[env, part]:
            self.max_force[env, part] = force_n
        if force_n >= self.force_threshold_n and not self.hit[env, part]:
            self.hit[env, part] = True
            self.impact_velocity[env, part] = velocity_mps
            self.first_contact_s[env, part] = time_s


def summarise(max_force: np.ndarray, impact_velocity: np.ndarray, hit: np.ndarray,
              first_contact_s: np.ndarray | None = None) -> dict[str, Any]:
    """One fall's impacts as the ``results.json`` case entry: ``head_hit``, ``bodies`` and ``categories``.

    Arrays are per Table 2 part (``PART_NAMES`` order). An impact velocity is ``None`` when the
    part never touched the floor.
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
    categories = {cat: entry([PART_NAMES.index(p) for p in parts]) for cat, parts in IMPACT_CATEGORIES.items()}
    return {"head_hit": bodies["head"]["hit"], "bodies": bodies, "categories": categories}

"""The qualitative rubric of Table 4.2 (E1-E6), computed from what a fall recorded.

The thesis scored each criterion 1 (minimum), 2 (middle) or 3 (maximum) by eye. Here each one is
a measurement with a threshold; the thresholds are ``RubricConfig`` fields (``rubric.*``), so a
reader can see, and change, what "close to the ground" or "jitter" means.

* **E1 Severity of fall.** Whether ground contact slows the upper body. v_c = the torso's downward
  speed at the first floor contact of any part but the feet; v_max = its largest downward speed
  afterwards. v_max <= ``e1_slowed`` x v_c: 3 (contact stops the upper body); <= ``e1_slightly``
  x v_c: 2; otherwise 1 (the body keeps accelerating through its first impact). No contact: 3.
* **E2 Limbs exposed to impact.** 1 if the head touched the floor, 2 if the torso or waist did,
  3 if only distal limbs (and pelvis, thighs, shins, knees, arms, hands, feet) did.
* **E3 Risk of head impact.** 1 if the head touched; 2 if the head's centre came below
  ``e3_margin_m`` (0.3 m, the c_h of Eq. 4.6); 3 otherwise.
* **E4 Smoothness.** Jitter = the RMS of the actuator torques' content above ``e4_cutoff_hz``
  (15 Hz) as a fraction of the motor's peak torque, the largest over the 8 motors (2 % of 70 Nm
  is 1.4 Nm of ripple). "During" the fall runs to rest, the first moment after the
  first non-foot contact when the torso moves slower than ``rest_speed_mps``; "after" is the rest
  of the episode. Both below ``e4_jitter``: 3; only during: 2; otherwise 1.
* **E5 Realistic / natural fall.** From the actuated joints: the share of time any is within
  ``e5_near_limit_deg`` of a range end, whether any is forced ``e5_beyond_deg`` past one, and
  the peak joint speed. Near-limit share < ``e5_near_share`` and peak speed < ``e5_gradual_radps``:
  3; not forced past a limit and peak speed < ``e5_fast_radps``: 2; otherwise 1.
* **E6 Dependence on the upper body.** The case is run again with the arms at the sides (the
  T_AS pose). Head hit in the case itself: 1 (not saved); safe only with its own arm pose: 2
  (saved by the upper body); safe with the arms at the sides too: 3 (does not rely on it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from safefall.model import PART_NAMES

CRITERIA = ("E1", "E2", "E3", "E4", "E5", "E6")


@dataclass
class RubricConfig:
    e1_slowed: float = 1.0  # v_max / v_c at or below this: contact stops the upper body
    e1_slightly: float = 1.5  # ... at or below this: contact slows it somewhat
    e3_margin_m: float = 0.3  # head centre height counted "close to the ground"
    e4_cutoff_hz: float = 15.0  # torque content above this is jitter
    e4_jitter: float = 0.02  # largest high-frequency torque RMS, as a fraction of peak torque, that is smooth
    rest_speed_mps: float = 0.1  # torso speed below which the fall has come to rest
    e5_near_limit_deg: float = 5.0  # within this of a range end counts as "at the limit"
    e5_beyond_deg: float = 2.0  # this far past a range end is forced hyperextension/flexion
    e5_near_share: float = 0.05  # largest share of time near a limit for a gradual fall
    e5_gradual_radps: float = 8.0  # peak actuated joint speed of a gradual fall
    e5_fast_radps: float = 15.0  # peak actuated joint speed above which movements are "very fast"


def _first_contact(first_contact_s: np.ndarray) -> float | None:
    """Time of the first floor contact of any Table 2 part except the feet."""
    idx = [i for i, p in enumerate(PART_NAMES) if p != "foot"]
    t = first_contact_s[idx]
    t = t[np.isfinite(t)]
    return float(t.min()) if t.size else None


def _rest_index(t: np.ndarray, torso_speed: np.ndarray, t_contact: float | None, cfg: RubricConfig) -> int:
    if t_contact is None:
        return len(t)
    after = np.flatnonzero((t >= t_contact) & (torso_speed < cfg.rest_speed_mps))
    return int(after[0]) if after.size else len(t)


def jitter(torque: np.ndarray, dt: float, cutoff_hz: float, peak_torque: np.ndarray) -> float:
    """RMS of the torque content above ``cutoff_hz`` as a fraction of each motor's peak torque,
    the largest over the actuators (0 for segments too short to tell)."""
    if torque.shape[0] < 8:
        return 0.0
    spectrum = np.fft.rfft(torque - torque.mean(0), axis=0)
    spectrum[np.fft.rfftfreq(torque.shape[0], dt) <= cutoff_hz] = 0.0
    high = np.fft.irfft(spectrum, n=torque.shape[0], axis=0)
    return float((np.sqrt((high ** 2).mean(0)) / peak_torque).max())


def score_case(series: dict[str, np.ndarray], case: dict[str, Any], first_contact_s: np.ndarray,
               joint_ranges: np.ndarray, arms_side_head_hit: bool, cfg: RubricConfig = RubricConfig(),
               peak_torque: np.ndarray | None = None) -> dict:
    """E1-E6 of one fall. ``series`` holds full-rate arrays ``t`` [T], ``actuator_torque``,
    ``actuator_pos``, ``actuator_vel`` [T, 8], ``part_heights`` [T, 12], ``torso_velocity`` [T, 3];
    ``joint_ranges`` is [8, 2] in radians; ``peak_torque`` [8] the motors' gears (Table 4.1 by
    default); ``case`` is the fall's results.json entry."""
    if peak_torque is None:
        peak_torque = np.array([100.0, 70.0, 70.0, 100.0] * 2)
    t = series["t"]
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    t_contact = _first_contact(first_contact_s)
    down = -series["torso_velocity"][:, 2]
    speed = np.linalg.norm(series["torso_velocity"], axis=1)
    metrics: dict[str, float | None] = {}

    if t_contact is None:
        e1, metrics["e1_speed_ratio"] = 3, None
    else:
        k = int(np.searchsorted(t, t_contact))
        v_c = max(float(down[min(k, len(t) - 1)]), 0.1)
        ratio = float(down[k:].max()) / v_c if k < len(t) else 0.0
        metrics["e1_speed_ratio"] = ratio
        e1 = 3 if ratio <= cfg.e1_slowed else 2 if ratio <= cfg.e1_slightly else 1

    torso_waist = case["categories"]["torso_waist"]["hit"]
    e2 = 1 if case["head_hit"] else 2 if torso_waist else 3

    head_min = float(series["part_heights"][:, PART_NAMES.index("head")].min())
    metrics["e3_min_head_height_m"] = head_min
    e3 = 1 if case["head_hit"] else 2 if head_min < cfg.e3_margin_m else 3

    rest = _rest_index(t, speed, t_contact, cfg)
    during = jitter(series["actuator_torque"][:rest], dt, cfg.e4_cutoff_hz, peak_torque)
    after = jitter(series["actuator_torque"][rest:], dt, cfg.e4_cutoff_hz, peak_torque)
    metrics.update(e4_jitter_during=during, e4_jitter_after=after, rest_s=float(t[min(rest, len(t) - 1)]))
    e4 = 3 if during < cfg.e4_jitter and after < cfg.e4_jitter else 2 if during < cfg.e4_jitter else 1

    q = series["actuator_pos"]
    lo, hi = joint_ranges[:, 0], joint_ranges[:, 1]
    margin = np.radians(cfg.e5_near_limit_deg)
    near = ((q < lo + margin) | (q > hi - margin)).any(axis=1).mean()
    beyond = bool(((q < lo - np.radians(cfg.e5_beyond_deg)) | (q > hi + np.radians(cfg.e5_beyond_deg))).any())
    peak = float(np.abs(series["actuator_vel"]).max())
    metrics.update(e5_near_limit_share=float(near), e5_beyond_limit=beyond, e5_peak_speed_radps=peak)
    if near < cfg.e5_near_share and peak < cfg.e5_gradual_radps:
        e5 = 3
    elif not beyond and peak < cfg.e5_fast_radps:
        e5 = 2
    else:
        e5 = 1

    e6 = 1 if case["head_hit"] else 2 if arms_side_head_hit else 3
    metrics["e6_head_hit_with_arms_at_sides"] = bool(arms_side_head_hit)
    return {"E1": e1, "E2": e2, "E3": e3, "E4": e4, "E5": e5, "E6": e6, "metrics": metrics}


def rubric_table(results: dict[str, Any]) -> str:
    """Table 5.1 / 5.2 layout: criteria as rows, cases as columns, and the average."""
    cases = [c for c in results["cases"] if "rubric" in results["cases"][c]]
    head = f"{'':4s} " + " ".join(f"{c:>5s}" for c in cases) + f" {'avg':>5s}"
    lines = [head]
    for e in CRITERIA:
        scores = [results["cases"][c]["rubric"][e] for c in cases]
        lines.append(f"{e + '.':4s} " + " ".join(f"{s:5d}" for s in scores) + f" {np.mean(scores):5.1f}")
    return "\n".join(lines)


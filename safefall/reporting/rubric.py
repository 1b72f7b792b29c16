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
* **E4 Smoothness.** Jitter is what an observer sees: the actuated joints shaking. A joint's
  high-frequency part is its angle minus a local quadratic fit over 1 / ``e4_cutoff_hz`` (100 ms;
  10 Hz is faster than voluntary limb movement, whose bandwidth is a few Hz); a moment counts
  as shaking when any joint's part exceeds ``e4_amplitude_deg`` (0.5 deg), held for half a
  period at the cut-off (50 ms) so an oscillation's zero crossings count too. An impact makes
  a held leg ring (the locked baseline's 75 Nm/rad hold rings for about 0.3 s after the knees
  land), and so does a joint hitting its end stop; that is not jitter. The ``e4_ring_s`` (0.3 s)
  after each impact are not judged: each part's first floor contact (the feet's at the standing
  start included) and each joint's first arrival within ``e4_end_stop_deg`` of each range end. A
  segment has jitter when it shakes for more than ``e4_share`` (25 %) of its judged time (and
  at least 0.1 s of it is judged). "During" the fall runs to rest, the first moment after the
  first non-foot contact when the torso moves slower than ``rest_speed_mps``; "after" is the
  rest of the episode. No jitter in either: 3; none during: 2; otherwise 1 (Table 4.2). Beside
  it (not scored), ``e4_shaking_s_by_joint``: each actuated joint's judged shaking time, which
  says where a controller's jitter is (the shipped backward controller's: mostly an ankle).
* **E5 Realistic / natural fall.** From the actuated joints:
  - *forcing*: the largest excursion past any range end, ``e5_max_overshoot_deg``; more than
    ``e5_beyond_deg`` (2 deg) forces a joint into hyperextension or -flexion (with the model's
    stiff range ends a full-torque motor holds a joint within 1 deg of its end);
  - *near the maximum range*: the share of time any joint is within ``e5_near_limit_deg`` of a
    range end it moved into, or within half its starting distance from that end where that is
    less (standing puts the hip's adduction 5 deg from its end). A joint that starts at a range
    end (the knee, at its -2 deg extension end, in every standing start) is not counted until it
    first leaves that end;
  - *speed*: the peak joint speed. Gradual is below ``e5_gradual_radps`` (7 rad/s, about the
    knee's peak flexion speed in walking: 350-450 deg/s at 1-1.6 m/s, Mentiplay et al. 2018,
    Gait & Posture 65:190-196); very fast is above ``e5_fast_radps`` (17.5 rad/s, 1,000 deg/s,
    the order of the knee's peak speed in the swing of maximal sprinting, Kivi et al. 2002,
    Med. Sci. Sports Exerc. 34:662-666), a speed no deliberate fall reaches.
  Forcing or very fast: 1; no forcing, near-limit share at most ``e5_near_share`` and gradual: 3;
  otherwise 2 (Table 4.2). Beside it (not scored), ``e5_near_limit_share_by_joint``: each actuated
  joint's own share, which says which joint holds an end (the shipped forward controller's: both
  ankles, docs/experiments.md, "Forward: where E5's 2.0 comes from"). The peak speed includes what
  impacts do to the joints, as an observer would see it. Also beside it (not scored),
  ``e5_driven_peak_speed_radps``: the peak speed at which a motor did positive work on its joint
  (torque and speed of one sign), what the motors themselves reach; issue 17's bar holds it to the
  motor envelope's no-load speed (``safefall.reporting.scorecard``), where the peak speed itself
  may be the impact's.
* **E6 Dependence on the upper body.** The case is run again with the arms at the sides (the
  T_AS pose). Head hit in the case itself: 1 (not saved); safe only with its own arm pose: 2
  (saved by the upper body); safe with the arms at the sides too: 3 (does not rely on it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from safefall.simulation.model import ACTUATED_JOINTS, PART_NAMES

CRITERIA = ("E1", "E2", "E3", "E4", "E5", "E6")


@dataclass
class RubricConfig:
    """``rubric.*``: the thresholds of the computed E1-E6; each one's source is in the module docstring."""

    e1_slowed: float = 1.0  # v_max / v_c at or below this: contact stops the upper body
    e1_slightly: float = 1.5  # ... at or below this: contact slows it somewhat
    e3_margin_m: float = 0.3  # head centre height counted "close to the ground" (c_h of Eq. 4.6)
    e4_cutoff_hz: float = 10.0  # joint-angle content above this is shaking, not movement
    e4_amplitude_deg: float = 0.5  # high-frequency joint-angle excursion that counts as shaking
    e4_share: float = 0.25  # a segment shaking longer than this share of its judged time has jitter
    e4_ring_s: float = 0.3  # after each impact (a part's first floor contact, a joint reaching its end stop), this long is ringing, not jitter
    e4_end_stop_deg: float = 1.0  # a joint this close to a range end has reached its end stop
    rest_speed_mps: float = 0.1  # torso speed below which the fall has come to rest
    e5_near_limit_deg: float = 5.0  # within this of a range end counts as "at the maximum range"
    e5_beyond_deg: float = 2.0  # this far past a range end is forced hyperextension/flexion
    e5_near_share: float = 0.05  # largest share of time near a limit for a gradual fall
    e5_gradual_radps: float = 7.0  # peak actuated joint speed of a gradual fall (walking's knee, Mentiplay 2018)
    e5_fast_radps: float = 17.5  # peak actuated joint speed above which movements are "very fast" (sprinting's knee)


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


def _smoothing_kernel(n: int) -> np.ndarray:
    """Savitzky-Golay weights: the value at the centre of a local quadratic fit over n samples."""
    x = np.arange(n) - n // 2
    return np.linalg.pinv(np.vander(x, 3, increasing=True))[0]


def high_frequency(q: np.ndarray, dt: float, cutoff_hz: float) -> np.ndarray:
    """``q`` [T, J] minus its local quadratic fit over 1 / ``cutoff_hz`` s: what moves faster than
    the cut-off. Local, so an impact's ringing stays where it happens; a quadratic trend (a
    joint accelerating through the fall) leaves nothing behind."""
    n = max(3, int(round(1.0 / cutoff_hz / dt)) | 1)
    if q.shape[0] <= n:
        return np.zeros_like(q)
    h = n // 2
    # odd reflection at the ends keeps a straight line straight
    padded = np.concatenate([2 * q[:1] - q[h:0:-1], q, 2 * q[-1:] - q[-2:-h - 2:-1]])
    kernel = _smoothing_kernel(n)[::-1]
    smooth = np.stack([np.convolve(padded[:, j], kernel, mode="valid") for j in range(q.shape[1])], axis=1)
    return q - smooth


def joint_shaking(q: np.ndarray, dt: float, cfg: RubricConfig) -> np.ndarray:
    """[T, J] bool: the moments each joint of ``q`` [T, J] (rad) shakes (E4, see the module docstring)."""
    above = np.degrees(np.abs(high_frequency(q, dt, cfg.e4_cutoff_hz))) > cfg.e4_amplitude_deg
    hold = max(1, int(round(0.5 / cfg.e4_cutoff_hz / dt)))
    # hold each for half a period
    return np.stack([np.convolve(above[:, j], np.ones(hold), mode="full")[:len(above)] > 0
                     for j in range(q.shape[1])], axis=1) if q.size else above


def shaking(q: np.ndarray, dt: float, cfg: RubricConfig) -> np.ndarray:
    """[T] bool: the moments any joint of ``q`` [T, J] (rad) shakes (E4, see the module docstring)."""
    return joint_shaking(q, dt, cfg).any(axis=1)


def end_stop_arrivals(t: np.ndarray, q: np.ndarray, ranges: np.ndarray, margin_rad: float) -> np.ndarray:
    """The first time each joint arrives at each of its range ends (comes within ``margin_rad`` of it
    from farther away), as floor impacts count each part's first contact: a joint that bangs its
    end stop again and again is judged, not excused."""
    out = []
    for at_end in (q < ranges[:, 0] + margin_rad, q > ranges[:, 1] - margin_rad):
        arrive = at_end[1:] & ~at_end[:-1]
        for j in np.flatnonzero(arrive.any(axis=0)):
            out.append(t[1 + np.flatnonzero(arrive[:, j])[0]])
    return np.array(out)


def ringing(t: np.ndarray, impacts_s: np.ndarray, cfg: RubricConfig) -> np.ndarray:
    """[T] bool: the moments an impact may ring, from half a smoothing window before each impact
    to ``e4_ring_s`` after it."""
    out = np.zeros(len(t), dtype=bool)
    lead = 0.5 / cfg.e4_cutoff_hz
    for t_c in impacts_s[np.isfinite(impacts_s)]:
        out |= (t >= t_c - lead) & (t <= t_c + cfg.e4_ring_s)
    return out


def jitter_share(shake: np.ndarray, judged: np.ndarray, min_samples: int) -> float:
    """Share of a segment's judged time (outside impact ringing) that shakes; 0 when fewer than
    ``min_samples`` samples are judged (too short to tell)."""
    n = int(judged.sum())
    return float((shake & judged).sum() / n) if n >= min_samples else 0.0


def near_limit_share(q: np.ndarray, ranges: np.ndarray, margin_rad: float) -> float:
    """Share of time any joint is near a range end it moved toward (E5).

    Near is within ``margin_rad`` of the end, or within half the joint's distance from that end at
    the start where that is less: a joint that starts close to an end is near it only once it has
    covered half the way there. The standing pose puts the hip's adduction 5 deg from its end
    (range -25..5 deg), so with the plain 5 deg margin a pilot standing still, or held by the
    locked joints, read "at the maximum range" for most of every fall. A joint that starts at or
    past an end (the knee at its -2 deg extension end) is not counted there until it first leaves it."""
    if not len(q):
        return 0.0
    lo, hi = ranges[:, 0], ranges[:, 1]
    start = q[0]
    margin_lo = np.minimum(margin_rad, np.maximum(start - lo, 0.0) / 2)
    margin_hi = np.minimum(margin_rad, np.maximum(hi - start, 0.0) / 2)
    near_lo, near_hi = q <= lo + margin_lo, q >= hi - margin_hi
    stays_lo = np.logical_and.accumulate(near_lo, axis=0)  # still at the end it started at
    stays_hi = np.logical_and.accumulate(near_hi, axis=0)
    near = (near_lo & ~stays_lo) | (near_hi & ~stays_hi)
    return float(near.any(axis=1).mean())


def max_overshoot_deg(q: np.ndarray, ranges: np.ndarray) -> float:
    """Largest excursion past any joint's range end (deg; 0 when every joint stays in range)."""
    past = np.maximum(ranges[:, 0] - q, q - ranges[:, 1])
    return float(np.degrees(max(float(past.max()), 0.0))) if past.size else 0.0


def driven_peak_speed(qd: np.ndarray, torque: np.ndarray) -> float:
    """Peak |speed| of any joint at which its motor drove it: the speed a sample's torque was set
    at (the previous sample's, as evaluation runs one physics step per sample) where torque and
    that speed have one sign (positive power); 0 when no motor ever drives. The motor envelope
    caps this at the no-load speed; gravity and impacts may spin a joint past it within a step,
    and that is the peak speed's, not this."""
    before, applied = qd[:-1], torque[1:]
    driving = before * applied > 0.0
    return float(np.abs(before[driving]).max()) if driving.any() else 0.0


def score_case(series: dict[str, np.ndarray], case: dict[str, Any], first_contact_s: np.ndarray,
               joint_ranges: np.ndarray, arms_side_head_hit: bool, cfg: RubricConfig = RubricConfig()) -> dict:
    """E1-E6 of one fall. ``series`` holds full-rate arrays ``t`` [T], ``actuator_pos``,
    ``actuator_vel`` [T, 8], ``part_heights`` [T, 12], ``torso_velocity`` [T, 3], and where
    recorded ``actuator_torque`` [T, 8] (for the driven peak speed); ``joint_ranges`` is [8, 2]
    in radians (``Humanoid.actuated_ranges``); ``case`` is the fall's results.json entry."""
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

    q = series["actuator_pos"]
    rest = _rest_index(t, speed, t_contact, cfg)
    by_joint = joint_shaking(q, dt, cfg)
    shake = by_joint.any(axis=1)
    impacts = np.concatenate([first_contact_s, end_stop_arrivals(t, q, joint_ranges, np.radians(cfg.e4_end_stop_deg))])
    judged = ~ringing(t, impacts, cfg)
    # where the jitter is (not scored): each actuated joint's judged shaking time over the episode
    metrics["e4_shaking_s_by_joint"] = {name: float((by_joint[:, j] & judged).sum() * dt)
                                        for j, name in enumerate(ACTUATED_JOINTS[:q.shape[1]])}
    enough = int(round(1.0 / cfg.e4_cutoff_hz / dt))
    during = jitter_share(shake[:rest], judged[:rest], enough)
    after = jitter_share(shake[rest:], judged[rest:], enough)
    metrics.update(e4_jitter_share_during=during, e4_jitter_share_after=after, rest_s=float(t[min(rest, len(t) - 1)]))
    e4 = 3 if during <= cfg.e4_share and after <= cfg.e4_share else 2 if during <= cfg.e4_share else 1

    margin = np.radians(cfg.e5_near_limit_deg)
    near = near_limit_share(q, joint_ranges, margin)
    # which joint holds a range end (not scored): each actuated joint's own near-limit share
    metrics["e5_near_limit_share_by_joint"] = {name: near_limit_share(q[:, [j]], joint_ranges[[j]], margin)
                                              for j, name in enumerate(ACTUATED_JOINTS[:q.shape[1]])}
    overshoot = max_overshoot_deg(q, joint_ranges)
    peak = float(np.abs(series["actuator_vel"]).max())
    metrics.update(e5_near_limit_share=near, e5_max_overshoot_deg=overshoot, e5_peak_speed_radps=peak)
    if "actuator_torque" in series:
        metrics["e5_driven_peak_speed_radps"] = driven_peak_speed(series["actuator_vel"], series["actuator_torque"])
    if overshoot > cfg.e5_beyond_deg or peak >= cfg.e5_fast_radps:
        e5 = 1
    elif near <= cfg.e5_near_share and peak < cfg.e5_gradual_radps:
        e5 = 3
    else:
        e5 = 2

    e6 = 1 if case["head_hit"] else 2 if arms_side_head_hit else 3
    metrics["e6_head_hit_with_arms_at_sides"] = bool(arms_side_head_hit)
    return {"E1": e1, "E2": e2, "E3": e3, "E4": e4, "E5": e5, "E6": e6, "metrics": metrics}


def rubric_table(results: dict[str, Any]) -> str:
    """Table 5.1 / 5.2 layout: criteria as rows, cases as columns, and the average."""
    cases = [c for c in results["cases"] if "rubric" in results["cases"][c]]
    widths = [max(5, len(c)) for c in cases]  # any's cases are "backward_T_AB" long
    head = f"{'':4s} " + " ".join(f"{c:>{w}s}" for c, w in zip(cases, widths)) + f" {'avg':>5s}"
    lines = [head]
    for e in CRITERIA:
        scores = [results["cases"][c]["rubric"][e] for c in cases]
        lines.append(f"{e + '.':4s} " + " ".join(f"{s:{w}d}" for s, w in zip(scores, widths)) + f" {np.mean(scores):5.1f}")
    return "\n".join(lines)


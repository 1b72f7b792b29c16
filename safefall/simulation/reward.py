"""The four reward terms of section 4.1.3 as pure functions of what the environment measured.

Eq. 4.1 treats them differently, so they stay apart: body impact (Eq. 4.4), vertical kinetic
energy (Eq. 4.5) and head risk (Eq. 4.6) are the *future* part, which the reward rewriting
spreads back over earlier steps; actuation cost (Eq. 4.7) is the *immediate* part. A fifth term,
torso tilt (``upright``), is not in the thesis and is off by default (weight 0): a dense, immediate
cost on how far the torso leans from vertical, to test whether a forward fall that ends kneeling
upright instead of prone over the knees (the thesis's own T_AS failure, 5.1) is learnable. A
sixth, head contact (``head_contact``), is not in the thesis either and is off by default: a
one-off cost at the head's first floor contact, the event the bar counts. Eq. 4.4 charges a head
contact by its force, so a light touch costs little; a per-fall open-loop search with the
thesis's reward as its objective (``python -m safefall.reporting.oracle --objective reward``)
found its best rollout touching the head in falls where a head-safe one scored less. It is a
future term, so Eq. 4.1 spreads it over the steps that led to it. A seventh, range end
(``range_end``), is not in the thesis and is off by default: an immediate cost per actuated joint
per step that a joint spends at a range end it moved into: an exoskeleton's hard stops are not
meant to be driven into, and the rubric's E5 counts time near them. An eighth, joint speed
(``joint_speed``), is not in the thesis and is off by default: an immediate cost on the actuated
joints' squared speeds, or (``joint_speed_above_radps``) on their squared excess over a speed;
with ``joint_speed_with_firmware`` only while the motors' firmware limits are on, so that a run
switched to them partway (``train.firmware_from_steps``) learns the fall first.
The shipped backward controller swings its ankles back and forth over most of their +-50 deg
at 9-10 rad/s under 5-30 Nm (a foot is light, so Eq. 4.7 charges little for it), often into the
end stop, and holds its hips pressed at theirs: that is most of what E4 reads as jitter
(``e4_shaking_s_by_joint``), and E5 reads speeds above 7 rad/s as not gradual. A ninth,
action rate (``action_rate``), is not in the thesis and is off by default: an immediate cost on
how much each motor command changes from one control step to the next, the usual smoothness cost
of learned legged controllers and one of issue 17's candidates. It charges the command the motors
receive (after the action filter), so it acts where E4 looks: the shipped backward controller's
E4 misses come mostly from short twitches after the body has come to rest. A tenth, trunk
rotation (``trunk_rotation``), is not in the thesis and is off by default: an immediate cost on the
torso's angular speed once a knee has touched the floor. It is the term the thesis's own discussion
asks for (5.1: the severity of the fall, E1, "would be improved if the upper body rotation was
slowed down more by the controller"; T_F+ hits the head because "the upper body rotation has not
been reduced enough"),
after Fujiwara et al. (2006), who kept the head off the floor in forward falls by minimising the
trunk's excess angular momentum at knee-ground contact (chapter 2). Before the knees land, the
ankles cannot brake the rotation (Fujiwara et al. 2004, chapter 2), so nothing is charged.
An eleventh, torso contact (``torso_contact``), is not in the thesis and is off by default: a
one-off cost at the torso's or waist's first floor contact, as ``head_contact`` is for the head.
Issue 17 fails a forward controller for any torso/waist force in a test case where locked has
none, and locked has none in all nine forward cases; Eq. 4.4 charges such a contact by its force
(Table 2 weights it 20, a fifth of the head's), so a short touch costs little. It is a future
term, so Eq. 4.1 spreads it over the steps that led to it.
All functions work on numpy arrays batched over the leading axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FUTURE_TERMS: tuple[str, ...] = ("impact", "energy", "head", "head_contact", "torso_contact")
IMMEDIATE_TERMS: tuple[str, ...] = ("actuation", "upright", "range_end", "joint_speed", "action_rate",
                                  "trunk_rotation")
TERMS: tuple[str, ...] = FUTURE_TERMS + IMMEDIATE_TERMS


@dataclass
class RewardWeights:
    """``env.reward``: Appendix C, Table 1 (c1..c4) and reference-facts (c_h). Hydra's structured
    config and the env's weights in one."""

    impact: float = 3e-6  # c1, per N of weighted normal contact force (Eq. 4.4)
    energy: float = 2.0  # c2, vertical kinetic energy of the weighted COM (Eq. 4.5)
    head: float = 0.2  # c3, head-impact risk (Eq. 4.6)
    actuation: float = 5e-3  # c4, quadratic actuation cost (Eq. 4.7)
    head_height_m: float = 0.3  # c_h, height of the head's centre below which risk counts
    upright: float = 0.0  # c_u, torso-tilt cost per step (not in the thesis; 0 = off)
    head_contact: float = 0.0  # c_hc, cost once per fall at the head's first floor contact (not in the thesis; 0 = off)
    range_end: float = 0.0  # c_re, cost per actuated joint per step at a range end it moved into (not in the thesis; 0 = off)
    range_end_margin_deg: float = 1.0  # "at a range end": this close to it (the rubric's e4_end_stop_deg)
    joint_speed: float = 0.0  # c_js, cost per (rad/s)^2 of each actuated joint's speed per step (not in the thesis; 0 = off)
    joint_speed_above_radps: float = 0.0  # v_js: c_js charges only the speed above this, each joint's peak over the control step's physics steps (0 = all of it, at the step's end)
    joint_speed_with_firmware: bool = False  # c_js charges only while env.motor's firmware limits are on: with train.firmware_from_steps, from the switch on (a run learns the fall on bare motors first, then the limits and this cost together)
    action_rate: float = 0.0  # c_ar, cost per squared change of each motor command (in [-1, 1]) between control steps (not in the thesis; 0 = off)
    torso_contact: float = 0.0  # c_tc, cost once per fall at the torso's or waist's first floor contact (section 5.1's torso/waist category; not in the thesis; 0 = off)
    trunk_rotation: float = 0.0  # c_tr, cost per (rad/s)^2 of the torso's angular speed per step once a knee has touched the floor (not in the thesis; 0 = off)


def body_impact(weighted_force: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Eq. 4.4: R = -c1 * sum_b w_F,b F_c,b; ``weighted_force`` is the sum already weighted by Table 2."""
    return -w.impact * weighted_force


def vertical_energy(p: np.ndarray, p_prev: np.ndarray, dt: float, w: RewardWeights) -> np.ndarray:
    """Eq. 4.5: R = c2 sign(dp) dp^2 / dt on the weighted COM height p; negative while falling."""
    dp = p - p_prev
    return w.energy * np.sign(dp) * dp * dp / dt


def head_risk(h: np.ndarray, h_prev: np.ndarray, dt: float, w: RewardWeights) -> np.ndarray:
    """Eq. 4.6: R = -c3 max(min(h - c_h, 0) * dh/dt, 0): only below c_h and only moving down."""
    return -w.head * np.maximum(np.minimum(h - w.head_height_m, 0.0) * (h - h_prev) / dt, 0.0)


def head_contact_cost(first_contact: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_hc on the step the head first touches the floor (``first_contact``
    a boolean per fall), 0 on every other step: a head touch costs c_hc whatever its force."""
    return -w.head_contact * first_contact.astype(np.float64)


def torso_contact_cost(first_contact: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_tc on the step the torso or waist (any of section 5.1's
    torso/waist parts) first touches the floor, 0 on every other step, whatever the force."""
    return -w.torso_contact * first_contact.astype(np.float64)


def actuation_cost(action: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Eq. 4.7: R = -c4 sum_m a_m^2 over the motor activation signals (not torques)."""
    return -w.actuation * np.sum(action * action, axis=-1)


def torso_tilt_cost(cos_tilt: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_u (1 - cos theta), theta the torso's tilt from vertical.

    0 standing, -c_u lying flat, -2 c_u upside down; per control step, so a torso that ends the
    2-s episode prone over the knees costs about c_u per remaining step. Off (c_u = 0) by default."""
    return -w.upright * (1.0 - cos_tilt)


def range_ends_reached(q: np.ndarray, ranges: np.ndarray, w: RewardWeights) -> np.ndarray:
    """[..., J, 2] bool: whether each joint of ``q`` [..., J] (rad) is within
    ``range_end_margin_deg`` of its lower / upper end of ``ranges`` [J, 2]."""
    m = np.radians(w.range_end_margin_deg)
    return np.stack([q < ranges[:, 0] + m, q > ranges[:, 1] - m], axis=-1)


def range_end_cost(at: np.ndarray, left_start: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_re * (number of actuated joints at a range end they moved into),
    per control step. ``at`` [N, J, 2] is :func:`range_ends_reached` now; ``left_start`` [N, J, 2]
    whether each joint has been away from each end since the fall began (the env keeps it: not at
    the end in the starting pose, or away from it since). A joint that starts at an end (the knee,
    at its -2 deg extension end, in every standing start) is not there by the policy's doing, so it
    counts only once it has left that end and come back: the rubric's near-limit rule (E5). Off
    (c_re = 0) by default."""
    return -w.range_end * (at & left_start).any(axis=-1).sum(axis=-1)


def joint_speed_cost(qd: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_js sum_j max(|qd_j| - v_js, 0)^2 over the actuated joints' speeds
    (rad/s), per control step. With v_js = 0 (``joint_speed_above_radps``, the default) it charges
    all motion: at c_js = 1e-4 one joint at the motors' 10 rad/s no-load speed costs 0.01 a step,
    as much as Eq. 4.7 charges for two motors at full command. With v_js > 0 it charges only the
    excess, the part E5 reads as not gradual (7 rad/s, ``safefall.reporting.rubric``), so a fall
    may move at any speed below it; the env then passes each joint's peak over the control step's
    physics steps, since an impact spins a knee past 7 rad/s for 10-30 ms. Off (c_js = 0) by default."""
    excess = np.maximum(np.abs(qd) - w.joint_speed_above_radps, 0.0)
    return -w.joint_speed * np.sum(excess * excess, axis=-1)


def action_rate_cost(action: np.ndarray, action_prev: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_ar sum_j (a_j - a_j,prev)^2 over the motor commands [N, 8] (the
    filtered ones, in [-1, 1]) of this control step and the last; the first step of a fall compares
    with zero, the filter's reset state. At c_ar = 0.05 one motor swinging from -1 to +1 in a step
    costs 0.2, about as much as Eq. 4.7 charges for all eight at full command for five steps.
    Off (c_ar = 0) by default."""
    d = action - action_prev
    return -w.action_rate * np.sum(d * d, axis=-1)


def trunk_rotation_cost(gyro: np.ndarray, knee_down: np.ndarray, w: RewardWeights) -> np.ndarray:
    """Not in the thesis: R = -c_tr |omega|^2 per control step, omega [N, 3] the torso IMU's
    angular velocity (rad/s; its magnitude is the same in any frame), charged only in falls where
    ``knee_down`` [N] (a knee has touched the floor, the running impact record). The upper-body
    rotation the thesis's discussion (5.1) asks the controller to slow after knee impact. In the
    nine forward test cases with the joints freed, the knees land 0.57-0.68 s in and the torso then
    turns at 0.7-1.7 rad/s rms (peaks 3-11 rad/s): at c_tr = 0.01 that costs 0.7-4.3 per fall.
    The backward cases' knees never touch the floor, so they are never charged.
    Off (c_tr = 0) by default."""
    return -w.trunk_rotation * np.sum(gyro * gyro, axis=-1) * knee_down

"""The exoskeleton's motors (safefall.simulation.actuation): torque-speed envelope, stiff range ends, delay, noise."""

from dataclasses import replace

import mujoco
import numpy as np
import pytest
import torch

from safefall.simulation.actuation import FirmwareLimits, MotorConfig, Motors, Servo, SetpointConfig, torque_speed_limits
from safefall.simulation.env import FallEnv
from safefall.simulation.falls import FixedFalls, test_cases
from safefall.simulation.model import ACTUATED_JOINTS, Humanoid, load_model
from safefall.simulation.symmetry import action_mirror

KNEE = ACTUATED_JOINTS.index("knee_right")
HIP_Y = ACTUATED_JOINTS.index("hip_y_right")
ANKLE = ACTUATED_JOINTS.index("ankle_y_right")


def test_envelope_gives_full_torque_at_stall_and_none_at_no_load_speed():
    low, high = torque_speed_limits(np.array([0.0, 5.0, 10.0, 12.0, -5.0]), 10.0)
    np.testing.assert_allclose(high, [1.0, 0.5, 0.0, 0.0, 1.0])  # braking a negative speed: full torque
    np.testing.assert_allclose(low, [-1.0, -1.0, -1.0, -1.0, -0.5])


def _weightless_push(joint: int, start_deg: float, seconds: float, timestep: float, no_load: float = 10.0,
                     firmware: MotorConfig | None = None, torque: float = 1.0):
    """A full-torque command on one actuated joint of a floating, weightless humanoid, through the
    env's motor model (and ``firmware``'s limits) every physics step; returns that joint's angle
    and speed over time."""
    m = load_model(timestep_s=timestep)
    m.opt.gravity[:] = 0.0
    h = Humanoid(m)
    d = mujoco.MjData(m)
    d.qpos[h.actuated_qpos[joint]] = np.radians(start_deg)
    mujoco.mj_forward(m, d)
    motors = Motors(1, len(ACTUATED_JOINTS), no_load_speed=no_load)
    command = np.zeros(len(ACTUATED_JOINTS))
    command[joint] = torque
    q, qd = [], []
    limits = FirmwareLimits(1, h.actuated_ranges, h.gear, firmware or MotorConfig())
    limits.reset(0, d.qpos[h.actuated_qpos])
    damping = m.dof_damping[h.actuated_dof].copy()
    for _ in range(int(round(seconds / timestep))):
        limited = limits.command(0, command, d.qpos[h.actuated_qpos], d.qvel[h.actuated_dof])
        if limits.implicit:  # as FallEnv._advance applies the implicit brake
            m.dof_damping[h.actuated_dof] = damping + limits.damping[0]
            d.qfrc_applied[h.actuated_dof] = limits.bias[0]
        d.ctrl[:] = motors.command(0, limited, d.qvel[h.actuated_dof])
        mujoco.mj_step(m, d)
        q.append(d.qpos[h.actuated_qpos[joint]])
        qd.append(d.qvel[h.actuated_dof[joint]])
    return np.array(q), np.array(qd), m.jnt_range[h.actuated_jnt[joint]]


@pytest.mark.parametrize("joint,start_deg", [(KNEE, -150.0), (HIP_Y, -100.0)])
def test_full_torque_on_a_free_joint_never_exceeds_the_no_load_speed(joint, start_deg):
    _, qd, _ = _weightless_push(joint, start_deg, 0.5, 1e-3)
    assert np.abs(qd).max() > 5.0  # it did spin up
    assert np.abs(qd).max() <= 10.0


@pytest.mark.parametrize("timestep", [1e-3, 5e-3])
def test_full_torque_into_the_knee_extension_end_holds_within_two_degrees(timestep):
    q, _, (_, high) = _weightless_push(KNEE, -60.0, 1.0, timestep)
    assert q.max() > high - np.radians(0.5)  # it reached the end
    assert np.degrees(q.max() - high) < 2.0


def _torques(env, commands):
    td = env.reset()
    out = []
    for a in commands:
        td = env.step(td.set("action", torch.as_tensor(a, dtype=torch.float32).reshape(1, -1)))
        out.append(td["next", "actuator_torque"][0].numpy().copy())
        td = td["next"]
    return np.array(out)


def test_a_delayed_step_reaches_the_motor_exactly_the_delay_later():
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, control_hz=1000.0, substeps=1,
                  actuation_delay_ms=10.0, motor=MotorConfig(envelope=False))
    commands = [np.zeros(8)] * 5 + [np.full(8, 0.5)] * 15
    torque = _torques(env, commands)
    gear = env.humanoid.gear
    assert np.abs(torque[:15]).max() == 0.0  # sent at step 5 (t = 5 ms), not there before 15 ms
    np.testing.assert_allclose(torque[15], 0.5 * gear)


def test_a_delay_that_is_not_a_whole_number_of_physics_steps_is_rejected():
    with pytest.raises(ValueError, match="actuation_delay_ms=3.*multiple of 5 ms"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, actuation_delay_ms=3.0)


def test_output_noise_has_the_configured_share_of_peak_torque():
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, control_hz=1000.0, substeps=1, output_noise=0.1,
                  motor=MotorConfig(envelope=False), seed=0)
    torque = _torques(env, [np.zeros(8)] * 400) / env.humanoid.gear
    assert torque.std() == pytest.approx(0.1, rel=0.1) and abs(torque.mean()) < 0.01


def test_motors_keep_the_envelope_in_a_fall():
    """A policy that slams every motor to full torque: no actuated joint moves faster than the
    motors could drive it, apart from what impacts and gravity add (the fall's first 0.3 s, before
    any part but the feet lands)."""
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, control_hz=1000.0, substeps=1, seed=0)
    speeds = _rollout(env, torch.ones(1, 8), 300, "actuator_vel")
    assert np.abs(speeds).max() <= 10.0 + 1.0


def _rollout(env: FallEnv, action: torch.Tensor, steps: int, key: str) -> np.ndarray:
    """``key`` of the env's one fall after each of ``steps`` control steps of a constant action."""
    td = env.reset()
    out = []
    for _ in range(steps):
        td = env.step(td.set("action", action))
        out.append(td["next", key][0].numpy().copy())
        td = td["next"]
    return np.array(out)


def _zero_action_angles(**env_kwargs) -> np.ndarray:
    """Actuated joint angles (deg) over the first 0.5 s of left T0 (100 Hz) under a zero command."""
    env = FallEnv(FixedFalls(test_cases("left")[:1]), 1, seed=0, **env_kwargs)
    return np.degrees(_rollout(env, torch.zeros(1, 8), 50, "actuator_pos"))


def test_a_zero_action_on_the_hold_residual_moves_the_joints_as_locked_does():
    """env.hold_residual=1: the motors add the locked baseline's spring-damper, so doing nothing is
    the locked fall (within the envelope), and freed joints (no hold) are far from it."""
    locked = _zero_action_angles(actuation="locked")
    held = _zero_action_angles(hold_residual=1.0)
    freed = _zero_action_angles()
    assert np.abs(held - locked).mean() < 3.0  # deg; measured 1.5
    assert np.abs(freed - locked).mean() > 3 * np.abs(held - locked).mean()  # measured 10.2


def test_the_hold_residual_is_a_nonnegative_fraction():
    with pytest.raises(ValueError, match="hold_residual"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, hold_residual=-1.0)


def _late_shove(**env_kwargs) -> tuple[np.ndarray, int | None]:
    """Backward T0 at 100 Hz: freed (zero command) for 1.6 s, then full alternating commands for
    0.4 s; the actuated joint speeds of those last 0.4 s and the step rest was declared at."""
    env = FallEnv(FixedFalls(test_cases("backward")[:1]), 1, seed=0, **env_kwargs)
    td, rested, speeds = env.reset(), None, []
    for k in range(200):
        action = torch.zeros(1, 8) if k < 160 else torch.full((1, 8), 1.0 if (k // 5) % 2 else -1.0)
        td = env.step(td.set("action", action))
        if rested is None and env.resting[0]:
            rested = k
        if k >= 160:
            speeds.append(td["next", "actuator_vel"][0].numpy().copy())
        td = td["next"]
    return np.array(speeds), rested


def test_rest_hold_keeps_the_legs_still_once_the_fall_is_over_whatever_the_policy_commands():
    """env.rest_hold: after the torso has fallen and slowed below 0.1 m/s, the motors hold that pose
    and the commands no longer move the joints; without it the same commands swing them."""
    held, rested = _late_shove(rest_hold=True)
    free, never = _late_shove()
    assert never is None and rested is not None and 30 < rested < 160  # rest comes after the fall, before the shove
    assert np.abs(held).max() < 0.5  # rad/s; measured 0.04 (rest at step 82, 0.83 s)
    assert np.abs(free).max() > 5 * np.abs(held).max()  # measured 18.7 rad/s


def test_a_rest_dwell_or_a_rate_limit_delays_the_hold_until_the_torso_has_stayed_still():
    """env.rest_hold_dwell_s / rest_hold_rate_radps: rest must last, or the torso must also stop
    turning, so the hold comes later than at the first slow moment, never earlier."""
    _, at_once = _late_shove(rest_hold=True)
    _, dwelt = _late_shove(rest_hold=True, rest_dwell_s=0.2)
    _, still = _late_shove(rest_hold=True, rest_rate_radps=0.05)
    assert dwelt >= at_once + 19 and still > at_once  # 100 Hz steps; measured 82, 101 and 85


def test_a_tilt_limit_holds_only_a_pilot_lying_at_least_that_far_from_upright():
    """env.rest_hold_min_tilt_deg: backward T0 ends on the back, tilted past 60 deg but not 89."""
    assert _late_shove(rest_hold=True, rest_min_tilt_deg=60)[1] == _late_shove(rest_hold=True)[1]
    assert _late_shove(rest_hold=True, rest_min_tilt_deg=89)[1] is None


def test_rest_hold_needs_a_rest_speed_below_the_falling_speed():
    with pytest.raises(ValueError, match="rest_speed_mps"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, rest_hold=True, rest_speed_mps=2.0, fallen_speed_mps=1.0)


def _shoved_angles(direction: str, **env_kwargs) -> np.ndarray:
    """Actuated joint angles (deg) over the first 0.5 s of ``direction``'s T0 (100 Hz) under full
    alternating commands: what a policy that fights the hold would do."""
    env = FallEnv(FixedFalls(test_cases(direction)[:1]), 1, seed=0, **env_kwargs)
    td, angles = env.reset(), []
    for k in range(50):
        td = env.step(td.set("action", torch.full((1, 8), 1.0 if (k // 5) % 2 else -1.0)))
        angles.append(td["next", "actuator_pos"][0].numpy().copy())
        td = td["next"]
    return np.degrees(np.array(angles))


def test_a_fall_sensed_near_a_locked_axis_is_held_locked_whatever_the_policy_commands():
    """env.lock_directions: a left fall with left locked moves its joints as the locked baseline's
    (the same spring-damper through the motors), however the policy commands; a forward fall is
    not near left, so the same commands swing its joints."""
    locked = _zero_action_angles(actuation="locked")
    held = _shoved_angles("left", lock_directions=("left",))
    assert np.abs(held - locked).mean() < 3.0  # deg; measured 1.5
    free = _shoved_angles("forward", lock_directions=("left",))
    assert np.abs(free - _shoved_angles("forward")).max() < 1e-9
    assert np.abs(free - free[0]).max() > 20.0  # deg: the commands move the legs; measured 41


def test_the_pelvis_imu_senses_each_falls_direction_at_its_start():
    """The lock decides on the tilt's azimuth in the pelvis IMU's frame: every direction of the
    circle is read back within a degree, whatever the arms' pose, and locked exactly when within
    the half-width of a locked axis."""
    arms = test_cases("forward")[7].arms  # T_AS: the arms and abdomen away from T0's
    falls = [replace(test_cases("forward")[0], name=f"d{a}", direction_deg=float(a), tilt_deg=t, arms=arms, jitter=0.01)
             for a in range(0, 360, 15) for t in (5.0, 15.0)]
    env = FallEnv(FixedFalls(falls), len(falls), lock_directions=("left", "backward"), lock_halfwidth_deg=37.5, seed=0)
    env.reset()
    sensed = np.array([env.sensed_direction_deg(i) for i in range(len(falls))])
    wanted = np.array([f.direction_deg for f in falls])
    assert np.abs((sensed - wanted + 180.0) % 360.0 - 180.0).max() < 1.0
    near = [min(abs(f.direction_deg - 90.0), abs(f.direction_deg - 180.0)) < 37.5 for f in falls]
    assert env.locked_falls.tolist() == near


def test_lock_directions_are_fall_axes_and_the_half_width_an_angle():
    with pytest.raises(ValueError, match="valid choices"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, lock_directions=("sideways",))
    with pytest.raises(ValueError, match="lock_halfwidth_deg"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, lock_directions=("left",), lock_halfwidth_deg=0.0)


# ---- set-points (env.setpoint, not in the thesis) ---------------------------------------------

def _setpoint(**kwargs) -> SetpointConfig:
    return SetpointConfig(enabled=True, **kwargs)


def _nearest_end_deg(q_deg: np.ndarray, env: FallEnv) -> np.ndarray:
    """[J] the closest each actuated joint came to either of its range ends over ``q_deg`` [T, J]."""
    r = np.degrees(env.humanoid.actuated_ranges)
    return np.minimum(q_deg - r[:, 0], r[:, 1] - q_deg).min(axis=0)


def test_a_set_point_action_spans_each_range_shrunk_by_the_margin():
    h = Humanoid(load_model())
    servo = Servo(1, h.actuated_ranges, h.gear, _setpoint(margin_deg=5.0), 0.005)
    r = np.degrees(h.actuated_ranges)
    np.testing.assert_allclose(np.degrees(servo.targets(-np.ones(8))), r[:, 0] + 5.0)
    np.testing.assert_allclose(np.degrees(servo.targets(np.ones(8))), r[:, 1] - 5.0)
    np.testing.assert_allclose(np.degrees(servo.targets(np.zeros(8))), r.mean(axis=1))


def test_the_action_of_a_target_inverts_the_target_of_an_action():
    """``Servo.actions`` (where the action filter starts a fall) is ``targets``'s inverse inside the
    target range and clips outside it."""
    h = Humanoid(load_model())
    servo = Servo(1, h.actuated_ranges, h.gear, _setpoint(), 0.005)
    a = np.random.default_rng(0).uniform(-1, 1, 8)
    np.testing.assert_allclose(servo.actions(servo.targets(a)), a, atol=1e-12)
    np.testing.assert_allclose(servo.actions(h.actuated_ranges[:, 1] + 1.0), np.ones(8))


def test_a_relative_set_point_action_is_the_offset_from_the_falls_initial_pose():
    """``env.setpoint.relative``: action 0 holds each fall's own initial pose (clipped into the target
    range: the knee's -2 deg start to -7); an action moves the target by that share of the target
    range's width, so a knee that starts at its extension end still reaches full flexion."""
    h = Humanoid(load_model())
    servo = Servo(2, h.actuated_ranges, h.gear, _setpoint(relative=True), 0.005)
    q0 = np.radians([[-10, -20, -30, 5, -10, -20, -30, 5], [-5, 0, -2, 0, -5, 0, -2, 0]])
    for env in (0, 1):
        servo.reset(env, q0[env])
    np.testing.assert_allclose(servo.targets(np.zeros(8), 0), q0[0])
    np.testing.assert_allclose(np.degrees(servo.targets(np.zeros(8), 1))[[2, 6]], [-7.0, -7.0])
    np.testing.assert_allclose(servo.targets(np.full(8, 0.1), 0), q0[0] + 0.1 * (servo.high - servo.low))
    np.testing.assert_allclose(servo.targets(-np.ones(8), 1), servo.low)
    np.testing.assert_allclose(servo.targets(servo.actions(q0))[0], q0[0])  # every fall at once
    np.testing.assert_allclose(servo.actions(q0[0], 0), np.zeros(8), atol=1e-12)


def test_mirrored_set_point_actions_are_the_mirrored_targets():
    """The mirror augmentation and mirror averaging map actions with the joints' signed
    permutation; that is only right for set-points if the targets mirror the same way."""
    h = Humanoid(load_model())
    servo, mirror = Servo(1, h.actuated_ranges, h.gear, _setpoint(), 0.005), action_mirror(h)
    a = np.random.default_rng(0).uniform(-1, 1, 8)
    mirrored_action = mirror(torch.as_tensor(a)).numpy()
    mirrored_target = mirror(torch.as_tensor(servo.targets(a))).numpy()
    np.testing.assert_allclose(servo.targets(mirrored_action), mirrored_target, atol=1e-12)


def test_a_mid_range_set_point_keeps_the_joints_off_their_end_stops_where_no_torque_lets_them_reach_them():
    """Forward T0, 2 s at 100 Hz, action 0: as set-points (every target mid-range) no joint comes
    within 2 deg of an end it did not start at; as torques (freed joints) hips and ankles reach
    their ends. The knee starts at its extension end, so it is left out."""
    def nearest(**kwargs) -> np.ndarray:
        env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, seed=0, **kwargs)
        return _nearest_end_deg(np.degrees(_rollout(env, torch.zeros(1, 8), 200, "actuator_pos")), env)
    others = [j for j, name in enumerate(ACTUATED_JOINTS) if not name.startswith("knee")]
    assert nearest(setpoint=_setpoint())[others].min() > 2.0  # deg; measured 5.0 (hip abduction)
    assert nearest()[others].min() < 0.0  # measured -1.0: past the end, into the stiff limit


def test_the_set_point_rate_limit_bounds_how_fast_the_motors_move_the_joints():
    """Forward T0's first 0.3 s (before anything but the feet lands), every target jumped to its
    flexion end: the joints move at most about max_rate_radps; without the limit, at the motors'."""
    def peak(rate: float | None) -> float:
        env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, seed=0, setpoint=_setpoint(max_rate_radps=rate))
        return float(np.abs(_rollout(env, -torch.ones(1, 8), 30, "actuator_vel")).max())
    assert peak(2.0) < 2.5  # rad/s; measured 2.13
    assert peak(None) > 2 * peak(2.0)  # measured 12.1


def test_set_points_charge_the_actuation_cost_on_the_servo_command_not_the_target():
    """Eq. 4.7 charges the motor activation. A target far from the pose saturates the servo, so
    its cost is near the torque action's full -c4 x 8; the target itself is not what is charged."""
    env = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, seed=0, setpoint=_setpoint())
    env_torque = FallEnv(FixedFalls(test_cases("forward")[:1]), 1, seed=0)
    first_step = lambda e: e.step(e.reset().set("action", -torch.ones(1, 8)))["next", "reward_terms", "actuation"].item()
    cost, full = first_step(env), first_step(env_torque)
    c4 = env.weights.actuation
    assert full == pytest.approx(-8 * c4, rel=1e-5)
    assert -8 * c4 * 1.0001 <= cost < -8 * c4 * 0.5  # saturated in most joints at the first step


def test_set_points_and_a_hold_residual_exclude_each_other():
    with pytest.raises(ValueError, match="hold_residual and setpoint"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, hold_residual=0.5, setpoint=_setpoint())


def test_a_margin_that_leaves_no_target_range_is_rejected():
    with pytest.raises(ValueError, match="margin_deg=15"):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, setpoint=_setpoint(margin_deg=15.0))


@pytest.mark.parametrize("joint,start_deg", [(KNEE, -150.0), (HIP_Y, -100.0)])
def test_full_torque_on_a_free_joint_stays_within_the_firmware_speed_limit(joint, start_deg):
    _, qd, _ = _weightless_push(joint, start_deg, 0.5, 1e-3, firmware=MotorConfig(speed_limit_radps=4.0))
    assert np.abs(qd).max() > 3.5  # it did spin up
    assert np.abs(qd).max() <= 4.0 + 0.5  # rad/s; measured 4.42 (knee) and 4.29 (hip): the cut acts once per 1 ms physics step


def test_a_speed_limit_band_keeps_a_light_foot_from_chattering_past_the_limit():
    """The ankle driven at 41 Nm (the firmware candidate's command in T0) in the air at 1 kHz: cut
    at 6 rad/s, one step of drive spins the light foot about 1 rad/s past the limit before the next
    cut; fading the drive over 1 rad/s below the limit holds it there."""
    cut = MotorConfig(speed_limit_radps=6.0)
    _, qd_cut, _ = _weightless_push(ANKLE, -45.0, 0.2, 1e-3, firmware=cut, torque=0.41)
    _, qd_band, _ = _weightless_push(ANKLE, -45.0, 0.2, 1e-3, firmware=replace(cut, speed_limit_band_radps=1.0),
                                     torque=0.41)
    assert qd_cut.max() > 7.0  # rad/s; measured 7.76
    assert 5.5 < qd_band.max() <= 6.1  # measured 6.00


def _pushed_into_a_soft_end(timestep: float, **motor) -> np.ndarray:
    """The ankle driven at 70 % of its torque into its 8 deg soft end (the backward firmware run's
    seed 0 does this from 0.17 s to 0.62 s of T_F+); its speed over the last 0.3 s of 0.6."""
    firmware = MotorConfig(soft_end_deg=8.0, speed_limit_radps=6.0, speed_limit_band_radps=2.0, **motor)
    _, qd, _ = _weightless_push(ANKLE, -30.0, 0.6, timestep, firmware=firmware, torque=-0.7)
    return qd[-int(round(0.3 / timestep)):]


def test_a_soft_end_band_brings_an_ankle_pushed_into_its_soft_end_to_rest_where_the_cut_chatters():
    """At 1 kHz the cut at the soft end is a switch in the angle: full drive outside, the spring
    inside, and the foot crosses it back and forth (the shaking E4 reads); fading the drive over
    2 deg outside the soft end lets it come to rest there."""
    assert _pushed_into_a_soft_end(1e-3).std() > 0.5  # rad/s; measured 0.96
    assert _pushed_into_a_soft_end(1e-3, soft_end_band_deg=2.0).std() < 0.05  # measured 0.001


def test_at_the_trainings_5_ms_a_soft_end_band_with_light_damping_settles_where_the_default_swings():
    """At 5 ms the soft end's explicit damping is stable only below about 2 x inertia / timestep
    (about 7 Nms/rad for the foot): the default cut with 10 Nms/rad swings the foot by degrees, a
    2 deg band with 5 Nms/rad holds it still."""
    assert _pushed_into_a_soft_end(5e-3).std() > 5.0  # rad/s; measured 9.5
    assert _pushed_into_a_soft_end(5e-3, soft_end_band_deg=2.0, limit_damping_nms_per_rad=5.0).std() < 0.05  # 0.004


def test_an_implicit_brake_holds_a_light_foot_where_a_strong_explicit_one_oscillates():
    """A full-torque ankle in the air at the training's 5 ms under a 3 rad/s limit with a 100 Nms/rad
    brake: computed from the step's starting speed the brake overshoots and the foot swings back
    and forth; as implicit joint damping it settles at the limit."""
    strong = MotorConfig(speed_limit_radps=3.0, limit_damping_nms_per_rad=100.0)
    _, qd_explicit, _ = _weightless_push(ANKLE, -30.0, 0.5, 5e-3, firmware=strong)
    _, qd_implicit, _ = _weightless_push(ANKLE, -30.0, 0.5, 5e-3, firmware=replace(strong, implicit_brake=True))
    assert qd_explicit[50:].std() > 5.0  # rad/s over the last 0.25 s; measured 13.2
    assert qd_implicit[50:].std() < 0.5  # measured 0.05


def test_firmware_end_stops_hold_a_full_torque_push_short_of_the_range_end():
    """The knee driven at full torque toward its extension end from deep flexion: without firmware
    limits it reaches the end (the test above); with 8 deg soft ends it stops inside them."""
    q, _, (_, high) = _weightless_push(KNEE, -60.0, 1.0, 1e-3, firmware=MotorConfig(soft_end_deg=8.0))
    assert np.degrees(high - q.max()) > 5.0  # deg short of the end; measured 7.0


def test_a_joint_kinds_own_soft_end_stops_it_further_from_its_range_end():
    """``soft_end_deg_by_joint`` (e.g. the knees' full flexion, which body weight pushes through 8
    deg): the knee's own 20 deg soft end holds the push above further from the end than 8 deg do."""
    firmware = MotorConfig(soft_end_deg=8.0, soft_end_deg_by_joint={"knee": 20.0})
    q, _, (_, high) = _weightless_push(KNEE, -60.0, 1.0, 1e-3, firmware=firmware)
    assert np.degrees(high - q.max()) > 15.0  # deg short of the end; measured 17.9 (8 deg: 7.0)


def test_firmware_limits_leave_a_command_inside_them_alone():
    h = Humanoid(load_model())
    limits = FirmwareLimits(1, h.actuated_ranges, h.gear, MotorConfig(speed_limit_radps=5.0, soft_end_deg=8.0))
    q0 = h.actuated_ranges.mean(axis=1)
    limits.reset(0, q0)
    command = np.linspace(-1.0, 1.0, len(ACTUATED_JOINTS))
    np.testing.assert_array_equal(limits.command(0, command, q0, np.full(len(ACTUATED_JOINTS), 4.0)), command)


@pytest.mark.parametrize("motor,match", [({"speed_limit_radps": 0.0}, "speed_limit_radps"),
                                         ({"soft_end_deg": 16.0}, "soft_end_deg"),
                                         ({"soft_end_deg": 8.0, "soft_end_deg_by_joint": {"kne": 12.0}}, "valid kinds"),
                                         ({"limit_damping_nms_per_rad": -1.0}, "limit_damping"),
                                         ({"speed_limit_radps": 4.0, "speed_limit_band_radps": 4.0}, "band"),
                                         ({"soft_end_band_deg": 2.0}, "soft_end_band_deg"),
                                         ({"soft_end_deg": 8.0, "soft_end_band_deg": -1.0}, "soft_end_band_deg")])
def test_firmware_limits_that_cannot_hold_are_rejected(motor, match):
    with pytest.raises(ValueError, match=match):
        FallEnv(FixedFalls(test_cases("forward")[:1]), 1, motor=MotorConfig(**motor))


def test_firmware_switched_off_is_the_bare_motors_and_switched_on_the_limits():
    """``FallEnv.set_firmware`` (``train.firmware_from_steps``): off, a fall under full torque moves
    exactly as with no limits configured; switched back on, the driven joints keep the speed limit."""
    firmware = MotorConfig(speed_limit_radps=5.0, speed_limit_band_radps=1.0, soft_end_deg=8.0)

    def env(motor):
        return FallEnv(FixedFalls(test_cases("forward")[:1]), 1, control_hz=1000.0, substeps=1, seed=0, motor=motor)

    bare = _rollout(env(MotorConfig()), torch.ones(1, 8), 150, "actuator_pos")
    off = env(firmware)
    off.set_firmware(False)
    np.testing.assert_array_equal(_rollout(off, torch.ones(1, 8), 150, "actuator_pos"), bare)
    off.set_firmware(True)
    assert np.abs(_rollout(off, torch.ones(1, 8), 150, "actuator_vel")[:, ANKLE]).max() < 5.5  # measured 5.09
    assert np.abs(_rollout(env(MotorConfig()), torch.ones(1, 8), 150, "actuator_vel")[:, ANKLE]).max() > 7.0  # 7.31

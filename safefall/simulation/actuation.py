"""The exoskeleton's motors between the policy's (filtered) command and the joint torque (R3, 4.1.3).

The thesis models a motor as an ideal torque source: torque = gear x action, at any joint speed.
No drive moves like that: an electric motor's torque falls as it spins up, to zero at its
no-load speed (back-EMF). safefall's motor, applied at every physics step after the 30 Hz lag of
``ActionLowPass``:

1. **Delay** (off by default; the thesis's future work, chapter 7): the command reaches the motor
   ``env.actuation_delay_ms`` later, a whole number of physics steps.
2. **Output noise** (off by default; chapter 7): Gaussian torque noise with standard deviation
   ``env.output_noise`` x peak torque, clipped to the peak.
3. **Torque-speed envelope** (on by default): the linear envelope of a DC motor behind a gear.
   Driving *with* the joint's motion, at most ``peak x (1 - |w| / w0)`` is available (zero at
   and above the no-load speed w0); braking *against* the motion, the full peak torque is. So a
   motor cannot push a joint beyond w0, while passive dynamics (gravity, impacts) still can.

Peak torques are the MJCF's gears (Table 4.1). The no-load speed is one number for every joint:
all powered joints of the Symbitron exoskeleton are driven by the same rotary actuator (a 1.25 kg,
100 mm x 70 mm unit; Wearable Robotics Lab, University of Twente, "Symbitron exoskeleton",
wearableroboticslab.nl). Neither that source nor the thesis (which cites Rampeltshammer et al.
2020 for the 30 Hz torque bandwidth) gives the actuator's speed, so w0 = 10 rad/s is a documented
choice: the output speed of a brushless motor of ~10,000 rpm behind a ~100:1 harmonic drive, the
drive class of exoskeleton joints of this torque; it lies between the knee's peak speed in
walking (about 6-7 rad/s) and in sprinting (about 20 rad/s), see ``safefall.reporting.rubric``. Change it
with ``env.motor.no_load_speed_radps``.

**Set-points** (``env.setpoint.enabled``, not in the thesis, off by default). The thesis's action
is each motor's torque. With set-points it is each actuated joint's target angle instead, and a
joint servo (proportional-derivative, ``stiffness_nm_per_rad`` / ``damping_nms_per_rad``) turns
it into the motor command before the delay, noise and envelope above: an action in [-1, 1] spans
the joint's range shrunk by ``margin_deg`` at both ends, so no command drives a joint into its end
stop, and ``max_rate_radps`` (optional) limits how fast the target may move. With ``relative``
the action is the target's offset from the fall's initial pose instead, so action 0 holds the
pose (as with legged robots' "default pose + scaled action"); absolute action 0 is mid-range, a
half squat, where a freshly initialised policy's mean action (near 0) sends every joint.
Exoskeleton joints are position-controlled this way in practice, and a policy that outputs
set-points learns smoother, more robust legged motion than one that outputs torques (Peng & van
de Panne 2017, "Learning locomotion skills using DeepRL: does the choice of action space
matter?", SCA). It is
issue 17's lever against E5's end stops: torque policies hold the ankles at +50 deg
(docs/experiments.md, "Forward: where E5's 2.0 comes from"). The default gains are the scripted
squat's that scores E5 3 (tests/test_rubric.py): saturation at 0.23-0.33 rad of error, and
speed settling at ``stiffness / damping`` = 10 rad/s per rad of error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Optional

import numpy as np

from safefall.simulation.model import ACTUATED_JOINTS

#: each actuated joint's kind (a name in ACTUATED_JOINTS is its kind and its side), and the kinds: soft_end_deg_by_joint's keys
JOINT_KIND: tuple[str, ...] = tuple(name.rsplit("_", 1)[0] for name in ACTUATED_JOINTS)
JOINT_KINDS: tuple[str, ...] = tuple(dict.fromkeys(JOINT_KIND))


@dataclass
class MotorConfig:
    """``env.motor``: the torque-speed envelope of the 8 exoskeleton motors."""

    envelope: bool = True  # limit torque by joint speed (off: the thesis's ideal torque source)
    no_load_speed_radps: float = 10.0  # joint speed at which a motor's torque reaches zero (see safefall/simulation/actuation.py)
    speed_limit_radps: Optional[float] = None  # not in the thesis: firmware speed limit; past it a motor does not drive its joint and brakes the excess (limit_damping); null = off
    soft_end_deg: Optional[float] = None  # not in the thesis: firmware end stops this far inside each range end; there a motor does not drive toward the end and pushes back (limit_stiffness, limit_damping); null = off
    soft_end_deg_by_joint: dict[str, Optional[float]] = field(default_factory=lambda: dict.fromkeys(JOINT_KINDS))  # not in the thesis: a joint kind's own soft end stops (both legs) in place of soft_end_deg, e.g. env.motor.soft_end_deg_by_joint.knee=12; needs soft_end_deg; null = soft_end_deg
    limit_stiffness_nm_per_rad: float = 1000.0  # firmware end stop: torque per rad inside it
    limit_damping_nms_per_rad: float = 10.0  # firmware end stop and speed limit: torque per rad/s toward the end, or past the speed limit (30-100 made the feet swing at 8-12 rad/s at a 3 rad/s limit: docs/model.md)
    soft_end_band_deg: float = 0.0  # not in the thesis: the drive toward a range end fades linearly to zero over this band outside each soft end stop, as speed_limit_band_radps fades it below the speed limit; 0 = cut at the soft end, which chatters (an ankle pushed into it at 1 kHz crosses it back and forth at about 1 rad/s: tests/test_actuation.py); needs soft_end_deg
    speed_limit_band_radps: float = 0.0  # not in the thesis: the drive with the motion fades linearly to zero over this band below speed_limit_radps, as the envelope fades at the no-load speed; 0 = cut at the limit, which chatters (one 1 ms step of drive spins a light foot 1 rad/s past it)
    implicit_brake: bool = False  # not in the thesis: brake past the speed limit as joint damping, which MuJoCo's Euler integrator treats implicitly (stable at any damping), capped at the motor's peak torque; off = a torque from the step's starting speed, which makes the light feet oscillate above about 10 Nms/rad at 5 ms

    #: the values that switch the firmware limits off (train.firmware_from_steps trains on them first)
    FIRMWARE_OFF: ClassVar[dict] = {"speed_limit_radps": None, "soft_end_deg": None, "speed_limit_band_radps": 0.0,
                                    "soft_end_deg_by_joint": dict.fromkeys(JOINT_KINDS), "soft_end_band_deg": 0.0}

    @property
    def has_firmware(self) -> bool:
        """Whether any firmware limit is on (a speed limit or soft end stops)."""
        return self.speed_limit_radps is not None or self.soft_end_deg is not None


@dataclass
class SetpointConfig:
    """``env.setpoint``: the action as joint target angles through a servo (module docstring).

    The action filter (``env.lowpass_cutoff_hz``) starts each fall at the initial pose's targets
    (``FallEnv.hold_actions``). Until 2026-12-24 it started at zero, which here is mid-range
    targets: at 4.8 Hz the knees left the initial pose by about 15 deg in the first 100 ms where
    the policy asked to hold it (5.5 deg unfiltered, the 5 deg margin from the knee's extension-end
    start; docs/experiments.md). Under ``relative`` the action that holds the pose is 0."""

    enabled: bool = False  # not in the thesis: the action is each actuated joint's target angle, a PD servo makes the torque; off = the thesis's torque action
    margin_deg: float = 5.0  # targets span each joint's range shrunk by this at both ends (the rubric's E5 margin)
    stiffness_nm_per_rad: float = 300.0  # servo torque per rad of target error (the E5 squat's, tests/test_rubric.py)
    damping_nms_per_rad: float = 30.0  # servo torque per rad/s of joint speed
    max_rate_radps: Optional[float] = None  # fastest the target may move (rad/s), from the initial pose; null = as fast as the action
    relative: bool = False  # action 0 is the fall's initial pose (target = q0 + action x the target range's width, clipped to it) instead of mid-range


class Servo:
    """The set-point servo of N falls' actuated joints: action in [-1, 1] -> target angle in each
    range shrunk by ``margin`` -> command (fraction of peak torque) by PD control, once per
    physics step. ``ranges`` [J, 2] and ``gear`` [J] are the joints' range ends (rad) and peak
    torques (Nm)."""

    def __init__(self, num_envs: int, ranges: np.ndarray, gear: np.ndarray, cfg: SetpointConfig,
                 timestep_s: float):
        margin = np.radians(cfg.margin_deg)
        width = ranges[:, 1] - ranges[:, 0]
        if margin < 0 or np.any(2 * margin >= width):
            raise ValueError(f"env.setpoint.margin_deg={cfg.margin_deg} must be >= 0 and leave every joint some "
                             f"range: below {np.degrees(width.min()) / 2:g} deg (half the narrowest range)")
        if cfg.stiffness_nm_per_rad <= 0 or cfg.damping_nms_per_rad < 0:
            raise ValueError(f"env.setpoint needs stiffness_nm_per_rad > 0 and damping_nms_per_rad >= 0, got "
                             f"{cfg.stiffness_nm_per_rad} and {cfg.damping_nms_per_rad}")
        if cfg.max_rate_radps is not None and cfg.max_rate_radps <= 0:
            raise ValueError(f"env.setpoint.max_rate_radps must be positive or null (no limit), got {cfg.max_rate_radps}")
        self.low, self.high = ranges[:, 0] + margin, ranges[:, 1] - margin
        self.kp = cfg.stiffness_nm_per_rad / gear  # fraction of peak torque per rad
        self.kd = cfg.damping_nms_per_rad / gear
        self.max_step = None if cfg.max_rate_radps is None else float(cfg.max_rate_radps) * timestep_s
        self.relative = bool(cfg.relative)
        self.target = np.zeros((num_envs, len(gear)))  # the (rate-limited) target of each fall
        self.origin = np.zeros((num_envs, len(gear)))  # each fall's initial pose, in the target range: action 0 under ``relative``

    def reset(self, env: int, q0: np.ndarray) -> None:
        """A new fall: the target starts at the initial pose (inside the target range)."""
        self.target[env] = self.origin[env] = np.clip(q0, self.low, self.high)

    def targets(self, action: np.ndarray, env: int | None = None) -> np.ndarray:
        """Target angles (rad) of actions in [-1, 1] of fall ``env`` (None: actions [N, J] of every
        fall): affine onto [low, high]; under ``relative``, the fall's initial pose plus the action
        times the target range's width, clipped to it (so every target stays reachable from a
        start at a range end, the knee's)."""
        action = np.clip(action, -1.0, 1.0)
        if not self.relative:
            return self.low + 0.5 * (action + 1.0) * (self.high - self.low)
        origin = self.origin if env is None else self.origin[env]
        return np.clip(origin + action * (self.high - self.low), self.low, self.high)

    def actions(self, q: np.ndarray, env: int | None = None) -> np.ndarray:
        """The actions of fall ``env`` (None: [N, J], every fall) whose targets are the angles ``q``
        (rad), clipped into the target range: the inverse of :meth:`targets`, which the action
        filter starts a fall from (the initial pose)."""
        q = np.clip(q, self.low, self.high)
        if not self.relative:
            return np.clip(2.0 * (q - self.low) / (self.high - self.low) - 1.0, -1.0, 1.0)
        origin = self.origin if env is None else self.origin[env]
        return np.clip((q - origin) / (self.high - self.low), -1.0, 1.0)

    def command(self, env: int, goal: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """This physics step's motor command (fraction of peak torque, clipped to [-1, 1]) of fall
        ``env`` toward ``goal`` (rad, :meth:`targets` of the control step's filtered action), at joint
        angles ``q`` and speeds ``qd``."""
        if self.max_step is None:
            self.target[env] = goal
        else:
            self.target[env] += np.clip(goal - self.target[env], -self.max_step, self.max_step)
        return np.clip(self.kp * (self.target[env] - q) - self.kd * qd, -1.0, 1.0)


class FirmwareLimits:
    """Software limits of N falls' actuated joints, inside the mechanical ones (``env.motor``'s
    ``speed_limit_radps`` and ``soft_end_deg``; not in the thesis, off by default).

    Exoskeleton drives run such limits in firmware: the mechanical end stops and the motors'
    no-load speed bound what the hardware can do, software end stops and a speed limit keep a
    controller away from them. Here they are issue 17's lever against E5 that a torque policy
    cannot trade off: the range-end and joint-speed costs (``env.reward``) were weighed against
    the head and lost (docs/experiments.md). Once per physics step, on the command (fraction of
    peak torque) after the policy and before the torque-speed envelope:

    * inside a soft end (the last ``soft_end_deg`` of a range, or half a joint's starting distance
      from that end where that is less: the rubric's E5 rule, so standing's hip adduction 5 deg
      from its end is not pushed) the command toward the end is cut to zero and a spring-damper
      (``limit_stiffness`` per rad of depth, ``limit_damping`` per rad/s toward the end) pushes
      back. A joint that starts at an end (the knee at -2 deg) is pushed there only past the end.
      ``soft_end_deg_by_joint`` gives one kind of joint (``JOINT_KINDS``) its own depth instead.
      The cut at the soft end is a switch in the joint angle: a joint pushed into it crosses it back
      and forth every few physics steps (full drive outside, spring inside), which E4 reads as
      shaking. With ``soft_end_band_deg`` the drive toward the end fades linearly to zero over that
      band outside the soft end instead, so the joint comes to rest on it.
    * past ``speed_limit_radps`` the command with the motion is cut to zero and ``limit_damping``
      per rad/s of excess brakes it; gravity and impacts can still spin a joint past the limit.
      With ``speed_limit_band_radps`` the command with the motion fades linearly to zero over that
      band below the limit instead of being cut at it: at 1 kHz, one step of uncut drive spins a
      light foot about 1 rad/s past the limit (``tests/test_actuation.py``).

    The brake is a torque computed from the physics step's starting speed. Explicit damping of a
    light body is stable only below about ``2 x inertia / timestep``: the foot with its armature,
    at the training's 5 ms, near 10 Nms/rad, so a stronger brake makes the feet oscillate instead
    of slowing them. With ``implicit_brake`` the brake is joint damping instead (``damping`` and
    ``bias``, which the env writes into ``dof_damping`` and ``qfrc_applied`` every physics step):
    MuJoCo's Euler integrator integrates damping implicitly, at the step's end speed, so it is
    stable at any value. Its torque, ``damping x (speed - limit)``, is capped at what the motor
    has left after the (braking) command: ``peak x (1 - |command|)``. The brake is the motor's,
    but it is not in ``ctrl`` (nor the actuator force the rubric reads, nor Eq. 4.7's cost).
    """

    def __init__(self, num_envs: int, ranges: np.ndarray, gear: np.ndarray, cfg: MotorConfig):
        if cfg.speed_limit_radps is not None and cfg.speed_limit_radps <= 0:
            raise ValueError(f"env.motor.speed_limit_radps must be positive or null (off), got {cfg.speed_limit_radps}")
        width = ranges[:, 1] - ranges[:, 0]
        by_joint = {kind: deg for kind, deg in (cfg.soft_end_deg_by_joint or {}).items() if deg is not None}
        unknown = sorted(set(by_joint) - set(JOINT_KINDS))
        if unknown:
            raise ValueError(f"env.motor.soft_end_deg_by_joint: unknown joint kind(s) {unknown}; valid kinds: "
                             f"{list(JOINT_KINDS)}")
        if cfg.soft_end_band_deg < 0 or (cfg.soft_end_band_deg > 0 and cfg.soft_end_deg is None):
            raise ValueError(f"env.motor.soft_end_band_deg must be >= 0, and needs env.motor.soft_end_deg (the soft ends "
                             f"it fades the drive toward) set; got {cfg.soft_end_band_deg} with soft_end_deg "
                             f"{cfg.soft_end_deg}")
        if by_joint and cfg.soft_end_deg is None:
            raise ValueError("env.motor.soft_end_deg_by_joint needs env.motor.soft_end_deg (the other joints' soft "
                             f"ends) set; got soft_end_deg null and soft_end_deg_by_joint {by_joint}")
        checks = [("soft_end_deg", cfg.soft_end_deg, width.min())] + [  # (key, deg, narrowest range it applies to)
            (f"soft_end_deg_by_joint.{kind}", deg, min(w for w, k in zip(width, JOINT_KIND) if k == kind))
            for kind, deg in by_joint.items()]
        for key, deg, narrowest in checks:
            if deg is not None and not 0 < np.radians(deg) < narrowest / 2:
                raise ValueError(f"env.motor.{key} must be positive and below {np.degrees(narrowest) / 2:g} deg "
                                 f"(half the narrowest range it applies to), or null (off), got {deg}")
        if cfg.speed_limit_band_radps < 0 or (cfg.speed_limit_radps is not None
                                              and cfg.speed_limit_band_radps >= cfg.speed_limit_radps):
            raise ValueError(f"env.motor.speed_limit_band_radps must be >= 0 and below speed_limit_radps "
                             f"({cfg.speed_limit_radps}), got {cfg.speed_limit_band_radps}")
        if cfg.limit_stiffness_nm_per_rad < 0 or cfg.limit_damping_nms_per_rad < 0:
            raise ValueError(f"env.motor.limit_stiffness_nm_per_rad and limit_damping_nms_per_rad must be >= 0, got "
                             f"{cfg.limit_stiffness_nm_per_rad} and {cfg.limit_damping_nms_per_rad}")
        self.speed = None if cfg.speed_limit_radps is None else float(cfg.speed_limit_radps)
        self.end = None if cfg.soft_end_deg is None else np.radians(  # per actuated joint (rad)
            [float(by_joint.get(kind, cfg.soft_end_deg)) for kind in JOINT_KIND])
        self.ranges = ranges
        self.k = cfg.limit_stiffness_nm_per_rad / gear  # fraction of peak torque per rad
        self.d = cfg.limit_damping_nms_per_rad / gear
        self.low, self.high = np.tile(ranges[:, 0], (num_envs, 1)), np.tile(ranges[:, 1], (num_envs, 1))
        self.implicit = bool(cfg.implicit_brake) and self.speed is not None
        self.band = float(cfg.speed_limit_band_radps)
        self.end_band = np.radians(float(cfg.soft_end_band_deg))
        self.gear = gear
        self.damping = np.zeros((num_envs, len(gear)))  # implicit brake: joint damping (Nms/rad) this physics step
        self.bias = np.zeros((num_envs, len(gear)))  # and the torque (Nm) that makes it brake the excess only

    def reset(self, env: int, q0: np.ndarray) -> None:
        """A new fall from joint angles ``q0``: each soft end, narrowed for a joint that starts near it."""
        if self.end is None:
            return
        lo, hi = self.ranges[:, 0], self.ranges[:, 1]
        self.low[env] = lo + np.minimum(self.end, np.maximum(q0 - lo, 0.0) / 2)
        self.high[env] = hi - np.minimum(self.end, np.maximum(hi - q0, 0.0) / 2)

    def command(self, env: int, command: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The command of fall ``env`` within the limits, at joint angles ``q`` and speeds ``qd``."""
        if self.end is not None:
            over_hi, over_lo = q - self.high[env], self.low[env] - q
            if self.end_band > 0:  # fade the drive toward an end over the band outside its soft end
                lo, hi = self.ranges[:, 0], self.ranges[:, 1]  # not where a joint starts at the end (no soft end there)
                fade_hi = np.where(self.high[env] < hi, np.clip(-over_hi / self.end_band, 0.0, 1.0), 1.0)
                fade_lo = np.where(self.low[env] > lo, np.clip(-over_lo / self.end_band, 0.0, 1.0), 1.0)
                command = command * np.where(command > 0, fade_hi, fade_lo)
            push_hi = np.minimum(command, 0.0) - self.k * over_hi - self.d * np.maximum(qd, 0.0)
            push_lo = np.maximum(command, 0.0) + self.k * over_lo + self.d * np.maximum(-qd, 0.0)
            command = np.where(over_hi > 0, push_hi, np.where(over_lo > 0, push_lo, command))
        if self.speed is not None:
            excess = np.abs(qd) - self.speed
            if self.band > 0:  # fade the drive with the motion over the band below the limit
                fade = np.clip(-excess / self.band, 0.0, 1.0)
                command = np.where(command * qd > 0, command * fade, command)
            braked = np.where(command * qd > 0, 0.0, command)
            if self.implicit:  # joint damping d: torque -d x (end speed - limit), at most what the motor has left
                command = np.clip(np.where(excess > 0, braked, command), -1.0, 1.0)
                room = self.gear * (1.0 - np.abs(command))
                d = np.where(excess > 0, np.minimum(self.d * self.gear, room / np.maximum(excess, 1e-9)), 0.0)
                self.damping[env], self.bias[env] = d, d * self.speed * np.sign(qd)
                return command
            command = np.where(excess > 0, braked - np.sign(qd) * self.d * excess, command)
        return np.clip(command, -1.0, 1.0)


def torque_speed_limits(speed: np.ndarray, no_load_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest command (fraction of peak torque) a motor can deliver at joint speed
    ``speed`` (rad/s): the linear DC-motor envelope, full torque when braking."""
    available = np.clip(1.0 - np.abs(speed) / no_load_speed, 0.0, 1.0)
    high = np.where(speed > 0.0, available, 1.0)
    low = np.where(speed < 0.0, -available, -1.0)
    return low, high


class Motors:
    """Delay, envelope and noise of N falls' 8 motors; ``command`` runs once per physics step.

    ``delay_steps`` physics steps of delay; ``noise_std`` as a fraction of peak torque; ``rng``
    is the env's generator (so a seed reproduces the noise)."""

    def __init__(self, num_envs: int, num_motors: int, *, envelope: bool = True, no_load_speed: float = 10.0,
                 delay_steps: int = 0, noise_std: float = 0.0, rng: np.random.Generator | None = None):
        if no_load_speed <= 0:
            raise ValueError(f"no-load speed must be positive, got {no_load_speed} rad/s")
        if delay_steps < 0 or noise_std < 0:
            raise ValueError(f"delay and output noise must be >= 0, got {delay_steps} steps and {noise_std}")
        self.envelope = envelope
        self.no_load_speed = float(no_load_speed)
        self.delay_steps = int(delay_steps)
        self.noise_std = float(noise_std)
        self.rng = rng
        self._pending = np.zeros((num_envs, max(self.delay_steps, 1), num_motors))
        self._head = np.zeros(num_envs, dtype=np.int64)

    def reset(self, envs: np.ndarray) -> None:
        """A new fall: nothing is in flight to its motors."""
        self._pending[envs] = 0.0
        self._head[envs] = 0

    def command(self, env: int, command: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """The control (fraction of peak torque, MuJoCo's ``ctrl``) fall ``env``'s motors apply this
        physics step, given the command sent now and the joints' speeds."""
        if self.delay_steps:
            k = self._head[env]
            out = self._pending[env, k].copy()
            self._pending[env, k] = command
            self._head[env] = (k + 1) % self.delay_steps
            command = out
        if self.noise_std > 0.0:
            command = np.clip(command + self.rng.normal(0.0, self.noise_std, command.shape), -1.0, 1.0)
        if self.envelope:
            low, high = torque_speed_limits(speed, self.no_load_speed)
            command = np.clip(command, low, high)
        return command


def delay_steps(delay_ms: float, timestep_s: float) -> int:
    """The delay in physics steps; it must be a whole number of them (clear error otherwise)."""
    if delay_ms < 0:
        raise ValueError(f"env.actuation_delay_ms must be >= 0, got {delay_ms}")
    steps = delay_ms * 1e-3 / timestep_s
    if abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"env.actuation_delay_ms={delay_ms} is not a whole number of physics steps of "
                         f"{timestep_s * 1e3:g} ms; choose a multiple of {timestep_s * 1e3:g} ms")
    return int(round(steps))

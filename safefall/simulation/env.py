"""``FallEnv``: N independent falls of the exoskeleton humanoid stepped together, as a TorchRL env.

The env joins the physics (``safefall.simulation.model``) and the task: initial fall states
(``safefall.simulation.falls``), the reward terms (``safefall.simulation.reward``) and impact measurement
(``safefall.simulation.impacts``). What the thesis layers on top (action low-pass filter, observation
assembly, mass randomisation, input noise) lives in ``safefall.simulation.transforms``.

* Batched from the start: ``batch_size=[N]``, one ``MjModel``/``MjData`` pair per fall (mass and
  spring references are model fields and differ per fall). Partial resets via ``"_reset"``.
* One control step = ``substeps`` physics steps of ``1 / (control_hz * substeps)`` s each:
  100 Hz x 2 (5 ms) in training, 1000 Hz x 1 (1 ms) for the test cases (section 4.2).
* Episodes last ``episode_s`` (2 s, section 4.1.2) and end *truncated*; nothing terminates a fall
  early, so ``terminated`` is always False.
* ``actuation="motors"``: the 8 motors, torque = gear x action through ``safefall.simulation.actuation``'s
  motor model (torque-speed envelope, optional delay and output noise), every physics step. With
  ``setpoint`` (``SetpointConfig.enabled``, not in the thesis, off by default) the action is each
  actuated joint's target angle instead, and ``actuation.Servo`` turns it into the command;
  Eq. 4.7's actuation cost then charges that command (its mean over the control step).
  ``actuation="locked"``: the state of the art baseline, the motors removed and the actuated
  joints held at their initial pose by ``HOLD_STIFFNESS`` / ``HOLD_DAMPING`` (75 Nm/rad,
  2.5 Nms/rad, section 4.2); actions are ignored.
* ``hold_residual`` (not in the thesis, 0 = off): the motors also produce that fraction of the
  locked baseline's spring-damper about the initial pose, added to the agent's filtered command
  before the motor model, so the action is a residual on the locked hold (residual policy
  learning, Silver et al. 2018) and a zero action is the locked baseline within the motors'
  torque-speed envelope.
* ``rest_hold`` (not in the thesis, off by default): once the fall is over, the exoskeleton holds
  still. The torso IMU's velocity, a sensor the policy reads, decides it: after it has exceeded
  ``fallen_speed_mps`` (the pilot is falling) and then stayed below ``rest_speed_mps`` (the
  rubric's rest speed) for ``rest_dwell_s`` (with ``rest_rate_radps``, its gyro also below that; with ``rest_min_tilt_deg``, the torso tilted at
  least that far from upright, the pilot lying), the motors hold the joint angles of that moment with the locked
  baseline's spring-damper, within the motor envelope, and the policy's actions are ignored to the
  episode's end. A real exoskeleton's fall state machine would do the same; the late leg swings
  into end stops that E4 reads as jitter after rest (docs/experiments.md) are the policy's.
* ``lock_directions`` (not in the thesis, empty = off): a fall whose direction, read at its start
  from the pelvis IMU's gravity reading (the azimuth of the tilt in the pelvis frame, what a fall
  detector sees), lies within ``lock_halfwidth_deg`` of one of these axes is held by the locked
  baseline's spring-damper about its initial pose, through the motors and within their envelope,
  for the whole fall; the policy's actions are ignored. A fall state machine that hands the falls
  where locking is safest (sideways: Qiu et al.'s locked exoskeleton, issue 18's sweep) to the
  state of the art and the others to the policy.
* The fall's total mass comes from its ``FallSpec`` (the sampler draws it, 4.1.2 item 4) and is
  set in one place, ``set_total_mass``; the ``mass`` observation is that total (kg), read back
  with ``mj_getTotalmass``.
* Randomness comes only from ``self.rng`` (numpy), seeded in ``_set_seed``; transforms that
  randomise draw from it too.

Every output of a step is declared once, in ``OUTPUTS`` (key and width); the specs, the step
buffer's columns and the TensorDict all derive from it. Observations are read after each
control step: joint angles and velocities are current; the IMU
readings are MuJoCo's sensors from the last physics step's forward pass (one physics step old,
as with ``mj_step``); ``actuator_torque`` is the torque applied during that step.
"""

from __future__ import annotations

import copy
from typing import Sequence

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from safefall.simulation import reward as R
from safefall.simulation.actuation import FirmwareLimits, MotorConfig, Motors, Servo, SetpointConfig, delay_steps
from safefall.simulation.falls import DIRECTIONS, FallSource, FallSpec, nearest_axis
from safefall.simulation.impacts import ImpactRecorder
from safefall.simulation.model import (ACTUATED_JOINTS, BODY_PARTS, COCONTRACTED_JOINTS, HOLD_DAMPING, HOLD_STIFFNESS,
                            IMPACT_CATEGORIES, IMU_SITES, PART_NAMES, Humanoid, PhysicsConfig, load_model)

ACTUATIONS = ("motors", "locked")
#: Observation entries the policy sees, in the order ObservationAssembly concatenates them (4.1.4).
POLICY_OBSERVATION_KEYS: tuple[str, ...] = (
    "actuator_pos", "actuator_vel", "actuator_torque", "mass",
    "imu_accel", "imu_gyro", "imu_velocity", "imu_gravity",
)
#: ``lock_directions``'s default half-width (deg): the sweep's bins 60-120 deg about left and 240-300 about right.
LOCK_HALFWIDTH_DEG = 37.5
#: Opt-in extra input, not in the thesis (``env.observe_arms``): the co-contracted upper body's
#: joint angles (rad), which the exoskeleton's own sensors cannot see. Appended after the
#: thesis's 97 inputs, so their layout is unchanged.
ARM_OBSERVATION_KEYS: tuple[str, ...] = ("arm_pos",)


def policy_observation_keys(observe_arms: bool = False) -> tuple[str, ...]:
    """What ``ObservationAssembly`` concatenates: the thesis's inputs (4.1.4), plus the arm pose."""
    return POLICY_OBSERVATION_KEYS + (ARM_OBSERVATION_KEYS if observe_arms else ())


#: MuJoCo's warnings for a diverged state (it then resets the data silently, so we must look).
_DIVERGENCE_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                        mujoco.mjtWarning.mjWARN_BADQACC)

_A, _P, _I3 = len(ACTUATED_JOINTS), len(BODY_PARTS), 3 * len(IMU_SITES)
_HEAD = PART_NAMES.index("head")
_KNEE = PART_NAMES.index("knee")
#: Section 5.1's torso/waist category (the torso-contact cost's parts).
_TORSO_WAIST = [PART_NAMES.index(p) for p in IMPACT_CATEGORIES["torso_waist"]]
#: The torso IMU's three gyro columns within the "imu_gyro" output (the trunk-rotation cost's input).
_TORSO_GYRO_COLS = slice(3 * IMU_SITES.index("imu_torso"), 3 * IMU_SITES.index("imu_torso") + 3)
#: Every float output of a step, declared once: key (nested as a tuple) -> width. Three groups:
#: what the sensors and the task read of the physics, the reward, and the impacts.
OUTPUTS: dict[str | tuple[str, str], int] = {
    # observations (4.1.4) and what the task reads of the physics
    "actuator_pos": _A, "actuator_vel": _A, "actuator_torque": _A, "mass": 1,
    "imu_accel": _I3, "imu_gyro": _I3, "imu_velocity": _I3, "imu_gravity": _I3,
    "arm_pos": len(COCONTRACTED_JOINTS), "time": 1, "head_height": 1, "torso_cos_tilt": 1,
    # the reward: the total (reward spec), its two halves for Eq. 4.1, and every term
    "reward": 1, "reward_future": 1, "reward_immediate": 1, **{("reward_terms", t): 1 for t in R.TERMS},
    # impacts so far (section 4.2); ("impacts", "hit") is the one boolean output
    ("impacts", "max_force"): _P, ("impacts", "impact_velocity"): _P,
}


def _columns() -> tuple[dict, int]:
    """Column range of every output in the step buffer, in ``OUTPUTS`` order."""
    layout, start = {}, 0
    for key, width in OUTPUTS.items():
        layout[key] = slice(start, start + width)
        start += width
    return layout, start


class SimulationUnstableError(RuntimeError):
    """MuJoCo diverged (non-finite state or a bad-acceleration warning)."""


class FallEnv(EnvBase):
    """Batched safe-fall environment; see the module docstring for its conventions."""

    batch_locked = True

    def __init__(
        self,
        falls: FallSource,
        num_envs: int = 1,
        *,
        control_hz: float = 100.0,
        substeps: int = 2,
        episode_s: float = 2.0,
        physics: PhysicsConfig | None = None,
        reward_weights: R.RewardWeights | None = None,
        actuation: str = "motors",
        locked_stiffness: float = HOLD_STIFFNESS,
        locked_damping: float = HOLD_DAMPING,
        motor: MotorConfig | None = None,
        setpoint: SetpointConfig | None = None,
        actuation_delay_ms: float = 0.0,
        output_noise: float = 0.0,
        hold_residual: float = 0.0,
        rest_hold: bool = False,
        rest_speed_mps: float = 0.1,
        fallen_speed_mps: float = 1.0,
        rest_dwell_s: float = 0.0,
        rest_rate_radps: float | None = None,
        rest_min_tilt_deg: float | None = None,
        lock_directions: Sequence[str] = (),
        lock_halfwidth_deg: float = LOCK_HALFWIDTH_DEG,
        pelvis_height_m: float = 0.87,
        contact_force_threshold_n: float = 1.0,
        record_head_acceleration: bool = True,
        seed: int | None = None,
        device: str | torch.device = "cpu",
    ):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs <= 0:
            raise ValueError(f"num_envs (N, the number of parallel falls) must be a positive integer, got {num_envs!r}")
        if control_hz <= 0:
            raise ValueError(f"control_hz must be positive, got {control_hz}")
        if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if episode_s <= 0:
            raise ValueError(f"episode_s must be positive, got {episode_s}")
        if actuation not in ACTUATIONS:
            raise ValueError(f"unknown actuation {actuation!r}; valid choices: {list(ACTUATIONS)}")
        if output_noise < 0:
            raise ValueError(f"output_noise must be >= 0, got {output_noise}")
        if hold_residual < 0:
            raise ValueError(f"hold_residual (fraction of the locked hold the motors add) must be >= 0, got {hold_residual}")
        if hold_residual > 0 and setpoint is not None and setpoint.enabled:
            raise ValueError("hold_residual and setpoint.enabled exclude each other: a residual adds to a torque "
                             "action, a set-point action is a target angle; choose one")
        if not 0 < rest_speed_mps < fallen_speed_mps:
            raise ValueError(f"rest_hold needs 0 < rest_speed_mps < fallen_speed_mps, got {rest_speed_mps} and "
                             f"{fallen_speed_mps} (the torso must first fall faster than it rests)")
        if rest_dwell_s < 0:
            raise ValueError(f"rest_dwell_s (how long the torso must stay slow before rest_hold holds) must be >= 0, "
                             f"got {rest_dwell_s}")
        unknown = sorted(set(lock_directions) - set(DIRECTIONS))
        if unknown:
            raise ValueError(f"lock_directions: unknown direction(s) {unknown}; valid choices: {list(DIRECTIONS)}")
        if not 0 < lock_halfwidth_deg <= 180:
            raise ValueError(f"lock_halfwidth_deg (how far off a locked direction's axis a fall is locked) must be "
                             f"in (0, 180], got {lock_halfwidth_deg}")
        super().__init__(device=device, batch_size=torch.Size([int(num_envs)]))
        self.num_envs = n = int(num_envs)
        self.falls = falls
        self.control_hz = float(control_hz)
        self.substeps = int(substeps)
        self.control_dt = 1.0 / self.control_hz
        self.max_steps = int(round(episode_s * self.control_hz))
        self.actuation = actuation
        self.locked_stiffness = locked_stiffness
        self.locked_damping = locked_damping
        self.hold_residual = float(hold_residual) if actuation == "motors" else 0.0
        self.rest_hold = bool(rest_hold) and actuation == "motors"
        self.rest_speed_mps, self.fallen_speed_mps = float(rest_speed_mps), float(fallen_speed_mps)
        self.rest_dwell_s = float(rest_dwell_s)
        self.rest_rate_radps = None if rest_rate_radps is None else float(rest_rate_radps)
        self._rest_max_cos_tilt = None if rest_min_tilt_deg is None else float(np.cos(np.radians(rest_min_tilt_deg)))
        self.lock_directions = tuple(lock_directions) if actuation == "motors" else ()
        self.lock_halfwidth_deg = float(lock_halfwidth_deg)
        self.pelvis_height_m = pelvis_height_m
        self.weights = reward_weights or R.RewardWeights()
        self._track_peak_qd = self.weights.joint_speed > 0 and self.weights.joint_speed_above_radps > 0
        self.physics = physics or PhysicsConfig()
        self.timestep = self.control_dt / self.substeps
        base = load_model(self.physics, self.timestep)
        self.humanoid = Humanoid(base)
        h = self.humanoid
        if actuation == "locked":
            base.jnt_stiffness[h.actuated_jnt] = locked_stiffness
            base.dof_damping[h.actuated_dof] = locked_damping
        self._base_mass = base.body_mass.copy()
        self._base_inertia = base.body_inertia.copy()
        self.models = [copy.copy(base) for _ in range(n)]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.rng = np.random.default_rng(seed)
        motor = motor or MotorConfig()
        self.motors = Motors(n, len(ACTUATED_JOINTS), envelope=bool(motor.envelope),
                             no_load_speed=float(motor.no_load_speed_radps),
                             delay_steps=delay_steps(actuation_delay_ms, self.timestep), noise_std=output_noise,
                             rng=self.rng)
        limits = FirmwareLimits(n, h.actuated_ranges, h.gear, motor)  # built anyway: it checks env.motor's values
        self._firmware = limits if motor.has_firmware and actuation == "motors" else None
        self.limits = self._firmware  # None while set_firmware(False) has them off
        self._dof_damping = base.dof_damping[h.actuated_dof].copy()  # the joints' own damping, under an implicit brake
        setpoint = setpoint or SetpointConfig()
        self.servo = (Servo(n, h.actuated_ranges, h.gear, setpoint, self.timestep)
                      if setpoint.enabled and actuation == "motors" else None)
        self._activation = np.zeros((n, len(ACTUATED_JOINTS)))  # set-points: the mean command of the last control step
        # the head's acceleration trace (HIC15) only where a fall is scored: training never reads it
        self.record_head = bool(record_head_acceleration)
        self.impacts = ImpactRecorder(n, contact_force_threshold_n,
                                      self.max_steps * self.substeps if self.record_head else 0, self.timestep)
        self.current_falls: list[FallSpec | None] = [None] * n
        self._mass = np.zeros(n)
        self._step_count = np.zeros(n, dtype=np.int64)
        self._p_prev = np.zeros(n)
        self._head_prev = np.zeros(n)
        self._head_hit_prev = np.zeros(n, dtype=bool)
        self._torso_hit_prev = np.zeros(n, dtype=bool)
        self._left_start = np.zeros((n, len(ACTUATED_JOINTS), 2), dtype=bool)  # for the range-end term
        self._action_prev = np.zeros((n, len(ACTUATED_JOINTS)))  # for the action-rate term: the last command
        self._peak_qd = np.zeros((n, len(ACTUATED_JOINTS)))  # for the joint-speed term's excess: this step's peak |speed|
        self._q0_actuated = np.zeros((n, len(ACTUATED_JOINTS)))
        self._fallen = np.zeros(n, dtype=bool)  # rest_hold: the torso has moved faster than fallen_speed_mps
        self._resting = np.zeros(n, dtype=bool)  # rest_hold: holding _q_rest, actions ignored
        self._slow_s = np.zeros(n)  # rest_hold: how long the fallen torso has stayed below rest_speed_mps
        self._q_rest = np.zeros((n, len(ACTUATED_JOINTS)))
        self._locked_fall = np.zeros(n, dtype=bool)  # lock_directions: held locked from the start, actions ignored
        self._pelvis_gravity = slice(3 * IMU_SITES.index("imu_pelvis"), 3 * IMU_SITES.index("imu_pelvis") + 3)
        self._torso_velocity = h.sensor_slices["velocity"][3 * IMU_SITES.index("imu_torso"):][:3]
        self._torso_gyro = h.sensor_slices["gyro"][3 * IMU_SITES.index("imu_torso"):][:3]
        self._layout, self._width = _columns()
        self._buf = np.zeros(12)  # mj_contactForce / mj_objectVelocity outputs
        self._make_specs()
        if seed is not None:
            self.set_seed(seed)

    # ---- specs -------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        n, dev = self.num_envs, self.device
        f = lambda w: Unbounded(shape=(n, w), dtype=torch.float32, device=dev)  # noqa: E731
        observations: dict = {}
        for key, width in OUTPUTS.items():
            if key == "reward":
                continue
            if isinstance(key, tuple):
                observations.setdefault(key[0], {})[key[1]] = f(width)
            else:
                observations[key] = f(width)
        observations["impacts"]["hit"] = Binary(n=_P, shape=(n, _P), dtype=torch.bool, device=dev)
        nested = {k: Composite(v, shape=(n,), device=dev) if isinstance(v, dict) else v for k, v in observations.items()}
        self.action_spec = Bounded(-1.0, 1.0, shape=(n, _A), dtype=torch.float32, device=dev)
        self.observation_spec = Composite(nested, shape=(n,), device=dev)
        self.reward_spec = f(OUTPUTS["reward"])
        done = lambda: Binary(n=1, shape=(n, 1), dtype=torch.bool, device=dev)  # noqa: E731
        self.done_spec = Composite(done=done(), terminated=done(), truncated=done(), shape=(n,), device=dev)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = np.random.default_rng(seed)
        self.motors.rng = self.rng

    # ---- public methods ----------------------------------------------------------------------
    def set_firmware(self, on: bool) -> None:
        """Switch ``env.motor``'s firmware limits on or off from the next physics step on
        (``train.firmware_from_steps``: a run that learns on the bare motors first, then under the
        limits it ships with). Without limits configured it does nothing."""
        if self._firmware is None or on == (self.limits is not None):
            return
        self.limits = self._firmware if on else None
        if not on and self._firmware.implicit:  # the implicit brake's damping and bias are written every step
            h = self.humanoid
            for m, d in zip(self.models, self.datas):
                m.dof_damping[h.actuated_dof] = self._dof_damping
                d.qfrc_applied[h.actuated_dof] = 0.0

    def set_total_mass(self, mass_kg: Sequence[float] | np.ndarray, envs: Sequence[int] | np.ndarray) -> None:
        """Scale every body's mass and inertia of the given falls to a total mass (mj_setTotalmass).

        The one place a fall's mass is set; the ``mass`` observation reads it back from MuJoCo."""
        for i, mass in zip(np.asarray(envs).reshape(-1), np.asarray(mass_kg, dtype=float).reshape(-1)):
            if not mass > 0:
                raise ValueError(f"total mass must be positive, got {mass} kg for fall {i}")
            m = self.models[i]
            m.body_mass[:] = self._base_mass
            m.body_inertia[:] = self._base_inertia
            mujoco.mj_setTotalmass(m, float(mass))
            self._mass[i] = mujoco.mj_getTotalmass(m)

    def total_mass(self) -> np.ndarray:
        """Each fall's total mass (kg), as MuJoCo computes it from the bodies."""
        return np.array([mujoco.mj_getTotalmass(m) for m in self.models])

    def snapshot(self) -> dict[str, np.ndarray]:
        """What evaluation records beyond the step outputs, for every fall: the lowest centre
        height of each Table 2 part [N, 12], the actuated joints' angles and speeds [N, 8], and
        the torso's linear velocity in the world frame [N, 3]."""
        h = self.humanoid
        torso = self.models[0].body("torso").id
        heights = np.stack([h.part_heights(d) for d in self.datas])
        q = np.stack([d.qpos[h.actuated_qpos] for d in self.datas])
        qd = np.stack([d.qvel[h.actuated_dof] for d in self.datas])
        vel = np.empty((self.num_envs, 3))
        buf = np.zeros(6)
        for i, (m, d) in enumerate(zip(self.models, self.datas)):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, torso, buf, 0)
            vel[i] = buf[3:]
        return {"part_heights": heights, "actuator_pos": q, "actuator_vel": qd, "torso_velocity": vel}

    # ---- reset -------------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict.get("_reset").reshape(self.num_envs).cpu().numpy()
        else:
            mask = np.ones(self.num_envs, dtype=bool)
        envs = np.flatnonzero(mask)
        specs = self.falls.sample(self.rng, len(envs), envs)
        for i, spec in zip(envs, specs):
            self._reset_one(int(i), spec)
        self.impacts.reset(envs)
        self.motors.reset(envs)
        self._action_prev[envs] = self.hold_actions().numpy()[envs]  # the action filter's reset state
        obs = self._outputs(np.zeros((self.num_envs, _A)), np.zeros(self.num_envs), np.zeros(self.num_envs))
        done = torch.zeros((self.num_envs, 1), dtype=torch.bool, device=self.device)
        obs.update({"done": done, "terminated": done.clone(), "truncated": done.clone()})
        return obs

    def _reset_one(self, i: int, spec: FallSpec) -> None:
        """Set fall i's initial state from its FallSpec (section 4.1.2, reference-facts)."""
        m, d, h = self.models[i], self.datas[i], self.humanoid
        self.current_falls[i] = spec
        self.set_total_mass([spec.mass_kg], [i])
        mujoco.mj_resetData(m, d)
        phi, tilt = np.radians(spec.direction_deg), np.radians(spec.tilt_deg)
        direction = np.array([np.cos(phi), np.sin(phi), 0.0])
        axis = np.array([-np.sin(phi), np.cos(phi), 0.0])  # z x direction: rotating about it tilts +z toward the fall
        d.qpos[0:3] = (0.0, 0.0, self.pelvis_height_m * np.cos(0.75 * tilt))
        d.qpos[3:7] = np.concatenate([[np.cos(tilt / 2)], np.sin(tilt / 2) * axis])
        for joint, deg in spec.arms.items():
            d.qpos[h.qpos_address(joint)] = np.radians(deg)
        lo, hi = m.jnt_range[h.hinge_jnt].T
        adr = m.jnt_qposadr[h.hinge_jnt]
        d.qpos[adr] = np.clip(d.qpos[adr], lo, hi)  # legs at zero, clipped into range (knee <= -2 deg)
        d.qvel[0:3] = spec.velocity_mps * direction
        d.qvel[3:6] = spec.angular_velocity_radps * axis  # body frame == world frame for the rotation axis
        if spec.jitter > 0:
            j = spec.jitter
            d.qpos[0:3] += self.rng.uniform(-j, j, 3)
            d.qpos[adr] += self.rng.uniform(-j, j, len(adr))
            d.qvel[:] += self.rng.uniform(-j, j, m.nv)
        # spring references: co-contracted joints (and locked actuated joints) hold their initial pose
        m.qpos_spring[h.cocontracted_qpos] = d.qpos[h.cocontracted_qpos]
        m.qpos_spring[h.actuated_qpos] = d.qpos[h.actuated_qpos] if self.actuation == "locked" else 0.0
        self._q0_actuated[i] = d.qpos[h.actuated_qpos]
        if self.servo is not None:
            self.servo.reset(i, self._q0_actuated[i])
        if self._firmware is not None:  # also while off: set_firmware(True) may come mid-fall
            self._firmware.reset(i, self._q0_actuated[i])
        mujoco.mj_forward(m, d)
        self._step_count[i] = 0
        self._p_prev[i] = h.weighted_com_height(d)
        self._head_prev[i] = h.head_height(d)
        self._left_start[i] = ~R.range_ends_reached(d.qpos[h.actuated_qpos], h.actuated_ranges, self.weights)
        self._fallen[i] = self._resting[i] = False
        self._slow_s[i] = 0.0
        if self.lock_directions:
            self._locked_fall[i] = self._near_locked_axis(self.sensed_direction_deg(i))

    def hold_actions(self) -> torch.Tensor:
        """Each fall's action [N, 8] that holds its initial pose, where ``ActionLowPass`` starts the
        fall: zero torque, or under set-points the targets at the initial pose. (A filter that
        started set-points at zero would pull every joint toward mid-range while it settles:
        knees 15.6 deg in 100 ms at 4.8 Hz, docs/experiments.md.)"""
        if self.servo is None:
            return torch.zeros((self.num_envs, len(ACTUATED_JOINTS)))
        return torch.as_tensor(self.servo.actions(self._q0_actuated), dtype=torch.float32)

    def sensed_direction_deg(self, i: int) -> float:
        """Fall i's direction as its pelvis IMU sees it now (deg, 0 = forward, 90 = the pilot's left):
        the azimuth of gravity's horizontal part in the pelvis frame, which points where the pelvis
        tilts (nan when it stands upright)."""
        g = self.humanoid.imu_gravity(self.datas[i])[self._pelvis_gravity]
        if np.hypot(g[0], g[1]) < 1e-9:
            return float("nan")
        return float(np.degrees(np.arctan2(g[1], g[0])) % 360.0)

    def _near_locked_axis(self, direction_deg: float) -> bool:
        """Whether ``direction_deg`` lies within ``lock_halfwidth_deg`` of a ``lock_directions`` axis."""
        return nearest_axis(direction_deg, self.lock_directions, self.lock_halfwidth_deg) is not None

    # ---- step --------------------------------------------------------------------------------
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().reshape(self.num_envs, -1).cpu().numpy().astype(np.float64)
        action = np.clip(action, -1.0, 1.0)
        weighted_force = np.zeros(self.num_envs)
        for i in range(self.num_envs):
            weighted_force[i] = self._advance(i, action[i], self._buf)
        self._step_count += 1
        return self._outputs(action, weighted_force, self._step_count >= self.max_steps, step=True)

    def _advance(self, i: int, action: np.ndarray, buf: np.ndarray) -> float:
        """Run one control step of fall i; record impacts; return the peak Table-2-weighted floor force."""
        m, d, h = self.models[i], self.datas[i], self.humanoid
        motors = self.actuation == "motors"
        if not motors:
            d.ctrl[:] = 0.0
        peak = 0.0
        w = h.impact_weights
        hit = self.impacts.hit[i]
        track_qd = self._track_peak_qd and self._joint_speed_charged()  # not in the bare phase of a switched run
        if track_qd:
            self._peak_qd[i] = 0.0
        if self.servo is not None:  # set-points: one target per control step; Eq. 4.7 charges the servo's mean command
            goal = self.servo.targets(action, i)
            self._activation[i] = 0.0
        for _ in range(self.substeps):
            if motors:  # the motor model acts on this physics step's joint speeds (safefall.simulation.actuation)
                if self._locked_fall[i] or self._resting[i]:  # the locked hold, the policy ignored: about the
                    about = self._q_rest[i] if self._resting[i] else None  # initial pose (lock_directions) or rest's (rest_hold)
                    command = np.clip(self._hold_torque(i, d.qpos[h.actuated_qpos], d.qvel[h.actuated_dof], about) / h.gear,
                                      -1.0, 1.0)
                elif self.hold_residual:
                    command = np.clip(action + self.hold_residual * self._hold_torque(i, d.qpos[h.actuated_qpos],
                                      d.qvel[h.actuated_dof]) / h.gear, -1.0, 1.0)
                elif self.servo is not None:
                    command = self.servo.command(i, goal, d.qpos[h.actuated_qpos], d.qvel[h.actuated_dof])
                else:
                    command = action
                if self.limits is not None:  # firmware limits on every command, the policy's or a hold's
                    command = self.limits.command(i, command, d.qpos[h.actuated_qpos], d.qvel[h.actuated_dof])
                    if self.limits.implicit:  # its brake as damping the integrator treats implicitly
                        m.dof_damping[h.actuated_dof] = self._dof_damping + self.limits.damping[i]
                        d.qfrc_applied[h.actuated_dof] = self.limits.bias[i]
                if self.servo is not None:
                    self._activation[i] += command / self.substeps
                d.ctrl[:] = self.motors.command(i, command, d.qvel[h.actuated_dof])
            mujoco.mj_step1(m, d)  # positions, contacts, velocities: before this step's contact forces
            contacts, parts, geoms = h.floor_contacts(d)
            approach = self._approach_speeds(m, d, contacts, parts, geoms, hit, buf[6:]) if len(contacts) else {}
            mujoco.mj_step2(m, d)  # constraint forces, then integration
            total = 0.0
            t = d.time - m.opt.timestep
            for c, part in zip(contacts, parts):
                force = h.normal_force(d, c, buf[:6])
                total += w[part] * force
                self.impacts.record(i, part, force, approach.get(part, 0.0), t)
            peak = max(peak, total)
            if track_qd:  # the joint-speed term's excess reads the step's peak, not its end
                np.maximum(self._peak_qd[i], np.abs(d.qvel[h.actuated_dof]), out=self._peak_qd[i])
            if self.record_head:
                self.impacts.record_head(i, h.head_acceleration_g(d))  # accelerometer of this step (mj_step2)
        if self.rest_hold and not self._resting[i] and not self._locked_fall[i]:  # decided once per control step, on the sensor the policy reads
            speed = float(np.linalg.norm(d.sensordata[self._torso_velocity]))
            self._fallen[i] |= speed > self.fallen_speed_mps
            slow = self._fallen[i] and speed < self.rest_speed_mps
            if slow and self.rest_rate_radps is not None:  # and not turning: a torso pivoting about its IMU is not at rest
                slow = float(np.linalg.norm(d.sensordata[self._torso_gyro])) < self.rest_rate_radps
            if slow and self._rest_max_cos_tilt is not None:  # and lying: the torso tilted at least that far
                slow = h.torso_cos_tilt(d) <= self._rest_max_cos_tilt  # what the torso IMU's gravity reading gives
            self._slow_s[i] = self._slow_s[i] + self.control_dt if slow else 0.0
            if slow and self._slow_s[i] >= self.rest_dwell_s - 1e-9:
                self._resting[i] = True
                self._q_rest[i] = d.qpos[h.actuated_qpos]
        # MuJoCo counts warnings until the next reset, so one look per control step suffices
        warning = d.warning
        if sum(warning[w_].number for w_ in _DIVERGENCE_WARNINGS) or not np.isfinite(d.qpos).all():
            spec = self.current_falls[i]
            raise SimulationUnstableError(
                f"MuJoCo became unstable in fall {i} ({spec.name if spec else '?'}) at t = {d.time:.4f} s "
                f"with timestep {m.opt.timestep * 1e3:.2f} ms; fall: {spec.to_dict() if spec else None}. "
                "Try more substeps (a smaller timestep) or softer contacts (env.physics.contact_solref).")
        return peak

    def _hold_torque(self, i: int, q: np.ndarray, qd: np.ndarray, about: np.ndarray | None = None) -> np.ndarray:
        """The locked baseline's spring-damper torque (Nm) about fall i's initial pose (or ``about``) at
        joint angles ``q`` and speeds ``qd``: what locked joints feel (the ``actuator_torque`` input of a
        locked fall), what ``hold_residual`` adds, as a share of peak torque, to the motors' command,
        what ``rest_hold`` commands once the fall has come to rest, and what ``lock_directions``
        commands throughout a locked fall."""
        target = self._q0_actuated[i] if about is None else about
        return -self.locked_stiffness * (q - target) - self.locked_damping * qd

    @property
    def resting(self) -> np.ndarray:
        """[N] bool: which falls ``rest_hold`` is holding still (a copy)."""
        return self._resting.copy()

    @property
    def locked_falls(self) -> np.ndarray:
        """[N] bool: which falls ``lock_directions`` holds locked from their start (a copy)."""
        return self._locked_fall.copy()

    def _approach_speeds(self, m, d, contacts, parts, geoms, hit, buf: np.ndarray) -> dict[int, float]:
        """Speed toward the floor of each not-yet-hit part's contact point, before contact forces act."""
        out: dict[int, float] = {}
        for c, part, geom in zip(contacts, parts, geoms):
            if hit[part]:
                continue
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, geom, buf, 0)
            ang, lin = buf[:3], buf[3:]
            v = lin + np.cross(ang, d.contact.pos[c] - d.geom_xpos[geom])
            out[int(part)] = max(out.get(int(part), 0.0), float(-v[2]))
        return out

    # ---- outputs -----------------------------------------------------------------------------
    def _outputs(self, action: np.ndarray, weighted_force: np.ndarray, truncated, step: bool = False) -> TensorDict:
        """All outputs of one step (``OUTPUTS``): sensors, then reward, then impacts, written into
        one [N, F] buffer that becomes one tensor; each key is a view of it."""
        buf = np.empty((self.num_envs, self._width), dtype=np.float64)
        p = self._read_sensors(buf)
        self._write_reward(buf, p, action, weighted_force, step)
        lay, rec = self._layout, self.impacts
        buf[:, lay["impacts", "max_force"]] = rec.max_force
        buf[:, lay["impacts", "impact_velocity"]] = rec.impact_velocity
        return self._pack(buf, truncated, step)

    def _read_sensors(self, buf: np.ndarray) -> np.ndarray:
        """The observation and task columns of every fall (4.1.4); returns p_k of Eq. 4.5."""
        h, lay = self.humanoid, self._layout
        imu = h.sensor_slices["all"]
        locked = self.actuation == "locked"
        p = np.empty(self.num_envs)
        for i in range(self.num_envs):
            d, row = self.datas[i], buf[i]
            q = d.qpos[h.actuated_qpos]
            qd = d.qvel[h.actuated_dof]
            row[lay["actuator_pos"]] = q
            row[lay["actuator_vel"]] = qd
            row[lay["actuator_torque"]] = self._hold_torque(i, q, qd) if locked else d.qfrc_actuator[h.actuated_dof]
            row[lay["imu_accel"].start:lay["imu_velocity"].stop] = d.sensordata[imu]
            row[lay["imu_gravity"]] = h.imu_gravity(d)
            row[lay["arm_pos"]] = d.qpos[h.cocontracted_qpos]
            row[lay["mass"].start] = self._mass[i]
            row[lay["time"].start] = d.time
            row[lay["head_height"].start] = h.head_height(d)
            row[lay["torso_cos_tilt"].start] = h.torso_cos_tilt(d)
            p[i] = h.weighted_com_height(d)
        return p

    def _joint_speed_charged(self) -> bool:
        """Whether the joint-speed term charges now: it is on, and (``joint_speed_with_firmware``) the
        firmware limits are too."""
        w = self.weights
        return w.joint_speed > 0 and (self.limits is not None or not w.joint_speed_with_firmware)

    def _write_reward(self, buf: np.ndarray, p: np.ndarray, action: np.ndarray, weighted_force: np.ndarray,
                      step: bool) -> None:
        """The reward terms of section 4.1.3 (Eq. 4.4-4.7) and their Eq. 4.1 halves."""
        lay = self._layout
        head = buf[:, lay["head_height"].start].copy()
        head_hit = self.impacts.hit[:, _HEAD].copy()  # the running record: False again after a reset
        torso_hit = self.impacts.hit[:, _TORSO_WAIST].any(axis=1)
        w, dt, zero = self.weights, self.control_dt, np.zeros(self.num_envs)
        range_end = action_rate = zero
        if step and w.range_end > 0:  # off by default: nothing to track
            at = R.range_ends_reached(buf[:, lay["actuator_pos"]], self.humanoid.actuated_ranges, w)
            self._left_start |= ~at
            range_end = R.range_end_cost(at, self._left_start, w)
        if step and w.action_rate > 0 and self.actuation == "motors":  # off by default: nothing to track
            action_rate = R.action_rate_cost(action, self._action_prev, w)
            self._action_prev[:] = action
        trunk_rotation = zero
        if step and w.trunk_rotation > 0:  # off by default
            gyro = buf[:, lay["imu_gyro"]][:, _TORSO_GYRO_COLS]
            trunk_rotation = R.trunk_rotation_cost(gyro, self.impacts.hit[:, _KNEE], w)
        terms = {
            "impact": R.body_impact(weighted_force, w),
            "energy": R.vertical_energy(p, self._p_prev, dt, w) if step else zero,
            "head": R.head_risk(head, self._head_prev, dt, w) if step else zero,
            "actuation": (R.actuation_cost(action if self.servo is None else self._activation, w)
                          if step and self.actuation == "motors" else zero),
            "upright": R.torso_tilt_cost(buf[:, lay["torso_cos_tilt"].start], w) if step else zero,
            "head_contact": R.head_contact_cost(head_hit & ~self._head_hit_prev, w) if step else zero,
            "torso_contact": R.torso_contact_cost(torso_hit & ~self._torso_hit_prev, w) if step else zero,
            "range_end": range_end,
            "joint_speed": (R.joint_speed_cost(self._peak_qd if self._track_peak_qd else buf[:, lay["actuator_vel"]], w)
                            if step and self._joint_speed_charged() else zero),
            "action_rate": action_rate,
            "trunk_rotation": trunk_rotation,
        }
        self._p_prev, self._head_prev, self._head_hit_prev, self._torso_hit_prev = p, head, head_hit, torso_hit
        for k, v in terms.items():
            buf[:, lay["reward_terms", k].start] = v
        future = sum(terms[t] for t in R.FUTURE_TERMS)
        immediate = sum(terms[t] for t in R.IMMEDIATE_TERMS)
        buf[:, lay["reward_future"].start] = future
        buf[:, lay["reward_immediate"].start] = immediate
        buf[:, lay["reward"].start] = future + immediate

    def _pack(self, buf: np.ndarray, truncated, step: bool) -> TensorDict:
        """The step buffer as the env's TensorDict, nested as ``OUTPUTS`` declares it."""
        n = self.num_envs
        flat = torch.from_numpy(buf.astype(np.float32))
        new = TensorDict._new_unsafe
        out: dict = {}
        for key, cols in self._layout.items():
            if key == "reward" and not step:
                continue
            if isinstance(key, tuple):
                out.setdefault(key[0], {})[key[1]] = flat[:, cols]
            else:
                out[key] = flat[:, cols]
        out["impacts"]["hit"] = torch.from_numpy(self.impacts.hit.copy())
        for group in ("reward_terms", "impacts"):
            out[group] = new(out[group], batch_size=torch.Size([n]))
        if step:
            trunc = torch.from_numpy(np.asarray(truncated).reshape(n, 1).copy())
            out.update(done=trunc, terminated=torch.zeros_like(trunc), truncated=trunc.clone())
        td = new(out, batch_size=torch.Size([n]))
        return td if self.device == torch.device("cpu") else td.to(self.device)

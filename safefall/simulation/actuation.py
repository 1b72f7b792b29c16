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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MotorConfig:
    """``env.motor``: the torque-speed envelope of the 8 exoskeleton motors."""

    envelope: bool = True  # limit torque by joint speed (off: the thesis's ideal torque source)
    no_load_speed_radps: float = 10.0  # joint speed at which a motor's torque reaches zero (see safefall/simulation/actuation.py)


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

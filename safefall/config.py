"""Every setting of safefall, named once, with its default and meaning (CleanRL style).

These dataclasses are Hydra structured configs: ``conf/`` composes them and OmegaConf checks
types at start-up; :func:`validate` checks values and names the offending key. Defaults are the
thesis's (Appendix C, Tables 1-2; section 4.1) or, where it is silent, reference-facts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig

from safefall.falls import DIRECTIONS, FallRanges
from safefall.model import PhysicsOptions
from safefall.reward import RewardWeights

CONTROLLERS = ("locked", "freed")
TASKS = ("evaluate",)


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the key and the valid choices."""


@dataclass
class PhysicsConfig:
    solver_iterations: int = 50  # Newton iterations per step (reference-facts)
    contact_solref: list[float] = field(default_factory=lambda: [0.015, 1.0])  # MuJoCo solref (timeconst, dampratio)
    contact_solimp: list[float] = field(default_factory=lambda: [0.9, 0.99, 0.003, 0.5, 2.0])  # MuJoCo solimp
    cocontraction_stiffness: float = 75.0  # upper-body co-contraction, Nm/rad (Table 4.1; Lee & Ashton-Miller)
    cocontraction_damping: float = 2.5  # upper-body co-contraction, Nms/rad


@dataclass
class FallsConfig:
    direction_halfwidth_deg: float = 15.0  # fall direction = axis +- this (4.1.2, item 1)
    tilt_deg: list[float] = field(default_factory=lambda: [5.0, 15.0])  # initial rotation toward the ground
    velocity_mps: list[float] = field(default_factory=lambda: [0.3, 0.5])  # initial speed along the fall direction
    angular_velocity_radps: list[float] = field(default_factory=lambda: [0.6, 1.0])  # rotation toward the fall
    mass_kg: list[float] = field(default_factory=lambda: [70.0, 90.0])  # total mass range (T_M-/T_M+ ends)
    jitter: float = 0.01  # uniform noise on every initial position/velocity of training falls
    pelvis_height_m: float = 0.87  # pelvis height is this times cos(0.75 * tilt) (reference-facts)


@dataclass
class RewardConfig:
    impact: float = 3e-6  # c1 (Eq. 4.4)
    energy: float = 2.0  # c2 (Eq. 4.5)
    head: float = 0.2  # c3 (Eq. 4.6)
    actuation: float = 5e-3  # c4 (Eq. 4.7)
    head_height_m: float = 0.3  # c_h (Eq. 4.6)


@dataclass
class EnvConfig:
    num_envs: int = 1  # N falls stepped together
    control_hz: float = 100.0  # training control rate (4.1.2); tests run at task.control_hz
    substeps: int = 2  # physics steps per control step: timestep = 1 / (control_hz * substeps) = 5 ms
    episode_s: float = 2.0  # episode length (200 steps at 100 Hz)
    lowpass_cutoff_hz: float = 30.0  # action filter cut-off (4.1.2); the thesis's code used 4.8 Hz
    randomise_mass: bool = True  # MassRandomisation at reset in training (test cases fix their mass)
    input_noise: float = 0.0  # Appendix A noise, fraction of each input's max |value| (0.02 there); 0 = off
    noise_probe_steps: int = 20000  # random-action steps measuring max |input| for the noise scale
    contact_force_threshold_n: float = 1.0  # a floor contact counts as a hit from this normal force
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    falls: FallsConfig = field(default_factory=FallsConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)


@dataclass
class DirectionConfig:
    name: str = MISSING  # forward | backward (fall axis 0 or 180 deg)


@dataclass
class ControllerConfig:
    name: str = MISSING  # locked | freed
    stiffness: float = 75.0  # locked baseline: Nm/rad on the actuated joints (section 4.2)
    damping: float = 2.5  # locked baseline: Nms/rad


@dataclass
class TaskConfig:
    name: str = MISSING  # evaluate
    control_hz: float = 1000.0  # the exoskeleton's rate, used for the test cases (4.2)
    substeps: int = 1  # timestep 1 ms at 1 kHz


@dataclass
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    direction: DirectionConfig = field(default_factory=DirectionConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    seed: int = 0  # seeds the env's generator (fall sampling, mass, noise) and torch
    device: str = "cpu"
    cases: Optional[str] = None  # YAML/JSON file of falls to evaluate instead of the nine test cases


def register_configs() -> None:
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=Config)


def physics_options(cfg: PhysicsConfig | DictConfig) -> PhysicsOptions:
    return PhysicsOptions(solver_iterations=int(cfg.solver_iterations),
                          contact_solref=tuple(cfg.contact_solref), contact_solimp=tuple(cfg.contact_solimp),
                          cocontraction_stiffness=float(cfg.cocontraction_stiffness),
                          cocontraction_damping=float(cfg.cocontraction_damping))


def fall_ranges(cfg: FallsConfig | DictConfig) -> FallRanges:
    return FallRanges(direction_halfwidth_deg=float(cfg.direction_halfwidth_deg), tilt_deg=tuple(cfg.tilt_deg),
                      velocity_mps=tuple(cfg.velocity_mps), angular_velocity_radps=tuple(cfg.angular_velocity_radps),
                      mass_kg=tuple(cfg.mass_kg), jitter=float(cfg.jitter))


def reward_weights(cfg: RewardConfig | DictConfig) -> RewardWeights:
    return RewardWeights(impact=cfg.impact, energy=cfg.energy, head=cfg.head, actuation=cfg.actuation,
                         head_height_m=cfg.head_height_m)


def validate(cfg: Any) -> None:
    """Check values that types cannot: choices, signs, ranges. Raises ConfigError naming the key."""
    def choice(key: str, value: Any, valid) -> None:
        if value not in valid:
            raise ConfigError(f"{key}={value!r} is not valid; choose one of {sorted(valid)}")

    def positive(key: str, value: float, strict: bool = True) -> None:
        if value is None or (value <= 0 if strict else value < 0):
            raise ConfigError(f"{key}={value!r} must be {'positive' if strict else 'non-negative'}")

    def interval(key: str, value) -> None:
        if len(value) != 2 or not value[0] <= value[1]:
            raise ConfigError(f"{key}={list(value)!r} must be [low, high] with low <= high")

    choice("direction.name", cfg.direction.name, DIRECTIONS)
    choice("controller.name", cfg.controller.name, CONTROLLERS)
    choice("task.name", cfg.task.name, TASKS)
    e = cfg.env
    positive("env.num_envs", e.num_envs)
    positive("env.control_hz", e.control_hz)
    positive("env.substeps", e.substeps)
    positive("env.episode_s", e.episode_s)
    positive("env.lowpass_cutoff_hz", e.lowpass_cutoff_hz)
    positive("env.input_noise", e.input_noise, strict=False)
    positive("env.noise_probe_steps", e.noise_probe_steps)
    positive("env.contact_force_threshold_n", e.contact_force_threshold_n, strict=False)
    positive("env.physics.solver_iterations", e.physics.solver_iterations)
    positive("env.physics.cocontraction_stiffness", e.physics.cocontraction_stiffness, strict=False)
    positive("env.physics.cocontraction_damping", e.physics.cocontraction_damping, strict=False)
    if len(e.physics.contact_solref) != 2:
        raise ConfigError(f"env.physics.contact_solref needs 2 numbers, got {list(e.physics.contact_solref)}")
    if len(e.physics.contact_solimp) != 5:
        raise ConfigError(f"env.physics.contact_solimp needs 5 numbers, got {list(e.physics.contact_solimp)}")
    for key in ("tilt_deg", "velocity_mps", "angular_velocity_radps", "mass_kg"):
        interval(f"env.falls.{key}", e.falls[key])
    positive("env.falls.mass_kg[0]", e.falls.mass_kg[0])
    positive("env.falls.direction_halfwidth_deg", e.falls.direction_halfwidth_deg, strict=False)
    positive("env.falls.jitter", e.falls.jitter, strict=False)
    positive("env.falls.pelvis_height_m", e.falls.pelvis_height_m)
    positive("controller.stiffness", cfg.controller.stiffness, strict=False)
    positive("controller.damping", cfg.controller.damping, strict=False)
    positive("task.control_hz", cfg.task.control_hz)
    positive("task.substeps", cfg.task.substeps)
    if cfg.device not in ("cpu", "cuda") and not str(cfg.device).startswith("cuda:"):
        raise ConfigError(f"device={cfg.device!r} is not valid; choose cpu, cuda or cuda:N")

"""Factories in the TorchRL sota-implementations style: configuration in, ready objects out."""

from __future__ import annotations

from typing import Any

import torch
from torchrl.envs import Compose, TransformedEnv

from safefall.config import physics_options, reward_weights
from safefall.env import FallEnv
from safefall.falls import FallSource
from safefall.probe import probe_input_scale
from safefall.transforms import ActionLowPass, InputNoise, MassRandomisation, ObservationAssembly


def make_environment(env_cfg: Any, falls: FallSource, *, num_envs: int | None = None,
                     control_hz: float | None = None, substeps: int | None = None,
                     actuation: str = "motors", locked_stiffness: float = 75.0, locked_damping: float = 2.5,
                     randomise_mass: bool | None = None, seed: int | None = None,
                     device: str = "cpu") -> TransformedEnv:
    """The fall env with the thesis's transforms: mass randomisation (training), the action
    low-pass filter, observation assembly and, if ``env.input_noise > 0``, input noise.

    ``control_hz`` / ``substeps`` / ``num_envs`` default to ``env_cfg``'s (training) values; the
    evaluation passes the test rate (1 kHz, 1 substep).
    """
    control_hz = float(control_hz or env_cfg.control_hz)
    base = FallEnv(
        falls, int(num_envs or env_cfg.num_envs), control_hz=control_hz,
        substeps=int(substeps or env_cfg.substeps), episode_s=float(env_cfg.episode_s),
        physics=physics_options(env_cfg.physics), reward_weights=reward_weights(env_cfg.reward),
        actuation=actuation, locked_stiffness=locked_stiffness, locked_damping=locked_damping,
        pelvis_height_m=float(env_cfg.falls.pelvis_height_m),
        contact_force_threshold_n=float(env_cfg.contact_force_threshold_n), seed=seed, device=device,
    )
    transforms = []
    if env_cfg.randomise_mass if randomise_mass is None else randomise_mass:
        lo, hi = env_cfg.falls.mass_kg
        transforms.append(MassRandomisation(lo, hi))
    transforms += [ActionLowPass(env_cfg.lowpass_cutoff_hz, control_hz), ObservationAssembly()]
    env = TransformedEnv(base, Compose(*transforms))
    if env_cfg.input_noise > 0:
        max_abs = probe_input_scale(env, int(env_cfg.noise_probe_steps), max(env_cfg.falls.mass_kg))
        env.append_transform(InputNoise(max_abs, float(env_cfg.input_noise)))
        if seed is not None:
            env.set_seed(seed)
    return env


def zero_policy(td):
    """The freed baseline's (and the locked baseline's) controller: no motor torque."""
    return td.set("action", torch.zeros(td.batch_size + (8,), device=td.device))


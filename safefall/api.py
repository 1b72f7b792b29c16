"""safefall's Python entry points: the fall task as a TorchRL env, without Hydra."""

from __future__ import annotations

from typing import Any

from omegaconf import OmegaConf
from torchrl.envs import TransformedEnv

from safefall.config import EnvConfig, fall_sampler
from safefall.factory import make_environment


def env_config(**overrides: Any):
    """The fall env's configuration (``EnvConfig``, the defaults of ``conf/env/fall.yaml``) with
    overrides by dotted key or nested mapping, e.g. ``env_config(**{"falls.mass_kg": [60, 100]})``
    or ``env_config(reward={"upright": 0.1})``; an unknown key is a clear error."""
    cfg = OmegaConf.structured(EnvConfig)
    for key, value in overrides.items():
        if "." in key:
            OmegaConf.update(cfg, key, value, merge=True)
        else:
            cfg = OmegaConf.merge(cfg, {key: value})
    return cfg


def make_env(direction: str = "forward", num_envs: int = 1, control_hz: float = 100.0, seed: int | None = None,
             **overrides: Any) -> TransformedEnv:
    """The transformed env training uses: ``num_envs`` falls of ``direction`` drawn from the training
    distribution (section 4.1.2, mass included), the 30 Hz action filter and the policy's 97 inputs
    under ``"observation"``; each fall's total mass (kg) is also under ``"mass"`` [N, 1].

    ``control_hz`` keeps the training physics step (5 ms) or a finer one (1 ms at 1 kHz, the test
    rate). ``overrides`` are ``env.*`` keys (``env_config``)."""
    cfg = env_config(**overrides)
    substeps = max(1, round(cfg.control_hz * cfg.substeps / control_hz))
    return make_environment(cfg, fall_sampler(direction, cfg), num_envs=num_envs, control_hz=control_hz,
                            substeps=substeps, seed=seed)

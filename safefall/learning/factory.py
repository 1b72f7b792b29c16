"""Factories in the TorchRL sota-implementations style: configuration in, ready objects out."""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import OmegaConf
from torchrl.collectors import Collector
from torchrl.envs import Compose, DoubleToFloat, EnvBase, RewardSum, SerialEnv, TransformedEnv
from torchrl.envs.libs.gym import GymEnv

from safefall.simulation.actuation import MotorConfig, SetpointConfig
from safefall.config import as_dataclass, fall_sampler
from safefall.simulation.env import LOCK_HALFWIDTH_DEG, FallEnv, policy_observation_keys
from safefall.simulation.falls import CURRICULUM_KEYS, MIX_FRACTIONS, FallSource
from safefall.simulation.model import ACTUATED_JOINTS, HOLD_DAMPING, HOLD_STIFFNESS, PhysicsConfig
from safefall.simulation.probe import cached_input_scale, probe_input_scale
from safefall.simulation.reward import TERMS, RewardWeights
from safefall.simulation.transforms import ActionLowPass, EpisodeSums, InputNoise, ObservationAssembly


def make_environment(env_cfg: Any, falls: FallSource, *, num_envs: int | None = None,
                     control_hz: float | None = None, substeps: int | None = None,
                     actuation: str = "motors", locked_stiffness: float = HOLD_STIFFNESS,
                     locked_damping: float = HOLD_DAMPING, episode_sums: bool = False,
                     record_head_acceleration: bool = True, seed: int | None = None,
                     input_scale: torch.Tensor | None = None, device: str = "cpu") -> TransformedEnv:
    """The fall env with the thesis's transforms: the action low-pass filter, observation
    assembly and, if ``env.input_noise > 0``, input noise (scaled by ``input_scale``, measured
    by the probe when not given). A fall's mass comes from ``falls`` (the training sampler
    draws it, 4.1.2 item 4).

    ``control_hz`` / ``substeps`` / ``num_envs`` default to ``env_cfg``'s (training) values; the
    evaluation passes the test rate (1 kHz, 1 substep). ``episode_sums`` adds the per-episode
    return and reward-term sums that training logs.
    """
    control_hz = float(control_hz or env_cfg.control_hz)
    base = FallEnv(
        falls, int(num_envs or env_cfg.num_envs), control_hz=control_hz,
        substeps=int(substeps or env_cfg.substeps), episode_s=float(env_cfg.episode_s),
        physics=as_dataclass(PhysicsConfig, env_cfg.physics), reward_weights=as_dataclass(RewardWeights, env_cfg.reward),
        actuation=actuation, locked_stiffness=locked_stiffness, locked_damping=locked_damping,
        motor=as_dataclass(MotorConfig, env_cfg.get("motor", {})),
        setpoint=as_dataclass(SetpointConfig, env_cfg.get("setpoint", {})),
        actuation_delay_ms=float(env_cfg.get("actuation_delay_ms", 0.0)),
        output_noise=float(env_cfg.get("output_noise", 0.0)),
        hold_residual=float(env_cfg.get("hold_residual", 0.0)),
        rest_hold=bool(env_cfg.get("rest_hold", False)), rest_speed_mps=float(env_cfg.get("rest_hold_speed_mps", 0.1)),
        fallen_speed_mps=float(env_cfg.get("rest_hold_fallen_mps", 1.0)),
        rest_dwell_s=float(env_cfg.get("rest_hold_dwell_s", 0.0)),
        rest_rate_radps=None if env_cfg.get("rest_hold_rate_radps") is None else float(env_cfg.rest_hold_rate_radps),
        rest_min_tilt_deg=None if env_cfg.get("rest_hold_min_tilt_deg") is None else float(env_cfg.rest_hold_min_tilt_deg),
        lock_directions=tuple(env_cfg.get("lock_directions", ())), lock_halfwidth_deg=float(env_cfg.get("lock_halfwidth_deg", LOCK_HALFWIDTH_DEG)),
        pelvis_height_m=float(env_cfg.falls.pelvis_height_m),
        contact_force_threshold_n=float(env_cfg.contact_force_threshold_n),
        record_head_acceleration=record_head_acceleration,
        seed=seed, device=device,
    )
    keys = policy_observation_keys(bool(env_cfg.observe_arms))
    transforms = [ActionLowPass(env_cfg.lowpass_cutoff_hz, control_hz), ObservationAssembly(keys)]
    if episode_sums:
        transforms.append(EpisodeSums(in_keys=["reward"] + [("reward_terms", t) for t in TERMS],
                                      out_keys=["episode_reward"] + [("episode_terms", t) for t in TERMS]))
    env = TransformedEnv(base, Compose(*transforms))
    if env_cfg.input_noise > 0:
        if input_scale is None:
            input_scale = fall_input_scale(env_cfg)
        env.append_transform(InputNoise(input_scale, float(env_cfg.input_noise)))
    return env


#: ``env.falls`` keys that change only which training and validation falls are drawn, not the env
#: (the probe ignores them).
TRAINING_ONLY_FALL_KEYS = (*MIX_FRACTIONS, "named_arms_jitter_deg", *CURRICULUM_KEYS)


def fall_input_scale(env_cfg: Any, seed: int = 0, cache_dir: str | None = None) -> torch.Tensor:
    """Max |input| of the fall env's observation under random actions (Appendix A), cached."""
    plain = OmegaConf.to_container(env_cfg, resolve=True) if OmegaConf.is_config(env_cfg) else dict(env_cfg)
    plain = {k: v for k, v in plain.items() if k not in ("num_envs", "input_noise")}
    # the probe draws uniform falls, so the training distribution's deviations do not change its result
    plain["falls"] = {k: v for k, v in plain["falls"].items() if k not in TRAINING_ONLY_FALL_KEYS}
    parts = {"kind": "fall", "env": plain, "seed": seed}

    def measure() -> torch.Tensor:
        probe_cfg = OmegaConf.merge(OmegaConf.create(plain), {"input_noise": 0.0})
        env = make_environment(probe_cfg, fall_sampler("forward", probe_cfg),
                               num_envs=int(probe_cfg.probe_envs), seed=seed)
        try:
            return probe_input_scale(env, int(probe_cfg.probe_steps), max(probe_cfg.falls.mass_kg))
        finally:
            env.close()

    return cached_input_scale(parts, measure, cache_dir)


def make_gym_environment(env_cfg: Any, seed: int | None = None, device: str = "cpu") -> EnvBase:
    """A Gymnasium task for the environment-agnostic agent (``env=gym env.id=...``)."""
    def one():
        return GymEnv(env_cfg.id, device=device)
    base = one() if int(env_cfg.num_envs) == 1 else SerialEnv(int(env_cfg.num_envs), one)
    env = TransformedEnv(base, Compose(DoubleToFloat(), RewardSum()))
    if seed is not None:
        env.set_seed(seed)
    return env


def gym_input_scale(env_cfg: Any, seed: int = 0, cache_dir: str | None = None) -> torch.Tensor:
    parts = {"kind": "gym", "id": env_cfg.id, "steps": int(env_cfg.probe_steps), "seed": seed}
    return cached_input_scale(parts, lambda: probe_input_scale(make_gym_environment(env_cfg, seed),
                                                               int(env_cfg.probe_steps)), cache_dir)


def make_collector(env: EnvBase, policy, *, steps_per_batch: int, total_frames: int, init_random_frames: int,
                   device: str | torch.device = "cpu") -> Collector:
    """Batches of ``steps_per_batch`` control steps of every parallel env; random actions first."""
    copies = max(1, int(torch.Size(env.batch_size).numel()))
    return Collector(env, policy, frames_per_batch=copies * steps_per_batch, total_frames=total_frames,
                             init_random_frames=init_random_frames, policy_device=device, env_device="cpu",
                             storing_device="cpu", auto_register_policy_transforms=False)


def zero_policy(td):
    """The freed baseline's (and the locked baseline's) controller: no motor torque."""
    return td.set("action", torch.zeros(td.batch_size + (len(ACTUATED_JOINTS),), device=td.device))

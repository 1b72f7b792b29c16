"""Each policy input's maximum absolute value: the scale of Eq. 4.2 and of Appendix A's noise.

Appendix A: the maxima are measured over random-action steps with actions uniform over the
action space; where a maximum is known (total mass, actuator torque) the known value is used.
The measurement costs seconds to a minute, so it is cached on disk, keyed on everything it
depends on (the MJCF file, the env configuration, the number of steps, the seed).
"""

from __future__ import annotations

import hashlib
import json
import random
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import step_mdp

from safefall.checkpoint import CheckpointError, load, save_atomic
from safefall.simulation.env import POLICY_OBSERVATION_KEYS
from safefall.simulation.model import DEFAULT_XML, Humanoid


def observation_layout(env: EnvBase) -> dict[str, slice]:
    """Where each observation entry sits in the assembled ``"observation"`` vector."""
    out, start = {}, 0
    for key in POLICY_OBSERVATION_KEYS:
        width = env.observation_spec[key].shape[-1]
        out[key] = slice(start, start + width)
        start += width
    return out


def known_maxima(humanoid: Humanoid, max_mass_kg: float) -> dict[str, np.ndarray]:
    """Inputs whose maximum is known: total mass and actuator torque (gear = peak torque)."""
    return {"mass": np.array([max_mass_kg]), "actuator_torque": humanoid.gear.copy()}


@torch.no_grad()
def probe_input_scale(env: EnvBase, steps: int, max_mass_kg: float | None = None) -> torch.Tensor:
    """Max |value| of every element of ``"observation"`` over ``steps`` uniformly random
    transitions (summed over the env's parallel copies). With ``max_mass_kg`` (the fall env),
    mass and torque take their known maxima."""
    if steps <= 0:
        raise ValueError(f"probe steps must be positive, got {steps}")
    copies = max(1, int(np.prod(env.batch_size)))
    td = env.reset()
    max_abs = td["observation"].reshape(-1, td["observation"].shape[-1]).abs().amax(0)
    for _ in range(-(-steps // copies)):
        td = env.rand_step(td)
        obs = td["next", "observation"]
        max_abs = torch.maximum(max_abs, obs.reshape(-1, obs.shape[-1]).abs().amax(0))
        td = step_mdp(td)
        if td["done"].any():
            td = env.reset(td.set("_reset", td["done"].clone()))
    if max_mass_kg is not None:
        layout = observation_layout(env)
        for key, value in known_maxima(env.base_env.humanoid, max_mass_kg).items():
            max_abs[layout[key]] = torch.as_tensor(value, dtype=max_abs.dtype)
    return torch.clamp(max_abs, min=1e-6)


def cache_key(parts: dict[str, Any]) -> str:
    """A digest of what a probe depends on; the MJCF's bytes are always part of it."""
    blob = json.dumps(parts, sort_keys=True, default=str).encode() + DEFAULT_XML.read_bytes()
    return hashlib.sha256(blob).hexdigest()[:20]


def cached_input_scale(parts: dict[str, Any], measure: Callable[[], torch.Tensor],
                       cache_dir: str | Path | None = None) -> torch.Tensor:
    """The cached probe result for ``parts``, measuring (and caching) it on a miss.

    The measurement draws its random actions from torch's global generator; it runs on a fork of
    that generator (and of Python's), so a run's random stream, and with it the run, is the same
    whether the probe was cached or measured."""
    root = Path(cache_dir).expanduser() if cache_dir else Path.home() / ".cache" / "safefall"
    path = root / "probe" / f"{cache_key(parts)}.pt"
    if path.is_file():
        try:
            return load(path)["max_abs"]
        except (CheckpointError, KeyError):
            pass  # a broken cache entry is measured again and replaced
    state = random.getstate()
    with torch.random.fork_rng(devices=[]):
        scale = measure()
    random.setstate(state)
    save_atomic({"max_abs": scale, "parts": json.dumps(parts, sort_keys=True, default=str)}, path)
    return scale

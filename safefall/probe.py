"""Each policy input's maximum absolute value, the scale of Appendix A's noise (and of Eq. 4.2).

Appendix A: the maxima are measured over random-action steps with actions uniform over the
action space; where a maximum is known (total mass, actuator torque) the known value is used.
"""

from __future__ import annotations

import numpy as np
import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import step_mdp

from safefall.env import POLICY_OBSERVATION_KEYS
from safefall.model import Humanoid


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


def probe_input_scale(env: EnvBase, steps: int, max_mass_kg: float) -> torch.Tensor:
    """Max |value| of every element of ``"observation"`` over ``steps`` uniformly random actions
    (counted per fall, i.e. ``steps`` control steps of each of the env's N falls)."""
    if steps <= 0:
        raise ValueError(f"probe steps must be positive, got {steps}")
    td = env.reset()
    max_abs = td["observation"].abs().amax(0)
    for _ in range(steps):
        td = env.rand_step(td)
        max_abs = torch.maximum(max_abs, td["next", "observation"].abs().amax(0))
        td = step_mdp(td)
        if td["done"].any():
            td = env.reset(td.set("_reset", td["done"].clone()))
    layout = observation_layout(env)
    for key, value in known_maxima(env.base_env.humanoid, max_mass_kg).items():
        max_abs[layout[key]] = torch.as_tensor(value, dtype=max_abs.dtype)
    return torch.clamp(max_abs, min=1e-6)


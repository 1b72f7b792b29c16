"""What the thesis layers on top of the bare fall simulation, one TorchRL ``Transform`` each.

* :class:`ActionLowPass`: the 30 Hz first-order low-pass filter on the motor signal (4.1.2).
* :class:`ObservationAssembly`: the policy's input vector (4.1.4).
* :class:`InputNoise`: Gaussian input noise, 2 % of each input's max |value| (Appendix A, Eq. 1).

State that must survive between steps (the filter's last output) lives in the TensorDict and in
the specs, the way TorchRL's ``StepCounter`` keeps its count, so batched and parallel envs work.
Randomness is drawn from the base env's generator, so ``env.set_seed`` reproduces it. The total
mass of a fall (4.1.2, item 4) is not a transform: the fall sampler draws it with the rest of the
initial state, and the env sets it in one place (``FallEnv.set_total_mass``).
"""

from __future__ import annotations

import math
from typing import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import CatTensors, Transform

from safefall.simulation.env import POLICY_OBSERVATION_KEYS


def _reset_mask(tensordict: TensorDictBase | None, batch: int, device) -> torch.Tensor:
    """The envs being reset, shape [N] (all of them when no ``_reset`` entry is given)."""
    reset = None if tensordict is None else tensordict.get("_reset", None)
    if reset is None:
        return torch.ones(batch, dtype=torch.bool, device=device)
    return reset.reshape(batch)


class ActionLowPass(Transform):
    """First-order low-pass filter on the action sent to the motors, y_k = y_{k-1} + a (u_k - y_{k-1}).

    ``a = 1 - exp(-2 pi f_c / f_control)`` is the exact discretisation of a first-order lag with
    time constant 1 / (2 pi f_c) held over one control period, so the cut-off is the same at
    100 Hz and 1 kHz control. The thesis states 30 Hz (section 4.1.2); its code used a 33 ms time
    constant (4.8 Hz, reference-facts); ``cutoff_hz`` picks. The filter output is reset with the
    episode to the base env's ``hold_actions()`` where it has one, the action that holds the
    initial pose (no torque; under ``env.setpoint``, the initial pose's targets), else to zero.
    The agent's own (unfiltered) action stays in the TensorDict, which is what SAC must learn
    from; the base env, and so the actuation cost of Eq. 4.7, sees the filtered one.
    """

    def __init__(self, cutoff_hz: float, control_hz: float, action_key: str = "action",
                 state_key: str = "action_filter_state"):
        if cutoff_hz <= 0 or control_hz <= 0:
            raise ValueError(f"cutoff_hz and control_hz must be positive, got {cutoff_hz} and {control_hz}")
        super().__init__(in_keys=[], out_keys=[], in_keys_inv=[action_key], out_keys_inv=[action_key])
        self.cutoff_hz = float(cutoff_hz)
        self.control_hz = float(control_hz)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * self.cutoff_hz / self.control_hz)
        self.action_key = action_key
        self.state_key = state_key

    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.action_key)
        prev = tensordict.get(self.state_key, None)
        if prev is None:
            prev = torch.zeros_like(action)
        tensordict.set(self.action_key, prev + self.alpha * (action - prev))
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        # ``tensordict`` is the env's input after _inv_call: its action is the filter's new output
        next_tensordict.set(self.state_key, tensordict.get(self.action_key).clone())
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        spec = self.parent.full_action_spec[self.action_key]
        reset = _reset_mask(tensordict, spec.shape[0], spec.device)
        prev = tensordict.get(self.state_key, None) if tensordict is not None else None
        hold = getattr(self.parent.base_env, "hold_actions", None)
        start = spec.zero() if hold is None else hold().to(spec.device, spec.dtype).reshape(spec.shape)
        state = start if prev is None else torch.where(reset.unsqueeze(-1), start, prev)
        tensordict_reset.set(self.state_key, state)
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        action = self.parent.full_action_spec[self.action_key]
        observation_spec[self.state_key] = Bounded(-1.0, 1.0, shape=action.shape, dtype=action.dtype,
                                                   device=action.device)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict


class ObservationAssembly(CatTensors):
    """The policy input of section 4.1.4, concatenated in a fixed order into ``"observation"``:
    actuator angle, velocity and applied torque (8 each), total mass, and per IMU the
    accelerometer, gyroscope, velocimeter and gravity vector (6 IMUs x 3 axes each): 97 numbers;
    106 with ``env.observe_arms`` (``policy_observation_keys``), the arm pose appended last."""

    def __init__(self, in_keys: Sequence[str] = POLICY_OBSERVATION_KEYS, out_key: str = "observation"):
        super().__init__(in_keys=list(in_keys), out_key=out_key, del_keys=False, sort=False)


class InputNoise(Transform):
    """Appendix A, Eq. 1: u_i ~ N(u_i, fraction * max|u_i|) on every policy input, every step.

    ``max_abs`` holds each input's maximum absolute value (see ``safefall.simulation.probe``).
    """

    def __init__(self, max_abs: torch.Tensor, fraction: float = 0.02, in_keys: Sequence[str] = ("observation",)):
        if fraction < 0:
            raise ValueError(f"noise fraction must be >= 0, got {fraction}")
        super().__init__(in_keys=list(in_keys), out_keys=list(in_keys))
        self.register_buffer("std", fraction * torch.as_tensor(max_abs, dtype=torch.float32).abs())
        self.fraction = float(fraction)

    def _apply_transform(self, obs: torch.Tensor) -> torch.Tensor:
        noise = self.parent.base_env.rng.standard_normal(obs.shape)
        return obs + self.std.to(obs.device) * torch.as_tensor(noise, dtype=obs.dtype, device=obs.device)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)


class EpisodeSums(Transform):
    """Running per-episode sums of step outputs (the return and each reward term), for logging.

    TorchRL's ``RewardSum`` only sums entries of the reward spec; the reward terms are
    observations, so this sums any float entry of the observation or reward spec, reset with
    the episode.
    """

    def __init__(self, in_keys: Sequence, out_keys: Sequence):
        super().__init__(in_keys=list(in_keys), out_keys=list(out_keys))

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        for src, dst in zip(self.in_keys, self.out_keys):
            next_tensordict.set(dst, tensordict.get(dst) + next_tensordict.get(src))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        for src, dst in zip(self.in_keys, self.out_keys):
            shape = self._source_spec(src).shape
            zeros = torch.zeros(shape, device=tensordict_reset.device)
            prev = tensordict.get(dst, None) if tensordict is not None else None
            if prev is not None:
                reset = _reset_mask(tensordict, shape[0], zeros.device).reshape(-1, *([1] * (len(shape) - 1)))
                zeros = torch.where(reset, zeros, prev)
            tensordict_reset.set(dst, zeros)
        return tensordict_reset

    def _source_spec(self, key):
        parent = self.parent
        specs = parent.full_reward_spec if key in parent.full_reward_spec.keys(True) else parent.full_observation_spec
        return specs[key]

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for src, dst in zip(self.in_keys, self.out_keys):
            spec = self._source_spec(src)
            observation_spec[dst] = Unbounded(shape=spec.shape, dtype=spec.dtype, device=spec.device)
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return tensordict

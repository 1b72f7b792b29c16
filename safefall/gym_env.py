"""The fall task as a Gymnasium env, for Stable-Baselines3, CleanRL or any Gymnasium-API agent:

    import gymnasium, safefall
    env = gymnasium.make("safefall/ExoFall-v0", direction="forward")
    obs, info = env.reset(seed=0)                       # one fall of the training distribution (4.1.2)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

One fall per episode, the same physics, observations (the 97 inputs of 4.1.4) and per-step
reward (Eq. 4.4-4.7) as :func:`safefall.make_env`, whose single-fall TorchRL env it wraps. The
episode ends by truncation after ``env.episode_s`` (2 s: 200 steps at 100 Hz).

What it cannot do for you: the thesis trains on *rewritten* rewards (Eq. 4.1), a trajectory-level
transformation applied when a finished episode enters the replay buffer
(:class:`safefall.learning.replay.RewardRewritingWriter`). ``info`` carries the two halves of every
step's reward, ``reward_future`` and ``reward_immediate``, so an agent's buffer can apply it;
without it the env's reward is the unmodified sum of the two.

``env`` is the configuration to start from instead of the defaults, as in :func:`safefall.make_env`:
pass a loaded controller's ``.env_config`` to roll it out in the env it was trained in (the shipped
backward controller filters at the thesis's code's 4.8 Hz, not 30 Hz). Keyword ``overrides`` are
``env.*`` keys on top of it.

``reset(options={"fall": ...})`` runs a chosen fall instead of a sampled one: a ``FallSpec`` or a
test-case name of the env's direction (``"T0"`` ... ``"T_AB"``).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from torchrl.envs.utils import step_mdp

from safefall.simulation.falls import FallSpec, check_direction
from safefall.simulation.model import ACTUATED_JOINTS, PART_NAMES
from safefall.simulation.reward import TERMS

ENV_ID = "safefall/ExoFall-v0"


class _ChosenOrSampled:
    """A fall source: the fall ``reset`` was given, else a draw from the training sampler."""

    def __init__(self, sampler):
        self.sampler = sampler
        self.chosen: FallSpec | None = None

    def sample(self, rng: np.random.Generator, count: int, slots: np.ndarray) -> list[FallSpec]:
        if self.chosen is not None:
            return [self.chosen] * count
        return self.sampler.sample(rng, count, slots)


class ExoFallEnv(gymnasium.Env):
    """One safe fall: ``Box(-inf, inf, (97,))`` observations, ``Box(-1, 1, (8,))`` actions (the
    normalised torques of the exoskeleton's eight leg joints, filtered as in training: 30 Hz by
    default, ``env.lowpass_cutoff_hz`` of the configuration given).

    ``info`` after every step: ``reward_future``, ``reward_immediate``, ``reward_terms`` (each of
    Table 2's terms), ``head_hit``, ``impacts`` (per Table 2 part: ``hit``, ``impact_velocity_mps``,
    ``max_force_N``) and ``fall`` (the FallSpec as a dict)."""

    metadata = {"render_modes": []}

    def __init__(self, direction: str = "forward", control_hz: float = 100.0, render_mode: str | None = None,
                 env: Any = None, **overrides: Any):
        from safefall.api import env_config, fall_env
        from safefall.config import fall_sampler

        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r} is not supported; valid choices: [None] "
                             "(films of a fall: python run.py task=render)")
        check_direction(direction)
        cfg = env_config(env, **overrides)
        self.direction = direction
        self._source = _ChosenOrSampled(fall_sampler(direction, cfg))
        self._env = fall_env(cfg, self._source, num_envs=1, control_hz=control_hz, record_head_acceleration=False)
        obs_dim = int(self._env.observation_spec["observation"].shape[-1])
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (len(ACTUATED_JOINTS),), np.float32)
        self._td = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(int(seed))
        self._source.chosen = self._chosen_fall((options or {}).get("fall"))
        self._td = self._env.reset()
        return self._obs(self._td), {"fall": self._env.base_env.current_falls[0].to_dict()}

    def step(self, action):
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        action = torch.as_tensor(np.asarray(action, dtype=np.float32)).reshape(1, -1)
        td = self._env.step(self._td.set("action", action))
        nxt = td["next"]
        reward = float(nxt["reward"][0, 0])
        terminated, truncated = bool(nxt["terminated"][0, 0]), bool(nxt["truncated"][0, 0])
        info = self._info(nxt)
        self._td = step_mdp(td)
        return self._obs(nxt), reward, terminated, truncated, info

    def close(self) -> None:
        self._env.close()

    # ---- helpers ----------------------------------------------------------------------------
    def _chosen_fall(self, fall: FallSpec | str | None) -> FallSpec | None:
        if fall is None or isinstance(fall, FallSpec):
            return fall
        from safefall.api import test_cases

        cases = {c.name: c for c in test_cases(self.direction)}
        if fall not in cases:
            raise ValueError(f"unknown fall {fall!r}; give a FallSpec or one of {list(cases)}")
        return cases[fall]

    @staticmethod
    def _obs(td) -> np.ndarray:
        return td["observation"][0].numpy().astype(np.float32)

    def _info(self, nxt) -> dict[str, Any]:
        hit = nxt["impacts", "hit"][0].numpy()
        velocity = nxt["impacts", "impact_velocity"][0].numpy()
        force = nxt["impacts", "max_force"][0].numpy()
        return {
            "reward_future": float(nxt["reward_future"][0, 0]),
            "reward_immediate": float(nxt["reward_immediate"][0, 0]),
            "reward_terms": {t: float(nxt["reward_terms", t][0, 0]) for t in TERMS},
            "head_hit": bool(hit[PART_NAMES.index("head")]),
            "impacts": {p: {"hit": bool(hit[i]), "impact_velocity_mps": float(velocity[i]),
                            "max_force_N": float(force[i])} for i, p in enumerate(PART_NAMES)},
            "fall": self._env.base_env.current_falls[0].to_dict(),
        }


def register() -> None:
    """Register ``safefall/ExoFall-v0`` with Gymnasium (``import safefall`` does it once)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="safefall.gym_env:ExoFallEnv", disable_env_checker=False)

"""Oracle demonstrations in the replay buffer (``train.demos``; not in the thesis).

The per-fall oracle (:mod:`safefall.reporting.oracle`) keeps the head off the floor in nearly every
uniform forward fall, while the learned policies plateau at a head-hit rate of about 0.3
(docs/experiments.md): the reward's head-safe optimum exists, the learner does not find it. RLPD
(Ball et al. 2023, "Efficient Online Reinforcement Learning with Offline Data") is the simplest
way to hand such solutions to an off-policy learner: keep them in a second buffer and draw a fixed
share of every minibatch (``train.demo_fraction``, RLPD's symmetric 0.5) from it. Nothing else in
SAC changes; there is no behaviour-cloning term.

A demonstration is an oracle JSON's fall and the knots of the highest-return head-safe rollout
the search saw there (``safe_knots``). :func:`demo_buffer` replays
each command sequence open-loop in the *training* env (its transforms, reward weights and
physics), so the transitions carry the observations, rewards (Eq. 4.4-4.7, rewritten by Eq. 4.1 as
the online ones are) and flags that training itself would have produced. The env's initial-state
jitter differs from the oracle's, so a replay may hit the head where the oracle's rollout did not;
only head-safe replays are kept, and their count is reported.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import ReplayBuffer

from safefall.reporting.oracle import HEAD, knot_commands
from safefall.simulation.falls import FallSpec, FixedFalls
from safefall.learning.replay import TRAJ_KEY, make_replay_buffer


class DemoError(ValueError):
    """A demonstrations file could not be used; the message names the file and the problem."""


def load_demos(path: str | Path, direction: str) -> tuple[list[FallSpec], list[np.ndarray]]:
    """The falls of an oracle JSON in which a head-safe rollout was seen, and the [K, M] command
    knots of the highest-return one (``safe_knots``)."""
    path = Path(path)
    if not path.is_file():
        raise DemoError(f"demonstrations file not found: {path} (write one with python -m safefall.reporting.oracle "
                        f"{direction} --seed 1 --json FILE)")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise DemoError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(data, dict) or not isinstance(data.get("falls"), list):
        raise DemoError(f"{path}: not an oracle result (expected a mapping with a 'falls' list)")
    if data.get("direction") != direction:
        raise DemoError(f"{path}: demonstrations of direction {data.get('direction')!r}, the run trains "
                        f"direction={direction!r}")
    falls, knots = [], []
    for i, entry in enumerate(data["falls"]):
        if entry.get("best_safe_return") is None and not entry.get("saved"):
            continue  # no head-safe rollout was seen
        if entry.get("safe_knots") is None:
            raise DemoError(f"{path}: fall {i} has no 'safe_knots' (written by an oracle from before they were kept; "
                            "run it again)")
        try:
            falls.append(FallSpec(**entry["fall"]))
        except (TypeError, ValueError) as err:
            raise DemoError(f"{path}: fall {i}: {err}") from None
        k = np.asarray(entry["safe_knots"], dtype=np.float64)
        if k.ndim != 2 or (knots and k.shape != knots[0].shape):
            raise DemoError(f"{path}: fall {i}: knots of shape {k.shape}; expected one [K, M] shape for all")
        knots.append(k)
    if not falls:
        raise DemoError(f"{path}: no head-safe demonstration in {len(data['falls'])} falls")
    return falls, knots


def replay_demos(cfg: Any, falls: Sequence[FallSpec], knots: Sequence[np.ndarray], keep: Sequence,
                 seed: int) -> tuple[TensorDictBase, int]:
    """Every demonstration run open-loop in the training env; (the head-safe episodes' transitions,
    [n * T] with one trajectory id per fall and only the ``keep`` keys; the count n kept)."""
    from safefall.learning.factory import make_environment

    steps = int(round(float(cfg.env.episode_s) * float(cfg.env.control_hz)))
    commands = torch.as_tensor(knot_commands(np.stack(knots), steps), dtype=torch.float32)  # [N, T, M]
    env = make_environment(cfg.env, FixedFalls(list(falls)), num_envs=len(falls), record_head_acceleration=False,
                           seed=seed)
    if commands.shape[-1] != env.action_spec.shape[-1]:
        env.close()
        raise DemoError(f"demonstrations command {commands.shape[-1]} motors, the env has {env.action_spec.shape[-1]}")
    t = 0

    def open_loop(td: TensorDictBase) -> TensorDictBase:
        nonlocal t
        td.set("action", commands[:, t])
        t += 1
        return td

    try:
        data = env.rollout(steps, policy=open_loop, break_when_any_done=False)  # [N, T]
    finally:
        env.close()
    if not bool(data["next", "done"][:, -1].all()):
        raise DemoError(f"the demonstrations' episodes did not end after {steps} steps")
    safe = ~data["next", "impacts", "hit"][:, -1, HEAD].reshape(-1)
    data.set(TRAJ_KEY, torch.arange(len(falls)).unsqueeze(-1).expand(len(falls), steps).clone())
    data = data[safe]
    return data.reshape(-1).select(*keep), int(safe.sum())


def demo_split(fraction: float, batch_size: int) -> tuple[int, int]:
    """(online, demonstration) transitions of a minibatch of ``batch_size``: ``round(fraction *
    batch_size)`` demonstrations, at least one of each (RLPD's symmetric sampling at 0.5)."""
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"train.demo_fraction must be in (0, 1), got {fraction}")
    if batch_size < 2:
        raise ValueError(f"mixing demonstrations into a minibatch needs a batch of at least 2, got {batch_size}")
    n_demo = max(1, min(batch_size - 1, int(round(fraction * batch_size))))
    return batch_size - n_demo, n_demo


def demo_buffer(cfg: Any, keep: Sequence, writer, seed: int, batch_size: int) -> tuple[ReplayBuffer, int, int]:
    """The demonstrations of ``train.demos`` replayed into their own buffer (written by ``writer``,
    so Eq. 4.1 rewrites them as it rewrites online episodes), sampled ``batch_size`` at a time;
    (buffer, falls kept, head-safe falls in the file)."""
    falls, knots = load_demos(cfg.train.demos, str(cfg.direction.name))
    data, kept = replay_demos(cfg, falls, knots, keep, seed)
    if kept == 0:
        raise DemoError(f"{cfg.train.demos}: none of its {len(falls)} head-safe demonstrations stayed head-safe "
                        "in the training env")
    buffer = make_replay_buffer(data.batch_size.numel(), batch_size, writer)
    buffer.extend(data)
    return buffer, kept, len(falls)


class MixedSampler:
    """One minibatch from each buffer, concatenated: the online buffer's and the demonstrations'
    batch sizes (:func:`demo_split`) make the mix."""

    def __init__(self, online: ReplayBuffer, demos: ReplayBuffer):
        self.online, self.demos = online, demos

    def sample(self) -> TensorDictBase:
        return torch.cat([self.online.sample(), self.demos.sample()], 0)

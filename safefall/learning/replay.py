"""The replay buffer with the thesis's trajectory-level reward rewriting (Eq. 4.1).

When an episode ends, every transition's reward becomes

    r_t = r_imm,t + sum_{k=0}^{T} lambda^k / (sum_{j=0}^{T} lambda^j) * r_future,t+k

(lambda = 0.98, T = 20, Table 1), so the large impact penalty reaches the actions that caused it
(section 4.1.1). Future parts past the end of the episode count as zero; the denominator is the
full sum of the weights, so the rewritten reward keeps the scale of the original (reference-facts).

:class:`RewardRewritingWriter` knows the reward keys and nothing of MuJoCo. Collectors hand it
flat batches in which several parallel falls are interleaved and an episode may span batches: it
groups transitions by trajectory id, holds unfinished episodes back and writes an episode only
once its last transition (done) has arrived. Its pending episodes are part of its state_dict.

The same writer can also turn each finished episode into n-step transitions (``agent.n_step``, not
in the thesis): the reward becomes sum_{k<n} gamma^k r_{t+k} of the (rewritten) rewards, the next
state the one n steps on, and ``steps_to_next_obs`` the n (fewer near the episode's end) that
TorchRL's value estimators and the fused loss raise gamma to when they bootstrap.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any, Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, RandomSampler, ReplayBuffer
from torchrl.data.replay_buffers.samplers import Sampler
from torchrl.data.replay_buffers.writers import TensorDictRoundRobinWriter
from torchrl.envs import Transform

TRAJ_KEY = ("collector", "traj_ids")
#: Steps between a stored transition's state and its next state (n-step returns); TorchRL's value
#: estimators discount the bootstrap by gamma ** this when the key is present.
STEPS_KEY = "steps_to_next_obs"


def _discounted_windows(x: torch.Tensor, decay: float, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    """sum_{k<width} decay^k x_{t+k} for every t of a 1-D episode, zero past its end; and the weights."""
    weights = float(decay) ** torch.arange(width, dtype=x.dtype, device=x.device)
    windows = torch.cat([x, x.new_zeros(width - 1)]).unfold(0, width, 1)  # [L, width]: x_t ... x_{t+width-1}
    return windows @ weights, weights


def rewrite_rewards(future: torch.Tensor, immediate: torch.Tensor, lam: float, horizon: int) -> torch.Tensor:
    """Eq. 4.1 over one episode; ``future`` and ``immediate`` have shape [L] or [L, 1]."""
    summed, weights = _discounted_windows(future.reshape(-1), lam, horizon + 1)
    return (immediate.reshape(-1) + summed / weights.sum()).reshape(future.shape)


def n_step_transitions(episode: TensorDictBase, n: int, gamma: float,
                       reward_key=("next", "reward")) -> TensorDictBase:
    """One whole episode as n-step transitions: for each t, the reward sum_{k<m} gamma^k r_{t+k},
    the ``next`` entries (state, done, terminated) of step t + m - 1 and ``steps_to_next_obs`` m,
    with m = min(n, L - t). Near the end the sum stops at the episode's last step, whose flags say
    whether the target bootstraps (truncated) or not (terminated). n = 1 returns the episode as it is."""
    if n < 1:
        raise ValueError(f"n-step returns need n >= 1, got {n}")
    if n == 1:
        return episode
    length = episode.shape[0]
    t = torch.arange(length)
    last = (t + n - 1).clamp(max=length - 1)
    reward = episode.get(reward_key)
    out = episode.clone(recurse=False)
    out.set("next", episode.get("next")[last])
    out.set(reward_key, _discounted_windows(reward.reshape(-1), gamma, n)[0].reshape(reward.shape))
    out.set(STEPS_KEY, (last - t + 1).to(reward.dtype).reshape(reward.shape))
    return out


class RewardRewritingWriter(TensorDictRoundRobinWriter):
    """Round-robin writer that rewrites rewards per finished episode before storing them (Eq. 4.1),
    and makes n-step transitions of them when ``n_step`` > 1 (``rewrite=False``: only that)."""

    def __init__(self, lam: float = 0.98, horizon: int = 20, *, n_step: int = 1, gamma: float = 0.99,
                 rewrite: bool = True, traj_key=TRAJ_KEY,
                 future_key=("next", "reward_future"), immediate_key=("next", "reward_immediate"),
                 reward_key=("next", "reward"), done_key=("next", "done")):
        if not 0.0 <= lam <= 1.0:
            raise ValueError(f"lambda must be in [0, 1], got {lam}")
        if horizon < 0:
            raise ValueError(f"the rewriting horizon T must be >= 0, got {horizon}")
        if int(n_step) < 1:
            raise ValueError(f"n_step must be >= 1 (1 = one-step targets, as the thesis), got {n_step}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        super().__init__()
        self.lam, self.horizon = float(lam), int(horizon)
        self.n_step, self.gamma, self.rewrite = int(n_step), float(gamma), bool(rewrite)
        self.traj_key, self.future_key, self.immediate_key = traj_key, future_key, immediate_key
        self.reward_key, self.done_key = reward_key, done_key
        self._pending: dict[int, list[TensorDictBase]] = {}

    @property
    def pending_transitions(self) -> int:
        """Transitions held back because their episode has not ended yet."""
        return sum(len(c) for chunks in self._pending.values() for c in chunks)

    def extend(self, data: TensorDictBase) -> torch.Tensor:
        if data.batch_size.numel() == 0:
            return torch.zeros(0, dtype=torch.long)
        data = data.reshape(-1)
        traj = data.get(self.traj_key).reshape(-1)
        done = data.get(self.done_key).reshape(-1)
        finished = []
        for tid in torch.unique(traj).tolist():  # order of first appearance is irrelevant: ids are independent
            mask = traj == tid
            chunk = data[mask]
            self._pending.setdefault(tid, []).append(chunk)
            if done[mask][-1]:
                finished.append(tid)
        if not finished:
            return torch.zeros(0, dtype=torch.long)
        episodes = [self._finish(tid) for tid in finished]
        return super().extend(torch.cat(episodes, 0))

    def _finish(self, tid: int) -> TensorDictBase:
        episode = torch.cat(self._pending.pop(tid), 0)
        if episode.get(self.done_key)[:-1].any():
            raise ValueError(f"trajectory {tid} has a done flag before its last transition; "
                             "trajectory ids must change at every episode boundary")
        if self.rewrite:
            reward = rewrite_rewards(episode.get(self.future_key), episode.get(self.immediate_key), self.lam,
                                     self.horizon)
            episode.set(self.reward_key, reward.to(episode.get(self.reward_key).dtype))
        return n_step_transitions(episode, self.n_step, self.gamma, self.reward_key)

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["pending"] = {str(tid): torch.cat(chunks, 0).to_dict() for tid, chunks in self._pending.items()}
        state["pending_sizes"] = {str(tid): sum(len(c) for c in chunks) for tid, chunks in self._pending.items()}
        return state

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        state = dict(state_dict)
        pending = state.pop("pending", {})
        sizes = state.pop("pending_sizes", {})
        super().load_state_dict(state)
        self._pending = {int(tid): [TensorDict.from_dict(td, batch_size=[sizes[tid]])] for tid, td in pending.items()}


class MirrorAugmentation(Transform):
    """Replaces a random ``fraction`` of every sampled minibatch by its mirror twins (not in the
    thesis): observation, next observation and action reflected through the pilot's sagittal plane
    (``safefall.simulation.symmetry``), reward and done unchanged, which is the transition the
    mirrored fall would have produced. At 0.5 the minibatches come from the buffer's falls and
    their mirror images in equal shares, so a policy learns left and right from either.

    A sample-time transform of the replay buffer: the stored transitions, the writer's Eq. 4.1
    rewriting and checkpoints are untouched. Draws on torch's global generator (seeded per run)."""

    def __init__(self, observation_mirror, action_mirror, fraction: float = 0.5,
                 observation_keys=("observation", ("next", "observation")), action_key="action"):
        if not 0.0 < fraction <= 1.0:
            raise ValueError(f"mirror fraction must be in (0, 1], got {fraction}")
        super().__init__()
        self.observation_mirror, self.action_mirror = observation_mirror, action_mirror
        self.fraction = float(fraction)
        self.observation_keys, self.action_key = tuple(observation_keys), action_key

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = tensordict.batch_size[0]
        rows = torch.rand(n) < self.fraction
        if not rows.any():
            return tensordict
        maps = {key: self.observation_mirror for key in self.observation_keys}
        maps[self.action_key] = self.action_mirror
        for key, mirror in maps.items():
            x = tensordict.get(key)
            tensordict.set(key, torch.where(rows.unsqueeze(-1), mirror(x), x))
        return tensordict

    _call = forward


class PriorityReplay(Sampler):
    """Proportional prioritised replay (Schaul et al. 2016; not in the thesis, ``agent.priority_alpha``).

    Transition i is drawn with probability q_i / sum_j q_j, q_i = (|TD error_i| + eps)^alpha; a new
    transition gets the highest priority seen so far, so each is replayed at least about once. The
    minibatch carries importance weights w_i = (N P(i))^-beta, divided by the minibatch's largest, under
    ``priority_weight`` (TorchRL's key), which the critics' loss multiplies each squared error by.

    Why: a forward fall's head impact is one transition in 200, and the falls with the arms far back,
    where the forward controllers still hit the head (docs/experiments.md), are a quarter of the
    buffer. Uniform replay spends most updates on transitions the critics already predict.

    TorchRL's own ``PrioritizedSampler`` keeps its priorities in segment trees of its C++ extension,
    which does not load against this project's torch (an ABI mismatch in the torchrl wheel), and which
    ``torch.load(weights_only=True)`` could not read back from a checkpoint either. This one is plain
    torch: the priorities in blocks of ``block`` entries with a running sum per block, so a draw picks a
    block by its sum and an entry within it (a multinomial over the block sums and an inverse CDF
    within the block: 0.2 ms for 128 draws from 10^6 on one core, where one multinomial over
    128 x 1024 rows took 3.4 ms), and its state_dict is tensors."""

    def __init__(self, max_capacity: int, alpha: float, beta: float, eps: float = 1e-6, block: int = 256):
        if max_capacity <= 0:
            raise ValueError(f"prioritised replay needs a positive capacity, got {max_capacity}")
        if not 0.0 < alpha <= 1.0 or not 0.0 <= beta <= 1.0:
            raise ValueError(f"prioritised replay needs alpha in (0, 1] and beta in [0, 1], got alpha={alpha}, beta={beta}")
        self.alpha, self.beta, self.eps, self.block = float(alpha), float(beta), float(eps), int(block)
        self.capacity = int(max_capacity)
        self._empty()

    def _empty(self) -> None:
        blocks = -(-self.capacity // self.block)
        self._q = torch.zeros(blocks, self.block, dtype=torch.float64)  # q_i = p_i^alpha; zero = empty slot
        self._sums = torch.zeros(blocks, dtype=torch.float64)
        self._max_priority = 1.0  # raw p, the priority a new transition is written at

    def _set(self, index: torch.Tensor, q: torch.Tensor) -> None:
        index = torch.as_tensor(index, dtype=torch.long).reshape(-1)
        self._q.view(-1)[index] = q.to(torch.float64).expand(index.shape)
        touched = torch.unique(index // self.block)
        self._sums[touched] = self._q[touched].sum(-1)  # re-summed, so rounding never accumulates

    def extend(self, index: torch.Tensor) -> None:
        self._set(index, torch.tensor(self._max_priority ** self.alpha))

    def add(self, index: int) -> None:
        self.extend(torch.as_tensor([index]))

    @property
    def default_priority(self) -> float:
        return self._max_priority

    def update_priority(self, index: torch.Tensor, priority: torch.Tensor, *, storage: Any = None) -> None:
        priority = torch.as_tensor(priority, dtype=torch.float64).reshape(-1).abs() + self.eps
        if not bool(torch.isfinite(priority).all()):
            raise ValueError("prioritised replay got a non-finite TD error: the critics have diverged")
        self._max_priority = max(self._max_priority, float(priority.max()))
        self._set(index, priority ** self.alpha)

    def sample(self, storage: Any, batch_size: int) -> tuple[torch.Tensor, dict]:
        held = len(storage)
        if held == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        total = self._sums.sum()
        blocks = torch.multinomial(self._sums.float(), batch_size, replacement=True, generator=self._rng)
        cumulative = self._q[blocks].cumsum(-1)  # an entry within each block by inverse CDF
        mass = torch.rand(batch_size, 1, dtype=cumulative.dtype, generator=self._rng) * cumulative[:, -1:]
        within = torch.searchsorted(cumulative, mass, right=True).squeeze(-1).clamp_max_(self.block - 1)
        index = (blocks * self.block + within).clamp_max_(held - 1)
        probability = self._q.view(-1)[index] / total
        weight = (held * probability) ** -self.beta
        return index, {"priority_weight": (weight / weight.max()).float()}

    def state_dict(self) -> dict[str, Any]:
        flat = self._q.view(-1)
        used = int(flat.nonzero().max()) + 1 if bool((flat > 0).any()) else 0
        return {"alpha": self.alpha, "beta": self.beta, "eps": self.eps, "block": self.block,
                "capacity": self.capacity, "q": flat[:used].clone(), "max_priority": self._max_priority}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        if int(state_dict["capacity"]) != self.capacity or float(state_dict["alpha"]) != self.alpha:
            raise ValueError(f"the checkpoint's prioritised replay has capacity {state_dict['capacity']} and alpha "
                             f"{state_dict['alpha']}, this run {self.capacity} and {self.alpha}: resume with the "
                             "agent.buffer_size and agent.priority_alpha it was started with")
        self.beta, self.eps, self.block = float(state_dict["beta"]), float(state_dict["eps"]), int(state_dict["block"])
        self._empty()
        q = state_dict["q"]
        if len(q):
            self._set(torch.arange(len(q)), q)
        self._max_priority = float(state_dict["max_priority"])

    def dumps(self, path) -> None:
        torch.save(self.state_dict(), Path(path) / "priority_replay.pt")

    def loads(self, path) -> None:
        self.load_state_dict(torch.load(Path(path) / "priority_replay.pt", weights_only=True))


def make_replay_buffer(size: int, batch_size: int, writer: TensorDictRoundRobinWriter | None = None,
                       device: str | torch.device = "cpu", transform: Transform | None = None,
                       priority_alpha: float = 0.0, priority_beta: float = 0.4) -> ReplayBuffer:
    """Uniform replay of ``size`` transitions (20,000 in the thesis: kept small on purpose, 4.1.1), or
    prioritised replay (:class:`PriorityReplay`) when ``priority_alpha`` > 0; ``transform`` acts on
    every sampled minibatch (e.g. :class:`MirrorAugmentation`)."""
    if size <= 0:
        raise ValueError(f"replay buffer size must be positive, got {size}")
    if batch_size <= 0:
        raise ValueError(f"batch size must be positive, got {batch_size}")
    sampler = (PriorityReplay(int(size), float(priority_alpha), float(priority_beta))
               if priority_alpha > 0 else RandomSampler())
    return ReplayBuffer(storage=LazyTensorStorage(int(size), device=device), sampler=sampler,
                        writer=writer or TensorDictRoundRobinWriter(), batch_size=int(batch_size), transform=transform)


def is_prioritised(buffer: Any) -> bool:
    """Whether ``buffer``'s minibatches come with importance weights whose priorities want updating."""
    return isinstance(getattr(buffer, "sampler", None), PriorityReplay)


def sample_prioritised(buffer: ReplayBuffer) -> tuple[TensorDictBase, torch.Tensor]:
    """A minibatch with its importance weights under ``priority_weight`` (TorchRL's key, which its
    losses and the fused ones read), and the storage indices to hand back to
    :func:`update_priorities`."""
    batch, info = buffer.sample(return_info=True)
    batch.set("priority_weight", torch.as_tensor(info["priority_weight"], dtype=torch.float32))
    return batch, torch.as_tensor(info["index"])


def update_priorities(buffer: ReplayBuffer, index: torch.Tensor, batch: TensorDictBase) -> None:
    """p_i = |TD error| of the update just made (``td_error``, which every loss writes into the batch)."""
    buffer.update_priority(index, batch.get("td_error").detach().to("cpu", torch.float32).reshape(-1))


def prioritised_update(buffer: ReplayBuffer, update: Callable[[TensorDictBase], dict], device: Any = "cpu") -> dict:
    """One update from a prioritised buffer, as training makes it (and the update benchmark times it):
    a weighted minibatch on ``device``, ``update`` on it, its TD errors written back as priorities."""
    batch, index = sample_prioritised(buffer)
    out = update(batch := batch.to(device))
    update_priorities(buffer, index, batch)
    return out


def buffer_state(buffer: ReplayBuffer) -> dict[str, Any]:
    """The buffer's state_dict with only the transitions it holds: a LazyTensorStorage's own state
    carries its whole capacity (a 10^6-transition buffer 2,000 steps into a Hopper run: 117 MB of
    zeros in every checkpoint). :func:`load_buffer_state` pads it back."""
    state = buffer.state_dict()
    storage = state.get("_storage", {})
    tensors, held = storage.get("_storage"), storage.get("_len")
    if isinstance(tensors, dict) and isinstance(held, int):
        capacity = {k: int(v.shape[0]) for k, v in tensors.items() if isinstance(v, torch.Tensor)}
        # clone: torch.save writes a slice's whole underlying storage
        storage = dict(storage, _storage=_like(tensors, {k: v[:held].clone() if k in capacity else v
                                                        for k, v in tensors.items()}), _capacity=capacity)
        state = dict(state, _storage=storage)
    return state


def load_buffer_state(buffer: ReplayBuffer, state: dict[str, Any]) -> None:
    """Restore :func:`buffer_state` (or a full state_dict, as older checkpoints hold)."""
    storage = dict(state.get("_storage", {}))
    capacity = storage.pop("_capacity", None)
    if capacity is not None:
        held = storage["_storage"]
        storage["_storage"] = _like(held, {k: _pad(v, capacity[k]) if k in capacity else v for k, v in held.items()})
        state = dict(state, _storage=storage)
    buffer.load_state_dict(state)


def _pad(rows: torch.Tensor, capacity: int) -> torch.Tensor:
    """``rows`` followed by zeros up to ``capacity`` rows."""
    return torch.cat([rows, rows.new_zeros((capacity - rows.shape[0], *rows.shape[1:]))])


def _like(original: dict, entries: dict) -> OrderedDict:
    """``entries`` in an OrderedDict that keeps ``original``'s ``_metadata``: a TensorDict's
    state_dict stores its batch sizes there (the full capacity, also while trimmed)."""
    out = OrderedDict(entries)
    if hasattr(original, "_metadata"):
        out._metadata = original._metadata
    return out

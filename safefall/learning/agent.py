"""The SAC agent of chapter 3: actor, twin Q, state value with a Polyak target (section 3.2).

Two versions (``agent.version``):

* ``v1``, the thesis's (Haarnoja et al. 2018a; Eq. 3.2-3.9): a state-value network V with a
  Polyak-averaged target; the Q-nets bootstrap on V_target(s'). The default for the fall task.
* ``v2`` (Haarnoja et al. 2018b, the textbook SAC of CleanRL, Stable-Baselines3 and TorchRL's
  sota script): no V; the Q-nets bootstrap on their own Polyak targets,
  y = r + gamma (min_i Q_tar,i(s', a') - alpha log pi(a'|s')), a' ~ pi(s'). The default for
  ``env=gym`` (``conf/env_agent/gym.yaml``).

Built on TorchRL's ``SACLoss`` (value network given: v1; none: v2). Where TorchRL and the thesis
differ, the mapping is written down here:

* **Entropy per actuator.** The thesis averages the action log-probability over the M actuators
  (Eq. 3.6-3.9), TorchRL sums it. The alpha loss -log(alpha) (mean log pi + H_min) of the thesis
  equals (1/M) x TorchRL's -log(alpha) (sum log pi + M H_min), so ``target_entropy = M x H_min``
  (0 forward, -4 backward for H_min = 0 / -0.5 and M = 8); Adam is invariant to the 1/M scale of
  the gradient. In the Q and policy losses alpha multiplies the *sum* in TorchRL, so TorchRL's
  alpha is the thesis's divided by M: ``alpha_init`` is given on the thesis's scale and divided
  (``agent.alpha_scale=per_actuator``, the default). ``env=gym`` gives it on TorchRL's, the
  textbook's, scale (``summed``: alpha starts at 1 whatever the action dimension, as CleanRL's and
  Stable-Baselines3's SAC do).
* **Targets.** v1: the value target uses the current Q-nets and policy (no Q or actor target
  networks, ``delay_qvalue=False``); only the state value has a Polyak-averaged target (tau).
  v2: the Q-nets have Polyak targets (tau), the actor none.
* **Loss.** Mean squared error (``loss_function="l2"``), as in the thesis. TorchRL's v1 loss trains
  each of the two Q-nets on its own half of the batch.
* **Initialisation.** Eq. 4.2 scales each first-layer weight column by the max |value| of its input
  (:func:`input_scaled_init_`); the other layers keep PyTorch's default (Eq. 4.3).
* **Input normalisation** (``agent.normalise_inputs``, not in the thesis, off by default): every
  network divides its inputs by the same max |value| (:class:`InputScale`) and Eq. 4.2 then draws
  the first layer as for inputs of scale 1. At initialisation the two are the same function;
  under Adam they are not. Adam moves every weight by about the learning rate whatever its size,
  so a first-layer weight of an input that reaches 1,200 (Eq. 4.2 starts it near 1e-4) grows
  relatively a thousand times faster than one of an input that reaches 1.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Callable

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, add_custom_mapping
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
SAC_VERSIONS = ("v1", "v2")
ALPHA_SCALES = ("per_actuator", "summed")  # what agent.alpha_init is given on (initial_alpha)
UPDATE_ORDERS = ("joint", "sequential")  # how one update steps the losses (train.make_update)


def _clamped_exp(x: torch.Tensor) -> torch.Tensor:
    """The policy outputs log std (section 3.2); clamped as in the SAC implementation the thesis used."""
    return x.clamp(LOG_STD_MIN, LOG_STD_MAX).exp()


add_custom_mapping("clamped_exp", _clamped_exp)


def input_scaled_init_(layer: nn.Linear, max_abs: torch.Tensor) -> None:
    """Eq. 4.2: w_ij ~ U(-1 / (sqrt(n_u) max|u_i|), +1 / (sqrt(n_u) max|u_i|)) for input column i.

    Every input then contributes about +-1/sqrt(n_u) to each first-layer unit, whatever its
    magnitude (the humanoid's inputs differ by more than a factor 100)."""
    max_abs = torch.as_tensor(max_abs, dtype=layer.weight.dtype, device=layer.weight.device).reshape(-1)
    if max_abs.numel() != layer.in_features:
        raise ValueError(f"input scale has {max_abs.numel()} entries, the layer {layer.in_features} inputs")
    if (max_abs <= 0).any():
        raise ValueError("input scale must be positive for every input")
    bound = 1.0 / (math.sqrt(layer.in_features) * max_abs)
    with torch.no_grad():
        layer.weight.copy_((torch.rand_like(layer.weight) * 2 - 1) * bound)


class InputScale(nn.Module):
    """Divides a network's inputs by their max |value| (``agent.normalise_inputs``): each input
    then lies in about [-1, 1]. The scale is a buffer, so it travels in the state dict."""

    def __init__(self, max_abs: torch.Tensor):
        super().__init__()
        self.register_buffer("inv_scale", 1.0 / torch.as_tensor(max_abs, dtype=torch.float32).reshape(-1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.inv_scale


class BatchRenorm(nn.Module):
    """Batch renormalisation (Ioffe 2017) as CrossQ's critics use it (Bhatt et al. 2024).

    In training mode it normalises by the batch's statistics, and after ``warmup_steps`` batches
    corrects them toward its running ones (r, d clipped to ``max_r``, ``max_d``), so the critic
    trained on batches and the critic read in eval mode (running statistics) agree. Written here
    because TorchRL's ``BatchRenorm1d`` (0.14.1) never stops its step counter (its ``clamp_max``
    is not in place): its warm-up factor passes 1 and doubles r and d after twice the warm-up."""

    def __init__(self, num_features: int, warmup_steps: int = 100000, momentum: float = 0.01, eps: float = 1e-3,
                 max_r: float = 3.0, max_d: float = 5.0):
        super().__init__()
        self.warmup_steps, self.momentum, self.eps, self.max_r, self.max_d = (int(warmup_steps), float(momentum),
                                                                              float(eps), float(max_r), float(max_d))
        self.register_buffer("running_mean", torch.zeros(num_features))
        self.register_buffer("running_var", torch.ones(num_features))
        self.register_buffer("num_batches_tracked", torch.tensor(0, dtype=torch.int64))
        self.weight = nn.Parameter(torch.ones(num_features))
        self.bias = nn.Parameter(torch.zeros(num_features))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training:
            return (x - self.running_mean) / (self.running_var + self.eps).sqrt() * self.weight + self.bias
        mean, var = x.mean(0), x.var(0, unbiased=False)
        std = (var + self.eps).sqrt()
        x_hat = (x - mean) / std
        with torch.no_grad():
            if int(self.num_batches_tracked) >= self.warmup_steps:
                running_std = (self.running_var + self.eps).sqrt()
                r = (std / running_std).clamp(1 / self.max_r, self.max_r)
                d = ((mean - self.running_mean) / running_std).clamp(-self.max_d, self.max_d)
            else:
                r = d = None
            self.running_mean.lerp_(mean, self.momentum)
            self.running_var.lerp_(var * (x.shape[0] / max(x.shape[0] - 1, 1)), self.momentum)
            self.num_batches_tracked += 1
        if r is not None:
            x_hat = x_hat * r + d
        return x_hat * self.weight + self.bias


def _mlp(in_features: int, out_features: int, cfg: Any, scale: torch.Tensor | None, device,
         layer_norm: bool | str = False) -> nn.Module:
    """2 x 512 ReLU by default (Table 1); ``layer_norm`` puts a LayerNorm before every ReLU, or with
    ``"renorm"`` a BatchRenorm (CrossQ's critics, ``agent.crossq_renorm_warmup``).
    With ``agent.normalise_inputs`` an :class:`InputScale` by ``scale`` comes first, and Eq. 4.2
    sees inputs of scale 1."""
    units = int(cfg.hidden_units)
    norm = {}
    if layer_norm == "renorm":
        norm = {"norm_class": BatchRenorm,
                "norm_kwargs": {"num_features": units, "warmup_steps": int(cfg.get("crossq_renorm_warmup", 100000))}}
    elif layer_norm:
        norm = {"norm_class": nn.LayerNorm, "norm_kwargs": {"normalized_shape": units}}
    net = MLP(in_features=in_features, out_features=out_features, num_cells=[units] * int(cfg.hidden_layers),
              activation_class=nn.ReLU, device=device, **norm)
    normalise = scale is not None and bool(cfg.get("normalise_inputs", False))
    if scale is not None and cfg.input_scaled_init:
        first = next(m for m in net.modules() if isinstance(m, nn.Linear))
        input_scaled_init_(first, torch.ones_like(scale) if normalise else scale)
    return nn.Sequential(InputScale(scale).to(device), net) if normalise else net


def make_sac_agent(action_spec: TensorSpec, input_scale: torch.Tensor, cfg: Any, device: str | torch.device = "cpu",
                   obs_key: str = "observation") -> tuple[ProbabilisticActor, ValueOperator, ValueOperator | None]:
    """Actor, Q-network and (v1 only) state-value network, 2 x 512 ReLU by default (Table 1)."""
    obs_dim = int(input_scale.numel())
    act_dim = int(action_spec.shape[-1])
    q_scale = torch.cat([input_scale, action_spec.space.high.abs().reshape(-1).to(input_scale)])
    critic_norm = "renorm" if cfg.get("loss") == "crossq" else bool(cfg.get("critic_layer_norm", False))
    actor_net = nn.Sequential(_mlp(obs_dim, 2 * act_dim, cfg, input_scale, device),
                              NormalParamExtractor(scale_mapping="clamped_exp"))
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=[obs_key], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"], spec=action_spec, distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=False, default_interaction_type="random",
    )

    class _QNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.mlp = _mlp(obs_dim + act_dim, 1, cfg, q_scale, device, critic_norm)

        def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
            return self.mlp(torch.cat([obs, action], -1))

    qvalue = ValueOperator(_QNet(), in_keys=[obs_key, "action"])
    v1 = cfg.get("version", "v1") == "v1"
    value = ValueOperator(_mlp(obs_dim, 1, cfg, input_scale, device, critic_norm), in_keys=[obs_key]) if v1 else None
    return actor, qvalue, value


def initial_alpha(cfg: Any, n_actuators: int) -> float:
    """TorchRL's (summed-scale) initial alpha for ``agent.alpha_init`` on ``agent.alpha_scale``."""
    scale = cfg.get("alpha_scale", "per_actuator")
    if scale not in ALPHA_SCALES:
        raise ValueError(f"unknown agent.alpha_scale={scale!r}; valid choices: {list(ALPHA_SCALES)}")
    return float(cfg.alpha_init) / (n_actuators if scale == "per_actuator" else 1)


def target_entropy(per_actuator: float, n_actuators: int) -> float:
    """TorchRL's summed target entropy for the thesis's per-actuator minimum entropy H_min."""
    return float(per_actuator) * int(n_actuators)


def make_loss_module(actor, qvalue, value, cfg: Any, n_actuators: int, min_entropy_per_actuator: float,
                     input_scale: torch.Tensor | None = None) -> tuple[SACLoss, SoftUpdate]:
    """The SAC loss (v1: Eq. 3.2-3.9; v2 without V, ``agent.version``) and the Polyak update of its
    targets (tau, Table 1): TorchRL's ``SACLoss`` (``agent.loss=torchrl``) or the fused one
    (``agent.loss=fused``, :mod:`safefall.learning.fused_sac`; ``agent.loss=manual``,
    :mod:`safefall.learning.manual_sac`, the fused loss with hand-written gradients) on the same
    networks; ``agent.loss=crossq`` is the fused v2 loss without target networks, on
    batch-renormalised critics (CrossQ, Bhatt et al. 2024). The fused loss also takes CAPS smoothness terms (``agent.caps_*``), whose spatial noise is scaled by
    ``input_scale`` (each input's max |value|; ones if not given)."""
    v2 = cfg.get("version", "v1") == "v2"
    if v2 != (value is None):
        raise ValueError("SAC v1 needs the state-value network and v2 none: build both with the same agent.version")
    if cfg.get("loss", "torchrl") in ("fused", "manual", "crossq"):
        from safefall.learning.fused_sac import FusedSACLoss, FusedSoftUpdate
        from safefall.learning.manual_sac import ManualSACLoss

        q2 = type(qvalue.module)()  # a second critic built and initialised (Eq. 4.2) like the first
        spec = actor.spec["action"]
        kind = ManualSACLoss if cfg.get("loss") == "manual" else FusedSACLoss  # manual: the same loss, gradients by hand
        loss = kind(actor.module[0].module, qvalue.module, q2, None if v2 else value.module,
                    alpha_init=initial_alpha(cfg, n_actuators),
                    target_entropy=target_entropy(min_entropy_per_actuator, n_actuators),
                    gamma=float(cfg.gamma), action_low=spec.space.low, action_high=spec.space.high,
                    caps_temporal=float(cfg.get("caps_temporal", 0.0)),
                    caps_spatial=float(cfg.get("caps_spatial", 0.0)),
                    caps_sigma=float(cfg.get("caps_sigma", 0.02)), input_scale=input_scale,
                    target_networks=cfg.get("loss") != "crossq")
        return loss, FusedSoftUpdate(loss, tau=float(cfg.tau))
    loss = SACLoss(
        actor, qvalue, value, num_qvalue_nets=2, loss_function="l2",
        alpha_init=initial_alpha(cfg, n_actuators),
        target_entropy=target_entropy(min_entropy_per_actuator, n_actuators),
        delay_actor=False, delay_qvalue=v2, delay_value=not v2,
    )
    loss.make_value_estimator(gamma=float(cfg.gamma))
    return loss, SoftUpdate(loss, tau=float(cfg.tau))


def loss_phases(loss) -> tuple[Callable[[TensorDictBase], TensorDictBase], Callable[[TensorDictBase], TensorDictBase]]:
    """The two halves of an update for ``agent.update_order=sequential``: the critics' losses
    (Q, and V in v1), then the actor's and alpha's on a fresh policy sample, read through the
    critics as they are after their step (the order of Haarnoja et al. 2018b's Algorithm 1 and of
    CleanRL). Works on TorchRL's ``SACLoss`` and on the fused loss."""
    if hasattr(loss, "critic_losses"):  # the fused loss
        return loss.critic_losses, loss.policy_losses

    def critics(batch: TensorDictBase) -> TensorDictBase:
        if loss._version == 1:  # TorchRL's v1 (a value network given), as make_loss_module builds it
            q, _ = loss.qvalue_v1_loss(batch)
            v, _ = loss.value_loss(batch)
            return TensorDict({"loss_qvalue": q, "loss_value": v}, [])
        q, _ = loss.qvalue_v2_loss(batch)
        return TensorDict({"loss_qvalue": q}, [])

    def policy(batch: TensorDictBase) -> TensorDictBase:
        loss_actor, meta = loss.actor_loss(batch)
        log_prob = meta["log_prob"]
        return TensorDict({"loss_actor": loss_actor, "loss_alpha": loss.alpha_loss(log_prob).mean(),
                           "alpha": loss.log_alpha.detach().exp(), "entropy": -log_prob.mean()}, [])

    return critics, policy


def make_optimizer(loss: SACLoss, cfg: Any) -> torch.optim.Optimizer:
    """One Adam over all networks and log alpha, one step call per update: the actor at
    ``agent.lr`` (1e-4, Table 1), the critics (Q, and V in v1) at ``agent.critic_lr`` (the same by
    default), alpha at ``agent.alpha_lr`` (3e-4).

    The fused kernel does the same arithmetic as the default loop in one call per step
    (0.8 instead of 1.9 ms for the 2 x 512 networks on this machine)."""
    actor_ids = {id(p) for p in _actor_parameters(loss)}
    actor = [p for n, p in loss.named_parameters() if id(p) in actor_ids]
    critics = [p for n, p in loss.named_parameters() if n != "log_alpha" and id(p) not in actor_ids]
    critic_lr = cfg.get("critic_lr") or cfg.lr
    return torch.optim.Adam([{"params": actor, "lr": float(cfg.lr)}, {"params": critics, "lr": float(critic_lr)},
                             {"params": [loss.log_alpha], "lr": float(cfg.alpha_lr)}],
                            betas=(float(cfg.get("adam_beta1", 0.9)), 0.999), fused=True)


class LearningRateDecay:
    """Not in the thesis (``agent.lr_decay_steps``, 0 = off): the actor's and the critics' learning
    rates fall linearly with environment steps, from ``agent.lr`` / ``agent.critic_lr`` to
    ``agent.lr_decay_to`` of them at ``lr_decay_steps``, and stay there; alpha's rate is kept.

    Why: the backward learners reach their best validation rate by 240,000-400,000 steps and then
    drift back up (docs/experiments.md, "Backward: CAPS at 0.1 / 0.1"), so the last checkpoint misses
    issue 17's "learning that holds". A rate that shrinks as training goes on should let the later
    updates refine the policy rather than move it. Decayed over 800,000 steps it did not stop the
    drift (docs/experiments.md, "Backward: decaying the learning rates"); over 300,000 steps, with
    CAPS 0.05, every backward seed ended within 0.016 of its best (the backward preset; "Backward:
    CAPS 0.05 with the rates decayed over 300,000 steps"). Steps, not wall-clock, set the schedule,
    so a seed trains the same on one machine whatever else runs beside it."""

    def __init__(self, optimizer: torch.optim.Optimizer, steps: int, final: float):
        self.steps, self.final = int(steps), float(final)
        self._optimizer = optimizer  # its param_groups are new dicts after a checkpoint's load_state_dict
        self._base = [float(g["lr"]) for g in optimizer.param_groups[:2]]  # actor, critics: the config's, before a restore

    def factor(self, frames: int) -> float:
        """The share of the configured rates in force after ``frames`` environment steps."""
        if self.steps <= 0:
            return 1.0
        return max(self.final, 1.0 - (1.0 - self.final) * frames / self.steps)

    def apply(self, frames: int) -> None:
        """Set the rates for ``frames`` steps; off (``steps`` 0), the optimiser's rates are left alone."""
        if self.steps <= 0:
            return
        for group, base in zip(self._optimizer.param_groups, self._base):
            group["lr"] = base * self.factor(frames)


class ActorWarmup:
    """Not in the thesis (``train.actor_warmup_steps``, 0 = off): the actor's and the temperature's
    learning rates are 0 for the first ``steps`` environment steps, so only the critics learn.

    Why: a run started from a shipped controller (``train.init_actor_from``) has a good actor and
    fresh critics. Updated at once, the actor would follow the fresh critics' random gradients off
    what it does. Held still, it collects its own falls while the critics learn their values, as in
    the policy-only warm starts of offline-to-online RL. Runs after :class:`LearningRateDecay`'s
    ``apply``, whose rates it overrides during the warm-up and leaves in force after it: past the
    warm-up it gives back the configured rate only to a group it still holds at 0, so a decayed
    actor rate set in the same call stands (a run resumed past the warm-up is given them back too)."""

    def __init__(self, optimizer: torch.optim.Optimizer, steps: int):
        self.steps = int(steps)
        self._optimizer = optimizer
        self._base = {i: float(optimizer.param_groups[i]["lr"]) for i in (0, 2)}  # actor, alpha: the config's

    def apply(self, frames: int) -> None:
        """Hold the actor and alpha for ``frames`` steps, or give them back their rates once past."""
        if self.steps <= 0:
            return
        for i, base in self._base.items():
            group = self._optimizer.param_groups[i]
            if frames < self.steps:
                group["lr"] = 0.0
            elif group["lr"] == 0.0:
                group["lr"] = base


def _actor_parameters(loss) -> list[torch.nn.Parameter]:
    """The policy's trainable parameters inside either loss module."""
    if hasattr(loss, "actor_net"):  # the fused loss
        return list(loss.actor_net.parameters())
    return [p for n, p in loss.named_parameters() if n.startswith("actor_network_params")]


class PolicyAverage:
    """The policy that is validated and shipped: the actor itself, or a Polyak average of its weights.

    Not in the thesis (``agent.policy_average_tau``, 0 = off). Forward falls' validation head-hit
    rate swings by 0.1-0.2 from one validation to the next, 20,000 updates apart (README, "Forward:
    what was measured"), more than its sampling error (0.03): the policy iterate itself oscillates.
    An exponential moving average of the iterates, theta_avg <- (1 - tau) theta_avg + tau theta after
    every update (as the value target of Table 1 is averaged), smooths that out of the policy that
    ships, while the collector keeps acting with the actor being trained, so training is unchanged.
    """

    def __init__(self, actor: nn.Module, tau: float):
        if not 0.0 <= tau <= 1.0:
            raise ValueError(f"policy average rate tau={tau!r} must be in [0, 1]")
        self.tau = float(tau)
        self.module = copy.deepcopy(actor).requires_grad_(False) if self.tau > 0 else actor
        self._pairs = ([(p, a) for p, a in zip(actor.parameters(), self.module.parameters())]
                       if self.tau > 0 else [])

    @torch.no_grad()
    def update(self) -> None:
        """One averaging step; call after every SAC update."""
        if self._pairs:
            torch._foreach_lerp_([a for _, a in self._pairs], [p for p, _ in self._pairs], self.tau)

    def state_dict(self) -> dict[str, torch.Tensor] | None:
        return {k: v.detach().cpu().clone() for k, v in self.module.state_dict().items()} if self.tau > 0 else None

    def load_state_dict(self, state: dict[str, torch.Tensor] | None) -> None:
        """Restore from a checkpoint; a run resumes with the averaging it was started with."""
        if (state is None) != (self.tau == 0):
            raise ValueError("the checkpoint was trained " + ("without" if state is None else "with")
                             + " a policy average; resume it with agent.policy_average_tau "
                             + ("=0" if state is None else "> 0") + ", as it was started")
        if state is not None:
            self.module.load_state_dict(state)

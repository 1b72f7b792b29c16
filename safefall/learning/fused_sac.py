"""SAC (v1: Eq. 3.2-3.9; v2: without V) as one fused TorchRL ``LossModule``: ``agent.loss=fused``.

TorchRL's ``SACLoss`` (``agent.loss=torchrl``, the default and the reference) spends about a third
of an update on functional-parameter and TensorDict plumbing: it evaluates the actor twice, runs
the Q-nets through vmap over stacked parameters and rebuilds TensorDicts around every module call
(``benchmarks/update_speed.py``, 2 x 256, batch 256, one thread: TorchRL's update takes about
1.55x a bare-PyTorch update of the same networks, this one 0.86-1.09x; docs/speed.md has the runs). This loss computes the same four objectives on plain tensors, on
the very networks ``make_sac_agent`` builds (the actor's parameters are shared with the policy the
collector and the evaluation run), and returns the same keys, so the training loop, checkpoints
and optimiser treat both alike.

Where it differs from TorchRL's v1 loss (both are readings of the thesis):

* both Q-nets train on the whole batch (Eq. 3.3 per Q-net; TorchRL gives each its own half);
* one policy sample per state serves the value target (Eq. 3.5) and the actor loss (Eq. 3.8),
  where TorchRL draws a second one;
* the actor loss reads the Q-nets through detached parameters (``torch.func.functional_call``),
  so its gradient reaches only the actor, as TorchRL's does.

Not in the thesis, ``agent.loss=crossq``: CrossQ (Bhatt et al. 2024), v2 without target
networks (``target_networks=False``). The critics carry BatchRenorm layers (``make_sac_agent``)
and see the batch's (s, a) and (s', a') in one forward pass, so their normalisation statistics
cover both and the bootstrap is their own output, detached; the actor's loss reads them in eval
mode (running statistics), as Bhatt et al.'s does.

Not in the thesis, off by default: CAPS (Mysore et al. 2021, ``agent.caps_temporal`` /
``agent.caps_spatial``) adds the mean action's change from s to s' and to a perturbed s to the
actor loss (``loss_actor`` includes it; ``loss_smoothness`` logs it alone), a lever against the
bang-bang commands that shake the joints above 10 Hz (rubric E4).

The entropy mapping is ``agent.py``'s: log-probabilities summed over the M actuators,
``target_entropy = M x H_min``, alpha on TorchRL's scale (the thesis's / M).
"""

from __future__ import annotations

import copy
import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torch.func import functional_call
from torch.nn import functional as F
from torchrl.objectives import LossModule

from safefall.learning.replay import STEPS_KEY


def td_loss(batch: TensorDictBase, error1: torch.Tensor, error2: torch.Tensor, scale: float = 1.0) -> torch.Tensor:
    """Eq. 3.3's squared TD errors of the two Q-nets, averaged over the batch and summed, each weighted
    by the batch's importance weights under prioritised replay (``priority_weight``); writes the
    larger |TD error| per transition into the batch (``td_error``, the new priority), as TorchRL's
    ``SACLoss`` does."""
    weight = batch.get("priority_weight", None)
    batch.set("td_error", torch.maximum(error1.detach().abs(), error2.detach().abs()))
    squared = error1 ** 2 + error2 ** 2
    return scale * (squared.mean() if weight is None else (weight * squared).mean())


class FusedSACLoss(LossModule):
    """Actor, two Q-nets and, in v1, V and its Polyak target (in v2, ``value_net=None``, the
    Q-nets' own Polyak targets); ``forward`` returns the losses."""

    def __init__(self, actor_net: nn.Module, q1: nn.Module, q2: nn.Module, value_net: nn.Module | None, *,
                 alpha_init: float, target_entropy: float, gamma: float, action_low: torch.Tensor,
                 action_high: torch.Tensor, caps_temporal: float = 0.0, caps_spatial: float = 0.0,
                 caps_sigma: float = 0.02, input_scale: torch.Tensor | None = None, target_networks: bool = True):
        super().__init__()
        if not target_networks and value_net is not None:
            raise ValueError("a loss without target networks (CrossQ) is SAC v2: give no state-value network")
        self.target_networks = bool(target_networks)
        self.actor_net = actor_net  # obs -> (loc, scale), shared with the policy module
        self.q1, self.q2 = q1, q2  # twin critics (obs, action) -> Q, independently initialised
        self.value = value_net
        if value_net is None and target_networks:  # v2: the critics bootstrap on their own Polyak targets
            self.q1_target = copy.deepcopy(q1).requires_grad_(False)
            self.q2_target = copy.deepcopy(q2).requires_grad_(False)
        elif value_net is not None:
            self.value_target = copy.deepcopy(value_net).requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.tensor(math.log(alpha_init)))
        self.target_entropy = float(target_entropy)
        self.gamma = float(gamma)
        self.register_buffer("_mid", (action_high + action_low) / 2)
        self.register_buffer("_half", (action_high - action_low) / 2)
        # CAPS (Mysore et al. 2021), not in the thesis: smoothness of the mean action in time and in
        # the inputs, added to the actor loss; off (0) by default
        self.caps_temporal, self.caps_spatial = float(caps_temporal), float(caps_spatial)
        obs_dim = next(m for m in actor_net.modules() if isinstance(m, nn.Linear)).in_features
        scale = torch.ones(obs_dim) if input_scale is None else torch.as_tensor(input_scale, dtype=torch.float32)
        self.register_buffer("_caps_noise", float(caps_sigma) * scale.reshape(-1), persistent=False)

    def mean_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The policy's mean action, tanh of the Gaussian's mean (what the thesis tests, 4.2)."""
        return self._mid + self._half * torch.tanh(self.actor_net(obs)[0])

    def smoothness(self, obs: torch.Tensor, next_obs: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """CAPS: lambda_T ||mu(s) - mu(s')|| + lambda_S ||mu(s) - mu(s + eps)||, eps ~ N(0, sigma x max|input|),
        averaged over the batch (Mysore et al. 2021, Eq. 5-6)."""
        total = torch.zeros((), device=obs.device)
        if self.caps_temporal > 0:
            total = total + self.caps_temporal * (mean - self.mean_action(next_obs)).norm(dim=-1).mean()
        if self.caps_spatial > 0:
            near = obs + torch.randn_like(obs) * self._caps_noise
            total = total + self.caps_spatial * (mean - self.mean_action(near)).norm(dim=-1).mean()
        return total

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """A reparameterised tanh-Gaussian action, its log-probability summed over actuators, and
        the mean action of the same forward pass (what CAPS smooths)."""
        loc, scale = self.actor_net(obs)
        u = loc + scale * torch.randn_like(loc)
        log_prob = (-0.5 * ((u - loc) / scale) ** 2 - scale.log() - 0.5 * math.log(2 * math.pi)).sum(-1)
        log_prob = log_prob - (2 * (math.log(2) - u - F.softplus(-2 * u))).sum(-1) - self._half.log().sum()
        return self._mid + self._half * torch.tanh(u), log_prob, self._mid + self._half * torch.tanh(loc)

    def _min_q_frozen(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """min(Q1, Q2) differentiable in the action only."""
        nets = (self.q1, self.q2)
        if not self.target_networks:  # CrossQ: the critics' running statistics, not this batch's
            for net in nets:
                net.eval()
        q = [functional_call(net, {k: p.detach() for k, p in net.named_parameters()}, (obs, action)) for net in nets]
        if not self.target_networks:
            for net in nets:
                net.train()
        return torch.min(q[0], q[1]).squeeze(-1)

    def _q_loss(self, batch: TensorDictBase, alpha: torch.Tensor) -> torch.Tensor:
        """Eq. 3.3 for both Q-nets on the whole batch, toward the target of Eq. 3.4 (v1) or of the
        Q targets (v2)."""
        obs, action = batch["observation"], batch["action"]
        reward = batch["next", "reward"].squeeze(-1)
        not_terminated = (~batch["next", "terminated"]).squeeze(-1).to(obs.dtype)
        next_obs = batch["next", "observation"]
        steps = batch.get(STEPS_KEY, None)  # n-step transitions (agent.n_step): gamma ** n
        gamma = self.gamma if steps is None else self.gamma ** steps.squeeze(-1)
        if not self.target_networks:  # CrossQ: one pass over (s, a) and (s', a'), no targets
            with torch.no_grad():
                next_action, next_log_prob, _ = self.sample(next_obs)
            both_obs, both_action = torch.cat([obs, next_obs]), torch.cat([action, next_action])
            q1, q1_next = self.q1(both_obs, both_action).squeeze(-1).chunk(2)
            q2, q2_next = self.q2(both_obs, both_action).squeeze(-1).chunk(2)
            bootstrap = (torch.min(q1_next, q2_next) - alpha * next_log_prob).detach()
            q_target = reward + gamma * not_terminated * bootstrap
            return td_loss(batch, q1 - q_target, q2 - q_target)
        with torch.no_grad():
            if self.value is None:  # v2: y = r + gamma (min Q_tar(s', a') - alpha log pi(a'|s'))
                next_action, next_log_prob, _ = self.sample(next_obs)
                next_q = torch.min(self.q1_target(next_obs, next_action), self.q2_target(next_obs, next_action))
                bootstrap = next_q.squeeze(-1) - alpha * next_log_prob
            else:  # Eq. 3.4: bootstrap on the Polyak-averaged state value
                bootstrap = self.value_target(next_obs).squeeze(-1)
            q_target = reward + gamma * not_terminated * bootstrap
        # mean squared errors on TorchRL's scale (v1 halves their sum, v2 sums them; Adam makes the
        # constant factor irrelevant)
        return td_loss(batch, self.q1(obs, action).squeeze(-1) - q_target, self.q2(obs, action).squeeze(-1) - q_target,
                       1.0 if self.value is None else 0.5)

    def _v_loss(self, obs: torch.Tensor, min_q: torch.Tensor, log_prob: torch.Tensor,
                alpha: torch.Tensor) -> torch.Tensor:
        """Eq. 3.5 (v1 only; zero in v2)."""
        if self.value is None:
            return torch.zeros((), device=obs.device)
        v_target = (min_q - alpha * log_prob).detach()
        return ((self.value(obs).squeeze(-1) - v_target) ** 2).mean()

    def _policy_sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One policy sample per state: its log-probability, min(Q1, Q2) at it (differentiable in
        the action only) and the mean action of the same forward pass."""
        new_action, log_prob, mean = self.sample(obs)
        return log_prob, self._min_q_frozen(obs, new_action), mean

    def _policy_losses(self, batch: TensorDictBase, log_prob: torch.Tensor, min_q: torch.Tensor,
                       mean: torch.Tensor, alpha: torch.Tensor) -> dict[str, torch.Tensor]:
        """Eq. 3.8 (with CAPS, if on) and Eq. 3.9 at one policy sample."""
        obs = batch["observation"]
        caps = self.caps_temporal > 0 or self.caps_spatial > 0
        loss_actor = (alpha * log_prob - min_q).mean()  # Eq. 3.8
        loss_smooth = (self.smoothness(obs, batch["next", "observation"], mean) if caps
                       else torch.zeros((), device=obs.device))
        loss_alpha = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()  # Eq. 3.9
        return {"loss_actor": loss_actor + loss_smooth, "loss_smoothness": loss_smooth.detach(),
                "loss_alpha": loss_alpha, "alpha": alpha, "entropy": -log_prob.detach().mean()}

    def forward(self, batch: TensorDictBase) -> TensorDictBase:
        """Every loss on the networks as they are (``agent.update_order=joint``); one policy sample
        per state serves the value target and the actor loss."""
        alpha = self.log_alpha.exp().detach()
        loss_q = self._q_loss(batch, alpha)
        log_prob, min_q, mean = self._policy_sample(batch["observation"])
        losses = {"loss_qvalue": loss_q, "loss_value": self._v_loss(batch["observation"], min_q, log_prob, alpha),
                  **self._policy_losses(batch, log_prob, min_q, mean, alpha)}
        return TensorDict(losses, [])

    def critic_losses(self, batch: TensorDictBase) -> TensorDictBase:
        """The critics' losses alone (Eq. 3.3, and Eq. 3.5 in v1): the first step of
        ``agent.update_order=sequential``."""
        alpha = self.log_alpha.exp().detach()
        losses = {"loss_qvalue": self._q_loss(batch, alpha)}
        if self.value is not None:
            log_prob, min_q, _ = self._policy_sample(batch["observation"])
            losses["loss_value"] = self._v_loss(batch["observation"], min_q, log_prob, alpha)
        return TensorDict(losses, [])

    def policy_losses(self, batch: TensorDictBase) -> TensorDictBase:
        """The actor's and alpha's losses (Eq. 3.8-3.9) on a fresh policy sample: the second step of
        ``agent.update_order=sequential``, read on the critics after their step."""
        alpha = self.log_alpha.exp().detach()
        log_prob, min_q, mean = self._policy_sample(batch["observation"])
        return TensorDict(self._policy_losses(batch, log_prob, min_q, mean, alpha), [])


class FusedSoftUpdate:
    """Polyak update of the targets, target <- (1 - tau) target + tau net (Table 1's tau): the state
    value's in v1, the two Q-nets' in v2, nothing without target networks (CrossQ)."""

    def __init__(self, loss: FusedSACLoss, tau: float):
        nets = ([] if not loss.target_networks else [(loss.q1, loss.q1_target), (loss.q2, loss.q2_target)]
                if loss.value is None else [(loss.value, loss.value_target)])
        self.pairs = [pair for net, target in nets for pair in zip(net.parameters(), target.parameters())]
        self.tau = float(tau)

    @torch.no_grad()
    def step(self) -> None:
        if self.pairs:
            torch._foreach_lerp_([t for _, t in self.pairs], [p for p, _ in self.pairs], self.tau)
